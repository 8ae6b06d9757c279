"""
The lane a test runs in: `scripts/test --fast` (a quick look) or the whole suite.

The fast lane draws a quarter of each property test's examples (at least 10); the whole
suite draws them all. Set by scripts/test (MECANUM_TEST_LANE=fast).
"""

import os

FAST = os.environ.get('MECANUM_TEST_LANE') == 'fast'


def examples(n):
    """Give the examples a property test draws in this lane: n, or a quarter in the fast one."""
    return max(10, n // 4) if FAST else n
