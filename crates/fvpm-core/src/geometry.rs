//! Exact box-kernel FVPM geometry (being written).
use crate::cloud::{validate, Boxes};
use crate::error::GeometryError;
use crate::neighbours::Neighbours;

/// Per-particle and per-entry geometry of a box cloud.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Geometry {
    /// V_i = ∫ψ_i dx (m³).
    pub volume: Vec<f64>,
    /// B_i = ∮ψ_i n dS over the boundary of the union of boxes (m²).
    pub boundary: Vec<[f64; 3]>,
    /// Exposed area a_i = Σ|pieces of i's faces on the free surface|·ψ (m²).
    pub exposed_area: Vec<f64>,
    /// For CSR entry e in row p naming neighbour q: Γ_qp, the part of Γ from p's faces (m²).
    pub gamma: Vec<[f64; 3]>,
    /// For CSR entry e (row p, neighbour q): Σ_faces (Γ_qp,f)_a (c_f − x_q^a) (m³), for V_q.
    pub moment: Vec<f64>,
}

/// Geometry of a cloud as an unordered pair list (i < j), for tests and bindings.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairGeometry {
    pub volumes: Vec<f64>,
    pub boundary: Vec<[f64; 3]>,
    pub pairs: Vec<[u32; 2]>,
    pub gamma_ij: Vec<[f64; 3]>,
    pub gamma_ji: Vec<[f64; 3]>,
}

pub fn compute(_boxes: &Boxes, _x: &[[f64; 3]], _active: &[bool], _nb: &Neighbours) -> Geometry {
    unimplemented!("geometry::compute is being written")
}

pub fn box_geometry(x: &[[f64; 3]], h: &[f64]) -> Result<PairGeometry, GeometryError> {
    validate(x, h)?;
    unimplemented!("box_geometry is being written")
}
