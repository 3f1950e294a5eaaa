"""``wedgejax boundary``: the stability boundaries of one orbit along a path, typed, and the stable intervals.

The path runs along the amplitude, the angle or the restitution (``--param``) with the other two
fixed. Angles and rotation amplitudes are in degrees here, as everywhere on the command line.
Also the helpers that ``trace``, ``design`` and ``calibrate`` share with it.
"""

from __future__ import annotations

import json

from .args import (
    PARAMS,
    UserError,
    add_model_arguments,
    amplitude_unit,
    check_model_arguments,
    complex_pairs,
    family,
    finite_or_none,
    given,
    param_key,
    param_unit,
    parse_interval,
    parse_number,
    positive_int,
    to_cli,
    to_internal,
)

DEFAULT_RANGES = {"theta": "1:89", "e": "0:1", ("amplitude", "deg"): "0.1:45", ("amplitude", "m"): "0.001:2"}
RANGE_HELP = "default 0.1:45 deg or 0.001:2 m for the amplitude, 1:89 deg for theta, 0:1 for e"


def default_range(model: str, param: str) -> str:
    """Return the default ``LO:HI`` of ``param`` in command-line units."""
    return DEFAULT_RANGES[param] if param != "amplitude" else DEFAULT_RANGES[("amplitude", amplitude_unit(model))]


def fixed_values(args) -> dict:
    """Return the command line's theta (deg; 45 for square), e and amplitude (CLI units) as numbers."""
    theta = parse_number(args.theta, "theta") if family(args.model).uses_theta else 45.0
    out = {"theta": theta, "e": parse_number(args.e, "e")}
    if hasattr(args, "amplitude"):
        out["amplitude"] = parse_number(args.amplitude, "amplitude")
    return out


def check_varying(args, names, ranges: str = "--range") -> None:
    """Refuse a typed value of a varying parameter (its range replaces it), and a varying theta of square."""
    for name in names:
        if given(getattr(args, name, None)):
            raise UserError(f"--{name} {getattr(args, name)}: {name} varies here (over {ranges}); leave --{name} out")
    if "theta" in names and not family(args.model).uses_theta:
        raise UserError(f"the {args.model} model has a fixed angle (45 deg): theta cannot vary")


def check_ranges(args, fixed: dict, ranges: dict) -> None:
    """Validate the model arguments with every range end standing in for its parameter."""
    for name, (lo, hi) in ranges.items():
        for end in (lo, hi):
            values = dict(fixed, **{name: end})
            check_model_arguments(args.model, args.n, args.m, values["theta"], values["e"], values.get("amplitude"),
                                  args.omega, args.g)
    check_model_arguments(args.model, args.n, args.m, fixed["theta"], fixed["e"], fixed.get("amplitude"), args.omega,
                          args.g)


_FLOOR_JIT = None


def _minimum_amplitude(m, theta, e):
    """Return (58)'s minimum amplitude [rad] of the period-one orbit, one jitted program."""
    import jax

    from ..orbits import rotational_minimum_amplitude

    global _FLOOR_JIT
    if _FLOOR_JIT is None:
        _FLOOR_JIT = jax.jit(rotational_minimum_amplitude, static_argnums=0)
    return _FLOOR_JIT(m, theta, e)


def boundary_report(model: str, n: int, m: int, param: str, lo: float, hi: float, fixed: dict, omega: float,
                    g: float, samples: int = 512) -> dict:
    """Return the JSON of ``wedgejax boundary`` (command-line units: degrees, see the keys)."""
    import numpy as np

    from ..boundary import find_boundaries

    internal = {name: float(to_internal(model, name, fixed[name])) for name in PARAMS if name != param}
    rep = find_boundaries(model, n, m, param=param, lo=float(to_internal(model, param, lo)),
                          hi=float(to_internal(model, param, hi)), omega=omega, g=g, samples=samples, **internal)
    key = param_key(model, param)
    out = {
        "model": model, "n": n, "m": m, "param": param, "unit": param_unit(model, param) or None,
        "range": [lo, hi],
        "parameters": {**{param_key(model, k): v for k, v in fixed.items() if k != param},
                       "omega_rad_per_s": omega, "g_m_per_s2": g},
        "intervals": [[float(to_cli(model, param, a)), float(to_cli(model, param, b))] for a, b in rep.intervals],
        "boundaries": [
            {key: float(to_cli(model, param, b.value)), "type": b.type, "stability_below": b.stability_below,
             "stability_above": b.stability_above, "margin": finite_or_none(b.margin),
             "multipliers": complex_pairs(b.multipliers)}
            for b in rep.boundaries
        ],
        "evaluations": rep.evaluations,
    }
    if model == "rotational" and n == 2 * m - 1 and param == "amplitude":
        from .cache import run_program

        # One compiled call (its program stored across runs) instead of a compilation per operation.
        floor = run_program(_minimum_amplitude, (m,), (np.deg2rad(fixed["theta"]), np.float64(fixed["e"])))
        out["minimum_amplitude_deg"] = float(np.rad2deg(floor))
    return out


def _run(args) -> int:
    check_varying(args, [args.param])
    fixed = fixed_values(args)
    lo, hi = parse_interval(args.range or default_range(args.model, args.param), "range")
    check_ranges(args, fixed, {args.param: (lo, hi)})
    positive_int("samples", args.samples, 16, 1_000_000)
    report = boundary_report(args.model, args.n, args.m, args.param, lo, hi, fixed, args.omega, args.g, args.samples)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    unit = report["unit"] or ""
    where = ", ".join(f"{k} = {v:g}" for k, v in report["parameters"].items())
    print(f"{args.model} ({args.n}, {args.m}) orbit along {args.param} in [{lo:g}, {hi:g}] {unit} at {where}")
    if not report["boundaries"]:
        print("  no boundary on this path")
    key = param_key(args.model, args.param)
    for b in report["boundaries"]:
        print(f"  {b[key]:.12g} {unit}  {b['type']:<15} {b['stability_below']} -> {b['stability_above']}")
    if report["intervals"]:
        print("  stable: " + ", ".join(f"[{a:.10g}, {b:.10g}]" for a, b in report["intervals"]) + f" {unit}")
    else:
        print("  stable nowhere on this path")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "boundary", help="stability boundaries of one orbit along a path, typed, and the stable intervals",
        description="Locate every stability boundary (fold, flip, Neimark-Sacker) and existence limit of an "
        "orbit along one parameter to ~1e-13 relative accuracy, and print the stable intervals. The varying "
        "parameter's --theta/--e/--amplitude is replaced by --range.")
    add_model_arguments(p)
    p.add_argument("--param", choices=PARAMS, default="amplitude", help="the parameter that varies")
    p.add_argument("--range", help=f"LO:HI of the varying parameter, deg for theta and rotational amplitudes, m for "
                   f"linear ones ({RANGE_HELP})")
    p.add_argument("--samples", type=int, default=512, help="points of the uniform scan, 16 to 10^6")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run)
