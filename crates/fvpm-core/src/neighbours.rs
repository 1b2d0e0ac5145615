//! Neighbour search for box kernels of variable size.
//!
//! (To be implemented: see the module contract below.)
//!
//! Contract: `build(lo, hi, active, skin)` returns every pair (i, j), i ≠ j, both active,
//! whose boxes overlap or touch on every axis, `lo_i[a] - skin <= hi_j[a] && lo_j[a] - skin <= hi_i[a]`
//! (with `skin == 0.0` exactly `lo_i <= hi_j && lo_j <= hi_i`), as a symmetric CSR list.

/// Symmetric CSR neighbour list: row p lists its neighbours q in ascending index order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Neighbours {
    /// Row starts, length N + 1: the entries of particle p are `offsets[p]..offsets[p + 1]`.
    pub offsets: Vec<usize>,
    /// Neighbour index of each entry (ascending within a row).
    pub index: Vec<u32>,
    /// Reverse entry: if entry e sits in row p and names q, `rev[e]` is the entry of row q
    /// that names p. So `index[rev[e]] == p` and `rev[rev[e]] == e`.
    pub rev: Vec<u32>,
}

impl Neighbours {
    /// Number of particles (rows).
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The entry range of row p.
    #[inline]
    pub fn row(&self, p: usize) -> std::ops::Range<usize> {
        self.offsets[p]..self.offsets[p + 1]
    }
    /// Number of unordered pairs.
    pub fn pair_count(&self) -> usize {
        self.index.len() / 2
    }
}
