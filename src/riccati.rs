//! Continuous and discrete algebraic Riccati equations; Kalman and LQR gains.
//!
//! - CARE `AᵀX + XA − XBR⁻¹BᵀX + Q = 0`: matrix sign function of the Hamiltonian
//!   `[[A, −G], [−Q, −Aᵀ]]`, `G = BR⁻¹Bᵀ` (Newton iteration with determinantal scaling), `X`
//!   from its stable invariant subspace by least squares, then Newton (Kleinman) refinement.
//! - DARE `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0`: structured doubling algorithm (SDA),
//!   Newton (Hewer) refinement when its residual is not at rounding level.
//!
//! Every solution is checked before it is returned: the closed loop `A − BK` must be stable
//! (the *stabilising* solution) and the relative residual (see [`RiccatiSolution`]) at most
//! [`MAX_RELATIVE_RESIDUAL`]. Newton corrections solve the Lyapunov/Stein equation through its
//! Kronecker form (n² unknowns): intended for the small models of this crate (n ≲ 20).
//!
//! Algorithms written from: E. K.-W. Chu, H.-Y. Fan, W.-W. Lin, C.-S. Wang, "Structure-preserving
//! algorithms for periodic discrete-time algebraic Riccati equations", IJC 77 (2004) (SDA);
//! J. D. Roberts, "Linear model reduction and solution
//! of the algebraic Riccati equation by use of the sign function", IJC 32 (1980);
//! D. L. Kleinman (1968) and G. A. Hewer (1971) for the Newton steps.

use nalgebra::{Cholesky, Complex, DMatrix};

use crate::lti::{LtiError, eigenvalues, norm1};

/// Largest relative residual accepted before [`RiccatiError::InaccurateSolution`].
pub const MAX_RELATIVE_RESIDUAL: f64 = 1e-8;

/// Relative residual (to the largest term) below which no Newton refinement step is attempted:
/// a few units of rounding.
const REFINE_BELOW: f64 = 4.0 * f64::EPSILON;

/// Relative tolerance for the symmetry of `Q` and `R`.
const SYMMETRY_TOL: f64 = 1e-10;

