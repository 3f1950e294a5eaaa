"""Fig. 3: periodic orbits drawn as trajectories in the wedge plane, computed from the maps.

Each flight starts from a post-impact state of the map (the paper's scaled variables) converted to
Cartesian coordinates: the right edge points along ``u = (sin theta, cos theta)`` from the vertex,
its inward normal is ``n = (-cos theta, sin theta)``, the ball leaves it at ``r = R cos theta``
with velocity ``v_r u + v_n n``, ``v_r = V_r cos theta``, ``v_n = V_n sin theta`` (Section II), and
flies the flight time of the map under gravity. The map mirrors every impact onto the right edge,
so every other flight is mirrored back to the left edge (``x -> -x``). Where the drawing lands is
a check of the map: each parabola must end on the other edge at the map's next ``R``.

Panels: (a) the period-one orbit (10)-(12) of the elastic fixed wedge, (b) a period-two orbit
(20)-(30) of the actuated elastic wedge (Proposition 2), and, beyond the paper's Fig. 3, (c) the
(2, 1) "shower" orbit of the rotational wedge at the experiment's point of Fig. 11.
"""

from __future__ import annotations

import pathlib

import numpy as np

from . import _common

TITLE = "Fig. 3: period-one and period-two orbits as trajectories in the wedge plane"

THETA_DEG = 30.0  # panels (a), (b)
ENERGY = 9.81 * 1.0  # J/kg: the period-one orbit of panel (a) reaches about 1 m above the vertex
TAU_1 = 1.5  # |V_n^r| / |V_n^l| of panel (b): inside the marginal region of Fig. 4 at 30 deg
VN_LEFT = 3.0  # m/s (scaled) of panel (b)
ROTATIONAL = {"n": 2, "m": 1, "theta_deg": 43.0, "e": 0.5, "amplitude_deg": 7.45}  # panel (c), Fig. 11


def flight_path(state, flight_time: float, theta: float, g: float, mirror: bool, samples: int = 60):
    """Return ``(x, y)`` [m] of one flight from the right edge (mirrored to the left one if ``mirror``).

    ``state`` is the post-impact :class:`~wedgejax.params.State` (scaled variables).
    """
    u = np.array([np.sin(theta), np.cos(theta)])
    normal = np.array([-np.cos(theta), np.sin(theta)])
    p0 = float(state.r) * np.cos(theta) * u
    v0 = float(state.vr) * np.cos(theta) * u + float(state.vn) * np.sin(theta) * normal
    t = np.linspace(0.0, float(flight_time), samples)
    x = p0[0] + v0[0] * t
    y = p0[1] + v0[1] * t - 0.5 * g * t**2
    return (-x if mirror else x), y


def orbit_paths(orbit, theta: float, g: float, impacts: int, samples: int = 60):
    """Return the flights of ``impacts`` successive impacts of ``orbit`` and the map's states.

    Returns ``(paths, states, times)``: a list of ``(x, y)``, the post-impact states (scaled, one
    per flight start, plus the last) and the flight times [s].
    """
    from wedgejax.models import iterate

    state = orbit.state
    paths, states, times = [], [state], []
    for j in range(impacts):
        nxt, t = iterate(state, orbit.params, 1, edge=j % 2)
        dt = float(np.asarray(t)[..., 0])
        paths.append(flight_path(state, dt, theta, g, mirror=bool(j % 2), samples=samples))
        states.append(nxt)
        times.append(dt)
        state = nxt
    return paths, states, times


