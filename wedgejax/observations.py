"""Observations from an experiment: tested (theta, A) points and stable amplitude intervals.

One reader for every front end that takes them (``wedgejax calibrate --observations``, the explorer's
overlay and its calibrate button): ``THETA:LOW:HIGH,...`` text, a JSON list of intervals
``{"theta_deg": .., "interval": [lo, hi]}`` and/or points ``{"theta_deg": .., "amplitude_deg": ..
(or amplitude_m), "stable": true}``, or a CSV file with the header ``theta_deg,amplitude_deg,stable``
(points) or ``theta_deg,low,high`` (intervals). Angles in degrees; amplitudes in the command line's
unit of the model (degrees for angle families, metres otherwise).
"""

from __future__ import annotations

import json
import math
import pathlib
from typing import NamedTuple

import numpy as np

from . import registry


def amplitude_unit(model: str) -> str:
    """Return the command line's unit of the amplitude of ``model``: ``"deg"`` or ``"m"``."""
    return registry.get(model).cli_amplitude_unit


class Observations(NamedTuple):
    """Measured points and stable intervals, in window units (theta [deg], A [deg or m]).

    ``points``: ``(N, 2)`` tested conditions with ``stable`` ``(N,)`` bool; ``intervals``:
    ``[(theta, low, high)]`` stable amplitude intervals (the input of ``wedgejax calibrate``).
    """

    points: np.ndarray
    stable: np.ndarray
    intervals: list

    def for_calibration(self) -> list:
        """Return the intervals to calibrate on: the given ones, and at each angle with two or more
        stable points and no given interval, the span of those points."""
        out = list(self.intervals)
        seen = {round(t, 9) for t, _, _ in out}
        for t in np.unique(np.round(self.points[:, 0], 9)) if len(self.points) else []:
            sel = (np.round(self.points[:, 0], 9) == t) & self.stable
            if t not in seen and np.sum(sel) >= 2:
                a = self.points[sel, 1]
                out.append((float(t), float(a.min()), float(a.max())))
        return out


def _truth(text) -> bool:
    word = str(text).strip().lower()
    if word in ("1", "true", "yes", "stable", "s"):
        return True
    if word in ("0", "false", "no", "unstable", "u"):
        return False
    raise ValueError(f"{text!r} is not a stability flag (1/0, true/false, stable/unstable)")


def _amplitude_of(row: dict, model: str) -> float:
    for key in (f"amplitude_{amplitude_unit(model)}", "amplitude"):
        if key in row:
            return float(row[key])
    raise KeyError(f"amplitude_{amplitude_unit(model)}")


def _interval_text(text: str) -> list:
    """Parse ``THETA:LOW:HIGH,...`` (the text form of ``wedgejax calibrate --observations``)."""
    items = []
    for chunk in text.split(","):
        parts = chunk.strip().split(":")
        try:
            theta, low, high = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"{chunk!r} is not THETA:LOW:HIGH (and no such file)") from None
        items.append((theta, low, high))
    return items


def read_observations(source, model: str = "rotational") -> Observations:
    """Return the :class:`Observations` in ``source``: a file name or ``THETA:LOW:HIGH,...`` text.

    Accepted: what ``wedgejax calibrate --observations`` reads (``THETA:LOW:HIGH,...`` or a JSON
    list ``[{"theta_deg": 30, "interval": [7.04, 8.17]}, ...]``); JSON rows of tested points
    ``{"theta_deg": .., "amplitude_deg": .. (or amplitude_m), "stable": true}``, mixed with
    intervals if wanted; a CSV file with a header ``theta_deg,amplitude_deg,stable`` (points) or
    ``theta_deg,low,high`` (intervals). Raises ValueError with a one-line message.
    """
    points, stable, intervals = [], [], []
    path = pathlib.Path(str(source))
    try:
        if path.is_file() and path.suffix.lower() == ".csv":
            import csv

            with path.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
            for row in rows:
                row = {k.strip(): v for k, v in row.items() if k is not None}
                if "low" in row:
                    intervals.append((float(row["theta_deg"]), float(row["low"]), float(row["high"])))
                else:
                    points.append((float(row["theta_deg"]), _amplitude_of(row, model)))
                    stable.append(_truth(row["stable"]))
        elif path.is_file():
            rows = json.loads(path.read_text())
            if not isinstance(rows, list):
                raise ValueError("expected a JSON list")
            for row in rows:
                if "interval" in row:
                    intervals.append((float(row["theta_deg"]), float(row["interval"][0]), float(row["interval"][1])))
                else:
                    points.append((float(row["theta_deg"]), _amplitude_of(row, model)))
                    stable.append(_truth(row["stable"]))
        else:
            intervals = _interval_text(str(source))
    except (OSError, KeyError, TypeError, IndexError, json.JSONDecodeError) as err:
        raise ValueError(f"observations {source}: cannot read ({type(err).__name__}: {err})") from None
    except ValueError as err:
        raise ValueError(f"observations {source}: {err}") from None
    for t, lo, hi in intervals:
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"observations {source}: interval [{lo:g}, {hi:g}] at theta = {t:g} needs 0 < LOW < HIGH")
    if not points and not intervals:
        raise ValueError(f"observations {source}: no observation found")
    return Observations(np.asarray(points, float).reshape(-1, 2), np.asarray(stable, bool), intervals)


__all__ = ["Observations", "amplitude_unit", "read_observations"]
