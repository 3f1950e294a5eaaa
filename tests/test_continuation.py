"""Traced boundaries in a plane: agreement with a dense sweep, the closed-form existence limit,
and codimension-two points checked on the multipliers (the core's root finder)."""

import numpy as np
import pytest

from wedgejax import boundary as B
from wedgejax.continuation import _distance_to_polyline, trace_plane, trace_planes
from wedgejax.orbits import rotational_minimum_amplitude

DEG = np.pi / 180.0
X_RANGE, Y_RANGE = (5 * DEG, 60 * DEG), (1 * DEG, 40 * DEG)
LO = np.array([X_RANGE[0], Y_RANGE[0]])
SPAN = np.array([X_RANGE[1] - X_RANGE[0], Y_RANGE[1] - Y_RANGE[0]])


@pytest.fixture(scope="module")
def traced():
    return trace_plane("rotational", 1, 1, x="theta", x_range=X_RANGE, y="amplitude", y_range=Y_RANGE,
                       fixed={"e": 0.5}, coarse=(12, 12))


@pytest.fixture(scope="module")
def sweep():
    """A dense sweep of the stability class (the core's Schur-Cohn test), 150 x 150."""
    n = 150
    grid = np.stack(np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij"), -1)
    cls, _ = core((LO + grid * SPAN).reshape(-1, 2))
    return grid, cls.reshape(n, n)


def core(points, e=0.5, theta=None):
    """Return the core's ``(stability, multipliers)`` (family.analyse) at points (N, 2): [theta, A],
    or [e, A] when ``theta`` is given, through the already compiled scan kernel."""
    if theta is None:
        frame = B.plane_frame("theta", "amplitude", (0.0, 0.0), (1.0, 1.0), B.make_point(e=e))
    else:
        frame = B.plane_frame("e", "amplitude", (0.0, 0.0), (1.0, 1.0), B.make_point(theta=theta))
    _, _, cls, lam = B.evaluate("rotational", 1, 1, frame, np.asarray(points, dtype=float).reshape(-1, 2))
    return cls, lam


def multipliers(points):
    return core(points)[1]


def test_traced_curves_follow_the_contour_of_a_dense_sweep(traced, sweep):
    """Every change of the stable set between sweep neighbours is within one cell of a traced curve."""
    grid, cls = sweep
    stable = cls == 0
    mids = []
    for a, b in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                 ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
        change = stable[a] != stable[b]
        mids.append(0.5 * (grid[a][change] + grid[b][change]))
    mids = np.concatenate(mids)
    assert mids.shape[0] > 50
    lines = [(c.points - LO) / SPAN for c in traced.curves if c.type != "existence"]
    distance = np.min([_distance_to_polyline(mids, line) for line in lines], axis=0)
    cell = 1.0 / (grid.shape[0] - 1)
    assert np.max(distance) < cell


def test_traced_points_lie_on_their_bifurcation(traced):
    """At the points of each curve a multiplier is at 1, -1, or a complex pair on the unit circle."""
    kinds = {c.type for c in traced.curves}
    assert {"fold", "flip", "neimark-sacker", "existence"} <= kinds
    curves = [c for c in traced.curves if c.type != "existence"]
    every = multipliers(np.concatenate([c.points for c in curves]))
    offsets = np.cumsum([0] + [len(c.points) for c in curves])
    for i, c in enumerate(curves):
        lam = every[offsets[i] : offsets[i + 1]]
        if c.type == "fold":
            err = np.min(np.abs(lam - 1.0), -1)
        elif c.type == "flip":
            err = np.min(np.abs(lam + 1.0), -1)
        else:
            err = np.min(np.where(np.abs(lam.imag) > 1e-6, np.abs(np.abs(lam) - 1.0), np.inf), -1)
        assert np.max(err) < 1e-7, c.type


def test_existence_curve_is_the_minimum_amplitude(traced):
    curves = [c for c in traced.curves if c.type == "existence"]
    assert len(curves) == 1
    theta, amp = curves[0].points.T
    np.testing.assert_allclose(amp, rotational_minimum_amplitude(1, theta, 0.5), rtol=1e-10)
    assert theta.min() == pytest.approx(X_RANGE[0]) or amp.min() == pytest.approx(Y_RANGE[0])


def test_codimension_two_points(traced):
    types = {c["type"]: np.asarray(c["point"]) for c in traced.codim2}
    assert "fold-flip" in types and "resonance 1:4" in types
    lam = multipliers([types["fold-flip"]])[0]
    assert np.min(np.abs(lam - 1.0)) < 1e-8 and np.min(np.abs(lam + 1.0)) < 1e-8
    lam = multipliers([types["resonance 1:4"]])[0]
    assert np.min(np.abs(lam - 1j)) < 1e-8  # a pair at +-i: a quarter turn per period
    # Curves end at the codimension-two points they meet (and go on past them as new curves).
    ends = np.concatenate([[c.points[0], c.points[-1]] for c in traced.curves if "codim2" in c.stop_reasons])
    for point in types.values():
        assert np.min(np.linalg.norm(ends - point, axis=-1)) < 1e-12


def test_square_wedge_plane_has_no_spurious_resonances():
    """In (e, A) at theta = 45 deg the Neimark-Sacker pair sits at +-i everywhere (Fig. 8 plane):
    a degenerate 1:4 line, not a string of codimension-two points."""
    res = trace_plane("rotational", 1, 1, x="e", x_range=(0.05, 0.9), y="amplitude", y_range=(1 * DEG, 40 * DEG),
                      fixed={"theta": np.pi / 4}, coarse=(8, 8))
    ns = [c for c in res.curves if c.type == "neimark-sacker"]
    assert ns and not res.codim2
    lam = core(ns[0].points, theta=np.pi / 4)[1]
    assert np.max(np.min(np.abs(lam - 1j), -1)) < 1e-7


def test_plane_without_boundaries_is_empty():
    res = trace_plane("rotational", 1, 1, x="theta", x_range=(30 * DEG, 40 * DEG), y="amplitude",
                      y_range=(0.1 * DEG, 0.5 * DEG), fixed={"e": 0.5}, coarse=(4, 4))
    assert res.curves == [] and res.codim2 == []


def test_bad_planes_raise():
    with pytest.raises(ValueError):
        trace_plane("rotational", 1, 1, x="theta", y="theta", fixed={"e": 0.5})
    with pytest.raises(ValueError):
        trace_plane("rotational", 1, 1, x="theta", y="amplitude", fixed={"theta": 0.5})
    with pytest.raises(ValueError):
        trace_plane("rotational", 1, 1, x="theta", x_range=(1.0, 0.5), y="amplitude", fixed={"e": 0.5})


def test_cli_trace_writes_curves_in_degrees(tmp_path, capsys, traced):
    import json

    from wedgejax.cli import main

    out = tmp_path / "curves.json"
    code = main(["trace", "--model", "rotational", "--n", "1", "--m", "1", "--e", "0.5", "--x", "theta", "--x-range",
                 "5:60", "--y", "amplitude", "--y-range", "1:40", "--coarse", "12x12", "--out", str(out)])
    assert code == 0 and "curves traced" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["x"] == {"name": "theta", "unit": "deg", "range": [5.0, 60.0]}
    assert sorted(c["type"] for c in data["curves"]) == sorted(c.type for c in traced.curves)
    for c, ref in zip(data["curves"], traced.curves):
        np.testing.assert_allclose(c["points"], np.rad2deg(ref.points), rtol=1e-9)
    resonance = [c for c in data["codim2"] if c["type"] == "resonance 1:4"][0]
    assert resonance["point"][0] == pytest.approx(45.0, abs=1e-8)


@pytest.mark.parametrize("argv, message", [
    (("--x", "theta", "--y", "theta"), "two different"),
    (("--x", "e", "--x-range", "0:1.5"), "e = 1.5"),
    (("--coarse", "12by12"), "NXxNY"),
    (("--out", "/no/such/dir/c.json", "--x-range", "30:40", "--y-range", "0.1:0.5", "--coarse", "4x4"),
     "does not exist"),
])
def test_cli_trace_bad_input(capsys, argv, message):
    from wedgejax.cli import main

    code = main(["trace", *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err


PLANES_KW = dict(x="theta", x_range=X_RANGE, y="amplitude", y_range=Y_RANGE, coarse=(12, 12))


@pytest.fixture(scope="module")
def together():
    """The planes e = 0.5 and e = 0.8 traced together (trace_planes)."""
    return trace_planes("rotational", 1, 1, fixed=[{"e": 0.5}, {"e": 0.8}], **PLANES_KW)


def test_planes_traced_together_are_the_planes_traced_alone(traced, together):
    """trace_planes (one kernel call per step for all planes, a frame per point) finds each plane's curves.

    The reference for e = 0.5 is the module's plane traced alone; e = 0.8 is traced alone here.
    The curves agree in type and stop reasons, and each point of one lies on the other's polyline
    to 1e-12 of the plane (a curve can take one more corrector step beside another plane's).
    """
    kw = PLANES_KW
    alone = [traced, trace_plane("rotational", 1, 1, fixed={"e": 0.8}, **kw)]
    assert len(together) == 2
    for a, b in zip(alone, together):
        assert len(a.curves) == len(b.curves) > 0
        assert [c["type"] for c in a.codim2] == [c["type"] for c in b.codim2]
        for ca, cb in zip(a.curves, b.curves):
            assert (ca.type, ca.stop_reasons) == (cb.type, cb.stop_reasons)
            ua, ub = (ca.points - LO) / SPAN, (cb.points - LO) / SPAN
            assert np.max(_distance_to_polyline(ub, ua)) < 1e-12
            assert np.max(_distance_to_polyline(ua, ub)) < 1e-12
    assert trace_planes("rotational", 1, 1, fixed=[], **kw) == []
    with pytest.raises(ValueError, match="fixed"):
        trace_planes("rotational", 1, 1, fixed=[{"e": 0.5}, {"theta": 0.5}], **kw)


def test_cli_trace_of_several_planes_reports_each_plane(tmp_path, capsys, together):
    """``wedgejax trace --e 0.5,0.8``: {"planes": [...]}, each the single-plane report of trace_planes' plane."""
    import json

    from wedgejax.cli import main

    out = tmp_path / "planes.json"
    code = main(["trace", "--e", "0.5,0.8", "--x-range", "5:60", "--y-range", "1:40", "--coarse", "12x12",
                 "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "at e = 0.5" in text and "at e = 0.8" in text
    data = json.loads(out.read_text())
    assert [p["parameters"]["e"] for p in data["planes"]] == [0.5, 0.8]
    for plane, ref in zip(data["planes"], together):
        assert plane["x"] == {"name": "theta", "unit": "deg", "range": [5.0, 60.0]}
        assert [c["type"] for c in plane["curves"]] == [c.type for c in ref.curves]
        for c, r in zip(plane["curves"], ref.curves):
            np.testing.assert_allclose(c["points"], np.rad2deg(r.points), rtol=1e-9)
        assert [c["type"] for c in plane["codim2"]] == [c["type"] for c in ref.codim2]
    # One value keeps the single-plane report; a bad value among several is named.
    assert main(["trace", "--e", "0.5,1.5", "--coarse", "4x4"]) == 2
    assert "e = 1.5" in capsys.readouterr().err


def test_singular_newton_rows_fail_alone():
    """A singular 2 x 2 system of the codimension-two Newton (found by the hostile CLI test, --n 3 on a
    3 x 3 seeding grid, where numpy.linalg.solve raised for the whole batch) is a NaN step of its row."""
    from wedgejax.continuation import _solve_rows

    a = np.array([[[2.0, 1.0], [1.0, 3.0]], [[1.0, 2.0], [2.0, 4.0]], [[np.nan, 0.0], [0.0, 1.0]],
                  [[0.0, 1.0], [1.0, 0.0]]])
    r = np.array([[1.0, 2.0], [1.0, 1.0], [1.0, 1.0], [3.0, 4.0]])
    dx = _solve_rows(a, r)
    np.testing.assert_allclose(dx[0], [0.2, 0.6], rtol=1e-15)  # (3 - 2, 4 - 1) / 5
    np.testing.assert_array_equal(dx[3], [4.0, 3.0])
    assert np.all(np.isnan(dx[1])) and np.all(np.isnan(dx[2]))
    assert _solve_rows(np.zeros((0, 2, 2)), np.zeros((0, 2))).shape == (0, 2)


def test_resonance_monitor_is_nan_without_a_warning_where_the_orbit_is_missing():
    """A missing orbit (NaN polynomial) or p'(w) = 0 gives a NaN monitor and no RuntimeWarning for the user."""
    import warnings

    from wedgejax.continuation import _resonance

    # Rows: z^2 + 1 (the pair +-i: G = 0 at angle pi/2), a missing orbit, and the pair at angle
    # phi = pi/2 - 0.01, where G is about sin(pi/2 - phi) = sin(0.01) (the monitor's design).
    phi = np.pi / 2 - 0.01
    poly = np.array([[1.0, 0.0, 1.0], [np.nan, np.nan, np.nan], [1.0, -2.0 * np.cos(phi), 1.0]])
    dpoly = np.zeros((3, 3, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g, dg = _resonance(poly, dpoly, np.pi / 2)
    assert g[0] == pytest.approx(0.0, abs=1e-15) and np.isnan(g[1]) and np.all(np.isfinite(dg[[0, 2]]))
    assert g[2] == pytest.approx(np.sin(0.01), rel=1e-3)
