"""Command-line front end: ``wedgejax VERB ...``.

Each verb lives in its own module exposing ``register(subparsers)``; this module holds what they
share: float64, the model arguments (degrees on the command line, radians inside), the
``START:STOP:COUNT`` grid syntax, and one-line errors instead of tracebacks.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys

import numpy as np

# Modules that register verbs, in the order --help lists them.
VERB_MODULES = (
    "wedgejax.cli",  # orbit
    "wedgejax.cli_sweep",  # sweep
    "wedgejax.cli_boundary",  # boundary, trace, design, calibrate
    "wedgejax.cli_simulate",  # simulate, basins, animate
    "wedgejax.figures.cli",  # figures
)

MODEL_HELP = (
    "rotational: small-amplitude rotational wedge (Section V, amplitude in degrees); "
    "linear: edges vibrating along their normals (Section IV, amplitude in metres); "
    "square: the cartoon square wedge of Fig. 5 (linear at theta = 45 deg); "
    "exact: the rotational wedge without the small-angle assumption (amplitude in degrees)"
)


class UserError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


def enable_x64() -> None:
    """Switch JAX to float64 (the command line always decides stability in double precision)."""
    import jax

    jax.config.update("jax_enable_x64", True)


def parse_grid(text: str, name: str) -> np.ndarray:
    """Parse ``START:STOP:COUNT`` (inclusive linspace) or a single number into a 1-D array."""
    parts = str(text).split(":")
    try:
        if len(parts) == 1:
            return np.array([float(parts[0])])
        if len(parts) == 3:
            start, stop, count = float(parts[0]), float(parts[1]), parts[2]
            if int(float(count)) != float(count):
                raise UserError(f"--{name} {text}: COUNT must be an integer")
            count = int(float(count))
            if count < 1:
                raise UserError(f"--{name} {text}: COUNT = {count} must be >= 1")
            if count > 1 and start == stop:
                raise UserError(f"--{name} {text}: empty range (START = STOP with COUNT > 1)")
            return np.linspace(start, stop, count)
    except ValueError:
        pass
    raise UserError(f"--{name} {text!r}: expected a number or START:STOP:COUNT")


def add_model_arguments(parser: argparse.ArgumentParser, *, grids: bool = False, amplitude: bool = True) -> None:
    """Add ``--model --n --m --theta --e --amplitude --omega --g`` with their units."""
    value = "START:STOP:COUNT or a number" if grids else "a number"
    parser.add_argument("--model", default="rotational", help=MODEL_HELP)
    parser.add_argument("--n", type=int, default=1,
                        help="frequency-locking index n >= 1: n drive periods per period (37)")
    parser.add_argument("--m", type=int, default=1,
                        help="index 1 <= m <= n: right-to-left flight of (2m - 1) half periods (38)")
    parser.add_argument("--theta", default="30", help=f"edge angle from the vertical, degrees in (0, 90) ({value})")
    parser.add_argument("--e", default="0.5", help=f"coefficient of restitution in [0, 1] ({value})")
    if amplitude:
        parser.add_argument(
            "--amplitude", default="10",
            help=f"drive amplitude: degrees for rotational, metres for linear/square ({value})",
        )
    parser.add_argument("--omega", type=float, default=2.0 * math.pi,
                        help="drive frequency omega, rad/s (default 2 pi)")
    parser.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2 (default 9.81)")


def check_model_arguments(model: str, n: int, m: int, theta_deg, e, amplitude=None, omega=None, g=None) -> None:
    """Validate the shared arguments; raise :class:`UserError` naming the first bad value."""
    from .family import MODELS
    from .params import check_amplitude, check_orbit_indices, check_positive, check_restitution, check_theta_deg

    known = MODELS
    if model not in known:
        raise UserError(f"unknown model {model!r}; choose one of: {', '.join(known)}")
    try:
        check_orbit_indices(n, m)
        check_theta_deg(theta_deg)
        check_restitution(e)
        if amplitude is not None:
            check_amplitude(amplitude)
        if omega is not None:
            check_positive(omega, "omega")
        if g is not None:
            check_positive(g, "g")
    except ValueError as err:
        raise UserError(str(err)) from None


def amplitude_to_internal(model: str, amplitude):
    """Convert a command-line amplitude (degrees for angle models) to the package's units."""
    return np.deg2rad(amplitude) if model in ("rotational", "exact") else np.asarray(amplitude, dtype=float)


def amplitude_unit(model: str) -> str:
    return "deg" if model in ("rotational", "exact") else "m"


# ----------------------------------------------------------------------------------------
# wedgejax orbit
# ----------------------------------------------------------------------------------------


