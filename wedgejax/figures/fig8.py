"""Fig. 8: stability regions of five orbits of the square wedge in the (e, A) plane.

(a) (1, 1), (b) (2, 1), (c) (3, 1), (d) (3, 2), (e) (4, 2). Solid: the rotational wedge (Section V)
at theta = 45 deg and rho = 1, classified from the exact Jacobian of the one- or two-impact map
(the paper's printed (66)-(67) are not used). Dotted: the bouncing-ball band (43) of the linear
cartoon (Fig. 5) with ``sqrt(2) A`` replaced by ``A R*`` as the paper does, i.e.

    n pi (1 - e)/(1 + e) < A R* omega^2 / g < sqrt(n^2 pi^2 ((1 - e)/(1 + e))^2 + 1),

with ``R* = (g/2)(pi/omega)^2 (2m - 1)(2n - 2m + 1)`` from (42). At 45 deg a rotation ``A`` moves the
impact point at ``R* A omega`` (scaled), which is why ``A R*`` takes the place of the cartoon's
scaled amplitude ``sqrt(2) A``. Both bounds are derived again in :mod:`wedgejax.figures.band43`.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from . import _common

TITLE = "Fig. 8: square-wedge (1,1), (2,1), (3,1), (3,2), (4,2) orbits in (e, A): rotational vs band (43)"

PANELS = (
    # key, n, m, amplitude range [deg]
    ("a", 1, 1, 46.0),  # the region reaches A = 42.9 deg at e = 0.18
    ("b", 2, 1, 26.0),
    ("c", 3, 1, 23.0),
    ("d", 3, 2, 13.0),
    ("e", 4, 2, 10.5),
)
COMPARE_E = (0.3, 0.5, 0.7, 0.9)  # restitutions of Fig. 7 at which the 45-degree slices are compared


def square_radius(n: int, m: int, omega: float = _common.TWO_PI, g: float = _common.G) -> float:
    """Return R* [m] of the square wedge's (n, m) orbit, eq. (42)."""
    return g / 2.0 * (math.pi / omega) ** 2 * (2 * m - 1) * (2 * n - 2 * m + 1)


def band_edges(n: int, e, scaled_amplitude_factor: float, omega: float = _common.TWO_PI, g: float = _common.G):
    """Return the band (43) as amplitudes ``(low, high)``: ``factor * A`` in place of ``sqrt(2) A``.

    ``factor = sqrt(2)`` gives the cartoon's band in metres; ``factor = R*`` the rotational one in rad.
    """
    c = n * math.pi * (1.0 - np.asarray(e, float)) / (1.0 + np.asarray(e, float))
    scale = g / (omega**2 * scaled_amplitude_factor)
    return c * scale, np.sqrt(c**2 + 1.0) * scale


