"""jsph: a differentiable smoothed-particle-hydrodynamics solver in JAX."""

from .scene import Scene
from .state import Params, Particles

__all__ = ["Params", "Particles", "Scene", "__version__"]
__version__ = "0.1.0"
