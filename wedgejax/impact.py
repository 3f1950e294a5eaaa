"""Impact rules: Newton's restitution law on the edge hit (eq. (1)) and its rotational form (63).

Both act on the pre-impact scaled velocity ``(V_r^-, |V_n^-|)`` delivered by the flight map and
return the post-impact ``(V_r, V_n)`` with ``V_n`` positive away from the edge.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array


def edge_velocity(law, phase: Array, edge: Array, vn_minus: Array, e: Array, theta: Array) -> Array:
    """Return the scaled inward velocity ``s_dot`` of the edge hit under an edge law of :mod:`wedgejax.params`.

    ``edge`` is 0 for the right edge and 1 for the left one; ``phase`` is the mirrored drive
    phase of :class:`wedgejax.params.State`. Each law computes it itself (``law.velocity``).
    """
    return law.velocity(phase, edge, vn_minus, e, theta)


def normal_impact(vr_minus: Array, vn_minus: Array, s_dot: Array, e: Array) -> tuple[Array, Array]:
    """Return ``(V_r, V_n)`` after an impact on an edge moving along its normal, eq. (1).

    The tangential velocity is kept; the normal velocity relative to the edge is reversed and
    scaled by ``e``: ``V_n = e |V_n^-| + (1 + e) s_dot``.
    """
    return vr_minus, e * vn_minus + (1.0 + e) * s_dot


def rotation_matrix(mu: Array, alpha: Array) -> Array:
    """Return ``M(mu)`` of eq. (60): the rotation by ``mu`` written in scaled velocity components."""
    c, s = jnp.cos(mu), jnp.sin(mu)
    return jnp.stack([jnp.stack([c, alpha * s]), jnp.stack([-s / alpha, c])])


def rotational_impact(
    vr_minus: Array, vn_minus: Array, r: Array, mu: Array, mu_dot: Array, alpha: Array, e: Array
) -> tuple[Array, Array]:
    """Return ``(V_r, V_n)`` after an impact on an edge rotated by ``mu`` about the vertex, eq. (63).

    Small-amplitude model (Fig. 6): the impact happens at the fixed-wedge position ``R`` but the
    edge's normal and tangent are rotated by ``mu``, and the edge's material point moves at
    ``r mu_dot`` along the rotated normal. In the rotated frame the tangential velocity is kept
    and the relative normal velocity is reversed with factor ``e``. In scaled units,

        V = J(mu) V^- + (1 + e) (R mu_dot / alpha) (-alpha sin(mu), cos(mu)),
        J(mu) = M(-mu) diag(1, -e) M(mu),

    with the pre-impact velocity ``V^- = (V_r^-, -|V_n^-|)`` pointing into the edge. Written out,
    ``J_21 = (1 + e) sin(2 mu) / (2 alpha)``: the printed (60) lacks the ``1/alpha`` (it follows
    from ``M(-mu) = M(mu)^-1``), and the printed (63) has ``(1 + e)/R`` where ``(1 + e) R / alpha`` is
    meant.
    """
    c, s = jnp.cos(mu), jnp.sin(mu)
    vn_in = -vn_minus
    # J(mu) applied to (vr_minus, vn_in), written out over arrays (cheaper than stacked 2x2s).
    j11 = c**2 - e * s**2
    j12 = alpha * (1.0 + e) * s * c
    j21 = (1.0 + e) * s * c / alpha
    j22 = s**2 - e * c**2
    kick = (1.0 + e) * r * mu_dot / alpha
    vr = j11 * vr_minus + j12 * vn_in - kick * alpha * s
    vn = j21 * vr_minus + j22 * vn_in + kick * c
    return vr, vn
