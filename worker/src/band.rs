//! Cholesky factorisation of a symmetric positive definite band matrix, for the planner's
//! normal equations.
//!
//! The planner's JᵀJ is a full band (half-bandwidth 15), so its factor is the same band and
//! needs no symbolic analysis or index lists: column k of L is rows k..=k+b, stored densely.
//! The arithmetic is nalgebra-sparse's left-looking `CscCholesky` and its two triangular solves
//! on that pattern, operation for operation in the same order — the same bits (the test below
//! compares them on random band matrices), so the planned demonstrations, and every dataset
//! built on them, are unchanged. The sparse one walks index arrays, searches each column for its
//! diagonal and scatters through a work vector of length n: the band one takes about 0.7 of its
//! instructions (callgrind of the main job) and a plan 38 % less time (`vfaug bench plan`).

/// The lower factor L of A = L Lᵀ, column-major in the band: `l[k * (b + 1) + i]` is
/// L[k + i, k].
#[derive(Debug, Clone, Default)]
pub(crate) struct BandCholesky {
    n: usize,
    b: usize,
    l: Vec<f64>,
    /// Column k of A minus the updates, as it is being reduced.
    x: Vec<f64>,
}

/// A is not positive definite (a pivot is not > 0, or not a number).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NotPositiveDefinite;

impl BandCholesky {
    /// Factors the n × n band matrix of half-bandwidth `b` whose lower entries are
    /// `a(r, k)` for k ≤ r ≤ k + b (r < n), reusing this factor's memory.
    pub(crate) fn factor(
        &mut self,
        n: usize,
        b: usize,
        a: impl Fn(usize, usize) -> f64,
    ) -> Result<(), NotPositiveDefinite> {
        let w = b + 1;
        self.n = n;
        self.b = b;
        self.l.clear();
        self.l.resize(n * w, 0.0);
        self.x.clear();
        self.x.resize(w, 0.0);
        for k in 0..n {
            let hi = (k + b).min(n - 1);
            // x[i] holds row k + i of the column being reduced.
            for r in k..=hi {
                self.x[r - k] = a(r, k);
            }
            // Left-looking: subtract column j's contribution for each j < k that reaches row k,
            // in ascending j, rows ascending (nalgebra-sparse's order).
            for j in k.saturating_sub(b)..k {
                let col_j = &self.l[j * w..j * w + w];
                let factor = -col_j[k - j];
                for z in k..=(j + b).min(n - 1) {
                    self.x[z - k] += col_j[z - j] * factor;
                }
            }
            let diag = self.x[0];
            // NaN fails too, as `diag > 0` does in nalgebra-sparse.
            if diag.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                return Err(NotPositiveDefinite);
            }
            let denom = diag.sqrt();
            // The diagonal too is x / denom (not the square root itself), as in nalgebra-sparse.
            let col_k = &mut self.l[k * w..k * w + w];
            for r in k..=hi {
                col_k[r - k] = self.x[r - k] / denom;
            }
        }
        Ok(())
    }

    /// Solves A x = rhs in place (L y = rhs, then Lᵀ x = y).
    pub(crate) fn solve_in_place(&self, v: &mut [f64]) {
        let (n, b, w) = (self.n, self.b, self.b + 1);
        for k in 0..n {
            let col = &self.l[k * w..k * w + w];
            v[k] /= col[0];
            let vk = v[k];
            for i in k + 1..=(k + b).min(n - 1) {
                v[i] -= col[i - k] * vk;
            }
        }
        for i in (0..n).rev() {
            let col = &self.l[i * w..i * w + w];
            let mut s = v[i];
            for k in i + 1..=(i + b).min(n - 1) {
                s -= col[k - i] * v[k];
            }
            v[i] = s / col[0];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use nalgebra_sparse::CscMatrix;
    use nalgebra_sparse::factorization::CscCholesky;
    use nalgebra_sparse::pattern::SparsityPattern;

    /// A random symmetric diagonally dominant band matrix, as (full CSC pattern, values).
    fn band_matrix(n: usize, b: usize, seed: u64) -> (SparsityPattern, Vec<f64>) {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut dense = vec![0.0; n * n];
        for k in 0..n {
            for r in k..=(k + b).min(n - 1) {
                let v = if r == k {
                    2.0 * b as f64 + next()
                } else {
                    next()
                };
                dense[r * n + k] = v;
                dense[k * n + r] = v;
            }
        }
        let (mut offsets, mut indices, mut values) = (vec![0], Vec::new(), Vec::new());
        for j in 0..n {
            for i in j.saturating_sub(b)..=(j + b).min(n - 1) {
                indices.push(i);
                values.push(dense[i * n + j]);
            }
            offsets.push(indices.len());
        }
        let pattern = SparsityPattern::try_from_offsets_and_indices(n, n, offsets, indices)
            .expect("band pattern");
        (pattern, values)
    }

    #[test]
    fn band_cholesky_gives_nalgebra_sparse_bits() {
        for (n, b, seed) in [(1, 3, 1), (5, 15, 2), (40, 15, 3), (97, 15, 4), (64, 7, 5)] {
            let (pattern, values) = band_matrix(n, b, seed);
            let m = CscMatrix::try_from_pattern_and_values(pattern, values).expect("matrix");
            let sparse = CscCholesky::factor(&m).expect("spd");
            let mut band = BandCholesky::default();
            band.factor(n, b, |r, k| {
                m.get_entry(r, k).map_or(0.0, |e| e.into_value())
            })
            .expect("spd");
            for k in 0..n {
                for r in k..=(k + b).min(n - 1) {
                    let s = sparse.l().get_entry(r, k).map_or(0.0, |e| e.into_value());
                    assert_eq!(
                        band.l[k * (b + 1) + r - k].to_bits(),
                        s.to_bits(),
                        "L[{r},{k}]"
                    );
                }
            }
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
            let expect = sparse.solve(&DMatrix::from_column_slice(n, 1, &rhs));
            let mut got = rhs.clone();
            band.solve_in_place(&mut got);
            for i in 0..n {
                assert_eq!(
                    got[i].to_bits(),
                    expect[(i, 0)].to_bits(),
                    "x[{i}] of n = {n}"
                );
            }
        }
    }

    #[test]
    fn band_cholesky_rejects_an_indefinite_matrix() {
        let mut band = BandCholesky::default();
        let a = |r: usize, k: usize| if r == k { -1.0 } else { 0.0 };
        assert_eq!(band.factor(4, 2, a), Err(NotPositiveDefinite));
        let nan = |_: usize, _: usize| f64::NAN;
        assert_eq!(band.factor(4, 2, nan), Err(NotPositiveDefinite));
    }
}
