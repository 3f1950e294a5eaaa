"""Boundaries in bulk (:mod:`wedgejax.boundary_bulk`) against the general route and the sweep's classes.

One bulk call, one ``search_lines`` compilation and one sweep serve most tests (module fixtures):
the machine is shared, and each compilation costs seconds.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from wedgejax import boundary as B
from wedgejax import boundary_bulk as BB
from wedgejax.family import orbit_of
from wedgejax.multipliers import Stability, jacobian
from wedgejax.params import STANDARD_GRAVITY
from wedgejax.sweep import sweep

DEG = np.pi / 180
TWO_PI = 2.0 * np.pi
LO, HI = 0.1 * DEG, 45.0 * DEG
THETA = np.linspace(5.0, 80.0, 6) * DEG  # the lines: A in [LO, HI] at each theta
ES = (0.5, 0.9, 1.0)  # e = 1: conservative (no Neimark-Sacker margin, as boundary.margins_of)
DISSIPATIVE = (0, 1)  # rows of ES with e < 1
TYPE_INDEX = {t: i for i, t in enumerate(B.BOUNDARY_TYPES)}


def point_frame(e):
    """The frame whose coordinates are ``(theta, A)`` themselves at this ``e`` (same shapes as search_lines')."""
    return B.Frame(np.array([0.0, e, 0.0]), np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), np.asarray(TWO_PI),
                   np.asarray(STANDARD_GRAVITY))


@pytest.fixture(scope="module")
def bulk():
    theta = np.broadcast_to(THETA, (len(ES), THETA.size))
    return BB.amplitude_boundaries(theta, np.asarray(ES)[:, None], LO, HI)  # arrays (3, 6, SLOTS)


def line_of(result, i, j):
    """Return ``(A, type, kind)`` of the valid boundaries of line ``j`` of row ``i`` (ascending)."""
    valid = np.asarray(result.valid[i, j])
    return (np.asarray(result.amplitude[i, j])[valid], np.asarray(result.type[i, j])[valid],
            np.asarray(result.kind[i, j])[valid])


@pytest.fixture(scope="module")
def general():
    """``search_lines`` on the same lines, per e: ``[(A, type) per line]`` with find_boundaries' typing rule."""
    out = []
    a = np.stack([THETA, np.full_like(THETA, LO)], -1)
    b = np.stack([THETA, np.full_like(THETA, HI)], -1)
    for e in ES:
        hits = B.search_lines("rotational", 1, 1, point_frame(e), a, b)
        # boundary.find_boundaries: a fold-margin zero between existing points is a branch point.
        types = np.array([TYPE_INDEX["branch-point" if k == B.FOLD else B.MARGINS[k]] for k in hits.kind], int)
        out.append([(hits.point[hits.line == j, 1], types[hits.line == j]) for j in range(THETA.size)])
    return out


def test_agrees_with_search_lines(bulk, general):
    seen = set()
    for i, e in enumerate(ES):
        for j, theta in enumerate(THETA):
            a_bulk, t_bulk, _ = line_of(bulk, i, j)
            a_gen, t_gen = general[i][j]
            where = f"e = {e}, theta = {theta / DEG:.1f} deg"
            assert [B.BOUNDARY_TYPES[t] for t in t_bulk] == [B.BOUNDARY_TYPES[t] for t in t_gen], where
            np.testing.assert_allclose(a_bulk, a_gen, rtol=0, atol=1e-9, err_msg=where)
            seen.update(B.BOUNDARY_TYPES[t] for t in t_bulk)
    # The lines are chosen so that every type the bulk route can give occurs.
    assert seen == {"existence", "branch-point", "flip", "neimark-sacker"}
    assert int(np.sum(np.asarray(bulk.count))) == sum(a.size for row in general for a, _ in row)


def test_classes_of_the_sweep_change_only_at_boundaries(bulk):
    amplitude = np.linspace(LO, HI, 4001)
    atlas = sweep("rotational", 1, 1, THETA, np.asarray(ES), amplitude, state=False, radius=False,
                  progress=False)
    cls = np.asarray(atlas.stability)  # (theta, e, A)
    changes = 0
    for i in DISSIPATIVE:
        for j in range(THETA.size):
            a_bulk = line_of(bulk, i, j)[0]
            for k in np.flatnonzero(cls[j, i, :-1] != cls[j, i, 1:]):
                changes += 1
                inside = (a_bulk >= amplitude[k]) & (a_bulk <= amplitude[k + 1])
                assert inside.any(), (ES[i], THETA[j] / DEG, amplitude[k] / DEG, cls[j, i, k], cls[j, i, k + 1])
    assert changes >= 20  # the grid does see the boundaries


