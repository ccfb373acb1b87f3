"""Ride metrics over the variants of a study, the comfort-vs-road-holding plot, tuning objectives.

For a parametric study (:mod:`gqcar.study`) the variants' cars go through
:func:`gqcar.ride.ride_batch` (:func:`ride_variants`: one jitted, vmapped call per
chunk of :data:`RIDE_CHUNK` variants, one compilation); :func:`ride_columns`
flattens the result into one column per metric, corner and speed, and
:func:`plot_comfort_vs_road_holding` draws each variant as a point: the worst
corner's W_k-weighted acceleration against the worst corner's dynamic tyre
load relative to the static one (down-left is better on both counts).

For damper tuning, :func:`ride_terms` gives the comfort and road-holding
numbers as traceable functions of the new-suspension damping (so ``jax.grad``
and a constrained optimiser can use them) and :func:`ride_objective` a
penalised scalar objective.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from expfit import numerics
from gqcar.corners import CORNERS
from gqcar.plots import style
from gqcar.ride.metrics import DEFAULT_N_POINTS, RideResult, RoadSpec, ride_batch, ride_function

__all__ = [
    "RIDE_CHUNK",
    "RIDE_COLUMN_METRICS",
    "plot_comfort_vs_road_holding",
    "ride_columns",
    "ride_objective",
    "ride_terms",
    "ride_variants",
    "speed_tag",
]

RIDE_CHUNK = 32
"""Variants per :func:`gqcar.ride.ride_batch` call in :func:`ride_variants`.

