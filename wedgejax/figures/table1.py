"""Table I: the periodic orbits of the vibrating square wedge and their flight-time ratios, n <= 5.

The rows are :func:`wedgejax.orbits.table_one`; the flight times are measured on the map itself:
each (n, m) orbit of the square cartoon (:func:`wedgejax.orbits.square_orbit`, linear actuation at
theta = 45 deg) is iterated over one period with :func:`wedgejax.models.iterate`, and the two
flight times are printed in units of a half drive period ``pi / omega``. They must be the odd
integers ``2m - 1`` (right to left, (38)) and ``2n - 2m + 1`` (left to right).

Orientation: the text of Section IV-A associates m with the right-to-left flight,
``Delta t^r = (2m - 1) pi / omega``, and the table's entries follow it ((n, m) = (2, 1) is 1:3); the
caption says that x belongs to the flight from left to right, the other way round. The table here
follows the text.
"""

from __future__ import annotations

import functools
import math
import pathlib

import numpy as np

from . import _common

TITLE = "Table I: periodic orbits of the square wedge and their flight-time ratios (Markdown)"

N_MAX = 5
E = 0.9  # any e works; a dissipative one shows the orbits are the actuated ones
PRINTED = {  # what the paper's Table I prints (OCR), for the comparison in figures/README.md
    (1, 1): "1:1", (2, 1): "1:3", (2, 2): "3:1", (3, 1): "1:5", (3, 2): "1:1", (3, 3): "5:1",
    (4, 2): "3:5", (4, 3): "5:3",
}


def reduced(a: int, b: int) -> str:
    g = math.gcd(a, b)
    return f"{a // g}:{b // g}"


def measured_rows(n_max: int = N_MAX, e: float = E):
    """Return Table I's rows with the two flight times measured on the map [units of pi/omega]."""
    import jax
    import jax.numpy as jnp

    from wedgejax.models import iterate
    from wedgejax.orbits import square_orbit, table_one

    from .fig8 import band_edges

    omega, g = _common.TWO_PI, _common.G

    @functools.cache
    def measure(period_one: bool):
        # One program per period for every row: with rho = 1, n and m enter the orbit as numbers.
        def flights(n, m, e, amplitude):
            orbit = square_orbit(n, m, e, amplitude, omega, g, model="linear", period_one=period_one)
            _, times = iterate(orbit.state, orbit.params, 2)  # two impacts whatever the period: both flights
            return orbit.exists, times

        return jax.jit(flights)

    rows = []
    for row in table_one(n_max):
        n, m = row["n"], row["m"]
        low, _ = band_edges(n, e, math.sqrt(2.0), omega, g)  # the cartoon's existence limit (43), metres
        exists, times = measure(n == 2 * m - 1)(jnp.asarray(float(n)), jnp.asarray(float(m)), jnp.asarray(e),
                                                  jnp.asarray(1.5 * float(low)))
        half = np.asarray(times) * omega / math.pi
        rows.append({**row, "exists": bool(exists), "dt_right_half_periods": float(half[0]),
                     "dt_left_half_periods": float(half[1]),
                     "measured_ratio": f"{half[0]:.6g}:{half[1]:.6g}",
                     "half_periods": row.get("half_periods", f"{2 * m - 1}:{2 * n - 2 * m + 1}"),
                     "reduced_ratio": reduced(2 * m - 1, 2 * n - 2 * m + 1),
                     "printed_in_paper": PRINTED.get((n, m))})
    return rows


def markdown(rows, n_max: int = N_MAX) -> str:
    """Return Table I and the measured flight times as Markdown."""
    lines = ["# Table I — periodic orbits of the vibrating square wedge-billiard", "",
             "Entry: the ratio of the right-to-left flight time to the left-to-right one, `(2m-1):(2n-2m+1)` in",
             "lowest terms as the paper prints it (the convention of the text, (38); the paper's caption names",
             "the flights the other way round), and its site-swap notation in brackets. X: no orbit (m > n).", ""]
    lines.append("| | " + " | ".join(f"m={m}" for m in range(1, n_max + 1)) + " |")
    lines.append("|---" * (n_max + 1) + "|")
    by_nm = {(r["n"], r["m"]): r for r in rows}
    for n in range(1, n_max + 1):
        cells = []
        for m in range(1, n_max + 1):
            r = by_nm.get((n, m))
            cells.append(f"{r['reduced_ratio']} ({r['siteswap']})" if r else "X")
        lines.append(f"| n={n} | " + " | ".join(cells) + " |")
    lines += ["", f"Flight times measured on the map (square cartoon, e = {E:g}, amplitude 1.5 x the existence",
              "limit (43), one period iterated with `wedgejax.models.iterate`), in half drive periods pi/omega:", "",
              "| n | m | right to left | left to right | (2m-1):(2n-2m+1) | lowest terms | site-swap | period "
              "| paper prints |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        period = "one" if r["period_one"] else "two"
        printed = r["printed_in_paper"] or "—"
        lines.append(f"| {r['n']} | {r['m']} | {r['dt_right_half_periods']:.12g} | {r['dt_left_half_periods']:.12g} "
                     f"| {r['half_periods']} | {r['reduced_ratio']} | {r['siteswap']} | {period} | {printed} |")
    lines += ["", "The paper prints n = 1..4 only (its n = 4 row is incomplete, and the OCR reads 1:5 as \"1:50\");",
              "it reduces 3:3 to 1:1. n also counts the balls of the juggling pattern: (3, 1) and (3, 3) are the",
              "three-ball shower \"51\" (read cyclically, and its mirror image), (3, 2) the three-ball cascade",
              "\"33\".", ""]
    return "\n".join(lines)


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Write Table I as Markdown (``table1.md``) and its data (``table1.json``); ``fmt`` is not used."""
    del quick, fmt
    _common.ensure_x64()
    rows = measured_rows()
    from wedgejax.sweep.store import atomic_write

    md = pathlib.Path(out_dir) / "table1.md"
    with atomic_write(md, "w") as f:
        f.write(markdown(rows))
    return [md, _common.save_json({"table": "Table I", "unit": "pi / omega", "e": E, "rows": rows}, out_dir,
                                  "table1.json", 12)]
