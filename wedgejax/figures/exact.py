"""The exact rotational wedge beside the small-amplitude model of Section V (issue 6).

The paper's rotational model keeps the flight of the fixed wedge and rotates only the impact frame
(Fig. 6, right). :mod:`wedgejax.exact` solves the exact model, in which the edges turn during the
flight. Both models share their period-one orbits (54)-(58) (``mu = 0`` at the steady impacts) but
not their Jacobians. This figure compares the stable amplitude intervals of the (1, 1) orbit for
theta = 20, 30, 40 deg and e = 0.5, 0.7, 0.9 (the table of ``docs/exact.md``), the spectral radii
along the amplitude, the stable sets in the (theta, A) plane as in Fig. 7(a), and how fast the two
models' intervals converge as e -> 1.

Data (``exact.json``): the intervals with the kind of boundary at each end and the relative
shifts, the spectral-radius curves, the convergence study, and the (theta, A) masks.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from . import _common

TITLE = "Exact rotational wedge vs the small-angle model: stable amplitudes of the (1,1) orbit"

THETAS = (20.0, 30.0, 40.0)  # deg
RESTITUTIONS = (0.5, 0.7, 0.9)
CONVERGENCE_E = (0.8, 0.9, 0.95, 0.98, 0.99, 0.995)
MODELS = {"small_amplitude": "rotational", "exact": "exact"}
MAP_THETA = (5.0, 60.0)  # deg, the (theta, A) plane of Fig. 7(a)
MAP_AMPLITUDE = (0.3, 30.0)  # deg, log-spaced
DEG = math.pi / 180.0


def _settings(quick: bool) -> dict:
    if quick:
        return {"samples": 48, "bisections": 40, "curve": 60, "conv_e": (0.9, 0.95, 0.98), "map": (22, 22)}
    return {"samples": 320, "bisections": 52, "curve": 240, "conv_e": CONVERGENCE_E, "map": (111, 120)}


def _intervals(model: str, thetas_deg, es, s: dict):
    from wedgejax.intervals import stable_amplitude_intervals

    return stable_amplitude_intervals(model, 1, 1, np.radians(thetas_deg), np.asarray(es, float),
                                      samples=s["samples"], bisections=s["bisections"])


def compute(quick: bool) -> dict:
    """Return everything the figure shows (package units converted to degrees)."""
    from wedgejax.intervals import classify_points
    from wedgejax.orbits import rotational_minimum_amplitude

    _common.ensure_x64()
    s = _settings(quick)
    th, ee = np.meshgrid(THETAS, RESTITUTIONS, indexing="ij")
    th, ee = th.ravel(), ee.ravel()
    found = {name: _intervals(model, th, ee, s) for name, model in MODELS.items()}
    rows = []
    for j in range(th.size):
        a_min = math.degrees(float(rotational_minimum_amplitude(1, math.radians(th[j]), ee[j])))
        row = {"theta_deg": float(th[j]), "e": float(ee[j]), "minimum_amplitude_deg": a_min}
        for name in MODELS:
            row[name] = [{"lo_deg": math.degrees(iv.lo), "hi_deg": math.degrees(iv.hi), "lo_kind": iv.lo_kind,
                          "hi_kind": iv.hi_kind} for iv in found[name][j]]
        if len(row["small_amplitude"]) == 1 and len(row["exact"]) == 1:
            sm, xa = row["small_amplitude"][0], row["exact"][0]
            row["shift_lo_percent"] = 100.0 * (xa["lo_deg"] / sm["lo_deg"] - 1.0)
            row["shift_hi_percent"] = 100.0 * (xa["hi_deg"] / sm["hi_deg"] - 1.0)
            row["width_change_percent"] = 100.0 * ((xa["hi_deg"] - xa["lo_deg"]) / (sm["hi_deg"] - sm["lo_deg"]) - 1.0)
        rows.append(row)

    # Spectral radius along the amplitude, from just above A_min (log-spaced in A - A_min).
    curves = []
    for j in range(th.size):
        a_min = float(rotational_minimum_amplitude(1, math.radians(th[j]), ee[j]))
        amps = a_min * (1.0 + np.geomspace(1e-4, 30.0 * DEG / a_min, s["curve"]))
        amps = amps[amps < math.radians(MAP_AMPLITUDE[1])]
        entry = {"theta_deg": float(th[j]), "e": float(ee[j]), "amplitude_deg": np.degrees(amps)}
        for name, model in MODELS.items():
            _, rho, reason, _ = classify_points(model, 1, 1, math.radians(th[j]), ee[j], amps)
            entry[name] = rho
            entry[name + "_reason"] = reason
        curves.append(entry)

    # Convergence of the interval ends as e -> 1.
    conv_e = np.asarray(s["conv_e"])
    tc, ec = np.meshgrid(THETAS, conv_e, indexing="ij")
    conv = {name: _intervals(model, tc.ravel(), ec.ravel(), s) for name, model in MODELS.items()}
    convergence = []
    for j, (t, e) in enumerate(zip(tc.ravel(), ec.ravel())):
        sm, xa = conv["small_amplitude"][j], conv["exact"][j]
        if len(sm) == 1 and len(xa) == 1:
            convergence.append({"theta_deg": float(t), "e": float(e), "small_lo_deg": math.degrees(sm[0].lo),
                                "small_hi_deg": math.degrees(sm[0].hi), "exact_lo_deg": math.degrees(xa[0].lo),
                                "exact_hi_deg": math.degrees(xa[0].hi), "gap_lo": xa[0].lo / sm[0].lo - 1.0,
                                "gap_hi": xa[0].hi / sm[0].hi - 1.0})
    rates = {}
    for t in THETAS:
        pts = [c for c in convergence if c["theta_deg"] == t and c["gap_lo"] > 0 and c["gap_hi"] > 0]
        if len(pts) >= 2:
            x = np.log([1.0 - c["e"] for c in pts])
            rates[f"{t:g}"] = {"lo": float(np.polyfit(x, np.log([c["gap_lo"] for c in pts]), 1)[0]),
                               "hi": float(np.polyfit(x, np.log([c["gap_hi"] for c in pts]), 1)[0])}

    # The stable sets in the (theta, A) plane, as Fig. 7(a).
    n_t, n_a = s["map"]
    map_theta = np.linspace(*MAP_THETA, n_t)
    map_amp = np.geomspace(*MAP_AMPLITUDE, n_a)
    masks = {}
    for e in RESTITUTIONS:
        tt, aa = np.meshgrid(np.radians(map_theta), np.radians(map_amp), indexing="ij")
        for name, model in MODELS.items():
            cls, _, _, _ = classify_points(model, 1, 1, tt, e, aa)
            masks[f"{name}_e{e:g}"] = cls
    return {"intervals": rows, "curves": curves, "convergence": convergence, "convergence_rates": rates,
            "map": {"theta_deg": map_theta, "amplitude_deg": map_amp, "classes": masks,
                    "classes_legend": "0 stable, 1 marginal, 2 unstable, 3 no orbit (or not admissible)"},
            "quick": quick}


def _encode(mask) -> list:
    """Run-length encode each row of an integer mask as "value*count" tokens (as the other figures)."""
    out = []
    for row in np.asarray(mask):
        tokens, start = [], 0
        for i in range(1, row.size + 1):
            if i == row.size or row[i] != row[start]:
                tokens.append(f"{int(row[start])}*{i - start}")
                start = i
        out.append(" ".join(tokens))
    return out


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Write ``exact.<fmt>`` and ``exact.json`` into ``out_dir``; return their paths."""
    data = compute(quick)
    plt = _common.pyplot()
    colours = dict(zip(RESTITUTIONS, ("#1f77b4", "#2ca02c", "#d62728")))
    fig, axes = plt.subplots(2, 3, figsize=(13.5, 8.2))

    for ax, t in zip(axes[0], THETAS):
        for c in data["curves"]:
            if c["theta_deg"] != t:
                continue
            col = colours[c["e"]]
            ax.plot(c["amplitude_deg"], c["exact"], color=col, lw=1.4, label=f"e = {c['e']:g}, exact")
            ax.plot(c["amplitude_deg"], c["small_amplitude"], color=col, lw=1.0, ls="--",
                    label=f"e = {c['e']:g}, small-angle (59)")
            a_min = next(r["minimum_amplitude_deg"] for r in data["intervals"]
                         if r["theta_deg"] == t and r["e"] == c["e"])
            ax.axvline(a_min, color=col, lw=0.7, ls=":")
        ax.axhline(1.0, color="0.3", lw=0.8)
        ax.set_xscale("log")
        ax.set_ylim(0.6, 2.0)
        ax.set_xlim(0.5, 30.0)
        ax.set_xlabel("rotation amplitude A [deg]")
        ax.set_ylabel("spectral radius [-]")
        ax.set_title(f"(1,1) orbit, theta = {t:g} deg: dotted = A_min (58)")
        if t == THETAS[0]:
            ax.legend(loc="upper right", ncol=1)

    # Interval bars.
    ax = axes[1, 0]
    labels, y = [], 0
    for r in data["intervals"]:
        col = colours[r["e"]]
        for name, dy, hatch in (("small_amplitude", 0.18, "//"), ("exact", -0.18, None)):
            for iv in r[name]:
                ax.barh(y + dy, iv["hi_deg"] - iv["lo_deg"], left=iv["lo_deg"], height=0.32, color=col,
                        alpha=0.45 if hatch else 0.9, hatch=hatch, edgecolor=col)
        labels.append(f"{r['theta_deg']:g} deg, e = {r['e']:g}")
        y += 1
    ax.set_yticks(range(len(labels)), labels)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlim(0.5, 20.0)
    ticks = [0.5, 1, 2, 5, 10, 20]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel("stable amplitudes A [deg] (hatched: small-angle, solid: exact)")
    ax.set_title("Stable intervals of A, both models")

    # Fig. 7(a)-like stable sets.
    ax = axes[1, 1]
    mp = data["map"]
    tt, aa = np.meshgrid(mp["theta_deg"], mp["amplitude_deg"], indexing="ij")
    for e in RESTITUTIONS:
        for name, ls in (("small_amplitude", "--"), ("exact", "-")):
            stable = (np.asarray(mp["classes"][f"{name}_e{e:g}"]) == 0).astype(float)
            if stable.any():
                ax.contour(tt, aa, stable, levels=[0.5], colors=[colours[e]], linestyles=ls, linewidths=1.2)
        ax.plot([], [], color=colours[e], label=f"e = {e:g}")
    ax.plot([], [], color="0.3", ls="--", label="small-angle (59)")
    ax.plot([], [], color="0.3", ls="-", label="exact")
    ax.set_yscale("log")
    ax.set_xlabel("theta [deg]")
    ax.set_ylabel("A [deg]")
    ax.set_title("Stable sets in (theta, A), as Fig. 7(a)")
    ax.legend(loc="upper left")

    # Convergence as e -> 1.
    ax = axes[1, 2]
    marks = dict(zip(THETAS, ("o", "s", "^")))
    for t in THETAS:
        pts = [c for c in data["convergence"] if c["theta_deg"] == t]
        x = [1.0 - c["e"] for c in pts]
        ax.loglog(x, [abs(c["gap_lo"]) for c in pts], marker=marks[t], color="#1f77b4", lw=1,
                  label=f"lower end (fold), theta = {t:g}")
        ax.loglog(x, [abs(c["gap_hi"]) for c in pts], marker=marks[t], color="#d62728", lw=1,
                  label=f"upper end (Neimark-Sacker), theta = {t:g}")
    xs = np.array([0.2, 0.005])
    ax.loglog(xs, 2.0 * xs**2, color="0.4", ls=":", label="slope 2: (1 - e)^2")
    ax.set_xlabel("1 - e [-]")
    ax.set_ylabel("relative gap, exact / small-angle - 1 [-]")
    ax.set_title("Interval ends converge as e -> 1")
    ax.legend(loc="lower right", fontsize=6.5)

    fig.suptitle("Exact rotational wedge (edges moving during the flight) vs the small-angle model of Section V",
                 fontsize=11)
    fig.tight_layout()
    out_dir = pathlib.Path(out_dir)
    png = _common.save_figure(fig, out_dir, "exact", fmt)
    saved = dict(data)
    saved["map"] = dict(mp, classes={k: _encode(v) for k, v in mp["classes"].items()},
                        classes_encoding="rows over theta, run-length 'value*count' tokens over A")
    js = _common.save_json(saved, out_dir, "exact.json")
    return [png, js]
