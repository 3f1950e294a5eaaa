"""Cost of located and traced boundaries against grids fine enough for the same accuracy.

    python benchmarks/bench_boundary.py            # prints the tables of benchmarks/README.md
    python benchmarks/bench_boundary.py --quick    # smaller grids (a smoke run)

1-D: the rotational (1,1) orbit along A in [0.5, 30] deg at theta = 30 deg, e = 0.5.
``find_boundaries`` (scan, bisection of the existence edge, logarithmic scan above it, safeguarded
Newton) against uniform grids classified by the same compiled scan kernel: a grid locates a
boundary to half its spacing, so the spacing for a relative accuracy ``eps`` is ``2 eps A``.

2-D: the plane (theta 5-60 deg, A 1-40 deg) at e = 0.5. ``trace_plane`` (seeds from the grid lines
of a 24 x 24 grid, pseudo-arclength continuation) against N x N sweeps, whose contour is accurate to
half a cell. The traced points' accuracy is measured by re-locating them with the 1-D search.

Compile time (first call) is reported apart from the warm run (mean of repeats, new values).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from wedgejax import boundary as B  # noqa: E402
from wedgejax.continuation import trace_plane  # noqa: E402

DEG = np.pi / 180.0


def timed(fn, repeats=3):
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return out, first, float(np.mean(runs))


def path_part(quick: bool):
    theta, e, lo, hi = 30 * DEG, 0.5, 0.5 * DEG, 30 * DEG
    rep, first, warm = timed(lambda: B.find_boundaries("rotational", 1, 1, theta=theta, e=e, lo=lo, hi=hi))
    frame = B.path_frame("amplitude", B.make_point(theta, e))
    # Reference: bisection on the core's Schur-Cohn class (80 halvings) around each boundary.
    errors = []
    for b in rep.boundaries[1:]:
        a_, b_ = b.value * (1 - 1e-4), b.value * (1 + 1e-4)
        ca = B.evaluate("rotational", 1, 1, frame, [[a_, 0.0]])[2][0]
        for _ in range(80):
            c = 0.5 * (a_ + b_)
            if B.evaluate("rotational", 1, 1, frame, [[c, 0.0]])[2][0] == ca:
                a_ = c
            else:
                b_ = c
        errors.append(abs(b.value - 0.5 * (a_ + b_)) / b.value)
    rows = [("find_boundaries", rep.evaluations, first, warm, max(errors))]
    sizes = [10**3, 10**4, 10**5] if quick else [10**3, 10**4, 10**5, 10**6]
    rate = None
    fold = rep.boundaries[1].value
    for size in sizes:
        grid = np.linspace(lo, hi, size)
        u = np.stack([grid, np.zeros(size)], -1)
        (_, _, cls, _), _, warm_g = timed(lambda: B.evaluate("rotational", 1, 1, frame, u), repeats=2)
        step = grid[1] - grid[0]
        rows.append((f"grid {size:.0e}", size, float("nan"), warm_g, 0.5 * step / fold))
        rate = size / warm_g
    needed = (hi - lo) / (2 * 1e-10 * fold)
    return rows, rep, rate, needed


def plane_part(quick: bool):
    x_range, y_range = (5 * DEG, 60 * DEG), (1 * DEG, 40 * DEG)
    res, first, warm = timed(lambda: trace_plane("rotational", 1, 1, x="theta", x_range=x_range, y="amplitude",
                                                 y_range=y_range, fixed={"e": 0.5}, coarse=(24, 24)), repeats=2)
    # Accuracy of the traced points: re-locate a sample of them along A with the 1-D search.
    rel = []
    for c in res.curves:
        if c.type == "existence":
            continue
        for p in c.points[1:-1:max(1, len(c.points) // 6)]:
            rep = B.find_boundaries("rotational", 1, 1, theta=p[0], e=0.5, lo=p[1] * (1 - 2e-3), hi=p[1] * (1 + 2e-3),
                                    samples=32, edge_samples=32)
            same = [b.value for b in rep.boundaries if b.type == c.type]
            if same:
                rel.append(np.min(np.abs(np.array(same) - p[1])) / p[1])
    points = sum(len(c.points) for c in res.curves)
    rows = [("trace_plane 24x24", res.evaluations + 8 * res.steps, first, warm, max(rel), points)]
    lo = np.array([x_range[0], y_range[0]])
    span = np.array([x_range[1] - x_range[0], y_range[1] - y_range[0]])
    frame = B.plane_frame("theta", "amplitude", lo, span, B.make_point(e=0.5))
    rate = None
    for size in ([100, 200, 400] if quick else [100, 200, 400, 800, 1600]):
        g = np.stack(np.meshgrid(np.linspace(0, 1, size), np.linspace(0, 1, size), indexing="ij"), -1).reshape(-1, 2)
        _, _, warm_g = timed(lambda: B.evaluate("rotational", 1, 1, frame, g), repeats=1)
        # Half a cell in A, relative to A at the fold near theta = 30 deg (about 7 deg).
        rows.append((f"sweep {size}x{size}", size * size, float("nan"), warm_g, 0.5 * span[1] / (size - 1) / (7 * DEG),
                     None))
        rate = size * size / warm_g
    return rows, res, rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, "
          f"{jax.devices()[0].platform}, load average {os.getloadavg()[0]:.1f}")
    rows, rep, rate, needed = path_part(args.quick)
    print("\n1-D: rotational (1,1), theta = 30 deg, e = 0.5, A in [0.5, 30] deg")
    print("| method | evaluations | compile + first run [s] | warm run [s] | relative error |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, ev, first, warm, err in rows:
        first_s = "—" if not np.isfinite(first) else f"{first:.2f}"
        print(f"| {name} | {ev:,} | {first_s} | {warm:.4f} | {err:.1e} |")
    print(f"grid for 1e-10: {needed:.2e} points, {needed / rate:.2e} s at {rate:.2e} points/s; "
          f"boundaries: {[(round(b.value / DEG, 10), b.type) for b in rep.boundaries]}")
    rows, res, rate = plane_part(args.quick)
    print("\n2-D: rotational (1,1), theta 5-60 deg x A 1-40 deg, e = 0.5")
    print("| method | evaluations | compile + first run [s] | warm run [s] | relative error in A | curve points |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name, ev, first, warm, err, pts in rows:
        first_s = "—" if not np.isfinite(first) else f"{first:.2f}"
        print(f"| {name} | {ev:,} | {first_s} | {warm:.3f} | {err:.1e} | {pts if pts is not None else '—'} |")
    n_side = 0.5 * (35 * DEG) / (1e-10 * 7 * DEG)
    print(f"sweep for 1e-10 in A: {n_side:.1e}^2 points, {n_side**2 / rate:.1e} s at {rate:.2e} points/s; "
          f"{len(res.curves)} curves, codim-2: {[c['type'] for c in res.codim2]}")


if __name__ == "__main__":
    main()
