"""Command-line verbs of the simulation: ``wedgejax simulate``, ``wedgejax basins``, ``wedgejax animate``.

Each starts from the (n, m) orbit of a model (:func:`wedgejax.family.orbit_of`) at one parameter
point: ``simulate`` iterates the map from the orbit (optionally perturbed) and saves the impacts as
``.npz`` (readable by NumPy alone); ``basins`` classifies a grid of starts through the orbit
(:mod:`wedgejax.basins`) and saves the labels as ``.npz`` and/or a labelled image; ``animate``
writes a GIF/MP4 of the ball and the moving edges (:mod:`wedgejax.animate`), two pucks for the shower.
"""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np

from .cli import (
    UserError,
    add_model_arguments,
    amplitude_to_internal,
    amplitude_unit,
    check_model_arguments,
    parse_grid,
    parse_number,
)

IMAGE_SUFFIXES = (".png", ".pdf", ".svg")



def _model_point(args) -> dict:
    """Validate the model arguments and return them as numbers (degrees and the CLI's units)."""
    theta, e = parse_number(args.theta, "theta"), parse_number(args.e, "e")
    amplitude = parse_number(args.amplitude, "amplitude")
    check_model_arguments(args.model, args.n, args.m, theta, e, amplitude, args.omega, args.g)
    return {"model": args.model, "n": args.n, "m": args.m, "theta_deg": theta, "e": e,
            f"amplitude_{amplitude_unit(args.model)}": amplitude, "omega_rad_per_s": args.omega,
            "g_m_per_s2": args.g, "_amplitude": amplitude}


def _orbit(point: dict):
    """Return the orbit at ``point``; UserError if it does not exist (nothing to start from)."""
    import jax

    from .family import orbit_of
    from .reasons import Reason

    # Compiled: the rho solve of (52) runs several times faster than op by op.
    orbit = jax.jit(orbit_of, static_argnums=(0, 1, 2))(
        point["model"], point["n"], point["m"], math.radians(point["theta_deg"]), point["e"],
        amplitude_to_internal(point["model"], point["_amplitude"]), point["omega_rad_per_s"], point["g_m_per_s2"])
    if not bool(orbit.exists):
        reason = Reason(int(orbit.reason))
        raise UserError(f"the ({point['n']}, {point['m']}) {point['model']} orbit does not exist at these parameters "
                        f"({reason.name.lower()}: {reason.text}); nothing to start from")
    return orbit


def _metadata(point: dict, **extra) -> dict:
    meta = {k: v for k, v in point.items() if not k.startswith("_")}
    meta.update(extra)
    return meta


def _start(orbit, args):
    """Return the start: the orbit's state, or ``--start``, moved by ``--perturb`` along a random direction."""
    import jax
    import jax.numpy as jnp

    from .orbits import active_coordinates
    from .params import State

    x = np.asarray(orbit.state.vector(), dtype=float)
    if getattr(args, "start", None):
        try:
            values = [float(v) for v in args.start.split(",")]
        except ValueError:
            values = []
        if len(values) != 4 or not all(math.isfinite(v) for v in values):
            raise UserError(f"--start {args.start!r}: expected four numbers VR,VN,R,PHASE")
        x = np.asarray(values)
    size = getattr(args, "perturb", 0.0) or 0.0
    if not (size >= 0.0 and math.isfinite(size)):
        raise UserError(f"--perturb {size:g} must be a finite number >= 0")
    direction = np.zeros(4)
    if size > 0:
        d = active_coordinates(orbit.params)
        v = np.asarray(jax.random.normal(jax.random.PRNGKey(args.seed), (d,)))
        direction[:d] = v / np.linalg.norm(v)
    return State.from_vector(jnp.asarray(x + size * direction)), direction


# ----------------------------------------------------------------------------------------
# wedgejax simulate
# ----------------------------------------------------------------------------------------


