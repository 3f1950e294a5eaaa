"""Fig. 11: the (2, 1) period-two orbit of the non-square rotational wedge, e = 0.5 and 0.7, in (theta, A).

The paper found these points by simulating small perturbations, "the Jacobian matrix ... being
hard to calculate". Here the orbit is the steady state (46)-(51) with ``rho`` solved from the phase
relation (52) with the drive phases (53) on the paper's branch, continued through ``phi_r = 0``
down to the fold of ``A(rho)`` (:mod:`wedgejax.amplitude_curve`, the default of
:func:`wedgejax.orbits.rotational_orbit`), and its class comes from the exact Jacobian of the
two-impact map by ``jax.jacfwd``: the filled regions. Dotted: the edge of the principal arccos of
(53) (a phase through 0), where the old solve stopped; thin solid: the fold ``A_fold(theta)``, the
existence edge. The
perturbation check repeats the paper's method on a coarser grid with :mod:`wedgejax.simulate`:
perturb the orbit by 1e-7, iterate the map 60 periods; points where the perturbation has shrunk
are marked, as in the paper, and the right panel compares the fitted decay ratio per period
(:func:`wedgejax.simulate.perturbation_decay`) with the spectral radius of the Jacobian. The
experiment's point (theta ~ 43 deg, A = 7.45 deg) is the white square.
"""

from __future__ import annotations

import functools
import pathlib

import numpy as np

from . import _common

TITLE = "Fig. 11: (2,1) period-two orbit of the rotational wedge, e = 0.5 and 0.7, in (theta, A)"

N, M = 2, 1
RESTITUTIONS = (0.5, 0.7)
COLOURS = {0.5: ("#252525", "#636363"), 0.7: ("#bdbdbd", "#969696")}  # (fill, points), as the paper
THETA_RANGE = (40.0, 46.5)  # deg
AMPLITUDE_RANGE = (3.5, 9.0)  # deg
EXPERIMENT = (43.0, 7.45)  # (theta, A) [deg] of the lab run, Section VI
PERTURBATION = 1e-7
PERIODS = 60


@functools.cache
def _phase_kernel():
    import jax

    from wedgejax.amplitude_curve import paper_branch_fold
    from wedgejax.orbits import rotational_orbit

    def point(theta, e, amplitude):
        orbit = rotational_orbit(N, M, theta, e, amplitude)
        fold = paper_branch_fold("rotational", N, M, theta, e)[1]
        return orbit.params.phi_right, orbit.params.phi_left, fold

    return jax.jit(jax.vmap(point))


@functools.cache
def _check_kernel(periods: int):
    import jax
    import jax.numpy as jnp

    from wedgejax.family import analyse
    from wedgejax.simulate import decay_distances, perturbation_decay

    def point(theta, e, amplitude, size):
        a = analyse("rotational", N, M, theta, e, amplitude)
        rate = perturbation_decay(a.orbit, size, periods)
        final = jnp.sqrt(jnp.mean(decay_distances(a.orbit, size, periods)[-1] ** 2))
        rho = a.flight_times[0] * a.orbit.params.omega / jnp.pi  # (44) with 2m - 1 = 1
        return rate, final < size, a.exists, a.spectral_radius, a.stability, rho

    return jax.jit(jax.vmap(point, (0, None, 0, None)))


