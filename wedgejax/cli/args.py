"""The command line's vocabulary, shared by every verb.

* numbers and ranges: ``START:STOP:COUNT`` grids (inclusive), ``LO:HI`` intervals and single numbers,
  all parsed by :func:`parse_range`;
* the model arguments ``--model --n --m --theta --e --amplitude --omega --g`` with their units
  (degrees for angles on the command line, radians inside), and their validation;
* the conversions between command-line and package units, through :func:`family` (the one place
  that knows the model names);
* JSON helpers and the atomic writing of output files.

Nothing here imports JAX (``wedgejax --help`` stays fast); NumPy is imported where a grid is built.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import pathlib
import tempfile
from typing import NamedTuple


class UserError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class Default(str):
    """An argparse default that the user did not type (``given(args.theta)`` is False for it).

    A ``str`` like the values typed on the command line, so every parser treats both alike.
    """


def given(value) -> bool:
    """Return whether an option's value was typed by the user (not its :class:`Default`, not None)."""
    return value is not None and not isinstance(value, Default)


MODEL_HELP = (
    "rotational: small-amplitude rotational wedge (Section V, amplitude in degrees); "
    "linear: edges vibrating along their normals (Section IV, amplitude in metres); "
    "square: the cartoon square wedge of Fig. 5 (linear at theta = 45 deg, --theta refused); "
    "exact: the rotational wedge without the small-angle assumption (amplitude in degrees)"
)
PARAMS = ("amplitude", "theta", "e")
DEFAULTS = {"theta": "30", "e": "0.5", "amplitude": "10"}
MAX_COUNT = 10_000_000  # values per axis of one grid: 80 MB of float64
MAX_INDEX = 10_000  # n, m: an orbit of at most 10^4 drive periods (huge n overflow the compiled integers)

# State units of the scaled post-impact state (V_r, |V_n|, R, phase), Section II.
STATE_UNITS = {"vr": "m/s (v_r / cos theta)", "vn": "m/s (v_n / sin theta)", "r": "m (r / cos theta)",
               "phase": "rad (omega t at the right-edge impact)"}


# ----------------------------------------------------------------------------------------
# Models: the one function that knows their names.
# ----------------------------------------------------------------------------------------


def family(model: str):
    """Return the orbit family ``model`` of :mod:`wedgejax.registry` (amplitude unit, whether it uses
    theta, conversions), for the wedge families these verbs compute with.

    :class:`UserError` naming the valid names for an unknown one, or for a family that is not a
    wedge (the ball: see ``wedgejax branch`` and ``wedgejax orbits``). Every test of a model's name
    in these verbs goes through here. Imports the family's module (JAX): call it after parsing.
    """
    from .. import registry

    wedges = [name for name in registry.names() if _is_wedge(registry, name)]
    if model not in registry.names():
        raise UserError(f"unknown model {model!r}; choose one of: {', '.join(wedges)}")
    fam = registry.get(model)
    if fam.indices != "wedge":
        raise UserError(f"--model {model}: not a wedge; this verb takes one of: {', '.join(wedges)}")
    return fam


def _is_wedge(registry, name: str) -> bool:
    try:
        return registry.get(name).indices == "wedge"
    except (ValueError, ImportError):
        return False


def amplitude_unit(model: str) -> str:
    """Return the command-line unit of the amplitude of ``model``: ``"deg"`` or ``"m"``."""
    return family(model).cli_amplitude_unit


def amplitude_to_internal(model: str, amplitude):
    """Convert a command-line amplitude (degrees for angle models) to the package's units."""
    return family(model).to_internal(amplitude)


def param_unit(model: str, param: str) -> str:
    """Return the command-line unit of ``param`` (``theta``, ``e`` or ``amplitude``); ``""`` for e."""
    return {"theta": "deg", "e": "", "amplitude": amplitude_unit(model)}[param]


def param_key(model: str, param: str) -> str:
    """Return the JSON key of ``param``: ``theta_deg``, ``e``, ``amplitude_deg`` or ``amplitude_m``."""
    unit = param_unit(model, param)
    return f"{param}_{unit}" if unit else param


def to_internal(model: str, param: str, value):
    """Convert ``param`` from command-line to package units (radians for angles)."""
    import numpy as np

    if param == "theta":
        return np.deg2rad(value)
    if param == "amplitude":
        return amplitude_to_internal(model, value)
    return np.asarray(value, dtype=float)


def to_cli(model: str, param: str, value):
    """Inverse of :func:`to_internal`."""
    import numpy as np

    if param == "theta":
        return np.rad2deg(value)
    if param == "amplitude":
        return family(model).from_internal(value)
    return np.asarray(value, dtype=float)


# ----------------------------------------------------------------------------------------
# Numbers and ranges.
# ----------------------------------------------------------------------------------------


