"""``wedgejax calibrate``: the coefficient of restitution from observed stable amplitude intervals (optax)."""

from __future__ import annotations

import argparse
import json

from .args import (
    UserError,
    add_model_arguments,
    check_model_arguments,
    family,
    parse_interval,
    parse_number,
    positive_int,
    to_cli,
)
from .boundary import default_range


def _observations(text: str, model: str) -> list:
    """Return the observed stable intervals ``[(theta_deg, low, high)]`` of ``--observations``.

    ``THETA:LOW:HIGH,...`` or a file in any of the forms of :func:`wedgejax.observations.read_observations`
    (the explorer reads the same files); tested points count where two or more stable ones share an angle.
    """
    from ..observations import read_observations

    try:
        items = read_observations(text, model).for_calibration()
    except ValueError as err:
        raise UserError(f"--{err}") from None  # "--observations SOURCE: what is wrong"
    if not items:
        raise UserError("--observations: give at least one THETA:LOW:HIGH (or two stable points at one angle)")
    if len(items) > 1000:
        raise UserError(f"--observations: {len(items)} intervals, more than 1000")
    return items


def _run(args) -> int:
    if args.theta is not None:
        raise UserError(f"--theta {args.theta}: calibrate takes its angles from --observations THETA:LOW:HIGH")
    if args.e is not None:
        raise UserError(f"--e {args.e}: calibrate estimates e; give its starting value as --e0")
    import numpy as np

    fam = family(args.model)
    items = _observations(args.observations, args.model)
    amp_range = parse_interval(args.amplitude_range or default_range(args.model, "amplitude"), "amplitude-range")
    e0 = parse_number(args.e0, "e0")
    if not 0.0 < e0 < 1.0:
        raise UserError(f"--e0 {e0:g}: must lie in (0, 1)")
    for theta, low, high in items:
        check_model_arguments(args.model, args.n, args.m, theta, e0, low, args.omega, args.g)
        check_model_arguments(args.model, args.n, args.m, theta, e0, high, args.omega, args.g)
    positive_int("steps", args.steps, 1, 100_000)
    from ..optimise import calibrate

    obs = [(float(np.deg2rad(t)), float(fam.to_internal(lo)), float(fam.to_internal(hi))) for t, lo, hi in items]
    try:
        c = calibrate(args.model, args.n, args.m, obs, e0=e0,
                      amplitude_range=tuple(float(fam.to_internal(a)) for a in amp_range),
                      omega=args.omega, g=args.g, steps=args.steps)
    except ValueError as err:
        raise UserError(str(err)) from None
    unit = fam.cli_amplitude_unit
    report = {
        "model": args.model, "n": args.n, "m": args.m, "e": c.e, "loss": c.loss, "steps": c.steps, "e0": e0,
        "fit": [{"theta_deg": t, "observed": [lo, hi],
                 "predicted": [float(to_cli(args.model, "amplitude", p[1])),
                               float(to_cli(args.model, "amplitude", p[2]))],
                 "types": list(ty)} for (t, lo, hi), p, ty in zip(items, c.predicted, c.types)],
        "unit": unit,
        "parameters": {"omega_rad_per_s": args.omega, "g_m_per_s2": args.g},
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"e = {c.e:.8f} (loss {c.loss:.3g}, {c.steps} steps from e0 = {e0:g})")
    for row in report["fit"]:
        print(f"  theta = {row['theta_deg']:g} deg: observed [{row['observed'][0]:g}, {row['observed'][1]:g}], "
              f"predicted [{row['predicted'][0]:.6g}, {row['predicted'][1]:.6g}] {unit} "
              f"({row['types'][0]} to {row['types'][1]})")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="estimate e from observed stable amplitude intervals (optax)",
        description="Estimate the coefficient of restitution from stable amplitude intervals observed at a few "
        "wedge angles (the experiment of Fig. 10), by gradient descent through the boundary locations.")
    add_model_arguments(p, theta=False, e=False, amplitude=False)
    # Refused with a message (the angles come with the observations, e is the unknown); hidden from --help.
    p.add_argument("--theta", help=argparse.SUPPRESS)
    p.add_argument("--e", help=argparse.SUPPRESS)
    p.add_argument("--observations", required=True,
                   help='THETA:LOW:HIGH,... (theta in deg, LOW and HIGH in the amplitude unit: deg for rotational '
                   'and exact, m for linear) or a JSON file [{"theta_deg": 30, "interval": [7.04, 8.17]}, ...]')
    p.add_argument("--e0", default="0.5", help="starting estimate of e, in (0, 1)")
    p.add_argument("--amplitude-range", help="LO:HI in which the boundaries are searched, in the amplitude unit "
                   "(default 0.1:45 deg or 0.001:2 m)")
    p.add_argument("--steps", type=int, default=300, help="Adam steps per stage, 1 to 100000")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run)
