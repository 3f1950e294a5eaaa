"""``wedgejax simulate``: iterate the impact map from an orbit (optionally perturbed) and save the impacts.

Also what ``basins`` and ``animate`` share with it: the orbit to start from, the start state, and
the one convention for perturbations. A state is the paper's scaled post-impact state
``(V_r, |V_n|, R, phase)`` in m/s, m/s, m, rad (:data:`START_HELP`); ``--perturb P`` adds ``P``
times a random unit vector of those coordinates, taken as plain numbers ("state units"); the
distances printed are dimensionless (:data:`DISTANCE_UNIT`).
"""

from __future__ import annotations

import json
import math

from .args import (
    STATE_UNITS,
    UserError,
    add_model_arguments,
    atomic_output,
    check_output,
    family,
    finite_or_none,
    model_point,
    positive_int,
)

START_HELP = ("start state VR,VN,R,PHASE in m/s, m/s, m, rad: the scaled variables v_r / cos theta, v_n / sin theta, "
              "r / cos theta and omega t, just after a right-edge impact (default: the orbit's state)")
PERTURB_HELP = ("start this far from --start (or the orbit) along a random unit vector of (VR, VN, R, PHASE), in "
                "state units (m/s, m/s, m and rad taken as plain numbers)")
PERTURB_UNIT = "state units: Euclidean length of the offset of (VR, VN, R, PHASE) in m/s, m/s, m, rad"
DISTANCE_UNIT = "dimensionless max-norm: velocities / |V_n*|, positions / R*, phase in rad"
BYTES_PER_IMPACT = 160  # states, times, flight times, reasons and distances, with the copies made on the way


def available_memory() -> float:
    """Return the bytes of memory available (MemAvailable on Linux, else the physical memory)."""
    import os

    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8e9


def check_memory(option: str, count: int, bytes_each: float, what: str) -> None:
    """Refuse ``count`` items of ``bytes_each`` bytes if they would not fit in the memory available."""
    need, have = count * bytes_each, available_memory()
    if need > 0.5 * have:
        raise UserError(f"--{option} {count}: {what} need about {need / 1e9:.3g} GB of memory, more than half of "
                        f"the {have / 1e9:.3g} GB available; ask for fewer")


def model_metadata(args) -> dict:
    """Return the validated model point as the metadata of an output (degrees and the CLI's units)."""
    point = model_point(args)
    fam = family(args.model)
    return {"model": args.model, "n": args.n, "m": args.m, "theta_deg": point["theta"], "e": point["e"],
            fam.amplitude_key: point["amplitude"], "omega_rad_per_s": args.omega, "g_m_per_s2": args.g,
            "_amplitude": point["amplitude"]}


def metadata(point: dict, **extra) -> dict:
    meta = {k: v for k, v in point.items() if not k.startswith("_")}
    meta.update(extra)
    return meta


def orbit_at(point: dict):
    """Return the orbit at ``point``; UserError if it does not exist (nothing to start from)."""
    import jax

    from ..family import orbit_of
    from ..reasons import Reason

    # Compiled: the rho solve of (52) runs several times faster than op by op.
    orbit = jax.jit(orbit_of, static_argnums=(0, 1, 2))(
        point["model"], point["n"], point["m"], math.radians(point["theta_deg"]), point["e"],
        family(point["model"]).to_internal(point["_amplitude"]), point["omega_rad_per_s"], point["g_m_per_s2"])
    if not bool(orbit.exists):
        reason = Reason(int(orbit.reason))
        raise UserError(f"the ({point['n']}, {point['m']}) {point['model']} orbit does not exist at these parameters "
                        f"({reason.name.lower()}: {reason.text}); nothing to start from")
    return orbit


def parse_start(args):
    """Return ``--start`` as four finite numbers, or None; checks ``--perturb`` too (before any computation)."""
    size = args.perturb
    if not (math.isfinite(size) and size >= 0.0):
        raise UserError(f"--perturb {size:g} must be a finite number >= 0")
    text = getattr(args, "start", None)
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise UserError(f"--start {text!r}: expected four finite numbers VR,VN,R,PHASE (m/s, m/s, m, rad)")
    return values


def start_state(orbit, args, start=None):
    """Return ``(state, direction)``: ``start`` (or the orbit's state) moved by ``--perturb`` along a random
    unit vector of the active coordinates."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ..orbits import active_coordinates
    from ..params import State

    x = np.asarray(orbit.state.vector(), dtype=float) if start is None else np.asarray(start, dtype=float)
    size = args.perturb
    direction = np.zeros(4)
    if size > 0:
        d = active_coordinates(orbit.params)
        v = np.asarray(jax.random.normal(jax.random.PRNGKey(args.seed), (d,)))
        direction[:d] = v / np.linalg.norm(v)
    return State.from_vector(jnp.asarray(x + size * direction)), direction


def _seed(text: str) -> int:
    """Return ``--seed`` as an int that ``jax.random.PRNGKey`` takes (a 64-bit signed integer)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or not -(2**63) <= value < 2**63:
        raise argparse.ArgumentTypeError(f"--seed must be a whole number from -2**63 to 2**63 - 1, got {text!r}")
    return value


