"""Located, typed boundaries per second along a theta grid (issue 14's "boundaries in bulk").

    python benchmarks/bench_boundaries_bulk.py            # 400 lines along A
    python benchmarks/bench_boundaries_bulk.py --lines 50

Every line runs along A in [0.5, 30] deg at one theta of [5, 60] deg, e = 0.5, rotational (1, 1):
``wedgejax.boundary.search_lines`` on all lines at once (512 samples a line, the existence edges
bisected, the margins' brackets refined by safeguarded Newton). Warm time is the second call.
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from wedgejax import boundary as B  # noqa: E402

DEG = np.pi / 180


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lines", type=int, default=400)
    args = parser.parse_args()
    frame = B.plane_frame("theta", "amplitude", np.array([5 * DEG, 0.5 * DEG]), np.array([55 * DEG, 29.5 * DEG]),
                          B.make_point(0.0, 0.5, 0.0))
    t = np.linspace(0.0, 1.0, args.lines)
    a, b = np.stack([t, np.zeros_like(t)], -1), np.stack([t, np.ones_like(t)], -1)
    t0 = time.perf_counter()
    B.search_lines("rotational", 1, 1, frame, a, b)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    hits = B.search_lines("rotational", 1, 1, frame, a, b)
    warm = time.perf_counter() - t0
    print(f"{args.lines} lines, {hits.kind.size} typed boundaries, {hits.evaluations} evaluations; first call "
          f"{first:.2f} s, warm {warm:.3f} s: {hits.kind.size / warm:.3g} boundaries/s "
          f"(load average {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
