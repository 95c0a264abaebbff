//! Matrix functions: exponential (scaling and squaring, Padé 13) and principal real logarithm
//! (inverse scaling and squaring with Denman–Beavers square roots and a Gauss–Legendre Padé
//! approximant of `log(I + X)`).
//!
//! References for the algorithms (written from the papers, not from code): N. J. Higham, "The
//! scaling and squaring method for the matrix exponential revisited", SIAM J. Matrix Anal. Appl.
//! 26(4), 2005; N. J. Higham, "Functions of Matrices", SIAM 2008, §6.3 and §11.4–11.5.

use nalgebra::DMatrix;

use super::{LtiError, eigenvalues};

/// 1-norm (maximum absolute column sum) of a matrix.
pub(crate) fn norm1(m: &DMatrix<f64>) -> f64 {
    m.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

fn check_square_finite(m: &DMatrix<f64>, what: &'static str) -> Result<(), LtiError> {
    if !m.is_square() {
        return Err(LtiError::NotSquare {
            what,
            rows: m.nrows(),
            cols: m.ncols(),
        });
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NonFinite { what });
    }
    Ok(())
}

/// Coefficients `b_0..b_13` of the [13/13] Padé approximant of `exp` (Higham 2005, Table 2.3).
const PADE13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// Low-degree Padé coefficients (degree 3, 5, 7, 9) with their 1-norm thresholds θ_m below which
/// the approximant is accurate to unit roundoff in double precision (Higham 2005, Table 2.3).
const PADE_LOW: [(f64, &[f64]); 4] = [
    (1.495_585_217_958_292e-2, &[120.0, 60.0, 12.0, 1.0]),
    (
        2.539_398_330_063_23e-1,
        &[30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0],
    ),
    (
        9.504_178_996_162_932e-1,
        &[
            17_297_280.0,
            8_648_640.0,
            1_995_840.0,
            277_200.0,
            25_200.0,
            1_512.0,
            56.0,
            1.0,
        ],
    ),
    (
        2.097_847_961_257_068,
        &[
            17_643_225_600.0,
            8_821_612_800.0,
            2_075_673_600.0,
            302_702_400.0,
            30_270_240.0,
            2_162_160.0,
            110_880.0,
            3_960.0,
            90.0,
            1.0,
        ],
    ),
];

/// θ_13 of Higham (2005): the scaled matrix's 1-norm bound for the degree-13 approximant.
const THETA13: f64 = 5.371_920_351_148_152;

/// Matrix exponential `e^M` of a real square matrix.
///
/// Scaling and squaring with a Padé approximant of degree 3, 5, 7, 9 or 13 chosen from the
/// 1-norm of `M` (Higham 2005). Errors on a non-square or non-finite input.
pub fn expm(m: &DMatrix<f64>) -> Result<DMatrix<f64>, LtiError> {
    check_square_finite(m, "expm argument")?;
    let n = m.nrows();
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    let ident = DMatrix::<f64>::identity(n, n);
    let norm = norm1(m);
    let a2 = m * m;

    for (theta, c) in PADE_LOW {
        if norm <= theta {
            // U = M Σ_odd c_k M^(k-1), V = Σ_even c_k M^k.
            let mut u_inner = &ident * c[1];
            let mut v = &ident * c[0];
            let mut power = ident.clone();
            for k in (2..c.len()).step_by(2) {
                power = &power * &a2;
                v += &power * c[k];
                if k + 1 < c.len() {
                    u_inner += &power * c[k + 1];
                }
            }
            let u = m * u_inner;
            return pade_ratio(&u, &v);
        }
    }

    // Degree 13 with scaling 2^-s so that ‖M/2^s‖₁ ≤ θ_13.
    let s = if norm > THETA13 {
        (norm / THETA13).log2().ceil().max(0.0) as i32
    } else {
        0
    };
    let scale = 2f64.powi(-s);
    let a = m * scale;
    let a2 = a2 * (scale * scale);
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = &PADE13;
    let u_inner_hi = &a6 * b[13] + &a4 * b[11] + &a2 * b[9];
    let u_inner = &a6 * u_inner_hi + &a6 * b[7] + &a4 * b[5] + &a2 * b[3] + &ident * b[1];
    let u = &a * u_inner;
    let v_hi = &a6 * b[12] + &a4 * b[10] + &a2 * b[8];
    let v = &a6 * v_hi + &a6 * b[6] + &a4 * b[4] + &a2 * b[2] + &ident * b[0];
    let mut r = pade_ratio(&u, &v)?;
    for _ in 0..s {
        r = &r * &r;
    }
    Ok(r)
}

