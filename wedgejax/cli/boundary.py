"""Verbs ``boundary``, ``trace``, ``design`` and ``calibrate`` of the command line.

``boundary`` locates the stability boundaries of one orbit along a path (amplitude, angle or
restitution) and prints them with their types and the stable intervals; ``trace`` follows them
through a plane and writes the curves; ``design`` finds the most robust ``(theta, A)`` for a given
``e``; ``calibrate`` estimates ``e`` from observed stable amplitude intervals. Angles and rotation
amplitudes are in degrees here, as everywhere on the command line.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from .cli import (
    UserError,
    add_model_arguments,
    amplitude_to_internal,
    amplitude_unit,
    check_model_arguments,
    parse_number,
)

PARAMS = ("amplitude", "theta", "e")
DEFAULT_RANGES = {"theta": "1:89", "e": "0:1", ("amplitude", "deg"): "0.1:45", ("amplitude", "m"): "0.001:2"}



def _range(text: str, name: str) -> tuple:
    parts = str(text).split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise UserError(f"--{name} {text!r}: expected LO:HI") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise UserError(f"--{name} {text}: need finite LO < HI")
    return lo, hi


def _unit(model: str, param: str) -> str:
    return {"theta": "deg", "e": "", "amplitude": amplitude_unit(model)}[param]


def _key(model: str, param: str) -> str:
    unit = _unit(model, param)
    return f"{param}_{unit}" if unit else param


def _to_internal(model: str, param: str, value):
    if param == "theta":
        return np.deg2rad(value)
    if param == "amplitude":
        return amplitude_to_internal(model, value)
    return np.asarray(value, dtype=float)


def _to_cli(model: str, param: str, value):
    if param == "theta" or (param == "amplitude" and amplitude_unit(model) == "deg"):
        return np.rad2deg(value)
    return np.asarray(value, dtype=float)


def _default_range(model: str, param: str) -> str:
    return DEFAULT_RANGES[param] if param != "amplitude" else DEFAULT_RANGES[("amplitude", amplitude_unit(model))]


def _fixed_values(args) -> dict:
    """Return the command line's theta (deg), e and amplitude (CLI units) as numbers."""
    return {"theta": parse_number(args.theta, "theta"), "e": parse_number(args.e, "e"),
            "amplitude": parse_number(args.amplitude, "amplitude")}


def _check(args, fixed: dict, ranges: dict) -> None:
    """Validate the model arguments with every range end standing in for its parameter."""
    for name, (lo, hi) in ranges.items():
        for end in (lo, hi):
            values = dict(fixed, **{name: end})
            check_model_arguments(args.model, args.n, args.m, values["theta"], values["e"], values["amplitude"],
                                  args.omega, args.g)
    check_model_arguments(args.model, args.n, args.m, fixed["theta"], fixed["e"], fixed["amplitude"], args.omega,
                          args.g)


def _complex_pairs(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in z]


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


# ----------------------------------------------------------------------------------------
# wedgejax boundary
# ----------------------------------------------------------------------------------------


def boundary_report(model: str, n: int, m: int, param: str, lo: float, hi: float, fixed: dict, omega: float,
                    g: float, samples: int = 512) -> dict:
    """Return the JSON of ``wedgejax boundary`` (command-line units: degrees, see the keys)."""
    from .boundary import find_boundaries

    internal = {name: float(_to_internal(model, name, fixed[name])) for name in PARAMS if name != param}
    rep = find_boundaries(model, n, m, param=param, lo=float(_to_internal(model, param, lo)),
                          hi=float(_to_internal(model, param, hi)), omega=omega, g=g, samples=samples, **internal)
    key = _key(model, param)
    out = {
        "model": model, "n": n, "m": m, "param": param, "unit": _unit(model, param) or None,
        "range": [lo, hi],
        "parameters": {**{_key(model, k): v for k, v in fixed.items() if k != param},
                       "omega_rad_per_s": omega, "g_m_per_s2": g},
        "intervals": [[float(_to_cli(model, param, a)), float(_to_cli(model, param, b))] for a, b in rep.intervals],
        "boundaries": [
            {key: float(_to_cli(model, param, b.value)), "type": b.type, "stability_below": b.stability_below,
             "stability_above": b.stability_above, "margin": _finite(b.margin),
             "multipliers": _complex_pairs(b.multipliers)}
            for b in rep.boundaries
        ],
        "evaluations": rep.evaluations,
    }
    if model == "rotational" and n == 2 * m - 1 and param == "amplitude":
        from .orbits import rotational_minimum_amplitude

        out["minimum_amplitude_deg"] = float(np.rad2deg(rotational_minimum_amplitude(
            m, np.deg2rad(fixed["theta"]), fixed["e"])))
    return out


