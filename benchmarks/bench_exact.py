"""Points per second of exact-model atlases beside small-amplitude ones (issue 6).

Each atlas is :func:`wedgejax.sweep.sweep` over the same (theta, e, A) grid for the small-amplitude
rotational model (closed form (54)-(58) + the Jacobian of (59)) and the exact rotational wedge
(:mod:`wedgejax.exact`: Newton on the exact return map, two certified flight searches per impact,
the Jacobian through the implicit impact times). Compile time is measured apart: the first sweep of
a shape compiles, the second (new values, same shape) only runs.

    python benchmarks/bench_exact.py            # the grids of benchmarks/README.md
    python benchmarks/bench_exact.py --quick    # a smoke run (small grids)
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import jax
import numpy as np


def _grids(quick: bool):
    if quick:
        return [((1, 1), (8, 4, 16)), ((2, 1), (4, 2, 8))]
    return [((1, 1), (32, 8, 64)), ((1, 1), (64, 16, 128)), ((2, 1), (16, 4, 32))]


def _axes(n: int, m: int, shape, shift: float = 0.0):
    n_t, n_e, n_a = shape
    if (n, m) == (1, 1):
        theta = np.radians(np.linspace(15.0, 45.0, n_t) + shift)
        e = np.linspace(0.5, 0.9, n_e)
        amplitude = np.radians(np.linspace(1.0, 15.0, n_a) + shift)
    else:  # around the Fig. 11 region of the (2, 1) orbit
        theta = np.radians(np.linspace(40.0, 46.5, n_t) + shift)
        e = np.linspace(0.5, 0.7, n_e)
        amplitude = np.radians(np.linspace(3.5, 9.0, n_a) + shift)
    return theta, e, amplitude


def run(quick: bool = False, chunk_size: int = 100_000) -> list[dict]:
    """Return one row per (orbit, grid, model): compile and run seconds, points per second."""
    from wedgejax.sweep import sweep

    jax.config.update("jax_enable_x64", True)
    rows = []
    for (n, m), shape in _grids(quick):
        points = int(np.prod(shape))
        for model in ("rotational", "exact"):
            t0 = time.perf_counter()
            first = sweep(model, n, m, *_axes(n, m, shape), chunk_size=chunk_size, progress=False)
            t_first = time.perf_counter() - t0
            t0 = time.perf_counter()
            second = sweep(model, n, m, *_axes(n, m, shape, shift=1e-3), chunk_size=chunk_size, progress=False)
            t_run = time.perf_counter() - t0
            rows.append({
                "orbit": f"({n},{m})", "model": model, "grid": "x".join(map(str, shape)), "points": points,
                "first_call_s": t_first, "compile_s": max(t_first - t_run, 0.0), "run_s": t_run,
                "points_per_s": points / t_run,
                "stable_fraction": float(np.mean(np.asarray(second.stability) == 0)),
                "exists_fraction": float(np.mean(np.asarray(first.exists))),
            })
    return rows


def markdown(rows: list[dict]) -> str:
    """Return the rows as a Markdown table, with the exact/small-amplitude cost ratio."""
    lines = ["| orbit | grid (theta x e x A) | model | compile [s] | run [s] | points/s | exists | stable "
             "| cost ratio |",
             "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    base = {}
    for r in rows:
        key = (r["orbit"], r["grid"])
        if r["model"] == "rotational":
            base[key] = r["points_per_s"]
        ratio = base.get(key, float("nan")) / r["points_per_s"]
        lines.append(f"| {r['orbit']} | {r['grid']} ({r['points']}) | {r['model']} | {r['compile_s']:.1f} | "
                     f"{r['run_s']:.3f} | {r['points_per_s']:,.0f} | {100 * r['exists_fraction']:.0f}% | "
                     f"{100 * r['stable_fraction']:.1f}% | {ratio:.1f}x |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small grids (a smoke run)")
    parser.add_argument("--chunk-size", type=int, default=100_000)
    parser.add_argument("--json", help="also write the rows to this JSON file")
    args = parser.parse_args()
    rows = run(args.quick, args.chunk_size)
    device = jax.devices()[0]
    print(f"device: {device.platform} ({device.device_kind}), {jax.device_count()} device(s); "
          f"jax {jax.__version__}; {platform.processor() or platform.machine()}")
    print(markdown(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
