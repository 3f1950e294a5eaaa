"""Run the benchmarks side by side in one process; write benchmarks/results.json and benchmarks/README.md.

    python benchmarks/run.py               # every section (about 2 minutes on the 2-core CPU)
    python benchmarks/run.py --quick       # smaller grids (seconds)
    python benchmarks/run.py --only kernel # one section (names: see BENCHMARKS)
    python benchmarks/run.py --gpu         # also 10^8 points on the first GPU, float64 and mixed

Each section is a function ``section(args) -> {"rows": [...], "notes": [...], ...}`` in
:data:`BENCHMARKS`; another engineer adds one by adding an entry. The README section between
``<!-- run.py:begin -->`` and ``<!-- run.py:end -->`` is rewritten with every section's table
(sections not run this time keep their last results from results.json). Every row carries the load
average measured just before it, since the machine is shared. Compile time is reported apart from
warm run time; no test asserts a time.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
RESULTS = HERE / "results.json"
README = HERE / "README.md"
BEGIN, END = "<!-- run.py:begin -->", "<!-- run.py:end -->"
DEG = np.pi / 180
OMEGA, G = 2.0 * np.pi, 9.81
CHUNK = 100_000  # points per kernel call: about 1e5 is fastest on this CPU (bench_sweep --chunks)


def load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def machine() -> dict:
    import jax

    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "nproc": os.cpu_count(), "load_average": list(os.getloadavg()), "jax": jax.__version__,
            "devices": [str(d) for d in jax.devices()], "date": datetime.datetime.now(datetime.UTC).isoformat()}


# ----------------------------------------------------------------------------------------
# Timing helpers.
# ----------------------------------------------------------------------------------------


def run_blocks(kernel, theta, e, amplitude, device=None):
    """Evaluate ``kernel`` over the grid in row blocks of about CHUNK points; return host arrays."""
    import jax

    rows = max(1, CHUNK // amplitude.size)
    put = (lambda x: jax.device_put(x, device)) if device is not None else (lambda x: x)
    amp = put(amplitude)
    outs = [kernel(put(theta[i:i + rows]), e, amp, OMEGA, G) for i in range(0, theta.size, rows)]
    outs = jax.device_get(outs)
    return {k: np.concatenate([o[k] for o in outs]) for k in outs[0]}


def timed(f, repeats=3):
    """Return ``(result, compile_and_first_s, best_warm_s, cpu_s_of_best)``."""
    t0 = time.perf_counter()
    out = f()
    first = time.perf_counter() - t0
    best, cpu = float("inf"), float("nan")
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        out = f()
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu = wall, time.process_time() - c0
    return out, first, best, cpu


def row(name, points, first, warm, cpu=None, **extra):
    r = {"way": name, "points": int(points), "compile_s": first - warm if first is not None else None,
         "warm_s": warm, "points_per_s": points / warm, "load": load()}
    if cpu is not None:
        r["cpu_s"] = cpu
        r["points_per_cpu_s"] = points / cpu if cpu > 0 else None
    r.update(extra)
    return r


# ----------------------------------------------------------------------------------------
# Operation counts and the machine's limit.
# ----------------------------------------------------------------------------------------

TRANSCENDENTAL = {"sin", "cos", "tan", "acos", "asin", "atan", "atan2", "exp", "log", "log1p", "expm1", "pow",
                  "sqrt", "rsqrt", "cbrt", "tanh", "logistic"}
ARITHMETIC = {"add", "sub", "mul", "div", "neg", "max", "min", "abs", "integer_pow", "square", "sign", "round",
              "floor", "ceil", "rem", "clamp", "add_any"}


def jaxpr_counts(fn, args, points) -> dict:
    """Return (flops, transcendentals) per point of ``fn``'s jaxpr: the work written, before XLA's fusion.

    Each elementwise primitive counts once per element of its output (a per-row value of shape
    ``(N, 1)`` counts ``N`` times, amortised over the block's points); ``integer_pow`` counts its
    multiplications; comparisons and selects are not counted.
    """
    import jax

    flops = trans = 0.0

    def walk(jaxpr, mult=1.0):
        nonlocal flops, trans
        for eqn in jaxpr.eqns:
            size = sum(int(np.prod(v.aval.shape)) for v in eqn.outvars if hasattr(v.aval, "shape"))
            name = eqn.primitive.name
            if name in TRANSCENDENTAL:
                trans += mult * size
            elif name in ARITHMETIC:
                k = max(1, abs(int(eqn.params.get("y", 2))) - 1) if name == "integer_pow" else 1
                flops += mult * size * k
            for p in ("jaxpr", "call_jaxpr", "body_jaxpr", "cond_jaxpr"):
                sub = eqn.params.get(p)
                if sub is not None:
                    trips = 2.0 if name == "while" and p == "body_jaxpr" else 1.0  # _stored: two trips
                    walk(getattr(sub, "jaxpr", sub), mult * trips)
            for sub in eqn.params.get("branches", ()):
                walk(sub.jaxpr, mult)

    walk(jax.make_jaxpr(fn)(*args).jaxpr)
    return {"flops": flops / points, "transcendentals": trans / points}


def xla_counts(fn, args, points) -> dict:
    """Return XLA's cost analysis of the compiled ``fn`` per point (after fusion: with recomputation)."""
    import jax

    ca = jax.jit(fn).lower(*args).compile().cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    return {"flops": ca.get("flops", float("nan")) / points, "transcendentals": ca.get("transcendentals", 0) / points}


def peak_rates(dtype, device=None) -> dict:
    """Return measured elementwise throughput [ops/s] of one fused loop: multiply-adds, and ``sin``.

    Each is one fusion (unrolled chains, no loop) over 10^5 elements, so that it runs from cache as
    the kernel's fusions do; ``sin`` stands for the transcendentals.
    """
    import jax
    import jax.numpy as jnp

    x = jax.device_put(jnp.linspace(0.1, 0.9, CHUNK, dtype=dtype), device)

    @jax.jit
    def fma(y):
        for _ in range(256):
            y = y * 0.999 + 0.001
        return y

    @jax.jit
    def sines(y):
        for _ in range(32):
            y = jnp.sin(y) + 1.5  # arguments stay in (0.5, 2.5)
        return y

    out = {}
    for name, f, ops in (("flops_per_s", fma, 2 * 256), ("transcendentals_per_s", sines, 32)):
        jax.block_until_ready(f(x))
        best = min(_wall(lambda: jax.block_until_ready([f(x) for _ in range(20)])) for _ in range(3))
        out[name] = ops * x.size * 20 / best
    return out


def _wall(f):
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


# ----------------------------------------------------------------------------------------
# Sections.
# ----------------------------------------------------------------------------------------


def section_kernel(args) -> dict:
    """Rotational (1,1) atlas at e = 0.5: fused kernel (float64, mixed) vs the plain sweep, NumPy, Python."""
    import bench_sweep as bs
    import jax

    from wedgejax import kernels
    from wedgejax.sweep import sweep

    side = 300 if args.quick else 1000
    theta = np.linspace(1.0, 89.0, side) * DEG
    amplitude = np.linspace(0.1, 45.0, side) * DEG
    n = side * side
    rows, out = [], {}
    results = {}
    for radius in (False, True):
        for precision in ("float64", "mixed"):
            k = kernels.atlas_kernel("rotational", 1, 1, radius=radius, precision=precision)
            res, first, warm, cpu = timed(lambda k=k: run_blocks(k, theta, 0.5, amplitude))
            name = f"fused kernel, {precision}" + (", + spectral radius" if radius else ", classes")
            extra = {"recomputed_fraction": float(np.mean(res["recomputed"]))} if precision == "mixed" else {}
            rows.append(row(name, n, first, warm, cpu, **extra))
            results[(radius, precision)] = res
            print(_fmt(rows[-1]), flush=True)
    atlas, first, warm, cpu = timed(lambda: sweep("rotational", 1, 1, theta, 0.5, amplitude, state=False,
                                                  progress=False))
    rows.append(row("previous kernel (plain `analyse`: `jacfwd`, all roots), via `sweep`", n,
                    first, warm, cpu))
    print(_fmt(rows[-1]), flush=True)
    prev = np.asarray(atlas.stability)[:, 0, :]
    (ok, cls, rad), first, warm, cpu = timed(lambda: bs.numpy_rotational_atlas(theta, amplitude), repeats=1)
    rows.append(row("NumPy baseline (`bench_sweep.numpy_rotational_atlas`)", n, None, warm, cpu))
    print(_fmt(rows[-1]), flush=True)
    sample = 500 if args.quick else 2000
    idx = np.random.default_rng(0).integers(0, n, sample)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in idx:
        bs.python_rotational_point(theta[i // side], 0.5, amplitude[i % side])
    rows.append(row("Python loop (`bench_sweep.python_rotational_point`, sample)", sample, None,
                    time.perf_counter() - t0, time.process_time() - c0))
    print(_fmt(rows[-1]), flush=True)
    base = rows[4]["points_per_s"]
    for r in rows:
        r["vs_previous"] = r["points_per_s"] / base
    f64 = results[(False, "float64")]["stability"]
    out["agreement"] = {
        "fused_float64_vs_previous_differing_points": int(np.sum(f64 != prev)),
        "fused_mixed_vs_float64_differing_points": int(np.sum(results[(False, "mixed")]["stability"] != f64)),
        "fused_radius_vs_previous_max_relative": float(np.nanmax(np.abs(
            results[(True, "float64")]["spectral_radius"] - np.asarray(atlas.spectral_radius)[:, 0, :])
            / np.asarray(atlas.spectral_radius)[:, 0, :])),
        "numpy_vs_fused_agree_away_from_unit_circle": bs._agreement(f64, cls, rad, ok),
    }
    out["rows"] = rows
    out["grid"] = f"{side} x {side} (theta 1-89 deg x A 0.1-45 deg), e = 0.5, blocks of {CHUNK} points"
    out["devices"] = [str(d) for d in jax.devices()]
    return out


def section_counts(args) -> dict:
    """Flops and transcendentals per point of the fused kernel, and the rate they allow on this machine."""
    import jax.numpy as jnp

    from wedgejax import kernels

    theta = np.linspace(1.0, 89.0, 100) * DEG
    amplitude = np.linspace(0.1, 45.0, 1000) * DEG
    pts = theta.size * amplitude.size
    rates = {"float64": peak_rates(jnp.float64), "float32": peak_rates(jnp.float32)}
    rows = []
    measured = {}
    for r in (args.previous_results or {}).get("kernel", {}).get("rows", []):
        measured[r["way"]] = r
    for radius in (False, True):
        for precision in ("float64", "mixed"):
            k = kernels.atlas_kernel("rotational", 1, 1, radius=radius, precision=precision)
            a = (theta, 0.5, amplitude, OMEGA, G)
            written = jaxpr_counts(k.__wrapped__, a, pts)
            fused = xla_counts(k.__wrapped__, a, pts)
            rate = rates["float32" if precision == "mixed" else "float64"]
            # The limit counts the compiled work (XLA merges the primal copies that each jvp column
            # writes out again, so the jaxpr's count overstates the transcendentals).
            limit = 1.0 / (fused["flops"] / rate["flops_per_s"] + fused["transcendentals"]
                           / rate["transcendentals_per_s"])
            name = f"fused kernel, {precision}" + (", + spectral radius" if radius else ", classes")
            got = measured.get(name, {}).get("points_per_s")
            rows.append({"way": name, "written_flops": written["flops"], "written_transcendentals":
                         written["transcendentals"], "xla_flops": fused["flops"],
                         "xla_transcendentals": fused["transcendentals"], "limit_points_per_s": limit,
                         "measured_points_per_s": got, "fraction_of_limit": got / limit if got else None,
                         "load": load()})
            print(rows[-1], flush=True)
    notes = ["The limit is indicative, not a bound: a fraction above 1 means the kernel beat the microbenchmark. "
             "The rates are measured at another moment of a shared machine, and a transcendental's cost depends on "
             "its argument: at the orbit μ = 0 exactly, so two of the kernel's `sin`/`cos` take libm's fast path, "
             "and XLA counts `sqrt` and `atan2` (inside `arccos`) as transcendentals too. The flop count alone "
             "(428 a point for the float64 class kernel) is the firmer figure."]
    return {"rows": rows, "rates": rates, "notes": notes}


def section_gpu(args) -> dict:
    """Points/s at 10^8 points on the first GPU, float64 and mixed, against the CPU in the same run."""
    import jax

    from wedgejax import kernels

    gpus = [d for d in jax.devices() if d.platform == "gpu"]
    if not gpus:
        return {"rows": [], "notes": ["no GPU in this process (jax.devices() has none): nothing measured"]}
    side = 10_000 if not args.quick else 2000
    theta = np.linspace(1.0, 89.0, side) * DEG
    amplitude = np.linspace(0.1, 45.0, side) * DEG
    n = side * side
    rows = []
    for precision in ("float64", "mixed"):
        k = kernels.atlas_kernel("rotational", 1, 1, precision=precision)
        _, first, warm, _ = timed(lambda k=k: run_blocks(k, theta, 0.5, amplitude, gpus[0]), repeats=2)
        rows.append(row(f"GPU {gpus[0].device_kind}, fused kernel, {precision}", n, first, warm))
        cpu_side = 1000
        th_c, am_c = theta[:: side // cpu_side], amplitude[:: side // cpu_side]
        with jax.default_device(jax.devices("cpu")[0]):
            _, f_c, w_c, _ = timed(lambda k=k: run_blocks(k, th_c, 0.5, am_c, jax.devices("cpu")[0]))
        rows.append(row(f"CPU, fused kernel, {precision} (same run)", th_c.size * am_c.size, f_c, w_c))
        rows[-2]["speedup_vs_cpu"] = rows[-2]["points_per_s"] / rows[-1]["points_per_s"]
        print(_fmt(rows[-2]), _fmt(rows[-1]), flush=True)
    return {"rows": rows}


def section_cli_sweep(args) -> dict:
    """``wedgejax sweep --no-state``: points/s with the start-up cancelled (a big minus a small grid)."""
    import re
    import subprocess
    import tempfile

    repeats = 3  # the start-up's noise is about the size of the big grid's work

    cases = [  # (what, family options, theta grid, A grid, small side, big side)
        ("rotational (1,1), with the spectral radius (the default)", [], "1:89", "0.1:45", 300, 3000),
        ("rotational (1,1), classes only, `--no-radius`", ["--no-radius"], "1:89", "0.1:45", 300, 3000),
        ("rotational (2,1) (Fig. 11's family), with the spectral radius", ["--n", "2", "--m", "1"], "2:80",
         "0.05:20", 100, 1000),
    ]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, XDG_CACHE_HOME=os.path.join(tmp, "cache"))
        env.pop("WEDGEJAX_NO_CACHE", None)
        env.pop("WEDGEJAX_CACHE_DIR", None)
        for c, (what, extra, theta, amplitude, small, big) in enumerate(cases):
            if args.quick:
                small, big = small // 3, big // 3

            reported = []  # the command's own summary: "Computed ... in S s (R points/s ...)"

            def call(side, tag, extra=extra, theta=theta, amplitude=amplitude):
                out = os.path.join(tmp, f"{c}-{tag}-{side}.npz")  # a fresh --out each run
                cmd = ["wedgejax", "sweep", "--no-state", "--theta", f"{theta}:{side}", "--e", "0.5",
                       "--amplitude", f"{amplitude}:{side}", "--out", out, "--no-resume", *extra]
                t0 = time.perf_counter()
                done = subprocess.run(cmd, check=True, env=env, capture_output=True, text=True)
                wall = time.perf_counter() - t0
                found = re.search(r" in ([0-9.e+-]+) s \(([0-9.e+-]+) points/s", done.stdout)
                if side == big and found:
                    reported.append((float(found.group(1)), float(found.group(2))))
                return wall

            call(small, "warm-s")  # fill the compilation cache and the program store: the timed calls are
            call(big, "warm-b")    # second calls, as a user's repeated command
            reported.clear()
            t_small = min(call(small, f"s{i}") for i in range(repeats))
            t_big = min(call(big, f"b{i}") for i in range(repeats))
            points = big * big - small * small
            best = min(reported) if reported else (None, None)
            rows.append(row(f"`wedgejax sweep --no-state`, {what}: {big}² minus {small}²", points, None,
                            t_big - t_small, wall_small_s=t_small, wall_big_s=t_big,
                            case=what, command_sweep_s=best[0], command_points_per_s=best[1]))
            print(_fmt(rows[-1]), f"(the command's own report: {best[1]} points/s)", flush=True)
    notes = [f"Each command a fresh process with a warm compilation cache and program store (`XDG_CACHE_HOME` in a "
             f"temporary folder, filled by a first call of each size); best of {repeats}; the difference of the two "
             "grids cancels the start-up (importing JAX, loading the programs, writing the file's header), "
             "which varies by some tenths of a second from one call to the next on this machine. "
             "`wall_small_s` in results.json is the whole second call of the small grid.",
             "The rate each big call reports itself (its summary line: the blocks computed and stored; start-up, "
             "loading the programs and writing the file not counted), best of "
             f"{repeats}: " + "; ".join(f"{r['case']}: {_g(r['command_points_per_s'])} points/s" for r in rows) + "."]
    return {"rows": rows, "notes": notes}


def _section(module: str, name: str):
    """Return a section that imports ``module.name`` when run (each bench file is its own script too)."""
    def run(args):
        import importlib

        return getattr(importlib.import_module(module), name)(args)

    run.__doc__ = f"`benchmarks/{module}.py`'s `{name}`"
    return run


BENCHMARKS = {"kernel": section_kernel, "counts": section_counts, "cli_sweep": section_cli_sweep,
              "period_two": _section("bench_period_two", "section_period_two"),
              "coexistence": _section("bench_period_two", "section_coexistence"),
              "exact": _section("bench_exact", "section_exact"),
              "boundaries": _section("bench_boundaries_bulk", "section_boundaries"),
              "compilation": _section("bench_compile", "section_compilation"),
              "eager": _section("eager_calls", "section_eager"),
              "gpu": section_gpu}
TITLES = {"cli_sweep": "Command-line sweep, rotational (1,1)", "period_two": "Period-two (2,1) atlas",
          "coexistence": "Coexistence counts, rotational (2,1)",
          "exact": "Exact-model atlas", "boundaries": "Typed boundaries in bulk",
          "compilation": "Compilation: XLA's default and classic CPU emitters",
          "eager": "Python: direct calls of the public functions, compiled and operation by operation"}


# ----------------------------------------------------------------------------------------
# Output.
# ----------------------------------------------------------------------------------------


def _fmt(r):
    return (f"{r['way']}: {r['points']} points, {r['warm_s']:.4g} s warm, {r['points_per_s']:.3g} points/s "
            f"(load {r['load']:.1f})")


def _g(x, spec=".3g"):
    return "—" if x is None else format(x, spec)


def markdown(results: dict) -> str:
    m = results.get("machine", {})
    lines = [BEGIN, "", "## Fused period-one kernel (`python benchmarks/run.py`)", "",
             f"Written by `python benchmarks/run.py{results.get('command', '')}` on {m.get('date', '?')[:16]} UTC: "
             f"{m.get('cpu', '?')}, nproc {m.get('nproc', '?')}, load average "
             f"{', '.join(f'{x:.2f}' for x in m.get('load_average', []))} at the start, jax {m.get('jax', '?')}, "
             f"devices {', '.join(m.get('devices', []))}, float64 unless the row says mixed. Each row gives the "
             "1-minute load average just before it was timed: the machine is shared, so compare rows of "
             "one run, not runs. Numbers: `benchmarks/results.json`.", ""]
    k = results.get("kernel")
    if k:
        lines += [f"Rotational (1,1) atlas, {k['grid']}; warm run = best of 3 after a first call that compiles "
                  f"(run by {k.get('run', '?')}).", "",
                  "| way | points | compile [s] | warm [s] | points/s | points per CPU-s | vs previous | load |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in k["rows"]:
            way = r["way"] + (f" ({100 * r['recomputed_fraction']:.2f}% recomputed in float64)"
                              if "recomputed_fraction" in r else "")
            lines.append(f"| {way} | {r['points']} | {_g(r['compile_s'], '.2f')} | {r['warm_s']:.3g} | "
                         f"{r['points_per_s']:.3g} | {_g(r.get('points_per_cpu_s'))} | {r['vs_previous']:.2f}× | "
                         f"{r['load']:.1f} |")
        a = k["agreement"]
        lines += ["", "Classes: fused float64 vs previous kernel differ on "
                  f"{a['fused_float64_vs_previous_differing_points']} points; mixed vs float64 on "
                  f"{a['fused_mixed_vs_float64_differing_points']}; spectral radius vs previous kernel: largest "
                  f"relative difference {a['fused_radius_vs_previous_max_relative']:.2g}; NumPy (finite differences, "
                  f"`eigvals`) agrees on {a['numpy_vs_fused_agree_away_from_unit_circle']:.5f} of the points away "
                  "from |λ| = 1.", ""]
    c = results.get("counts")
    if c:
        r64, r32 = c["rates"]["float64"], c["rates"]["float32"]
        lines += ["Work per point (per-row work amortised over the 1000 points of a row) and the rate it allows. "
                  "*Written*: the kernel's jaxpr, each operation once (each `jvp` column writes the primal out "
                  "again, so it overstates). *XLA*: the compiled kernel's cost analysis (after common-subexpression "
                  "elimination, and counting what fusion recomputes). The limit is the XLA count at this machine's "
                  "measured "
                  f"elementwise rates (float64: {r64['flops_per_s']:.3g} flop/s, {r64['transcendentals_per_s']:.3g} "
                  f"sin/s; float32: {r32['flops_per_s']:.3g} flop/s, {r32['transcendentals_per_s']:.3g} sin/s, all "
                  f"cores; run by {c.get('run', '?')}).", "",
                  "| kernel | flops (written) | transcendentals (written) | flops (XLA) | transcendentals (XLA) | "
                  "limit [points/s] | measured [points/s] | fraction |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in c["rows"]:
            lines.append(f"| {r['way']} | {r['written_flops']:.0f} | {r['written_transcendentals']:.1f} | "
                         f"{r['xla_flops']:.0f} | {r['xla_transcendentals']:.1f} | {r['limit_points_per_s']:.3g} | "
                         f"{_g(r['measured_points_per_s'])} | {_g(r['fraction_of_limit'], '.2f')} |")
        lines.append("")
        lines += [*c.get("notes", []), ""]
    gpu = results.get("gpu")
    if gpu:
        if gpu["rows"]:
            lines += ["GPU (`--gpu`):", "", "| way | points | compile [s] | warm [s] | points/s | vs CPU |",
                      "| --- | ---: | ---: | ---: | ---: | ---: |"]
            for r in gpu["rows"]:
                lines.append(f"| {r['way']} | {r['points']} | {_g(r['compile_s'], '.2f')} | {r['warm_s']:.3g} | "
                             f"{r['points_per_s']:.3g} | {_g(r.get('speedup_vs_cpu'), '.1f')} |")
            lines.append("")
        for note in gpu.get("notes", []):
            lines.append(f"GPU: {note}.")
        lines.append("")
    for name, title in TITLES.items():
        sec = results.get(name)
        if sec:
            lines += _generic(title, sec)
    for note in results.get("notes", []):
        lines.append(note)
    lines += ["", END]
    return "\n".join(lines)


def _generic(title: str, sec: dict) -> list:
    """Return the markdown of a section's rows (points/s table), its agreement counts and notes."""
    lines = [f"### {title}", ""]
    if sec.get("grid"):
        lines += [f"{sec['grid']} (run by {sec.get('run', '?')}).", ""]
    else:
        lines += [f"Run by {sec.get('run', '?')}.", ""]
    if sec.get("rows"):
        lines += ["| way | points | compile [s] | warm [s] | points/s | vs previous | load |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for r in sec["rows"]:
            lines.append(f"| {r['way']} | {r['points']} | {_g(r.get('compile_s'), '.2f')} | {r['warm_s']:.3g} | "
                         f"{r['points_per_s']:.3g} | {_g(r.get('vs_previous'), '.2f')}"
                         f"{'×' if r.get('vs_previous') else ''} | "
                         f"{r['load']:.1f} |")
        lines.append("")
    for k, v in (sec.get("agreement") or {}).items():
        lines.append(f"* {k.replace('_', ' ')}: {_g(v) if isinstance(v, float) else v}")
    if sec.get("agreement"):
        lines.append("")
    for note in sec.get("notes", []):
        lines += [note, ""]
    return lines


def write_readme(text: str) -> None:
    old = README.read_text() if README.exists() else "# Benchmarks\n"
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + text + rest.split(END, 1)[1]
    else:
        new = old.rstrip("\n") + "\n\n" + text + "\n"
    README.write_text(new)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", choices=sorted(BENCHMARKS), help="run only this section (repeatable)")
    ap.add_argument("--quick", action="store_true", help="small grids (a smoke run; not for the README)")
    ap.add_argument("--gpu", action="store_true", help="also the GPU section (10^8 points)")
    ap.add_argument("--no-write", action="store_true", help="print only; leave results.json and README.md")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    previous = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    args.previous_results = previous
    names = args.only or [n for n in BENCHMARKS if n != "gpu" or args.gpu]
    results = dict(previous)
    results["machine"] = machine()
    results["command"] = "".join(f" {a}" for a in (argv if argv is not None else sys.argv[1:]))
    print(f"# {results['machine']}", flush=True)
    for name in names:
        print(f"## {name}", flush=True)
        started = datetime.datetime.now(datetime.UTC).isoformat()[:16]
        results[name] = BENCHMARKS[name](args)
        results[name]["run"] = f"`python benchmarks/run.py{results['command']}`, {started} UTC"
        args.previous_results = results  # the counts section reads the kernel section's rates
    results["machine"]["load_average_end"] = list(os.getloadavg())
    if not args.no_write:
        RESULTS.write_text(json.dumps(results, indent=1, default=float) + "\n")
        write_readme(markdown(results))
    print(markdown(results))


if __name__ == "__main__":
    main()
