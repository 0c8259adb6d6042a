"""da3c_opt: ability-aware multi-robot collaborative manipulation (DA3C).

Pipeline: robots → geometry → capability → manipulability → control → sim.
"""

from da3c_opt.errors import (
    CodegenError,
    Da3cError,
    InfeasibleError,
    InvalidInputError,
    SolverError,
    UnboundedError,
)

__version__ = "0.1.0"

__all__ = [
    "CodegenError",
    "Da3cError",
    "InfeasibleError",
    "InvalidInputError",
    "SolverError",
    "UnboundedError",
    "__version__",
]
