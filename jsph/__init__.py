"""jsph: a differentiable smoothed-particle-hydrodynamics solver in JAX."""

from .state import Params, Particles
from .scene import Scene

__all__ = ["Params", "Particles", "Scene", "__version__"]
__version__ = "0.1.0"
