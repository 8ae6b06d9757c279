"""
The path as the follower reads it: checked, cut to the resolution, its corners found. Pure numpy.

Frames. A pose is base_link's (x, y, yaw) in one fixed frame (odom, or a motion capture's).

The path is the polyline through its poses in (x, y, k yaw), k = a + b: its parameter s is
the arc length of that curve, so a spin in place has a length (k times the angle: the
wheels' travel) and a diagonal is as long as it is. Its yaw is part of the curve, as its
position is: a yaw that turns while the base drives is a direction of the tangent.

Curves and corners. Poses closer together than `resolution` (in that metric) are samples of
a curve: at each, the tangent q' and the curvature q'' are those of the turn between its two
segments, over half of each, and a smooth path sampled finer than the resolution keeps its
own curvature. A pose next to a longer segment is a vertex of a polyline: its turn is a
corner (a turn of more than CORNER_TURN; a smaller one is taken as a curve within one
resolution), which no finite acceleration drives through on the path. With `corner_tolerance` 0
the base stops at it (the path is driven exactly; the timing is then never faster than
rest to rest from corner to corner). With corner_tolerance c > 0 the corner is blended: a
circular arc, in the plane of the two segments, tangent to both, whose midpoint is c from
the vertex (its tangent points at most half way along either segment), sampled at the
resolution like any curve. A reversal (a turn of pi) stops at its vertex whatever c is.
"""

from dataclasses import dataclass, field
import math
from typing import List, Optional

import numpy as np

# A turn below this [rad] is collinear poses, as arithmetic writes them.
_COLLINEAR = 1e-9
# A vertex that turns by less than this [rad] is driven through as a curve, its turn taken
# within one resolution: it leaves the vertex by at most resolution x CORNER_TURN / 8 (an
# eightieth of the resolution), and a smooth curve sampled a little coarser than the
# resolution (the figure-eight's 800 poses: up to 11 mm apart, turns of 0.01 rad) is no
# polygon.
CORNER_TURN = 0.1


class PathError(ValueError):
    """A path that cannot be followed; its kind names it in /diagnostics."""

    def __init__(self, kind, message):
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class Note:
    """Something about a path the node warns about and counts (its kind), kept going."""

    kind: str
    message: str


@dataclass
class CleanPath:
    """A checked path: (x, y, yaw) rows with the yaw unwrapped, its stamps (or None), notes."""

    points: np.ndarray
    stamps: Optional[np.ndarray]
    notes: List[Note] = field(default_factory=list)