def _orbits():
    import jax
    import jax.numpy as jnp

    from wedgejax.orbits import fixed_period_one, period_two_tau, rotational_orbit

    th = np.deg2rad(THETA_DEG)
    one = fixed_period_one(th, ENERGY, _common.G, e=1.0)
    two = period_two_tau(th, TAU_1, VN_LEFT, _common.G, e=1.0)
    r = ROTATIONAL
    # jit: op-by-op dispatch of the rho solve (52) costs seconds, its compilation about one.
    rot = jax.jit(rotational_orbit, static_argnums=(0, 1))(r["n"], r["m"], jnp.deg2rad(r["theta_deg"]), r["e"],
                                                           jnp.deg2rad(r["amplitude_deg"]),
                           _common.TWO_PI, _common.G)
    return [
        ("a", "(a) period-one orbit (10)-(12)", one, th, 2,
         rf"elastic fixed wedge, $\theta$ = {THETA_DEG:g}°, $E^*$ = {ENERGY:.3g} J/kg"),
        ("b", "(b) period-two orbit (20)-(30)", two, th, 2,
         rf"actuated elastic wedge, $\theta$ = {THETA_DEG:g}°, $\tau_1$ = {TAU_1:g}"),
        ("c", "(c) rotational (2,1) orbit (46)-(53)", rot, np.deg2rad(r["theta_deg"]), 2,
         rf"rotational wedge, $\theta$ = {r['theta_deg']:g}°, $e$ = {r['e']:g}, $A$ = {r['amplitude_deg']:g}°"),
    ]


def make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]:
    """Draw Fig. 3 and save the trajectories (JSON) beside it."""
    _common.ensure_x64()
    plt = _common.pyplot()
    samples = 30 if quick else 120
    g = _common.G
    fig, axes = plt.subplots(1, 3, figsize=(12.5, 4.4))
    data = {"figure": "Fig. 3", "units": {"x": "m", "y": "m", "time": "s", "state": "scaled (Section II)"},
            "panels": []}
    for (key, heading, orbit, theta, period, text), ax in zip(_orbits(), axes):
        if not bool(orbit.exists):
            raise RuntimeError(f"Fig. 3{key}: the orbit does not exist ({int(orbit.reason)})")
        # ``period`` flights make one round trip in the plane (the map's period-one orbit is mirrored:
        # right to left, then its mirror image). Two round trips: the second lies on top of the first.
        paths, states, times = orbit_paths(orbit, theta, g, 2 * period, samples)
        reach = max(max(np.hypot(x, y).max() for x, y in paths), 1e-3) * 1.15
        edge = np.array([0.0, reach])
        ax.plot(edge * np.sin(theta), edge * np.cos(theta), color="0.3", lw=2.5, label="edges")
        ax.plot(-edge * np.sin(theta), edge * np.cos(theta), color="0.3", lw=2.5)
        colours = ("#1f77b4", "#d62728")
        for j, (x, y) in enumerate(paths):
            label = None
            if j < period:
                label = "right to left" if j % 2 == 0 else "left to right"
            ax.plot(x, y, color=colours[j % 2], lw=1.6 if j < period else 0.8, ls="-" if j < period else "--",
                    label=label)
            ax.plot(x[:1], y[:1], "o", color="k", ms=3.5)
        ax.plot([], [], "--", color="0.4", lw=0.8, label="second period (on top)")
        ax.set_aspect("equal")
        ax.set_xlabel("horizontal position $x$ [m]")
        ax.set_ylabel("height above the vertex $y$ [m]")
        ax.set_title(f"{heading}\n{text}", fontsize=8.5)
        # Below the axis label, the same distance under every panel whatever its height.
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=5.5, ncol=2, fontsize=7)
        ax.set_ylim(bottom=-0.02 * reach)
        data["panels"].append({
            "panel": key, "description": text.replace("$", "").replace("\\", ""), "theta_deg": float(np.rad2deg(theta)),
            "flight_times_s": times,
            "states": [{k: float(v) for k, v in s._asdict().items()} for s in states],
            "paths": [{"x": x, "y": y} for x, y in paths],
        })
    fig.suptitle("Fig. 3 — periodic orbits of the wedge billiard, drawn from the maps", fontsize=11)
    fig.tight_layout()
    return [_common.save_figure(fig, out_dir, "fig3", fmt), _common.save_json(data, out_dir, "fig3.json", 13)]
