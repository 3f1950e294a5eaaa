"""An independent event-driven simulator of the rotating wedge, in plain NumPy (no JAX, no mirroring).

Written apart from :mod:`wedgejax.exact` to check it: global Cartesian frame (x right, y up, vertex
at the origin), both edges moving at once, impacts found by marching along the parabola with a
fine time step and bisecting the first sign change of the ball-to-edge distance, restitution applied
to the velocity relative to the edge's material point in Cartesian components.

The drive ("Wiper"): both edges turn counterclockwise by ``A sin(omega t)`` about the vertex, plus a
constant that puts each edge at ``theta`` from the vertical at its steady impact phase:

* right edge, angle from the vertical measured to the right: ``a_R(t) = theta - A (sin(omega t) - sin(phi_R))``;
* left edge, angle from the vertical measured to the left: ``a_L(t) = theta + A (sin(omega t) - sin(phi_L))``.

``phi_R`` and ``phi_L`` are global phases (``omega t``). Both edges rotate at ``A omega cos(omega t)``
counterclockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Wiper:
    theta: float
    e: float
    amplitude: float
    omega: float
    g: float
    phi_R: float  # global phase at which the right edge is at theta
    phi_L: float  # global phase at which the left edge is at theta

    def angle(self, side: str, t):
        s = np.sin(self.omega * t)
        if side == "R":
            return self.theta - self.amplitude * (s - math.sin(self.phi_R))
        return self.theta + self.amplitude * (s - math.sin(self.phi_L))

    def rotation_rate(self, t):
        """Counterclockwise angular velocity of both edges [rad/s]."""
        return self.amplitude * self.omega * np.cos(self.omega * t)

    def direction(self, side: str, t):
        a = self.angle(side, t)
        return (np.sin(a), np.cos(a)) if side == "R" else (-np.sin(a), np.cos(a))

    def distance(self, side: str, t, x, y):
        """Signed distance of (x, y) from the edge's line at time t, positive inside the wedge."""
        dx, dy = self.direction(side, t)
        cross = dx * y - dy * x  # > 0 to the left of the direction
        return cross if side == "R" else -cross


@dataclass
class Impact:
    time: float
    side: str
    x: float
    y: float
    vx: float  # after the impact
    vy: float


def _bisect(fun, a, b, fa):
    for _ in range(200):
        c = 0.5 * (a + b)
        if c <= a or c >= b:
            break
        fc = fun(c)
        if (fc > 0) == (fa > 0):
            a, fa = c, fc
        else:
            b = c
    return 0.5 * (a + b)


def next_impact(w: Wiper, t0, x0, y0, vx0, vy0, last_side, dt=2e-4, horizon=20.0):
    """Return (time, side) of the first crossing of either moving edge after ``t0``.

    Both edges are checked; for the edge just hit the search starts one step after ``t0`` (the ball is
    on it at ``t0`` and leaves it).
    """
    taus = np.arange(1, int(horizon / dt) + 1) * dt
    xs = x0 + vx0 * taus
    ys = y0 + vy0 * taus - 0.5 * w.g * taus**2
    best = None
    for side in ("R", "L"):
        d = w.distance(side, t0 + taus, xs, ys)
        hits = np.nonzero(d <= 0.0)[0]
        if hits.size == 0:
            continue
        j = hits[0]
        if j == 0:
            if side == last_side:
                raise RuntimeError("the ball does not leave the edge it hit")
            lo = 0.0
        else:
            lo = taus[j - 1]

        def fun(tau, side=side):
            return w.distance(side, t0 + tau, x0 + vx0 * tau, y0 + vy0 * tau - 0.5 * w.g * tau**2)

        tau = _bisect(fun, lo, taus[j], fun(lo) if lo > 0 else 1.0)
        if best is None or tau < best[0]:
            best = (tau, side)
    if best is None:
        raise RuntimeError("no impact within the horizon")
    return t0 + best[0], best[1]


def collide(w: Wiper, t, side, x, y, vx, vy):
    """Return the velocity after an impact at (x, y) on edge ``side`` at time ``t`` (Newton's law)."""
    dx, dy = w.direction(side, t)
    nx, ny = (-dy, dx) if side == "R" else (dy, -dx)  # unit inward normals
    om = w.rotation_rate(t)
    ux, uy = -om * y, om * x  # velocity of the edge's material point at (x, y)
    rel = (vx - ux) * nx + (vy - uy) * ny
    if rel >= 0:
        raise RuntimeError("the ball does not approach the edge at the impact")
    vx -= (1.0 + w.e) * rel * nx
    vy -= (1.0 + w.e) * rel * ny
    return vx, vy


def simulate(w: Wiper, t0, x0, y0, vx0, vy0, side0, impacts: int, dt=2e-4):
    """Return the list of ``impacts`` impacts after the post-impact state (t0, x0, y0, vx0, vy0) on ``side0``."""
    out = []
    t, x, y, vx, vy, side = t0, x0, y0, vx0, vy0, side0
    for _ in range(impacts):
        t1, side1 = next_impact(w, t, x, y, vx, vy, side, dt=dt)
        tau = t1 - t
        x, y = x + vx * tau, y + vy * tau - 0.5 * w.g * tau**2
        vx, vy = vx, vy - w.g * tau
        vx, vy = collide(w, t1, side1, x, y, vx, vy)
        t, side = t1, side1
        out.append(Impact(t, side, x, y, vx, vy))
    return out


# ----------------------------------------------------------------------------------------
# Conversions to and from the paper's scaled, mirrored state (vr, vn, r, phase) of wedgejax.
# ----------------------------------------------------------------------------------------


def from_state(w: Wiper, vr, vn, r, phase):
    """Return (t, x, y, vx, vy) of a post-impact state on the right edge at global phase ``phase``.

    ``vr, vn`` are components along the edge at rest (angle theta) and its inward normal, scaled by
    cos(theta) and sin(theta); ``r`` is the distance from the vertex over cos(theta).
    """
    c, s = math.cos(w.theta), math.sin(w.theta)
    t = phase / w.omega
    a = w.angle("R", t)
    dist = r * c
    x, y = dist * math.sin(a), dist * math.cos(a)
    vr_p, vn_p = vr * c, vn * s
    vx = vr_p * s + vn_p * (-c)
    vy = vr_p * c + vn_p * s
    return t, x, y, vx, vy


def to_state(w: Wiper, imp: Impact):
    """Return (vr, vn, r, phase) of an impact in wedgejax's mirrored convention."""
    c, s = math.cos(w.theta), math.sin(w.theta)
    x, vx = imp.x, imp.vx
    phase = w.omega * imp.time
    if imp.side == "L":  # mirror onto the right edge; the mirrored drive is half a period later
        x, vx = -x, -vx
        phase += math.pi
    vr = (vx * s + imp.vy * c) / c
    vn = (-vx * c + imp.vy * s) / s
    r = math.hypot(x, imp.y) / c
    return np.array([vr, vn, r, phase])
