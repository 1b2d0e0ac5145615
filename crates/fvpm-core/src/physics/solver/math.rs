//! Small vector and 3×3 matrix helpers of the solver, and its deterministic sum.

use crate::physics::exact_sum::exact_sum_of;

use crate::physics::material::Mat3;

/// Deterministic sum: exact ([`crate::physics::exact_sum::ExactSum`]), rounded once, so that it depends neither on
/// the thread count nor on how the particles are split among processes.
pub(super) fn det_sum<F: Fn(usize) -> f64 + Sync>(n: usize, f: F) -> f64 {
    exact_sum_of(n, |_| true, f).value()
}

pub(super) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(super) fn mat_vec(m: &Mat3, b: [f64; 3]) -> [f64; 3] {
    [dot(m[0], b), dot(m[1], b), dot(m[2], b)]
}

pub(super) const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

pub(super) fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum()))
}

/// Inverse of a 3×3 matrix and a reciprocal condition estimate (Frobenius norms).
/// det m by cofactors of the first row (the same sum `invert3` forms).
pub(super) fn det3(m: &Mat3) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        + m[0][1] * (m[1][2] * m[2][0] - m[1][0] * m[2][2])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

pub(super) fn invert3(m: &Mat3) -> Option<(Mat3, f64)> {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    let c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    let c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    let det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    if !(det.is_finite() && det != 0.0) {
        return None;
    }
    let id = 1.0 / det;
    let inv = [
        [
            c00 * id,
            (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * id,
            (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * id,
        ],
        [
            c01 * id,
            (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * id,
            (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * id,
        ],
        [
            c02 * id,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * id,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * id,
        ],
    ];
    let fro = |a: &Mat3| a.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    Some((inv, 1.0 / (fro(m) * fro(&inv))))
}
