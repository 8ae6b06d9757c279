"""The opening lines every benchmark's results file has: title, command, machine, date."""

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
