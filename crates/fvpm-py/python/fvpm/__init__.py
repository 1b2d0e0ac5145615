"""fvpm: the Finite Volume Particle Method with box (top-hat) kernels.

The numerics live in the Rust library ``fvpm-core``; this package is a thin front end
over it (the native module ``fvpm._fvpm``).

- :class:`Simulation` -- a scratch test (rigid sphere sliding on an elasto-plastic
  specimen) built from a case file or dict, stepped from Python with the GIL released;
  its state as read-only numpy views, its results, HDF5 snapshots and checkpoints
  written like the ``fvpm`` CLI's.
- :class:`Indenter` -- a snapshot of the indenter (``Simulation.indenter``).
- :func:`box_geometry` -- exact particle volumes, interaction vectors and free-surface
  vectors of a cloud of boxes, as numpy arrays (a :class:`PairGeometry`).
- :func:`plot_forces`, :func:`plot_topography`, :func:`plot_profile` -- a run's loads,
  residual height map and mid-slide cross-section drawn with matplotlib (optional:
  ``pip install fvpm[plot]``), from a :class:`Simulation` or an output folder.
- :class:`FvpmError` -- base class of every error fvpm raises (file-system errors are
  ``OSError``).
- :class:`FvpmInputError` -- bad input or a bad case; a subclass of both
  :class:`FvpmError` and :class:`ValueError`.
- :class:`FvpmInstabilityError` -- a simulation stopped on a numerical instability; a
  subclass of :class:`FvpmError`.
"""

from fvpm._fvpm import (
    FvpmError,
    FvpmInputError,
    FvpmInstabilityError,
    Indenter,
    PairGeometry,
    Simulation,
    __version__,
    box_geometry,
)
from fvpm.plot import plot_forces, plot_profile, plot_topography

__all__ = [
    "FvpmError",
    "FvpmInputError",
    "FvpmInstabilityError",
    "Indenter",
    "PairGeometry",
    "Simulation",
    "__version__",
    "box_geometry",
    "plot_forces",
    "plot_profile",
    "plot_topography",
]