def _run_boundary(args) -> int:
    fixed = _fixed_values(args)
    lo, hi = _range(args.range or _default_range(args.model, args.param), "range")
    _check(args, fixed, {args.param: (lo, hi)})
    if args.samples < 16:
        raise UserError(f"--samples {args.samples}: need at least 16")
    report = boundary_report(args.model, args.n, args.m, args.param, lo, hi, fixed, args.omega, args.g, args.samples)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    unit = report["unit"] or ""
    where = ", ".join(f"{k} = {v:g}" for k, v in report["parameters"].items()
                      if k not in ("omega_rad_per_s", "g_m_per_s2"))
    print(f"{args.model} ({args.n}, {args.m}) orbit along {args.param} in [{lo:g}, {hi:g}] {unit} at {where}")
    if not report["boundaries"]:
        print("  no boundary on this path")
    key = _key(args.model, args.param)
    for b in report["boundaries"]:
        print(f"  {b[key]:.12g} {unit}  {b['type']:<15} {b['stability_below']} -> {b['stability_above']}")
    if report["intervals"]:
        print("  stable: " + ", ".join(f"[{a:.10g}, {b:.10g}]" for a, b in report["intervals"]) + f" {unit}")
    else:
        print("  stable nowhere on this path")
    return 0


# ----------------------------------------------------------------------------------------
# wedgejax trace
# ----------------------------------------------------------------------------------------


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
    ranges = ranges or {x: [float(_to_cli(model, x, v)) for v in result.x_range],
                        y: [float(_to_cli(model, y, v)) for v in result.y_range]}

    def point(p):
        return [float(_to_cli(model, x, p[0])), float(_to_cli(model, y, p[1]))]

    return {
        "model": model, "n": n, "m": m,
        "x": {"name": x, "unit": _unit(model, x) or None, "range": list(ranges[x])},
        "y": {"name": y, "unit": _unit(model, y) or None, "range": list(ranges[y])},
        "parameters": {**{_key(model, k): v for k, v in fixed.items() if k not in (x, y)},
                       "omega_rad_per_s": omega, "g_m_per_s2": g},
        "curves": [{"type": c.type, "stop_reasons": list(c.stop_reasons), "points": [point(p) for p in c.points]}
                   for c in result.curves],
        "codim2": [{"type": c["type"], "curve_type": c["curve_type"], "point": point(c["point"])}
                   for c in result.codim2],
        "steps": result.steps,
    }


def _run_trace(args) -> int:
    from .continuation import trace_plane

    if args.x not in PARAMS or args.y not in PARAMS or args.x == args.y:
        raise UserError(f"--x {args.x} --y {args.y}: choose two different of {', '.join(PARAMS)}")
    fixed = _fixed_values(args)
    ranges = {args.x: _range(args.x_range or _default_range(args.model, args.x), "x-range"),
              args.y: _range(args.y_range or _default_range(args.model, args.y), "y-range")}
    _check(args, fixed, ranges)
    if args.max_points < 10:
        raise UserError(f"--max-points {args.max_points}: need at least 10")
    third = [p for p in PARAMS if p not in (args.x, args.y)][0]
    result = trace_plane(
        args.model, args.n, args.m, x=args.x, y=args.y,
        x_range=tuple(float(_to_internal(args.model, args.x, v)) for v in ranges[args.x]),
        y_range=tuple(float(_to_internal(args.model, args.y, v)) for v in ranges[args.y]),
        fixed={third: float(_to_internal(args.model, third, fixed[third]))}, coarse=_coarse(args.coarse),
        omega=args.omega, g=args.g, max_points=args.max_points)
    report = trace_report(result, args.model, args.n, args.m, fixed, args.omega, args.g, ranges)
    if args.out:
        directory = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(directory):
            raise UserError(f"--out {args.out}: directory {directory} does not exist")
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1)
    if args.json or not args.out:
        print(json.dumps(report, indent=1))
        return 0
    print(f"{len(report['curves'])} curves traced in ({args.x}, {args.y}), written to {args.out}")
    for c in report["curves"]:
        print(f"  {c['type']:<15} {len(c['points']):4d} points, ends: {c['stop_reasons'][0]}, {c['stop_reasons'][1]}")
    for c in report["codim2"]:
        print(f"  codim 2: {c['type']} at ({c['point'][0]:.8g}, {c['point'][1]:.8g}) on a {c['curve_type']} curve")
    return 0


