"""Compile time and run speed with XLA's default CPU emitters and with its classic ones (``wedgejax.cli.compiler``).

Each emitter setting is a fresh interpreter (XLA reads ``XLA_FLAGS`` once, when JAX starts), both
run one after the other in the same call of this script, on the same programs and grids:

* the fused block kernels of :mod:`wedgejax.kernels` ((1,1) with the radius), :mod:`wedgejax.kernels_two`
  ((2,1)) and :mod:`wedgejax.kernels_exact` ((1,1));
* the plain path :func:`wedgejax.family.analyse`, vmapped over 8192 points, for four families (the
  per-point programs of the figures, the boundaries and most tests).

Reported per program: tracing + lowering [s], XLA compilation [s], and the warm speed [points/s];
the classes of both settings are compared point for point.

    python benchmarks/bench_compile.py           # the grids of benchmarks/README.md
    python benchmarks/bench_compile.py --quick   # smaller grids
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap

CHILD = """
import json, sys, time
import numpy as np
import jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
from wedgejax import kernels, kernels_two, kernels_exact
from wedgejax.family import analyse
DEG, OMEGA, G = np.pi / 180, 2 * np.pi, 9.81
quick = sys.argv[1] == "1"
out = {}

def measure(name, fn, args, points, repeats):
    t0 = time.perf_counter(); lowered = jax.jit(fn).lower(*args); t1 = time.perf_counter()
    compiled = lowered.compile(); t2 = time.perf_counter()
    res = jax.block_until_ready(compiled(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter(); jax.block_until_ready(compiled(*args)); best = min(best, time.perf_counter() - t)
    classes = res["stability"] if isinstance(res, dict) else res[0]
    out[name] = {"trace_lower_s": t1 - t0, "compile_s": t2 - t1, "warm_s": best, "points": points,
                 "classes": np.asarray(classes).astype(int).ravel().tolist()}

side = 100 if quick else 300
th, am = np.linspace(5, 80, side) * DEG, np.linspace(0.5, 60, side) * DEG
k = kernels.atlas_kernel("rotational", 1, 1, radius=True)
measure("(1,1) block kernel, with the radius", lambda t, a: k(t, 0.5, a, OMEGA, G), (th, am), side * side, 5)
th2, am2 = np.linspace(40, 46, side // 2) * DEG, np.linspace(3, 9, side // 2) * DEG
k2 = kernels_two.atlas_kernel("rotational", 2, 1, radius=True)
measure("(2,1) block kernel, with the radius", lambda t, a: k2(t, 0.5, a, OMEGA, G), (th2, am2), (side // 2) ** 2, 3)
sx = 40 if quick else 100
thx, amx = np.linspace(5, 60, sx) * DEG, np.linspace(0.5, 30, sx) * DEG
kx = kernels_exact.atlas_kernel("exact", 1, 1, radius=True)
measure("exact (1,1) block kernel, with the radius", lambda t, a: kx(t, 0.5, a, OMEGA, G), (thx, amx), sx * sx, 2)
x = np.linspace(0.0, 1.0, 8192)
for model, n, m, theta, amplitude in (("rotational", 1, 1, 5 + 75 * x, (0.5 + 60 * x) * DEG),
                                      ("rotational", 2, 1, 40 + 6 * x, (3 + 6 * x) * DEG),
                                      ("linear", 1, 1, 20 + 40 * x, 0.005 + 0.3 * x),
                                      ("square", 2, 1, 45 + 0 * x, 0.005 + 0.3 * x)):
    def point(t, a, model=model, n=n, m=m):
        r = analyse(model, n, m, t, 0.7, a)
        return r.stability, r.spectral_radius
    measure(f"{model} ({n},{m}) analyse, vmapped", jax.vmap(point), (theta * DEG, amplitude), x.size, 3)
print(json.dumps(out))
"""


def run_child(flag: str | None, quick: bool) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu", WEDGEJAX_NO_CACHE="1")
    env.pop("JAX_COMPILATION_CACHE_DIR", None)  # compile for real, both times
    flags = [f for f in env.pop("XLA_FLAGS", "").split() if "fusion_emitters" not in f]
    if flag:
        flags.append(flag)
    if flags:
        env["XLA_FLAGS"] = " ".join(flags)
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(CHILD), "1" if quick else "0"], env=env,
                          capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-3000:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def section_compilation(args) -> dict:
    """Both emitter settings, one fresh process each: compile seconds and warm points/s per program."""
    import run as bench  # benchmarks/run.py: its row format

    from wedgejax.cli import compiler

    quick = bool(getattr(args, "quick", False))
    if not compiler.flag_supported():
        return {"rows": [], "notes": [f"This jaxlib has no `{compiler.FLAG}`: nothing to compare."]}
    default = run_child(None, quick)
    classic = run_child(compiler.FLAG, quick)
    rows, compile_ratios, run_ratios, differing = [], {}, {}, 0
    for name, d in default.items():
        c = classic[name]
        for label, r in (("default emitters", d), ("classic emitters (the command line's)", c)):
            rows.append(bench.row(f"{name}, {label}", r["points"], r["compile_s"] + r["warm_s"], r["warm_s"],
                                  trace_lower_s=r["trace_lower_s"]))
        compile_ratios[name] = c["compile_s"] / d["compile_s"]
        run_ratios[name] = (d["warm_s"] / c["warm_s"])
        differing += sum(a != b for a, b in zip(d["classes"], c["classes"]))
        print(f"{name}: compile {d['compile_s']:.2f} -> {c['compile_s']:.2f} s, warm {d['warm_s']:.4f} -> "
              f"{c['warm_s']:.4f} s", flush=True)
    total_d = sum(r["compile_s"] for r in default.values())
    total_c = sum(r["compile_s"] for r in classic.values())
    agreement = {"points with another class under the classic emitters": differing,
                 "compile seconds, all programs: default": round(total_d, 2),
                 "compile seconds, all programs: classic": round(total_c, 2)}
    notes = ["`compile [s]` is XLA's compilation alone (`lowered.compile()`); tracing and lowering, the same for "
             "both settings, are `trace_lower_s` in results.json. Each setting is a fresh interpreter with no "
             "compilation cache, run one after the other. Compile time, classic / default: "
             + ", ".join(f"{k} {v:.2f}" for k, v in compile_ratios.items())
             + ". Warm speed, classic / default: " + ", ".join(f"{k} {v:.2f}" for k, v in run_ratios.items())
             + " (above 1: classic faster; the machine's noise is about ±20 %). The command line and the tests "
             "compile with the classic emitters, except the block kernels of sweeps of more than "
             "`wedgejax.sweep.engine.SMALL_SWEEP` points, which keep XLA's default "
             "(`wedgejax.sweep.engine._block_compiler_options`): they are where a large sweep spends its time, "
             "and the coexistence and exact kernels run slower with the classic ones."]
    return {"rows": rows, "agreement": agreement, "notes": notes}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    sec = section_compilation(args)
    print(json.dumps(sec["agreement"], indent=1))
    for note in sec["notes"]:
        print(note)


if __name__ == "__main__":
    main()
