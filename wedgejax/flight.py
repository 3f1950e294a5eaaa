"""Ballistic flight of the ball from one edge of the fixed wedge to the other (eqs. (2)-(5)).

All quantities are the paper's scaled variables (see :class:`wedgejax.params.State`):
``V_r = v_r / cos(theta)``, ``V_n = v_n / sin(theta)``, ``R = r / cos(theta)``, ``alpha = tan(theta)``.
The formulas below were re-derived from the Cartesian parabola (tests check them against an
independent parabola-meets-line computation); they agree with the paper's (2), (4) and (5).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array


class Flight(NamedTuple):
    """Pre-impact quantities on the opposite edge, and the flight time.

    ``vr_minus``: scaled radial velocity before the impact; ``vn_minus``: scaled speed towards
    the edge (``|V_n^-|``, >= 0); ``r``: scaled impact position ``R``; ``time``: flight time [s];
    ``same_edge_first``: True where the ball would fall back onto the edge it left before
    reaching the other one (the opposite-edge map (2) does not apply there).
    """

    vr_minus: Array
    vn_minus: Array
    r: Array
    time: Array
    same_edge_first: Array


def energy(vr: Array, vn: Array, r: Array, alpha: Array, g: Array) -> Array:
    """Return the scaled mechanical energy (4): ``(V_r^2/2 + alpha^2 V_n^2/2 + g R)/(1 + alpha^2)``.

    It is the physical energy per unit mass, ``(v_r^2 + v_n^2)/2 + g y``, since
    ``cos^2(theta) = 1/(1 + alpha^2)``.
    """
    return (0.5 * vr**2 + 0.5 * alpha**2 * vn**2 + g * r) / (1.0 + alpha**2)


def fly(vr: Array, vn: Array, r: Array, alpha: Array, g: Array) -> Flight:
    """Fly from the right edge (post-impact ``vr, vn, r``) to the left edge: eqs. (2), (5).

    The distance to the left edge's line is a quadratic in time; its positive root is the
    flight time (5) and its slope there is ``-|V_n^-|`` (2). The impact position follows from
    energy conservation (4), since the flight is conservative.
    """
    a2 = alpha**2
    b = (2.0 * vr + (a2 - 1.0) * vn) / (1.0 + a2)
    vn_minus = jnp.sqrt(b**2 + 4.0 * g * r / (1.0 + a2))
    vr_minus = vn - vr - vn_minus
    time = (vn_minus + b) / g
    r_next = r + (vr**2 - vr_minus**2 + a2 * (vn**2 - vn_minus**2)) / (2.0 * g)
    # The ball is back on the edge it left after 2 v_n / (g sin(theta)) = 2 V_n / g.
    same_edge_first = time > 2.0 * vn / g
    return Flight(vr_minus, vn_minus, r_next, time, same_edge_first)
