"""The bouncing-ball band (43) against the numerical Jacobian of the bouncing ball.

Holmes' ball (:func:`wedgejax.models.ball_step`, small-amplitude model) on a table moving as
``A sin(omega t)``: a period-one orbit with ``n`` drive periods per bounce has ``v* = n pi g / omega``
(flight ``2 v*/g = 2 pi n / omega``) and ``v* (1 - e) = (1 + e) A omega cos(phi*)``, i.e.

    cos(phi*) = n pi (1 - e) / ((1 + e) Gamma),   Gamma = A omega^2 / g.

Its one-impact Jacobian on ``(v, phase)`` has determinant ``e`` and trace
``1 + e - 2 (1 + e) Gamma sin(phi*)``: the orbit exists from ``cos(phi*) = 1`` (a multiplier 1) and is
stable until the trace reaches ``-(1 + e)`` (a flip, multiplier -1), ``Gamma sin(phi*) = 1``:

    n pi (1 - e)/(1 + e) < Gamma < sqrt(n^2 pi^2 ((1 - e)/(1 + e))^2 + 1),

which is (43) with the paper's ``sqrt(2) A`` in place of ``A``: in the square cartoon (Fig. 5) each
edge is a bouncing ball whose scaled table amplitude (``s_dot = s~_dot / sin 45 deg``, eq. (1)) is
``sqrt(2) A``. The figure compares this band with the class computed from the ball's Jacobian by
``jax.jacfwd`` (:func:`wedgejax.multipliers.orbit_stability`), and with the square cartoon's own
(n, 1) period-two orbit (model ``square``), for which the band is exact.
"""

from __future__ import annotations

import functools
import math
import pathlib

import numpy as np

from . import _common

TITLE = "Band (43): the bouncing ball's stability band against its numerical Jacobian"

ORDERS = (1, 2, 3)  # n: drive periods per bounce
COLOURS = ("#1f77b4", "#2ca02c", "#d62728")
E_SLICE = 0.5
GAMMA_MAX = 12.0
SLICE_RANGE = (0.8, 3.6)  # Gamma range of the e = 0.5 slice: the three bands of n = 1, 2, 3


def band(n: int, e):
    """Return the band (43) in ``Gamma = (scaled amplitude) omega^2 / g``: ``(low, high)``."""
    c = n * math.pi * (1.0 - np.asarray(e, float)) / (1.0 + np.asarray(e, float))
    return c, np.sqrt(c**2 + 1.0)


def ball_orbit(n: int, e, gamma, omega=_common.TWO_PI, g=_common.G):
    """Return the bouncing ball's period-one orbit (n drive periods per bounce) as an :class:`~wedgejax.orbits.Orbit`.

    ``gamma = A omega^2 / g``; the phase is the principal arccos branch (the table decelerating at the
    impact), the branch that can be stable. Where ``cos(phi*) > 1`` the amplitude is below the minimum.
    """
    import jax.numpy as jnp

    from wedgejax.models import BallState
    from wedgejax.orbits import Orbit
    from wedgejax.params import BouncingBall, as_array
    from wedgejax.reasons import Reason, first_reason

    e, gamma, omega, g = map(as_array, (e, gamma, omega, g))
    v = n * jnp.pi * g / omega
    c = n * jnp.pi * (1.0 - e) / ((1.0 + e) * gamma)
    ok = jnp.abs(c) <= 1.0
    phase = jnp.arccos(jnp.clip(c, -1.0, 1.0))
    reason = first_reason((~ok, Reason.BELOW_MINIMUM_AMPLITUDE))
    nan = jnp.nan
    state = BallState(jnp.where(ok, v, nan), jnp.where(ok, phase, nan))
    times = jnp.where(ok, 2.0 * v / g, nan)[..., None]
    return Orbit(state, times, BouncingBall(e, gamma * g / omega**2, omega, g), reason)


@functools.cache
def _ball_kernel():
    import jax

    from wedgejax.multipliers import orbit_stability

    def point(n, e, gamma):
        # n is traced: it only scales the steady state, so all orders share one compilation.
        mult = orbit_stability(ball_orbit(n, e, gamma))
        return mult.stability, mult.spectral_radius

    return jax.jit(jax.vmap(point))


def ball_points(n, e, gamma):
    """Return ``(stability, spectral_radius)`` of the ball's orbit at the points ``(n[i], e[i], gamma[i])``."""
    n, e, gamma = np.broadcast_arrays(np.asarray(n, float), np.asarray(e, float), np.asarray(gamma, float))
    s, r = _ball_kernel()(n.ravel(), e.ravel(), gamma.ravel())
    return np.asarray(s).reshape(n.shape), np.asarray(r).reshape(n.shape)


def cartoon_points(n: int, e, gamma):
    """Return ``(stability, spectral_radius)`` of the square cartoon's (n, 1) orbit, ``sqrt(2) A omega^2/g = gamma``."""
    amplitude = np.asarray(gamma, float) * _common.G / (_common.TWO_PI**2 * math.sqrt(2.0))
    atlas = _common.square_points("linear", n, 1, e, amplitude)
    return atlas.stability, atlas.spectral_radius


