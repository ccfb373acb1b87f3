"""Ride metrics as study columns and the comfort-vs-road-holding plot over variants.

For a parametric study (:mod:`gqcar.study`) the variants' cars go through
:func:`gqcar.ride.ride_batch` in one call; :func:`ride_columns` flattens the
result into one column per metric, corner and speed, and
:func:`plot_comfort_vs_road_holding` draws each variant as a point: the worst
corner's W_k-weighted acceleration against the worst corner's dynamic tyre
load relative to the static one (down-left is better on both counts).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gqcar.corners import CORNERS
from gqcar.plots import style

__all__ = ["plot_comfort_vs_road_holding", "ride_columns", "ride_objective"]

_COLUMNS = (("a_w_rms_mps2", 1.0), ("tyre_load_rel", 1.0), ("travel_rms_m", 1.0))


def ride_columns(result, model: str = "generalized") -> dict[str, np.ndarray]:
    """``{"a_w_rms_mps2.FL.v20": (N,), ...}``: one column per metric, corner and speed.

    Metrics: ``a_w_rms_mps2``, ``tyre_load_rel`` (dynamic RMS / static), ``travel_rms_m``;
    plus ``a_w_max_mps2.v..`` and ``tyre_load_rel_max.v..`` (worst corner).
    """
    rel = result.relative_tyre_load(model)
    data = {
        "a_w_rms_mps2": result.rms[model]["a_w_rms_mps2"],
        "tyre_load_rel": rel,
        "travel_rms_m": result.rms[model]["travel_rms_m"],
    }
    cols: dict[str, np.ndarray] = {}
    for k, v in enumerate(result.speeds_mps):
        tag = f"v{v:g}"
        for name, arr in data.items():
            for i, c in enumerate(CORNERS):
                cols[f"{name}.{c}.{tag}"] = arr[:, k, i]
        cols[f"a_w_max_mps2.{tag}"] = data["a_w_rms_mps2"][:, k].max(axis=1)
        cols[f"tyre_load_rel_max.{tag}"] = rel[:, k].max(axis=1)
    return cols


def plot_comfort_vs_road_holding(result, labels, path=None, model: str = "generalized"):
    """Each variant a point per speed: worst-corner a_w against worst-corner tyre-load ratio."""
    fig, axes = style.subplots(1, 1)
    ax = axes[0, 0]
    a = result.rms[model]["a_w_rms_mps2"].max(axis=2)  # (N, V)
    r = result.relative_tyre_load(model).max(axis=2)
    markers = "osD^v<>p*h"
    for k, v in enumerate(result.speeds_mps):
        ax.scatter(r[:, k], a[:, k], marker=markers[k % len(markers)], label=f"{v:g} m/s")
        ax.plot(r[:, k], a[:, k], lw=0.5, color="0.6")
    for n, lab in enumerate(labels):
        ax.annotate(
            str(lab), (r[n, 0], a[n, 0]), fontsize=6, xytext=(3, 3), textcoords="offset points"
        )
    ax.set_xlabel("dynamic tyre load RMS / static (worst corner)")
    ax.set_ylabel("a_w RMS, W_k (worst corner) [m/s^2]")
    ax.legend(fontsize=7)
    ax.set_title(
        f"comfort vs road holding; ISO 8608 class {result.road.road_class}, "
        f"{result.road.coherence.value} tracks",
        fontsize=9,
    )
    return fig if path is None else style.savefig(fig, path)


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
    baseline's mean ``a_w`` (so J = 1 at ``car``'s dampers when the constraint
    holds).  ``c_new`` is the (4,) new-suspension damping in N s/m (all else as
    in ``car``).  Returns ``(J, dJ)``, both jitted; call them inside
    ``expfit.numerics()``.
    """
    from expfit._numerics import numerics
    from gqcar.ride.metrics import RoadSpec, ride_function
    from gqcar.ride.response import CornerParameters, corner_parameters

    f = ride_function(model, car.geometry, speeds_mps, road or RoadSpec(), n_points)
    p0 = corner_parameters(car)

    def terms(c_new):
        rms, static = f(CornerParameters(*p0[:3], c_new, *p0[4:]))
        g = rms["generalized"]
        return jnp.mean(g["a_w"] ** 2), g["tyre_load"] / static

    with numerics():
        a0 = float(jax.jit(terms)(jnp.asarray(p0.c_new))[0])

    def J(c_new):
        ms, rel = terms(c_new)
        return ms / a0 + penalty * jnp.sum(jnp.maximum(rel - tyre_load_rel_max, 0.0) ** 2)

    return jax.jit(J), jax.jit(jax.grad(J))