def add_start_arguments(p) -> None:
    """Add ``--perturb`` and ``--seed`` (the start's offset from the orbit)."""
    p.add_argument("--perturb", type=float, default=0.0, help=PERTURB_HELP)
    p.add_argument("--seed", type=_seed, default=0, help="seed of the random perturbation direction (with --perturb)")


def _trajectory(start, orbit, impacts: int):
    """Return the simulation and everything printed about it, as one compiled program (one compilation,
    cached across runs, instead of one per operation)."""
    from .. import simulate as sm
    from ..multipliers import orbit_stability

    sim = sm.simulate(start, orbit.params, impacts)
    states, times, edges = sm.prepend(start, sim)
    dist = sm.distance_to_orbit(sim, orbit)
    d0 = sm.max_norm(sm.scaled_difference(start, orbit.state, orbit.params, sm.orbit_scale(orbit)))
    k = orbit.period
    per_period = dist[k - 1::k]
    rate = sm.fit_decay_rate(per_period[:, None], max(per_period.shape[0] // 6, 1), 1e-12, 1e-1)
    return sim, states, times, edges, dist, d0, orbit_stability(orbit).spectral_radius, rate


def _run(args) -> int:
    import jax
    import numpy as np

    from ..reasons import Reason

    point = model_metadata(args)
    positive_int("impacts", args.impacts)
    check_memory("impacts", args.impacts, BYTES_PER_IMPACT, "the impacts")
    out = check_output(args.out, (".npz",)) if args.out else None
    given_start = parse_start(args)
    orbit = orbit_at(point)
    start, direction = start_state(orbit, args, given_start)
    sim, states, times, edges, dist, d0, radius, rate = jax.jit(_trajectory, static_argnums=2)(
        start, orbit, args.impacts)
    dist, d0, radius, rate = np.asarray(dist), float(d0), float(radius), float(rate)
    reasons = np.asarray(sim.reasons)
    failed = np.flatnonzero(reasons != Reason.OK)
    reason = Reason(int(reasons[-1]))
    k = orbit.period
    start_vector = [finite_or_none(v) for v in np.asarray(start.vector())]
    summary = metadata(
        point, period=k, impacts=args.impacts, perturb=args.perturb, perturb_unit=PERTURB_UNIT, seed=args.seed,
        perturb_direction=direction.tolist(), start=start_vector,
        completed_impacts=int(failed[0]) if failed.size else args.impacts,
        reason=reason.name.lower(), reason_text=reason.text,
        distance_start=d0, distance_end=float(dist[-1]) if math.isfinite(dist[-1]) else None,
        decay_per_period=rate if math.isfinite(rate) else None, spectral_radius=radius,
        state_columns=["vr", "vn", "r", "phase"],
        units={**STATE_UNITS, "phase": "rad in [0, 2 pi), omega t (+ pi on the left edge)",
               "times": "s since the start impact", "distance": DISTANCE_UNIT, "perturb": PERTURB_UNIT},
    )
    if out:
        with atomic_output(out) as tmp:
            np.savez(tmp, states=np.asarray(states.vector()), times=np.asarray(times), edges=np.asarray(edges),
                     flight_times=np.asarray(sim.flight_times), reasons=reasons,
                     distance=np.concatenate([[d0], dist]), metadata=np.array(json.dumps(summary)))
        summary["out"] = str(out)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    unit = family(args.model).cli_amplitude_unit
    print(f"{args.model} ({args.n}, {args.m}) orbit at theta = {point['theta_deg']:g} deg, e = {point['e']:g}, "
          f"amplitude = {point['_amplitude']:g} {unit}: period {k}, spectral radius {radius:.6g}")
    vr, vn, r, phase = (v if v is not None else math.nan for v in start_vector)
    origin = "--start" if given_start is not None else "the orbit's state"
    moved = f" + {args.perturb:g} state units (m/s, m/s, m, rad) along a random direction" if args.perturb > 0 else ""
    print(f"  start: {origin}{moved}: V_r = {vr:.6g} m/s, |V_n| = {vn:.6g} m/s, R = {r:.6g} m, phase = {phase:.6g} rad")
    if failed.size:
        print(f"  stopped after {failed[0]} of {args.impacts} impacts: {reason.text}")
    else:
        print(f"  {args.impacts} impacts, all admissible")
    end = summary["distance_end"]
    print(f"  distance to the orbit ({DISTANCE_UNIT}): {d0:.3e} at the start, "
          + (f"{end:.3e} after the last impact" if end is not None else "undefined at the end"))
    if summary["decay_per_period"] is not None and (args.perturb > 0 or given_start is not None):
        verb = "decays" if rate < 1 else "grows"
        print(f"  perturbation {verb} by a factor {rate:.6g} per period (spectral radius {radius:.6g})")
    if out:
        print(f"  wrote {out}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="iterate the impact map from an orbit (optionally perturbed); save the impacts",
        description="Simulate N impacts from the (n, m) orbit's state (or --start), optionally perturbed; "
                    "print the distance to the orbit and save states, impact times and reason codes as .npz. "
                    f"States are in m/s, m/s, m, rad; distances are {DISTANCE_UNIT}.")
    add_model_arguments(p)
    p.add_argument("--impacts", type=int, default=200, help="number of impacts, >= 1")
    add_start_arguments(p)
    p.add_argument("--start", help=START_HELP)
    p.add_argument("--out", help="write the impacts to this .npz file (states, times, reasons, metadata)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_run)
