"""Points per second of exact-model atlases beside small-amplitude ones (issue 6).

Each atlas is :func:`wedgejax.sweep.sweep` over the same (theta, e, A) grid for the small-amplitude
rotational model (closed form (54)-(58) + the Jacobian of (59)) and the exact rotational wedge
(:mod:`wedgejax.exact`: Newton on the exact return map, two certified flight searches per impact,
the Jacobian through the implicit impact times). Compile time is measured apart: the first sweep of
a shape compiles, the second (new values, same shape) only runs.

    python benchmarks/bench_exact.py            # the grids of benchmarks/README.md
    python benchmarks/bench_exact.py --quick    # a smoke run (small grids)
    python benchmarks/bench_exact.py --section [--quick]  # section_exact: fused kernel vs plain path (issue 14)

:func:`section_exact` is the ``benchmarks/run.py`` section of the exact model (issue 14): the fused
period-one kernel (:mod:`wedgejax.kernels_exact`) beside the plain path in the same process, with
a profile of the kernel's stages (seed, certified search, the step's rest, Jacobian, class).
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


# ----------------------------------------------------------------------------------------
# Issue 14: the fused exact kernel against the plain path (a benchmarks/run.py section).
# ----------------------------------------------------------------------------------------

DEG = np.pi / 180
OMEGA, G = 2.0 * np.pi, 9.81


def _exact_grid(quick: bool):
    side = 100 if quick else 300
    return side, np.linspace(5.0, 60.0, side) * DEG, np.linspace(0.5, 30.0, side) * DEG


def profile(theta, amplitude, e=0.5, repeats=5) -> dict:
    """Return the CPU seconds of the fused kernel's stages on one block (``theta`` rows x ``amplitude``).

    Each stage is a program that computes everything before it too (the seed; + the certified
    search, :func:`wedgejax.exact._find`; + the rest of the step, :func:`~wedgejax.exact._finish`;
    + the Jacobian's columns; + the polynomial and the class); a stage's cost is the difference
    of consecutive best CPU times (so each is a few ms uncertain on a loaded machine).
    """
    import jax.numpy as jnp

    from wedgejax import exact as ex
    from wedgejax import kernels_exact as ke
    from wedgejax.orbits import rotational_orbit
    from wedgejax.params import State
    from wedgejax.reasons import Reason

    def setup(t, a):
        seed = rotational_orbit(1, 1, t, e, a, OMEGA, G)
        params = ex.ExactWedge(t, e, a, OMEGA, G, seed.params.phi_right, seed.params.phi_left)
        keep = (seed.reason == Reason.OK) & ex.edges_in_range(params)
        state = State(*(jnp.where(keep, v, jnp.nan) for v in seed.state))
        shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in state), jnp.shape(t), jnp.shape(a))
        state = State(*(jnp.broadcast_to(v, shape) for v in state))
        return state, params._replace(phi_right=state.phase, phi_left=state.phase)

    def seed(t, a):
        return setup(t[:, None], a[None, :])[0]

    def search(t, a):
        s, p = setup(t[:, None], a[None, :])
        return ex._find(s, p, 0)

    def finish(t, a):
        s, p = setup(t[:, None], a[None, :])
        return ex._finish(s, p, 0, ex._find(s, p, 0))

    def jacobian(t, a):
        return ke._orbit_and_jacobian(1, 1, t[:, None], e, a[None, :], OMEGA, G)

    def classify(t, a):
        return ke._block(1, 1, t[:, None], e, a[None, :], OMEGA, G, radius=False)

    stages = [("seed (small-amplitude orbit, the flight's data)", seed), ("certified search (_find)", search),
              ("rest of the step (_finish: impact, codes)", finish), ("Jacobian (jvp columns)", jacobian),
              ("polynomial, Schur-Cohn, masks", classify)]
    th, am = jnp.asarray(theta), jnp.asarray(amplitude)
    cumulative = []
    for _, fn in stages:
        f = jax.jit(fn)
        jax.block_until_ready(f(th, am))
        best = float("inf")
        for _ in range(repeats):
            c0 = time.process_time()
            jax.block_until_ready(f(th, am))
            best = min(best, time.process_time() - c0)
        cumulative.append(best)
    costs = [max(c - p, 0.0) for c, p in zip(cumulative, [0.0] + cumulative[:-1])]
    total = sum(costs)
    return {name: {"cpu_s": c, "fraction": c / total if total else float("nan")}
            for (name, _), c in zip(stages, costs)} | {"total_cpu_s": cumulative[-1]}


KERNEL_REPEATS = 9  # warm calls of the fused kernel's rows, direct and through sweep (best of them)


def section_exact(args) -> dict:
    """Exact (1,1) atlas at e = 0.5: the fused kernel (classes; + radius; via ``sweep``) vs the plain path, one process."""
    import run as bench  # benchmarks/run.py: its timing helpers and row format

    from wedgejax import kernels_exact
    from wedgejax.sweep import family, sweep

    quick = bool(getattr(args, "quick", False))
    side, theta, amplitude = _exact_grid(quick)
    e = 0.5
    n = side * side
    rows, results = [], {}
    for radius in (False, True):
        k = kernels_exact.atlas_kernel("exact", 1, 1, radius=radius)
        res, first, warm, cpu = bench.timed(lambda k=k: bench.run_blocks(k, theta, e, amplitude),
                                            repeats=KERNEL_REPEATS)
        rows.append(bench.row("fused exact kernel" + (", + spectral radius" if radius else ", classes"), n, first,
                              warm, cpu, recomputed_fraction=float(np.mean(res["recomputed"]))))
        results[radius] = res
        print(bench._fmt(rows[-1]), flush=True)
    _, first, warm, cpu = bench.timed(lambda: sweep("exact", 1, 1, theta, e, amplitude, state=False,
                                                    progress=False, radius=False), repeats=KERNEL_REPEATS)
    rows.append(bench.row("fused exact kernel via `sweep`, classes (`radius=False`, the CLI's `--no-radius`)",
                          n, first, warm, cpu))
    print(bench._fmt(rows[-1]), flush=True)
    fused_sweep, first, warm, cpu = bench.timed(lambda: sweep("exact", 1, 1, theta, e, amplitude, state=False,
                                                              progress=False), repeats=KERNEL_REPEATS)
    rows.append(bench.row(f"fused exact kernel via `sweep`, + spectral radius (the default; block mode: "
                          f"{fused_sweep.metadata.get('kernel', '?')})", n, first, warm, cpu))
    print(bench._fmt(rows[-1]), flush=True)
    saved = family.FUSED_KERNEL
    family.FUSED_KERNEL = False  # the plain path: analyse per point (Newton, jacfwd, all roots)
    try:
        plain, first, warm, cpu = bench.timed(lambda: sweep("exact", 1, 1, theta, e, amplitude, state=False,
                                                            progress=False))
    finally:
        family.FUSED_KERNEL = saved
    rows.append(bench.row("plain path (`analyse`: Newton, `jacfwd`, all roots) via `sweep`, the baseline", n,
                          first, warm, cpu))
    print(bench._fmt(rows[-1]), flush=True)
    base = rows[-1]["points_per_s"]
    for r in rows:
        r["vs_previous"] = r["points_per_s"] / base
    plain_cls, plain_rho = np.asarray(plain.stability)[:, 0, :], np.asarray(plain.spectral_radius)[:, 0, :]
    diff = {name: int(np.sum(np.asarray(results[False][name]) != np.asarray(getattr(plain, name))[:, 0, :]))
            for name in ("exists", "reason", "stability")}
    diff["stability_with_radius"] = int(np.sum(np.asarray(results[True]["stability"]) != plain_cls))
    diff["sweep_stability"] = int(np.sum(np.asarray(fused_sweep.stability) != np.asarray(plain.stability)))
    rho = np.asarray(results[True]["spectral_radius"])
    agreement = {"differing_points": diff,
                 "radius_nan_mismatch": int(np.sum(np.isnan(rho) != np.isnan(plain_rho))),
                 "radius_max_abs_difference": float(np.nanmax(np.abs(rho - plain_rho))) if np.any(
                     np.isfinite(plain_rho)) else float("nan")}
    block = theta[: max(1, bench.CHUNK // side)]
    prof = profile(block, amplitude, e)
    parts = ", ".join(f"{name} {100 * v['fraction']:.0f}%" for name, v in prof.items() if isinstance(v, dict))
    notes = [f"Exact (1,1) atlas, {side} x {side} (theta 5-60 deg x A 0.5-30 deg), e = {e}; warm = best of "
             f"{KERNEL_REPEATS} (the fused kernel's rows, about 0.1 s a call: the machine's noise is larger than "
             "that) or of 3 (the plain path) after a first call that compiles. The plain path is the sweep with "
             "`wedgejax.sweep.family.FUSED_KERNEL = False` (per point: Newton on the tied exact map, `jacfwd`, "
             "every root).",
             f"Fused vs plain, differing points: {diff}; radius NaN where the plain one is NaN except "
             f"{agreement['radius_nan_mismatch']} points, largest difference "
             f"{agreement['radius_max_abs_difference']:.2g}.",
             f"Profile of the fused kernel (classes; CPU time of one block of "
             f"{block.size * side} points, "
             f"{prof['total_cpu_s'] * 1e3:.0f} ms): {parts}."]
    for note in notes:
        print(note, flush=True)
    return {"rows": rows, "notes": notes, "agreement": agreement, "profile": prof,
            "grid": f"{side} x {side} (theta 5-60 deg x A 0.5-30 deg), e = {e}"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small grids (a smoke run)")
    parser.add_argument("--chunk-size", type=int, default=100_000)
    parser.add_argument("--json", help="also write the rows to this JSON file")
    parser.add_argument("--section", action="store_true",
                        help="run section_exact (the fused kernel vs the plain path, as benchmarks/run.py does)")
    args = parser.parse_args()
    if args.section:
        jax.config.update("jax_enable_x64", True)
        out = section_exact(args)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(out, f, indent=1, default=float)
        return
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