def wrap_angle_array(a):
    """Angles in [-pi, pi), elementwise (odometry.wrap_angle on arrays)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def unwrap_yaw(yaw):
    """Return the yaws unwrapped along the shorter turn between consecutive poses."""
    yaw = np.asarray(yaw, dtype=float)
    if len(yaw) < 2:
        return yaw.copy()
    return yaw[0] + np.concatenate([[0.0], np.cumsum(wrap_angle_array(np.diff(yaw)))])


def yaw_jumps(yaw):
    """
    Count the steps between consecutive poses whose yaw, as given, jumps by more than pi.

    A step between two yaws both in [-pi, pi] (a quaternion's, atan2's range) is a wrap of
    that range and no jump: 3.1 to -3.1 is a turn of 0.08 rad, and the same pose either way.
    A jump of more than pi otherwise (yaw 0 then 4) says a turn that the shorter one
    contradicts: the follower takes the shorter (-2.28) and counts it.
    """
    yaw = np.asarray(yaw, dtype=float)
    if len(yaw) < 2:
        return 0
    step = np.abs(np.diff(yaw))
    in_range = np.abs(yaw) <= math.pi
    wrap = in_range[:-1] & in_range[1:]
    return int(np.sum((step > math.pi) & ~wrap))


def clean(points, stamps=None):
    """
    Check a path: (x, y, yaw) rows and their stamps (ns, or None) -> CleanPath.

    Raises PathError('not_finite') on a NaN or infinite value. The yaws are unwrapped along
    the shorter turn (a note 'yaw_jump' where a jump of more than pi said otherwise, see
    yaw_jumps). Drops a pose equal to the one before it (a note 'repeated_poses'); stamps
    that are not all non-zero and increasing make the path geometric (stamps None; a note
    'stamps_not_increasing' if some were set).
    """
    pts = np.array(points, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(pts)):
        bad = int(np.argmax(~np.all(np.isfinite(pts), axis=1)))
        raise PathError('not_finite', 'path pose %d is not finite: %s' % (bad, pts[bad]))
    notes = []
    jumps = yaw_jumps(pts[:, 2])
    if jumps:
        notes.append(Note('yaw_jump', 'path: the yaw jumps by more than pi between %d pairs '
                          'of consecutive poses: taken along the shorter turn' % jumps))
    pts[:, 2] = unwrap_yaw(pts[:, 2])
    if len(pts) > 1:
        same = np.all(np.abs(np.diff(pts, axis=0)) <= 1e-9, axis=1)
        if same.any():
            notes.append(Note('repeated_poses', 'path: %d poses repeat the one before; '
                              'dropped' % int(same.sum())))
            keep = np.concatenate([[True], ~same])
            pts = pts[keep]
            stamps = None if stamps is None else np.asarray(stamps)[keep]
    if stamps is not None:
        st = np.asarray(stamps, dtype=np.int64)
        if len(st) < 2 or not np.any(st != 0):
            stamps = None
        elif np.any(st == 0) or np.any(np.diff(st) <= 0):
            where = int(np.argmax((np.diff(st) <= 0) | (st[1:] == 0))) + 1
            notes.append(Note('stamps_not_increasing', 'path stamps do not all increase '
                              '(pose %d is not later than the one before): timed as a '
                              'geometric path' % where))
            stamps = None
        else:
            stamps = st
    return CleanPath(pts, stamps, notes)


def distinct(points, k):
    """Return the poses less those on the one before them (no length in (x, y, k yaw))."""
    q = np.array(points, dtype=float).reshape(-1, 3)
    q[:, 2] = unwrap_yaw(q[:, 2])
    step = np.diff(q, axis=0) * (1.0, 1.0, k)
    keep = np.concatenate([[True], np.linalg.norm(step, axis=1) > 1e-12])
    return q[keep]


def corners(points, k, resolution):
    """
    Return a bool per pose: a corner of the polyline (never the first or last pose).

    A vertex next to a segment longer than the resolution (in (x, y, k yaw)) whose turn is
    more than CORNER_TURN.
    """
    q = np.asarray(points, dtype=float)
    out = np.zeros(len(q), dtype=bool)
    if len(q) < 3:
        return out
    seg = np.diff(q, axis=0) * (1.0, 1.0, k)
    length = np.linalg.norm(seg, axis=1)
    u = seg / length[:, None]
    turn = np.arccos(np.clip(np.sum(u[:-1] * u[1:], axis=1), -1.0, 1.0))
    out[1:-1] = (np.maximum(length[:-1], length[1:]) > resolution * (1.0 + 1e-9)) & \
        (turn > CORNER_TURN)
    return out


def blend(points, k, resolution, corner_tolerance):
    """
    Blend the corners within corner_tolerance (see the module): (poses (m, 3), stop (m,)).

    stop marks the poses at which the base must be at rest: with corner_tolerance 0 every
    corner, else the reversals (and a corner whose segments leave no room for an arc).
    The arc lies in (x, y, k yaw), sampled at the resolution.
    """
    q = np.asarray(points, dtype=float)
    corner = corners(q, k, resolution)
    if corner_tolerance <= 0.0 or not corner.any():
        return q, corner
    metric = np.array([1.0, 1.0, k])
    seg = np.diff(q, axis=0) * metric
    length = np.linalg.norm(seg, axis=1)
    u = seg / length[:, None]
    budget = 0.5 * length  # each segment lends at most half of itself to either end
    out, stop = [q[0]], [False]
    for i in range(1, len(q) - 1):
        a, b = u[i - 1], u[i]
        th = math.acos(min(1.0, max(-1.0, float(a @ b))))
        if not corner[i] or th >= math.pi - _COLLINEAR:
            out.append(q[i])
            stop.append(bool(corner[i]))
            continue
        half = 0.5 * th
        # the arc whose midpoint is corner_tolerance from the vertex: radius r, tangent
        # points d = r tan(half) from the vertex, each within half of its segment
        r = corner_tolerance / (1.0 / math.cos(half) - 1.0)
        d = min(r * math.tan(half), budget[i - 1], budget[i])
        r = d / math.tan(half)
        pv = q[i] * metric
        start, end = pv - d * a, pv + d * b
        toward = b - a
        centre = pv + (r / math.cos(half)) * toward / np.linalg.norm(toward)
        e0, e1 = start - centre, end - centre
        n = max(2, int(math.ceil(th * r / resolution)) + 1)
        for f in np.linspace(0.0, 1.0, n):  # along the circle from e0 to e1
            p = (math.sin((1.0 - f) * th) * e0 + math.sin(f * th) * e1) / math.sin(th)
            out.append((centre + p) / metric)
            stop.append(False)
    out.append(q[-1])
    stop.append(False)
    pts, stop = np.array(out), np.array(stop)
    step = np.linalg.norm(np.diff(pts, axis=0) * metric, axis=1)
    keep = np.concatenate([[True], step > 1e-12])
    return pts[keep], stop[keep]


class Grid:
    """
    The path cut to the resolution: nodes s, poses q, tangents q', curvatures q'', corners.

    stop: the nodes at which the base must be at rest (the corners, see the module);
    points: the poses it was cut from.
    """

    def __init__(self, points, k, resolution, times=None, corner_tolerance=0.0):
        q = np.array(points, dtype=float).reshape(-1, 3)
        q[:, 2] = unwrap_yaw(q[:, 2])
        self.points = q.copy()   # the poses it was made of
        if times is None:  # a timed path keeps its own timing: it has no corners to stop at
            q, stop = blend(q, k, resolution, corner_tolerance)
        else:
            stop = np.zeros(len(q), dtype=bool)
        metric = np.array([1.0, 1.0, k])
        seg = np.diff(q, axis=0)
        length = np.linalg.norm(seg * metric, axis=1)
        # a segment from rest to rest (the path's ends and its stops: a short path, a jog
        # between two corners) in two pieces at least: a node between, where it may move
        rest = np.asarray(stop, dtype=bool).copy()
        rest[[0, -1]] = True
        fewest = np.where(rest[:-1] & rest[1:], 2, 1)
        pieces = np.maximum(fewest, np.ceil(length / resolution - 1e-9)).astype(int)
        start = np.repeat(np.arange(len(seg)), pieces)
        frac = np.concatenate([np.arange(n) / n for n in pieces])
        self.q = np.vstack([q[start] + frac[:, None] * seg[start], q[-1:]])
        self.times = None
        if times is not None:
            t = np.asarray(times, dtype=float)
            self.times = np.concatenate([t[start] + frac * np.diff(t)[start], t[-1:]])
        ds = np.linalg.norm(np.diff(self.q, axis=0) * metric, axis=1)
        self.ds = ds
        self.s = np.concatenate([[0.0], np.cumsum(ds)])
        d = np.diff(self.q, axis=0) / ds[:, None]                 # segment directions
        n = len(self.q)
        dq, ddq = d[np.minimum(np.arange(n), n - 2)].copy(), np.zeros((n, 3))
        self.stop = np.zeros(n, dtype=bool)
        if len(seg) > 1:
            # at the given poses the turn between their segments, taken over half of each
            # (at most half a resolution): q' the mean direction, q'' the turn over that
            vertex = np.cumsum(pieces)[:-1]
            u = seg / length[:, None]
            w = np.minimum(length, resolution)
            span = w[:-1] + w[1:]
            dq[vertex] = (w[:-1, None] * u[:-1] + w[1:, None] * u[1:]) / span[:, None]
            ddq[vertex] = 2.0 * (u[1:] - u[:-1]) / span[:, None]
            at = vertex[stop[1:-1]]
            self.stop[at] = True
            dq[at] = d[at]       # a corner: left along the next segment, from rest
            ddq[at] = 0.0
        self.d, self.dq, self.ddq = d, dq, ddq
        self.k = float(k)
        self.length = float(self.s[-1])
