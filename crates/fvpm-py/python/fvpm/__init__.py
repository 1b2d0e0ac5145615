"""fvpm: the Finite Volume Particle Method with box (top-hat) kernels.

The numerics live in the Rust library ``fvpm-core``; this package is a thin front end
over it (the native module ``fvpm._fvpm``).

- :func:`box_geometry` -- exact particle volumes, interaction vectors and free-surface
  vectors of a cloud of boxes, as numpy arrays (a :class:`PairGeometry`).
- :class:`FvpmError` -- base class of every error fvpm raises.
- :class:`FvpmInputError` -- bad input; a subclass of both :class:`FvpmError` and
  :class:`ValueError`.
"""

from fvpm._fvpm import (
    FvpmError,
    FvpmInputError,
    PairGeometry,
    __version__,
    box_geometry,
)

__all__ = [
    "FvpmError",
    "FvpmInputError",
    "PairGeometry",
    "__version__",
    "box_geometry",
]
