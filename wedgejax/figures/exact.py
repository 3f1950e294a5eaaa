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
    steps = _common.Steps("exact", 4)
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
    steps.step("stable intervals, both models")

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
    steps.step("spectral radius along A")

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
    steps.step("convergence as e -> 1")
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
    steps.step("stable sets in (theta, A)")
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


def _large_components(mask, min_cells: int) -> np.ndarray:
    """Return ``mask`` without its connected pieces (4-neighbour) of fewer than ``min_cells`` cells.

    The stable sets have thin slivers along the minimum amplitude (58) that a grid samples as
    scattered single cells; drawn as outlines they read as dots. The figure draws the large pieces
    and the line (58) itself (the data file keeps every cell).
    """
    mask = np.asarray(mask, dtype=bool)
    keep = np.zeros_like(mask)
    seen = np.zeros_like(mask)
    rows, cols = mask.shape
    for i0, j0 in zip(*np.nonzero(mask)):
        if seen[i0, j0]:
            continue
        piece, todo = [], [(i0, j0)]
        seen[i0, j0] = True
        while todo:
            i, j = todo.pop()
            piece.append((i, j))
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if 0 <= a < rows and 0 <= b < cols and mask[a, b] and not seen[a, b]:
                    seen[a, b] = True
                    todo.append((a, b))
        if len(piece) >= min_cells:
            keep[tuple(np.transpose(piece))] = True
    return keep


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Write ``exact.<fmt>`` and ``exact.json`` into ``out_dir``; return their paths."""
    data = compute(quick)
    plt = _common.pyplot()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from wedgejax.orbits import rotational_minimum_amplitude

    colours = dict(zip(RESTITUTIONS, ("#1f77b4", "#2ca02c", "#d62728")))
    fig, axes = plt.subplots(2, 3, figsize=(13.5, 8.6))

    for ax, t in zip(axes[0], THETAS):
        for c in data["curves"]:
            if c["theta_deg"] != t:
                continue
            col = colours[c["e"]]
            ax.plot(c["amplitude_deg"], c["exact"], color=col, lw=1.4)
            ax.plot(c["amplitude_deg"], c["small_amplitude"], color=col, lw=1.0, ls="--")
            a_min = next(r["minimum_amplitude_deg"] for r in data["intervals"]
                         if r["theta_deg"] == t and r["e"] == c["e"])
            ax.axvline(a_min, color=col, lw=0.7, ls=":")
        ax.axhline(1.0, color="0.3", lw=0.8)
        ax.set_xscale("log")
        ax.set_ylim(0.6, 2.0)
        ax.set_xlim(0.5, 30.0)
        ax.set_xlabel(r"vibration amplitude $A$ [deg]")
        ax.set_ylabel(r"spectral radius $\max|\lambda|$ [-]")
        ax.set_title(rf"(1, 1) orbit, $\theta$ = {t:g}°")
    # One legend for the top row, above it: colour = e, line style = model.
    handles = [Line2D([], [], color=colours[e], lw=1.4, label=f"$e$ = {e:g}") for e in RESTITUTIONS]
    handles += [Line2D([], [], color="0.3", lw=1.4, label="exact model"),
                Line2D([], [], color="0.3", lw=1.0, ls="--", label="small-angle model (59)"),
                Line2D([], [], color="0.3", lw=0.7, ls=":", label=r"minimum amplitude $A_{\min}$ (58)")]
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=len(handles), fontsize=8.5,
               frameon=False)

    # Interval bars.
    ax = axes[1, 0]
    labels, y = [], 0
    for r in data["intervals"]:
        col = colours[r["e"]]
        for name, dy, hatch in (("small_amplitude", 0.18, "//"), ("exact", -0.18, None)):
            for iv in r[name]:
                ax.barh(y + dy, iv["hi_deg"] - iv["lo_deg"], left=iv["lo_deg"], height=0.32, color=col,
                        alpha=0.45 if hatch else 0.9, hatch=hatch, edgecolor=col)
        labels.append(rf"$\theta$ = {r['theta_deg']:g}°, $e$ = {r['e']:g}")
        y += 1
    ax.set_yticks(range(len(labels)), labels)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlim(0.5, 20.0)
    ticks = [0.5, 1, 2, 5, 10, 20]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel(r"stable vibration amplitudes $A$ [deg] (hatched: small-angle model, solid: exact)")
    ax.set_title("Stable intervals of $A$, both models")

    # Fig. 7(a)-like stable sets: the exact one filled, the small-angle one outlined.
    ax = axes[1, 1]
    mp = data["map"]
    theta, amp = np.asarray(mp["theta_deg"]), np.asarray(mp["amplitude_deg"])
    for e in RESTITUTIONS:
        for name in ("small_amplitude", "exact"):
            stable = _large_components(np.asarray(mp["classes"][f"{name}_e{e:g}"]) == 0, 4)
            if not stable.any():
                continue
            if name == "exact":
                ax.contourf(theta, amp, stable.T.astype(float), levels=[0.5, 1.5], colors=[colours[e]], alpha=0.25)
            for line in _common.contour_lines(theta, amp, stable):
                ax.plot(line[:, 0], line[:, 1], color=colours[e], lw=1.2 if name == "exact" else 1.0,
                        ls="-" if name == "exact" else "--")
        a_min = np.degrees(np.asarray(rotational_minimum_amplitude(1, np.radians(theta), e)))
        ax.plot(theta, a_min, ":", color=colours[e], lw=0.9)
    ax.set_yscale("log")
    ax.set_xlim(*MAP_THETA)
    ax.set_ylim(*MAP_AMPLITUDE)
    ax.set_xlabel(r"impact angle $\theta$ [deg]")
    ax.set_ylabel(r"vibration amplitude $A$ [deg]")
    ax.set_title(r"Stable sets in ($\theta$, $A$), as Fig. 7(a)")
    ax.legend(handles=[Patch(facecolor="0.5", alpha=0.25, edgecolor="0.3", label="exact model: stable"),
                       Line2D([], [], color="0.3", ls="--", label="small-angle model: boundary"),
                       Line2D([], [], color="0.3", ls=":", label=r"minimum amplitude $A_{\min}$ (58)"
                              "\n(thin stable strips along it not drawn)")],
              loc="lower right", fontsize=7)

    # Convergence as e -> 1: colour = which end, marker = theta.
    ax = axes[1, 2]
    marks = dict(zip(THETAS, ("o", "s", "^")))
    ends = (("gap_lo", "#1f77b4"), ("gap_hi", "#d62728"))
    for t in THETAS:
        pts = [c for c in data["convergence"] if c["theta_deg"] == t]
        x = [1.0 - c["e"] for c in pts]
        for key, col in ends:
            ax.loglog(x, [abs(c[key]) for c in pts], marker=marks[t], ms=4, color=col, lw=1)
    xs = np.array([0.2, 0.005])
    ax.loglog(xs, 2.0 * xs**2, color="0.4", ls=":")
    handles = [Line2D([], [], color="#1f77b4", lw=1, label="lower end (branch point, +1)"),
               Line2D([], [], color="#d62728", lw=1, label="upper end (Neimark–Sacker)")]
    handles += [Line2D([], [], color="0.4", ls="none", marker=marks[t], label=rf"$\theta$ = {t:g}°") for t in THETAS]
    handles.append(Line2D([], [], color="0.4", ls=":", label=r"slope 2: $2(1 - e)^2$"))
    ax.set_xlabel(r"$1 - e$ [-]")
    ax.set_ylabel("relative gap, exact / small-angle − 1 [-]")
    ax.set_title(r"Interval ends converge as $e \to 1$")
    ax.legend(handles=handles, loc="upper left", fontsize=7)

    fig.suptitle("Exact rotational wedge (edges moving during the flight) vs the small-angle model of Section V",
                 fontsize=11, y=0.99)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    out_dir = pathlib.Path(out_dir)
    png = _common.save_figure(fig, out_dir, "exact", fmt)
    saved = dict(data)
    saved["map"] = dict(mp, classes={k: _encode(v) for k, v in mp["classes"].items()},
                        classes_encoding="rows over theta, run-length 'value*count' tokens over A")
    js = _common.save_json(saved, out_dir, "exact.json")
    return [png, js]
