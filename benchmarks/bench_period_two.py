"""Period-two (2, 1) atlas (Fig. 11's family): the fused kernel against the plain path, side by side.

    python benchmarks/bench_period_two.py           # 400 x 400 points
    python benchmarks/bench_period_two.py --quick   # 150 x 150
    python benchmarks/run.py --only period_two      # the same, into results.json and README.md
    python benchmarks/run.py --only coexistence     # the coexistence counts: rows against points

The plain path is ``wedgejax.sweep.sweep`` with the fused kernels off (``sweep.family.FUSED_KERNEL =
False``): ``analyse`` per point (the 1/A(rho) tabulation and the full Newton solve per point,
``jacfwd``, every root). The fused kernel (``wedgejax.kernels_two``) tabulates per theta row, takes
four Newton steps per point and the plain path's remaining steps only where they have not converged.
Warm times are the best of three after a first (compiling) call.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from run import CHUNK, DEG, G, OMEGA, _fmt, row, run_blocks, timed  # noqa: E402

from wedgejax import kernels_two  # noqa: E402
from wedgejax import sweep as sw  # noqa: E402

E = 0.5


def section_period_two(args) -> dict:
    """Rotational (2, 1) atlas at e = 0.5: the fused period-two kernel vs the plain sweep."""
    side = 150 if args.quick else 400
    theta = np.linspace(2.0, 80.0, side) * DEG
    amplitude = np.linspace(0.05, 20.0, side) * DEG
    n = side * side
    rows, results = [], {}
    for radius in (False, True):
        k = kernels_two.atlas_kernel("rotational", 2, 1, radius=radius)
        res, first, warm, cpu = timed(lambda k=k: run_blocks(k, theta, E, amplitude))
        rows.append(row("fused period-two kernel, float64" + (", + spectral radius" if radius else ", classes"),
                        n, first, warm, cpu, resolved_fraction=float(np.mean(res["resolved"]))))
        results[radius] = res
        print(_fmt(rows[-1]), flush=True)
    fused_sweep, first, warm, cpu = timed(lambda: sw.sweep("rotational", 2, 1, theta, E, amplitude, state=False,
                                                           progress=False))
    rows.append(row("`sweep` (block mode: the fused kernel, + spectral radius)", n, first, warm, cpu))
    print(_fmt(rows[-1]), flush=True)
    sw.family.FUSED_KERNEL = False
    sw._point_function.cache_clear()
    try:
        plain, first, warm, cpu = timed(lambda: sw.sweep("rotational", 2, 1, theta, E, amplitude, state=False,
                                                         progress=False), repeats=1)
    finally:
        sw.family.FUSED_KERNEL = True
        sw._point_function.cache_clear()
    rows.append(row("previous kernel (plain `analyse`: per-point tabulation and Newton, `jacfwd`, all roots), "
                    "via `sweep`", n, first, warm, cpu))
    print(_fmt(rows[-1]), flush=True)
    base = rows[-1]["points_per_s"]
    for r in rows:
        r["vs_previous"] = r["points_per_s"] / base
    ref = np.asarray(plain.stability)[:, 0, :]
    rad_ref = np.asarray(plain.spectral_radius)[:, 0, :]
    agreement = {
        "fused_vs_previous_differing_classes": int(np.sum(results[False]["stability"] != ref)),
        "fused_vs_previous_differing_reasons": int(np.sum(results[False]["reason"] != np.asarray(plain.reason)[:, 0, :])),
        "sweep_vs_previous_differing_classes": int(np.sum(np.asarray(fused_sweep.stability)[:, 0, :] != ref)),
        "fused_radius_vs_previous_max_relative": float(np.nanmax(np.abs(results[True]["spectral_radius"] - rad_ref)
                                                                 / rad_ref)),
    }
    print(agreement, flush=True)
    notes = ["Both paths solve A(rho) = A on the paper's branch to rounding (the fused one from the same bracket and "
             "guess, the plain path's Newton steps where four have not converged: `resolved_fraction`); the rest of "
             "the fused kernel is the two-impact map over scalars, four `jvp` columns and the Schur-Cohn class."]
    return {"rows": rows, "agreement": agreement, "notes": notes,
            "grid": f"{side} x {side} (theta 2-80 deg x A 0.05-20 deg), e = {E}, blocks of {CHUNK} points"}


def section_coexistence(args) -> dict:
    """Coexistence counts of the (2, 1) orbits in Fig. 11's window, e = 0.5: block mode against point by point."""
    nt, na = (27, 23) if args.quick else (131, 111)
    theta, amplitude = np.linspace(40.0, 46.5, nt) * DEG, np.linspace(3.5, 9.0, na) * DEG
    n = nt * na

    def counts():
        return sw.sweep("rotational", 2, 1, theta, E, amplitude, state=False, progress=False, coexistence=True)

    rows = []
    blocks, first, warm, cpu = timed(counts)
    rows.append(row("`sweep(coexistence=True)` in blocks: A(rho) tabulated once per theta row", n, first, warm, cpu))
    print(_fmt(rows[-1]), flush=True)
    sw.family.BLOCK_MODE = False
    try:
        points, first, warm, cpu = timed(counts, repeats=1)
    finally:
        sw.family.BLOCK_MODE = True
    rows.append(row("previous: point by point (`map_grid`, A(rho) tabulated at every point)", n, first, warm, cpu))
    print(_fmt(rows[-1]), flush=True)
    for r in rows:
        r["vs_previous"] = r["points_per_s"] / rows[-1]["points_per_s"]
    agreement = {f"blocks vs points, differing {name}": int(np.sum(np.asarray(getattr(blocks, name))
                                                                  != np.asarray(getattr(points, name))))
                 for name in ("orbits", "stable_orbits", "stability", "reason")}
    print(agreement, flush=True)
    notes = ["The counts tabulate A(rho) over each piece next to its pole, which depends on (theta, e) only; "
             "`vmap` over an A row with theta and e unbatched computes that once per row. Warm times: best of "
             "three (blocks), one run (points)."]
    return {"rows": rows, "agreement": agreement, "notes": notes,
            "grid": f"{nt} x {na} (theta 40-46.5 deg x A 3.5-9 deg, the coexistence figure's grid), e = {E}"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    section_period_two(parser.parse_args())


if __name__ == "__main__":
    main()
