"""
The floor under the wheels: friction_coefficient everywhere but in patches. Pure numpy.

`floor_patches` is a flat list of rectangles in the base's world frame (its ground_truth's,
odom), five numbers each: [x0, y0, x1, y1, mu, ...], x0 < x1 and y0 < y1. A point takes
the mu of the last patch that holds it (a later one painted over an earlier one), a patch
holding x0 <= x < x1 and y0 <= y < y1; any other point the floor's, friction_coefficient.
Each wheel's contact (its point under the axle, `points` in base_link) takes the mu under
it (FloorContact.set_friction), looked up from the true pose before every physics step.
"""

from dataclasses import dataclass
import math

from mecanum_base.core.params import floor_rectangles
import numpy as np

FIELDS = 5          # x0, y0, x1, y1, mu


@dataclass(frozen=True)
class Floor:
    """The floor's mu: `default` but in `patches` ((P, 5): x0, y0, x1, y1, mu; later wins)."""

    default: float
    patches: np.ndarray

    @classmethod
    def of(cls, friction_coefficient, floor_patches):
        """Return the floor of the schema's values; ValueError with the reason if refused."""
        why = floor_rectangles(floor_patches)
        if why is not None:
            raise ValueError('floor_patches %s' % why)
        return cls(float(friction_coefficient),
                   np.asarray(list(floor_patches), dtype=float).reshape(-1, FIELDS))

    def __len__(self):
        return len(self.patches)

    def mu_at(self, x, y):
        """Return the mu under each point (x, y arrays of one shape, world frame)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        mu = np.full(np.broadcast(x, y).shape, self.default)
        for x0, y0, x1, y1, m in self.patches:
            mu = np.where((x0 <= x) & (x < x1) & (y0 <= y) & (y < y1), m, mu)
        return mu

    def under(self, points, x, y, yaw):
        """Return the mu under each body point ((n, 2) in base_link) at the pose (x, y, yaw)."""
        c, s = math.cos(yaw), math.sin(yaw)
        px, py = points[:, 0], points[:, 1]
        return self.mu_at(x + c * px - s * py, y + s * px + c * py)