def _complex_pairs(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.asarray(z).ravel()]


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def orbit_report(
    model: str, n: int, m: int, theta_deg: float, e: float, amplitude: float, omega: float, g: float
) -> dict:
    """Return the JSON-ready description of one orbit (the output of ``wedgejax orbit``)."""
    from .family import analyse
    from .multipliers import LABELS
    from .reasons import Reason

    if model == "square":
        theta_deg = 45.0  # the cartoon of Fig. 5 is the square wedge whatever --theta says
    import jax

    # One compiled call: eager evaluation of the exact model's nested solvers is several times slower.
    run = jax.jit(analyse, static_argnums=(0, 1, 2))
    a = run(model, n, m, np.deg2rad(theta_deg), e, amplitude_to_internal(model, amplitude), omega, g)
    reason = Reason(int(a.reason))
    exists = bool(a.exists)
    state = {k: _finite_or_none(v) for k, v in a.state._asdict().items()}
    report = {
        "model": model,
        "n": n,
        "m": m,
        "period": int(a.flight_times.shape[-1]),
        "parameters": {"theta_deg": theta_deg, "e": e, f"amplitude_{amplitude_unit(model)}": amplitude,
                       "omega_rad_per_s": omega, "g_m_per_s2": g},
        "exists": exists,
        "reason": reason.name.lower(),
        "reason_text": reason.text,
        "stability": LABELS[int(a.stability)],
        "spectral_radius": _finite_or_none(a.spectral_radius) if exists else None,
        "multipliers": _complex_pairs(a.multipliers) if exists else [],
        "state": state,
        "state_units": {"vr": "m/s (v_r / cos theta)", "vn": "m/s (v_n / sin theta)", "r": "m (r / cos theta)",
                        "phase": "rad (omega t at the right-edge impact)"},
        "flight_times": [_finite_or_none(t) for t in np.asarray(a.flight_times).ravel()],
        "flight_times_unit": "s",
    }
    if model == "rotational" and n == 2 * m - 1:
        from .orbits import rotational_minimum_amplitude

        report["minimum_amplitude_deg"] = float(np.rad2deg(rotational_minimum_amplitude(m, np.deg2rad(theta_deg), e)))
    return report


def parse_number(text: str, name: str) -> float:
    """Parse one number given on the command line (``parse_grid`` syntax, exactly one value)."""
    values = parse_grid(text, name)
    if values.size != 1:
        raise UserError(f"--{name} {text}: give a single number here")
    return float(values[0])


def _run_orbit(args) -> int:
    theta, e = parse_number(args.theta, "theta"), parse_number(args.e, "e")
    amplitude = parse_number(args.amplitude, "amplitude")
    check_model_arguments(args.model, args.n, args.m, theta, e, amplitude, args.omega, args.g)
    report = orbit_report(args.model, args.n, args.m, theta, e, amplitude, args.omega, args.g)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        theta_used = report["parameters"]["theta_deg"]
        print(f"{args.model} ({args.n}, {args.m}) orbit at theta = {theta_used:g} deg, e = {e:g}, "
              f"amplitude = {amplitude:g} {amplitude_unit(args.model)}")
        if not report["exists"]:
            print(f"  no orbit: {report['reason_text']}")
        else:
            print(f"  stability: {report['stability']}, spectral radius {report['spectral_radius']:.12g}")
            s = report["state"]
            print(f"  state: V_r = {s['vr']:.6g} m/s, |V_n| = {s['vn']:.6g} m/s, R = {s['r']:.6g} m, "
                  f"phase = {s['phase']:.6g} rad")
            print("  flight times: " + ", ".join(f"{t:.6g} s" for t in report["flight_times"]))
            print("  multipliers: " + ", ".join(f"{re:+.6g}{im:+.6g}j" for re, im in report["multipliers"]))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("orbit", help="one periodic orbit: existence, multipliers, stability",
                              description="Print one periodic orbit, its multipliers and its stability class.")
    add_model_arguments(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run_orbit)


# ----------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wedgejax",
        description="Stability of bounce-juggling orbits in the vibrating wedge billiard "
        "(Ronsse, Lefevre & Sepulchre 2007).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"wedgejax {__version__}")
    subparsers = parser.add_subparsers(dest="verb", metavar="VERB")
    for name in VERB_MODULES:
        try:
            module = sys.modules[__name__] if name == __name__ else importlib.import_module(name)
        except ModuleNotFoundError as err:
            if name.startswith(str(err.name)):  # a verb module not written yet
                continue
            raise
        module.register(subparsers)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    enable_x64()
    try:
        return int(args.func(args) or 0)
    except UserError as err:
        print(f"wedgejax {args.verb}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `wedgejax orbit | head -1`
        sys.stdout = None
        return 0
    except KeyboardInterrupt:
        print(f"wedgejax {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
