"""Result codes: why an orbit or a flight does not exist.

A non-existent orbit is a result, not an error: under ``vmap`` one bad grid point must not
fail the batch, so every function that can fail returns one of these codes beside NaNs.
"""

from __future__ import annotations

import enum


class Reason(enum.IntEnum):
    """Why a point has no orbit (``OK`` where it has one)."""

    OK = 0
    BELOW_MINIMUM_AMPLITUDE = 1  # (58)'s arccos argument exceeds 1, or below the fold of A(rho) (period two)
    NONPOSITIVE_FLIGHT_TIME = 2
    NONPOSITIVE_POSITION = 3  # the impact would be at or beyond the vertex (R <= 0)
    SAME_EDGE_FIRST = 4  # the ball falls back on the edge it left
    NOT_LEAVING = 5  # after the impact the ball does not move away from the edge
    NOT_CONVERGED = 6  # Newton did not converge to a periodic orbit
    NOT_FINITE = 7  # a NaN or infinity appeared
    NO_SOLUTION = 8  # the steady-state equations have no solution (e.g. no valid rho)
    EDGE_OUT_OF_RANGE = 9  # exact model: an edge would pass the vertical or the horizontal
    EARLIER_CROSSING = 10  # exact model: the ball meets a moving edge before the steady impact
    GRAZING = 11  # exact model: the ball only grazes an edge; no certified impact
    INSUFFICIENT_PRECISION = 12  # float32 cannot establish this orbit: enable float64

    @property
    def text(self) -> str:
        """A short human-readable explanation."""
        return _TEXT[self]


_TEXT = {
    Reason.OK: "orbit exists",
    Reason.BELOW_MINIMUM_AMPLITUDE: ("amplitude below the minimum: an arccos argument beyond 1, "
                                     "or below the fold of A(rho)"),
    Reason.NONPOSITIVE_FLIGHT_TIME: "non-positive flight time",
    Reason.NONPOSITIVE_POSITION: "impact position at or beyond the vertex (R <= 0)",
    Reason.SAME_EDGE_FIRST: "ball falls back on the edge it left before reaching the other",
    Reason.NOT_LEAVING: "ball does not leave the edge after the impact",
    Reason.NOT_CONVERGED: "Newton did not converge",
    Reason.NOT_FINITE: "non-finite value",
    Reason.NO_SOLUTION: "steady-state equations have no solution",
    Reason.EDGE_OUT_OF_RANGE: "an edge would pass the vertical or the horizontal",
    Reason.EARLIER_CROSSING: "the ball meets a moving edge before the steady impact",
    Reason.GRAZING: "the ball grazes an edge (no certified impact)",
    Reason.INSUFFICIENT_PRECISION: "cannot be decided in float32: enable float64 (jax_enable_x64)",
}


def first_reason(*pairs):
    """Return the code of the first ``(condition, reason)`` pair whose condition holds, else OK.

    Works elementwise on arrays inside jit: ``first_reason((bad_a, Reason.X), (bad_b, Reason.Y))``.
    """
    import jax.numpy as jnp

    code = jnp.int32(Reason.OK)
    for condition, reason in reversed(pairs):
        code = jnp.where(condition, jnp.int32(reason), code)
    return code
