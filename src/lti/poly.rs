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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_known_polynomials() {
        // (z − 1)(z + 2)(z² + 1) = z⁴ + z³ − z² + z − 2
        let mut r = poly_roots(&[1.0, 1.0, -1.0, 1.0, -2.0]).unwrap();
        r.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        let want = [
            Complex::new(-2.0, 0.0),
            Complex::new(0.0, -1.0),
            Complex::new(0.0, 1.0),
            Complex::new(1.0, 0.0),
        ];
        for (g, w) in r.iter().zip(&want) {
            assert!((g - w).norm() < 1e-12, "{g} vs {w}");
        }
        // Leading zeros lower the degree; trailing zeros are roots at 0.
        let r = poly_roots(&[0.0, 2.0, -4.0, 0.0]).unwrap();
        assert_eq!(r.len(), 2);
        assert!(r.iter().any(|z| z.norm() < 1e-15) && r.iter().any(|z| (z.re - 2.0).abs() < 1e-12));
        assert!(poly_roots(&[3.0]).unwrap().is_empty());
    }

    #[test]
    fn expansion_from_conjugate_roots_is_real() {
        let p = poly_from_roots(&[Complex::new(0.5, 0.5), Complex::new(0.5, -0.5)]);
        assert_eq!(p.len(), 3);
        assert!(
            (p[0] - 1.0).abs() < 1e-15 && (p[1] + 1.0).abs() < 1e-15 && (p[2] - 0.5).abs() < 1e-15
        );
    }
}
