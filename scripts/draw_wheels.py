#!/usr/bin/env python3
"""
Draw the base from above: frame, wheel numbers and joint names, rollers, a and b, signs.

    python3 scripts/draw_wheels.py [--output docs/wheels.png]

Frame: ROS base_link (REP 103), x forward (up the page), y left, z out of the page, yaw
counter-clockwise. Everything drawn comes from the package: the geometry and the joint names
are the schema's defaults (mecanum_base/core/params.py); the rollers come from the inverse
kinematics J (mecanum_base/core/kinematics.py, paper eq. 4-7 mapped to ROS). Wheel i at (x_i, y_i)
takes w_i = (vx + s_i vy + (s_i x_i - y_i) wz) / r: the roller touching the floor lets the
wheel slide freely across its own axis, which lies along (1, s_i), with s_i = r J[i][1]. The
script checks that J's rotation column agrees with these positions, so the figure cannot
drift from the kinematics. Needs matplotlib.
"""

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from mecanum_base.core.kinematics import MecanumKinematics  # noqa: E402
from mecanum_base.core.params import BY_NAME  # noqa: E402

NAMES = ('front-right', 'front-left', 'rear-left', 'rear-right')


def wheels():
    """Return per wheel (number, name, joint, x, y, s) in the ROS frame, checked against J."""
    r = BY_NAME['wheel_radius'].default
    a = BY_NAME['half_track_width'].default
    b = BY_NAME['half_wheelbase'].default
    joints = BY_NAME['wheel_joint_names'].default
    J = MecanumKinematics(r, a, b).J * r
    # wheel order: 1 front-right, 2 front-left, 3 rear-left, 4 rear-right
    positions = [(b, -a), (b, a), (-b, a), (-b, -a)]
    out = []
    for i, ((x, y), row) in enumerate(zip(positions, J)):
        s = row[1]
        assert row[0] == 1.0 and abs(s) == 1.0, row
        assert math.isclose(row[2], s * x - y), (i, row, x, y)  # J's rotation column
        out.append((i + 1, NAMES[i], joints[i], x, y, s))
    return out, a, b, r


