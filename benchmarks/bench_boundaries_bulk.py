"""Located, typed boundaries per second along a theta grid (issue 14's "boundaries in bulk").

    python benchmarks/bench_boundaries_bulk.py            # 1e5 bulk lines, 400 search_lines lines
    python benchmarks/bench_boundaries_bulk.py --quick    # 1e4 and 100
    python benchmarks/run.py --only boundaries            # the same, into results.json and README.md

Every line runs along A in [0.5, 30] deg at one theta of [5, 60] deg, e = 0.5, rotational (1, 1).
The bulk route is ``wedgejax.boundary_bulk.amplitude_boundaries`` (the Jacobian affine in
w = sqrt(A^2 - A_min^2): fold and flip in closed form, Neimark-Sacker by Newton on a cubic); the
reference is ``wedgejax.boundary.search_lines`` (512 samples a line, brackets refined by
safeguarded Newton), run side by side on a subset of the same lines. Warm times are the best of
three after a first (compiling) call. The agreement is over the lines both routes ran.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from run import DEG, G, OMEGA, _fmt, row, timed  # noqa: E402

from wedgejax import boundary as B  # noqa: E402
from wedgejax import boundary_bulk as BB  # noqa: E402

E = 0.5
LO, HI = 0.5 * DEG, 30.0 * DEG
THETA_LO, THETA_HI = 5.0 * DEG, 60.0 * DEG


def _search(theta):
    frame = B.Frame(np.array([0.0, E, 0.0]), np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
                    np.asarray(OMEGA), np.asarray(G))
    a = np.stack([theta, np.full_like(theta, LO)], -1)
    b = np.stack([theta, np.full_like(theta, HI)], -1)
    return B.search_lines("rotational", 1, 1, frame, a, b)


def section_boundaries(args) -> dict:
    """Typed (1,1) boundaries along A, one line per theta: the bulk route against search_lines."""
    lines, reference = (10_000, 100) if args.quick else (100_000, 400)
    theta = np.linspace(THETA_LO, THETA_HI, lines)
    rows = []

    def bulk():
        out = BB.amplitude_boundaries(theta, E, LO, HI, OMEGA, G)
        jax.block_until_ready(out)
        return out

    res, first, warm, cpu = timed(bulk)
    count = int(np.sum(np.asarray(res.count)))
    rows.append(row(f"`boundary_bulk.amplitude_boundaries`, {lines} lines (points = typed boundaries)", count,
                    first, warm, cpu, lines=lines))
    print(_fmt(rows[-1]), flush=True)

    sub = theta[:: lines // reference][:reference]
    hits, first, warm, cpu = timed(lambda: _search(sub), repeats=2)
    rows.append(row(f"previous route: `boundary.search_lines`, {sub.size} lines (points = typed boundaries)",
                    hits.kind.size, first, warm, cpu, lines=int(sub.size)))
    print(_fmt(rows[-1]), flush=True)
    base = rows[-1]["points_per_s"]
    for r in rows:
        r["vs_previous"] = r["points_per_s"] / base

    # Agreement on the shared lines: same number of boundaries per line, same locations.
    small = BB.hits(BB.amplitude_boundaries(sub, E, LO, HI, OMEGA, G))
    same_count = all(np.sum(small.line == j) == np.sum(hits.line == j) for j in range(sub.size))
    diff = float("nan")
    if same_count and small.amplitude.size:
        order = np.lexsort((hits.point[:, 1], hits.line))
        diff = float(np.max(np.abs(small.amplitude - hits.point[order, 1])))
    agreement = {"lines_compared": int(sub.size), "boundaries_bulk": int(small.amplitude.size),
                 "boundaries_search_lines": int(hits.kind.size), "same_count_every_line": bool(same_count),
                 "max_location_difference_rad": diff}
    print(agreement, flush=True)
    notes = [f"Lines along A in [{LO / DEG:g}, {HI / DEG:g}] deg at theta in [{THETA_LO / DEG:g}, "
             f"{THETA_HI / DEG:g}] deg, e = {E}, rotational (1, 1); the rates count located, typed boundaries "
             "(existence, branch point, flip, Neimark-Sacker) per second of the warm call."]
    return {"rows": rows, "agreement": agreement, "notes": notes,
            "grid": f"{lines} lines (bulk), {sub.size} of them (search_lines)"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    section_boundaries(parser.parse_args())


if __name__ == "__main__":
    main()
