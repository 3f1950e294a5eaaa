"""Coexisting orbits: how many stable (2, 1) orbits of the rotational wedge exist at each (theta, A).

Fig. 11 shows one orbit, the paper's branch continued to its fold. The family has more: every root
``rho`` of ``A(rho) = A`` next to the pole ``rho = 1`` is an orbit (:mod:`wedgejax.amplitude_curve`),
and on the square wedge ``rho = 1`` with either sign of its phase. :func:`wedgejax.sweep.sweep` with
``coexistence=True`` counts them all at each point (:func:`wedgejax.coexistence.count_stable`) and
how many are stable (exact Jacobian, Schur-Cohn). The colours say where 0, 1, or 2 and more stable
orbits exist; thin lines are where the number of orbits changes (folds of ``A(rho)``, where two are
born). The black outline is Fig. 11's stable set of the default orbit.
"""

from __future__ import annotations

import pathlib

import numpy as np

from . import _common

TITLE = "Coexistence: how many stable (2,1) orbits of the rotational wedge exist, e = 0.5 and 0.7, in (theta, A)"

MODEL, N, M = "rotational", 2, 1
RESTITUTIONS = (0.5, 0.7)
THETA_RANGE = (40.0, 46.5)  # deg, Fig. 11's window
AMPLITUDE_RANGE = (3.5, 9.0)  # deg
# Categories drawn: 0 no orbit, 1 orbits but none stable, 2 one stable, 3 two or more stable.
COLOURS = ("#ffffff", "#d9d9d9", "#4292c6", "#e6550d")
NAMES = ("no orbit of the family", "orbits exist, none stable", "one stable orbit",
         "two or more stable orbits coexist")


def categories(orbits: np.ndarray, stable: np.ndarray) -> np.ndarray:
    """Return the drawn category of each point from the counts: 0 none, 1 none stable, 2 one stable, 3 two or more."""
    return np.where(stable >= 2, 3, np.where(stable == 1, 2, np.where(orbits > 0, 1, 0)))


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw the coexistence map and save the counts (JSON)."""
    _common.ensure_x64()
    plt = _common.pyplot()
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from wedgejax.multipliers import Stability
    from wedgejax.sweep import sweep

    if quick:
        theta_deg, amp_deg = np.linspace(*THETA_RANGE, 27), np.linspace(*AMPLITUDE_RANGE, 23)
    else:
        theta_deg, amp_deg = np.linspace(*THETA_RANGE, 131), np.linspace(*AMPLITUDE_RANGE, 111)
    atlas = sweep(MODEL, N, M, np.deg2rad(theta_deg), np.asarray(RESTITUTIONS), np.deg2rad(amp_deg),
                  state=False, progress=False, coexistence=True, radius=False)  # the classes and counts only
    cmap = ListedColormap(COLOURS)
    norm = BoundaryNorm(np.arange(-0.5, 4.5), cmap.N)
    fig, axes = plt.subplots(1, len(RESTITUTIONS), figsize=(5.2 * len(RESTITUTIONS), 4.6), sharey=True)
    data = {"figure": "coexistence", "model": MODEL, "n": N, "m": M,
            "method": "wedgejax.sweep.sweep(..., coexistence=True): every root of A(rho) with "
                      "2m - 2 < (2m - 1) rho < 2m, and rho = 1 with both phase signs on the square wedge; each a "
                      "verified fixed point of the two-impact map, classified by its exact Jacobian",
            "units": {"theta": "deg", "amplitude": "deg"}, "theta_deg": theta_deg, "amplitude_deg": amp_deg,
            "categories": dict(enumerate(NAMES)), "panels": []}
    for j, (ax, e) in enumerate(zip(np.atleast_1d(axes), RESTITUTIONS)):
        orbits = np.asarray(atlas.orbits[:, j, :], int)
        stable = np.asarray(atlas.stable_orbits[:, j, :], int)
        cat = categories(orbits, stable)
        ax.pcolormesh(theta_deg, amp_deg, cat.T, cmap=cmap, norm=norm, shading="nearest", rasterized=True)
        for level in sorted(set(np.unique(orbits)) - {0}):  # where the number of orbits changes
            for line in _common.contour_lines(theta_deg, amp_deg, orbits >= level):
                ax.plot(line[:, 0], line[:, 1], color="0.35", lw=0.7)
        default = atlas.stability[:, j, :] == Stability.STABLE
        for line in _common.contour_lines(theta_deg, amp_deg, default):
            ax.plot(line[:, 0], line[:, 1], color="k", lw=1.2)
        ax.axvline(45.0, color="k", ls=":", lw=0.8)
        ax.set_xlim(*THETA_RANGE)
        ax.set_ylim(*AMPLITUDE_RANGE)
        ax.set_xlabel(r"impact angle $\theta$ [deg]")
        counts = {name: int(np.sum(cat == c)) for c, name in enumerate(NAMES)}
        ax.set_title(rf"$e = {e:g}$: at most {int(orbits.max())} (2, 1) orbits at a point, at most "
                     f"{int(stable.max())} stable", fontsize=9.5)
        data["panels"].append({
            "e": e,
            "orbits_rle": _common.encode_rows(orbits),
            "stable_orbits_rle": _common.encode_rows(stable),
            "rle_layout": "one row per theta, value*count runs along A",
            "points": counts,
            "most_orbits": int(orbits.max()),
            "most_stable_orbits": int(stable.max()),
            "default_orbit_stable_points": int(default.sum()),
            "default_stable_but_no_stable_orbit_counted": int(np.sum(default & (stable == 0))),
            "stable_orbit_counted_but_default_not_stable": int(np.sum(~default & (stable > 0))),
            "existence_edge_deg": [float(amp_deg[col[0]]) if col.size else None
                                   for col in (np.flatnonzero(row > 0) for row in orbits)],
        })
    np.atleast_1d(axes)[0].set_ylabel(r"vibration amplitude $A$ [deg]")
    handles = [plt.Rectangle((0, 0), 1, 1, facecolor=c, edgecolor="0.5", lw=0.5, label=name)
               for c, name in zip(COLOURS, NAMES)]
    handles.append(plt.Line2D([], [], color="0.35", lw=0.7, label="the number of orbits changes (a fold)"))
    handles.append(plt.Line2D([], [], color="k", lw=1.2, label="Fig. 11: the default orbit is stable inside"))
    handles.append(plt.Line2D([], [], color="k", ls=":", lw=0.8, label=r"$\theta$ = 45 deg, the square wedge"))
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=7.5, bbox_to_anchor=(0.5, -0.02))
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return [_common.save_figure(fig, out_dir, "coexistence", fmt), _common.save_json(data, out_dir, "coexistence.json")]