def _traced_panels(n_a: int, steps) -> dict:
    """Return the traced stable boundaries of each panel (continuation: full resolution only), by key.

    The period-two boundaries are those of the rho = 1 orbit itself ("square-rotational"): the
    general rotational family solves (52) for rho at 45 deg, a larger program that can land on
    another family's orbit. Period one has rho = 1 in both (and the closed-form existence edge).
    The period-one panels go last: their programs are Fig. 7's, which ``wedgejax figures`` in
    parallel (``--jobs``) has usually compiled into the shared cache folder by then.
    """
    out = {}
    for key, n, m, a_max in sorted(PANELS, key=lambda p: p[1] == 2 * p[2] - 1):
        amp = np.linspace(a_max / n_a, a_max, n_a)
        out[key] = _common.traced_stable_boundaries(
            "rotational" if n == 2 * m - 1 else "square-rotational", n, m, "e", (0.0, 0.995), "amplitude",
            tuple(np.deg2rad([amp[0], amp[-1]])), {"theta": np.pi / 4},
            lambda ee, aa, n=n, m=m: _common.square_points("rotational", n, m, ee, aa).stability == 0)
        steps.step(f"({key}) traced boundaries")
    return out


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw Fig. 8 (a)-(e) and save the region masks and the band (JSON) beside them."""
    _common.ensure_x64()
    plt = _common.pyplot()
    from wedgejax.multipliers import LABELS, Stability

    n_e, n_a = (41, 70) if quick else (401, 520)
    e = np.linspace(0.0, 1.0, n_e)
    fig, grid_axes = plt.subplots(2, 3, figsize=(13.0, 8.0))
    axes = grid_axes.ravel()[:5]
    legend_ax = grid_axes.ravel()[5]
    legend_ax.axis("off")
    steps = _common.Steps("fig8", len(PANELS) * (1 + (not quick)))
    traced_panels = {} if quick else _traced_panels(n_a, steps)
    data = {"figure": "Fig. 8", "model": "rotational wedge at theta = 45 deg, rho = 1 (solid); band (43) (dotted)",
            "classes": {str(int(s)): LABELS[int(s)] for s in Stability},
            "units": {"e": "-", "amplitude": "deg"}, "e": e, "panels": []}
    for (key, n, m, a_max), ax in zip(PANELS, axes):
        amp = np.linspace(a_max / n_a, a_max, n_a)
        atlas = _common.square_sweep("rotational", n, m, e, np.deg2rad(amp))
        codes = atlas.stability[0]
        stable = codes == Stability.STABLE
        ax.contourf(e, amp, stable.T.astype(float), levels=[0.5, 1.5], colors=["#9ecae1"])
        lines = _common.contour_lines(e, amp, stable)
        for line in lines:
            ax.plot(line[:, 0], line[:, 1], color="#08519c", lw=1.5)
        traced = traced_panels.get(key)
        for curve in traced or []:
            pts = curve["points"]
            ax.plot(pts[:, 0], _common.degrees(pts[:, 1]), "--", color="#e6550d", lw=0.9, dashes=(3, 2))
        e_fine = np.linspace(0.0, 1.0, 401)
        r_star = square_radius(n, m)
        low, high = (_common.degrees(x) for x in band_edges(n, e_fine, r_star))
        ax.plot(e_fine, low, ":", color="k", lw=1.4)
        ax.plot(e_fine, high, ":", color="k", lw=1.4)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, a_max)
        ax.set_xlabel(r"coefficient of restitution $e$ [-]")
        ax.set_ylabel(r"vibration amplitude $A$ [deg]")
        ratio = f"{2 * m - 1}:{2 * n - 2 * m + 1}"
        g = math.gcd(2 * m - 1, 2 * n - 2 * m + 1)
        printed = f"{(2 * m - 1) // g}:{(2 * n - 2 * m + 1) // g}"  # the paper prints lowest terms
        ax.set_title(f"Fig. 8({key}) — $(n, m)$ = ({n}, {m}), ({printed})", fontsize=10)
        stable_e = _common.true_range(e, stable.any(axis=1))
        data["panels"].append({
            "panel": key, "n": n, "m": m, "ratio": ratio, "period": 1 if n == 2 * m - 1 else 2,
            "r_star_m": r_star, "amplitude_deg": amp,
            "stability_rle": _common.encode_rows(codes),
            "stability_rle_layout": "one row per e, value*count runs along A",
            "stable_contours": lines,
            "stable_e_range": stable_e,
            "stable_amplitude_range_deg_at_e": {
                f"{x:g}": _common.true_range(amp, stable[int(np.argmin(np.abs(e - x)))]) for x in COMPARE_E},
            "band43": {"e": e_fine, "low_deg": low, "high_deg": high},
            "traced_boundaries": None if traced is None else [
                {"type": c["type"], "e": c["points"][:, 0], "amplitude_deg": _common.degrees(c["points"][:, 1])}
                for c in traced],
        })
        steps.step(f"({key}) (n, m) = ({n}, {m})")
    handles = [plt.Rectangle((0, 0), 1, 1, color="#9ecae1", ec="#08519c",
                             label="rotational actuation: stable (exact Jacobian)"),
               plt.Line2D([], [], color="k", ls=":", lw=1.4, label=r"bouncing-ball band (43), $\sqrt{2}\,A \to A R^*$")]
    if not quick:
        handles.append(plt.Line2D([], [], color="#e6550d", ls="--", dashes=(3, 2), lw=0.9,
                                  label="traced boundary (continuation)"))
    legend_ax.legend(handles=handles, loc="center", fontsize=9, frameon=False,
                     title="$\\theta$ = 45°, $\\rho$ = 1; the band (43)\nis the linear cartoon's (Fig. 5)")
    fig.suptitle("Fig. 8 — square wedge: rotational actuation (solid) against the bouncing-ball band (43) (dotted)",
                 fontsize=11)
    fig.tight_layout()
    return [_common.save_figure(fig, out_dir, "fig8", fmt), _common.save_json(data, out_dir, "fig8.json", 7)]
