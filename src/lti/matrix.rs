//! Conversions between fixed-size matrices (`SMatrix`, as the real-time code and the designs
//! hold them), dynamic ones (`DMatrix`, as the LTI and Riccati toolboxes take them) and lists
//! of rows (`Vec<Vec<f64>>`, as the calibration file stores them). Entries are copied exactly.

use nalgebra::{DMatrix, SMatrix};

/// `m` as a dynamic matrix.
pub fn to_dynamic<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_fn(R, C, |i, j| m[(i, j)])
}

/// The top-left `R × C` block of `m` as a fixed-size matrix.
///
/// # Panics
/// When `m` has fewer than `R` rows or `C` columns.
pub fn to_static<const R: usize, const C: usize>(m: &DMatrix<f64>) -> SMatrix<f64, R, C> {
    assert!(
        m.nrows() >= R && m.ncols() >= C,
        "a {}×{} matrix has no {R}×{C} block",
        m.nrows(),
        m.ncols()
    );
    SMatrix::from_fn(|i, j| m[(i, j)])
}

/// `m` as a list of rows.
pub fn to_rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|i| (0..C).map(|j| m[(i, j)]).collect())
        .collect()
}

/// The matrix of a list of rows; `None` unless there are `R` rows of `C` entries each.
pub fn from_rows<const R: usize, const C: usize>(rows: &[Vec<f64>]) -> Option<SMatrix<f64, R, C>> {
    if rows.len() != R || rows.iter().any(|r| r.len() != C) {
        return None;
    }
    Some(SMatrix::from_fn(|i, j| rows[i][j]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2x3;

    #[test]
    fn conversions_round_trip() {
        let m = Matrix2x3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        assert_eq!(to_static::<2, 3>(&to_dynamic(&m)), m);
        assert_eq!(from_rows::<2, 3>(&to_rows(&m)), Some(m));
        assert_eq!(to_rows(&m), vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]);
        assert_eq!(from_rows::<3, 2>(&to_rows(&m)), None);
        assert_eq!(to_static::<1, 2>(&to_dynamic(&m))[(0, 1)], 2.0);
    }
}
