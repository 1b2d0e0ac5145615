//! Exact, order-independent sums of f64 values (a long fixed-point accumulator).
//!
//! Every finite double is m·2^(s − 1074) with an integer m < 2^53 and s in [0, 2045]
//! (s = E − 1 for a normal number of biased exponent E, 0 for a subnormal). The
//! accumulator holds the exact sum of such terms as an integer in base 2^32, one i64 per
//! digit, so adding a term touches three digits and no rounding happens at all. The sum
//! is rounded to f64 once, when it is read. Two accumulators merge by adding their
//! digits, so the result depends only on the *set* of terms, not on their order or on
//! how they were split: a sum over the particles of a rank, merged over the ranks of a
//! distributed run, is bit-identical to the sum over all particles in one process
//! (`docs/theory.md` §5, "Distributed runs").
//!
//! Non-finite terms are kept aside as flags (a NaN, a +∞, a −∞ seen): the result is NaN
//! if a NaN or both infinities were added, else the infinity, as an ordinary sum gives.

use rayon::prelude::*;

/// Digits of 32 bits: 2045 + 85 bits of the widest shifted term, with room for carries.
const DIGITS: usize = 68;
/// Terms after which the digits are normalised (each add changes a digit by < 2^32, and
/// an i64 holds 2^31 such changes).
const RENORMALISE_AFTER: u32 = 1 << 30;

/// The exact sum of the f64 values added to it ([module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExactSum {
    digits: [i64; DIGITS],
    /// Terms since the last normalisation.
    pending: u32,
    nan: bool,
    pos_inf: bool,
    neg_inf: bool,
}

impl Default for ExactSum {
    fn default() -> Self {
        Self {
            digits: [0; DIGITS],
            pending: 0,
            nan: false,
            pos_inf: false,
            neg_inf: false,
        }
    }
}

/// 2^e as an f64 (0 below the subnormals, ∞ above the largest finite power).
fn pow2(e: i32) -> f64 {
    if e > 1023 {
        f64::INFINITY
    } else if e >= -1022 {
        f64::from_bits(((e + 1023) as u64) << 52)
    } else if e >= -1074 {
        f64::from_bits(1u64 << (e + 1074))
    } else {
        0.0
    }
}

impl ExactSum {
    /// An empty sum (0).
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one term.
    #[inline]
    pub fn add(&mut self, x: f64) {
        if !x.is_finite() {
            if x.is_nan() {
                self.nan = true;
            } else if x > 0.0 {
                self.pos_inf = true;
            } else {
                self.neg_inf = true;
            }
            return;
        }
        let bits = x.to_bits();
        let biased = ((bits >> 52) & 0x7ff) as u32;
        let frac = bits & ((1u64 << 52) - 1);
        let (m, s) = if biased == 0 {
            (frac, 0)
        } else {
            (frac | (1u64 << 52), biased - 1)
        };
        if m == 0 {
            return;
        }
        let (w, k) = ((s / 32) as usize, s % 32);
        let wide = u128::from(m) << k;
        let parts = [
            (wide & 0xffff_ffff) as i64,
            ((wide >> 32) & 0xffff_ffff) as i64,
            (wide >> 64) as i64,
        ];
        if bits >> 63 == 0 {
            for (d, p) in self.digits[w..w + 3].iter_mut().zip(parts) {
                *d += p;
            }
        } else {
            for (d, p) in self.digits[w..w + 3].iter_mut().zip(parts) {
                *d -= p;
            }
        }
        self.pending += 1;
        if self.pending >= RENORMALISE_AFTER {
            self.normalise();
        }
    }

    /// Carry every digit into [0, 2^32) but the last, which keeps the sign.
    fn normalise(&mut self) {
        let mut carry = 0i64;
        for d in self.digits.iter_mut().take(DIGITS - 1) {
            let v = *d + carry;
            carry = v >> 32;
            *d = v - (carry << 32);
        }
        self.digits[DIGITS - 1] += carry;
        self.pending = 0;
    }

    /// Add another accumulator's terms (exact).
    pub fn merge(&mut self, other: &ExactSum) {
        let mut o = *other;
        o.normalise();
        self.normalise();
        for (d, e) in self.digits.iter_mut().zip(&o.digits) {
            *d += e;
        }
        self.pending = 1;
        self.nan |= o.nan;
        self.pos_inf |= o.pos_inf;
        self.neg_inf |= o.neg_inf;
        self.normalise();
    }

    /// The sum rounded to f64. Deterministic: a function of the exact sum alone.
    pub fn value(&self) -> f64 {
        if self.nan || (self.pos_inf && self.neg_inf) {
            return f64::NAN;
        }
        if self.pos_inf {
            return f64::INFINITY;
        }
        if self.neg_inf {
            return f64::NEG_INFINITY;
        }
        let mut a = *self;
        a.normalise();
        let negative = a.digits[DIGITS - 1] < 0;
        if negative {
            // the magnitude: negate the integer and carry again (digits in [0, 2^32))
            for d in a.digits.iter_mut() {
                *d = -*d;
            }
            a.normalise();
        }
        // from the most significant digit down: three digits hold 96 > 53 bits, and the
        // rest cannot move the rounded value by more than its last bit
        let mut v = 0.0;
        for w in (0..DIGITS).rev() {
            let d = a.digits[w];
            if d != 0 {
                v += d as f64 * pow2(32 * w as i32 - 1074);
            }
        }
        if negative {
            -v
        } else {
            v
        }
    }

