"""Design and calibration through the stability computation, with optax.

* :func:`design`: for a given coefficient of restitution, the ``(theta, A)`` that minimise the
  spectral radius of a chosen orbit: the most robust sensorless juggling (fastest decay of
  perturbations). The spectral radius ``max |lambda_i|`` is not smooth where multipliers collide
  (and the optimum usually sits where they do), so Adam minimises a smooth surrogate, the
  ``p``-norm ``(sum |lambda_i|^p)^(1/p)`` of the moduli (``>= rho``, ``-> rho`` as ``p`` grows),
  with ``p`` raised in stages; the multipliers are the roots of the characteristic polynomial of the
  exact Jacobian, differentiated by ``jax.jacfwd``. The result reports the true spectral radius
  and the margin ``1 - rho``.
* :func:`calibrate`: given observed stable amplitude intervals at a few wedge angles (the
  experiment of Fig. 10), the coefficient of restitution that reproduces them: gradient descent
  (Adam) on the squared relative misfit of the interval endpoints, each endpoint a boundary
  located by Newton on its own margin (:func:`wedgejax.boundary.locate`), differentiated
  implicitly: ``dA*/de = -(dF/de) / (dF/dA)``.

Both run their optimiser loop in Python around one jitted step (the optax idiom), with optax's
learning-rate schedules (cosine decay for the design, exponential decay for the calibration)
scaled down after a rejected step. Points where the orbit does not exist give NaN losses and NaN
gradients: ``optax.apply_if_finite`` skips those updates (the Adam moments are kept), and the loop
undoes the step. Where the loss is finite, a non-finite component of its gradient (the derivative
of a multiplier's modulus is infinite where two multipliers collide) is set to zero, so the other
components still descend.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .boundary import (
    BOUNDARY_TYPES,
    TWO_PI,
    evaluate,
    existence_margin,
    find_boundaries,
    locate,
    make_point,
    margin_index,
    plane_frame,
    point_polynomial,
)
from .family import analyse
from .multipliers import LABELS, polynomial_roots
from .params import STANDARD_GRAVITY


def spectral_surrogate(poly, p):
    """Return ``((sum |lambda_i|^p)^(1/p), rho)`` for the roots of ``poly`` (smooth in ``poly`` for
    distinct roots; ``rho <= surrogate <= d^(1/p) rho``)."""
    roots = polynomial_roots(poly)
    mod2 = jnp.real(roots * jnp.conj(roots))
    # log-sum-exp of p log|lambda|: no overflow for large p; the tiny offset keeps the
    # derivative finite at a zero multiplier (e = 0).
    log_mod2 = jnp.log(mod2 + 1e-300)
    surrogate = jnp.exp(jax.nn.logsumexp(0.5 * p * log_mod2) / p)
    return surrogate, jnp.sqrt(jnp.max(mod2))


class DesignResult(NamedTuple):
    """Optimum of :func:`design` (package units) and how it was reached."""

    theta: float
    amplitude: float
    e: float
    spectral_radius: float
    margin: float  # 1 - spectral_radius: the decay rate of perturbations per period is -log(rho)
    stability: str
    multipliers: tuple
    start: tuple  # (theta, amplitude, spectral radius) of the best point of the coarse sweep
    history: np.ndarray  # spectral radius at each step
    steps: int


# One optimiser object for every call (its learning rate is injected), so that the jitted steps
# below, which take it as a static argument, compile once. A rejected step restores the state, so
# non-finite updates never follow each other: the limit of apply_if_finite is never reached.
MAX_NONFINITE = 1_000_000
ADAM = optax.apply_if_finite(optax.inject_hyperparams(optax.adam)(learning_rate=0.05), MAX_NONFINITE)
# For the one-dimensional calibration a short memory of the squared gradient (b2 = 0.9): the
# gradient shrinks by orders of magnitude on the way to the optimum, and with the default 0.999
# the steps shrink with it long before the optimum is reached.
CALIBRATION_ADAM = optax.apply_if_finite(optax.inject_hyperparams(optax.adam)(learning_rate=0.05, b2=0.9),
                                         MAX_NONFINITE)


def _scalar(x):
    """Return ``x`` as a strongly typed float array: a weakly typed Python float as the first argument
    and a strong array from an update as the next would compile a jitted step twice."""
    return jnp.asarray(np.float64(x))


def _with_rate(state, rate):
    """Return the state of :data:`ADAM` (or :data:`CALIBRATION_ADAM`) with its learning rate set to ``rate``."""
    inner = state.inner_state
    return state._replace(inner_state=inner._replace(hyperparams={**inner.hyperparams, "learning_rate": rate}))


def _where_defined(grad, value):
    """Return ``grad`` with its non-finite components zeroed where ``value`` is finite (NaN kept where it is not)."""
    return jnp.where(jnp.isfinite(grad) | ~jnp.isfinite(value), grad, 0.0)


def amplitude_floor(model: str, n: int, m: int, theta, e, omega, g):
    """Return the smallest amplitude at which the orbit exists, where a closed form is known, else 0.

    For period-one orbits the arccos arguments of (53) / (24) are proportional to ``1 / A``, so the
    existence margin ``1 - max |c|`` at any amplitude gives the limit: ``A_min = A (1 - margin(A))``
    ((58) for the rotational wedge).
    """
    margin = existence_margin(model, n, m, make_point(theta, e, 1.0, omega, g))
    return jnp.where(jnp.isfinite(margin), 1.0 - margin, 0.0)


def _design_coordinates(model, n, m, z, lo, hi, e, omega, g):
    """Map unconstrained ``z`` (2,) to ``(theta, A)``: theta by a sigmoid into its range, and ``A`` by
    a sigmoid between ``max(A_lo, A_min(theta))`` and ``A_hi``.

    Measured from the existence limit, the stable slivers just above it (1e-4 to 1e-2 of ``A``
    wide, where the optimum often lies) are not thin valleys any more: near the limit the sigmoid
    is an exponential, i.e. these are logarithmic coordinates in ``A - A_min``.
    """
    theta = lo[0] + (hi[0] - lo[0]) * jax.nn.sigmoid(z[0])
    floor = jnp.maximum(lo[1], amplitude_floor(model, n, m, theta, e, omega, g))
    return theta, floor + (hi[1] - floor) * jax.nn.sigmoid(z[1])


@partial(jax.jit, static_argnames=("model", "n", "m"))
def _design_step(model, n, m, z, state, rate, p, lo, hi, e, omega, g):
    """Return ``(z_next, state_next, rho(z), surrogate(z))``: one Adam step on the surrogate."""

    def f(z):
        theta, amplitude = _design_coordinates(model, n, m, z, lo, hi, e, omega, g)
        exists, poly = point_polynomial(model, n, m, make_point(theta, e, amplitude, omega, g))
        surrogate, rho = spectral_surrogate(jnp.where(exists, poly, jnp.nan), p)
        return surrogate, (surrogate, rho)

    grad, (value, rho) = jax.jacfwd(f, has_aux=True)(z)
    updates, state = ADAM.update(_where_defined(grad, value), _with_rate(state, rate), z)
    return optax.apply_updates(z, updates), state, rho, value


@partial(jax.jit, static_argnames=("model", "n", "m"))
def _design_grid(model, n, m, z, lo, hi, e, omega, g):
    """Return ``(theta, A)`` at each of ``z`` (N, 2) (cheap: no orbit is computed here)."""
    return jax.vmap(lambda z: jnp.stack(_design_coordinates(model, n, m, z, lo, hi, e, omega, g)))(z)


def design(model: str, n: int, m: int, *, e: float, theta_range, amplitude_range, omega: float = TWO_PI,
           g: float = STANDARD_GRAVITY, coarse=(32, 32), steps: int = 150, learning_rate: float = 0.02,
           p_schedule=(8.0, 32.0, 128.0)) -> DesignResult:
    """Return the ``(theta, A)`` in the box that minimise the spectral radius of the (n, m) orbit.

    A coarse vmapped sweep in the optimiser's coordinates (:func:`_design_coordinates`: amplitude
    measured logarithmically from the existence limit where that has a closed form) picks the start,
    the existing point of least spectral radius; Adam then minimises the ``p``-norm surrogate
    (:func:`spectral_surrogate`), ``steps`` steps per value of ``p`` in ``p_schedule`` with a
    cosine-decaying learning rate. A step that goes uphill or where the orbit does not exist is
    undone and the learning rate halved, so the surrogate decreases monotonically. The best iterate
    by the true spectral radius is returned. Ranges in package units (radians); a ``theta_range``
    with ``lo == hi`` holds the angle there and optimises the amplitude alone. Raises ValueError
    if the orbit exists nowhere on the coarse grid.
    """
    lo = np.array([theta_range[0], amplitude_range[0]], dtype=float)
    hi = np.array([theta_range[1], amplitude_range[1]], dtype=float)
    if not (hi[0] >= lo[0] and hi[1] > lo[1]):
        raise ValueError("theta_range must be (lo, hi) with lo <= hi and amplitude_range (lo, hi) with lo < hi")
    args = (jnp.asarray(lo), jnp.asarray(hi), _scalar(e), _scalar(omega), _scalar(g))
    nx, ny = coarse
    if hi[0] == lo[0]:
        nx = 1  # theta held: only the amplitude is optimised
    # theta uniform in its range; the amplitude's sigmoid from 1e-6 (just above the limit) to 1 - 1e-6.
    zz = np.stack(np.meshgrid(np.linspace(-8.0, 8.0, nx), np.linspace(-14.0, 8.0, ny), indexing="ij"), -1)
    zz = zz.reshape(-1, 2)
    theta_amp = np.asarray(_design_grid(model, n, m, jnp.asarray(zz), *args))
    # The sweep itself is the scan kernel of the boundary search, on the frame u = (theta, A).
    frame = plane_frame("theta", "amplitude", (0.0, 0.0), (1.0, 1.0), make_point(e=e, omega=omega, g=g))
    exists, _, _, mult = evaluate(model, n, m, frame, theta_amp)
    rho0 = np.where(exists, np.max(np.abs(np.nan_to_num(mult, nan=np.inf)), -1), np.inf)
    theta0, amp0 = theta_amp[:, 0], theta_amp[:, 1]
    if not np.any(np.isfinite(rho0)):
        raise ValueError(f"the ({n}, {m}) orbit exists nowhere on the coarse grid of the box")
    i0 = int(np.argmin(rho0))
    start = (float(theta0[i0]), float(amp0[i0]), float(rho0[i0]))
    best = (start[2], zz[i0])
    history = []
    rates = np.asarray(optax.cosine_decay_schedule(learning_rate, steps)(np.arange(steps)))
    for p in p_schedule:
        z = jnp.asarray(best[1])  # each stage starts from the best point so far
        state, scale, good = ADAM.init(z), 1.0, None
        for i in range(steps):
            rate = scale * rates[i]
            z_next, state_next, r, value = _design_step(model, n, m, z, state, _scalar(rate),
                                                        _scalar(p), *args)
            r, value = float(r), float(value)
            if good is not None and not (value <= good[2]):
                # Uphill, or where the orbit does not exist: undo the step, halve the rate.
                z, state, scale = good[0], good[1], 0.5 * scale
                continue
            history.append(r)
            if r < best[0]:
                best = (r, np.asarray(z))
            good = (z, state, value)  # accepted: a rejected successor restarts from here
            z, state = z_next, state_next
            scale = min(1.0, 1.25 * scale)
    theta, amplitude = (float(v) for v in _design_coordinates(model, n, m, jnp.asarray(best[1]), *args))
    a = analyse(model, n, m, theta, e, amplitude, omega, g)
    radius = float(a.spectral_radius)
    return DesignResult(theta, amplitude, float(e), radius, 1.0 - radius, LABELS[int(a.stability)],
                        tuple(complex(v) for v in np.asarray(a.multipliers)), start, np.asarray(history),
                        len(history))


# ----------------------------------------------------------------------------------------
# Calibration of e from observed stable intervals.
# ----------------------------------------------------------------------------------------


class CalibrationResult(NamedTuple):
    """Estimate of :func:`calibrate` and the intervals it predicts (package units)."""

    e: float
    loss: float
    history: np.ndarray  # e at each step
    steps: int
    predicted: list  # (theta, A_low, A_high) at the estimate
    types: list  # (type_low, type_high) of the endpoints used


def observe_intervals(model: str, n: int, m: int, thetas, e: float, *, amplitude_range, omega: float = TWO_PI,
                      g: float = STANDARD_GRAVITY, samples: int = 512) -> list:
    """Return ``[(theta, A_low, A_high), ...]``: the first stable amplitude interval at each angle.

    Synthetic observations for :func:`calibrate` (and its tests); angles without a stable
    interval are left out.
    """
    out = []
    for theta in np.atleast_1d(thetas):
        rep = find_boundaries(model, n, m, theta=float(theta), e=e, lo=amplitude_range[0], hi=amplitude_range[1],
                              omega=omega, g=g, samples=samples)
        if rep.intervals:
            out.append((float(theta), *rep.intervals[0]))
    return out


def _endpoints_at(model, n, m, observations, e, amplitude_range, omega, g, samples):
    """Return guesses (N, 2), margin indices (N, 2), weights (N, 2) and the endpoints' types at ``e``.

    A branch point is located with the fold margin (:func:`wedgejax.boundary.margin_index`) but keeps
    its own type name.
    """
    guesses, kinds, weights, names = [], [], [], []
    for theta, a_low, a_high in observations:
        rep = find_boundaries(model, n, m, theta=theta, e=e, lo=amplitude_range[0], hi=amplitude_range[1],
                              omega=omega, g=g, samples=samples)
        if not rep.intervals:
            raise ValueError(f"no stable interval at theta = {np.rad2deg(theta):g} deg for e = {e:g}: "
                             "start from another e")
        overlap = [min(hi, a_high) - max(lo, a_low) for lo, hi in rep.intervals]
        lo, hi = rep.intervals[int(np.argmax(overlap))]
        row_g, row_k, row_w = [], [], []
        for end in (lo, hi):
            match = [b for b in rep.boundaries if b.value == end]
            usable = bool(match) and match[0].type in BOUNDARY_TYPES
            row_g.append(end)
            row_k.append(margin_index(match[0].type) if usable else 0)
            names.append(match[0].type if usable else "scan")
            row_w.append(1.0 if usable else 0.0)  # an interval cut by the range's edge says nothing
        guesses.append(row_g)
        kinds.append(row_k)
        weights.append(row_w)
    return np.array(guesses), np.array(kinds), np.array(weights), names


@partial(jax.jit, static_argnames=("model", "n", "m"))
def _calibration_step(model, n, m, z, state, rate, guesses, kinds, weights, thetas, observed, omega, g):
    """Return ``(z_next, state_next, loss(z), endpoints(z))`` with ``e = sigmoid(z)``.

    The derivative of the loss is one forward-mode pass in ``z``; through each endpoint it is the
    implicit derivative of :func:`wedgejax.boundary.locate`.
    """

    def endpoints(z):
        e = jax.nn.sigmoid(z)

        def one(theta, guess, kind):
            return locate(model, n, m, kind, "amplitude", guess, make_point(theta, e, 0.0, omega, g))

        return jax.vmap(jax.vmap(one, (None, 0, 0)), (0, 0, 0))(thetas, guesses, kinds)

    def loss(z):
        a = endpoints(z)
        r = jnp.where(weights > 0, (a - observed) / observed, 0.0)
        return jnp.sum(weights * r**2) / jnp.sum(weights), a

    (value, a), (dvalue, _) = jax.jvp(loss, (z,), (jnp.ones_like(z),))
    updates, state = CALIBRATION_ADAM.update(_where_defined(dvalue, value), _with_rate(state, rate), z)
    return optax.apply_updates(z, updates), state, value, a


def _descend(model, n, m, z, guesses, kinds, weights, thetas, observed, omega, g, steps, learning_rate, tol):
    """Run Adam on the calibration loss from ``z``; return ``(z, loss, endpoints, history)``."""
    state, scale, good = CALIBRATION_ADAM.init(z), 1.0, None
    history, value, a = [], np.nan, None
    args = (jnp.asarray(kinds, dtype=jnp.int32), jnp.asarray(weights), thetas, observed, _scalar(omega),
            _scalar(g))
    use = np.asarray(weights) > 0
    rates = np.asarray(optax.exponential_decay(learning_rate, steps, 1e-3)(np.arange(steps)))  # to 1e-3 of the start
    for i in range(steps):
        rate = scale * rates[i]
        z_next, state_next, value_i, a_i = _calibration_step(model, n, m, z, state, _scalar(rate),
                                                             jnp.asarray(guesses), *args)
        a_i = np.asarray(a_i)
        if not (np.isfinite(float(value_i)) and np.all(np.isfinite(a_i[use]))):
            if good is None:
                raise ValueError("the observed endpoints cannot be followed from e0: start from another e0")
            z, state, guesses, scale = good[0], good[1], good[2], 0.5 * scale  # undo, halve the rate
            continue
        good = (z, state, guesses)
        value, a = float(value_i), a_i
        guesses = np.where(use, a, guesses)  # warm start for the next step
        history.append(float(jax.nn.sigmoid(z)))
        z, state = z_next, state_next
        if len(history) > 10 and abs(history[-1] - history[-11]) < tol:
            break
    return jnp.asarray(good[0]), value, a, history


def calibrate(model: str, n: int, m: int, observations, *, e0: float = 0.5, amplitude_range, omega: float = TWO_PI,
              g: float = STANDARD_GRAVITY, steps: int = 300, learning_rate: float = 0.05, tol: float = 1e-10,
              samples: int = 512, max_stages: int = 4) -> CalibrationResult:
    """Return the coefficient of restitution that best reproduces observed stable intervals.

    ``observations``: ``[(theta, A_low, A_high), ...]`` (radians). The endpoints' types (fold,
    flip, Neimark-Sacker) and starting values come from :func:`find_boundaries` at the current
    estimate (first ``e0``) in ``amplitude_range``; then Adam on ``z = logit(e)`` minimises the mean
    squared relative misfit of the endpoints, each located by Newton from its previous value and
    differentiated implicitly (:func:`wedgejax.boundary.locate`), until ``e`` moves by less than
    ``tol`` over ten steps. An endpoint can change type on the way (a stable interval that starts
    at a flip for one ``e`` starts at a fold for another): the types are identified again at the
    estimate, and the descent repeated from there until they no longer change (``max_stages``).
    """
    obs = [tuple(float(v) for v in o) for o in observations]
    if not obs:
        raise ValueError("calibrate needs at least one observed interval")
    if not 0.0 < e0 < 1.0:
        raise ValueError(f"e0 = {e0} must lie in (0, 1)")
    thetas = jnp.asarray([o[0] for o in obs])
    observed = jnp.asarray([[o[1], o[2]] for o in obs])
    e, history, kinds_seen = float(e0), [], None
    for _ in range(max_stages):
        guesses, kinds, weights, names = _endpoints_at(model, n, m, obs, e, amplitude_range, omega, g, samples)
        if not np.any(weights):
            raise ValueError("no observed endpoint is a stability boundary inside amplitude_range")
        if kinds_seen is not None and np.array_equal(kinds, kinds_seen):
            break
        kinds_seen = kinds
        z = _scalar(np.log(e / (1.0 - e)))
        z, value, a, hist = _descend(model, n, m, z, guesses, kinds, weights, thetas, observed, omega, g, steps,
                                     learning_rate, tol)
        history += hist
        e = float(jax.nn.sigmoid(z))
    predicted = [(o[0], float(a[i, 0]), float(a[i, 1])) for i, o in enumerate(obs)]
    types = [(names[2 * i], names[2 * i + 1]) for i in range(len(obs))]
    return CalibrationResult(e, value, np.asarray(history), len(history), predicted, types)


__all__ = ["CalibrationResult", "DesignResult", "calibrate", "design", "observe_intervals", "spectral_surrogate"]