# ----------------------------------------------------------------------------------------
# wedgejax design, wedgejax calibrate
# ----------------------------------------------------------------------------------------


def _run_design(args) -> int:
    from .optimise import design

    e = parse_number(args.e, "e")
    theta_range = _range(args.theta_range, "theta-range")
    amp_range = _range(args.amplitude_range or _default_range(args.model, "amplitude"), "amplitude-range")
    for t in theta_range:
        for a in amp_range:
            check_model_arguments(args.model, args.n, args.m, t, e, a, args.omega, args.g)
    if args.steps < 1:
        raise UserError(f"--steps {args.steps}: need at least 1")
    try:
        d = design(args.model, args.n, args.m, e=e, theta_range=tuple(np.deg2rad(theta_range)),
                   amplitude_range=tuple(float(amplitude_to_internal(args.model, a)) for a in amp_range),
                   omega=args.omega, g=args.g, steps=args.steps)
    except ValueError as err:
        raise UserError(str(err)) from None
    unit = amplitude_unit(args.model)
    amp = float(_to_cli(args.model, "amplitude", d.amplitude))
    report = {
        "model": args.model, "n": args.n, "m": args.m, "e": e,
        "theta_deg": float(np.rad2deg(d.theta)), f"amplitude_{unit}": amp,
        "spectral_radius": d.spectral_radius, "margin": d.margin, "stability": d.stability,
        "multipliers": _complex_pairs(d.multipliers),
        "start": {"theta_deg": float(np.rad2deg(d.start[0])),
                  f"amplitude_{unit}": float(_to_cli(args.model, "amplitude", d.start[1])),
                  "spectral_radius": d.start[2]},
        "steps": d.steps,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"most robust ({args.n}, {args.m}) orbit at e = {e:g}: theta = {report['theta_deg']:.8g} deg, "
              f"amplitude = {amp:.8g} {unit}")
        print(f"  spectral radius {d.spectral_radius:.10g} (margin {d.margin:.6g}), {d.stability}; "
              f"start of the descent: {d.start[2]:.10g}")
    return 0


def _observations(text: str, model: str) -> list:
    """Parse ``THETA:LOW:HIGH,...`` or a JSON file ``[{"theta_deg": .., "interval": [lo, hi]}, ...]``."""
    if os.path.isfile(text):
        try:
            with open(text) as fh:
                rows = json.load(fh)
            items = [(float(r["theta_deg"]), float(r["interval"][0]), float(r["interval"][1])) for r in rows]
        except (OSError, ValueError, KeyError, TypeError, IndexError) as err:
            raise UserError(f"--observations {text}: expected a JSON list of "
                            f'{{"theta_deg": ..., "interval": [low, high]}} ({err})') from None
    else:
        items = []
        for chunk in str(text).split(","):
            parts = chunk.strip().split(":")
            try:
                theta, low, high = (float(p) for p in parts)
            except ValueError:
                raise UserError(f"--observations: {chunk!r} is not THETA:LOW:HIGH (and no such file)") from None
            items.append((theta, low, high))
    for theta, low, high in items:
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
            raise UserError(f"--observations: interval [{low:g}, {high:g}] at theta = {theta:g} needs 0 < LOW < HIGH")
    if not items:
        raise UserError("--observations: give at least one THETA:LOW:HIGH")
    return items


