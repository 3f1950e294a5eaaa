"""Compiled orbit constructors shared by the test modules (one jit cache, so each compiles once)."""

import jax

import wedgejax as wj

# The rho solve of (52) and the Jacobians run many times faster compiled than op by op.
ROTATIONAL = jax.jit(wj.rotational_orbit, static_argnums=(0, 1))
LINEAR = jax.jit(wj.linear_orbit, static_argnums=(0, 1))
STABILITY = jax.jit(wj.orbit_stability)
