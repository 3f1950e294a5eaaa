"""Command-line front end: ``wedgejax VERB ...`` (console script ``wedgejax = wedgejax.cli:main``).

:mod:`~wedgejax.cli.args` holds the vocabulary every verb shares (model arguments with units,
ranges, numbers, conversions, JSON helpers); :mod:`~wedgejax.cli.app` the parser and the error
handling; one module per verb (``orbit``, ``boundary``, ``trace``, ``design``, ``calibrate``,
``simulate``, ``basins``, ``animate``) its options and handler. ``sweep`` (:mod:`wedgejax.cli_sweep`)
and ``figures`` (:mod:`wedgejax.figures.cli`) register from their own modules.
"""

from .app import VERB_MODULES as VERB_MODULES
from .app import build_parser as build_parser
from .app import main as main
from .args import MODEL_HELP as MODEL_HELP
from .args import UserError as UserError
from .args import add_model_arguments as add_model_arguments
from .args import amplitude_to_internal as amplitude_to_internal
from .args import amplitude_unit as amplitude_unit
from .args import check_model_arguments as check_model_arguments
from .args import grid_count as grid_count
from .args import parse_grid as parse_grid
from .args import parse_interval as parse_interval
from .args import parse_number as parse_number
from .args import parse_range as parse_range
from .orbit import orbit_report as orbit_report

__all__ = ["MODEL_HELP", "VERB_MODULES", "UserError", "add_model_arguments", "amplitude_to_internal",
           "amplitude_unit", "build_parser", "check_model_arguments", "grid_count", "main", "orbit_report",
           "parse_grid", "parse_interval", "parse_number", "parse_range"]