def draw(path):
    """Draw the figure into path (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, Rectangle

    ws, a, b, r = wheels()
    # Page coordinates: u = -y (right on the page), v = x (up the page).
    fig, ax = plt.subplots(figsize=(8.4, 7.6), dpi=110)
    ax.set_aspect('equal')
    ax.axis('off')
    wheel_len, wheel_w = 2.0 * r * 1.6, 0.07  # drawn size of a wheel [m]

    def arrow(p, q, color, lw=2.0, style='-|>', ls='-', ms=14):
        ax.add_patch(FancyArrowPatch(p, q, arrowstyle=style, mutation_scale=ms, color=color,
                                     lw=lw, linestyle=ls, shrinkA=0, shrinkB=0))

    # body
    ax.add_patch(Rectangle((-a + 0.05, -b - 0.06), 2 * a - 0.1, 2 * b + 0.12, fill=True,
                           fc='#f2f2f2', ec='#555555', lw=1.5))
    ax.text(0.0, b + 0.17, 'FRONT', ha='center', va='bottom', fontsize=12, weight='bold')
    for n, name, joint, x, y, s in ws:
        u, v = -y, x
        ax.add_patch(Rectangle((u - wheel_w / 2, v - wheel_len / 2), wheel_w, wheel_len,
                               fc='#d9d9d9', ec='black', lw=1.5, zorder=3))
        # rollers touching the floor: axes along (x, y) = (1, s) -> page (-s, 1)
        du, dv = -s / math.sqrt(2.0), 1.0 / math.sqrt(2.0)
        half = 0.03
        for k in (-0.055, -0.028, 0.0, 0.028, 0.055):
            ax.plot([u - du * half, u + du * half], [v + k - dv * half, v + k + dv * half],
                    color='#1f4e9c', lw=3.0, solid_capstyle='round', zorder=4)
        # positive wheel speed: this wheel alone pushes the robot forward (+x)
        side = 1.0 if u > 0 else -1.0
        x0 = u + side * 0.075
        arrow((x0, v - 0.05), (x0, v + 0.06), '#c0392b', lw=2.5)
        ax.text(x0 + side * 0.015, v + 0.005, '+w%d' % n, color='#c0392b', fontsize=11,
                ha='left' if side > 0 else 'right', va='center', weight='bold')
        # the way the robot is pushed when this wheel alone turns +: along its roller axis
        arrow((u, v), (u + du * 0.11, v + dv * 0.11), '#1f4e9c', lw=1.2, ls='--', ms=10)
        front = v > 0  # labels outside the body: above the front wheels, below the rear
        ax.text(u, v + (1 if front else -1) * (wheel_len / 2 + 0.015),
                '%d  %s\n%s' % (n, name, joint), ha='center',
                va='bottom' if front else 'top', fontsize=9.5, zorder=5)
        ax.text(u, v, str(n), ha='center', va='center', fontsize=9, weight='bold', zorder=6,
                bbox={'boxstyle': 'circle', 'fc': 'white', 'ec': 'black', 'lw': 0.8,
                      'pad': 0.2})

    # base_link frame at the centre
    arrow((0, 0), (0, 0.13), '#d62728', lw=2.5)
    arrow((0, 0), (-0.13, 0), '#2ca02c', lw=2.5)
    ax.text(0.012, 0.13, 'x', color='#d62728', fontsize=13, weight='bold', va='center')
    ax.text(-0.13, 0.018, 'y', color='#2ca02c', fontsize=13, weight='bold', ha='center')
    ax.plot([0], [0], 'o', color='black', ms=5)
    ax.text(0.0, -0.025, 'base_link\n(z up, out of the page)', fontsize=9, va='top',
            ha='center')
    ax.annotate('', xy=(0.0, 0.06), xytext=(0.06, 0.0),
                arrowprops={'arrowstyle': '-|>', 'color': '#7f3fbf', 'lw': 1.3,
                            'connectionstyle': 'arc3,rad=0.45'})
    ax.text(0.055, 0.055, '+wz', color='#7f3fbf', fontsize=10)

    # a and b, between the wheel centres and the centre lines
    yb = -b - 0.16
    arrow((0, yb), (a, yb), 'black', lw=1.0, style='<|-|>', ms=10)
    ax.text(a / 2, yb - 0.012, 'a = %g m (half track width)' % a, ha='center', va='top',
            fontsize=10)
    xb = a + 0.2
    arrow((xb, 0), (xb, b), 'black', lw=1.0, style='<|-|>', ms=10)
    ax.text(xb + 0.012, b / 2, 'b = %g m\n(half wheelbase)' % b, ha='left', va='center',
            fontsize=10)
    for u0, v0, u1, v1 in ((0, 0, 0, yb), (a, -b, a, yb), (a, 0, xb, 0), (a, b, xb, b)):
        ax.plot([u0, u1], [v0, v1], color='#999999', lw=0.7, ls=':')

    ax.set_xlim(-a - 0.33, a + 0.42)
    ax.set_ylim(-b - 0.3, b + 0.22)
    ax.set_title('mecanum_base seen from above (wheel order 1-4; r = %g m)' % r, fontsize=12)
    legend = ('solid blue: the rollers touching the floor (O-configuration)\n'
              'dashed blue: the way one wheel alone pushes the robot when it turns +\n'
              'red: +w, the positive wheel speed, alone pushes the robot forward\n'
              'w1 = (vx + vy + k wz)/r, w2 = (vx - vy - k wz)/r, w3 = (vx + vy - k wz)/r, '
              'w4 = (vx - vy + k wz)/r, k = a + b')
    ax.text(0.05, yb - 0.07, legend, ha='center', va='top', fontsize=8.5)
    fig.savefig(path, bbox_inches='tight')
    plt.close(fig)


def main(argv=None):
    """Parse the command line and draw."""
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--output', default=os.path.join(here, '..', 'docs', 'wheels.png'))
    args = parser.parse_args(argv)
    draw(args.output)
    print('wrote %s' % os.path.normpath(args.output))


if __name__ == '__main__':
    main()
