"""The paper's figures, regenerated from the maps: ``wedgejax figures`` (see :mod:`wedgejax.figures.cli`).

Each figure is a module defining ``TITLE`` (one line) and
``make(out_dir: pathlib.Path, quick: bool, fmt: str) -> list[pathlib.Path]``, which writes the image(s)
and the data file(s) behind them into ``out_dir`` and returns their paths. :data:`FIGURES` maps the
command-line names to module paths; a module that does not exist (yet) is simply not offered, so
figures written for other parts of wedgejax plug in by adding one line here.

This package is the only place matplotlib is imported, and only inside ``make`` (with the headless
Agg backend): importing ``wedgejax`` or building the command-line parser never loads it.
"""

from __future__ import annotations

import importlib
import importlib.util

# Command-line name -> module, in the order ``wedgejax figures`` makes them.
FIGURES = {
    "fig3": "wedgejax.figures.fig3",
    "fig4": "wedgejax.figures.fig4",
    "fig7": "wedgejax.figures.fig7",
    "fig8": "wedgejax.figures.fig8",
    "fig11": "wedgejax.figures.fig11",
    "table1": "wedgejax.figures.table1",
    "band43": "wedgejax.figures.band43",
    "basins": "wedgejax.figures.basins",  # issue 7 (simulation)
    "lyapunov": "wedgejax.figures.lyapunov",  # issue 7 (simulation)
    "exact": "wedgejax.figures.exact",  # issue 6 (exact rotational wedge)
    "cascade": "wedgejax.figures.cascade",  # period-doubling cascade (wedgejax.branch)
    "coexistence": "wedgejax.figures.coexistence",  # issue 11 (coexisting orbits)
}


def _exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def available() -> list[str]:
    """Return the names of the figures whose module exists, in :data:`FIGURES` order."""
    return [name for name, module in FIGURES.items() if _exists(module)]


def load(name: str):
    """Return the module of figure ``name`` (KeyError if the name is not offered)."""
    if name not in available():
        raise KeyError(name)
    return importlib.import_module(FIGURES[name])


def title(name: str) -> str:
    """Return the one-line title of figure ``name``."""
    return load(name).TITLE