/// Errors of the Riccati solvers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiccatiError {
    /// An input matrix holds NaN or ±∞.
    #[error("{what} contains a non-finite value")]
    NonFinite { what: &'static str },
    /// An input matrix has the wrong shape.
    #[error("{what} must be {}×{}, got {}×{}", expected.0, expected.1, found.0, found.1)]
    DimensionMismatch {
        what: &'static str,
        expected: (usize, usize),
        found: (usize, usize),
    },
    /// `Q` or `R` is not symmetric.
    #[error("{what} is not symmetric")]
    NotSymmetric { what: &'static str },
    /// `R` is not positive definite (includes singular `R`).
    #[error("{what} is not positive definite (smallest eigenvalue {min_eigenvalue:e})")]
    NotPositiveDefinite {
        what: &'static str,
        min_eigenvalue: f64,
    },
    /// `Q` is not positive semidefinite.
    #[error("{what} is not positive semidefinite (smallest eigenvalue {min_eigenvalue:e})")]
    NotPositiveSemidefinite {
        what: &'static str,
        min_eigenvalue: f64,
    },
    /// A mode on or beyond the stability boundary is uncontrollable from `B`.
    #[error("(A, B) is not stabilisable: uncontrollable mode {eigenvalue}")]
    NotStabilisable { eigenvalue: Complex<f64> },
    /// A mode on the stability boundary is unobservable through `Q`: no stabilising solution.
    #[error("(Q, A) has an unobservable mode {eigenvalue} on the stability boundary")]
    NotDetectable { eigenvalue: Complex<f64> },
    /// An eigenvalue decomposition of an input did not converge (entries too large to be
    /// decomposed in floating point).
    #[error("the eigenvalues of {what} did not converge (are its entries far too large?)")]
    NoConvergence { what: &'static str },
    /// The iteration failed or gave a non-stabilising result for another reason.
    #[error("no stabilising solution: {reason}")]
    NoStabilisingSolution { reason: &'static str },
    /// The solution's relative residual exceeds [`MAX_RELATIVE_RESIDUAL`].
    #[error("solution inaccurate: relative residual {relative_residual:e}")]
    InaccurateSolution { relative_residual: f64 },
}

/// Stabilising solution of a CARE or DARE.
#[derive(Debug, Clone)]
pub struct RiccatiSolution {
    /// Symmetric positive semidefinite solution `X` (n×n).
    pub x: DMatrix<f64>,
    /// State-feedback gain `K` (m×n) with `u = −K x`: `R⁻¹BᵀX` (CARE) or
    /// `(R + BᵀXB)⁻¹BᵀXA` (DARE).
    pub gain: DMatrix<f64>,
    /// Eigenvalues of the closed loop `A − BK` (Re < 0, resp. |z| < 1).
    pub closed_loop_poles: Vec<Complex<f64>>,
    /// `‖residual‖_F` divided by the largest Frobenius norm among the equation's terms
    /// (`Q`, `X`-terms), so it is scale-free and defined for `Q = 0`.
    pub relative_residual: f64,
    /// Iterations of the main solver (sign function or SDA), excluding Newton refinement.
    pub iterations: usize,
}

/// Steady-state continuous Kalman(–Bucy) filter (paper (13)–(14)).
#[derive(Debug, Clone)]
pub struct ContinuousKalman {
    /// `K = P Cᵀ R⁻¹` (n×p).
    pub gain: DMatrix<f64>,
    /// Error covariance `P`, solution of `A P + P Aᵀ − P Cᵀ R⁻¹ C P + Q = 0`.
    pub covariance: DMatrix<f64>,
    /// Eigenvalues of `A − K C`.
    pub observer_poles: Vec<Complex<f64>>,
    /// Relative residual of the covariance equation.
    pub relative_residual: f64,
}

/// Steady-state discrete Kalman filter for `x_{k+1} = A x_k + w_k`, `y_k = C x_k + v_k`,
/// `cov(w) = Q`, `cov(v) = R`.
#[derive(Debug, Clone)]
pub struct DiscreteKalman {
    /// Filter (measurement-update) gain `Kf = P Cᵀ (C P Cᵀ + R)⁻¹`:
    /// `x̂_{k|k} = x̂_{k|k−1} + Kf (y_k − C x̂_{k|k−1})`.
    pub filter_gain: DMatrix<f64>,
    /// Predictor gain `Kp = A Kf`: `x̂_{k+1|k} = A x̂_{k|k−1} + Kp (y_k − C x̂_{k|k−1})`.
    pub predictor_gain: DMatrix<f64>,
    /// A-priori covariance `P = cov(x_k − x̂_{k|k−1})` (the DARE solution).
    pub prior_covariance: DMatrix<f64>,
    /// A-posteriori covariance `(I − Kf C) P`.
    pub posterior_covariance: DMatrix<f64>,
    /// Eigenvalues of `A − Kp C` (the predictor's error dynamics).
    pub observer_poles: Vec<Complex<f64>>,
    /// Relative residual of the covariance DARE.
    pub relative_residual: f64,
}

/// Names of the matrices in error messages.
struct Labels {
    a: &'static str,
    b: &'static str,
    q: &'static str,
    r: &'static str,
}

const CONTROL: Labels = Labels {
    a: "A",
    b: "B",
    q: "Q",
    r: "R",
};
const ESTIMATION: Labels = Labels {
    a: "A",
    b: "C (transposed)",
    q: "Q",
    r: "R",
};

/// Validated, symmetrised problem data.
struct Problem {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    /// `Y = L⁻¹ Bᵀ` with `R = L Lᵀ` (Cholesky), so `B R⁻¹ Bᵀ = YᵀY`.
    y: DMatrix<f64>,
    /// Lower Cholesky factor `L` of `R`.
    r_chol_l: DMatrix<f64>,
    /// `G = B R⁻¹ Bᵀ`.
    g: DMatrix<f64>,
}

/// Iteration cap of the eigenvalue and singular-value decompositions, per row of the matrix:
/// nalgebra's default (no cap) loops for ever on a matrix whose entries overflow on the way (a
/// hand-edited calibration with an entry of 1e300), where a few dozen sweeps per row always
/// suffice for a finite one.
const DECOMPOSITION_ITERATIONS_PER_ROW: usize = 100;

/// The iteration cap for an `n`-row decomposition.
fn decomposition_cap(n: usize) -> usize {
    DECOMPOSITION_ITERATIONS_PER_ROW * n.max(10)
}

/// Eigenvalues of the symmetric matrix `m` (named `what` in the error), with an iteration cap.
fn symmetric_eigenvalues(
    m: &DMatrix<f64>,
    what: &'static str,
) -> Result<nalgebra::DVector<f64>, RiccatiError> {
    nalgebra::linalg::SymmetricEigen::try_new(m.clone(), f64::EPSILON, decomposition_cap(m.nrows()))
        .map(|e| e.eigenvalues)
        .ok_or(RiccatiError::NoConvergence { what })
}

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0, |acc, v| acc.max(v.abs()))
}

fn symmetrised(m: &DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>, RiccatiError> {
    let asym = max_abs(&(m - m.transpose()));
    if asym > SYMMETRY_TOL * max_abs(m) {
        return Err(RiccatiError::NotSymmetric { what });
    }
    Ok((m + m.transpose()) * 0.5)
}

fn check_shape(
    m: &DMatrix<f64>,
    what: &'static str,
    expected: (usize, usize),
) -> Result<(), RiccatiError> {
    if m.shape() != expected {
        return Err(RiccatiError::DimensionMismatch {
            what,
            expected,
            found: m.shape(),
        });
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(RiccatiError::NonFinite { what });
    }
    Ok(())
}

fn validate(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    labels: &Labels,
) -> Result<Problem, RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    if n == 0 || m == 0 {
        return Err(RiccatiError::DimensionMismatch {
            what: if n == 0 { labels.a } else { labels.b },
            expected: (n.max(1), m.max(1)),
            found: b.shape(),
        });
    }
    check_shape(a, labels.a, (n, n))?;
    check_shape(b, labels.b, (n, m))?;
    check_shape(q, labels.q, (n, n))?;
    check_shape(r, labels.r, (m, m))?;
    let q = symmetrised(q, labels.q)?;
    let r = symmetrised(r, labels.r)?;

    let q_eig = symmetric_eigenvalues(&q, labels.q)?;
    let q_max = q_eig.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    let q_min = q_eig.min();
    if q_min < -SYMMETRY_TOL * q_max {
        return Err(RiccatiError::NotPositiveSemidefinite {
            what: labels.q,
            min_eigenvalue: q_min,
        });
    }
    let r_eig = symmetric_eigenvalues(&r, labels.r)?;
    let r_min = r_eig.min();
    if r_min <= 1e-14 * r_eig.max().abs() || r_min <= 0.0 {
        return Err(RiccatiError::NotPositiveDefinite {
            what: labels.r,
            min_eigenvalue: r_min,
        });
    }
    let chol = Cholesky::new(r.clone()).ok_or(RiccatiError::NotPositiveDefinite {
        what: labels.r,
        min_eigenvalue: r_min,
    })?;
    // G = B R⁻¹ Bᵀ = YᵀY with Y = L⁻¹ Bᵀ: symmetric PSD by construction.
    let y = chol.l().solve_lower_triangular(&b.transpose()).ok_or(
        RiccatiError::NotPositiveDefinite {
            what: labels.r,
            min_eigenvalue: r_min,
        },
    )?;
    let g = y.transpose() * &y;
    Ok(Problem {
        a: a.clone(),
        b: b.clone(),
        q,
        r,
        y,
        r_chol_l: chol.l(),
        g,
    })
}

fn eig(m: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, RiccatiError> {
    eigenvalues(m).map_err(|e| match e {
        LtiError::NonFinite { .. } => RiccatiError::NoStabilisingSolution {
            reason: "iteration produced non-finite values",
        },
        _ => RiccatiError::NoStabilisingSolution {
            reason: "eigenvalue computation did not converge",
        },
    })
}

/// Solves the CARE `AᵀX + XA − XBR⁻¹BᵀX + Q = 0` for its stabilising solution.
///
/// Shapes: `A` n×n, `B` n×m, `Q` n×n symmetric PSD, `R` m×m symmetric positive definite.
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    let p = validate(a, b, q, r, &CONTROL)?;
    care(&p)
}

/// Solves the DARE `AᵀXA − X − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q = 0` for its stabilising solution.
///
/// Shapes: `A` n×n, `B` n×m, `Q` n×n symmetric PSD, `R` m×m symmetric positive definite.
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    let p = validate(a, b, q, r, &CONTROL)?;
    dare(&p)
}

