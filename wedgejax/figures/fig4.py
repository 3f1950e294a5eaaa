"""Fig. 4: stability of the elastic period-two orbit in the (theta, tau_1) plane.

For each wedge angle ``theta`` and normal-velocity ratio ``tau_1 = |V_n^r*| / |V_n^l*|`` the orbit is
the closed form (20)-(30) (:func:`wedgejax.orbits.period_two_tau`) of the actuated elastic wedge
(edges held at the steady velocities (24), Proposition 2); its class comes from the exact Jacobian of
the two-impact map (:func:`wedgejax.multipliers.orbit_stability`), which replaces the printed
matrix (36). The map conserves energy, so the classes are marginal (all multipliers on the unit
circle), unstable, or no orbit (flight times (30) or the position (28) not positive). The line
``theta = atan(sqrt(sqrt(5) - 2))`` (about 25.9 deg) is where the paper finds every period-two orbit
unstable.
"""

from __future__ import annotations

import functools
import math
import pathlib

import numpy as np

from . import _common

TITLE = "Fig. 4: stability regions of the elastic period-two orbit in the (theta, tau_1) plane"

THETA_CRITICAL_DEG = math.degrees(math.atan(math.sqrt(math.sqrt(5.0) - 2.0)))
TAU_RANGE = (0.1, 10.0)  # log scale: tau_2 = 1 / tau_1 maps the plot onto itself


@functools.cache
def _kernel():
    import jax

    from wedgejax.multipliers import orbit_stability
    from wedgejax.orbits import period_two_tau

    def point(theta, tau):
        return orbit_stability(period_two_tau(theta, tau, 1.0, _common.G, 1.0)).stability

    return jax.jit(jax.vmap(jax.vmap(point, (None, 0)), (0, None)))


def classes(theta_deg: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Return the :class:`~wedgejax.multipliers.Stability` code over ``theta_deg x tau``."""
    return np.asarray(_kernel()(np.deg2rad(np.asarray(theta_deg, float)), np.asarray(tau, float)))


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw Fig. 4 and save the class grid (run-length encoded JSON) beside it."""
    _common.ensure_x64()
    plt = _common.pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from wedgejax.multipliers import LABELS, Stability

    n_theta, n_tau = (90, 80) if quick else (500, 400)
    # Cell centres that avoid theta = 45 deg exactly (the square wedge is singular in (27)-(30)).
    theta_deg = np.linspace(0.0, 90.0, n_theta + 1)[:-1] + 90.0 / n_theta / 2
    tau = np.geomspace(*TAU_RANGE, n_tau)
    codes = classes(theta_deg, tau)

    on_line = classes(np.array([THETA_CRITICAL_DEG]), tau)[0]
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    # Paper's shading: marginal black, unstable grey, no orbit white.
    colours = {Stability.MARGINAL: "black", Stability.UNSTABLE: "0.65", Stability.NONE: "white",
               Stability.STABLE: "tab:green"}
    cmap = ListedColormap([colours[Stability(i)] for i in range(4)])
    ax.pcolormesh(theta_deg, tau, codes.T, cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest", rasterized=True)
    ax.axvline(THETA_CRITICAL_DEG, color="tab:red", ls="--", lw=1.2)
    ax.axvline(45.0, color="tab:blue", ls=":", lw=1.0)
    ax.set_yscale("log")
    ax.set_xlabel(r"impact angle $\theta$ [deg]")
    ax.set_ylabel(r"normal-velocity ratio $\tau_1 = |V_n^{r*}|\,/\,|V_n^{l*}|$ [-]")
    ax.set_title("Fig. 4 — elastic period-two orbit: marginal (black), unstable (grey), no orbit (white)", fontsize=9)
    handles = [Patch(color="black", label="marginally stable"), Patch(facecolor="0.65", label="unstable"),
               Patch(facecolor="white", edgecolor="0.5", label="no orbit"),
               plt.Line2D([], [], color="tab:red", ls="--",
                          label=rf"$\theta = \arctan\sqrt{{\sqrt{{5}} - 2}}$ = {THETA_CRITICAL_DEG:.2f}°"),
               plt.Line2D([], [], color="tab:blue", ls=":", label=r"$\theta$ = 45°")]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=7)
    ax.set_xlim(0, 90)
    fig.tight_layout()

    marginal = codes == Stability.MARGINAL
    data = {
        "figure": "Fig. 4",
        "orbit": "period-two orbit (20)-(30) of the actuated elastic wedge, e = 1, |V_n^l| = 1 m/s",
        "classes": {str(int(s)): LABELS[int(s)] for s in Stability},
        "theta_deg": theta_deg,
        "tau_1": tau,
        "stability_rle": _common.encode_rows(codes),
        "stability_rle_layout": "one row per theta, value*count runs along tau_1",
        "marginal_theta_range_deg": _common.true_range(theta_deg, marginal.any(axis=1)),
        "theta_critical_deg": THETA_CRITICAL_DEG,
        "classes_on_theta_critical": {LABELS[int(s)]: int(np.sum(on_line == s)) for s in Stability},
    }
    return [_common.save_figure(fig, out_dir, "fig4", fmt), _common.save_json(data, out_dir, "fig4.json", 8)]
