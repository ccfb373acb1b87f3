"""Errors and warnings about what the user gave us (files, keys, options).

:class:`InputError` is the one exception type for bad input.  Its message is
a single line meant for the user, starting with the file it is about and
naming the row / column / key and the problem, e.g.::

    car.toml: suspension.stiffness_N_per_mm.front: must be > 0, got -3
    steps.csv: row 17, column FL_mm: not a finite number: 'nan'

The command line maps it to exit status 2 (CONTRACT section 3) and prints the
message without a traceback.  It derives from :class:`ValueError` so library
users who catch ``ValueError`` keep working.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input; ``str(err)`` is a one-line message naming file, location and problem."""


class InputWarning(UserWarning):
    """Input accepted, but something was ignored or looks suspicious (e.g. extra CSV columns)."""
