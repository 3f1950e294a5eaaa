"""``wedgejax basins``: basins of attraction over a 2-D slice of starts through an orbit (:mod:`wedgejax.basins`)."""

from __future__ import annotations

import json
import pathlib

from .args import UserError, add_model_arguments, atomic_output, check_output, family, parse_grid, positive_int
from .simulate import metadata, model_metadata, orbit_at

COORDINATES = ("vr", "vn", "r", "phase")
IMAGE_SUFFIXES = (".png", ".pdf", ".svg")
MAX_STARTS = 4_000_000


def _run(args) -> int:
    import numpy as np

    point = model_metadata(args)
    for name in (args.x, args.y):
        if name not in COORDINATES:
            raise UserError(f"unknown coordinate {name!r}; choose one of: {', '.join(COORDINATES)}")
    if args.x == args.y:
        raise UserError(f"--x and --y are both {args.x!r}: choose two different coordinates")
    positive_int("impacts", args.impacts, 2, 1_000_000)
    positive_int("max-period", args.max_period, 1, 16)
    xs, ys = parse_grid(args.x_range, "x-range"), parse_grid(args.y_range, "y-range")
    if xs.size * ys.size > MAX_STARTS:
        raise UserError(f"--x-range {args.x_range} --y-range {args.y_range}: {xs.size * ys.size} starts, more than "
                        f"{MAX_STARTS}")
    outs = [check_output(p, (".npz",) + IMAGE_SUFFIXES) for p in (args.out or [])]
    if len(set(outs)) != len(outs):
        raise UserError("--out: the same file is named twice")
    from .. import basins as bs

    orbit = orbit_at(point)
    starts = bs.slice_starts(orbit, args.y, ys, args.x, xs, relative=not args.absolute)
    result = bs.classify(starts, orbit, impacts=args.impacts, max_period=args.max_period)
    fractions = bs.fractions(result)
    label = np.asarray(result.label)
    offsets_unit = {"vr": "|V_n*|" if not args.absolute else "m/s", "vn": "|V_n*|" if not args.absolute else "m/s",
                    "r": "R*" if not args.absolute else "m", "phase": "rad"}
    meta = metadata(point, x=args.x, y=args.y, relative=not args.absolute, impacts=args.impacts,
                    max_period=args.max_period, labels=list(bs.LABELS), fractions=fractions,
                    offsets_unit=offsets_unit,
                    orbit_state=[float(v) for v in np.asarray(orbit.state.vector())], period=orbit.period)
    unit = family(args.model).cli_amplitude_unit
    for out in outs:
        with atomic_output(out) as tmp:
            if out.suffix.lower() == ".npz":
                np.savez(tmp, label=label, reason=np.asarray(result.reason), period=np.asarray(result.period),
                         distance=np.asarray(result.distance), x=xs, y=ys, metadata=np.array(json.dumps(meta)))
            else:
                from ..figures.basins import plot_basin

                plot_basin(pathlib.Path(tmp), label, xs, ys, args.x, args.y, relative=not args.absolute,
                           title=f"{args.model} ({args.n}, {args.m}), theta = {point['theta_deg']:g} deg, "
                                 f"e = {point['e']:g}, A = {point['_amplitude']:g} {unit}")
    if args.json:
        print(json.dumps(meta, indent=2))
        return 0
    print(f"basins of the {args.model} ({args.n}, {args.m}) orbit over {label.size} starts ({args.y} x {args.x}, "
          f"offsets from the orbit in {offsets_unit[args.y]} x {offsets_unit[args.x]}), {args.impacts} impacts:")
    for name, frac in fractions.items():
        if frac > 0:
            print(f"  {name:14s} {100 * frac:6.2f} %")
    for out in outs:
        print(f"  wrote {out}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "basins", help="basins of attraction over a 2-D slice of starts through an orbit",
        description="Classify a grid of starts (offsets of two state coordinates from the orbit's state) by "
                    "what they converge to: the target orbit, its mirror, another orbit, nothing (not "
                    "converged), or no further impact (escaped).")
    add_model_arguments(p)
    p.add_argument("--x", default="phase", help="coordinate along x: vr, vn, r or phase")
    p.add_argument("--y", default="vn", help="coordinate along y: vr, vn, r or phase")
    p.add_argument("--x-range", default="-1.5:1.5:121",
                   help="offsets along x, START:STOP:COUNT: rad for phase; velocities in units of |V_n*| and "
                        "r in units of R* (m/s and m with --absolute); write --x-range=-1:1:41 when START is negative")
    p.add_argument("--y-range", default="-0.15:0.15:61", help="offsets along y, START:STOP:COUNT, units as --x-range")
    p.add_argument("--absolute", action="store_true", help="offsets in m/s and m instead of relative to the orbit")
    p.add_argument("--impacts", type=int, default=400, help="impacts before classifying, 2 to 10^6")
    p.add_argument("--max-period", type=int, default=4, help="longest cycle detected, in impacts, 1 to 16")
    p.add_argument("--out", action="append",
                   help="write the labels to a .npz file and/or a labelled image (.png/.pdf/.svg); repeatable")
    p.add_argument("--json", action="store_true", help="print the fractions and settings as JSON")
    p.set_defaults(func=_run)