def test_class_or_margin_changes_across_each_boundary(bulk):
    """Across each boundary (between the middles of its two segments) the plain path's class changes.

    Where it does not, the orbit is unstable on both sides (another multiplier is already outside)
    and the boundary's own margin, from the general route, changes sign there.
    """
    class_changes = both_unstable = 0
    for i in DISSIPATIVE:
        frame = point_frame(ES[i])
        for j, theta in enumerate(THETA):
            a_bulk, t_bulk, k_bulk = line_of(bulk, i, j)
            cuts = np.concatenate([[LO], a_bulk, [HI]])
            mids = 0.5 * (cuts[:-1] + cuts[1:])
            exists, mg, cls, _ = B.evaluate("rotational", 1, 1, frame, np.stack([np.full_like(mids, theta), mids], -1))
            for s, (kind, typ) in enumerate(zip(k_bulk, t_bulk)):
                where = (ES[i], theta / DEG, a_bulk[s] / DEG, B.BOUNDARY_TYPES[typ])
                if kind == B.EXISTENCE:
                    assert exists[s] != exists[s + 1], where
                    continue
                assert np.sign(mg[s, kind]) != np.sign(mg[s + 1, kind]), where
                if cls[s] != cls[s + 1]:
                    class_changes += 1
                else:
                    assert cls[s] == cls[s + 1] == Stability.UNSTABLE, where
                    both_unstable += 1
    assert class_changes >= 10 and both_unstable < class_changes


def test_jacobian_is_affine_in_w(bulk):
    """The module's premise, through the general route's Jacobian (``jacfwd`` of the map, arccos phases)."""
    theta, e = THETA[2], ES[0]
    a_min = float(bulk.minimum_amplitude[0, 2])
    w = np.array([0.05, 0.17, 0.31])
    amplitude = np.hypot(a_min, w)
    jac = jax.jit(jax.vmap(lambda a: jacobian(orbit_of("rotational", 1, 1, theta, e, a))))(jnp.asarray(amplitude))
    jac = np.asarray(jac)
    scale = np.max(np.abs(jac))

    def off_line(x):  # distance of the middle Jacobian from the line through the outer two
        return np.max(np.abs(jac[1] - jac[0] - (x[1] - x[0]) / (x[2] - x[0]) * (jac[2] - jac[0]))) / scale

    assert off_line(w) < 1e-10
    assert off_line(amplitude) > 1e-4  # not affine in A itself: the check can fail


def test_jit_vmap_and_residuals(bulk):
    f = jax.jit(jax.vmap(lambda th: BB.amplitude_boundaries(th, ES[0], LO, HI, residuals=True)))
    out = f(jnp.asarray(THETA))
    assert out.amplitude.shape == (THETA.size, BB.SLOTS)
    np.testing.assert_array_equal(np.asarray(out.type), np.asarray(bulk.type[0]))
    np.testing.assert_allclose(np.asarray(out.amplitude), np.asarray(bulk.amplitude[0]), rtol=1e-13)
    valid = np.asarray(out.valid) & (np.asarray(out.kind) != B.EXISTENCE)
    assert valid.sum() >= 6 and np.all(np.asarray(out.converged)[np.asarray(out.valid)])
    # Each margin recomputed through the map at its boundary: zero to rounding (the affine form is exact).
    assert np.max(np.abs(np.asarray(out.residual)[valid])) < 1e-8


def test_float32_inputs_and_float32_mode(bulk):
    theta32 = np.broadcast_to(THETA, (len(ES), THETA.size)).astype(np.float32)
    out = BB.amplitude_boundaries(theta32, np.asarray(ES, np.float32)[:, None], np.float32(LO), np.float32(HI))
    assert out.amplitude.dtype == jnp.float64  # computed in float64: the same types as float64 inputs
    np.testing.assert_array_equal(np.asarray(out.type), np.asarray(bulk.type))
    np.testing.assert_allclose(np.asarray(out.amplitude), np.asarray(bulk.amplitude), rtol=1e-6)
    with jax.enable_x64(False), pytest.raises(ValueError, match="needs float64"):
        BB.amplitude_boundaries(np.float32(0.5), np.float32(0.5), np.float32(LO), np.float32(HI))


def test_other_families_refused():
    with pytest.raises(ValueError, match=r"\(2m - 1, m\)"):
        BB.amplitude_boundaries(0.5, 0.5, LO, HI, n=2, m=1)
    with pytest.raises(ValueError, match=r"\(2m - 1, m\)"):
        BB.amplitude_boundaries(0.5, 0.5, LO, HI, model="linear")


def test_hits_flatten_in_order(bulk):
    h = BB.hits(bulk)
    assert h.line.size == int(np.sum(np.asarray(bulk.count)))
    assert np.all(np.diff(h.line) >= 0)
    same = np.diff(h.line) == 0
    assert np.all(np.diff(h.amplitude)[same] >= 0)
    assert np.all(h.type >= 0) and np.all(h.kind >= 0)
