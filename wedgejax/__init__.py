"""wedgejax: exact, differentiable stability analysis of bounce juggling in a wedge billiard.

Reproduces and extends Ronsse, Lefevre & Sepulchre, "Sensorless Stabilization of Bounce
Juggling", IEEE Trans. Robotics 22(1):147-159, 2006. Stability is decided in float64: call
``jax.config.update("jax_enable_x64", True)`` before using the package (the command line does).

The package, by what each part does:

* models: :mod:`~wedgejax.protocol` (what a model provides), :mod:`~wedgejax.params` (the paper's
  models), :mod:`~wedgejax.exact` (the exact rotational wedge), :mod:`~wedgejax.usermap` (any map of
  yours), :mod:`~wedgejax.models` (the maps as functions), :mod:`~wedgejax.flight`,
  :mod:`~wedgejax.impact`;
* orbits and stability: :mod:`~wedgejax.orbits` (closed forms, Newton), :mod:`~wedgejax.registry`
  (families by name), :mod:`~wedgejax.family` (``analyse``), :mod:`~wedgejax.multipliers`,
  :mod:`~wedgejax.polynomial`, :mod:`~wedgejax.newton`, :mod:`~wedgejax.compiled` (their direct calls run
  as one compiled program each);
* parameter space: :mod:`~wedgejax.sweep` (atlases), :mod:`~wedgejax.batch`,
  :mod:`~wedgejax.boundary`, :mod:`~wedgejax.continuation`, :mod:`~wedgejax.intervals`,
  :mod:`~wedgejax.optimise`;
* time domain: :mod:`~wedgejax.simulate`, :mod:`~wedgejax.basins`, :mod:`~wedgejax.lyapunov`,
  :mod:`~wedgejax.animate`;
* front ends: :mod:`~wedgejax.cli`, :mod:`~wedgejax.figures` (the only place matplotlib is imported).

The names below are imported on first use, so that ``import wedgejax`` (and the command line's
``--help``) does not pay for JAX until it is needed.
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

# name -> module that defines it (imported on first attribute access, PEP 562).
_EXPORTS = {
    "MODELS": "family", "Analysis": "family", "analyse": "family", "orbit_of": "family",
    "BallState": "params", "BouncingBall": "params", "ConstantKick": "params", "ElasticCompensation": "params",
    "FixedEdges": "params", "NormalWedge": "params", "RotationalWedge": "params", "Sinusoid": "params",
    "State": "params",
    "Model": "protocol",
    "UserMap": "usermap",
    "ball_step": "models", "iterate": "models", "normal_step": "models", "rotational_step": "models",
    "Stability": "multipliers", "jacobian": "multipliers", "orbit_stability": "multipliers",
    "Orbit": "orbits", "find_orbit": "orbits", "fixed_period_one": "orbits", "linear_orbit": "orbits",
    "period_two": "orbits", "period_two_tau": "orbits", "rotational_orbit": "orbits", "square_orbit": "orbits",
    "square_period_two": "orbits", "ball_orbit": "orbits",
    "Reason": "reasons",
}
_SUBMODULES = ("animate", "basins", "batch", "boundary", "branch", "cli", "compiled", "continuation", "exact",
               "explore", "family", "figures", "flight", "impact", "intervals", "kernels", "lyapunov", "models",
               "multipliers", "newton", "optimise", "orbits", "params", "polynomial", "protocol", "reasons",
               "registry", "simulate", "sweep", "usermap")


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'wedgejax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | set(_SUBMODULES))


__all__ = sorted(_EXPORTS)