class Range(NamedTuple):
    """A parsed ``X``, ``LO:HI`` or ``START:STOP:COUNT`` (``count`` 1 for ``X``, None for ``LO:HI``)."""

    start: float
    stop: float
    count: int | None


def _float(part: str, text: str, name: str, expected: str) -> float:
    try:
        value = float(part)
    except ValueError:
        raise UserError(f"--{name} {text!r}: expected {expected} ({part!r} is not a number)") from None
    if not math.isfinite(value):
        raise UserError(f"--{name} {text}: {part} is not a finite number")
    return value


def parse_range(text, name: str, forms=("number", "interval", "grid")) -> Range:
    """Parse ``X``, ``LO:HI`` or ``START:STOP:COUNT`` (the ``forms`` allowed) with finite numbers.

    The one range parser of the command line; :class:`UserError` naming the option and the value.
    """
    text = str(text).strip()
    parts = text.split(":")
    expected = {"number": "a number", "interval": "LO:HI", "grid": "START:STOP:COUNT"}
    form = {1: "number", 2: "interval", 3: "grid"}.get(len(parts))
    wanted = " or ".join(expected[f] for f in forms)
    if form not in forms:
        raise UserError(f"--{name} {text!r}: expected {wanted}")
    values = [_float(p, text, name, wanted) for p in parts[:2]]
    if form == "number":
        return Range(values[0], values[0], 1)
    if not math.isfinite(values[1] - values[0]):  # e.g. -1e308:1e308: the grid's steps would be NaN
        raise UserError(f"--{name} {text}: the span {parts[1]} - ({parts[0]}) is not a finite number")
    if form == "interval":
        if not values[0] < values[1]:
            raise UserError(f"--{name} {text}: need finite LO < HI")
        return Range(values[0], values[1], None)
    count = _float(parts[2], text, name, wanted)
    if int(count) != count:
        raise UserError(f"--{name} {text}: COUNT must be an integer")
    if count < 1:
        raise UserError(f"--{name} {text}: COUNT = {count:g} must be >= 1")
    if count > MAX_COUNT:
        raise UserError(f"--{name} {text}: COUNT = {count:g} is more than {MAX_COUNT} values on one axis")
    if count > 1 and values[0] == values[1]:
        raise UserError(f"--{name} {text}: empty range (START = STOP with COUNT > 1)")
    return Range(values[0], values[1], int(count))


def parse_grid(text, name: str):
    """Return ``START:STOP:COUNT`` (inclusive linspace) or a single number as a 1-D NumPy array."""
    import numpy as np

    r = parse_range(text, name, ("number", "grid"))
    return np.linspace(r.start, r.stop, r.count)


def grid_count(text) -> int:
    """Return how many values :func:`parse_grid` gives for ``text`` (1 where it would refuse it), cheaply."""
    try:
        return parse_range(text, "grid", ("number", "grid")).count
    except UserError:
        return 1


def parse_interval(text, name: str) -> tuple[float, float]:
    """Return ``LO:HI`` as ``(lo, hi)``, finite with ``lo < hi``."""
    r = parse_range(text, name, ("interval",))
    return r.start, r.stop


def parse_number(text, name: str) -> float:
    """Return one finite number given on the command line."""
    return parse_range(text, name, ("number",)).start


def positive_int(name: str, value: int, minimum: int = 1, maximum: int | None = None) -> int:
    """Return ``value`` if ``minimum <= value (<= maximum)``, else :class:`UserError` naming it."""
    if value < minimum or (maximum is not None and value > maximum):
        bound = f"between {minimum} and {maximum}" if maximum is not None else f">= {minimum}"
        raise UserError(f"--{name} {value} must be {bound}")
    return value


def finite_positive(name: str, value: float) -> float:
    """Return ``value`` if it is a finite number > 0, else :class:`UserError` naming it."""
    if not (math.isfinite(value) and value > 0):
        raise UserError(f"--{name} {value:g} must be a finite number > 0")
    return value


# ----------------------------------------------------------------------------------------
# The model arguments.
# ----------------------------------------------------------------------------------------