def _run_calibrate(args) -> int:
    from .optimise import calibrate

    items = _observations(args.observations, args.model)
    amp_range = _range(args.amplitude_range or _default_range(args.model, "amplitude"), "amplitude-range")
    e0 = parse_number(args.e0, "e0")
    if not 0.0 < e0 < 1.0:
        raise UserError(f"--e0 {e0:g}: must lie in (0, 1)")
    for theta, low, high in items:
        check_model_arguments(args.model, args.n, args.m, theta, e0, low, args.omega, args.g)
        check_model_arguments(args.model, args.n, args.m, theta, e0, high, args.omega, args.g)
    obs = [(float(np.deg2rad(t)), float(amplitude_to_internal(args.model, lo)),
            float(amplitude_to_internal(args.model, hi))) for t, lo, hi in items]
    try:
        c = calibrate(args.model, args.n, args.m, obs, e0=e0,
                      amplitude_range=tuple(float(amplitude_to_internal(args.model, a)) for a in amp_range),
                      omega=args.omega, g=args.g, steps=args.steps)
    except ValueError as err:
        raise UserError(str(err)) from None
    unit = amplitude_unit(args.model)
    report = {
        "model": args.model, "n": args.n, "m": args.m, "e": c.e, "loss": c.loss, "steps": c.steps, "e0": e0,
        "fit": [{"theta_deg": t, "observed": [lo, hi],
                 "predicted": [float(_to_cli(args.model, "amplitude", p[1])),
                               float(_to_cli(args.model, "amplitude", p[2]))],
                 "types": list(ty)} for (t, lo, hi), p, ty in zip(items, c.predicted, c.types)],
        "unit": unit,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"e = {c.e:.8f} (loss {c.loss:.3g}, {c.steps} steps from e0 = {e0:g})")
        for row in report["fit"]:
            print(f"  theta = {row['theta_deg']:g} deg: observed [{row['observed'][0]:g}, {row['observed'][1]:g}], "
                  f"predicted [{row['predicted'][0]:.6g}, {row['predicted'][1]:.6g}] {unit} "
                  f"({row['types'][0]} to {row['types'][1]})")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "boundary", help="stability boundaries of one orbit along a path, typed, and the stable intervals",
        description="Locate every stability boundary (fold, flip, Neimark-Sacker) and existence limit of an "
        "orbit along one parameter to ~1e-13 relative accuracy, and print the stable intervals.")
    add_model_arguments(p)
    p.add_argument("--param", choices=PARAMS, default="amplitude", help="the parameter that varies (default amplitude)")
    p.add_argument("--range", help="LO:HI of the varying parameter (deg for theta and rotational amplitudes; "
                   "default 0.1:45 deg, 0.001:2 m, 1:89 deg or 0:1)")
    p.add_argument("--samples", type=int, default=512, help="points of the uniform scan (default 512)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run_boundary)

    p = subparsers.add_parser(
        "trace", help="trace stability boundaries through a parameter plane (pseudo-arclength)",
        description="Trace the fold, flip, Neimark-Sacker and existence curves of an orbit in a plane of two of "
        "theta, e, amplitude, and report codimension-two points.")
    add_model_arguments(p)
    p.add_argument("--x", default="theta", help="horizontal parameter: theta, e or amplitude (default theta)")
    p.add_argument("--x-range", help="LO:HI of x (CLI units)")
    p.add_argument("--y", default="amplitude", help="vertical parameter (default amplitude)")
    p.add_argument("--y-range", help="LO:HI of y (CLI units)")
    p.add_argument("--coarse", default="24x24", help="NXxNY of the seeding sweep (default 24x24)")
    p.add_argument("--max-points", type=int, default=400, help="points per curve and direction (default 400)")
    p.add_argument("--out", help="write the curves as JSON to this file")
    p.add_argument("--json", action="store_true", help="also print the JSON")
    p.set_defaults(func=_run_trace)

    p = subparsers.add_parser(
        "design", help="the (theta, A) of least spectral radius for a given e (optax)",
        description="Minimise the spectral radius of an orbit over (theta, A) at fixed e: the most robust "
        "sensorless juggling.")
    add_model_arguments(p, amplitude=False)
    p.add_argument("--theta-range", default="5:60", help="LO:HI of theta, deg (default 5:60)")
    p.add_argument("--amplitude-range", help="LO:HI of the amplitude (deg for rotational; default 0.1:45 deg)")
    p.add_argument("--steps", type=int, default=150, help="Adam steps per stage (default 150)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run_design)

    p = subparsers.add_parser(
        "calibrate", help="estimate e from observed stable amplitude intervals (optax)",
        description="Estimate the coefficient of restitution from stable amplitude intervals observed at a few "
        "wedge angles (the experiment of Fig. 10), by gradient descent through the boundary locations.")
    add_model_arguments(p, amplitude=False)
    p.add_argument("--observations", required=True,
                   help='THETA:LOW:HIGH,... (deg) or a JSON file [{"theta_deg": 30, "interval": [7.04, 8.17]}, ...]')
    p.add_argument("--e0", default="0.5", help="starting estimate of e (default 0.5)")
    p.add_argument("--amplitude-range", help="LO:HI in which the boundaries are searched (default 0.1:45 deg)")
    p.add_argument("--steps", type=int, default=300, help="Adam steps per stage (default 300)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run_calibrate)
