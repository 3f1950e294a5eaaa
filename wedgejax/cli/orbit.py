"""``wedgejax orbit``: one periodic orbit, its multipliers and its stability class."""

from __future__ import annotations

import json

from .args import STATE_UNITS, add_model_arguments, complex_pairs, family, finite_or_none, model_point


def _analyse(model: str, n: int, m: int, theta, e, amplitude, omega, g):
    """Return the analysis of the orbit and its minimum amplitude (58) where known (NaN elsewhere)."""
    import jax.numpy as jnp

    from ..family import analyse
    from ..orbits import rotational_minimum_amplitude

    a = analyse(model, n, m, theta, e, amplitude, omega, g)
    floor = rotational_minimum_amplitude(m, theta, e) if model == "rotational" and n == 2 * m - 1 else jnp.nan
    return a, floor


def _jitted_analyse(model, n, m, *args):
    import jax

    global _ANALYSE_JIT
    if _ANALYSE_JIT is None:
        _ANALYSE_JIT = jax.jit(_analyse, static_argnums=(0, 1, 2))
    return _ANALYSE_JIT(model, n, m, *args)


_ANALYSE_JIT = None
_ANALYSE = _jitted_analyse


def orbit_report(model: str, n: int, m: int, theta_deg: float, e: float, amplitude: float, omega: float,
                 g: float) -> dict:
    """Return the JSON-ready description of one orbit (the output of ``wedgejax orbit``).

    ``theta_deg`` in degrees (ignored by ``square``: 45), ``amplitude`` in the model's command-line
    unit (degrees or metres). One compiled call: eager evaluation of the nested solvers of the
    exact model is several times slower, and compiling the minimum amplitude apart costs more than it.
    """
    import jax
    import numpy as np

    from ..multipliers import LABELS
    from ..reasons import Reason

    fam = family(model)
    if not fam.uses_theta:
        theta_deg = 45.0  # the cartoon of Fig. 5 is the square wedge
    from .cache import run_program

    # One program: loaded from the program store where the cache is on (no tracing), else compiled here.
    args = tuple(np.float64(v) for v in (np.deg2rad(theta_deg), e, fam.to_internal(amplitude), omega, g))
    a, floor = run_program(_ANALYSE, (model, n, m), args)
    reason = Reason(int(a.reason))
    exists = bool(a.exists)
    report = {
        "model": model,
        "n": n,
        "m": m,
        "period": int(a.flight_times.shape[-1]),
        "parameters": {"theta_deg": theta_deg, "e": e, fam.amplitude_key: amplitude,
                       "omega_rad_per_s": omega, "g_m_per_s2": g},
        "exists": exists,
        "reason": reason.name.lower(),
        "reason_text": reason.text,
        "stability": LABELS[int(a.stability)],
        "spectral_radius": finite_or_none(a.spectral_radius) if exists else None,
        "multipliers": complex_pairs(a.multipliers) if exists else [],
        "state": {k: finite_or_none(v) for k, v in a.state._asdict().items()},
        "state_units": dict(STATE_UNITS),
        "flight_times": [finite_or_none(t) for t in np.asarray(a.flight_times).ravel()],
        "flight_times_unit": "s",
    }
    if model == "rotational" and n == 2 * m - 1:
        report["minimum_amplitude_deg"] = float(np.rad2deg(floor))
    return report


def _run(args) -> int:
    point = model_point(args)
    theta, e, amplitude = point["theta"], point["e"], point["amplitude"]
    report = orbit_report(args.model, args.n, args.m, theta, e, amplitude, args.omega, args.g)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    unit = family(args.model).cli_amplitude_unit
    print(f"{args.model} ({args.n}, {args.m}) orbit at theta = {theta:g} deg, e = {e:g}, "
          f"amplitude = {amplitude:g} {unit}, omega = {args.omega:g} rad/s, g = {args.g:g} m/s^2")
    if not report["exists"]:
        print(f"  no orbit: {report['reason_text']}")
        return 0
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
    p.set_defaults(func=_run)