/// `(V − U)⁻¹ (V + U)`.
fn pade_ratio(u: &DMatrix<f64>, v: &DMatrix<f64>) -> Result<DMatrix<f64>, LtiError> {
    (v - u).lu().solve(&(v + u)).ok_or(LtiError::Singular {
        what: "Padé denominator of expm",
    })
}

/// Gauss–Legendre nodes and weights on [0, 1] (8 points) for the Padé approximant
/// `log(I + X) ≈ Σ_j w_j X (I + x_j X)⁻¹`.
const GAUSS_LEGENDRE_8: [(f64, f64); 8] = {
    const T: [f64; 4] = [
        0.183_434_642_495_649_8,
        0.525_532_409_916_329,
        0.796_666_477_413_626_7,
        0.960_289_856_497_536_3,
    ];
    const W: [f64; 4] = [
        0.362_683_783_378_362,
        0.313_706_645_877_887_3,
        0.222_381_034_453_374_5,
        0.101_228_536_290_376_3,
    ];
    [
        ((1.0 - T[3]) / 2.0, W[3] / 2.0),
        ((1.0 - T[2]) / 2.0, W[2] / 2.0),
        ((1.0 - T[1]) / 2.0, W[1] / 2.0),
        ((1.0 - T[0]) / 2.0, W[0] / 2.0),
        ((1.0 + T[0]) / 2.0, W[0] / 2.0),
        ((1.0 + T[1]) / 2.0, W[1] / 2.0),
        ((1.0 + T[2]) / 2.0, W[2] / 2.0),
        ((1.0 + T[3]) / 2.0, W[3] / 2.0),
    ]
};

/// 1-norm of `A − I` below which the degree-8 Padé approximant of `log(I + X)` is accurate to
/// unit roundoff (θ_8 = 0.367 in Higham 2008, Table 11.1; we stop a little earlier).
const LOG_PADE_THRESHOLD: f64 = 0.3;

/// Largest number of square roots taken by [`logm`] before giving up.
const MAX_SQUARE_ROOTS: usize = 60;

/// Principal real logarithm `log M` of a real square matrix.
///
/// Exists (and is real) when no eigenvalue of `M` lies on the closed negative real axis; an
/// eigenvalue there (including 0) gives [`LtiError::NoRealLogarithm`]. A complex-conjugate pair
/// whose imaginary part is below `√ε·|λ|` counts as lying on the axis (the logarithm would be
/// ill-conditioned beyond use). Repeated eigenvalues and non-trivial Jordan blocks are handled.
pub fn logm(m: &DMatrix<f64>) -> Result<DMatrix<f64>, LtiError> {
    check_square_finite(m, "logm argument")?;
    let n = m.nrows();
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    let scale = norm1(m);
    let sqrt_eps = f64::EPSILON.sqrt();
    for lambda in eigenvalues(m)? {
        let on_negative_axis = lambda.re <= 0.0 && lambda.im.abs() <= sqrt_eps * lambda.norm();
        if lambda.norm() <= f64::EPSILON * scale || on_negative_axis {
            return Err(LtiError::NoRealLogarithm { eigenvalue: lambda });
        }
    }

    let ident = DMatrix::<f64>::identity(n, n);
    let mut root = m.clone();
    let mut square_roots = 0usize;
    while norm1(&(&root - &ident)) > LOG_PADE_THRESHOLD {
        if square_roots == MAX_SQUARE_ROOTS {
            return Err(LtiError::NoConvergence {
                what: "logm square roots",
            });
        }
        root = sqrtm_denman_beavers(&root)?;
        square_roots += 1;
    }

    let x = &root - &ident;
    let mut log = DMatrix::<f64>::zeros(n, n);
    for (node, weight) in GAUSS_LEGENDRE_8 {
        let denom = &ident + &x * node;
        let term = denom.lu().solve(&x).ok_or(LtiError::Singular {
            what: "Padé denominator of logm",
        })?;
        log += term * weight;
    }
    Ok(log * 2f64.powi(square_roots as i32))
}

