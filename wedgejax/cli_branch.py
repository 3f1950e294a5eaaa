"""Verbs ``branch`` and ``orbits`` of the command line: orbits followed as branches, and every orbit at a drive.

``wedgejax branch --model rotational --n 1 --m 1 --theta 30 --e 0.5 --amplitude 7:9 --json`` prints the
bifurcation diagram (:func:`wedgejax.branch.diagram`): ``special_points`` (typed ``fold``,
``branch-point``, ``flip``, ``neimark-sacker``, ``existence``, with ``period``, the amplitude under
``amplitude_deg`` or ``amplitude_m``, ``multipliers`` as ``[re, im]`` pairs and ``criticality``) and
``branches`` (their points). Models: ``rotational``, ``linear``, ``ball`` (Holmes' ball, metres).

``wedgejax orbits --model rotational --n 1 --m 1 --theta 30 --e 0.5 --amplitude 7.2 --json`` lists every
orbit at the drive of the paper's orbit there (:func:`wedgejax.branch.all_orbits`).
"""

from __future__ import annotations

import json
import math

import numpy as np

from .cli import UserError

MODELS = ("rotational", "linear", "ball")


def _range(text: str):
    try:
        lo, hi = (float(v) for v in str(text).split(":"))
    except ValueError:
        raise UserError(f"--amplitude {text!r}: expected START:STOP") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise UserError(f"--amplitude {text}: need 0 < START < STOP")
    return lo, hi


def _ball_cascade_range(args):
    """Return the default amplitude range [m] of the ball: from just above its existence limit
    Gamma = n pi (1 - e)/(1 + e) to 8 % past the closed-form period-one flip
    Gamma = sqrt((n pi (1 - e)/(1 + e))^2 + 1), which holds the whole period-doubling cascade."""
    if not (0 <= args.e < 1) or not (args.omega > 0 and args.g > 0):
        raise UserError("need 0 <= e < 1, omega > 0 and g > 0 for the ball's default amplitude range")
    edge = args.n * math.pi * (1 - args.e) / (1 + args.e)
    flip = math.sqrt(edge**2 + 1)
    metres = args.g / args.omega**2  # amplitude per unit of Gamma = A omega^2 / g
    return max(1.02 * edge, 0.5 * flip) * metres, 1.08 * flip * metres


def _check(args, models) -> None:
    """Refuse an unknown model or a bad drive with one message naming the bad value."""
    from .params import check_orbit_indices, check_positive, check_restitution, check_theta_deg

    if args.model not in models:
        raise UserError(f"unknown model {args.model!r}; choose one of: {', '.join(models)}")
    try:
        check_orbit_indices(args.n, args.m)
        check_theta_deg(args.theta)
        check_restitution(args.e)
        check_positive(args.omega, "omega")
        check_positive(args.g, "g")
    except ValueError as err:
        raise UserError(str(err)) from None


def _run_branch(args) -> int:
    from .branch import diagram

    _check(args, MODELS)
    if args.amplitude is None:
        if args.model != "ball":
            raise UserError(f"--amplitude START:STOP is needed for --model {args.model}")
        lo, hi = _ball_cascade_range(args)
    else:
        lo, hi = _range(args.amplitude)
    if args.model == "rotational":
        lo, hi = np.deg2rad(lo), np.deg2rad(hi)
    report = diagram(args.model, args.n, args.m, float(np.deg2rad(args.theta)), args.e, float(lo), float(hi),
                     follow_flips=args.follow_flips, omega=args.omega, g=args.g)
    if args.out:
        _plot(report, args.out)
    if args.json or not args.out:
        print(json.dumps(report, indent=1))
    return 0


