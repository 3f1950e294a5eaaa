"""One impact with its reason code equals the plain step and the separate reason test."""

import numpy as np

from wedgejax import orbits as ob
from wedgejax.models import BallState, ball_step, normal_step, rotational_step, step_reason, step_with_reason
from wedgejax.params import NormalWedge, Sinusoid, State
from wedgejax.reasons import Reason

DEG = np.pi / 180


def test_step_with_reason_matches_step_and_step_reason():
    rot = ob.rotational_orbit(1, 1, 30 * DEG, 0.5, 10 * DEG).params
    lin = NormalWedge(np.float64(10 * DEG), np.float64(0.5), np.float64(9.81), Sinusoid(0.3, 2 * np.pi))
    starts = [State(0.0, 3.0, 0.5, 0.2), State(0.0, 0.2, 2.0, 0.0), State(-1.0, 4.0, 1.0, 1.0)]
    codes = set()
    for params, step in [(rot, rotational_step), (lin, normal_step)]:
        for s in starts:
            s = State(*(np.float64(v) for v in s))
            nxt, t, code = step_with_reason(s, params, 0)
            ref, ref_t = step(s, params, 0)
            np.testing.assert_array_equal(np.asarray(nxt.vector()), np.asarray(ref.vector()))
            np.testing.assert_array_equal(np.asarray(t), np.asarray(ref_t))
            assert int(code) == int(step_reason(s, params, 0))
            assert (int(code) == Reason.OK) == bool(np.isfinite(float(t)))
            codes.add(int(code))
    assert Reason.OK in codes and Reason.SAME_EDGE_FIRST in codes


def test_ball_step_with_reason():
    b = ob.ball_orbit(1, 0.5, 0.3)
    nxt, t, code = step_with_reason(b.state, b.params)
    ref, ref_t = ball_step(b.state, b.params)
    np.testing.assert_array_equal(np.asarray(nxt.vector()), np.asarray(ref.vector()))
    assert int(code) == Reason.OK and float(t) == float(ref_t)
    # A ball that cannot take off, and one the table cannot send up again.
    assert int(step_with_reason(BallState(np.float64(-1.0), np.float64(0.0)), b.params)[2]) == \
        Reason.NONPOSITIVE_FLIGHT_TIME
    slow = b.params._replace(amplitude=np.float64(0.0))
    assert int(step_with_reason(BallState(np.float64(1e-3), np.float64(0.0)), slow)[2]) == Reason.OK
    falling = b.params._replace(amplitude=np.float64(5.0))
    phase_down = np.pi - 2.0 * np.pi * (2 * 1e-3 / 9.81)  # impact where the table moves down fast
    assert int(step_with_reason(BallState(np.float64(1e-3), np.float64(phase_down)), falling)[2]) == Reason.NOT_LEAVING