/// Principal square root by the product form of the Denman–Beavers iteration with determinantal
/// scaling (Higham 2008, (6.29)): `M_{k+1} = ½(I + (μ²M_k + μ⁻²M_k⁻¹)/2)`,
/// `Y_{k+1} = ½ μ Y_k (I + μ⁻² M_k⁻¹)`, `Y_k → A^{1/2}`, `M_k → I`.
fn sqrtm_denman_beavers(a: &DMatrix<f64>) -> Result<DMatrix<f64>, LtiError> {
    const MAX_ITER: usize = 100;
    let n = a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    let mut m = a.clone();
    let mut y = a.clone();
    let mut scaling = true;
    let mut finishing = false;
    for _ in 0..MAX_ITER {
        let lu = m.clone().lu();
        let m_inv = lu.try_inverse().ok_or(LtiError::Singular {
            what: "square-root iteration of logm",
        })?;
        // Scale only while far from convergence: μ = |det M|^(-1/(2n)).
        let mu = if scaling {
            let log_det: f64 = lu.u().diagonal().iter().map(|d| d.abs().ln()).sum();
            (-log_det / (2.0 * n as f64)).exp()
        } else {
            1.0
        };
        let mu2 = mu * mu;
        y = (&y * (&ident + &m_inv / mu2)) * (0.5 * mu);
        m = (&ident + (&m * mu2 + &m_inv / mu2) * 0.5) * 0.5;
        if finishing {
            return Ok(y);
        }
        let dist = norm1(&(&m - &ident));
        if !dist.is_finite() {
            break;
        }
        if dist <= 1e-2 {
            scaling = false;
        }
        // Quadratic convergence: one more unscaled step reaches rounding level.
        finishing = dist <= 1e-9;
    }
    Err(LtiError::NoConvergence {
        what: "square-root iteration of logm",
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm_of_rotation_generator_is_rotation() {
        // exp([[0, −θ], [θ, 0]]) = [[cos θ, −sin θ], [sin θ, cos θ]] for small and large θ
        // (large θ exercises scaling and squaring).
        for theta in [1e-3, 0.5, 3.0, 40.0] {
            let m = DMatrix::from_row_slice(2, 2, &[0.0, -theta, theta, 0.0]);
            let e = expm(&m).unwrap();
            let want = DMatrix::from_row_slice(
                2,
                2,
                &[theta.cos(), -theta.sin(), theta.sin(), theta.cos()],
            );
            assert!((e - want).norm() <= 1e-13 * (1.0 + theta), "θ = {theta}");
        }
    }

    #[test]
    fn expm_of_jordan_block_and_logm_back() {
        // exp of λI + N (N nilpotent) = e^λ (I + N + N²/2).
        let lambda = -2.5;
        let m = DMatrix::from_row_slice(
            3,
            3,
            &[lambda, 1.0, 0.0, 0.0, lambda, 1.0, 0.0, 0.0, lambda],
        );
        let e = expm(&m).unwrap();
        let el = lambda.exp();
        let want = DMatrix::from_row_slice(3, 3, &[el, el, el / 2.0, 0.0, el, el, 0.0, 0.0, el]);
        assert!((&e - want).norm() <= 1e-14);
        let l = logm(&e).unwrap();
        assert!((l - m).norm() <= 1e-12);
    }

    #[test]
    fn logm_of_scalar_matches_ln() {
        for x in [1e-6, 0.3, 1.0, 2.0, 1e5] {
            let l = logm(&DMatrix::from_element(1, 1, x)).unwrap();
            assert!(
                (l[(0, 0)] - x.ln()).abs() <= 1e-13 * (1.0 + x.ln().abs()),
                "x = {x}"
            );
        }
        assert!(matches!(
            logm(&DMatrix::from_element(1, 1, -1.0)),
            Err(LtiError::NoRealLogarithm { .. })
        ));
    }
}
