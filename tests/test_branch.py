"""Continuation of branches (wedgejax.branch): special points against closed forms, normal forms
against closed forms and simulation, branch switching against the map itself."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import branch as B
from wedgejax.reasons import Reason

DEG = np.pi / 180
B_HENON = 0.3


def henon(x, a):
    return jnp.stack([1.0 - a * x[0] ** 2 + x[1], B_HENON * x[0]])


def delayed_logistic(x, r):
    return jnp.stack([r * x[0] * (1.0 - x[1]), x[0]])


@pytest.fixture(scope="module")
def henon_branch():
    a0 = 0.2
    xs = (-(1 - B_HENON) + np.sqrt((1 - B_HENON) ** 2 + 4 * a0)) / (2 * a0)
    pr = B.map_problem(henon, [xs, B_HENON * xs], a0, parameter="a")
    return B.continuation(pr, B.ContinuationPar(ds=0.01, ds_max=0.05, p_max=0.45, max_steps=60))


@pytest.fixture(scope="module")
def logistic_branch():
    pr = B.map_problem(delayed_logistic, [1 - 1 / 1.8] * 2, 1.8, parameter="r")
    return B.continuation(pr, B.ContinuationPar(ds=0.01, ds_max=0.05, p_max=2.1, max_steps=60))


def _iterate(f, x0, p, n):
    def body(x, _):
        y = f(x, p)
        return y, y

    return jax.lax.scan(body, jnp.asarray(x0), None, length=n)[1]


def test_henon_flip_at_closed_form(henon_branch):
    flips = henon_branch.specials("flip")
    assert len(flips) == 1
    sp = flips[0]
    assert abs(sp.p - 3 * (1 - B_HENON) ** 2 / 4) < 1e-10
    assert np.min(np.abs(sp.multipliers + 1.0)) < 1e-9
    assert sp.criticality == "supercritical"


def test_henon_period_two_amplitude_grows_like_sqrt_by_simulation(henon_branch):
    # Beyond a supercritical flip the period-two orbit's amplitude is ~ sqrt(a - a*): simulate.
    a_star = henon_branch.specials("flip")[0].p
    da = np.array([2e-3, 4e-3, 8e-3, 1.6e-2])
    x_star = henon_branch.specials("flip")[0].x
    run = jax.jit(jax.vmap(lambda a: _iterate(henon, x_star + 1e-3, a, 20000)[-2:]))
    tail = np.asarray(run(a_star + da))
    amp = np.abs(tail[:, 0, 0] - tail[:, 1, 0]) / 2
    slope = np.polyfit(np.log(da), np.log(amp), 1)[0]
    assert abs(slope - 0.5) < 0.03


def test_flip_coefficient_of_a_one_dimensional_closed_form():
    # f(x) = -(1 + p) x + a x^2 + b x^3 (plus an inert contracting coordinate): c = b + a^2.
    a, b = 0.7, -0.2

    def f(x, p):
        return jnp.stack([-(1 + p) * x[0] + a * x[0] ** 2 + b * x[0] ** 3, 0.5 * x[1] + x[0] ** 2])

    pr = B.map_problem(f, [0.0, 0.0], -0.1)
    br = B.continuation(pr, B.ContinuationPar(ds=0.01, ds_max=0.05, p_max=0.1, max_steps=40))
    sp = br.specials("flip")[0]
    assert abs(sp.p) < 1e-10
    # the second coordinate feeds no quadratic term back into the first: c = b + a^2 exactly
    assert sp.coefficient == pytest.approx(b + a * a, rel=1e-9)


def test_neimark_sacker_coefficient_against_kuznetsov_closed_form():
    # z -> lam (1 + p) z + g20/2 z^2 + g11 z zb + g02/2 zb^2 + g21/2 z^2 zb in real coordinates;
    # Kuznetsov (4.20): d = Re(e^{-i th} g21)/2 - Re((1 - 2 lam) lamb^2 / (1 - lam) g20 g11)/2
    #                     - |g11|^2 / 2 - |g02|^2 / 4,
    # in the coordinate z, i.e. for q = (1, -i)/2 (x = z q + conj(z q)). Kuznetsov's (5.4) uses |q| = 1:
    # q is sqrt(2) times longer, so the cubic coefficient is |q|^2 / (1/2) = 2 times (4.20).
    th = 1.1
    lam = np.exp(1j * th)
    g20, g11, g02, g21 = 0.3 - 0.2j, 0.1 + 0.4j, -0.5 + 0.1j, -0.4 + 0.7j

    def f(x, p):
        z = x[0] + 1j * x[1]
        zb = jnp.conj(z)
        w = lam * (1 + p) * z + g20 / 2 * z**2 + g11 * z * zb + g02 / 2 * zb**2 + g21 / 2 * z**2 * zb
        return jnp.stack([jnp.real(w), jnp.imag(w)])

    br = B.continuation(B.map_problem(f, [0.0, 0.0], -0.05), B.ContinuationPar(ds=0.01, p_max=0.05, max_steps=30))
    sp = br.specials("neimark-sacker")[0]
    expected = (np.real(np.exp(-1j * th) * g21) / 2
                - np.real((1 - 2 * lam) * np.conj(lam) ** 2 / (1 - lam) * g20 * g11) / 2
                - abs(g11) ** 2 / 2 - abs(g02) ** 2 / 4)
    assert abs(sp.p) < 1e-10
    assert sp.angle == pytest.approx(th, abs=1e-10)
    assert sp.coefficient == pytest.approx(2 * expected, rel=1e-8)


def test_delayed_logistic_neimark_sacker(logistic_branch):
    ns = logistic_branch.specials("neimark-sacker")
    assert len(ns) == 1
    sp = ns[0]
    assert abs(sp.p - 2.0) < 1e-10
    assert np.allclose(np.sort_complex(sp.multipliers), np.sort_complex(np.exp([1j * np.pi / 3, -1j * np.pi / 3])),
                       atol=1e-9)
    assert sp.angle == pytest.approx(np.pi / 3, abs=1e-10)
    assert sp.strong_resonance is None  # 1:6, not a strong resonance
    assert sp.criticality == "supercritical"
    # stable before, unstable after (points of the branch)
    pts = logistic_branch.points
    assert pts.stable[pts.p < 1.99].all() and not pts.stable[pts.p > 2.01].any()


def test_invariant_circle_radius_grows_like_sqrt_by_simulation():
    dr = np.array([4e-3, 8e-3, 1.6e-2, 3.2e-2])
    x_star = 1 - 1 / (2 + dr)
    run = jax.jit(jax.vmap(lambda r, xs: _iterate(delayed_logistic, jnp.stack([xs + 1e-3, xs]), r, 30000)[-3000:]))
    tail = np.asarray(run(2 + dr, x_star))
    radius = np.max(np.abs(tail[:, :, 0] - x_star[:, None]), axis=1)
    slope = np.polyfit(np.log(dr), np.log(radius), 1)[0]
    assert abs(slope - 0.5) < 0.05


def test_fold_and_existence_on_user_maps():
    # x' = x^2 + p: folds at p = 1/4 (x = 1/2), multiplier +1, a = <p, B(q,q)>/2 = 1.
    br = B.continuation(B.map_problem(lambda x, p: x**2 + p, [0.0], 0.0),
                        B.ContinuationPar(ds=0.01, ds_max=0.05, max_steps=80, p_min=-0.5))
    fold = br.specials("fold")[0]
    assert fold.p == pytest.approx(0.25, abs=1e-10) and fold.x[0] == pytest.approx(0.5, abs=1e-5)
    assert fold.coefficient == pytest.approx(1.0, rel=1e-8)
    # x' = x / 2 + p is admissible while x' < 1: the branch x = 2 p ends at p = 1/2.
    reason = lambda x, p: jnp.where(x[0] / 2 + p < 1.0, Reason.OK, Reason.NOT_LEAVING)  # noqa: E731
    br = B.continuation(B.map_problem(lambda x, p: x / 2 + p, [0.0], 0.0, reason=reason),
                        B.ContinuationPar(ds=0.05, ds_max=0.1, max_steps=80))
    ex = br.specials("existence")[0]
    assert br.stop == "existence" and ex.reason == Reason.NOT_LEAVING
    assert ex.p == pytest.approx(0.5, abs=1e-10)


def test_pitchfork_branch_point_and_switch():
    # x' = (1 + p) x - x^3: the branch x = 0 meets x = +/- sqrt(p) at p = 0 (a branch point).
    br = B.continuation(B.map_problem(lambda x, p: (1 + p) * x - x**3, [0.0], -0.2),
                        B.ContinuationPar(ds=0.02, ds_max=0.05, p_max=0.2, max_steps=40))
    bps = br.specials("branch-point")
    assert len(bps) == 1 and abs(bps[0].p) < 1e-10
    cross = B.switch_branch_point(br, br.special_points.index(bps[0]),
                                  B.ContinuationPar(ds=0.01, ds_max=0.05, p_max=0.2, max_steps=15))
    x, p = cross.points.x[:, 0], cross.points.p
    assert np.allclose(x**2, p, atol=1e-10) and (x > 0).any() and (x < 0).any()


# ----------------------------------------------------------------------------------------
# The rotational (1, 1) family: a transcritical exchange at the multiplier +1 (theta 30, e 0.5)
# ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rotational_bp():
    import wedgejax

    fam = jax.jit(lambda A: wedgejax.rotational_orbit(1, 1, 30 * DEG, 0.5, A))
    pr = B.orbit_problem(fam(7.2 * DEG), "amplitude", tie_offsets=True, family=fam)
    opts = B.ContinuationPar(ds=0.01, ds_max=0.03, p_min=7.03 * DEG, p_max=7.3 * DEG, max_steps=40)
    br = B.continuation(pr, opts, direction=-1)
    i = [s.type for s in br.special_points].index("branch-point")
    cross = B.switch_branch_point(br, i, opts._replace(ds=0.003, p_min=7.0 * DEG, p_max=7.08 * DEG,
                                                       max_steps=8))
    # Its criticality needs third derivatives of the wedge map (a long compile): the normal forms are
    # checked on the maps above; here the location.
    up = B.continuation(pr, opts._replace(p_max=8.25 * DEG, max_steps=60, normal_forms=False), direction=1)
    return fam, br, br.special_points[i], cross, up


def _closed_form_unit_crossing(fam):
    # det(J - I) of the closed form's exact Jacobian (wedgejax.multipliers), bisected in A.
    from wedgejax.multipliers import jacobian

    det = jax.jit(lambda A: jnp.linalg.det(jacobian(fam(A)) - jnp.eye(4)))
    lo, hi = 7.03 * DEG, 7.045 * DEG
    f_lo = float(det(lo))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.sign(float(det(mid))) == np.sign(f_lo):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_rotational_branch_point_location_and_type(rotational_bp):
    fam, br, bp, _, _ = rotational_bp
    assert bp.type == "branch-point"
    assert abs(bp.p - _closed_form_unit_crossing(fam)) < 1e-10
    assert bp.p / DEG == pytest.approx(7.0373, abs=1e-4)
    assert not br.specials("fold")  # the branch does not turn there (it turns at A_min = 7.0197 deg)
    assert np.min(np.abs(bp.multipliers - 1.0)) < 1e-8


def test_rotational_crossing_branch_exchanges_stability(rotational_bp, fd_jacobian):
    import wedgejax
    from wedgejax.orbits import orbit_residual

    fam, br, bp, cross, _ = rotational_bp
    x, p, stable = cross.points.x, cross.points.p, cross.points.stable
    assert np.max(np.abs(x[:, 0])) > 1e-3  # V_r != 0 off the branch point
    below, above = p < bp.p - 1e-6, p > bp.p + 1e-6
    assert below.any() and above.any()
    # The crossing branch is stable on one side, unstable on the other; the symmetric orbit the reverse.
    assert stable[below].all() != stable[above].all()
    assert stable[below].all() == (not stable[above].any())
    analyse = jax.jit(lambda A: wedgejax.analyse("rotational", 1, 1, 30 * DEG, 0.5, A).stability)
    sym = lambda A: bool(analyse(A) == 0)  # noqa: E731
    assert sym(bp.p - 0.01 * DEG) == stable[above].all() and sym(bp.p + 0.01 * DEG) == stable[below].all()
    # Each point is a fixed point of the map at the paper's drive at that amplitude (independent
    # residual, wedgejax.orbits), and its multipliers match a finite-difference Jacobian.
    j = int(np.argmax(np.abs(x[:, 0])))
    params = fam(p[j]).params
    res = orbit_residual(jnp.asarray(x[j]), params, 1, tie_offsets=False)
    assert np.max(np.abs(np.asarray(res))) < 1e-9
    from wedgejax.models import iterate

    step = jax.jit(lambda y: iterate(wedgejax.State.from_vector(y), params, 1)[0].vector())

    def f(y):
        return np.asarray(step(jnp.asarray(y)))

    lam_fd = np.linalg.eigvals(fd_jacobian(f, x[j]))
    assert np.allclose(np.sort(np.abs(lam_fd)), np.sort(np.abs(cross.points.multipliers[j])), atol=1e-6)


def test_orbits_verb_finds_the_closed_form_and_the_crossing_orbit(capsys):
    import argparse
    import json

    import wedgejax
    from wedgejax import cli_branch
    from wedgejax.orbits import orbit_residual

    parser = argparse.ArgumentParser()
    cli_branch.register(parser.add_subparsers())
    args = parser.parse_args(["orbits", "--model", "rotational", "--theta", "30", "--e", "0.5",
                              "--amplitude", "7.2", "--json"])
    assert args.func(args) == 0
    found = json.loads(capsys.readouterr().out)["orbits"]
    closed = wedgejax.rotational_orbit(1, 1, 30 * DEG, 0.5, 7.2 * DEG)
    first = found[0]
    assert first["found_by"] == "closed form" and first["stability"] == "stable"
    assert np.allclose(first["state"], np.asarray(closed.state.vector()), atol=1e-9)
    others = [o for o in found[1:] if abs(o["state"][0]) > 1e-3]
    assert others  # the V_r != 0 orbit of the transcritical exchange, unstable above A* = 7.0373 deg
    res = jax.jit(lambda x: orbit_residual(x, closed.params, 1, tie_offsets=False))
    for o in found:
        assert np.max(np.abs(np.asarray(res(jnp.asarray(o["state"]))))) < 1e-9
    assert any(o["stability"] == "unstable" for o in others)


def test_rotational_neimark_sacker_against_the_closed_form(rotational_bp):
    # The paper's orbit loses stability where its closed-form spectral radius reaches 1 (bisected).
    import wedgejax

    fam, _, _, _, up = rotational_bp
    ns = up.specials("neimark-sacker")
    assert len(ns) == 1
    radius = jax.jit(lambda A: wedgejax.analyse("rotational", 1, 1, 30 * DEG, 0.5, A).spectral_radius)
    lo, hi = 8.0 * DEG, 8.3 * DEG
    for _ in range(55):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(radius(mid)) < 1.0 else (lo, mid)
    assert abs(ns[0].p - 0.5 * (lo + hi)) < 1e-10
    lam = np.asarray(wedgejax.analyse("rotational", 1, 1, 30 * DEG, 0.5, ns[0].p).multipliers)
    assert np.allclose(np.sort_complex(lam), np.sort_complex(ns[0].multipliers), atol=1e-8)
    assert ns[0].angle == pytest.approx(np.max(np.abs(np.angle(lam[np.abs(np.abs(lam) - 1) < 1e-8]))), abs=1e-8)


def test_strong_resonance_is_flagged():
    # z -> i (1 + p) z + z^2 zb: a Neimark-Sacker point at p = 0 with angle pi/2 (1:4).
    def f(x, p):
        z = x[0] + 1j * x[1]
        w = 1j * (1 + p) * z + z**2 * jnp.conj(z)
        return jnp.stack([jnp.real(w), jnp.imag(w)])

    br = B.continuation(B.map_problem(f, [0.0, 0.0], -0.05),
                        B.ContinuationPar(ds=0.01, p_max=0.05, max_steps=30, normal_forms=False))
    sp = br.specials("neimark-sacker")[0]
    assert abs(sp.p) < 1e-10 and sp.strong_resonance == 4
