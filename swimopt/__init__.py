"""swimopt: musculoskeletal optimal control of swimming.

SWUM fluid forces, multibody equations of motion and Hill muscles as symbolic CasADi
functions, assembled into static and direct-collocation optimisation problems solved
with Ipopt.
"""
from .errors import (ConfigError, DataError, FileFormatError, MissingFileError, ModelError,
                     SolveError, SwimoptError)

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "SwimoptError",
    "ModelError",
    "FileFormatError",
    "ConfigError",
    "DataError",
    "SolveError",
    "MissingFileError",
]