def perturbation_check(theta_deg, e: float, amplitude_deg, periods: int = PERIODS, size: float = PERTURBATION):
    """Return the perturbation check and the Jacobian's verdict at the points ``(theta_deg[i], amplitude_deg[i])``.

    Returns ``(rate, decreased, exists, spectral_radius, stability, rho)``: ``rate`` is the fitted
    decay ratio per period of perturbations of size ``size`` (:func:`wedgejax.simulate.perturbation_decay`,
    NaN where the distance leaves the linear range too fast to fit); ``decreased`` says whether the
    perturbation is smaller after ``periods`` periods than at the start (the paper's criterion);
    the rest come from the exact Jacobian at the same points, in the same compiled call.
    """
    out = _check_kernel(periods)(np.deg2rad(np.asarray(theta_deg, float)), float(e),
                                 np.deg2rad(np.asarray(amplitude_deg, float)), float(size))
    return tuple(np.asarray(v) for v in out)


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw Fig. 11 with the perturbation check and save masks, points and the comparison (JSON)."""
    _common.ensure_x64()
    plt = _common.pyplot()
    from wedgejax.multipliers import LABELS, Stability

    if quick:
        theta_deg, amp_deg = np.linspace(*THETA_RANGE, 27), np.linspace(*AMPLITUDE_RANGE, 23)
        p_theta, p_amp = np.linspace(*THETA_RANGE, 14), np.linspace(*AMPLITUDE_RANGE, 12)
    else:
        theta_deg, amp_deg = np.linspace(*THETA_RANGE, 261), np.linspace(*AMPLITUDE_RANGE, 221)
        p_theta, p_amp = np.linspace(*THETA_RANGE, 27), np.linspace(*AMPLITUDE_RANGE, 23)
    atlas = _common.sweep("rotational", N, M, np.deg2rad(theta_deg), np.asarray(RESTITUTIONS),
                          np.deg2rad(amp_deg), radius=False)  # the classes only: no quartic roots
    tt, aa = np.meshgrid(p_theta, p_amp, indexing="ij")
    # The experiment's point rides along as the last point (one compiled shape for everything).
    flat_theta = np.append(tt.ravel(), EXPERIMENT[0])
    flat_amp = np.append(aa.ravel(), EXPERIMENT[1])

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12.0, 5.0), gridspec_kw={"width_ratios": [1.35, 1]})
    data = {"figure": "Fig. 11", "n": N, "m": M,
            "model": ("rotational (small-amplitude, Section V), rho from (52) on the paper's branch "
                      "continued to the fold"),
            "classes": {str(int(s)): LABELS[int(s)] for s in Stability},
            "units": {"theta": "deg", "amplitude": "deg"}, "theta_deg": theta_deg, "amplitude_deg": amp_deg,
            "perturbation": {"size": PERTURBATION, "periods": PERIODS, "theta_deg": p_theta, "amplitude_deg": p_amp},
            "panels": []}
    handles = []
    lo, hi = np.inf, 0.0
    traced_planes = [None] * len(RESTITUTIONS)
    if not quick:  # continuation costs seconds per plane: full resolution only; the planes traced together
        traced_planes = _common.traced_stable_boundaries_planes(
            "rotational", N, M, "theta", tuple(np.deg2rad(THETA_RANGE)), "amplitude",
            tuple(np.deg2rad(AMPLITUDE_RANGE)), [{"e": e} for e in RESTITUTIONS], None)
    for j, e in enumerate(RESTITUTIONS):
        fill, dots = COLOURS[e]
        stable = atlas.stability[:, j, :] == Stability.STABLE
        if stable.any():
            ax.contourf(theta_deg, amp_deg, stable.T.astype(float), levels=[0.5, 1.5], colors=[fill], alpha=0.55)
        lines = _common.contour_lines(theta_deg, amp_deg, stable)
        for line in lines:
            ax.plot(line[:, 0], line[:, 1], color=fill if e == 0.5 else "0.45", lw=1.3)
        # phi_r = 0: where the principal arccos of (53) ends (the old solve's edge); the fold below it.
        tg, ag = np.meshgrid(np.deg2rad(theta_deg), np.deg2rad(amp_deg), indexing="ij")
        phi_r, phi_l, fold = _common.chunked(_phase_kernel(), (tg, np.full(tg.shape, e), ag))
        principal = np.isfinite(phi_r) & (phi_r >= 0.0) & (phi_l >= 0.0)  # both edges decelerating
        old_lines = _common.contour_lines(theta_deg, amp_deg, principal)
        for line in old_lines:
            ax.plot(line[:, 0], line[:, 1], ":", color="tab:blue" if e == 0.5 else "tab:cyan", lw=1.1)
        fold_deg = np.rad2deg(fold[:, 0])
        ax.plot(theta_deg, fold_deg, "-", color="tab:blue" if e == 0.5 else "tab:cyan", lw=0.7)
        below_old = stable & ~principal
        traced = traced_planes[j]
        for curve in traced or []:
            pts = _common.degrees(curve["points"])
            ax.plot(pts[:, 0], pts[:, 1], "--", color="tab:red", lw=1.0, dashes=(3, 2))
        decay, decreased, exists, radius, classes, rho = perturbation_check(flat_theta, e, flat_amp)
        point = {"decay": decay[-1], "decreased": decreased[-1], "radius": radius[-1], "class": classes[-1],
                 "rho": rho[-1]}
        decay, decreased, exists, radius = (v[:-1].reshape(tt.shape) for v in (decay, decreased, exists, radius))
        p_exists = exists & np.isfinite(radius)
        decays = p_exists & decreased
        fitted = p_exists & np.isfinite(decay)
        ax.plot(tt[decays], aa[decays], "o", ms=3.2, color=dots, mec="k" if e == 0.7 else dots, mew=0.4)
        handles.append(plt.Rectangle((0, 0), 1, 1, color=fill, alpha=0.55,
                                     label=f"e = {e:g}: stable, exact Jacobian"))
        handles.append(plt.Line2D([], [], marker="o", ls="", color=dots, mec="k" if e == 0.7 else dots, ms=4,
                                  label=f"e = {e:g}: a 1e-7 perturbation shrinks over {PERIODS} periods"))
        r, d = radius[fitted], decay[fitted]
        bx.loglog(r, d, "o", ms=2.5, color=dots, mec="k" if e == 0.7 else dots, mew=0.3, label=f"e = {e:g}")
        if r.size:
            lo, hi = min(lo, r.min(), d.min()), max(hi, r.max(), d.max())
        verdict = decays[p_exists] == (radius[p_exists] < 1.0)
        rel = np.abs(d / r - 1.0)
        data["panels"].append({
            "e": e,
            "stability_rle": _common.encode_rows(atlas.stability[:, j, :]),
            "stability_rle_layout": "one row per theta, value*count runs along A",
            "stable_contours": lines,
            "traced_boundaries": None if traced is None else [
                {"type": c["type"], "points_deg": _common.degrees(c["points"])} for c in traced],
            "stable_theta_range_deg": _common.true_range(theta_deg, stable.any(axis=1)),
            "stable_amplitude_range_deg": _common.true_range(amp_deg, stable.any(axis=0)),
            "existence_edge_fold_deg": fold_deg,
            "principal_branch_contours": old_lines,
            "stable_points_with_negative_phi_r": int(below_old.sum()),
            "stable_points": int(stable.sum()),
            "perturbation_points": {"theta_deg": tt[p_exists], "amplitude_deg": aa[p_exists],
                                    "decreased": decreased[p_exists], "decay_ratio": decay[p_exists],
                                    "spectral_radius": radius[p_exists]},
            "agreement": {"points": int(p_exists.sum()), "same_verdict": int(verdict.sum()),
                          "fitted_points": int(r.size),
                          "median_relative_difference": float(np.median(rel)) if r.size else None,
                          "max_relative_difference": float(rel.max()) if r.size else None},
            "experiment": {"theta_deg": EXPERIMENT[0], "amplitude_deg": EXPERIMENT[1],
                           "stability": LABELS[int(point["class"])], "spectral_radius": point["radius"],
                           "decay_ratio": point["decay"], "perturbation_decreased": point["decreased"],
                           "rho": point["rho"]},
        })
    ax.plot(*EXPERIMENT, "s", ms=8, mfc="white", mec="k", mew=1.3)
    handles.append(plt.Line2D([], [], marker="s", ls="", mfc="white", mec="k", ms=7,
                              label=f"experiment: theta ~ {EXPERIMENT[0]:g} deg, A = {EXPERIMENT[1]:g} deg"))
    handles.append(plt.Line2D([], [], color="tab:blue", ls=":",
                              label="a phase = 0: end of the principal arccos (53), the old limit"))
    handles.append(plt.Line2D([], [], color="tab:blue", lw=0.7, label="fold of A(rho): existence edge"))
    if not quick:
        handles.append(plt.Line2D([], [], color="tab:red", ls="--", dashes=(3, 2),
                                  label="traced boundary (continuation)"))
    ax.axvline(45.0, color="k", ls=":", lw=1.0)
    handles.append(plt.Line2D([], [], color="k", ls=":", label="theta = 45 deg (the slice of Fig. 8(b))"))
    ax.set_xlim(*THETA_RANGE)
    ax.set_ylim(*AMPLITUDE_RANGE)
    ax.set_xlabel(r"impact angle $\theta$ [deg]")
    ax.set_ylabel(r"vibration amplitude $A$ [deg]")
    ax.set_title("Fig. 11 — (n, m) = (2, 1) period-two orbit, rotational wedge", fontsize=9.5)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=2, fontsize=7.5)
    if np.isfinite(lo):
        span = np.array([lo / 1.2, hi * 1.2])
        bx.plot(span, span, "-", color="tab:red", lw=0.9, label="decay ratio = spectral radius")
    bx.axhline(1.0, color="0.6", lw=0.8, ls="--")
    bx.axvline(1.0, color="0.6", lw=0.8, ls="--")
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    for axis in (bx.xaxis, bx.yaxis):
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(NullFormatter())
    bx.set_xlabel("spectral radius of the exact Jacobian [-]")
    bx.set_ylabel(f"measured decay ratio per period ({PERIODS} periods) [-]")
    bx.set_title("perturbation check: simulation against the Jacobian", fontsize=9.5)
    bx.legend(fontsize=7.5, loc="upper left")
    fig.tight_layout()
    return [_common.save_figure(fig, out_dir, "fig11", fmt), _common.save_json(data, out_dir, "fig11.json", 7)]
