"""Atlases of three families, for tests/test_compiler.py: computed in the test's process and in a child.

The grids of the two kernels are those of tests/test_kernels.py (the (1,1) kernel with the radius)
and tests/test_kernels_two.py (the (2,1) kernel): the same programs, so the process that has
compiled them for one test has them for the other. ``python tests/emitter_atlases.py`` prints the
atlases as JSON (the child's side).
"""

import json

import numpy as np

DEG = np.pi / 180


def atlases() -> dict:
    """Return ``{name: {field: list}}`` for the (1,1) and (2,1) kernels and Fig. 8(b)'s square (2,1) family."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from wedgejax import kernels, kernels_two
    from wedgejax.family import analyse

    out = {}
    fields = ("exists", "reason", "stability", "spectral_radius")
    th, am = np.linspace(1.0, 89.0, 47) * DEG, np.linspace(0.1, 45.0, 53) * DEG
    k = kernels.atlas_kernel("rotational", 1, 1, radius=True)(th, 0.5, am, 2.0 * np.pi, 9.81)
    out["k11"] = {f: np.asarray(k[f]).astype(float).tolist() for f in fields}
    th2, am2 = np.linspace(36.0, 50.0, 29) * DEG, np.linspace(0.5, 12.0, 47) * DEG
    k = kernels_two.atlas_kernel("rotational", 2, 1, radius=True)(th2, 0.5, am2, 2.0 * np.pi, 9.81)
    out["k21"] = {f: np.asarray(k[f]).astype(float).tolist() for f in fields}
    t, x = (v.ravel() for v in np.meshgrid(np.linspace(20.0, 60.0, 30) * DEG, np.linspace(0.005, 0.3, 30)))
    a = jax.jit(jax.vmap(lambda t, x: analyse("square", 2, 1, t, 0.8, x)))(t, x)
    out["square21"] = {"stability": np.asarray(a.stability).astype(float).tolist(),
                       "spectral_radius": np.asarray(a.spectral_radius).tolist()}
    return out


if __name__ == "__main__":
    print(json.dumps(atlases()))
