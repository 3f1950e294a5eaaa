"""The flight map (2)-(5) against an independent Cartesian parabola-meets-line computation."""

import numpy as np
import pytest

from wedgejax.flight import energy, fly


def cartesian_flight(theta, vr, vn, r, g):
    """Fly a point mass from the right edge in plain Cartesian coordinates (NumPy, no scaling).

    Post-impact scaled state -> position r cos(theta) along u_R = (sin, cos), velocity
    v_r u_R + v_n n_R with n_R = (-cos, sin). Landing: the parabola meets the left edge's line
    x cos(theta) + y sin(theta) = 0 (solved with numpy.roots, keeping the first positive root).
    """
    s, c = np.sin(theta), np.cos(theta)
    u_r, n_r = np.array([s, c]), np.array([-c, s])
    u_l = np.array([-s, c])
    p0 = (r * c) * u_r
    v0 = (vr * c) * u_r + (vn * s) * n_r
    normal_l = np.array([c, s])
    # d(t) = normal_l . (p0 + v0 t - g t^2 / 2 e_y) = 0
    coeffs = [-0.5 * g * normal_l[1], normal_l @ v0, normal_l @ p0]
    roots = np.roots(coeffs)
    roots = np.real(roots[np.isreal(roots) & (np.real(roots) > 1e-12)])
    t = roots.min()
    p = p0 + v0 * t - 0.5 * g * t**2 * np.array([0.0, 1.0])
    v = v0 - g * t * np.array([0.0, 1.0])
    r_land = p @ u_l
    v_rad = v @ u_l
    v_toward = -(v @ np.array([c, s]))  # speed towards the left edge, along its outward normal
    return {"time": t, "r": r_land / c, "vr_minus": v_rad / c, "vn_minus": v_toward / s, "point": p}


@pytest.mark.parametrize("theta_deg", [10.0, 30.0, 44.0, 45.0, 60.0, 80.0])
@pytest.mark.parametrize("state", [(0.0, 3.0, 0.5), (1.2, 2.0, 0.3), (-0.7, 4.0, 1.5), (0.4, 0.9, 0.05)])
def test_flight_matches_cartesian_parabola(theta_deg, state):
    theta, g = np.deg2rad(theta_deg), 9.81
    vr, vn, r = state
    ref = cartesian_flight(theta, vr, vn, r, g)
    fl = fly(vr, vn, r, np.tan(theta), g)
    for key in ("time", "r", "vr_minus", "vn_minus"):
        assert float(getattr(fl, key)) == pytest.approx(ref[key], rel=1e-11, abs=1e-12), key
    # The landing point really is on the left edge (r > 0) in the Cartesian frame.
    x, y = ref["point"]
    assert y > 0 and x < 0


def test_energy_is_conserved_by_the_flight():
    theta, g = np.deg2rad(35.0), 9.81
    alpha = np.tan(theta)
    for vr, vn, r in [(0.3, 2.0, 0.4), (-1.0, 3.0, 1.0)]:
        fl = fly(vr, vn, r, alpha, g)
        before = energy(vr, vn, r, alpha, g)
        after = energy(fl.vr_minus, fl.vn_minus, fl.r, alpha, g)
        assert float(after) == pytest.approx(float(before), rel=1e-13)
        # (4) is the physical energy per unit mass.
        s, c = np.sin(theta), np.cos(theta)
        physical = 0.5 * ((vr * c) ** 2 + (vn * s) ** 2) + g * (r * c) * c
        assert float(before) == pytest.approx(physical, rel=1e-13)


def test_same_edge_first_is_flagged():
    """A slow ball in a narrow wedge falls back on the edge it left; the map flags it."""
    g = 9.81
    for theta_deg, state, expected in [(10.0, (0.0, 0.2, 2.0), True), (30.0, (0.0, 3.0, 0.5), False)]:
        theta = np.deg2rad(theta_deg)
        vr, vn, r = state
        fl = fly(vr, vn, r, np.tan(theta), g)
        # Independent: when does the Cartesian parabola cross the right edge's line again?
        s, c = np.sin(theta), np.cos(theta)
        v0 = (vr * c) * np.array([s, c]) + (vn * s) * np.array([-c, s])
        normal_r = np.array([-c, s])  # inward normal of the right edge
        t_back = 2.0 * (normal_r @ v0) / (g * normal_r[1])
        t_other = cartesian_flight(theta, vr, vn, r, g)["time"]
        assert (t_back < t_other) == expected
        assert bool(fl.same_edge_first) == expected