def _plot(report: dict, path: str) -> None:
    from .figures._common import pyplot

    plt = pyplot()
    key = "amplitude_deg" if report["model"] == "rotational" else "amplitude_m"
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for br in report["branches"]:
        a = np.array([p[key] for p in br["points"]])
        y = np.array([p["spectral_radius"] for p in br["points"]])
        st = np.array([p["stable"] for p in br["points"]])
        # Each line reaches one point past its stable (or unstable) stretch, so that they join.
        solid = st | np.r_[False, st[:-1]] | np.r_[st[1:], False]
        (line,) = ax.plot(a, np.where(solid, y, np.nan), "-", lw=1.2, label=f"period {br['period']}")
        ax.plot(a, np.where(~st, y, np.nan), "--", lw=1.0, color=line.get_color())
    for s in report["special_points"]:
        ax.axvline(s[key], color="0.6", lw=0.6)
        ax.annotate(s["type"], (s[key], 1.0), rotation=90, fontsize=7, va="bottom")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel(key.replace("_", " [") + "]")
    ax.set_ylabel("spectral radius")
    ax.legend(fontsize=7)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def _run_orbits(args) -> int:
    from .branch import all_orbits

    _check(args, ("rotational", "linear"))
    amplitude = np.deg2rad(args.amplitude) if args.model == "rotational" else args.amplitude
    offsets = None
    if args.offsets:
        try:
            offsets = [float(v) for v in args.offsets.split(",")]
        except ValueError:
            raise UserError(f"--offsets {args.offsets!r}: expected PHI_R,PHI_L (rad)") from None
        if len(offsets) != 2:
            raise UserError(f"--offsets {args.offsets!r}: expected PHI_R,PHI_L (rad)")
    report = all_orbits(args.model, args.n, args.m, float(np.deg2rad(args.theta)), args.e, float(amplitude),
                        offsets=offsets, omega=args.omega, g=args.g)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    for o in report["orbits"]:
        print(f"period {o['period']}  {o['stability']:<9} radius {o['spectral_radius']:.6f}  state "
              + ", ".join(f"{v:.6g}" for v in o["state"]) + f"  ({o['found_by']})")
    return 0


def _drive_arguments(p, models: str, n_help: str) -> None:
    """Add the arguments that ``branch`` and ``orbits`` share: the family and the drive, with units."""
    p.add_argument("--model", default="rotational", help=models)
    p.add_argument("--n", type=int, default=1, help=n_help)
    p.add_argument("--m", type=int, default=1, help="index 1 <= m <= n")
    p.add_argument("--theta", type=float, default=30.0, help="edge angle from the vertical, degrees")
    p.add_argument("--e", type=float, default=0.5, help="coefficient of restitution")
    p.add_argument("--omega", type=float, default=2.0 * math.pi, help="drive frequency, rad/s")
    p.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")


def register(subparsers) -> None:
    p = subparsers.add_parser("branch", help="an orbit followed as a branch: special points, branch switching",
                              description="Follow an orbit along the amplitude by pseudo-arclength continuation, "
                              "typing its special points (fold, branch-point, flip, neimark-sacker, existence).")
    _drive_arguments(p, "rotational (deg), linear (m) or ball (m)",
                     "frequency-locking index n (for ball: drive periods per bounce)")
    p.add_argument("--amplitude", default=None,
                   help="START:STOP (degrees for rotational, metres otherwise); for ball the default runs "
                        "from its existence limit to 8%% past the period-one flip (the whole cascade)")
    p.add_argument("--follow-flips", type=int, default=0, help="flips to switch onto (period doubling)")
    p.add_argument("--json", action="store_true", help="print the diagram as JSON")
    p.add_argument("--out", help="write the diagram (spectral radius along the branches) to this image")
    p.set_defaults(func=_run_branch)

    p = subparsers.add_parser("orbits", help="every orbit at the drive of the paper's orbit (Newton from many seeds)",
                              description="Find every orbit of period <= the family's at the drive of the paper's "
                              "(n, m) orbit at this amplitude, by Newton from many seeds, deduplicated.")
    _drive_arguments(p, "rotational (deg) or linear (m)", "frequency-locking index n")
    p.add_argument("--amplitude", type=float, required=True, help="degrees for rotational, metres for linear")
    p.add_argument("--offsets", help="PHI_R,PHI_L: drive offsets of (64) [rad] instead of the paper's orbit's")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_run_orbits)
