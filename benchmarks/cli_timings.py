"""Wall times of the command line, first and second call, with JAX's persistent compilation cache.

Each command runs as a fresh process (what a user's shell does) three ways: with a fresh cache
folder (first call: compiles and fills the cache), again with that folder (second call: loads the
compiled programs), and with ``WEDGEJAX_NO_CACHE=1`` (every call compiles). Prints a Markdown table
(the one in docs/cli_timings.md) and the machine's load average, which these times depend on.

    python benchmarks/cli_timings.py            # all commands
    python benchmarks/cli_timings.py orbit      # the commands whose verb is named
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

COMMANDS = [
    "python -c import_jax",  # the floor: importing JAX alone (the load of the machine shows here first)
    "wedgejax --help",
    "wedgejax --version",
    "wedgejax orbit --help",
    "wedgejax orbit --model rotational --n 1 --m 1 --theta 30 --e 0.5 --amplitude 10 --json",
    "wedgejax boundary --model rotational --n 1 --m 1 --theta 30 --e 0.5 --json",
    "wedgejax simulate --theta 43 --e 0.5 --amplitude 7.45 --n 2 --m 1 --impacts 200 --perturb 1e-4",
    "wedgejax sweep --theta 1:89:100 --e 0.5 --amplitude 0.1:45:100",
    "wedgejax sweep --model rotational --n 2 --m 1 --no-state --theta 2:80:100 --e 0.5 --amplitude 0.05:20:100",
    "wedgejax sweep --model exact --no-state --theta 5:60:100 --e 0.5 --amplitude 0.5:30:100",
    "wedgejax design --e 0.5 --steps 20",
]


def wall(command: str, env: dict) -> float:
    """Return the wall time [s] of ``command`` run in a fresh process (raises if it fails)."""
    argv = [sys.executable, "-c", "import jax"] if command == "python -c import_jax" else command.split()
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(verbs) -> None:
    rows = []
    for command in COMMANDS:
        words = command.split()
        if verbs and words[1] not in verbs and words[0] != "python":
            continue
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "WEDGEJAX_CACHE_DIR": cache}
            env.pop("WEDGEJAX_NO_CACHE", None)
            first, second = wall(command, env), wall(command, env)
        uncached = wall(command, {**os.environ, "WEDGEJAX_NO_CACHE": "1"})
        rows.append((command, first, second, uncached))
        print(f"{first:6.2f} s {second:6.2f} s {uncached:6.2f} s  {command}", file=sys.stderr, flush=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"Load average {load[0]:.1f} on {os.cpu_count()} CPUs; Python {sys.version.split()[0]}.\n")
    print("| command | first call (fresh cache) | second call (cached) | WEDGEJAX_NO_CACHE=1 |")
    print("|---|---|---|---|")
    for command, first, second, uncached in rows:
        print(f"| `{command}` | {first:.2f} s | {second:.2f} s | {uncached:.2f} s |")


if __name__ == "__main__":
    main(set(sys.argv[1:]))
