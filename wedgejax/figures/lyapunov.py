"""Largest Lyapunov exponent over (theta, A), beside the stability atlas of the multipliers.

For the rotational wedge at e = 0.5: the (1, 1) period-one orbit over the range of Fig. 7(a), and the
(2, 1) period-two orbit over the range of Fig. 11. At every grid point the orbit is built, its state
moved by 1e-6, and the largest exponent of the impact map measured along the simulated trajectory
by tangent propagation (:func:`wedgejax.lyapunov.lyapunov_map`). Inside the stability region the
trajectory stays on the orbit and the exponent equals ``log(spectral radius) / k`` per impact (right
panel: the two computations against each other); outside it, the exponent is that of whatever the
ball settles on -- near the boundary a quasi-periodic motion (exponent ~0), elsewhere a flight the
model cannot continue (hatched: "escaped").
"""

from __future__ import annotations

import pathlib

import numpy as np

from . import _common

TITLE = "Lyapunov exponents of the rotational wedge over (theta, A), e = 0.5, beside the stability atlas"

E = 0.5
PANELS = (  # (n, m, theta range [deg], amplitude range [deg])
    (1, 1, (10.0, 60.0), (2.0, 30.0)),
    (2, 1, (39.0, 47.0), (3.0, 10.0)),
)


