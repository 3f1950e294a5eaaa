"""Boundaries along a path: test functions, typed location to 1e-10, implicit derivatives.

Independent references: polynomials built from known roots (numpy), the closed-form minimum
amplitude (58), the core's Schur-Cohn classification and root finder (bisection on the
stability class), dense scans, and finite differences of re-located boundaries.
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import wedgejax
from wedgejax import boundary as B
from wedgejax.orbits import rotational_minimum_amplitude

DEG = np.pi / 180.0
THETA, E = 30.0 * DEG, 0.5


def poly_from_roots(roots):
    return np.real(np.poly(roots))


@pytest.fixture(scope="module")
def report():
    return B.find_boundaries("rotational", 1, 1, theta=THETA, e=E, lo=0.5 * DEG, hi=30.0 * DEG)


def core(theta, e, amplitude):
    """Return the core's ``(stability, multipliers)`` (family.analyse: Schur-Cohn test, root finder)
    at arrays of points, through the already compiled scan kernel (identity frame u = (theta, A))."""
    theta, e, amplitude = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float))
                                                for v in (theta, e, amplitude)))
    out = []
    for e_value in np.unique(e):
        frame = B.plane_frame("theta", "amplitude", (0.0, 0.0), (1.0, 1.0), B.make_point(e=e_value))
        sel = e == e_value
        _, _, cls, lam = B.evaluate("rotational", 1, 1, frame, np.stack([theta[sel], amplitude[sel]], -1))
        out.append((sel, cls, lam))
    cls = np.zeros(theta.shape, dtype=int)
    lam = np.zeros(theta.shape + (4,), dtype=complex)
    for sel, c, mu in out:
        cls[sel], lam[sel] = c, mu
    return cls, lam


def stability_class(theta, e, amplitude):
    return int(core(theta, e, amplitude)[0][0])


def bisect_class_change(a, b, iterations=80):
    """Independent location of a stability change in A: bisection on the core's Schur-Cohn class."""
    ca = stability_class(THETA, E, a)
    for _ in range(iterations):
        c = 0.5 * (a + b)
        if stability_class(THETA, E, c) == ca:
            a = c
        else:
            b = c
    return 0.5 * (a + b)


# ----------------------------------------------------------------------------------------
# Test functions from the characteristic polynomial.
# ----------------------------------------------------------------------------------------


ROOT_SETS = [
    [0.3 + 0.8j, 0.3 - 0.8j],
    [0.5, -0.7, 0.2],
    [0.4 + 0.7j, 0.4 - 0.7j, -0.3 + 1.1j, -0.3 - 1.1j],
    [1.2, 0.3 + 0.6j, 0.3 - 0.6j, -0.9],
    [0.1, 0.2 + 0.9j, 0.2 - 0.9j, -1.3, 0.6],
]