def add_model_arguments(parser: argparse.ArgumentParser, *, grids: bool = False, theta: bool = True,
                        e: bool = True, amplitude: bool = True) -> None:
    """Add ``--model --n --m [--theta] [--e] [--amplitude] --omega --g`` with their units and defaults.

    ``--theta``, ``--e``, ``--amplitude`` take ``START:STOP:COUNT`` or a number with ``grids``, else
    a number; their defaults are :class:`Default` strings, so ``given(args.theta)`` tells whether
    the user typed one (the square model refuses a typed ``--theta``).
    """
    value = "START:STOP:COUNT or a number" if grids else "a number"
    parser.add_argument("--model", default=Default("rotational"), help=MODEL_HELP)
    parser.add_argument("--n", type=int, default=1,
                        help="frequency-locking index n >= 1: n drive periods per period (37)")
    parser.add_argument("--m", type=int, default=1,
                        help="index 1 <= m <= n: right-to-left flight of (2m - 1) half periods (38)")
    if theta:
        parser.add_argument("--theta", default=Default(DEFAULTS["theta"]),
                            help=f"edge angle from the vertical, deg in (0, 90) ({value}); not for --model square "
                            "(45 deg)")
    if e:
        parser.add_argument("--e", default=Default(DEFAULTS["e"]),
                            help=f"coefficient of restitution in [0, 1] ({value})")
    if amplitude:
        parser.add_argument("--amplitude", default=Default(DEFAULTS["amplitude"]),
                            help=f"drive amplitude: deg for rotational and exact, m for linear and square ({value})")
    parser.add_argument("--omega", type=float, default=2.0 * math.pi,
                        help="drive frequency omega, rad/s (default: 2 pi)")
    parser.add_argument("--g", type=float, default=9.81, help="gravity, m/s^2")
    parser.set_defaults(_model_arguments=True)  # for refuse_unused: these verbs speak this vocabulary


def refuse_unused(args) -> None:
    """Raise :class:`UserError` for a typed option the chosen model ignores (``--theta`` of ``square``).

    Run by :func:`wedgejax.cli.main` after parsing, on the verbs whose options come from
    :func:`add_model_arguments` (other verbs check their own).
    """
    model = getattr(args, "model", None)
    if model is None or not getattr(args, "_model_arguments", False):
        return
    fam = family(model)
    if not fam.uses_theta and given(getattr(args, "theta", None)):
        raise UserError(f"--theta {args.theta}: the {model} model has a fixed angle (45 deg); leave --theta out")


def check_model_arguments(model: str, n: int, m: int, theta_deg, e, amplitude=None, omega=None, g=None) -> None:
    """Validate the shared arguments; raise :class:`UserError` naming the first bad value."""
    from ..params import check_amplitude, check_orbit_indices, check_positive, check_restitution, check_theta_deg

    family(model)
    if max(abs(n), abs(m)) > MAX_INDEX:
        raise UserError(f"n = {n}, m = {m}: the command line takes indices up to {MAX_INDEX} drive periods")
    try:
        check_orbit_indices(n, m)
        check_theta_deg(theta_deg)
        check_restitution(e)
        if amplitude is not None:
            check_amplitude(amplitude)
        if omega is not None:
            check_positive(omega, "omega")
        if g is not None:
            check_positive(g, "g")
    except ValueError as err:
        raise UserError(str(err)) from None


def model_point(args) -> dict:
    """Return ``{"theta", "e", "amplitude"}`` of the command line as checked numbers (deg, CLI units).

    The square model's angle is 45 deg. ``omega`` and ``g`` are checked too.
    """
    fam = family(args.model)
    theta = parse_number(args.theta, "theta") if fam.uses_theta else 45.0
    point = {"theta": theta, "e": parse_number(args.e, "e"), "amplitude": parse_number(args.amplitude, "amplitude")}
    check_model_arguments(args.model, args.n, args.m, point["theta"], point["e"], point["amplitude"], args.omega,
                          args.g)
    return point


# ----------------------------------------------------------------------------------------
# Output.
# ----------------------------------------------------------------------------------------


def complex_pairs(z) -> list:
    """Return complex values as ``[[re, im], ...]`` (JSON has no complex numbers)."""
    import numpy as np

    return [[float(np.real(v)), float(np.imag(v))] for v in np.asarray(z).ravel()]


def finite_or_none(x):
    """Return ``x`` as a float, None where it is not finite (JSON has no NaN), and 0 for -0."""
    x = float(x)
    return x + 0.0 if math.isfinite(x) else None


def check_output(path, suffixes=None, option: str = "out") -> pathlib.Path:
    """Return ``path`` as a Path if a file can be written there, else :class:`UserError`.

    Checked before any computation: a known suffix, an existing folder, not a folder itself.
    """
    out = pathlib.Path(path)
    if suffixes is not None and out.suffix.lower() not in suffixes:
        raise UserError(f"--{option} {path}: write a {' or '.join(suffixes)} file")
    folder = out.parent if str(out.parent) else pathlib.Path(".")
    if not folder.is_dir():
        raise UserError(f"--{option} {path}: folder {str(folder)!r} does not exist")
    if out.is_dir():
        raise UserError(f"--{option} {path}: is a folder")
    if not os.access(folder, os.W_OK):
        raise UserError(f"--{option} {path}: folder {str(folder)!r} is not writable")
    return out


@contextlib.contextmanager
def atomic_output(path):
    """Yield a temporary path beside ``path`` (same suffix) and rename it to ``path`` on success.

    An error or an interruption removes the temporary file: no half-written output is ever left.
    """
    out = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=f".tmp{out.suffix}", dir=out.parent or ".")
    os.close(fd)
    try:
        yield pathlib.Path(tmp)
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
