"""Type stubs of the native module fvpm._fvpm (built from crates/fvpm-py/src/lib.rs)."""

from typing import final

import numpy as np
import numpy.typing as npt

__all__ = ["__version__", "FvpmError", "FvpmInputError", "PairGeometry", "box_geometry"]

__version__: str

class FvpmError(Exception):
    """Base class of every error raised by fvpm.

    Raised as such for failures that are not the caller's fault (an internal error of
    fvpm-core).
    """

class FvpmInputError(FvpmError, ValueError):
    """Bad input to an fvpm function (subclass of both FvpmError and ValueError)."""

@final
class PairGeometry:
    """Result of :func:`box_geometry`: read-only attributes holding numpy arrays.

    For N particles and M interacting pairs. beta_ij = gamma_ij - gamma_ji for the pair
    (i, j), and beta_ji = -beta_ij.
    """

    @property
    def volumes(self) -> npt.NDArray[np.float64]:
        """V_i, shape (N,), float64."""
    @property
    def boundary(self) -> npt.NDArray[np.float64]:
        """B_i, the free-surface area vectors, shape (N, 3), float64."""
    @property
    def pairs(self) -> npt.NDArray[np.int64]:
        """Interacting pairs (i, j) with i < j, sorted, shape (M, 2), int64."""
    @property
    def gamma_ij(self) -> npt.NDArray[np.float64]:
        """Gamma_ij for each pair of ``pairs``, shape (M, 3), float64."""
    @property
    def gamma_ji(self) -> npt.NDArray[np.float64]:
        """Gamma_ji for each pair of ``pairs``, shape (M, 3), float64."""
    def __repr__(self) -> str: ...

def box_geometry(
    positions: npt.ArrayLike, half_widths: npt.ArrayLike
) -> PairGeometry:
    """Exact FVPM geometry of a cloud of box (top-hat) kernels.

    Args:
        positions: kernel centres, array-like of shape (N, 3), converted to float64.
        half_widths: half-widths h_i > 0, array-like of shape (N,), converted to float64.

    Raises:
        FvpmInputError: (a ValueError) bad shapes, N mismatch, non-finite positions,
            half-widths that are not finite and > 0.
        FvpmError: an internal error of fvpm.
    """