@pytest.mark.parametrize("roots", ROOT_SETS)
def test_margins_are_products_over_the_roots(roots):
    poly = jnp.asarray(poly_from_roots(roots))
    r = np.asarray(roots, dtype=complex)
    pairs = [1 - r[i] * r[j] for i, j in itertools.combinations(range(len(r)), 2)]
    assert float(B.fold_margin(poly)) == pytest.approx(np.prod(1 - r).real, rel=1e-12, abs=1e-14)
    assert float(B.flip_margin(poly)) == pytest.approx(np.prod(1 + r).real, rel=1e-12, abs=1e-14)
    assert float(B.neimark_sacker_margin(poly)) == pytest.approx(np.prod(pairs).real, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("roots", ROOT_SETS[2:])
def test_schur_cohn_inner_equals_the_second_compound(roots):
    """Two derivations of the Neimark-Sacker test: Jury's inner determinant and det(I - J ^ J)."""
    poly = jnp.asarray(poly_from_roots(roots))
    compound = np.asarray(B.second_compound(B.companion(poly)))
    # The compound's eigenvalues are the pairwise products (numpy's eigen-solver as referee).
    r = np.asarray(roots, dtype=complex)
    products = np.array([r[i] * r[j] for i, j in itertools.combinations(range(len(r)), 2)])
    eig = np.linalg.eigvals(compound)
    assert np.max(np.min(np.abs(eig[:, None] - products[None, :]), axis=0)) < 1e-10
    assert np.max(np.min(np.abs(eig[:, None] - products[None, :]), axis=1)) < 1e-10
    direct = np.linalg.det(np.eye(compound.shape[0]) - compound)
    assert float(B.neimark_sacker_margin(poly)) == pytest.approx(direct, rel=1e-10)


def test_margins_vanish_exactly_on_their_boundaries():
    on_circle = [np.exp(0.9j), np.exp(-0.9j), 0.3, -0.5]
    at_one, at_minus_one = [1.0, 0.2, 0.4 + 0.3j, 0.4 - 0.3j], [-1.0, 0.2, 0.4 + 0.3j, 0.4 - 0.3j]
    mg = np.asarray(B.stability_margins(jnp.asarray(np.stack([poly_from_roots(r) for r in
                                                              (on_circle, at_one, at_minus_one)]))))
    assert abs(mg[0, 2]) < 1e-14 and abs(mg[1, 0]) < 1e-14 and abs(mg[2, 1]) < 1e-14
    # ... and the other margins do not: each test function is specific to its bifurcation.
    assert min(abs(mg[0, 0]), abs(mg[0, 1]), abs(mg[1, 1]), abs(mg[2, 0])) > 0.1
    # Stable polynomials have all three margins positive.
    stable = B.stability_margins(jnp.asarray(poly_from_roots([0.9j, -0.9j, 0.5, -0.95])))
    assert np.all(np.asarray(stable) > 0)


def test_critical_pair_tells_a_complex_pair_from_a_neutral_saddle():
    q, prod = B.critical_pair(jnp.asarray([[np.exp(1.1j), np.exp(-1.1j), 0.3, 0.2],
                                            [2.0, 0.5, 0.3 + 0.1j, 0.3 - 0.1j]], dtype=complex))
    np.testing.assert_allclose(np.asarray(prod), [1.0, 1.0], atol=1e-14)
    assert float(q[0]) == pytest.approx(2 * np.cos(1.1), rel=1e-14)
    assert float(q[1]) == pytest.approx(2.5, rel=1e-14)  # |q| > 2: real reciprocal pair


# ----------------------------------------------------------------------------------------
# The path search.
# ----------------------------------------------------------------------------------------


def test_rotational_period_one_at_30_degrees(report):
    """Stable on an interval around 7.0-8.2 deg, from a branch point to a Neimark-Sacker point.

    The lower end is a multiplier +1 on a family that exists on both sides (it does not turn): a
    branch point, where the asymmetric orbit of tests/test_branch.py crosses and takes over.
    """
    types = [b.type for b in report.boundaries]
    assert types == ["existence", "branch-point", "neimark-sacker"]
    a_min = float(rotational_minimum_amplitude(1, THETA, E))
    assert report.boundaries[0].value == pytest.approx(a_min, rel=1e-12)  # (58)
    assert a_min / DEG == pytest.approx(7.0197, abs=1e-4)
    assert len(report.intervals) == 1
    low, high = np.asarray(report.intervals[0]) / DEG
    assert 7.0197 < low < 7.1 and 8.1 < high < 8.25
    assert [b.stability_below for b in report.boundaries] == ["none", "unstable", "stable"]
    assert [b.stability_above for b in report.boundaries] == ["unstable", "stable", "unstable"]


def test_boundaries_agree_with_bisection_on_the_schur_cohn_class(report):
    """Relative accuracy 1e-13 against an independent locator (the core's class, bisected to rounding).

    This is the one accuracy figure the README, ``wedgejax boundary --help`` and docs/boundaries.md
    state for located boundaries.
    """
    for b in report.boundaries[1:]:
        ref = bisect_class_change(b.value * (1 - 1e-4), b.value * (1 + 1e-4))
        assert abs(b.value - ref) <= 1e-13 * ref


def test_multipliers_cross_where_the_type_says(report):
    fold, ns = report.boundaries[1], report.boundaries[2]
    lam = core(THETA, E, fold.value)[1][0]
    assert np.min(np.abs(lam - 1.0)) < 1e-9
    lam = core(THETA, E, ns.value)[1][0]
    on = lam[np.argmin(np.abs(np.abs(lam) - 1.0))]
    assert abs(abs(on) - 1.0) < 1e-9 and abs(on.imag) > 0.1
    # Newton on the flip margin would not find this point: it is far from zero there.
    _, mg, _, _ = B.evaluate("rotational", 1, 1, B.path_frame("amplitude", B.make_point(THETA, E)), [[ns.value, 0.0]])
    assert abs(float(mg[0, B.FLIP])) > 0.5


def test_narrow_sliver_above_the_minimum_amplitude_is_found():
    """At e = 0 and theta = 5 deg the stable interval is ~6e-5 of A wide, ~1e-5 above A_min."""
    theta, e = 5.0 * DEG, 0.0
    rep = B.find_boundaries("rotational", 1, 1, theta=theta, e=e, lo=0.5 * DEG, hi=30.0 * DEG)
    a_min = float(rotational_minimum_amplitude(1, theta, e))
    assert len(rep.intervals) == 1
    low, high = rep.intervals[0]
    assert (high - low) / a_min < 1e-3
    # A dense logarithmic scan with the core's classification sees stability only inside.
    amps = a_min * (1 + np.geomspace(1e-8, 1e-2, 4000))
    cls = core(theta, e, amps)[0]
    stable = amps[cls == 0]
    assert stable.size > 10
    assert low <= stable.min() and stable.max() <= high
    assert stable.min() - low < 0.01 * (high - low) and high - stable.max() < 0.01 * (high - low)


def test_path_without_a_boundary_is_an_empty_answer():
    rep = B.find_boundaries("rotational", 1, 1, theta=THETA, e=E, lo=10.0 * DEG, hi=20.0 * DEG)
    assert rep.boundaries == [] and rep.intervals == []
    assert stability_class(THETA, E, 15.0 * DEG) == wedgejax.Stability.UNSTABLE


def test_path_inside_the_stable_region_is_one_interval():
    rep = B.find_boundaries("rotational", 1, 1, theta=THETA, e=E, lo=7.5 * DEG, hi=8.0 * DEG, samples=64)
    assert rep.boundaries == []
    assert rep.intervals == [(7.5 * DEG, 8.0 * DEG)]
    assert stability_class(THETA, E, 7.75 * DEG) == wedgejax.Stability.STABLE


def test_path_in_theta_matches_a_dense_scan():
    """Along theta at e = 0, A = 20 deg: the class changes of a dense scan are the reported boundaries."""
    amp = 20.0 * DEG
    rep = B.find_boundaries("rotational", 1, 1, e=0.0, amplitude=amp, param="theta", lo=10 * DEG, hi=45 * DEG,
                            samples=256)
    thetas = np.linspace(10 * DEG, 45 * DEG, 3001)
    cls = core(thetas, 0.0, amp)[0]
    changes = 0.5 * (thetas[1:] + thetas[:-1])[cls[1:] != cls[:-1]]
    step = thetas[1] - thetas[0]
    switching = np.array([b.value for b in rep.boundaries if b.stability_below != b.stability_above])
    assert changes.size > 0 and changes.size == switching.size
    np.testing.assert_allclose(np.sort(switching), changes, atol=step)
    # The class reported on each side is the scan's class there.
    for b in rep.boundaries:
        i = np.searchsorted(thetas, b.value)
        if 2 <= i < thetas.size - 2 and b.stability_below != b.stability_above:
            assert wedgejax.multipliers.LABELS[cls[i - 2]] == b.stability_below
            assert wedgejax.multipliers.LABELS[cls[i + 1]] == b.stability_above


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        B.find_boundaries("rotational", 1, 1, theta=THETA, lo=0.1, hi=0.2)  # e missing
    with pytest.raises(ValueError):
        B.find_boundaries("rotational", 1, 1, theta=THETA, e=E, lo=0.2, hi=0.1)
    with pytest.raises(ValueError):
        B.find_boundaries("rotational", 1, 1, theta=THETA, e=E, param="omega", lo=0.1, hi=0.2)


# ----------------------------------------------------------------------------------------
# Implicit differentiation.
# ----------------------------------------------------------------------------------------


def relocated(boundary, **changes):
    """Re-locate a boundary with one parameter moved (an independent search, no derivatives)."""
    params = {"theta": THETA, "e": E}
    params.update(changes)
    v = boundary.value
    rep = B.find_boundaries("rotational", 1, 1, lo=v * 0.98, hi=v * 1.02, samples=64, **params)
    return [b.value for b in rep.boundaries if b.type == boundary.type][0]


@pytest.mark.parametrize("index", [1, 2])
def test_implicit_gradient_matches_finite_differences(report, index):
    b = report.boundaries[index]
    grad = B.boundary_gradient("rotational", 1, 1, b, B.make_point(THETA, E, 0.0))
    h = 1e-5
    fd_e = (relocated(b, e=E + h) - relocated(b, e=E - h)) / (2 * h)
    fd_theta = (relocated(b, theta=THETA + h) - relocated(b, theta=THETA - h)) / (2 * h)
    assert grad["e"] == pytest.approx(fd_e, rel=1e-6)
    assert grad["theta"] == pytest.approx(fd_theta, rel=1e-6)


def test_existence_gradient_is_that_of_the_closed_form(report):
    b = report.boundaries[0]
    grad = B.boundary_gradient("rotational", 1, 1, b, B.make_point(THETA, E, 0.0))
    # (58): A_min = (1 - e)/(1 + e) 2 tan(theta) / pi.
    assert grad["e"] == pytest.approx(-4.0 * np.tan(THETA) / (np.pi * (1 + E) ** 2), rel=1e-9)
    assert grad["theta"] == pytest.approx((1 - E) / (1 + E) * 2.0 / (np.pi * np.cos(THETA) ** 2), rel=1e-9)


def test_locate_differentiates_implicitly(report):
    fold = report.boundaries[1]

    def f(e):
        return B.locate("rotational", 1, 1, "fold", "amplitude", fold.value * 1.001, B.make_point(THETA, e, 0.0))

    value, slope = jax.jvp(f, (jnp.asarray(E),), (jnp.asarray(1.0),))
    assert float(value) == pytest.approx(fold.value, rel=1e-12)
    grad = B.boundary_gradient("rotational", 1, 1, fold, B.make_point(THETA, E, 0.0))
    assert float(slope) == pytest.approx(grad["e"], rel=1e-9)


# ----------------------------------------------------------------------------------------
# Command line.
# ----------------------------------------------------------------------------------------


def run_cli(capsys, *argv):
    from wedgejax.cli import main

    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_boundary_json(capsys, report):
    import json

    code, out, _ = run_cli(capsys, "boundary", "--model", "rotational", "--n", "1", "--m", "1", "--theta", "30",
                           "--e", "0.5", "--range", "0.5:30", "--json")
    assert code == 0
    data = json.loads(out)
    np.testing.assert_allclose(data["intervals"], np.rad2deg(report.intervals), rtol=1e-12)
    assert [b["type"] for b in data["boundaries"]] == ["existence", "branch-point", "neimark-sacker"]
    np.testing.assert_allclose([b["amplitude_deg"] for b in data["boundaries"]],
                               [np.rad2deg(b.value) for b in report.boundaries], rtol=1e-12)
    assert data["minimum_amplitude_deg"] == pytest.approx(7.0197, abs=1e-4)
    assert data["parameters"]["theta_deg"] == 30.0 and data["parameters"]["e"] == 0.5


def test_cli_boundary_empty_path_and_text(capsys):
    import json

    code, out, _ = run_cli(capsys, "boundary", "--theta", "30", "--e", "0.5", "--range", "10:20", "--json")
    assert code == 0 and json.loads(out)["boundaries"] == [] and json.loads(out)["intervals"] == []
    code, out, _ = run_cli(capsys, "boundary", "--theta", "30", "--e", "0.5", "--range", "0.5:30")
    assert code == 0 and "branch-point" in out and "stable: [7.037" in out


@pytest.mark.parametrize("argv, message", [
    (("--theta", "95"), "theta = 95"),
    (("--range", "5"), "expected LO:HI"),
    (("--range", "9:3"), "LO < HI"),
    (("--e", "1.5"), "e = 1.5"),
    (("--param", "theta", "--range", "0:40"), "theta = 0"),
    (("--model", "cubic"), "unknown model"),
    (("--samples", "3"), "--samples"),
])
def test_cli_boundary_bad_input(capsys, argv, message):
    code, out, err = run_cli(capsys, "boundary", *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("wedgejax boundary: error:") and message in err
