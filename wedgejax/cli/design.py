"""``wedgejax design``: the (theta, A) of least spectral radius for a given e (optax).

With ``--theta`` the angle is held there and only the amplitude is optimised; the square model's
angle is always 45 deg.
"""

from __future__ import annotations

import json

from .args import (
    Default,
    UserError,
    add_model_arguments,
    check_model_arguments,
    complex_pairs,
    family,
    given,
    parse_interval,
    parse_number,
    positive_int,
    to_cli,
)
from .boundary import default_range


def _theta_range(args) -> tuple[float, float]:
    """Return the (lo, hi) of theta in degrees: ``--theta-range``, or ``(t, t)`` for ``--theta t`` or square."""
    fam = family(args.model)
    if given(args.theta) and given(args.theta_range):
        raise UserError(f"--theta {args.theta} and --theta-range {args.theta_range}: give one of them")
    if not fam.uses_theta:
        if given(args.theta_range):
            raise UserError(f"--theta-range {args.theta_range}: the {args.model} model has a fixed angle (45 deg)")
        return 45.0, 45.0
    if given(args.theta):
        t = parse_number(args.theta, "theta")
        return t, t
    return parse_interval(args.theta_range, "theta-range")


def _run(args) -> int:
    import numpy as np

    e = parse_number(args.e, "e")
    theta_range = _theta_range(args)
    amp_range = parse_interval(args.amplitude_range or default_range(args.model, "amplitude"), "amplitude-range")
    for t in theta_range:
        for a in amp_range:
            check_model_arguments(args.model, args.n, args.m, t, e, a, args.omega, args.g)
    positive_int("steps", args.steps, 1, 100_000)
    fam = family(args.model)
    from ..optimise import design

    try:
        d = design(args.model, args.n, args.m, e=e, theta_range=tuple(np.deg2rad(theta_range)),
                   amplitude_range=tuple(float(fam.to_internal(a)) for a in amp_range),
                   omega=args.omega, g=args.g, steps=args.steps)
    except ValueError as err:
        raise UserError(str(err)) from None
    key = fam.amplitude_key
    amp = float(to_cli(args.model, "amplitude", d.amplitude))
    report = {
        "model": args.model, "n": args.n, "m": args.m, "e": e,
        "theta_deg": float(np.rad2deg(d.theta)), key: amp,
        "theta_fixed": theta_range[0] == theta_range[1],
        "spectral_radius": d.spectral_radius, "margin": d.margin, "stability": d.stability,
        "multipliers": complex_pairs(d.multipliers),
        "start": {"theta_deg": float(np.rad2deg(d.start[0])),
                  key: float(to_cli(args.model, "amplitude", d.start[1])),
                  "spectral_radius": d.start[2]},
        "steps": d.steps,
        "parameters": {"omega_rad_per_s": args.omega, "g_m_per_s2": args.g},
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    held = " (held)" if report["theta_fixed"] else ""
    print(f"most robust {args.model} ({args.n}, {args.m}) orbit at e = {e:g}: theta = {report['theta_deg']:.8g} deg"
          f"{held}, amplitude = {amp:.8g} {fam.cli_amplitude_unit}")
    print(f"  spectral radius {d.spectral_radius:.10g} (margin {d.margin:.6g}), {d.stability}; "
          f"start of the descent: {d.start[2]:.10g}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "design", help="the (theta, A) of least spectral radius for a given e (optax)",
        description="Minimise the spectral radius of an orbit over (theta, A) at fixed e: the most robust "
        "sensorless juggling. With --theta, over A alone at that angle.")
    add_model_arguments(p, theta=False, amplitude=False)
    p.add_argument("--theta", help="hold the angle here, deg in (0, 90), and optimise the amplitude only (default: "
                   "theta optimised over --theta-range)")
    p.add_argument("--theta-range", default=Default("5:60"), help="LO:HI of theta, deg")
    p.add_argument("--amplitude-range", help="LO:HI of the amplitude, deg for rotational and exact, m for linear "
                   "and square (default 0.1:45 deg or 0.001:2 m)")
    p.add_argument("--steps", type=int, default=150, help="Adam steps per stage, 1 to 100000")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run)
