"""Stability atlases: every orbit of one family over a dense (theta, e, amplitude) grid.

* :mod:`~wedgejax.sweep.family`: :func:`sweep`, the atlas of an orbit family, and :func:`summary`;
* :mod:`~wedgejax.sweep.engine`: :func:`map_grid`, any point function over the outer product of
  1-D axes in compiled chunks, across devices and ``jax.distributed`` processes;
* :mod:`~wedgejax.sweep.store`: the files: resumable chunk store, :func:`atomic_write`,
  :func:`save_atlas`, :func:`load_atlas` and :func:`load` (labelled arrays, ``.to_xarray()``);
* :mod:`~wedgejax.sweep.progress`: the package's progress bar.
"""

from . import engine as engine
from . import family as family
from . import progress as progress
from . import store as store
from .engine import ALIGN as ALIGN
from .engine import _effective_chunk as _effective_chunk
from .engine import _executable as _executable
from .engine import _Grid as _Grid
from .engine import map_grid as map_grid
from .family import STATE_AUTO_LIMIT as STATE_AUTO_LIMIT
from .family import _check as _check
from .family import _point_function as _point_function
from .family import amplitude_unit as amplitude_unit
from .family import model_names as model_names
from .family import summary as summary
from .family import sweep as sweep
from .family import sweep_key as sweep_key
from .progress import Progress as Progress
from .progress import bar as bar
from .store import AXES as AXES
from .store import FORMAT as FORMAT
from .store import FORMAT_VERSION as FORMAT_VERSION
from .store import MEMORY_FRACTION as MEMORY_FRACTION
from .store import STATE_COMPONENTS as STATE_COMPONENTS
from .store import Atlas as Atlas
from .store import AtlasFile as AtlasFile
from .store import ChunkStore as ChunkStore
from .store import SweepError as SweepError
from .store import atomic_write as atomic_write
from .store import available_memory as available_memory
from .store import check_memory as check_memory
from .store import load as load
from .store import load_atlas as load_atlas
from .store import save_atlas as save_atlas

# The private names of the one-module sweep.py, for the scripts that used them (reading only:
# the memory check looks ``available_memory`` up in :mod:`wedgejax.sweep.store`).
_Progress = Progress
_ChunkStore = ChunkStore
_available_memory = available_memory

__all__ = ["Atlas", "AtlasFile", "SweepError", "amplitude_unit", "atomic_write", "check_memory", "load",
           "load_atlas", "map_grid", "save_atlas", "summary", "sweep", "sweep_key"]