def compute(quick: bool) -> dict:
    """Return the exponent maps and the stability atlas of each panel."""
    from wedgejax.lyapunov import lyapunov_map
    from wedgejax.multipliers import LABELS
    from wedgejax.reasons import Reason

    _common.ensure_x64()
    nt, na, impacts, transient = (21, 15, 600, 200) if quick else (81, 57, 2000, 500)
    data = {"e": E, "impacts": impacts, "transient": transient, "perturbation": 1e-6,
            "units": {"theta": "deg", "amplitude": "deg", "exponent": "per impact (natural log)"},
            "stability_classes": list(LABELS), "panels": []}
    steps = _common.Steps("lyapunov", len(PANELS))
    for n, m, th_range, a_range in PANELS:
        theta = np.linspace(*th_range, nt)
        amp = np.linspace(*a_range, na)
        lm = lyapunov_map("rotational", n, m, np.deg2rad(theta)[:, None], E, np.deg2rad(amp)[None, :],
                          impacts=impacts, transient=transient)
        exponent, stability = np.asarray(lm.exponent), np.asarray(lm.stability)
        radius = np.asarray(lm.spectral_radius)
        stable = stability == 0
        predicted = np.log(radius) / lm.period
        diff = np.abs(exponent - predicted)[stable]
        escaped = np.asarray(lm.orbit_exists) & (np.asarray(lm.reason) != Reason.OK)
        data["panels"].append({
            "n": n, "m": m, "period": lm.period, "theta_deg": theta, "amplitude_deg": amp,
            "exponent": exponent, "predicted_stable": np.where(stable, predicted, np.nan),
            "stability_rle": _common.encode_rows(stability),
            "escaped_points": int(escaped.sum()), "stable_points": int(stable.sum()),
            "max_abs_difference_on_stable": float(diff.max()) if diff.size else None,
            "positive_exponent_points": int(np.sum(exponent > 0.01)),
            "_escaped": escaped, "_stable": stable,
        })
        steps.step(f"({n}, {m}) on {nt} x {na} points, {impacts} impacts each")
    return data


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw the two exponent maps and the agreement panel; save the data (JSON and CSV)."""
    data = compute(quick)
    plt = _common.pyplot()
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(1, 3, figsize=(15.0, 4.6), gridspec_kw={"width_ratios": [1.2, 1.2, 1]})
    finite = np.concatenate([np.asarray(p["exponent"])[np.isfinite(p["exponent"])] for p in data["panels"]])
    lo = min(float(finite.min()), -0.01) if finite.size else -1.0
    hi = max(float(finite.max()), 0.01) if finite.size else 1.0
    # Symmetric about 0 (white), so that the colour bar is linear with evenly spaced ticks.
    limit = max(-lo, hi)
    norm = Normalize(vmin=-limit, vmax=limit)
    image = None
    csv_rows = []
    for ax, panel in zip(axes[:2], data["panels"]):
        theta, amp = np.asarray(panel["theta_deg"]), np.asarray(panel["amplitude_deg"])
        exponent = np.asarray(panel["exponent"])
        escaped, stable = panel.pop("_escaped"), panel.pop("_stable")
        ax.set_facecolor("0.85")  # NaN exponents (no orbit) leave the background visible
        image = ax.pcolormesh(theta, amp, exponent.T, cmap="RdBu_r", norm=norm, shading="nearest")
        if escaped.any():
            ax.contourf(theta, amp, escaped.T.astype(float), levels=[0.5, 1.5], colors="none", hatches=["////"])
        for line in _common.contour_lines(theta, amp, stable):
            ax.plot(line[:, 0], line[:, 1], color="k", lw=1.4)
        ax.set_xlabel(r"impact angle $\theta$ [deg]")
        ax.set_ylabel(r"vibration amplitude $A$ [deg]")
        kind = "period-one" if panel["period"] == 1 else "period-two"
        ax.set_title(f"$(n, m)$ = ({panel['n']}, {panel['m']}) {kind} orbit", fontsize=9.5)
        ax.legend(handles=[Line2D([], [], color="k", lw=1.4, label="stable (multipliers)"),
                           Patch(facecolor="0.85", edgecolor="k", hatch="////", label="trajectory escaped"),
                           Patch(facecolor="0.85", edgecolor="0.6", label="no orbit (grey)")],
                  loc="upper left", fontsize=7)
        tt, aa = np.meshgrid(theta, amp, indexing="ij")
        csv_rows.append((panel["n"], panel["m"], tt.ravel(), aa.ravel(), exponent.ravel(),
                         np.asarray(panel["predicted_stable"]).ravel()))
        predicted = np.asarray(panel["predicted_stable"])
        ok = np.isfinite(predicted) & np.isfinite(exponent)
        axes[2].plot(predicted[ok], exponent[ok], "o", ms=3,
                     label=f"$(n, m)$ = ({panel['n']}, {panel['m']}), stable points")
    fig.colorbar(image, ax=axes[:2].tolist(), label="largest Lyapunov exponent [per impact]", shrink=0.9)
    bx = axes[2]
    span = np.array([lo, 0.0])
    bx.plot(span, span, "-", color="tab:red", lw=0.9, label=r"exponent = $\ln(\max|\lambda|)\,/\,k$")
    bx.locator_params(axis="x", nbins=5)
    bx.set_xlabel(r"$\ln(\max|\lambda|)\,/\,k$ from the Jacobian, $k$ impacts per period [per impact]")
    bx.set_ylabel("Lyapunov exponent from tangent propagation [per impact]")
    bx.set_title("stable orbits: two computations of one rate", fontsize=9.5)
    bx.legend(fontsize=7.5, loc="upper left")
    fig.suptitle(f"Rotational wedge, $e$ = {E:g}: Lyapunov exponents ({data['impacts']} impacts) and stability",
                 fontsize=10)
    paths = [_common.save_figure(fig, out_dir, "lyapunov", fmt), _common.save_json(data, out_dir, "lyapunov.json", 7)]
    paths.append(_common.save_csv(
        out_dir, "lyapunov.csv", ["n", "m", "theta_deg", "amplitude_deg", "exponent_per_impact",
                                  "log_spectral_radius_over_k_if_stable"],
        [np.concatenate([np.full(r[2].size, r[0]) for r in csv_rows]),
         np.concatenate([np.full(r[2].size, r[1]) for r in csv_rows]),
         *(_text(np.concatenate([r[i] for r in csv_rows])) for i in range(2, 6))]))
    return paths


def _text(values) -> np.ndarray:
    """Format floats for the CSV here: ``_common.save_csv`` cannot take a NaN float (it calls ``int(nan)``)."""
    return np.array(["nan" if not np.isfinite(v) else f"{v:.12g}" for v in np.asarray(values, float)])


__all__ = ["TITLE", "compute", "make"]
