"""First and second direct calls of public functions: compiled (``wedgejax.compiled``) and operation by operation.

Each case runs in a fresh interpreter per way: ``compiled`` is the function as the package exports
it, ``op by op`` its ``.uncompiled`` function, run as JAX runs any function called outside
``jit``. The arguments are made beforehand by a separately jitted program (the same in both
ways), so that neither way finds the other's work in JAX's caches. Printed: the wall time of the
first and the second call and the number of XLA compilations of the first.
``python benchmarks/eager_calls.py`` prints a Markdown table.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

CASES = ("rotational_orbit(1, 1, ...)", "orbit_stability(rotational (1, 1) orbit)", "rotational_orbit(2, 1, ...)",
         "orbit_stability(rotational (2, 1) orbit)", "find_orbit(rotational (2, 1) orbit, period 2)",
         "find_orbit(a user's Henon map)")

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
def fn(f):
    return f if way == "compiled" else f.uncompiled
if case.startswith("rotational_orbit(1"):
    call = lambda: fn(wj.rotational_orbit)(1, 1, 30 * DEG, 0.5, 7.5 * DEG)
elif case.startswith("rotational_orbit(2"):
    call = lambda: fn(wj.rotational_orbit)(2, 1, 43 * DEG, 0.5, 7.45 * DEG)
elif case.startswith("orbit_stability(rotational (1"):
    o = jax.block_until_ready(make(1, 1, 30 * DEG, 0.5, 7.5 * DEG))
    call = lambda: fn(wj.orbit_stability)(o)
elif case.startswith("orbit_stability(rotational (2"):
    o = jax.block_until_ready(make(2, 1, 43 * DEG, 0.5, 7.45 * DEG))
    call = lambda: fn(wj.orbit_stability)(o)
elif case.startswith("find_orbit(rotational"):
    o = jax.block_until_ready(make(2, 1, 43 * DEG, 0.5, 7.45 * DEG))
    call = lambda: fn(wj.find_orbit)(o.params, o.state, 2)
else:
    model = UserMap(henon, 2, {"a": jnp.float64(1.4), "b": jnp.float64(0.3)})
    seed = model.state_from_vector(jnp.asarray([0.6, 0.2]))
    call = lambda: fn(wj.find_orbit)(model, seed, 1, tie_offsets=False)
count = [0]
class Count(logging.Handler):
    def emit(self, record):
        count[0] += "Finished XLA compilation" in record.getMessage()
jax.config.update("jax_log_compiles", True)
log = logging.getLogger("jax"); log.addHandler(Count()); log.setLevel(logging.WARNING); log.propagate = False
t0 = time.perf_counter(); jax.block_until_ready(call()); t1 = time.perf_counter()
c1 = count[0]; jax.block_until_ready(call()); t2 = time.perf_counter()
print(json.dumps({"first_s": t1 - t0, "compilations": c1, "second_s": t2 - t1}))
'''


def run(way: str, case: str) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", CHILD, way, case], capture_output=True, text=True, check=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    print("| direct call | first call, compiled | compilations | second call | first call, op by op | "
          "compilations | second call |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for case in CASES:
        a, b = run("compiled", case), run("uncompiled", case)
        print(f"| `{case}` | {a['first_s']:.2f} s | {a['compilations']} | {1e3 * a['second_s']:.2f} ms | "
              f"{b['first_s']:.2f} s | {b['compilations']} | {1e3 * b['second_s']:.1f} ms |", flush=True)


if __name__ == "__main__":
    main()