def crossings(x: np.ndarray, radius: np.ndarray):
    """Return ``(first_existing_x, [x where radius - 1 changes sign])`` of a sampled curve (linear interpolation)."""
    finite = np.isfinite(radius)
    first = float(x[finite][0]) if finite.any() else None
    h = radius - 1.0
    both = finite[:-1] & finite[1:] & (np.sign(h[:-1]) != np.sign(h[1:]))
    idx = np.flatnonzero(both)
    return first, [float(x[i] - h[i] * (x[i + 1] - x[i]) / (h[i + 1] - h[i])) for i in idx]


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw the band (43) against the Jacobians and save the comparison (JSON) beside it."""
    _common.ensure_x64()
    plt = _common.pyplot()
    from wedgejax.multipliers import LABELS, Stability

    n_e, n_g, n_curve = (41, 90, 600) if quick else (201, 480, 2500)
    e = np.linspace(0.0, 0.98, n_e)
    gamma = np.linspace(GAMMA_MAX / n_g, GAMMA_MAX, n_g)
    curve = np.linspace(*SLICE_RANGE, n_curve)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12.0, 4.8))
    e_fine = np.linspace(0.0, 1.0, 401)
    data = {"figure": "band (43)", "classes": {str(int(s)): LABELS[int(s)] for s in Stability},
            "gamma": "Gamma = (scaled amplitude) omega^2 / g: A omega^2/g for the ball, sqrt(2) A omega^2/g for "
                     "the square cartoon, A R* omega^2/g for the rotational square wedge (Fig. 8)",
            "e": e, "gamma_grid": gamma, "orders": []}
    ee, gg = np.meshgrid(e, gamma, indexing="ij")
    # One compiled call per model and order: the (e, Gamma) grid and the e = E_SLICE curve together.
    flat_e = np.concatenate([ee.ravel(), np.full(curve.size, E_SLICE)])
    flat_g = np.concatenate([gg.ravel(), curve])
    ball_codes, ball_radius = ball_points(np.repeat(np.asarray(ORDERS, float)[:, None], flat_e.size, axis=1),
                                          flat_e[None], flat_g[None])
    for i, (n, colour) in enumerate(zip(ORDERS, COLOURS)):
        codes = ball_codes[i, : ee.size].reshape(ee.shape)
        radius = ball_radius[i, ee.size:]
        c_all, _ = cartoon_points(n, flat_e, flat_g)
        c_codes, c_codes_slice = c_all[: ee.size].reshape(ee.shape), c_all[ee.size:]
        stable = codes == Stability.STABLE
        ax.contourf(e, gamma, stable.T.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.3)
        low, high = band(n, e_fine)
        ax.plot(e_fine, low, "--", color="k", lw=1.0)
        ax.plot(e_fine, high, "--", color="k", lw=1.0)
        c_stable = c_codes == Stability.STABLE
        for line in _common.contour_lines(e, gamma, c_stable):
            ax.plot(line[:, 0], line[:, 1], "-", color=colour, lw=1.0)

        # The cartoon's multipliers are those of its two (identical) balls, so they come in equal
        # pairs; its class (Schur-Cohn) is exact there, but the root finder's modulus of a double root
        # is not reliable, so the cartoon is compared by class: its stable Gamma interval.
        c_stable_slice = c_codes_slice == Stability.STABLE
        bx.plot(curve, radius, color=colour, lw=1.5, label=f"ball, $n$ = {n}")
        lo_edge, hi_edge = band(n, E_SLICE)
        for x in (lo_edge, hi_edge):
            bx.axvline(float(x), color=colour, ls=":", lw=1.0)
        interval = _common.true_range(curve, c_stable_slice)
        if interval:
            y = 0.06 * n
            bx.plot(interval, [y, y], "-", color=colour, lw=4, alpha=0.6, solid_capstyle="butt",
                    label=f"square cartoon ({n}, 1): stable")
        first, cross = crossings(curve, radius)
        data["orders"].append({
            "n": n,
            "ball_stability_rle": _common.encode_rows(codes),
            "cartoon_stability_rle": _common.encode_rows(c_codes),
            "stability_rle_layout": "one row per e, value*count runs along gamma",
            "band43": {"e": e_fine, "low": low, "high": high},
            "slice": {"e": E_SLICE, "gamma": curve, "ball_spectral_radius": radius,
                      "band_low": float(lo_edge), "band_high": float(hi_edge),
                      "ball_first_existing_gamma": first, "ball_radius_crosses_1_at": cross,
                      "cartoon_stable": c_stable_slice, "cartoon_stable_gamma_range": interval},
        })
    ax.set_xlim(0, 1)
    ax.set_ylim(0, GAMMA_MAX)
    ax.set_xlabel("coefficient of restitution $e$ [-]")
    ax.set_ylabel("nondimensional amplitude $\\Gamma = A\\omega^2/g$ [-]\n($\\sqrt{2}\\,A\\omega^2/g$ in (43))")
    ax.set_title("stable sets: ball Jacobian (shaded), square cartoon (lines), band (43) (dashed)", fontsize=9)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.3, label=f"$n$ = {n}: ball, exact Jacobian")
               for n, c in zip(ORDERS, COLOURS)]
    handles += [plt.Line2D([], [], color="0.3", lw=1.0, label="square cartoon ($n$, 1), exact Jacobian"),
                plt.Line2D([], [], color="k", ls="--", lw=1.0, label="band (43)")]
    ax.legend(handles=handles, loc="upper right", fontsize=7.5)
    bx.axhline(1.0, color="0.5", lw=0.8)
    bx.set_xlim(*SLICE_RANGE)
    bx.set_ylim(0, 1.6)
    bx.set_xlabel(r"nondimensional amplitude $\Gamma = A\omega^2/g$ [-]")
    bx.set_ylabel(r"spectral radius $\max|\lambda|$ of the one-period Jacobian [-]")
    bx.set_title(f"$e$ = {E_SLICE:g}: ball's spectral radius, "
                 "cartoon's stable interval (bars), band (43) edges (dotted)",
                 fontsize=8.5)
    bx.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3)
    fig.suptitle("Band (43) — bouncing-ball stability from its closed form and from the Jacobian", fontsize=10.5)
    fig.tight_layout()
    return [_common.save_figure(fig, out_dir, "band43", fmt), _common.save_json(data, out_dir, "band43.json", 9)]
