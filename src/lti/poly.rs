//! Real polynomials: roots (companion matrix) and expansion from roots.
//!
//! Coefficients are in **descending** powers, NumPy style: `[c0, c1, …, cn]` is
//! `c0·zⁿ + c1·zⁿ⁻¹ + … + cn`.

use nalgebra::{Complex, DMatrix};

use super::{LtiError, eigenvalues};

/// Roots of the real polynomial `c0·zⁿ + … + cn` (descending powers), as the eigenvalues of its
/// balanced companion matrix. Leading zero coefficients are dropped (they lower the degree);
/// trailing zeros give roots at 0. The order of the roots is unspecified.
///
/// Errors: empty or all-zero coefficients, non-finite coefficients, eigenvalue non-convergence.
pub fn poly_roots(coeffs: &[f64]) -> Result<Vec<Complex<f64>>, LtiError> {
    if coeffs.iter().any(|c| !c.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "polynomial coefficients",
        });
    }
    let first = coeffs
        .iter()
        .position(|&c| c != 0.0)
        .ok_or(LtiError::ZeroPolynomial)?;
    let c = &coeffs[first..];
    let degree = c.len() - 1;
    if degree == 0 {
        return Ok(Vec::new());
    }
    // Companion matrix: first row −c[1..]/c0, ones on the subdiagonal.
    let mut companion = DMatrix::<f64>::zeros(degree, degree);
    for j in 0..degree {
        companion[(0, j)] = -c[j + 1] / c[0];
    }
    for i in 1..degree {
        companion[(i, i - 1)] = 1.0;
    }
    eigenvalues(&companion)
}

/// Monic real polynomial (descending powers, length `roots.len() + 1`) with the given roots.
/// Complex roots should come in conjugate pairs; the imaginary parts of the expanded
/// coefficients (rounding only, for a conjugate-closed set) are dropped.
pub fn poly_from_roots(roots: &[Complex<f64>]) -> Vec<f64> {
    let mut p = vec![Complex::new(1.0, 0.0)];
    for &r in roots {
        p.push(Complex::new(0.0, 0.0));
        for k in (1..p.len()).rev() {
            let prev = p[k - 1];
            p[k] -= r * prev;
        }
    }
    p.into_iter().map(|c| c.re).collect()
}
