"""``wedgejax animate``: a GIF/MP4 of the ball(s) and the moving edges (:mod:`wedgejax.animate`)."""

from __future__ import annotations

import math

from .args import UserError, add_model_arguments, atomic_output, check_output, finite_positive, positive_int
from .simulate import add_start_arguments, model_metadata, orbit_at, parse_start, start_state


def _check_writer(suffix: str) -> None:
    """Refuse a format whose writer is missing, before any computation."""
    if suffix == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise UserError("--out: writing MP4 needs ffmpeg, which is not installed; write a .gif instead")


def _run(args) -> int:
    import numpy as np

    point = model_metadata(args)
    out = check_output(args.out, (".gif", ".mp4"))
    positive_int("pucks", args.pucks, 1, 8)
    positive_int("dpi", args.dpi, 10, 600)
    for name in ("duration", "fps"):
        finite_positive(name, getattr(args, name))
    if args.duration * args.fps > 5000:
        raise UserError(f"--duration {args.duration:g} at --fps {args.fps:g} is over 5000 frames")
    if args.separation is not None and not (math.isfinite(args.separation) and args.separation >= 0):
        raise UserError(f"--separation {args.separation:g} must be a finite number >= 0")
    parse_start(args)
    _check_writer(out.suffix.lower())
    from ..animate import juggling_frames, write_animation

    orbit = orbit_at(point)
    start, _ = start_state(orbit, args)
    separation = args.separation if args.separation is not None else 2.0 * math.pi / args.omega
    frames = juggling_frames(start, orbit.params, args.duration, args.fps, args.pucks, separation)
    title = f"{args.model} ({args.n}, {args.m}), theta = {point['theta_deg']:g} deg"
    if args.pucks > 1:
        title += f", {args.pucks} pucks"
    try:
        with atomic_output(out) as tmp:
            write_animation(frames, tmp, args.fps, args.dpi, title)
    except ValueError as err:
        raise UserError(str(err)) from None
    stopped = np.isnan(frames.balls[:, -1, 0])
    print(f"wrote {out}: {len(frames.t)} frames at {args.fps:g} fps, {args.pucks} puck(s)"
          + (" (a puck stopped bouncing: an inadmissible flight)" if stopped.any() else ""))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "animate", help="GIF/MP4 of the ball and the moving edges on an orbit (two pucks: the shower)",
        description="Animate the ball(s) and the moving edges from the (n, m) orbit (optionally perturbed). "
                    "With --pucks 2 on the (2, 1) orbit: the two-puck shower, pucks one drive period apart.")
    add_model_arguments(p)
    p.add_argument("--out", required=True, help="output .gif (Pillow) or .mp4 (needs ffmpeg)")
    p.add_argument("--pucks", type=int, default=1, help="number of pucks on the orbit, 1 to 8")
    p.add_argument("--separation", type=float, default=None,
                   help="time between the pucks, s (default one drive period 2 pi / omega)")
    p.add_argument("--duration", type=float, default=4.0, help="animated time, s")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second")
    p.add_argument("--dpi", type=int, default=80, help="resolution of the frames, dots per inch, 10 to 600")
    add_start_arguments(p)
    p.set_defaults(func=_run)
