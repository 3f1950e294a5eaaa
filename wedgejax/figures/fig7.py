"""Fig. 7: stability regions of the rotational wedge's period-one orbits in the (theta, A) plane.

(a) the (n, m) = (1, 1) orbit, (b) the (3, 2) orbit, for e = 0, 0.3, 0.5, 0.7, 0.9. The orbit is the
closed form (54)-(58) with the drive phase (53); its class comes from the exact Jacobian of the
one-impact map (59), (63), (64) by ``jax.jacfwd`` (the paper's printed matrix (65) is not used).
Solid curves bound the exponentially stable set of each e; dotted curves are the physical minimum
amplitude, where the arccos argument of (58) reaches 1. The light dotted line theta = 45 deg is the
slice shown in Fig. 8(a) and (d).
"""

from __future__ import annotations

import functools
import pathlib

import numpy as np

from . import _common

TITLE = "Fig. 7: stability regions of the rotational (1,1) and (3,2) period-one orbits in (theta, A)"

RESTITUTIONS = (0.0, 0.3, 0.5, 0.7, 0.9)
PANELS = (
    # key, n, m, amplitude range [deg]
    ("a", 1, 1, 70.0),
    ("b", 3, 2, 12.0),
)


def grids(quick: bool, a_max: float):
    """Return the (theta_deg, amplitude_deg) grids; both contain theta = 45 deg exactly."""
    if quick:
        return np.linspace(1.0, 89.0, 45), np.linspace(a_max / 80, a_max, 80)
    return np.linspace(0.5, 89.5, 357), np.linspace(a_max / 700, a_max, 700)


def panel(n: int, m: int, theta_deg: np.ndarray, amplitude_deg: np.ndarray, restitutions=RESTITUTIONS):
    """Return the stability codes (N_theta, N_e, N_A) of the rotational (n, m) orbit."""
    atlas = _common.sweep("rotational", n, m, np.deg2rad(theta_deg), np.asarray(restitutions, float),
                          np.deg2rad(amplitude_deg), radius=False)  # the classes only: no quartic roots
    return atlas


@functools.cache
def _hugging_kernel(n: int, m: int):
    import jax

    from wedgejax.family import analyse
    from wedgejax.orbits import rotational_minimum_amplitude

    def point(theta, e, s):
        amplitude = rotational_minimum_amplitude(m, theta, e) * (1.0 + s)
        return amplitude, analyse("rotational", n, m, theta, e, amplitude).stability

    return jax.jit(jax.vmap(jax.vmap(point, (None, None, 0)), (0, None, None)))