    /// The accumulator as integers, for a reduction over processes: digits normalised,
    /// then the three flags (0 or 1). Adding such arrays element-wise (as `i64`, e.g. an
    /// MPI sum) and reading them back with [`ExactSum::from_words`] merges the sums.
    pub fn to_words(&self) -> Vec<i64> {
        let mut a = *self;
        a.normalise();
        let mut w = a.digits.to_vec();
        w.extend([i64::from(a.nan), i64::from(a.pos_inf), i64::from(a.neg_inf)]);
        w
    }

    /// Number of words of [`ExactSum::to_words`].
    pub const WORDS: usize = DIGITS + 3;

    /// The sum held by words of [`ExactSum::to_words`] (or the element-wise sum of
    /// several); `None` if the length is wrong.
    pub fn from_words(w: &[i64]) -> Option<ExactSum> {
        if w.len() != Self::WORDS {
            return None;
        }
        let mut a = ExactSum::default();
        a.digits.copy_from_slice(&w[..DIGITS]);
        a.pending = 1;
        a.nan = w[DIGITS] != 0;
        a.pos_inf = w[DIGITS + 1] != 0;
        a.neg_inf = w[DIGITS + 2] != 0;
        a.normalise();
        Some(a)
    }
}

/// Terms per parallel task of [`exact_sum_of`]; fixed so that the split never depends
/// on the thread count (the result does not depend on it either way).
const CHUNK: usize = 4096;

/// The exact sum of f(i) over the i in 0..n for which `keep(i)` holds, in parallel.
pub fn exact_sum_of<F, K>(n: usize, keep: K, f: F) -> ExactSum
where
    F: Fn(usize) -> f64 + Sync,
    K: Fn(usize) -> bool + Sync,
{
    (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut s = ExactSum::new();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                if keep(i) {
                    s.add(f(i));
                }
            }
            s
        })
        .reduce(ExactSum::new, |mut a, b| {
            a.merge(&b);
            a
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rational reference: the sum of k·2^-10 for integers k is exact in f64 when small.
    #[test]
    fn small_dyadic_sums_are_exact() {
        let xs: Vec<f64> = (0..1000).map(|k| (k as f64 - 400.0) / 1024.0).collect();
        let mut s = ExactSum::new();
        for &x in &xs {
            s.add(x);
        }
        let want: f64 = (0..1000).map(|k| k as f64 - 400.0).sum::<f64>() / 1024.0;
        assert_eq!(s.value(), want);
    }

    /// The classic cancellation 1e16 + 1 − 1e16 that a naive sum gets wrong.
    #[test]
    fn cancellation_keeps_the_small_terms() {
        let mut s = ExactSum::new();
        for x in [1e16, 1.0, -1e16, 1e-300, -1e-300, 3.0] {
            s.add(x);
        }
        assert_eq!(s.value(), 4.0);
        let mut t = ExactSum::new();
        for x in [1e308, 1e308, -1e308, -1e308, f64::MIN_POSITIVE / 4.0] {
            t.add(x);
        }
        assert_eq!(t.value(), f64::MIN_POSITIVE / 4.0);
        let mut u = ExactSum::new();
        u.add(-2.5);
        u.add(1e-20);
        assert_eq!(u.value(), -2.5 + 1e-20);
    }

    /// Order, splits and merges do not change a bit of the result.
    #[test]
    fn order_and_splitting_do_not_matter() {
        let xs: Vec<f64> = (0..5000u64)
            .map(|i| {
                let h = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
                let u = h as f64 / (1u64 << 53) as f64 - 0.5;
                u * 10f64.powi((i % 37) as i32 - 18)
            })
            .collect();
        let mut fwd = ExactSum::new();
        xs.iter().for_each(|&x| fwd.add(x));
        let mut rev = ExactSum::new();
        xs.iter().rev().for_each(|&x| rev.add(x));
        assert_eq!(fwd.value().to_bits(), rev.value().to_bits());
        for parts in [2, 3, 7] {
            let mut total = ExactSum::new();
            for c in xs.chunks(xs.len().div_ceil(parts)) {
                let mut s = ExactSum::new();
                c.iter().for_each(|&x| s.add(x));
                // as a reduction over processes would: integer words added element-wise
                let w = s.to_words();
                let mut acc = total.to_words();
                acc.iter_mut().zip(&w).for_each(|(a, b)| *a += b);
                total = ExactSum::from_words(&acc).unwrap();
            }
            assert_eq!(total.value().to_bits(), fwd.value().to_bits());
        }
        let par = exact_sum_of(xs.len(), |_| true, |i| xs[i]);
        assert_eq!(par.value().to_bits(), fwd.value().to_bits());
        // against a compensated (Neumaier) sum, which is accurate to a few ulps here
        let (mut s, mut c) = (0.0f64, 0.0f64);
        for &x in &xs {
            let t = s + x;
            c += if s.abs() >= x.abs() {
                (s - t) + x
            } else {
                (x - t) + s
            };
            s = t;
        }
        let comp = s + c;
        assert!((fwd.value() - comp).abs() <= 4.0 * f64::EPSILON * comp.abs());
    }

    #[test]
    fn non_finite_terms_give_what_a_sum_gives() {
        let mut s = ExactSum::new();
        s.add(1.0);
        s.add(f64::INFINITY);
        assert_eq!(s.value(), f64::INFINITY);
        s.add(f64::NEG_INFINITY);
        assert!(s.value().is_nan());
        let mut t = ExactSum::new();
        t.add(f64::NAN);
        assert!(t.value().is_nan());
        assert_eq!(ExactSum::new().value(), 0.0);
    }
}
