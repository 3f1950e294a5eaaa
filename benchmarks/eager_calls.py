"""First and second direct calls of public functions: compiled (``wedgejax.compiled``) and operation by operation.

Each case runs in a fresh interpreter per way: ``compiled`` is the function as the package exports
it, ``op by op`` the same call inside ``wedgejax.compiled.operation_by_operation()`` (every
function it calls run as JAX runs any function called outside ``jit``). The arguments are made
beforehand by a separately jitted program (the same in both ways), so that neither way finds the
other's work in JAX's caches. Printed: the wall time of the first and the second call and the
number of XLA compilations of the first. ``python benchmarks/eager_calls.py`` prints a Markdown
table; ``python benchmarks/run.py --only eager`` writes it into benchmarks/README.md and results.json.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

CASES = ("rotational_orbit(1, 1, ...)", "orbit_stability(rotational (1, 1) orbit)", "rotational_orbit(2, 1, ...)",
         "orbit_stability(rotational (2, 1) orbit)", "find_orbit(rotational (2, 1) orbit, period 2)",
         "find_orbit(a user's Henon map)", "jax.grad of rotational_orbit(2, 1, ...) in A (outside jit)",
         "locate(rotational (1, 1) Neimark-Sacker boundary in A)")

CHILD = r'''
import json, logging, sys, time
import numpy as np
import jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
import wedgejax as wj
from wedgejax.usermap import UserMap
way, case = sys.argv[1], sys.argv[2]
DEG = np.pi / 180
make = jax.jit(wj.rotational_orbit.uncompiled, static_argnums=(0, 1))  # the arguments, in both ways alike
def henon(x, p):
    return jnp.stack([1.0 - p["a"] * x[0] ** 2 + x[1], p["b"] * x[0]]), jnp.int32(0)
if case.startswith("rotational_orbit(1"):
    call = lambda: wj.rotational_orbit(1, 1, 30 * DEG, 0.5, 7.5 * DEG)
elif case.startswith("rotational_orbit(2"):
    call = lambda: wj.rotational_orbit(2, 1, 43 * DEG, 0.5, 7.45 * DEG)
elif case.startswith("orbit_stability(rotational (1"):
    o = jax.block_until_ready(make(1, 1, 30 * DEG, 0.5, 7.5 * DEG))
    call = lambda: wj.orbit_stability(o)
elif case.startswith("orbit_stability(rotational (2"):
    o = jax.block_until_ready(make(2, 1, 43 * DEG, 0.5, 7.45 * DEG))
    call = lambda: wj.orbit_stability(o)
elif case.startswith("find_orbit(rotational"):
    o = jax.block_until_ready(make(2, 1, 43 * DEG, 0.5, 7.45 * DEG))
    call = lambda: wj.find_orbit(o.params, o.state, 2)
elif case.startswith("jax.grad"):
    grad = jax.grad(lambda a: wj.rotational_orbit(2, 1, 43 * DEG, 0.5, a).state.vn)
    call = lambda: grad(jnp.float64(7.45 * DEG))
elif case.startswith("locate"):
    from wedgejax import boundary as B
    point = B.make_point(jnp.float64(30 * DEG), jnp.float64(0.5), jnp.float64(0.0))
    call = lambda: B.locate("rotational", 1, 1, "neimark-sacker", "amplitude", jnp.float64(8.2 * DEG), point)
else:
    model = UserMap(henon, 2, {"a": jnp.float64(1.4), "b": jnp.float64(0.3)})
    seed = model.state_from_vector(jnp.asarray([0.6, 0.2]))
    call = lambda: wj.find_orbit(model, seed, 1, tie_offsets=False)
count = [0]
class Count(logging.Handler):
    def emit(self, record):
        count[0] += "Finished XLA compilation" in record.getMessage()
jax.config.update("jax_log_compiles", True)
log = logging.getLogger("jax"); log.addHandler(Count()); log.setLevel(logging.WARNING); log.propagate = False
from contextlib import nullcontext
from wedgejax.compiled import operation_by_operation
with nullcontext() if way == "compiled" else operation_by_operation():
    t0 = time.perf_counter(); jax.block_until_ready(call()); t1 = time.perf_counter()
    c1 = count[0]; jax.block_until_ready(call()); t2 = time.perf_counter()
print(json.dumps({"first_s": t1 - t0, "compilations": c1, "second_s": t2 - t1}))
'''


def _environment() -> dict:
    """The children's environment: CPU, and XLA's classic emitters as the command line sets them."""
    from wedgejax.cli import compiler

    env = dict(os.environ, JAX_PLATFORMS="cpu")
    if compiler.NAME not in env.get("XLA_FLAGS", "") and compiler.flag_supported():
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + compiler.FLAG).strip()
    return env


def run(way: str, case: str, env: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, way, case], capture_output=True, text=True, check=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure() -> list[dict]:
    """Return one row per case: ``{"call", "compiled": {...}, "uncompiled": {...}}`` (seconds, compilation counts)."""
    rows, env = [], _environment()
    for case in CASES:
        rows.append({"call": case, "compiled": run("compiled", case, env), "uncompiled": run("uncompiled", case, env)})
        print(f"{case}: {rows[-1]}", file=sys.stderr, flush=True)
    return rows


def table(rows: list[dict]) -> str:
    """Return the Markdown table of :func:`measure`'s rows."""
    lines = ["| direct call | first call, compiled | compilations | second call | first call, op by op | "
             "compilations | second call |", "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        a, b = r["compiled"], r["uncompiled"]
        lines.append(f"| `{r['call']}` | {a['first_s']:.2f} s | {a['compilations']} | {1e3 * a['second_s']:.2f} ms | "
                     f"{b['first_s']:.2f} s | {b['compilations']} | {1e3 * b['second_s']:.1f} ms |")
    return "\n".join(lines)


def section_eager(args) -> dict:
    """``python benchmarks/run.py --only eager``: the table, with the measurements in results.json."""
    rows = measure()
    return {"rows": [], "calls": rows,
            "notes": [table(rows), "Each call in a fresh interpreter; `compiled` is the function as the package "
                      "exports it (`wedgejax.compiled`), `op by op` the same call inside "
                      "`wedgejax.compiled.operation_by_operation()`. The arguments are made beforehand by a "
                      "separately jitted program, alike in both ways. XLA's classic CPU emitters, as the command "
                      "line sets them."]}


def main() -> None:
    print(table(measure()))


if __name__ == "__main__":
    main()