def hugging_scan(n: int, m: int, theta_deg: np.ndarray, e: float, count: int):
    """Return the stable amplitude width [deg] per theta, from a scan that hugs the minimum amplitude.

    Near the minimum amplitude (58) the stable set of the period-one orbits becomes a sliver a
    fraction 1e-5..1e-2 of A wide, invisible on any uniform grid. The scan samples
    ``A = A_min (1 + s)`` with ``s`` log-spaced from 1e-8 to 3, so it resolves those slivers; the
    width is the measure of the stable samples (trapezoid on neighbouring stable pairs).
    """
    s = np.geomspace(1e-8, 3.0, count)
    amp, codes = _hugging_kernel(n, m)(np.deg2rad(np.asarray(theta_deg, float)), float(e), s)
    amp, stable = _common.degrees(amp), np.asarray(codes) == 0
    both = stable[:, 1:] & stable[:, :-1]
    return np.sum(np.where(both, np.diff(amp, axis=1), 0.0), axis=1), stable.any(axis=1)


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw Fig. 7 (a) and (b) and save the region masks and curves (JSON) beside them."""
    _common.ensure_x64()
    plt = _common.pyplot()
    from wedgejax.multipliers import LABELS, Stability
    from wedgejax.orbits import rotational_minimum_amplitude

    fig, axes = plt.subplots(1, 2, figsize=(12.0, 4.8))
    steps = _common.Steps("fig7", len(PANELS) * (1 + len(RESTITUTIONS) + (not quick)))
    data = {"figure": "Fig. 7", "model": "rotational (small-amplitude, Section V)",
            "classes": {str(int(s)): LABELS[int(s)] for s in Stability},
            "units": {"theta": "deg", "amplitude": "deg"}, "panels": []}
    for (key, n, m, a_max), ax in zip(PANELS, axes):
        theta_deg, amp_deg = grids(quick, a_max)
        atlas = panel(n, m, theta_deg, amp_deg)
        steps.step(f"({key}) atlas of {theta_deg.size} x {len(RESTITUTIONS)} x {amp_deg.size} points")
        entry = {"panel": key, "n": n, "m": m, "theta_deg": theta_deg, "amplitude_deg": amp_deg, "curves": []}
        i45 = int(np.argmin(np.abs(theta_deg - 45.0)))
        traced_planes = [None] * len(RESTITUTIONS)
        if not quick:  # continuation costs seconds per plane: full resolution only
            # The five planes are traced together: one kernel call per continuation step for all.
            traced_planes = _common.traced_stable_boundaries_planes(
                "rotational", n, m, "theta", tuple(np.deg2rad([theta_deg[0], theta_deg[-1]])), "amplitude",
                tuple(np.deg2rad([amp_deg[0], amp_deg[-1]])), [{"e": e} for e in RESTITUTIONS], None)
            steps.step(f"({key}) traced boundaries of {len(RESTITUTIONS)} planes")
        for j, (e, colour) in enumerate(zip(RESTITUTIONS, _common.E_COLOURS)):
            codes = atlas.stability[:, j, :]
            stable = codes == Stability.STABLE
            lines = _common.contour_lines(theta_deg, amp_deg, stable)
            if stable.any():
                ax.contourf(theta_deg, amp_deg, stable.T.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.2)
            for line in lines:
                ax.plot(line[:, 0], line[:, 1], color=colour, lw=1.4)
            a_min = _common.degrees(rotational_minimum_amplitude(m, np.deg2rad(theta_deg), e))
            ax.plot(theta_deg, a_min, ":", color=colour, lw=1.1)
            width, hugging = hugging_scan(n, m, theta_deg, e, 400 if quick else 800)
            sliver = hugging & ~stable.any(axis=1)
            # A translucent band along (58) where the stable set is a sliver the grid cannot show.
            ax.plot(theta_deg, np.where(sliver, a_min, np.nan), "-", color=colour, lw=4, alpha=0.3,
                    solid_capstyle="butt")
            refined = hugging | stable.any(axis=1)
            traced = traced_planes[j]
            for curve in traced or []:
                pts = _common.degrees(curve["points"])
                ax.plot(pts[:, 0], pts[:, 1], "--", color=colour, lw=0.9, dashes=(3, 2))
            entry["curves"].append({
                "e": e,
                "stability_rle": _common.encode_rows(codes),
                "stable_contours": [line for line in lines],
                "stable_theta_range_deg": _common.true_range(theta_deg, stable.any(axis=1)),
                "stable_amplitude_range_deg": _common.true_range(amp_deg, stable.any(axis=0)),
                "stable_amplitude_range_at_45deg": _common.true_range(amp_deg, stable[i45]),
                "minimum_amplitude_deg": a_min,
                "refined_stable_theta_range_deg": _common.true_range(theta_deg, refined),
                "refined_stable": refined,
                "sliver_stable_width_deg": width,
                "traced_boundaries": None if traced is None else [
                    {"type": c["type"], "points_deg": _common.degrees(c["points"])} for c in traced],
            })
            steps.step(f"({key}) e = {e:g}")
        ax.axvline(45.0, color="0.7", ls=":", lw=1.0)
        ax.set_xlim(0.0, 90.0)
        ax.set_ylim(0.0, a_max)
        ax.set_xlabel(r"impact angle $\theta$ [deg]")
        ax.set_ylabel(r"vibration amplitude $A$ [deg]")
        ax.set_title(f"Fig. 7({key}) — rotational $(n, m)$ = ({n}, {m}) period-one orbit", fontsize=9.5)
        data["panels"].append(entry)
    line = plt.Line2D
    handles = [line([], [], color=c, lw=2, label=f"$e$ = {e:g}") for e, c in zip(RESTITUTIONS, _common.E_COLOURS)]
    handles += [line([], [], color="k", lw=1.4, label="stable set (grid, shaded) and its boundary"),
                line([], [], color="k", ls=":", lw=1.1, label=r"minimum amplitude $A_{\min}$ (58)"),
                line([], [], color="k", lw=4, alpha=0.3,
                     label="stable only in a strip just above the dotted line, too thin to shade"),
                line([], [], color="k", ls="--", dashes=(3, 2), lw=0.9, label="traced boundary (continuation)"),
                line([], [], color="0.7", ls=":", label=r"$\theta$ = 45° (the slice of Fig. 8(a), (d))")]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=7.5, bbox_to_anchor=(0.5, -0.06))
    fig.suptitle("Fig. 7 — stable sets (solid) and minimum amplitude (58) (dotted), exact Jacobian of (59)",
                 fontsize=10.5)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return [_common.save_figure(fig, out_dir, "fig7", fmt), _common.save_json(data, out_dir, "fig7.json", 7)]
