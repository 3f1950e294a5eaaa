"""``wedgejax explore``: the interactive stability explorer (:mod:`wedgejax.explore`).

Opens a matplotlib window (any interactive backend) on the atlas of one orbit; ``--snapshot FILE``
renders the opening view (the atlas, the orbit of least spectral radius or ``--point``, its
basin) to a file and exits, for scripts and docs. Degrees for theta and rotational amplitudes,
metres for the linear ones, as everywhere on the command line.
"""

from __future__ import annotations

import math
import pathlib

from .cli import UserError

NON_INTERACTIVE = ("agg", "pdf", "ps", "svg", "cairo", "template")


def _pair(text: str, name: str) -> tuple[float, float]:
    parts = str(text).replace(",", ":").split(":")
    try:
        lo, hi = (float(p) for p in parts[:2])
    except ValueError:
        raise UserError(f"--{name} {text!r}: expected LO:HI") from None
    if len(parts) not in (2, 3) or not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise UserError(f"--{name} {text}: need finite LO < HI (a third field, a count, is ignored)")
    return lo, hi


def _resolution(text: str) -> tuple[int, int]:
    parts = str(text).lower().split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        raise UserError(f"--resolution {text!r}: expected N or NTHETAxNA") from None
    if len(values) == 1:
        values *= 2
    if len(values) != 2 or not all(2 <= v <= 4000 for v in values):
        raise UserError(f"--resolution {text}: need 2 to 4000 points per axis")
    return values[0], values[1]


def _arguments(args) -> dict:
    """Return the Explorer's keyword arguments from the command line; UserError on bad input."""
    from .explore import DEFAULT_WINDOWS, WEDGE_MODELS, amplitude_unit, read_observations

    if args.model not in WEDGE_MODELS:
        raise UserError(f"unknown model {args.model!r}; the explorer draws the wedges {', '.join(WEDGE_MODELS)}")
    if args.n < 1 or not 1 <= args.m <= args.n:
        raise UserError(f"orbit (n, m) = ({args.n}, {args.m}): need n >= 1 and 1 <= m <= n")
    try:
        e = float(args.e)
    except ValueError:
        raise UserError(f"--e {args.e!r}: expected a number") from None
    if not 0.0 <= e <= 1.0:
        raise UserError(f"e = {e:g} is outside [0, 1]")
    unit = amplitude_unit(args.model)
    theta = _pair(args.theta, "theta") if args.theta else DEFAULT_WINDOWS[unit][0]
    amplitude = _pair(args.amplitude, "amplitude") if args.amplitude else DEFAULT_WINDOWS[unit][1]
    if theta[0] <= 0.0 or theta[1] >= 90.0:
        raise UserError(f"--theta {theta[0]:g}:{theta[1]:g}: the edge angle lies in (0, 90) deg")
    if amplitude[0] < 0.0:
        raise UserError(f"--amplitude {amplitude[0]:g}:{amplitude[1]:g}: the amplitude is >= 0")
    for value, name in ((args.omega, "omega"), (args.g, "g")):
        if not (math.isfinite(value) and value > 0):
            raise UserError(f"--{name} {value:g} must be a finite number > 0")
    point = None
    if args.point:
        parts = args.point.replace(",", ":").split(":")
        try:
            point = (float(parts[0]), float(parts[1]))
        except (ValueError, IndexError):
            raise UserError(f"--point {args.point!r}: expected THETA:A") from None
    observations = None
    if args.observations:
        try:
            observations = read_observations(args.observations, args.model)
        except ValueError as err:
            raise UserError(str(err)) from None
    return {"model": args.model, "n": args.n, "m": args.m, "e": e, "theta": theta, "amplitude": amplitude,
            "resolution": _resolution(args.resolution), "observations": observations, "point": point,
            "omega": args.omega, "g": args.g, "export_dir": args.export_dir}


def _run_explore(args) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    kwargs = _arguments(args)
    import matplotlib

    if args.snapshot:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .explore import Explorer

    if args.snapshot:
        out = pathlib.Path(args.snapshot)
        if not out.parent.is_dir():
            raise UserError(f"--snapshot {out}: directory {out.parent} does not exist")
        explorer = Explorer(**kwargs, threaded=False)
        try:
            explorer.snapshot(out, basin=not args.no_basin)
        except ValueError as err:  # e.g. an unknown image format
            raise UserError(f"--snapshot {out}: {err}") from None
        finally:
            explorer.close()
        print(f"wrote {out}")
        return 0
    if matplotlib.get_backend().lower() in NON_INTERACTIVE:
        raise UserError(f"matplotlib's backend {matplotlib.get_backend()!r} cannot open a window (no display?): "
                        "set MPLBACKEND (e.g. TkAgg, QtAgg) or use --snapshot FILE")
    explorer = Explorer(**kwargs)
    plt.show()
    explorer.close()
    return 0


def register(subparsers) -> None:
    # No JAX here (nor in wedgejax.family): building the parser stays instant; _arguments checks the model.
    p = subparsers.add_parser(
        "explore", help="interactive stability explorer: atlas, orbit, multipliers, decay, basin",
        description="Open a window on the stability atlas of one orbit over (theta, A) at a given e: click for the "
        "orbit in the wedge, its multipliers and the decay of a perturbation; zoom (scroll, or the toolbar) to "
        "recompute the atlas at the new scale; x exports the view (PNG, JSON, CSV), b draws the basin. "
        "--snapshot FILE writes the opening view to FILE and exits.")
    p.add_argument("--model", default="rotational",
                   help="rotational (Section V) or exact: amplitude in degrees; linear (Section IV) or square "
                   "(Fig. 5): amplitude in metres")
    p.add_argument("--n", type=int, default=1, help="frequency-locking index n >= 1 (37)")
    p.add_argument("--m", type=int, default=1, help="index 1 <= m <= n (38)")
    p.add_argument("--theta", help="LO:HI of the edge angle, degrees (default 5:60)")
    p.add_argument("--e", default="0.5", help="coefficient of restitution in [0, 1] (default 0.5; a slider)")
    p.add_argument("--amplitude", help="LO:HI of the drive amplitude: degrees for rotational/exact (default 0.1:45), "
                   "metres for linear/square (default 0.001:1)")
    p.add_argument("--resolution", default="160", help="atlas points per axis, N or NTHETAxNA (default 160), kept "
                   "on zoom")
    p.add_argument("--point", help="THETA:A of the opening orbit (default: the least spectral radius in the atlas)")
    p.add_argument("--observations", help="measured points or stable intervals to draw on the atlas (Fig. 10): the "
                   "THETA:LOW:HIGH,... or JSON file of `wedgejax calibrate`, or a CSV with theta_deg,amplitude_deg,"
                   "stable (or theta_deg,low,high); enables the Calibrate button")
    p.add_argument("--snapshot", help="write the opening view (atlas, orbit, basin) to this image file and exit")
    p.add_argument("--no-basin", action="store_true", help="with --snapshot: leave the basin panel out")
    p.add_argument("--export-dir", default=".", help="where x / Export writes its PNG, JSON and CSV (default .)")
    p.add_argument("--omega", type=float, default=2.0 * math.pi, help="drive frequency omega, rad/s (default 2 pi)")
    p.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2 (default 9.81)")
    p.set_defaults(func=_run_explore)
