"""Animations of the juggling wedge: the ball (or several pucks) and the moving edges, as GIF or MP4.

:func:`juggling_frames` computes everything to draw (pure JAX/NumPy: the simulated impacts of
:func:`wedgejax.simulate.simulate`, the parabolas sampled at the frame times, the edges at each
frame); :func:`write_animation` renders them with ``matplotlib.animation`` (GIF through Pillow,
which needs no ffmpeg; MP4 through ffmpeg where it is installed). matplotlib is imported inside the
functions that draw, so importing this module stays cheap and headless.

The two-puck shower of the paper's conclusion (Section VI-B): the (2, 1) period-two orbit lasts two
drive periods, so two pucks on it separated in time by one drive period ``2 pi / omega`` share the
edges' motion -- puck ``p`` is drawn where the orbit is ``p`` drive periods later.
"""

from __future__ import annotations

import math
import pathlib
from typing import NamedTuple

import numpy as np


class Frames(NamedTuple):
    """What each frame shows.

    ``t``: frame times [s] since the start impact, ``(F,)``; ``balls``: puck positions [m],
    ``(P, F, 2)`` (NaN once a puck's flight became inadmissible); ``edges``: the two edges as
    segments, ``(F, 2, 2, 2)`` (see :func:`wedgejax.simulate.edge_segments`); ``impacts``: for each puck,
    the times of its impacts [s] (NaN-padded), ``(P, N)``.
    """

    t: np.ndarray
    balls: np.ndarray
    edges: np.ndarray
    impacts: np.ndarray


def _omega(params) -> float:
    return float(np.asarray(params.drive_omega))


def juggling_frames(start, params, duration: float = 4.0, fps: float = 20.0, pucks: int = 1,
                    separation: float | None = None, edge: int = 0, max_impacts: int = 1 << 16) -> Frames:
    """Return :class:`Frames` for ``pucks`` pucks started from ``start`` under the map of ``params``.

    ``start``: a post-impact :class:`~wedgejax.params.State` (leaves scalar, or of shape ``(pucks,)``
    to give each puck its own start), produced by an impact on ``edge``. Puck ``p`` is shown
    ``p * separation`` seconds further along its motion (``separation`` defaults to one drive period
    ``2 pi / omega``, the shower's separation). The simulation is made long enough for all frames.
    """
    import jax.numpy as jnp

    from .simulate import drive_time, edge_segments, positions_at, prepend, simulate

    if pucks < 1:
        raise ValueError(f"pucks = {pucks} must be >= 1")
    omega = _omega(params)
    if separation is None:
        separation = 2.0 * math.pi / omega if omega > 0 else 0.0
    count = max(int(round(duration * fps)), 1)
    t = np.arange(count) / fps
    offsets = np.arange(pucks) * separation
    needed = duration + offsets[-1]
    start = type(start)(*(jnp.broadcast_to(jnp.asarray(x, float), (pucks,)) for x in start))

    impacts = 64  # enough for most animations: one compiled length; doubled if not
    while True:
        sim = simulate(start, params, impacts, edge)
        reached = np.asarray(sim.times[:, -1])
        stopped = np.asarray(sim.reason) != 0
        if np.all(stopped | (reached >= needed)) or impacts >= max_impacts:
            break
        impacts *= 2

    balls = []
    for p in range(pucks):
        one = type(start)(*(leaf[p] for leaf in start))
        sim_p = type(sim)(type(sim.states)(*(leaf[p] for leaf in sim.states)), sim.times[p], sim.flight_times[p],
                          sim.reasons[p], sim.edges)
        states, times, edges = prepend(one, sim_p, edge, params)
        balls.append(np.asarray(positions_at(states, times, edges, params, jnp.asarray(t + offsets[p]))))
    length = _edge_length(np.stack(balls), params)
    t0 = float(np.asarray(drive_time(type(start)(*(leaf[0] for leaf in start)), params, edge)))
    segments = np.asarray(edge_segments(params, jnp.asarray(t0 + t), length))
    return Frames(t, np.stack(balls), segments, np.asarray(sim.times))


def _edge_length(balls: np.ndarray, params) -> float:
    """Return a drawn edge length that reaches beyond every ball position (at least 1 m)."""
    r = np.hypot(balls[..., 0], balls[..., 1])
    r = r[np.isfinite(r)]
    return 1.15 * float(r.max()) if r.size else 1.0


def write_animation(frames: Frames, out, fps: float = 20.0, dpi: int = 80, title: str | None = None,
                    trail: float = 0.4) -> pathlib.Path:
    """Render :class:`Frames` to ``out`` (``.gif`` by Pillow, ``.mp4`` by ffmpeg) and return the path.

    ``trail``: seconds of past motion drawn behind each puck. Raises ValueError for another suffix,
    or for MP4 without ffmpeg.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    out = pathlib.Path(out)
    suffix = out.suffix.lower()
    if suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    elif suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ValueError("writing MP4 needs ffmpeg, which is not installed; write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ValueError(f"cannot write {out.name!r}: choose a .gif or .mp4 file")

    balls, edges = frames.balls, frames.edges
    finite = np.concatenate([edges.reshape(-1, 2), balls.reshape(-1, 2)])
    finite = finite[np.all(np.isfinite(finite), axis=1)]
    lo, hi = finite.min(axis=0), finite.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo))

    fig, ax = plt.subplots(figsize=(5.5, 5.5 * (hi[1] - lo[1] + 2 * pad) / (hi[0] - lo[0] + 2 * pad) + 0.5))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(min(lo[1], 0.0) - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title)
    right, = ax.plot([], [], color="#444444", lw=2.5, label="edges")
    left, = ax.plot([], [], color="#444444", lw=2.5)
    colours = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e")
    pucks = [ax.plot([], [], "o", ms=7, color=colours[p % 4], label=f"puck {p + 1}")[0] for p in range(len(balls))]
    trails = [ax.plot([], [], "-", lw=1, alpha=0.5, color=colours[p % 4])[0] for p in range(len(balls))]
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8)
    ax.legend(loc="upper right", fontsize=7)
    keep = max(int(round(trail * fps)), 1)

    def draw(i):
        right.set_data(edges[i, 0, :, 0], edges[i, 0, :, 1])
        left.set_data(edges[i, 1, :, 0], edges[i, 1, :, 1])
        for p, ball in enumerate(balls):
            pucks[p].set_data(ball[i, :1], ball[i, 1:2])
            past = ball[max(i - keep, 0): i + 1]
            trails[p].set_data(past[:, 0], past[:, 1])
        clock.set_text(f"t = {frames.t[i]:.2f} s")
        return [right, left, clock, *pucks, *trails]

    anim = animation.FuncAnimation(fig, draw, frames=len(frames.t), blit=False)
    anim.save(str(out), writer=writer, dpi=dpi)
    plt.close(fig)
    return out


def animate(start, params, out, duration: float = 4.0, fps: float = 20.0, pucks: int = 1,
            separation: float | None = None, dpi: int = 80, title: str | None = None, edge: int = 0) -> pathlib.Path:
    """Simulate from ``start`` and write the animation to ``out``.

    :func:`juggling_frames` then :func:`write_animation`.
    """
    frames = juggling_frames(start, params, duration, fps, pucks, separation, edge)
    return write_animation(frames, out, fps, dpi, title)


__all__ = ["Frames", "juggling_frames", "write_animation", "animate"]