def _run_simulate(args) -> int:
    import jax
    import jax.numpy as jnp

    from .multipliers import orbit_stability
    from .reasons import Reason
    from .simulate import distance_to_orbit, fit_decay_rate, max_norm, orbit_scale, prepend, scaled_difference, simulate

    point = _model_point(args)
    if args.impacts < 1:
        raise UserError(f"--impacts {args.impacts} must be >= 1")
    if args.out and pathlib.Path(args.out).suffix.lower() != ".npz":
        raise UserError(f"--out {args.out}: write a .npz file")
    orbit = _orbit(point)
    start, direction = _start(orbit, args)
    sim = simulate(start, orbit.params, args.impacts)
    states, times, edges = prepend(start, sim)
    dist = np.asarray(distance_to_orbit(sim, orbit))
    d0 = float(max_norm(scaled_difference(start, orbit.state, orbit.params, orbit_scale(orbit))))
    reasons = np.asarray(sim.reasons)
    failed = np.flatnonzero(reasons != Reason.OK)
    reason = Reason(int(reasons[-1]))
    k = orbit.period
    radius = float(jax.jit(orbit_stability)(orbit).spectral_radius)
    per_period = dist[k - 1::k]
    rate = float(fit_decay_rate(jnp.asarray(per_period)[:, None], max(len(per_period) // 6, 1), 1e-12, 1e-1))
    summary = _metadata(
        point, period=k, impacts=args.impacts, perturb=args.perturb, seed=args.seed,
        perturb_direction=direction.tolist(),
        completed_impacts=int(failed[0]) if failed.size else args.impacts,
        reason=reason.name.lower(), reason_text=reason.text,
        distance_start=d0, distance_end=float(dist[-1]) if math.isfinite(dist[-1]) else None,
        decay_per_period=rate if math.isfinite(rate) else None, spectral_radius=radius,
        state_columns=["vr", "vn", "r", "phase"],
        units={"vr": "m/s (v_r / cos theta)", "vn": "m/s (v_n / sin theta)", "r": "m (r / cos theta)",
               "phase": "rad in [0, 2 pi), omega t (+ pi on the left edge)", "times": "s since the start impact",
               "distance": "max-norm, velocities / |V_n*|, positions / R*, phases in rad"},
    )
    if args.out:
        out = pathlib.Path(args.out)
        np.savez(out, states=np.asarray(states.vector()), times=np.asarray(times), edges=np.asarray(edges),
                 flight_times=np.asarray(sim.flight_times), reasons=reasons,
                 distance=np.concatenate([[d0], dist]), metadata=np.array(json.dumps(summary)))
        summary["out"] = str(out)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{args.model} ({args.n}, {args.m}) orbit at theta = {point['theta_deg']:g} deg, e = {point['e']:g}, "
          f"amplitude = {point['_amplitude']:g} {amplitude_unit(args.model)}: period {k}, "
          f"spectral radius {radius:.6g}")
    if failed.size:
        print(f"  stopped after {failed[0]} of {args.impacts} impacts: {reason.text}")
    else:
        print(f"  {args.impacts} impacts, all admissible")
    end = summary["distance_end"]
    print(f"  distance to the orbit: {d0:.3e} at the start, "
          + (f"{end:.3e} after the last impact" if end is not None else "undefined at the end"))
    if summary["decay_per_period"] is not None and args.perturb > 0:
        verb = "decays" if rate < 1 else "grows"
        print(f"  perturbation {verb} by a factor {rate:.6g} per period (spectral radius {radius:.6g})")
    if args.out:
        print(f"  wrote {args.out}")
    return 0


# ----------------------------------------------------------------------------------------
# wedgejax basins
# ----------------------------------------------------------------------------------------

COORDINATES = ("vr", "vn", "r", "phase")


def _run_basins(args) -> int:
    from . import basins as bs

    point = _model_point(args)
    for name in (args.x, args.y):
        if name not in COORDINATES:
            raise UserError(f"unknown coordinate {name!r}; choose one of: {', '.join(COORDINATES)}")
    if args.x == args.y:
        raise UserError(f"--x and --y are both {args.x!r}: choose two different coordinates")
    if args.impacts < 2:
        raise UserError(f"--impacts {args.impacts} must be >= 2")
    if not 1 <= args.max_period <= 16:
        raise UserError(f"--max-period {args.max_period} must be between 1 and 16")
    xs, ys = parse_grid(args.x_range, "x-range"), parse_grid(args.y_range, "y-range")
    outs = [pathlib.Path(p) for p in (args.out or [])]
    for out in outs:
        if out.suffix.lower() not in (".npz",) + IMAGE_SUFFIXES:
            raise UserError(f"--out {out}: write a .npz file or an image ({', '.join(IMAGE_SUFFIXES)})")
    orbit = _orbit(point)
    starts = bs.slice_starts(orbit, args.y, ys, args.x, xs, relative=not args.absolute)
    result = bs.classify(starts, orbit, impacts=args.impacts, max_period=args.max_period)
    fractions = bs.fractions(result)
    label = np.asarray(result.label)
    units = "rad" if not args.absolute else "state units"
    meta = _metadata(point, x=args.x, y=args.y, relative=not args.absolute, impacts=args.impacts,
                     max_period=args.max_period, labels=list(bs.LABELS), fractions=fractions,
                     offsets_unit={"vr": "|V_n*|" if not args.absolute else "m/s",
                                   "vn": "|V_n*|" if not args.absolute else "m/s",
                                   "r": "R*" if not args.absolute else "m", "phase": "rad"},
                     orbit_state=[float(v) for v in np.asarray(orbit.state.vector())], period=orbit.period)
    for out in outs:
        if out.suffix.lower() == ".npz":
            np.savez(out, label=label, reason=np.asarray(result.reason), period=np.asarray(result.period),
                     distance=np.asarray(result.distance), x=xs, y=ys, metadata=np.array(json.dumps(meta)))
        else:
            from .figures.basins import plot_basin

            plot_basin(out, label, xs, ys, args.x, args.y, relative=not args.absolute,
                       title=f"{args.model} ({args.n}, {args.m}), theta = {point['theta_deg']:g} deg, "
                             f"e = {point['e']:g}, A = {point['_amplitude']:g} {amplitude_unit(args.model)}")
    if args.json:
        print(json.dumps(meta, indent=2))
        return 0
    print(f"basins of the {args.model} ({args.n}, {args.m}) orbit over {label.size} starts "
          f"({args.y} x {args.x}, offsets from the orbit, {units} / relative), {args.impacts} impacts:")
    for name, frac in fractions.items():
        if frac > 0:
            print(f"  {name:14s} {100 * frac:6.2f} %")
    for out in outs:
        print(f"  wrote {out}")
    return 0


# ----------------------------------------------------------------------------------------
# wedgejax animate
# ----------------------------------------------------------------------------------------


def _run_animate(args) -> int:
    from .animate import juggling_frames, write_animation

    point = _model_point(args)
    out = pathlib.Path(args.out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise UserError(f"--out {args.out}: write a .gif or .mp4 file")
    if not 1 <= args.pucks <= 8:
        raise UserError(f"--pucks {args.pucks} must be between 1 and 8")
    for name in ("duration", "fps"):
        value = getattr(args, name)
        if not (value > 0 and math.isfinite(value)):
            raise UserError(f"--{name} {value:g} must be a finite number > 0")
    if args.duration * args.fps > 5000:
        raise UserError(f"--duration {args.duration:g} at --fps {args.fps:g} is over 5000 frames")
    orbit = _orbit(point)
    start, _ = _start(orbit, args)
    separation = args.separation if args.separation is not None else 2.0 * math.pi / args.omega
    frames = juggling_frames(start, orbit.params, args.duration, args.fps, args.pucks, separation)
    title = f"{args.model} ({args.n}, {args.m}), theta = {point['theta_deg']:g} deg"
    if args.pucks > 1:
        title += f", {args.pucks} pucks"
    try:
        write_animation(frames, out, args.fps, args.dpi, title)
    except ValueError as err:
        raise UserError(str(err)) from None
    stopped = np.isnan(frames.balls[:, -1, 0])
    print(f"wrote {out}: {len(frames.t)} frames at {args.fps:g} fps, {args.pucks} puck(s)"
          + (" (a puck stopped bouncing: an inadmissible flight)" if stopped.any() else ""))
    return 0


# ----------------------------------------------------------------------------------------


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="iterate the impact map from an orbit (optionally perturbed); save the impacts",
        description="Simulate N impacts from the (n, m) orbit's state (or --start), optionally perturbed; "
                    "print the distance to the orbit and save states, impact times and reason codes as .npz.")
    add_model_arguments(p)
    p.add_argument("--impacts", type=int, default=200, help="number of impacts (default 200)")
    p.add_argument("--perturb", type=float, default=0.0,
                   help="start this far from the orbit along a random direction (state units; default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random perturbation direction")
    p.add_argument("--start", help="start state VR,VN,R,PHASE (scaled variables, after a right-edge impact) "
                                   "instead of the orbit's")
    p.add_argument("--out", help="write the impacts to this .npz file (states, times, reasons, metadata)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=_run_simulate)

    p = subparsers.add_parser(
        "basins", help="basins of attraction over a 2-D slice of starts through an orbit",
        description="Classify a grid of starts (offsets of two state coordinates from the orbit's state) by "
                    "what they converge to: the target orbit, its mirror, another orbit, nothing (not "
                    "converged), or no further impact (escaped).")
    add_model_arguments(p)
    p.add_argument("--x", default="phase", help="coordinate along x: vr, vn, r or phase (default phase)")
    p.add_argument("--y", default="vn", help="coordinate along y (default vn)")
    p.add_argument("--x-range", default="-1.5:1.5:121",
                   help="offsets along x, START:STOP:COUNT (radians for phase; velocities in units of |V_n*| and "
                        "r in units of R* unless --absolute); write --x-range=-1:1:41 when START is negative")
    p.add_argument("--y-range", default="-0.15:0.15:61", help="offsets along y, START:STOP:COUNT")
    p.add_argument("--absolute", action="store_true", help="offsets in m/s and m instead of relative to the orbit")
    p.add_argument("--impacts", type=int, default=400, help="impacts before classifying (default 400)")
    p.add_argument("--max-period", type=int, default=4, help="longest cycle detected, in impacts (default 4)")
    p.add_argument("--out", action="append",
                   help="write the labels to a .npz file and/or a labelled image (.png/.pdf/.svg); repeatable")
    p.add_argument("--json", action="store_true", help="print the fractions and settings as JSON")
    p.set_defaults(func=_run_basins)

    p = subparsers.add_parser(
        "animate", help="GIF/MP4 of the ball and the moving edges on an orbit (two pucks: the shower)",
        description="Animate the ball(s) and the moving edges from the (n, m) orbit (optionally perturbed). "
                    "With --pucks 2 on the (2, 1) orbit: the two-puck shower, pucks one drive period apart.")
    add_model_arguments(p)
    p.add_argument("--out", required=True, help="output .gif (Pillow) or .mp4 (needs ffmpeg)")
    p.add_argument("--pucks", type=int, default=1, help="number of pucks on the orbit (default 1)")
    p.add_argument("--separation", type=float, default=None,
                   help="time between the pucks, s (default one drive period 2 pi / omega)")
    p.add_argument("--duration", type=float, default=4.0, help="animated time, s (default 4)")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    p.add_argument("--dpi", type=int, default=80, help="resolution of the frames (default 80)")
    p.add_argument("--perturb", type=float, default=0.0, help="start this far from the orbit (state units)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbation direction")
    p.set_defaults(func=_run_animate)
