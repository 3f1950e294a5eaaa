"""wedgejax: exact, differentiable stability analysis of bounce juggling in a wedge billiard.

The core (maps, orbits, multipliers) is re-exported here; the layers above it are modules of their
own: ``wedgejax.sweep`` (atlases), ``wedgejax.boundary`` and ``wedgejax.continuation`` (boundaries),
``wedgejax.optimise``, ``wedgejax.exact``, ``wedgejax.simulate``, ``wedgejax.basins``,
``wedgejax.lyapunov``, ``wedgejax.animate``, and ``wedgejax.figures`` (the only one using matplotlib).

Reproduces and extends Ronsse, Lefevre & Sepulchre, "Sensorless Stabilization of Bounce
Juggling", IEEE Trans. Robotics 23(1), 2007. Stability is decided in float64: call
``jax.config.update("jax_enable_x64", True)`` before using the package (the command line does).
"""

from . import flight as flight
from . import impact as impact
from . import models as models
from . import multipliers as multipliers
from . import orbits as orbits
from . import params as params
from .family import MODELS as MODELS
from .family import Analysis as Analysis
from .family import analyse as analyse
from .family import orbit_of as orbit_of
from .models import BallState as BallState
from .models import ball_step as ball_step
from .models import iterate as iterate
from .models import normal_step as normal_step
from .models import rotational_step as rotational_step
from .multipliers import Stability as Stability
from .multipliers import jacobian as jacobian
from .multipliers import orbit_stability as orbit_stability
from .orbits import Orbit as Orbit
from .orbits import find_orbit as find_orbit
from .orbits import fixed_period_one as fixed_period_one
from .orbits import linear_orbit as linear_orbit
from .orbits import period_two as period_two
from .orbits import period_two_tau as period_two_tau
from .orbits import rotational_orbit as rotational_orbit
from .orbits import square_orbit as square_orbit
from .orbits import square_period_two as square_period_two
from .params import BouncingBall as BouncingBall
from .params import ConstantKick as ConstantKick
from .params import ElasticCompensation as ElasticCompensation
from .params import FixedEdges as FixedEdges
from .params import NormalWedge as NormalWedge
from .params import RotationalWedge as RotationalWedge
from .params import Sinusoid as Sinusoid
from .params import State as State
from .reasons import Reason as Reason

__version__ = "0.1.0"
