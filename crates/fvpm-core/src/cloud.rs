//! The particle cloud: a structure of arrays, one entry per particle, indexed 0..N.
//!
//! Deleted particles keep their slot (so ids, array views and outputs stay stable) and are
//! marked `active = false`; every later computation skips them.

use crate::error::GeometryError;

/// Particle data as a structure of arrays. Units: m, kg.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cloud {
    /// Kernel centres x_i (m).
    pub x: Vec<[f64; 3]>,
    /// Box half-widths h_i (m): the support of W_i is the open cube |x − x_i|_∞ < h_i.
    pub h: Vec<f64>,
    /// Particle masses m_i (kg).
    pub mass: Vec<f64>,
    /// Stable particle identifiers (unchanged by deletion).
    pub id: Vec<u64>,
    /// `false` once a particle is deleted: it then drops out of every computation.
    pub active: Vec<bool>,
}

/// Axis-aligned boxes lo_i = x_i − h_i, hi_i = x_i + h_i, computed once per step.
///
/// Every geometric routine (neighbour search, face sweeps, tests) classifies faces from
/// these very numbers, never from x ± h recomputed, so that all routines agree exactly.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Boxes {
    pub lo: Vec<[f64; 3]>,
    pub hi: Vec<[f64; 3]>,
}

/// Largest particle count the 32-bit neighbour indices address.
pub const MAX_PARTICLES: usize = u32::MAX as usize - 1;

impl Cloud {
    /// A cloud of particles with unit mass, ids 0..N, all active, after checking the input.
    pub fn new(x: Vec<[f64; 3]>, h: Vec<f64>) -> Result<Self, GeometryError> {
        validate(&x, &h)?;
        let n = x.len();
        Ok(Cloud {
            x,
            h,
            mass: vec![1.0; n],
            id: (0..n as u64).collect(),
            active: vec![true; n],
        })
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// The boxes of all particles (inactive ones included; callers skip them by `active`).
    pub fn boxes(&self) -> Boxes {
        Boxes::new(&self.x, &self.h)
    }
}

impl Boxes {
    pub fn new(x: &[[f64; 3]], h: &[f64]) -> Self {
        let mut b = Boxes::default();
        b.update(x, h);
        b
    }

    /// Recompute lo/hi in place (no allocation once sized).
    pub fn update(&mut self, x: &[[f64; 3]], h: &[f64]) {
        let n = x.len();
        self.lo.resize(n, [0.0; 3]);
        self.hi.resize(n, [0.0; 3]);
        for (((lo, hi), p), &hh) in self.lo.iter_mut().zip(self.hi.iter_mut()).zip(x).zip(h) {
            *lo = [p[0] - hh, p[1] - hh, p[2] - hh];
            *hi = [p[0] + hh, p[1] + hh, p[2] + hh];
        }
    }

    /// Recompute lo/hi in place from per-axis half-widths: lo = x − h, hi = x + h.
    pub fn update_axes(&mut self, x: &[[f64; 3]], h: &[[f64; 3]]) {
        let n = x.len();
        self.lo.resize(n, [0.0; 3]);
        self.hi.resize(n, [0.0; 3]);
        for (((lo, hi), p), hh) in self.lo.iter_mut().zip(self.hi.iter_mut()).zip(x).zip(h) {
            *lo = std::array::from_fn(|a| p[a] - hh[a]);
            *hi = std::array::from_fn(|a| p[a] + hh[a]);
        }
    }

    pub fn len(&self) -> usize {
        self.lo.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lo.is_empty()
    }
}

/// Check positions and half-widths: equal lengths, finite coordinates, finite h > 0.
pub fn validate(x: &[[f64; 3]], h: &[f64]) -> Result<(), GeometryError> {
    if x.len() != h.len() {
        return Err(GeometryError::LengthMismatch {
            positions: x.len(),
            half_widths: h.len(),
        });
    }
    if x.len() > MAX_PARTICLES {
        return Err(GeometryError::TooManyParticles {
            count: x.len(),
            max: MAX_PARTICLES,
        });
    }
    for (i, p) in x.iter().enumerate() {
        for (a, &v) in p.iter().enumerate() {
            if !v.is_finite() {
                return Err(GeometryError::NonFinitePosition {
                    particle: i,
                    axis: a,
                    value: v,
                });
            }
        }
    }
    for (i, &v) in h.iter().enumerate() {
        if !(v.is_finite() && v > 0.0) {
            return Err(GeometryError::BadHalfWidth {
                particle: i,
                value: v,
            });
        }
        let box_ok = x[i]
            .iter()
            .all(|&c| (c - v).is_finite() && (c + v).is_finite());
        if !(box_ok && (2.0 * v).powi(3).is_finite()) {
            return Err(GeometryError::BoxOverflow { particle: i });
        }
    }
    Ok(())
}
