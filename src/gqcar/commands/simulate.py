"""``gqcar simulate``: reference step tests written in the step-test CSV format.

The reference vehicle (:mod:`gqcar.reference`) is sampled exactly (no ODE
integrator): an ideal step by the zero-order hold of a constant force; a rig's
non-ideal force (``--rise-time``, ``--overshoot``, ``--sag``: a second-order
actuator response plus a linear sag, :class:`gqcar.reference.ActuatorForce`) by
appending the force to the state space as autonomous states, so the samples
are exact for the continuous force.  The tests are then written as a test rig
would record them (:func:`gqcar.io.steptest_csv.write_step_tests_dir`): the
force history per sample, optional pre-trigger rows, static offsets, Gaussian
noise on the displacements and on the force.  The force noise is measurement
noise of the load cell: it is added to the recorded ``force_N`` column only;
the body is driven by the noise-free force.  One file per test,
``step_<corner>.csv``, each written atomically.

Examples (the bundled data, see ``data/README.md``)::

    gqcar simulate -o data/fox
    gqcar simulate --dt 0.002 --duration 2 --force 985 --force-noise 2 \\
        --noise 0.01 --pretrigger 0.2 --offsets 3.1,-2.4,1.7,0.8 --seed 7 -o data/fox-rig
    gqcar simulate --dt 0.005 --duration 2 --force 1000 --rise-time 0.02 --overshoot 5 \\
        --sag 3 --force-noise 3 --noise 0.01 --pretrigger 0.2 --seed 11 -o data/fox-hydraulic
"""

from __future__ import annotations

import argparse
import math

from gqcar.corners import CORNERS
from gqcar.errors import InputError

VEHICLES = ("fox", "fox-soft-frame")
"""``fox``: :func:`gqcar.reference.fox_like`; ``fox-soft-frame``: the same with the frame
softened until its torsion mode sits at 12 Hz, next to the wheel hop
(:func:`gqcar.reference.soft_frame_like`)."""


def reference_vehicle(name: str):
    """The reference vehicle named by ``--vehicle`` (``fox`` or ``fox-soft-frame``)."""
    from gqcar.reference import fox_like, soft_frame_like

    if name == "fox":
        return fox_like()
    if name == "fox-soft-frame":
        return soft_frame_like(12.0)
    raise InputError(f"--vehicle: unknown vehicle {name!r}; known: {', '.join(VEHICLES)}")


def _floats(text: str, what: str, count: int) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(
            f"{what}: expected {count} comma-separated numbers, got {text!r}"
        ) from None
    if len(vals) != count or not all(math.isfinite(v) for v in vals):
        raise InputError(f"{what}: expected {count} finite comma-separated numbers, got {text!r}")
    return vals


def _corners(text: str) -> tuple[str, ...]:
    if text.strip().lower() == "all":
        return CORNERS
    names = tuple(c.strip().upper() for c in text.split(","))
    for c in names:
        if c not in CORNERS:
            raise InputError(f"--corners: unknown corner {c!r}; expected FL, FR, RL, RR")
    if len(set(names)) != len(names):
        raise InputError(f"--corners: a corner is given twice: {text!r}")
    if tuple(sorted(names, key=CORNERS.index)) not in (CORNERS, ("FL", "RL")):
        raise InputError(f"--corners: need all four ({','.join(CORNERS)}) or FL,RL; got {text!r}")
    return names


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="write reference-vehicle step tests as CSV",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--vehicle",
        default="fox",
        help="reference vehicle: fox (default) or fox-soft-frame (torsion at 12 Hz)",
    )
    p.add_argument("--dt", type=float, default=0.02, help="time step in s (default 0.02)")
    p.add_argument("--duration", type=float, default=1.5, help="record after the step, s (1.5)")
    p.add_argument("--force", type=float, default=1000.0, help="step force in N (default 1000)")
    p.add_argument("--noise", type=float, default=0.0, help="displacement noise std, mm (0)")
    p.add_argument("--force-noise", type=float, default=0.0, help="force noise std, N (0)")
    p.add_argument(
        "--rise-time", type=float, default=0.0, help="actuator 10-90 %% rise time, s (0: ideal)"
    )
    p.add_argument(
        "--overshoot", type=float, default=0.0, help="actuator overshoot, %% of the force (0)"
    )
    p.add_argument(
        "--sag", type=float, default=0.0, help="linear force sag over the record, %% (0)"
    )
    p.add_argument("--pretrigger", type=float, default=0.0, help="pre-trigger duration, s (0)")
    p.add_argument(
        "--offsets",
        default=None,
        help="static offsets FL,FR,RL,RR in mm (a negative first one as --offsets=-1.5,2,0,1)",
    )
    p.add_argument("--corners", default="FL,FR,RL,RR", help="excited corners (all, or FL,RL)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("-o", "--output", required=True, help="output directory")
    p.set_defaults(run=run)


def run(args) -> int:
    for name in ("dt", "duration", "force"):
        v = getattr(args, name)
        if not (math.isfinite(v) and (v > 0 if name != "force" else v != 0)):
            raise InputError(
                f"--{name}: must be {'non-zero' if name == 'force' else '> 0'}, got {v}"
            )
    for name in ("noise", "force_noise", "pretrigger", "rise_time", "overshoot", "sag"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"--{name.replace('_', '-')}: must be >= 0, got {v}")
    if round(args.duration / args.dt) < 10:
        raise InputError(
            f"--duration {args.duration} at --dt {args.dt} gives fewer than 10 samples"
        )
    for name in ("overshoot", "sag"):
        if getattr(args, name) >= 100:
            raise InputError(f"--{name}: a percentage below 100, got {getattr(args, name)}")
    if args.overshoot > 0 and args.rise_time == 0:
        raise InputError("--overshoot: needs --rise-time > 0 (an ideal step has no overshoot)")
    if args.rise_time > 0.5 * args.duration:
        raise InputError(
            f"--rise-time {args.rise_time} s: longer than half the record ({args.duration} s)"
        )
    from gqcar.reference import ActuatorForce

    actuator = ActuatorForce(
        rise_time_s=args.rise_time, overshoot=args.overshoot / 100.0, sag=args.sag / 100.0
    )
    offsets = None if args.offsets is None else _floats(args.offsets, "--offsets", 4)
    corners = _corners(args.corners)
    vehicle = reference_vehicle(args.vehicle)
    tests = vehicle.step_tests(
        dt_s=args.dt,
        duration_s=args.duration,
        force_N=args.force,
        corners=corners,
        source=f"reference:{args.vehicle}",
        actuator=actuator,
    )
    from gqcar.io.steptest_csv import write_step_tests_dir

    paths = write_step_tests_dir(
        tests,
        args.output,
        pretrigger_s=args.pretrigger,
        offsets_mm=offsets,
        noise_mm=args.noise,
        force_noise_N=args.force_noise,
        seed=args.seed,
    )
    n = tests.tests[0].time_s.size
    print(
        f"wrote {len(paths)} test(s) of {n} samples (dt {args.dt} s, {args.duration} s, "
        f"{args.force} N"
        + (
            ""
            if actuator.is_ideal
            else f", rise {args.rise_time} s, overshoot {args.overshoot} %, sag {args.sag} %"
        )
        + f") to {args.output}: "
        + ", ".join(p.name for p in paths)
    )
    return 0
