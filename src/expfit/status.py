"""Diagnostics as data: the solver's stopping status and the flags raised on a fit.

Both are enums whose members carry their message (in the style of optimistix'
``RESULTS``).  Code decides by member, never by text: :func:`expfit.fit` with
``n_pairs="auto"`` rejects an order whose :attr:`FitResult.flags
<expfit.FitResult.flags>` hold a disqualifying flag, and the human-readable
``FitResult.warnings`` are made from the flags and their numbers.  JSON keeps
the member *name* (a stable string); rewording a message changes nothing that
a program reads.
"""

from __future__ import annotations

import enum


class SolverStatus(enum.IntEnum):
    """Why the nonlinear solver stopped.  ``int(status)`` is the code used inside JAX."""

    RUNNING = 0, "running"
    FTOL = 1, "converged: relative cost reduction below ftol"
    XTOL = 2, "converged: relative step below xtol"
    GTOL = 3, "converged: scaled gradient below gtol"
    EXACT_FIT = 4, "converged: residual at the round-off floor (exact fit)"
    MAX_ITERATIONS = 5, "stopped: maximum number of iterations reached"
    NONFINITE = 6, "failed: non-finite residual"

    message: str

    def __new__(cls, value: int, message: str) -> SolverStatus:
        obj = int.__new__(cls, value)
        obj._value_ = value
        obj.message = message
        return obj

    @property
    def converged(self) -> bool:
        return self in _CONVERGED

    @classmethod
    def parse(cls, value: object) -> SolverStatus:
        """From a member, its name (JSON) or its integer code (format /1 files)."""
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            try:
                return cls[value]
            except KeyError:
                raise ValueError(f"unknown solver status {value!r}") from None
        return cls(int(value))  # type: ignore[arg-type]


_CONVERGED = frozenset(
    {SolverStatus.FTOL, SolverStatus.XTOL, SolverStatus.GTOL, SolverStatus.EXACT_FIT}
)
CONVERGED_CODES = tuple(int(s) for s in sorted(_CONVERGED))
"""Integer codes of the converged statuses (for use inside jitted code)."""


class FitFlag(enum.Enum):
    """A doubt about a fit.  ``disqualifying`` flags make an order inadmissible.

    The disqualifying ones all mean "more pairs than the data support" (or no
    solution at all); they are what ``n_pairs="auto"`` rejects, and a
    fixed-order fit that carries one has ``FitResult.admissible == False``.
    """

    NOT_CONVERGED = "not_converged", True, "the solver did not converge"
    RANK_DEFICIENT = "rank_deficient", True, "rank-deficient Jacobian"
    OMEGA_AT_NYQUIST = "omega_at_nyquist", True, "a frequency at the Nyquist bound"
    OMEGA_AT_ZERO = "omega_at_zero", True, "a frequency at the lower bound 0"
    SIGMA_AT_ZERO = "sigma_at_zero", True, "a decay rate at the lower bound 0"
    DECAY_UNRESOLVED = (
        "decay_unresolved",
        True,
        "a decay rate beyond what the sampling resolves (spurious pair)",
    )
    POORLY_DETERMINED = (
        "poorly_determined",
        True,
        "a pair with a standard error above half its value",
    )
    COINCIDENT_PAIRS = "coincident_pairs", True, "two coinciding pairs"
    POOR_FIT = "poor_fit", False, "a channel fits poorly"
    START_PADDED = "start_padded", False, "the initial estimate found fewer pairs than asked"
    RANK_ONE_REJECTED = (
        "rank_one_rejected",
        False,
        "rank-one residues were asked for, but the data reject them: free residues kept",
    )

    disqualifying: bool
    summary: str

    def __new__(cls, value: str, disqualifying: bool, summary: str) -> FitFlag:
        obj = object.__new__(cls)
        obj._value_ = value
        obj.disqualifying = disqualifying
        obj.summary = summary
        return obj


class _Option(enum.Enum):
    """An option of :func:`expfit.fit` given as a member or its string value."""

    @classmethod
    def parse(cls, value: object):
        """From a member or its value; a ValueError naming the option otherwise."""
        if isinstance(value, cls):
            return value
        try:
            return cls(value)
        except ValueError:
            raise ValueError(
                f"{cls._option_name()} must be one of {', '.join(repr(m.value) for m in cls)}, "
                f"got {value!r}"
            ) from None


class ResidualPairs(_Option):
    """Whether ``n_pairs="auto"`` may admit an order with *residual pairs*.

    A residual pair (:func:`expfit.diagnostics.residual_pairs`) sits at
    omega ~ 0, at omega ~ pi/T or decays faster than the sampling resolves:
    not a mode of the band but the sampled trace of modes above it (aliased
    modes, the transient of fast ones).  ``REJECT`` (default) treats it like
    any pair at a bound, as a sign of too many pairs; ``ADMIT`` accepts it
    when it is well determined (:func:`expfit.order.admissible_with_residual_pairs`).
    """

    REJECT = "reject"
    ADMIT = "admit"

    @staticmethod
    def _option_name() -> str:
        return "residual_pairs"


class ResidueModel(_Option):
    """How the residues of a pair are shared over channels (:mod:`expfit.rank_one`).

    ``FREE``: every coefficient row its own residue (eq. 4-5, linear, eliminated
    by variable projection).  ``RANK_ONE``: per pair a symmetric rank-one residue
    matrix over the channels' (response, input) points, ``psi_k[o] psi_k[i]``:
    the modal model of a reciprocal system with collocated inputs and distinct
    poles.
    """

    FREE = "free"
    RANK_ONE = "rank_one"

    @staticmethod
    def _option_name() -> str:
        return "residues"
