"""The registry of orbit families: command-line model names -> how to build their (n, m) orbits.

A *family* is a model together with the paper's parametrisation of its periodic orbits: given the
frequency-locking indices ``(n, m)`` (37)-(38) and a drive ``(theta, e, amplitude, omega, g)`` it
builds the orbit (closed form or Newton) and its map's parameters. :func:`wedgejax.family.analyse`,
the sweeps, the boundaries, the figures and the command line find a family here by name and never
test a model's type.

Each model module registers its own families when it is imported (:mod:`wedgejax.orbits`: the
rotational, linear, square, square-rotational and ball families; :mod:`wedgejax.exact`: ``exact``). :data:`BUILTIN`
names the module of each built-in family, so that :func:`names` is known without importing JAX
(the command line's ``--help`` stays fast) and :func:`get` imports the module on first use. A user
adds a family with :func:`register`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

#: Built-in family name -> the module that registers it.
BUILTIN = {
    "rotational": "wedgejax.orbits",
    "linear": "wedgejax.orbits",
    "square": "wedgejax.orbits",
    "square-rotational": "wedgejax.orbits",
    "exact": "wedgejax.exact",
    "ball": "wedgejax.orbits",
}


@dataclass(frozen=True)
class Family:
    """One orbit family (see the module docstring).

    ``orbit(n, m, theta, e, amplitude, omega, g) -> Orbit`` is pure and traceable in the five drive
    values (radians, metres, seconds; ``n, m`` static). ``amplitude_unit`` is the package's unit of
    the amplitude (``"rad"`` or ``"m"``), ``cli_amplitude_unit`` the command line's (``"deg"`` or
    ``"m"``), ``amplitude_key`` the JSON/npz key of an amplitude in command-line units.
    ``uses_theta``: False where the family fixes the wedge angle itself (the square wedge, 45 deg;
    the ball, no wedge), so a ``--theta`` is refused. ``existence`` optionally gives the arguments
    of the closed form's arccos (|c| <= 1 where the orbit exists) for boundary location.
    """

    name: str
    description: str
    orbit: Callable
    amplitude_unit: str = "rad"
    uses_theta: bool = True
    fixed_theta: float | None = None
    indices: str = "wedge"  # "wedge": 1 <= m <= n; "ball": n >= 1 (m ignored)

    @property
    def cli_amplitude_unit(self) -> str:
        return "deg" if self.amplitude_unit == "rad" else self.amplitude_unit

    @property
    def amplitude_key(self) -> str:
        return f"amplitude_{self.cli_amplitude_unit}"

    def to_internal(self, value):
        """Convert a command-line amplitude (degrees for angle families) to the package's unit."""
        import numpy as np

        value = np.asarray(value, dtype=float)
        return np.deg2rad(value) if self.amplitude_unit == "rad" else value

    def from_internal(self, value):
        """Convert an amplitude in the package's unit to command-line units."""
        import numpy as np

        value = np.asarray(value, dtype=float)
        return np.rad2deg(value) if self.amplitude_unit == "rad" else value

    def period(self, n: int, m: int) -> int:
        """Return the number of impacts of one period of the (n, m) orbit: 1 if ``n = 2m - 1``, else 2."""
        if self.indices == "ball":
            return 1
        return 1 if n == 2 * m - 1 else 2

    def theta_used(self, theta):
        """Return the wedge angle the family actually uses for a requested ``theta`` [rad]."""
        return theta if self.fixed_theta is None else self.fixed_theta


_FAMILIES: dict[str, Family] = {}


def register(family: Family, *, replace: bool = False) -> Family:
    """Add ``family`` under ``family.name``; refuse to shadow another family unless ``replace``."""
    old = _FAMILIES.get(family.name)
    if old is not None and not replace and old is not family:
        raise ValueError(f"an orbit family named {family.name!r} is already registered")
    _FAMILIES[family.name] = family
    return family


def names() -> tuple[str, ...]:
    """Return the registered family names, built-ins first (no JAX import needed)."""
    return tuple(BUILTIN) + tuple(n for n in _FAMILIES if n not in BUILTIN)


def get(name: str) -> Family:
    """Return the family ``name``; ValueError naming the known ones for an unknown name."""
    family = _FAMILIES.get(name)
    if family is None and name in BUILTIN:
        importlib.import_module(BUILTIN[name])  # the module registers its families on import
        family = _FAMILIES.get(name)
    if family is None:
        raise ValueError(f"unknown model {name!r}; choose one of {', '.join(names())}")
    return family


def amplitude_unit(name: str) -> str:
    """Return the package's amplitude unit of family ``name`` (``"rad"`` or ``"m"``)."""
    return get(name).amplitude_unit


__all__ = ["BUILTIN", "Family", "register", "names", "get", "amplitude_unit"]