/// Continuous LQR for `ẋ = Ax + Bu`, cost `∫ xᵀQx + uᵀRu dt`: the CARE solution with
/// `gain = R⁻¹BᵀX` (`u = −Kx`).
pub fn lqr_continuous(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    solve_care(a, b, q, r)
}

/// Discrete LQR for `x_{k+1} = Ax_k + Bu_k`, cost `Σ xᵀQx + uᵀRu`: the DARE solution with
/// `gain = (R + BᵀXB)⁻¹BᵀXA` (`u = −Kx`).
pub fn lqr_discrete(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<RiccatiSolution, RiccatiError> {
    solve_dare(a, b, q, r)
}

/// Steady-state continuous Kalman gain for `ẋ = Ax + w`, `y = Cx + v` with intensities
/// `Q` (n×n, PSD) and `R` (p×p, PD): `K = P Cᵀ R⁻¹`, `A P + P Aᵀ − P Cᵀ R⁻¹ C P + Q = 0`.
pub fn kalman_continuous(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<ContinuousKalman, RiccatiError> {
    let p = validate(&a.transpose(), &c.transpose(), q, r, &ESTIMATION)?;
    let dual = care(&p)?;
    Ok(ContinuousKalman {
        gain: dual.gain.transpose(),
        covariance: dual.x,
        observer_poles: dual.closed_loop_poles,
        relative_residual: dual.relative_residual,
    })
}

/// Steady-state discrete Kalman filter gains (filter and predictor forms) for
/// `x_{k+1} = Ax_k + w_k`, `y_k = Cx_k + v_k`, `cov(w) = Q` (n×n, PSD), `cov(v) = R` (p×p, PD).
pub fn kalman_discrete(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DiscreteKalman, RiccatiError> {
    let p = validate(&a.transpose(), &c.transpose(), q, r, &ESTIMATION)?;
    let dual = dare(&p)?;
    let pm = dual.x;
    let pct = &pm * c.transpose();
    let innovation = c * &pct + &p.r;
    let chol = Cholesky::new(innovation).ok_or(RiccatiError::NoStabilisingSolution {
        reason: "innovation covariance C P Cᵀ + R not positive definite",
    })?;
    let filter_gain = chol.solve(&pct.transpose()).transpose();
    let predictor_gain = a * &filter_gain;
    let n = a.nrows();
    let post = (DMatrix::identity(n, n) - &filter_gain * c) * &pm;
    let posterior_covariance = (&post + post.transpose()) * 0.5;
    Ok(DiscreteKalman {
        filter_gain,
        predictor_gain,
        prior_covariance: pm,
        posterior_covariance,
        observer_poles: dual.closed_loop_poles,
        relative_residual: dual.relative_residual,
    })
}

/// Continuous residual `AᵀX + XA − XGX + Q` and its term scale. `XGX` is formed as
/// `(YX)ᵀ(YX)`, which avoids the cancellation of `(XG)X` when `R` is ill-conditioned.
fn care_residual(p: &Problem, x: &DMatrix<f64>) -> (DMatrix<f64>, f64) {
    let ax = p.a.transpose() * x;
    let yx = &p.y * x;
    let xgx = yx.transpose() * yx;
    let res = &ax + ax.transpose() - &xgx + &p.q;
    let scale = p.q.norm().max(ax.norm()).max(xgx.norm());
    (res, scale)
}

/// Gain `(R + BᵀXB)⁻¹BᵀXA` of the DARE at `X`.
fn dare_gain(p: &Problem, x: &DMatrix<f64>) -> Result<DMatrix<f64>, RiccatiError> {
    let btx = p.b.transpose() * x;
    let s = &btx * &p.b + &p.r;
    let chol = Cholesky::new(s).ok_or(RiccatiError::NoStabilisingSolution {
        reason: "R + BᵀXB not positive definite",
    })?;
    Ok(chol.solve(&(btx * &p.a)))
}

/// Discrete residual `AᵀXA − X − AᵀXB K + Q` and its term scale.
fn dare_residual(p: &Problem, x: &DMatrix<f64>, k: &DMatrix<f64>) -> (DMatrix<f64>, f64) {
    let atx = p.a.transpose() * x;
    let atxa = &atx * &p.a;
    let corr = (&atx * &p.b) * k;
    let res = &atxa - x - &corr + &p.q;
    let scale = p.q.norm().max(atxa.norm()).max(x.norm()).max(corr.norm());
    (res, scale)
}

fn relative(res: &DMatrix<f64>, scale: f64) -> f64 {
    let r = res.norm();
    if r == 0.0 { 0.0 } else { r / scale }
}

/// Solves the n²×n² Kronecker system `op · vec(Δ) = −vec(res)` and returns the symmetrised Δ.
fn kronecker_correction(
    op: DMatrix<f64>,
    res: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let n = res.nrows();
    let rhs = DMatrix::from_column_slice(n * n, 1, (-res).as_slice());
    let sol = op
        .lu()
        .solve(&rhs)
        .ok_or(RiccatiError::NoStabilisingSolution {
            reason: "singular Lyapunov operator in Newton refinement",
        })?;
    let delta = DMatrix::from_column_slice(n, n, sol.as_slice());
    Ok((&delta + delta.transpose()) * 0.5)
}

fn care(p: &Problem) -> Result<RiccatiSolution, RiccatiError> {
    let n = p.a.nrows();
    let (x, iterations) = care_sign_function(p).map_err(|_| diagnose(p, false))?;
    let mut x = x;
    let (mut res, scale) = care_residual(p, &x);
    let mut rel = relative(&res, scale);
    let ident = DMatrix::<f64>::identity(n, n);
    for _ in 0..4 {
        if rel <= REFINE_BELOW {
            break;
        }
        // Kleinman step: Acᵀ Δ + Δ Ac = −Res, Ac = A − G X.
        let act = (&p.a - p.y.transpose() * (&p.y * &x)).transpose();
        let op = ident.kronecker(&act) + act.kronecker(&ident);
        let Ok(delta) = kronecker_correction(op, &res) else {
            break;
        };
        let candidate = &x + delta;
        let (cres, cscale) = care_residual(p, &candidate);
        let crel = relative(&cres, cscale);
        if crel.is_nan() || crel >= rel {
            break;
        }
        (x, res, rel) = (candidate, cres, crel);
    }
    // K = R⁻¹BᵀX = L⁻ᵀ (Y X).
    let gain = p.r_chol_l.tr_solve_lower_triangular(&(&p.y * &x)).ok_or(
        RiccatiError::NotPositiveDefinite {
            what: "R",
            min_eigenvalue: 0.0,
        },
    )?;
    let closed_loop_poles = eig(&(&p.a - &p.b * &gain))?;
    if !closed_loop_poles.iter().all(|z| z.re < 0.0) {
        return Err(diagnose(p, false));
    }
    finish(x, gain, closed_loop_poles, rel, iterations)
}

fn finish(
    x: DMatrix<f64>,
    gain: DMatrix<f64>,
    closed_loop_poles: Vec<Complex<f64>>,
    relative_residual: f64,
    iterations: usize,
) -> Result<RiccatiSolution, RiccatiError> {
    if relative_residual.is_nan() || relative_residual > MAX_RELATIVE_RESIDUAL {
        return Err(RiccatiError::InaccurateSolution { relative_residual });
    }
    Ok(RiccatiSolution {
        x,
        gain,
        closed_loop_poles,
        relative_residual,
        iterations,
    })
}

/// Sign-function iterate failed (singular iterate, non-finite values or no convergence).
struct IterationFailed;

/// `X` from the matrix sign function of the Hamiltonian `H = [[A, −G], [−Q, −Aᵀ]]`:
/// `W = sign(H)`, then `[W12; W22 + I] X = −[W11 + I; W21]` in the least-squares sense.
fn care_sign_function(p: &Problem) -> Result<(DMatrix<f64>, usize), IterationFailed> {
    const MAX_ITER: usize = 100;
    let n = p.a.nrows();
    let n2 = 2 * n;
    let mut z = DMatrix::<f64>::zeros(n2, n2);
    z.view_mut((0, 0), (n, n)).copy_from(&p.a);
    z.view_mut((0, n), (n, n)).copy_from(&(-&p.g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-&p.q));
    z.view_mut((n, n), (n, n)).copy_from(&(-p.a.transpose()));

    let mut scaling = true;
    let mut prev_diff = f64::INFINITY;
    let mut iterations = 0;
    for it in 1..=MAX_ITER {
        iterations = it;
        let lu = z.clone().lu();
        let z_inv = lu.try_inverse().ok_or(IterationFailed)?;
        // Determinantal scaling c = |det Z|^(-1/2n) while far from convergence.
        let c = if scaling {
            let log_det: f64 = lu.u().diagonal().iter().map(|d| d.abs().ln()).sum();
            (-log_det / n2 as f64).exp()
        } else {
            1.0
        };
        let z_new = (&z * c + z_inv / c) * 0.5;
        let diff = norm1(&(&z_new - &z));
        z = z_new;
        let znorm = norm1(&z);
        if !diff.is_finite() || !znorm.is_finite() {
            return Err(IterationFailed);
        }
        if diff <= 1e-2 * znorm {
            scaling = false;
        }
        // Stop at rounding level, or when the unscaled quadratic phase stagnates.
        if diff <= 1e-13 * znorm || (!scaling && diff >= prev_diff && diff <= 1e-6 * znorm) {
            break;
        }
        prev_diff = if scaling { f64::INFINITY } else { diff };
        if it == MAX_ITER {
            return Err(IterationFailed);
        }
    }
    let ident = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::<f64>::zeros(n2, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(z.view((n, n), (n, n)) + &ident));
    let mut rhs = DMatrix::<f64>::zeros(n2, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(z.view((0, 0), (n, n)) + &ident)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-z.view((n, 0), (n, n))));
    let qr = lhs.qr();
    let qtb = qr.q().transpose() * rhs;
    let x = qr.r().solve_upper_triangular(&qtb).ok_or(IterationFailed)?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err(IterationFailed);
    }
    Ok(((&x + x.transpose()) * 0.5, iterations))
}

fn dare(p: &Problem) -> Result<RiccatiSolution, RiccatiError> {
    const MAX_ITER: usize = 100;
    let n = p.a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    // SDA: A₀ = A, G₀ = BR⁻¹Bᵀ, H₀ = Q; W = I + G_k H_k;
    // A' = A W⁻¹ A, G' = G + A W⁻¹ G Aᵀ, H' = H + Aᵀ H W⁻¹ A; H_k → X.
    let mut ak = p.a.clone();
    let mut gk = p.g.clone();
    let mut hk = p.q.clone();
    let mut iterations = 0;
    let mut converged = false;
    for it in 1..=MAX_ITER {
        iterations = it;
        let w = &ident + &gk * &hk;
        let lu = w.lu();
        let (Some(w_a), Some(w_g)) = (lu.solve(&ak), lu.solve(&gk)) else {
            return Err(diagnose(p, true));
        };
        let h_new = &hk + ak.transpose() * (&hk * &w_a);
        let g_new = &gk + &ak * w_g * ak.transpose();
        ak = &ak * w_a;
        let diff = (&h_new - &hk).norm();
        hk = (&h_new + h_new.transpose()) * 0.5;
        gk = (&g_new + g_new.transpose()) * 0.5;
        let hnorm = hk.norm();
        if !diff.is_finite() || !hnorm.is_finite() {
            return Err(diagnose(p, true));
        }
        if diff <= 1e-14 * hnorm {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(diagnose(p, true));
    }
    let mut x = hk;
    let mut gain = dare_gain(p, &x)?;
    let (mut res, scale) = dare_residual(p, &x, &gain);
    let mut rel = relative(&res, scale);
    let nn = DMatrix::<f64>::identity(n * n, n * n);
    for _ in 0..4 {
        if rel <= REFINE_BELOW {
            break;
        }
        // Hewer step: Acᵀ Δ Ac − Δ = −Res, Ac = A − B K.
        let act = (&p.a - &p.b * &gain).transpose();
        let op = act.kronecker(&act) - &nn;
        let Ok(delta) = kronecker_correction(op, &res) else {
            break;
        };
        let candidate = &x + delta;
        let cgain = dare_gain(p, &candidate)?;
        let (cres, cscale) = dare_residual(p, &candidate, &cgain);
        let crel = relative(&cres, cscale);
        if crel.is_nan() || crel >= rel {
            break;
        }
        (x, gain, res, rel) = (candidate, cgain, cres, crel);
    }
    let closed_loop_poles = eig(&(&p.a - &p.b * &gain))?;
    if !closed_loop_poles.iter().all(|z| z.norm() < 1.0) {
        return Err(diagnose(p, true));
    }
    finish(x, gain, closed_loop_poles, rel, iterations)
}

/// Explains why no stabilising solution was found: an uncontrollable mode on or beyond the
/// stability boundary, or a boundary mode unobservable through `Q` (PBH rank tests).
fn diagnose(p: &Problem, discrete: bool) -> RiccatiError {
    const TOL: f64 = 1e-8;
    let Ok(eigs) = eigenvalues(&p.a) else {
        return RiccatiError::NoStabilisingSolution {
            reason: "eigenvalues of A did not converge",
        };
    };
    let n = p.a.nrows();
    // Largest entries, not Frobenius norms: those overflow to inf for entries near 1e300 (and
    // inf / inf made the stacked matrix NaN, on which the SVD never converged).
    let a_scale = max_abs(&p.a).max(1.0);
    let boundary_distance = |l: &Complex<f64>| {
        if discrete {
            l.norm() - 1.0
        } else {
            l.re / l.norm().max(1.0)
        }
    };
    let rank_deficient = |lambda: Complex<f64>, other: &DMatrix<f64>, stack_below: bool| {
        let shifted = DMatrix::<Complex<f64>>::from_fn(n, n, |i, j| {
            let d = if i == j {
                lambda
            } else {
                Complex::new(0.0, 0.0)
            };
            d - Complex::new(p.a[(i, j)], 0.0)
        });
        let other_c = other.map(|v| Complex::new(v, 0.0));
        let other_scale = max_abs(other).max(f64::MIN_POSITIVE);
        let stacked = if stack_below {
            let mut m = DMatrix::<Complex<f64>>::zeros(n + other.nrows(), n);
            m.view_mut((0, 0), (n, n)).copy_from(&shifted);
            m.view_mut((n, 0), (other.nrows(), n))
                .copy_from(&(other_c / Complex::new(other_scale / a_scale, 0.0)));
            m
        } else {
            let mut m = DMatrix::<Complex<f64>>::zeros(n, n + other.ncols());
            m.view_mut((0, 0), (n, n)).copy_from(&shifted);
            m.view_mut((0, n), (n, other.ncols()))
                .copy_from(&(other_c / Complex::new(other_scale / a_scale, 0.0)));
            m
        };
        // An SVD that does not converge within its cap decides nothing: the mode is not
        // called rank deficient (the caller then reports no stabilising solution).
        let cap = decomposition_cap(stacked.nrows());
        stacked
            .try_svd(false, false, f64::EPSILON, cap)
            .is_some_and(|svd| svd.singular_values.min() <= TOL * (a_scale + lambda.norm()))
    };
    for &lambda in &eigs {
        if boundary_distance(&lambda) >= -TOL && rank_deficient(lambda, &p.b, false) {
            return RiccatiError::NotStabilisable { eigenvalue: lambda };
        }
    }
    for &lambda in &eigs {
        if boundary_distance(&lambda).abs() <= TOL && rank_deficient(lambda, &p.q, true) {
            return RiccatiError::NotDetectable { eigenvalue: lambda };
        }
    }
    RiccatiError::NoStabilisingSolution {
        reason: "the iteration did not yield a stabilising solution",
    }
}
