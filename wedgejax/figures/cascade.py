"""The period-doubling cascade of Holmes' bouncing ball, followed by continuation and flip switching.

Branches of periods 1, 2, 4, ... (:func:`wedgejax.branch.follow_flips` on
:func:`wedgejax.branch.ball_problem`, e = 0.5) in ``Gamma = A omega^2 / g``, every point of each orbit
drawn (the impact velocity), solid where stable, dashed where unstable; flips labelled, and the ratios
of successive flip intervals printed beside Feigenbaum's delta.
"""

from __future__ import annotations

import pathlib

import numpy as np

from . import _common

TITLE = "Period-doubling cascade of the bouncing ball by continuation and flip switching"
E = 0.5


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw the cascade and save its flips and ratios (JSON) beside it."""
    _common.ensure_x64()
    plt = _common.pyplot()
    from wedgejax import branch as B

    levels = 6 if quick else 8
    scale = _common.TWO_PI**2 / _common.G  # Gamma per metre of amplitude
    cas = B.follow_flips(B.ball_problem(E, 1.2), levels, B.ContinuationPar(ds=0.005, ds_max=0.01, max_steps=600))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12.0, 4.8), gridspec_kw={"width_ratios": [3, 1]})
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(cas.branches)))
    zoom = ax.inset_axes([0.08, 0.42, 0.42, 0.5])  # the accumulation of the flips
    data = {"figure": "cascade", "e": E, "gamma": "Gamma = A omega^2 / g", "branches": []}
    # Each branch ends at its flip; continue it (unstable, dashed) to the last flip for the picture.
    last = float(cas.flips[-1]) if len(cas.flips) else None
    pieces = []
    for br in cas.branches:
        pieces.append(br)
        flips = br.specials("flip")
        if flips and last is not None and flips[-1].p < last:
            sp = flips[-1]
            t = sp.tangent / np.linalg.norm(sp.tangent)
            level = br.problem.period.bit_length() - 1
            o = B.ContinuationPar(ds=1e-3 / 2.5**level, ds_max=0.01 / 2.5**level, p_max=last, max_steps=300,
                                  detect=(), normal_forms=False)
            pieces.append(B.continuation(br.problem, o, start=(np.concatenate([sp.x, [sp.p]]), t)))
    for br in pieces:
        k = br.problem.period
        colour = colours[k.bit_length() - 1]
        v = np.array([B.orbit_points(br.problem, x, p)[:, 0] for x, p in zip(br.points.x, br.points.p)])
        gamma = br.points.p * scale
        for j in range(k):
            for mask, ls in ((br.points.stable, "-"), (~br.points.stable, "--")):
                y = np.where(mask, v[:, j], np.nan)
                first = j == 0 and ls == "-" and any(br is b for b in cas.branches)
                ax.plot(gamma, y, ls, color=colour, lw=1.0, label=f"period {k}" if first else None)
                zoom.plot(gamma, y, ls, color=colour, lw=0.8)
        for sp in br.specials("flip"):
            ax.plot(sp.p * scale, sp.x[0], "o", color="r", ms=3)
            zoom.plot(sp.p * scale, sp.x[0], "o", color="r", ms=2)
        past = not any(br is b for b in cas.branches)
        data["branches"].append({"period": k, "continued_past_flip": past, "gamma": gamma, "v_first": v[:, 0],
                                 "stable": br.points.stable,
                                 "stop": br.stop})
    for i, f in enumerate(cas.flips[:4]):
        ax.annotate(f"PD {2**i}->{2**(i + 1)}", (f * scale, cas.branches[i].specials("flip")[0].x[0]),
                    textcoords="offset points", xytext=(4, 6), fontsize=7)
    if len(cas.flips) >= 3:
        lo, hi = cas.flips[1] * scale, cas.flips[-1] * scale
        zoom.set_xlim(lo - 0.1 * (hi - lo), hi + 0.05 * (hi - lo))
        zoom.set_ylim(4.05, 4.45)
        zoom.set_title("zoom: periods 4 and up", fontsize=7)
        zoom.tick_params(labelsize=6)
    ax.set_xlabel(r"nondimensional amplitude $\Gamma = A\omega^2/g$")
    ax.set_ylabel(r"impact velocity $v$ [m/s] (every impact of the orbit)")
    ax.set_title(f"Holmes' ball, $e$ = {E:g}: branches (solid stable, dashed unstable), flips (dots)")
    ax.legend(fontsize=7, loc="lower left")
    g_flips = cas.flips * scale
    lines = [f"flip {2**i:>3d}: \u0393 = {g:.12f}" for i, g in enumerate(g_flips)]
    lines += ["", "successive flip intervals,", "ratio of each to the next:"]
    lines += [f"ratio {i + 1}: {r:.6f}" for i, r in enumerate(cas.ratios)]
    lines += ["", f"Feigenbaum \u03b4 = {B.FEIGENBAUM_DELTA:.6f}"]
    bx.axis("off")
    bx.text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=8, transform=bx.transAxes)
    fig.tight_layout()
    data.update(flips_gamma=g_flips, ratios=cas.ratios, feigenbaum_delta=B.FEIGENBAUM_DELTA,
                period_one_flip_closed_form=float(np.sqrt((np.pi * (1 - E) / (1 + E)) ** 2 + 1)))
    return [_common.save_figure(fig, out_dir, "cascade", fmt), _common.save_json(data, out_dir, "cascade.json", 12)]
