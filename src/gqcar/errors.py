"""Errors and warnings about what the user gave us (files, keys, options).

:class:`InputError` is the one exception type for bad input.  Its message is
a single line meant for the user, starting with the file it is about and
naming the row / column / key and the problem, e.g.::

    car.toml: suspension.stiffness_N_per_mm.front: must be > 0, got -3
    steps.csv: row 17, column FL_mm: not a finite number: 'nan'

The command line maps it to exit status 2 (``docs/formats.md``, exit codes)
and prints the message without a traceback.  It derives from
:class:`ValueError` so library users who catch ``ValueError`` keep working.

:class:`ImplausibleInputError` is the subtype for values that are well formed
but physically impossible for a car, almost always a unit mistake (a rate in
N/m under a ``_N_per_mm`` key, displacements in metres under ``_mm``
headers); its message carries the numbers and the likely mistake.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class InputError(ValueError):
    """Bad user input; ``str(err)`` is a one-line message naming file, location and problem."""


class ImplausibleInputError(InputError):
    """Well-formed input whose numbers no car can have (most likely a unit mistake)."""


class InputWarning(UserWarning):
    """Input accepted, but something was ignored or looks suspicious (e.g. extra CSV columns)."""


@dataclass(frozen=True)
class InputNote:
    """Input accepted, with something worth telling the user: a typed note, returned as data.

    Readers return these (e.g. ``StepTests.notes``) instead of emitting warnings;
    the command line prints ``str(note)``, library code branches on ``kind``
    (an enum member of the reader that made it), never on the text.

    Attributes:
        kind: what happened, an enum member (e.g. ``CsvNote.EXTRA_COLUMNS``).
        source: the file (or other input) it is about.
        text: the one-line explanation, made from the data when the note is made.
        row: the file's line number it refers to, where there is one.
    """

    kind: Enum
    source: str
    text: str
    row: int | None = None

    def __str__(self) -> str:
        where = f"{self.source}: row {self.row}: " if self.row is not None else f"{self.source}: "
        return where + self.text