The kernel holds a few (variants, speeds, frequencies, 4, 4) complex arrays;
32 variants x 3 speeds x 2001 points keeps each near 50 MB."""

RIDE_COLUMN_METRICS = ("a_w_rms_mps2", "tyre_load_rms_N", "tyre_load_rel", "travel_rms_m")
"""Per-corner metrics of :func:`ride_columns`, in column order."""

MAX_LABELS = 12
"""Points labelled in :func:`plot_comfort_vs_road_holding` (evenly picked, baseline first)."""


def speed_tag(v_mps: float) -> str:
    """The speed part of a column name: ``20`` -> ``"v20"``, ``12.5`` -> ``"v12.5"`` (m/s)."""
    return f"v{float(v_mps):g}"


def ride_variants(
    model,
    cars: Sequence,
    speeds_mps,
    road=None,
    *,
    n_points: int | None = None,
    chunk: int | None = None,
    progress: Callable[[int, int], None] | None = None,
):
    """:func:`gqcar.ride.ride_batch` over many variants in chunks; RMS only.

    ``chunk`` defaults to :data:`RIDE_CHUNK`.  The chunks have one shape (the last
    is padded with copies of its last car), so the kernel compiles once.  The
    returned :class:`~gqcar.ride.RideResult` has ``psd == {}``: the PSDs of every
    variant would need N x speeds x points x 4 x 10 numbers; run
    :func:`gqcar.ride.ride` on one variant's car for its PSDs.  ``progress(done, N)``
    after each chunk.
    """
    cars = list(cars)
    road = road or RoadSpec()
    n_points = DEFAULT_N_POINTS if n_points is None else int(n_points)
    N = len(cars)
    size = min(int(RIDE_CHUNK if chunk is None else chunk), N)
    parts = []
    for start in range(0, N, size):
        block = cars[start : start + size]
        n_real = len(block)
        block = block + [block[-1]] * (size - n_real)
        r = ride_batch(model, block, speeds_mps, road, geometry=cars[0].geometry, n_points=n_points)
        parts.append((r, n_real))
        if progress is not None:
            progress(start + n_real, N)
    first = parts[0][0]

    def cat(get):
        return np.concatenate([get(r)[:n] for r, n in parts])

    rms = {
        tag: {m: cat(lambda r, tag=tag, m=m: r.rms[tag][m]) for m in first.rms[tag]}
        for tag in first.rms
    }
    return RideResult(
        speeds_mps=first.speeds_mps,
        n_cycles_per_m=first.n_cycles_per_m,
        freq_hz=first.freq_hz,
        rms=rms,
        psd={},
        static_tyre_load_N=cat(lambda r: r.static_tyre_load_N),
        sprung_mass_kg=cat(lambda r: r.sprung_mass_kg),
        mass=first.mass,
        road=road,
        geometry=first.geometry,
        info={**first.info, "chunk": size, "psd": "not kept for studies"},
    )


def ride_columns(result, model: str = "generalized", prefix: str | None = None) -> dict:
    """``{"a_w_rms_mps2.FL.v20": (N,), ...}``: one column per metric, corner and speed.

    Per corner (:data:`RIDE_COLUMN_METRICS`): ``a_w_rms_mps2`` (ISO 2631-1 W_k
    weighted body acceleration at B_i), ``tyre_load_rms_N`` (dynamic tyre load),
    ``tyre_load_rel`` (dynamic RMS / static tyre load), ``travel_rms_m``
    (suspension travel); per speed the worst corner's ``a_w_max_mps2.v..`` and
    ``tyre_load_rel_max.v..``.  ``prefix`` defaults to ``""`` for the generalized
    model and ``"quarter_car."`` for the classic quarter car.
    """
    if prefix is None:
        prefix = "" if model == "generalized" else f"{model}."
    rel = result.relative_tyre_load(model)
    data = {
        "a_w_rms_mps2": result.rms[model]["a_w_rms_mps2"],
        "tyre_load_rms_N": result.rms[model]["tyre_load_rms_N"],
        "tyre_load_rel": rel,
        "travel_rms_m": result.rms[model]["travel_rms_m"],
    }
    cols: dict[str, np.ndarray] = {}
    for k, v in enumerate(result.speeds_mps):
        tag = speed_tag(v)
        for name in RIDE_COLUMN_METRICS:
            for i, c in enumerate(CORNERS):
                cols[f"{prefix}{name}.{c}.{tag}"] = data[name][:, k, i]
        cols[f"{prefix}a_w_max_mps2.{tag}"] = data["a_w_rms_mps2"][:, k].max(axis=1)
        cols[f"{prefix}tyre_load_rel_max.{tag}"] = rel[:, k].max(axis=1)
    return cols


def plot_comfort_vs_road_holding(
    result, labels, path=None, model: str = "generalized", max_labels: int = MAX_LABELS
):
    """Each variant a point per speed: worst-corner a_w against worst-corner tyre-load ratio.

    ``labels[n]`` names variant n (the first, the baseline, is drawn as a star); at
    most ``max_labels`` variants are labelled (at every speed), evenly picked.
    Returns the :class:`~matplotlib.figure.Figure`, or writes it to ``path``.
    """
    fig, axes = style.subplots(1, 1)
    ax = axes[0, 0]
    a = result.rms[model]["a_w_rms_mps2"].max(axis=2)  # (N, V)
    r = result.relative_tyre_load(model).max(axis=2)
    N = a.shape[0]
    markers = "osD^v<>ph"
    for k, v in enumerate(result.speeds_mps):
        sc = ax.scatter(r[:, k], a[:, k], marker=markers[k % len(markers)], label=f"{v:g} m/s")
        ax.scatter(
            r[0, k], a[0, k], marker="*", s=90, color=sc.get_facecolor()[0], edgecolor="k", lw=0.6
        )
    pick = np.unique(np.round(np.linspace(0, N - 1, min(N, max_labels))).astype(int))
    for k in range(r.shape[1]):
        for n in pick:
            ax.annotate(
                str(labels[n]),
                (r[n, k], a[n, k]),
                fontsize=6,
                xytext=(3, 3),
                textcoords="offset points",
            )
    ax.set_xlabel("dynamic tyre load RMS / static (worst corner)")
    ax.set_ylabel("a_w RMS, W_k (worst corner) [m/s^2]")
    ax.legend(fontsize=7, title="star: baseline", title_fontsize=7)
    shown = "" if pick.size == N else f"; {pick.size} of {N} labelled"
    ax.set_title(
        f"comfort vs road holding ({model}); ISO 8608 class {result.road.road_class}, "
        f"{result.road.coherence.value} tracks{shown}",
        fontsize=9,
    )
    return fig if path is None else style.savefig(fig, path)


def ride_terms(model, car, speeds_mps, road=None, *, n_points: int = 801):
    """Traceable ``(comfort, road_holding)`` of the new-suspension damping, for tuning.

    ``comfort(c_new)``: the RMS over speeds and corners of the generalized model's
    W_k-weighted body acceleration RMS, m/s^2 (``sqrt(mean a_w^2)``);
    ``road_holding(c_new)``: (V, 4) dynamic tyre load RMS / static tyre load per
    speed and corner.  ``c_new`` is the (4,) new-suspension damping in N s/m (all
    else as in ``car``, whose ``[geometry]`` places the wheels).  Both are plain
    ``jax.numpy`` functions of :func:`gqcar.ride.metrics.ride_function`: wrap them in
    ``jax.jit`` / ``jax.grad`` / ``jax.jacfwd`` and call them inside
    ``expfit.numerics()``.  The default ``n_points`` is coarser than
    :func:`gqcar.ride.ride`'s for speed inside an optimiser (the rule's error is
    ``O(h^2)``, :mod:`gqcar.ride.metrics`); report the tuned car with ``ride``.
    """
    f = ride_function(model, car.geometry, speeds_mps, road or RoadSpec(), n_points)
    p0 = car.corner_arrays()

    def evaluate(c_new):
        rms, static = f(p0._replace(c_new=jnp.asarray(c_new)))
        return rms["generalized"], static

    def comfort(c_new):
        g, _ = evaluate(c_new)
        return jnp.sqrt(jnp.mean(g["a_w"] ** 2))

    def road_holding(c_new):
        g, static = evaluate(c_new)
        return g["tyre_load"] / static

    return comfort, road_holding


def ride_objective(
    model,
    car,
    speeds_mps,
    road=None,
    *,
    tyre_load_rel_max: float = 0.5,
    penalty: float = 100.0,
    n_points: int = 801,
):
    """A jitted ``J(c_new) -> float`` for damper tuning, with its gradient ``dJ``.

    ``J = mean_{speeds, corners} a_w^2 / a0^2 + penalty * sum relu(r - r_max)^2``,
    ``a_w`` the generalized model's W_k-weighted body acceleration RMS, ``r`` the
    dynamic tyre load RMS over the static load per corner and speed, ``a0`` the
    baseline's RMS ``a_w`` over speeds and corners (so J = 1 at ``car``'s dampers
    when the constraint holds).  ``c_new`` is the (4,) new-suspension damping in
    N s/m (all else as in ``car``).  The penalty moves the optimum past the limit
    by ``O(1/penalty)``; for the constrained optimum itself give :func:`ride_terms`
    to a constrained solver.  Returns ``(J, dJ)``, both jitted; call them inside
    ``expfit.numerics()``.
    """
    comfort, road_holding = ride_terms(model, car, speeds_mps, road, n_points=n_points)
    with numerics():
        a0 = float(jax.jit(comfort)(jnp.asarray(car.corner_arrays().c_new)))

    def J(c_new):
        excess = jnp.maximum(road_holding(c_new) - tyre_load_rel_max, 0.0)
        return (comfort(c_new) / a0) ** 2 + penalty * jnp.sum(excess**2)

    return jax.jit(J), jax.jit(jax.grad(J))
