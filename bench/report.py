"""What every benchmark shares: its results file's opening lines, one subscription's dispatch."""

import os
import time


def header(title, command):
    """Return the first lines of a results file, as a list of markdown lines."""
    return [
        '# ' + title,
        '',
        'Produced by `%s` on %s (%d cores), %s.' % (
            command, os.uname().machine, os.cpu_count(), time.strftime('%Y-%m-%d')),
    ]


class Dispatch:
    """
    One subscription's callback: each message to the callables in `to`.

    A benchmark subscribes once and changes `to` between its runs: destroying a
    subscription while the executor spins is a race.
    """

    def __init__(self):
        self.to = []

    def __call__(self, msg):
        for f in self.to:
            f(msg)
