//! Whitening by the Cholesky factor of the dwell covariance, L⁻¹·x and L⁻ᵀ·x in place, with the
//! block structure used when it exists: without calibration uncertainties the three sensors'
//! errors are independent, so Σ is three n × n blocks (gyro, accel x, accel y) instead of one
//! 3n × 3n matrix, and whitening costs a ninth as much.

use nalgebra::DMatrix;

/// One group of observation rows with the lower Cholesky factor of their covariance.
#[derive(Debug, Clone, PartialEq)]
struct Group {
    /// Row numbers (in the observation order) of this group, in the factor's order.
    rows: Vec<usize>,
    /// Lower factor, row-major m × m.
    lower: Vec<f64>,
}

/// L⁻¹ of a block-diagonal (after a row permutation) covariance.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Whitener {
    groups: Vec<Group>,
}

/// The lower Cholesky factor of `cov`, row-major; `None` unless positive definite.
fn lower_of(cov: &DMatrix<f64>) -> Option<Vec<f64>> {
    // Cholesky-Banachiewicz, row by row straight into the row-major factor (no copy of the
    // matrix and no decomposition object: this runs once per capture).
    let m = cov.nrows();
    let mut l = vec![0.0; m * m];
    for i in 0..m {
        for j in 0..=i {
            let mut sum = cov[(i, j)];
            for k in 0..j {
                sum -= l[i * m + k] * l[j * m + k];
            }
            if i == j {
                if !(sum > 0.0 && sum.is_finite()) {
                    return None;
                }
                l[i * m + i] = sum.sqrt();
            } else {
                l[i * m + j] = sum / l[j * m + j];
            }
        }
    }
    Some(l)
}

impl Whitener {
    /// One dense covariance over all rows.
    pub(crate) fn dense(cov: &DMatrix<f64>) -> Option<Self> {
        let lower = lower_of(cov)?;
        Some(Self { groups: vec![Group { rows: (0..cov.nrows()).collect(), lower }] })
    }

    /// Independent sensors: `blocks[k]` (n × n) is the covariance of rows 3i + k. A block
    /// that is the same matrix as the previous one (the two accelerometer axes) is factored
    /// once.
    pub(crate) fn per_sensor(blocks: [&DMatrix<f64>; 3]) -> Option<Self> {
        let mut groups: Vec<Group> = Vec::with_capacity(3);
        for (k, block) in blocks.into_iter().enumerate() {
            let n = block.nrows();
            let lower = match groups.last() {
                Some(last) if std::ptr::eq(block, blocks[k - 1]) => last.lower.clone(),
                _ => lower_of(block)?,
            };
            groups.push(Group { rows: (0..n).map(|i| 3 * i + k).collect(), lower });
        }
        Some(Self { groups })
    }

    /// x ← L⁻¹·x for `data` holding rows of `width` values (row-major).
    pub(crate) fn forward(&self, data: &mut [f64], width: usize) {
        for g in &self.groups {
            let m = g.rows.len();
            for a in 0..m {
                let ra = g.rows[a] * width;
                for b in 0..a {
                    let l = g.lower[a * m + b];
                    if l != 0.0 {
                        let rb = g.rows[b] * width;
                        for c in 0..width {
                            data[ra + c] -= l * data[rb + c];
                        }
                    }
                }
                let d = 1.0 / g.lower[a * m + a];
                for c in 0..width {
                    data[ra + c] *= d;
                }
            }
        }
    }

    #[cfg(test)]
    /// v ← L⁻ᵀ·v for a vector.
    pub(crate) fn backward_transposed(&self, v: &mut [f64]) {
        for g in &self.groups {
            let m = g.rows.len();
            for a in (0..m).rev() {
                let ra = g.rows[a];
                let mut x = v[ra];
                for b in a + 1..m {
                    x -= g.lower[b * m + a] * v[g.rows[b]];
                }
                v[ra] = x / g.lower[a * m + a];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_whitening_equals_dense_whitening() {
        // Three independent 2 × 2 blocks interleaved as rows 3i + k: whitening by blocks must
        // equal whitening by the dense 6 × 6 matrix (a permutation of a block diagonal).
        let blocks = [
            DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 3.0]),
            DMatrix::from_row_slice(2, 2, &[2.0, -0.5, -0.5, 1.0]),
            DMatrix::from_row_slice(2, 2, &[1.0, 0.2, 0.2, 5.0]),
        ];
        let mut dense = DMatrix::zeros(6, 6);
        for (k, b) in blocks.iter().enumerate() {
            for i in 0..2 {
                for j in 0..2 {
                    dense[(3 * i + k, 3 * j + k)] = b[(i, j)];
                }
            }
        }
        let x: Vec<f64> = (0..12).map(|i| (i as f64 * 0.7).sin()).collect();
        let (mut a, mut b) = (x.clone(), x.clone());
        Whitener::per_sensor([&blocks[0], &blocks[1], &blocks[2]]).unwrap().forward(&mut a, 2);
        let w = Whitener::dense(&dense).unwrap();
        w.forward(&mut b, 2);
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-14, "{p} {q}");
        }
        // |L⁻¹x|² = xᵀΣ⁻¹x, and L⁻ᵀL⁻¹x = Σ⁻¹x.
        let v: Vec<f64> = (0..6).map(|i| x[2 * i]).collect();
        let mut wv = v.clone();
        w.forward(&mut wv, 1);
        let inv = dense.clone().try_inverse().unwrap();
        let vv = nalgebra::DVector::from_vec(v.clone());
        let quad = (vv.transpose() * &inv * &vv)[(0, 0)];
        assert!((wv.iter().map(|e| e * e).sum::<f64>() - quad).abs() < 1e-12);
        w.backward_transposed(&mut wv);
        let expected = &inv * &vv;
        for i in 0..6 {
            assert!((wv[i] - expected[i]).abs() < 1e-12);
        }
    }
}
