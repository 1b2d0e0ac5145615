"""Tests of fvpm.box_geometry against independent numpy computations.

Formulas: docs/theory.md §1-3 (box kernels, interaction vectors, identities).
Notation: for a returned pair (i, j) with i < j, beta_ij = gamma_ij - gamma_ji and
beta_ji = -beta_ij. Closure: sum_j beta_ij + B_i = 0 for every particle i.
"""

from __future__ import annotations

import importlib.metadata
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import fvpm

# ---------------------------------------------------------------------------------------
# helpers (independent of fvpm)
# ---------------------------------------------------------------------------------------


def jittered_cloud(shape: tuple[int, int, int], seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Lattice of spacing 1 with positions jittered by up to +-0.25 and h in [0.6, 1.2]."""
    rng = np.random.default_rng(seed)
    axes = [np.arange(n, dtype=np.float64) for n in shape]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    x = x + rng.uniform(-0.25, 0.25, size=x.shape)
    h = rng.uniform(0.6, 1.2, size=len(x))
    return x, h


def cell_decomposition(x: np.ndarray, h: np.ndarray) -> tuple[float, np.ndarray]:
    """Exact |union of boxes| and V_i = integral of W_i / sigma, by the global cell partition.

    The grid is made of every box face coordinate on each axis; the kernel count sigma is
    constant on each cell. Boxes are lo = x - h, hi = x + h, the same floating-point
    operations as the core, so each face lands exactly on a grid line.
    """
    lo = x - h[:, None]
    hi = x + h[:, None]
    edges = [np.unique(np.concatenate([lo[:, a], hi[:, a]])) for a in range(3)]
    start = [np.searchsorted(edges[a], lo[:, a]) for a in range(3)]
    stop = [np.searchsorted(edges[a], hi[:, a]) for a in range(3)]
    ncell = tuple(len(e) - 1 for e in edges)

    # sigma by a 3-D difference array (8 corner updates per box) and three prefix sums
    diff = np.zeros(tuple(n + 1 for n in ncell), dtype=np.int32)
    for c0 in (0, 1):
        for c1 in (0, 1):
            for c2 in (0, 1):
                sign = (-1) ** (c0 + c1 + c2)
                idx = (
                    (stop[0] if c0 else start[0]),
                    (stop[1] if c1 else start[1]),
                    (stop[2] if c2 else start[2]),
                )
                np.add.at(diff, idx, sign)
    sigma = diff.cumsum(0).cumsum(1).cumsum(2)[:-1, :-1, :-1]

    widths = [np.diff(e) for e in edges]
    cell_volume = widths[0][:, None, None] * widths[1][None, :, None] * widths[2][None, None, :]
    union = float(cell_volume[sigma > 0].sum())
    weight = np.where(sigma > 0, cell_volume / np.maximum(sigma, 1), 0.0)
    volumes = np.array(
        [
            weight[start[0][i] : stop[0][i], start[1][i] : stop[1][i], start[2][i] : stop[2][i]].sum()
            for i in range(len(x))
        ]
    )
    return union, volumes


def beta_sums(g: fvpm.PairGeometry, n: int) -> np.ndarray:
    """sum_j beta_ij for each particle i, from the unordered pair list."""
    beta = g.gamma_ij - g.gamma_ji
    total = np.zeros((n, 3))
    np.add.at(total, g.pairs[:, 0], beta)
    np.add.at(total, g.pairs[:, 1], -beta)
    return total


def face_area(h: np.ndarray) -> np.ndarray:
    return (2.0 * h) ** 2


# ---------------------------------------------------------------------------------------
# fixtures
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cloud200() -> tuple[np.ndarray, np.ndarray]:
    return jittered_cloud((5, 5, 8), seed=20240601)


@pytest.fixture(scope="module")
def geometry200(cloud200) -> fvpm.PairGeometry:
    x, h = cloud200
    return fvpm.box_geometry(x, h)


@pytest.fixture(scope="module")
def cloud64() -> tuple[np.ndarray, np.ndarray]:
    return jittered_cloud((4, 4, 4), seed=7)


@pytest.fixture(scope="module")
def geometry64(cloud64) -> fvpm.PairGeometry:
    x, h = cloud64
    return fvpm.box_geometry(x, h)


# ---------------------------------------------------------------------------------------
# package
# ---------------------------------------------------------------------------------------


def test_version_matches_installed_metadata() -> None:
    assert isinstance(fvpm.__version__, str)
    assert fvpm.__version__ == importlib.metadata.version("fvpm")


def test_exception_hierarchy() -> None:
    assert issubclass(fvpm.FvpmError, Exception)
    assert issubclass(fvpm.FvpmInputError, fvpm.FvpmError)
    assert issubclass(fvpm.FvpmInputError, ValueError)
    assert fvpm.FvpmInputError.__module__ == "fvpm"


def test_pair_geometry_is_frozen(geometry64) -> None:
    with pytest.raises(AttributeError):
        geometry64.volumes = np.zeros(3)  # type: ignore[misc]
    assert repr(geometry64).startswith("PairGeometry(n_particles=64, n_pairs=")


# ---------------------------------------------------------------------------------------
# shapes, dtypes, pair list
# ---------------------------------------------------------------------------------------


def test_dtypes_and_shapes(cloud200, geometry200) -> None:
    x, _ = cloud200
    g = geometry200
    n = len(x)
    m = len(g.pairs)
    assert m > 0
    assert g.volumes.dtype == np.float64 and g.volumes.shape == (n,)
    assert g.boundary.dtype == np.float64 and g.boundary.shape == (n, 3)
    assert g.pairs.dtype == np.int64 and g.pairs.shape == (m, 2)
    assert g.gamma_ij.dtype == np.float64 and g.gamma_ij.shape == (m, 3)
    assert g.gamma_ji.dtype == np.float64 and g.gamma_ji.shape == (m, 3)
    for arr in (g.volumes, g.boundary, g.gamma_ij, g.gamma_ji):
        assert np.all(np.isfinite(arr))


def test_pairs_sorted_unique_with_i_less_than_j(cloud200, geometry200) -> None:
    x, h = cloud200
    i, j = geometry200.pairs.T
    n = len(x)
    assert np.all(i >= 0) and np.all(j < n)
    assert np.all(i < j)
    key = i * n + j
    assert np.all(np.diff(key) > 0), "pairs must be sorted (by i, then j) and unique"
    # only overlapping or touching boxes can interact
    gap = np.max(np.abs(x[i] - x[j]), axis=1) - (h[i] + h[j])
    assert np.all(gap <= 0.0)


def test_volume_bounds(cloud200, geometry200) -> None:
    _, h = cloud200
    v = geometry200.volumes
    full = (2.0 * h) ** 3
    assert np.all(v > 0.0)
    assert np.all(v <= full * (1.0 + 1e-12))


# ---------------------------------------------------------------------------------------
# identities (theory §3)
# ---------------------------------------------------------------------------------------


def test_total_volume_is_union_volume(cloud64, geometry64) -> None:
    """T2: sum_i V_i = |union of boxes| (partition of unity)."""
    x, h = cloud64
    union, _ = cell_decomposition(x, h)
    total = float(np.sum(geometry64.volumes))
    assert total == pytest.approx(union, rel=1e-12, abs=0.0)


def test_volumes_match_cell_partition(cloud64, geometry64) -> None:
    """T1: each V_i equals the integral of W_i / sigma over the cell partition."""
    x, h = cloud64
    _, expected = cell_decomposition(x, h)
    np.testing.assert_allclose(geometry64.volumes, expected, rtol=1e-12, atol=0.0)


def test_closure_per_particle(cloud200, geometry200) -> None:
    """T5: sum_j beta_ij + B_i = 0 for every particle, relative to the face area (2h)^2."""
    x, h = cloud200
    g = geometry200
    residual = beta_sums(g, len(x)) + g.boundary
    scaled = np.max(np.abs(residual), axis=1) / face_area(h)
    worst = int(np.argmax(scaled))
    assert scaled[worst] <= 1e-12, f"closure fails at particle {worst}: residual {residual[worst]}"


def test_boundary_vectors_sum_to_zero(cloud200, geometry200) -> None:
    """sum_i B_i = 0: the union's boundary is closed."""
    _, h = cloud200
    b = geometry200.boundary
    assert np.any(b != 0.0), "a finite cloud has a free surface"
    scale = float(np.sum(face_area(h)))
    assert np.max(np.abs(b.sum(axis=0))) <= 1e-12 * scale


def test_antisymmetry_under_relabelling(cloud200, geometry200) -> None:
    """T4/T10: beta_ji = -beta_ij, checked across two computations.

    Reversing the particle order maps pair (i, j) to (j', i') with j' < i'; the new
    gamma_ij of that pair must be the old gamma_ji (and vice versa), so the new beta is -beta.
    """
    x, h = cloud200
    n = len(x)
    g = geometry200
    r = fvpm.box_geometry(x[::-1].copy(), h[::-1].copy())
    old = {(int(i), int(j)): k for k, (i, j) in enumerate(g.pairs)}
    assert len(r.pairs) == len(g.pairs)
    # pair (a, b) of the reversed cloud is pair (n-1-b, n-1-a) of the original one
    k_old = np.array([old[(n - 1 - int(b), n - 1 - int(a))] for a, b in r.pairs])
    tol = 1e-12 * face_area(h).max()
    np.testing.assert_allclose(r.gamma_ij, g.gamma_ji[k_old], rtol=0.0, atol=tol)
    np.testing.assert_allclose(r.gamma_ji, g.gamma_ij[k_old], rtol=0.0, atol=tol)
    beta = g.gamma_ij - g.gamma_ji
    beta_rev = r.gamma_ij - r.gamma_ji
    np.testing.assert_allclose(beta_rev, -beta[k_old], rtol=0.0, atol=tol)
    np.testing.assert_allclose(r.volumes[::-1], g.volumes, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(r.boundary[::-1], g.boundary, rtol=0.0, atol=tol)


def test_gamma_is_volume_derivative(cloud64, geometry64) -> None:
    """T6: Gamma_ij = dV_i/dx_j (j != i), by central finite differences.

    V is piecewise linear in each coordinate, so the difference quotient is exact up to
    round-off as long as no two face planes cross within +-delta.
    """
    x, h = cloud64
    g = geometry64
    delta = 1e-7
    magnitude = np.max(np.abs(g.gamma_ij - g.gamma_ji), axis=1)
    interacting = np.flatnonzero(magnitude > 1e-3)
    assert len(interacting) >= 6
    picks = interacting[np.linspace(0, len(interacting) - 1, 6).astype(int)]
    for k in picks:
        i, j = (int(v) for v in g.pairs[k])
        for a in range(3):
            for moved, watched, expected in ((j, i, g.gamma_ij[k, a]), (i, j, g.gamma_ji[k, a])):
                xp = x.copy()
                xm = x.copy()
                xp[moved, a] += delta
                xm[moved, a] -= delta
                vp = fvpm.box_geometry(xp, h).volumes[watched]
                vm = fvpm.box_geometry(xm, h).volumes[watched]
                fd = (vp - vm) / (xp[moved, a] - xm[moved, a])
                assert fd == pytest.approx(expected, abs=1e-6), (
                    f"d V_{watched} / d x_{moved}[{a}] = {fd}, gamma = {expected}"
                )


# ---------------------------------------------------------------------------------------
# small configurations with known answers
# ---------------------------------------------------------------------------------------


def test_single_box() -> None:
    h = 0.7
    g = fvpm.box_geometry([[0.3, -1.0, 2.0]], [h])
    np.testing.assert_allclose(g.volumes, [(2 * h) ** 3], rtol=1e-14)
    np.testing.assert_allclose(g.boundary, np.zeros((1, 3)), atol=1e-14)
    assert g.pairs.shape == (0, 2) and g.pairs.dtype == np.int64
    assert g.gamma_ij.shape == (0, 3) and g.gamma_ji.shape == (0, 3)


def test_empty_cloud() -> None:
    g = fvpm.box_geometry(np.zeros((0, 3)), np.zeros(0))
    assert g.volumes.shape == (0,)
    assert g.boundary.shape == (0, 3)
    assert g.pairs.shape == (0, 2)


def test_two_identical_boxes_share_the_volume() -> None:
    h = 0.5
    x = [[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]
    g = fvpm.box_geometry(x, [h, h])
    np.testing.assert_allclose(g.volumes, [0.5 * (2 * h) ** 3] * 2, rtol=1e-14)
    np.testing.assert_allclose(g.boundary, np.zeros((2, 3)), atol=1e-14)
    # every face piece has nothing outside it: no interaction (beta = 0) if the pair is listed
    np.testing.assert_allclose(g.gamma_ij - g.gamma_ji, np.zeros((len(g.pairs), 3)), atol=1e-14)
    np.testing.assert_allclose(beta_sums(g, 2) + g.boundary, np.zeros((2, 3)), atol=1e-14)


def test_two_overlapping_boxes_hand_computed() -> None:
    """Generic overlap of two unit boxes (h = 1), offset d = (1, 0.25, 0.5).

    The overlap box is (2 - d_x) x (2 - d_y) x (2 - d_z) = 1 x 1.75 x 1.5, shared half-half,
    so V_i = 8 - 2.625/2. Gamma_ij = dV_i/dx_j = (1/2)(1.75*1.5, 1*1.5, 1*1.75) and
    Gamma_ji = -Gamma_ij; beta_ij (pointing from i to j) = the overlap's cross-sections;
    B_0 = -beta_01 and B_1 = +beta_01.
    """
    g = fvpm.box_geometry([[0.0, 0.0, 0.0], [1.0, 0.25, 0.5]], [1.0, 1.0])
    assert g.pairs.tolist() == [[0, 1]]
    half_sections = 0.5 * np.array([1.75 * 1.5, 1.0 * 1.5, 1.0 * 1.75])
    np.testing.assert_allclose(g.volumes, [8.0 - 2.625 / 2] * 2, rtol=1e-14)
    np.testing.assert_allclose(g.gamma_ij[0], half_sections, rtol=1e-14)
    np.testing.assert_allclose(g.gamma_ji[0], -half_sections, rtol=1e-14)
    np.testing.assert_allclose(g.boundary, [-2 * half_sections, 2 * half_sections], rtol=1e-14)


def test_nested_box_does_not_interact() -> None:
    """A box strictly inside another: beta = 0, B = 0, the small one's volume halved."""
    hs, hb = 0.25, 1.0
    g = fvpm.box_geometry([[0.0, 0.0, 0.0], [0.1, 0.2, 0.3]], [hb, hs])
    small = (2 * hs) ** 3
    np.testing.assert_allclose(g.volumes, [(2 * hb) ** 3 - small / 2, small / 2], rtol=1e-14)
    np.testing.assert_allclose(g.boundary, np.zeros((2, 3)), atol=1e-14)
    np.testing.assert_allclose(g.gamma_ij, np.zeros((len(g.pairs), 3)), atol=1e-14)
    np.testing.assert_allclose(g.gamma_ji, np.zeros((len(g.pairs), 3)), atol=1e-14)


# ---------------------------------------------------------------------------------------
# input handling
# ---------------------------------------------------------------------------------------


def test_accepts_array_likes_and_any_layout(cloud64, geometry64) -> None:
    x, h = cloud64
    as_lists = fvpm.box_geometry(x.tolist(), tuple(h.tolist()))
    fortran = fvpm.box_geometry(np.asfortranarray(x), h)
    strided = fvpm.box_geometry(np.repeat(x, 2, axis=0)[::2], np.repeat(h, 2)[::2])
    big_endian = fvpm.box_geometry(x.astype(">f8"), h.astype(">f8"))
    for other in (as_lists, fortran, strided, big_endian):
        np.testing.assert_array_equal(other.volumes, geometry64.volumes)
        np.testing.assert_array_equal(other.pairs, geometry64.pairs)
        np.testing.assert_array_equal(other.gamma_ij, geometry64.gamma_ij)
    ints = fvpm.box_geometry(np.array([[0, 0, 0], [1, 0, 0]]), np.array([1, 1]))
    assert ints.volumes.dtype == np.float64


def test_concurrent_calls_agree(cloud200, geometry200) -> None:
    """Calls from several threads (the GIL is released around the core) give equal results."""
    x, h = cloud200
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(lambda _: fvpm.box_geometry(x, h), range(8)))
    for r in results:
        np.testing.assert_array_equal(r.volumes, geometry200.volumes)
        np.testing.assert_array_equal(r.pairs, geometry200.pairs)
        np.testing.assert_array_equal(r.gamma_ij, geometry200.gamma_ij)
        np.testing.assert_array_equal(r.boundary, geometry200.boundary)


@pytest.mark.parametrize(
    "positions",
    [
        np.zeros((4, 2)),
        np.zeros(3),
        np.zeros((4, 3, 1)),
        np.zeros((4, 4)),
        5.0,
    ],
    ids=["(4,2)", "(3,)", "(4,3,1)", "(4,4)", "scalar"],
)
def test_bad_position_shape(positions) -> None:
    with pytest.raises(ValueError, match=r"positions must have shape \(N, 3\)") as info:
        fvpm.box_geometry(positions, np.ones(4))
    assert isinstance(info.value, fvpm.FvpmInputError)


@pytest.mark.parametrize(
    "half_widths", [np.ones((4, 1)), np.ones((2, 2)), 1.0], ids=["(4,1)", "(2,2)", "scalar"]
)
def test_bad_half_width_shape(half_widths) -> None:
    with pytest.raises(ValueError, match=r"half_widths must have shape \(N,\)"):
        fvpm.box_geometry(np.zeros((4, 3)), half_widths)


def test_not_convertible_to_float() -> None:
    with pytest.raises(ValueError, match="positions: cannot be converted to a float64 array"):
        fvpm.box_geometry([["a", "b", "c"]], [1.0])
    with pytest.raises(ValueError, match="half_widths: cannot be converted"):
        fvpm.box_geometry([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], [[1.0], [1.0, 2.0]])


def test_length_mismatch() -> None:
    with pytest.raises(ValueError, match="3 positions but 2 half-widths") as info:
        fvpm.box_geometry(np.zeros((3, 3)), np.ones(2))
    assert isinstance(info.value, fvpm.FvpmError)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_position(bad) -> None:
    x = np.zeros((3, 3))
    x[1, 2] = bad
    with pytest.raises(ValueError, match=r"particle 1: position component 2 is .* \(must be finite\)"):
        fvpm.box_geometry(x, np.ones(3))


@pytest.mark.parametrize("bad", [0.0, -0.5, np.nan, np.inf])
def test_bad_half_width(bad) -> None:
    h = np.ones(3)
    h[2] = bad
    with pytest.raises(ValueError, match=r"particle 2: half-width is .* \(must be finite and > 0\)"):
        fvpm.box_geometry(np.zeros((3, 3)), h)
