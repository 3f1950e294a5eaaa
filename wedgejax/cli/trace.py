"""``wedgejax trace``: stability boundaries followed through a parameter plane, with codimension-two points."""

from __future__ import annotations

import argparse
import json

from .args import (
    PARAMS,
    UserError,
    add_model_arguments,
    atomic_output,
    check_output,
    param_key,
    param_unit,
    parse_interval,
    to_cli,
    to_internal,
)
from .boundary import check_ranges, check_varying, default_range, fixed_values


def _coarse(text: str) -> tuple:
    parts = str(text).lower().replace(",", "x").split("x")
    try:
        nx, ny = (int(p) for p in parts)
    except ValueError:
        raise UserError(f"--coarse {text!r}: expected NXxNY, e.g. 24x24") from None
    if nx < 3 or ny < 3 or nx * ny > 250_000:
        raise UserError(f"--coarse {text}: need 3 <= NX, NY and NX * NY <= 250000")
    return nx, ny


def trace_report(result, model: str, n: int, m: int, fixed: dict, omega: float, g: float, ranges=None) -> dict:
    """Return the JSON of ``wedgejax trace`` from a :class:`~wedgejax.continuation.TraceResult`.

    ``ranges``: the command line's ``{name: (lo, hi)}``, reported as given (else converted back).
    """
    x, y = result.x, result.y
    ranges = ranges or {x: [float(to_cli(model, x, v)) for v in result.x_range],
                        y: [float(to_cli(model, y, v)) for v in result.y_range]}

    def point(p):
        return [float(to_cli(model, x, p[0])), float(to_cli(model, y, p[1]))]

    return {
        "model": model, "n": n, "m": m,
        "x": {"name": x, "unit": param_unit(model, x) or None, "range": list(ranges[x])},
        "y": {"name": y, "unit": param_unit(model, y) or None, "range": list(ranges[y])},
        "parameters": {**{param_key(model, k): v for k, v in fixed.items() if k not in (x, y)},
                       "omega_rad_per_s": omega, "g_m_per_s2": g},
        "curves": [{"type": c.type, "stop_reasons": list(c.stop_reasons), "points": [point(p) for p in c.points]}
                   for c in result.curves],
        "codim2": [{"type": c["type"], "curve_type": c["curve_type"], "point": point(c["point"])}
                   for c in result.codim2],
        "steps": result.steps,
    }


def _planes(args, third: str) -> list[str]:
    """Return the typed value(s) of the plane's third parameter: several, separated by commas, trace several planes."""
    text = str(getattr(args, third))
    return [t.strip() for t in text.split(",")] if "," in text else [text]


def _run(args) -> int:
    if args.x not in PARAMS or args.y not in PARAMS or args.x == args.y:
        raise UserError(f"--x {args.x} --y {args.y}: choose two different of {', '.join(PARAMS)}")
    check_varying(args, [args.x, args.y], "--x-range and --y-range")
    third = [p for p in PARAMS if p not in (args.x, args.y)][0]
    values = _planes(args, third)
    # The fixed values (CLI units) of each plane, each read as a single plane's would be.
    planes = [fixed_values(argparse.Namespace(**{**vars(args), third: text})) for text in values]
    ranges = {args.x: parse_interval(args.x_range or default_range(args.model, args.x), "x-range"),
              args.y: parse_interval(args.y_range or default_range(args.model, args.y), "y-range")}
    for fixed in planes:
        check_ranges(args, fixed, ranges)
    if not 10 <= args.max_points <= 100_000:
        raise UserError(f"--max-points {args.max_points}: need 10 to 100000")
    coarse = _coarse(args.coarse)
    out = check_output(args.out) if args.out else None
    from ..continuation import trace_planes

    # Several values of the third parameter: the planes are traced together (one kernel call per step).
    results = trace_planes(
        args.model, args.n, args.m, x=args.x, y=args.y,
        x_range=tuple(float(to_internal(args.model, args.x, v)) for v in ranges[args.x]),
        y_range=tuple(float(to_internal(args.model, args.y, v)) for v in ranges[args.y]),
        fixed=[{third: float(to_internal(args.model, third, f[third]))} for f in planes], coarse=coarse,
        omega=args.omega, g=args.g, max_points=args.max_points)
    reports = [trace_report(r, args.model, args.n, args.m, f, args.omega, args.g, ranges)
               for r, f in zip(results, planes)]
    report = reports[0] if len(values) == 1 else {"planes": reports}
    if out:
        with atomic_output(out) as tmp:
            tmp.write_text(json.dumps(report, indent=1))
    if args.json or not out:
        print(json.dumps(report, indent=1))
        return 0
    for fixed, rep in zip(planes, reports):
        where = f" at {third} = {fixed[third]:g}" if len(values) > 1 else ""
        print(f"{len(rep['curves'])} curves traced in ({args.x}, {args.y}){where}, written to {args.out}")
        for c in rep["curves"]:
            print(f"  {c['type']:<15} {len(c['points']):4d} points, ends: {c['stop_reasons'][0]}, "
                  f"{c['stop_reasons'][1]}")
        for c in rep["codim2"]:
            print(f"  codim 2: {c['type']} at ({c['point'][0]:.8g}, {c['point'][1]:.8g}) on a {c['curve_type']} "
                  "curve")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "trace", help="trace stability boundaries through a parameter plane (pseudo-arclength)",
        description="Trace the fold, flip, Neimark-Sacker and existence curves of an orbit in a plane of two of "
        "theta, e, amplitude, and report codimension-two points. The two varying parameters' --theta/--e/"
        "--amplitude are replaced by --x-range and --y-range. The third may take several values separated by "
        "commas (e.g. --e 0.3,0.5,0.9): those planes are traced together, and the JSON is {\"planes\": [...]}, "
        "one single-plane report each.")
    add_model_arguments(p)
    p.add_argument("--x", default="theta", help="horizontal parameter: theta, e or amplitude")
    p.add_argument("--x-range", help="LO:HI of x, deg for theta and rotational amplitudes, m for linear ones "
                   "(default 1:89 deg for theta, 0:1 for e, 0.1:45 deg or 0.001:2 m for the amplitude)")
    p.add_argument("--y", default="amplitude", help="vertical parameter: theta, e or amplitude")
    p.add_argument("--y-range", help="LO:HI of y, units and defaults as --x-range")
    p.add_argument("--coarse", default="24x24", help="NXxNY of the seeding sweep")
    p.add_argument("--max-points", type=int, default=400, help="points per curve and direction, 10 to 100000")
    p.add_argument("--out", help="write the curves as JSON to this file")
    p.add_argument("--json", action="store_true", help="also print the JSON when --out is given")
    p.set_defaults(func=_run)
