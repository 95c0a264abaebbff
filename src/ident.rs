//! Output-error identification by the prediction-error method (SPEC §3, paper (10), (26)).
//!
//! Model, Matlab `oe` conventions, sample index `k`, shift operator `q`:
//!
//! ```text
//! y_k = B(q)/F(q) · u_k + e_k
//! B(q) = b1 q^-nk + … + b_nb q^-(nk+nb-1)
//! F(q) = 1 + f1 q^-1 + … + f_nf q^-nf
//! ```
//!
//! with zero initial conditions: `u_k = 0` and the model output `ŷ_k = 0` for `k < 0` (the caller
//! removes offsets and starts the record at rest). Signals are plain `&[f64]` in whatever units
//! the caller uses (for the robot: position reference and position in m); the polynomials are
//! dimensionless coefficient vectors in powers of `q^-1`.
//!
//! [`oe`] minimises `Σ e_k²` over `θ = [b1 … b_nb, f1 … f_nf]` with Levenberg–Marquardt. The
//! gradient is analytic: `∂ŷ_k/∂b_i = (u/F)_{k-nk-i+1}` and `∂ŷ_k/∂f_j = −(ŷ/F)_{k-j}`. The start
//! is the better (lower output-error loss) of an ARX least-squares fit and two
//! instrumental-variable refinements of it, with unstable roots of `F` reflected into the unit
//! circle; a Levenberg–Marquardt step that would leave `F` unstable is rejected and damped.

use nalgebra::{Complex, DMatrix, DVector, Schur};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why identification (or simulation) refused its input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum IdentError {
    /// A sample or coefficient is NaN or infinite.
    #[error("{signal}[{index}] is not finite ({value})")]
    NonFinite {
        /// Which signal or polynomial (`"u"`, `"y"`, `"b"`, `"f"`).
        signal: &'static str,
        /// Index of the first offending value.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// Two signals that must be sample-aligned have different lengths.
    #[error("length mismatch: {what} has {got} samples, expected {expected}")]
    LengthMismatch {
        /// Which signal is off.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length it must have.
        expected: usize,
    },
    /// Orders or model polynomials that define no valid model.
    #[error("invalid model: {0}")]
    InvalidModel(&'static str),
    /// Options out of range (tolerances must be finite and ≥ 0).
    #[error("invalid options: {0}")]
    InvalidOptions(&'static str),
    /// The record is too short for the number of parameters.
    #[error(
        "{samples} samples cannot support {parameters} parameters with maximum lag {max_lag}: \
         need at least {required}"
    )]
    TooFewSamples {
        /// Samples given.
        samples: usize,
        /// Parameters to estimate.
        parameters: usize,
        /// Largest regressor lag of the model.
        max_lag: usize,
        /// Minimum record length accepted.
        required: usize,
    },
    /// The input does not excite the model (constant input, or not persistently exciting).
    #[error("input has no excitation: {0}")]
    NoExcitation(&'static str),
    /// The output is constant: fit % is undefined and there is nothing to explain.
    #[error("output is constant: nothing to identify")]
    ConstantOutput,
    /// The data determine no unique parameter vector (rank-deficient regressors or Jacobian).
    #[error("parameters not identifiable from these data: {0}")]
    NotIdentifiable(&'static str),
    /// No stable start for `F` could be built from the data.
    #[error("no stable starting F polynomial could be built")]
    UnstableStart,
    /// The output-error loss became non-finite at the start (input too large to simulate).
    #[error("output-error loss is not finite at the start point")]
    NonFiniteLoss,
}

/// Model orders of an OE(nb, nf, nk) model, Matlab `oe` conventions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct OeOrders {
    /// Number of `B` coefficients (≥ 1).
    pub nb: usize,
    /// Number of `F` coefficients after the leading 1 (≥ 0).
    pub nf: usize,
    /// Input delay in samples (≥ 0).
    pub nk: usize,
}

impl OeOrders {
    /// Orders `(nb, nf, nk)`.
    pub fn new(nb: usize, nf: usize, nk: usize) -> Self {
        Self { nb, nf, nk }
    }

    /// Number of estimated parameters, `nb + nf`.
    pub fn parameters(&self) -> usize {
        self.nb + self.nf
    }

    /// Largest lag of any regressor, `max(nf, nk + nb − 1)`.
    pub fn max_lag(&self) -> usize {
        self.nf.max(self.nk + self.nb.saturating_sub(1))
    }
}

/// Stopping rules of the Levenberg–Marquardt search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OeOptions {
    /// Upper bound on Levenberg–Marquardt steps tried (accepted or rejected).
    pub max_iterations: usize,
    /// Stop when every residual/Jacobian-column cosine `|ψ_pᵀe| / (‖ψ_p‖·‖e‖)` is below this.
    pub gradient_tol: f64,
    /// Stop when an accepted step is this small relative to the (scaled) parameters.
    pub step_tol: f64,
    /// Stop when actual and predicted relative loss decrease are both below this.
    pub loss_tol: f64,
}

impl Default for OeOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            gradient_tol: 1e-10,
            step_tol: 1e-11,
            loss_tol: 1e-13,
        }
    }
}

/// Why the Levenberg–Marquardt search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The gradient vanished to [`OeOptions::gradient_tol`].
    GradientTolerance,
    /// The step became negligible ([`OeOptions::step_tol`]), or no damped step improves the loss.
    StepTolerance,
    /// The loss stopped decreasing ([`OeOptions::loss_tol`]) or reached round-off level.
    LossTolerance,
    /// [`OeOptions::max_iterations`] steps were tried.
    MaxIterations,
}

/// An identified output-error model and its statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OeModel {
    /// `B` in powers of `q^-1`, Matlab style: `nk` leading zeros then `b1 … b_nb`.
    pub b: Vec<f64>,
    /// `F` in powers of `q^-1`, monic: `[1, f1, …, f_nf]`.
    pub f: Vec<f64>,
    /// Input delay in samples.
    pub nk: usize,
    /// Parameter covariance `σ̂²·(JᵀJ)⁻¹`, order `[b1 … b_nb, f1 … f_nf]`.
    pub covariance: DMatrix<f64>,
    /// Parameter standard deviations (square roots of the covariance diagonal), same order.
    pub std_dev: Vec<f64>,
    /// Mean squared output error on the estimation data, `Σe²/N` (units of `y`²).
    pub loss: f64,
    /// Noise variance estimate `Σe²/(N − nb − nf)` (units of `y`²).
    pub noise_variance: f64,
    /// Fit on the estimation data, `100·(1 − ‖y − ŷ‖/‖y − ȳ‖)` in %.
    pub fit_percent: f64,
    /// Levenberg–Marquardt steps tried.
    pub iterations: usize,
    /// Why the search stopped.
    pub stop_reason: StopReason,
}

impl OeModel {
    /// The model orders.
    pub fn orders(&self) -> OeOrders {
        OeOrders {
            nb: self.b.len().saturating_sub(self.nk),
            nf: self.f.len().saturating_sub(1),
            nk: self.nk,
        }
    }

    /// The parameter vector `[b1 … b_nb, f1 … f_nf]`.
    pub fn parameters(&self) -> Vec<f64> {
        let mut theta = self.b[self.nk.min(self.b.len())..].to_vec();
        theta.extend_from_slice(self.f.get(1..).unwrap_or(&[]));
        theta
    }

    /// Noise-free model output `ŷ = B/F · u` (zero initial conditions).
    pub fn simulate(&self, u: &[f64]) -> Result<Vec<f64>, IdentError> {
        simulate(self, u)
    }
}

/// An ARX model `A(q) y_k = B(q) u_k + e_k`, identified by least squares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArxModel {
    /// `A` monic: `[1, a1, …, a_na]`.
    pub a: Vec<f64>,
    /// `B` Matlab style: `nk` leading zeros then `b1 … b_nb`.
    pub b: Vec<f64>,
    /// Input delay in samples.
    pub nk: usize,
    /// Parameter covariance `σ̂²·(ΦᵀΦ)⁻¹`, order `[a1 … a_na, b1 … b_nb]`.
    pub covariance: DMatrix<f64>,
    /// Parameter standard deviations, same order.
    pub std_dev: Vec<f64>,
    /// Mean squared equation (one-step prediction) error, `Σε²/N`.
    pub loss: f64,
    /// Noise variance estimate `Σε²/(N − na − nb)`.
    pub noise_variance: f64,
}

/// Fit % of `y_hat` against `y`: `100·(1 − ‖y − ŷ‖/‖y − ȳ‖)`.
pub fn fit_percent(y: &[f64], y_hat: &[f64]) -> Result<f64, IdentError> {
    check_finite("y", y)?;
    check_finite("y_hat", y_hat)?;
    check_len("y_hat", y_hat.len(), y.len())?;
    if y.is_empty() {
        return Err(IdentError::ConstantOutput);
    }
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let spread: f64 = y.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>().sqrt();
    if spread == 0.0 || spread <= f64::EPSILON * mean.abs() * (y.len() as f64).sqrt() {
        return Err(IdentError::ConstantOutput);
    }
    let err: f64 = y
        .iter()
        .zip(y_hat)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    Ok(100.0 * (1.0 - err / spread))
}

/// Noise-free output `ŷ = B/F · u` of `model` (zero initial conditions).
pub fn simulate(model: &OeModel, u: &[f64]) -> Result<Vec<f64>, IdentError> {
    let mut out = vec![0.0; u.len()];
    simulate_tf(&model.b, &model.f, u, &mut out)?;
    Ok(out)
}

/// Validation fit % of `model` on fresh data: `fit_percent(y, simulate(model, u))`.
pub fn compare(model: &OeModel, u: &[f64], y: &[f64]) -> Result<f64, IdentError> {
    check_len("y", y.len(), u.len())?;
    let y_hat = simulate(model, u)?;
    fit_percent(y, &y_hat)
}

/// Filters `u` through `B(q)/F(q)` into `out` with zero initial conditions; no allocation.
///
/// `b` and `f` are coefficient vectors in powers of `q^-1` (Matlab `filter(b, f, u)`); `f[0]`
/// must be nonzero (it normalises the recursion).
pub fn simulate_tf(b: &[f64], f: &[f64], u: &[f64], out: &mut [f64]) -> Result<(), IdentError> {
    check_finite("b", b)?;
    check_finite("f", f)?;
    check_finite("u", u)?;
    check_len("out", out.len(), u.len())?;
    let f0 = match f.first() {
        Some(&f0) if f0 != 0.0 => f0,
        _ => return Err(IdentError::InvalidModel("F must have a nonzero leading coefficient")),
    };
    let inv = 1.0 / f0;
    for k in 0..u.len() {
        let mut acc = 0.0;
        for (lag, &bl) in b.iter().enumerate().take(k + 1) {
            acc += bl * u[k - lag];
        }
        for (lag, &fl) in f.iter().enumerate().skip(1).take(k) {
            acc -= fl * out[k - lag];
        }
        out[k] = acc * inv;
    }
    Ok(())
}

/// ARX least squares `A(q) y = B(q) u + e` with orders `(na, nb, nk)` and zero initial
/// conditions (regressors before the record are zero).
pub fn arx(u: &[f64], y: &[f64], na: usize, nb: usize, nk: usize) -> Result<ArxModel, IdentError> {
    let orders = OeOrders::new(nb, na, nk);
    validate_data(u, y, &orders)?;
    let n = u.len();
    let d = na + nb;
    let phi = arx_regressors(u, y, &orders);
    // Columns scaled to unit norm so that the rank test is scale-free.
    let mut scaled = phi.clone();
    let mut scale = vec![0.0; d];
    for (c, s) in scale.iter_mut().enumerate() {
        let norm = scaled.column(c).norm();
        if norm == 0.0 {
            return Err(if c < nb {
                IdentError::NoExcitation("an input regressor is identically zero")
            } else {
                IdentError::NotIdentifiable("an output regressor is identically zero")
            });
        }
        *s = norm;
        scaled.column_mut(c).scale_mut(1.0 / norm);
    }
    let qr = scaled.qr();
    let r = qr.r();
    for c in 0..d {
        if r[(c, c)].abs() < 1e-10 {
            return Err(if c < nb {
                IdentError::NoExcitation("input is not persistently exciting of order nb")
            } else {
                IdentError::NotIdentifiable(
                    "regressors are linearly dependent (order exceeds the data's dynamics)",
                )
            });
        }
    }
    let rhs = qr.q().transpose() * DVector::from_column_slice(y);
    let z = r
        .solve_upper_triangular(&rhs)
        .ok_or(IdentError::NotIdentifiable("singular ARX normal equations"))?;
    let theta: Vec<f64> = (0..d).map(|c| z[c] / scale[c]).collect();
    let resid = DVector::from_column_slice(y) - &phi * DVector::from_column_slice(&theta);
    let sse = resid.norm_squared();
    let noise_variance = sse / (n - d) as f64;
    let r_inv = r
        .solve_upper_triangular(&DMatrix::identity(d, d))
        .ok_or(IdentError::NotIdentifiable("singular ARX normal equations"))?;
    let mut covariance = &r_inv * r_inv.transpose() * noise_variance;
    for i in 0..d {
        for j in 0..d {
            covariance[(i, j)] /= scale[i] * scale[j];
        }
    }
    // Regressor order is [b…, a…]; the model reports [a…, b…].
    let perm: Vec<usize> = (nb..d).chain(0..nb).collect();
    let covariance = DMatrix::from_fn(d, d, |i, j| covariance[(perm[i], perm[j])]);
    let std_dev = (0..d).map(|i| covariance[(i, i)].max(0.0).sqrt()).collect();
    let mut a = vec![1.0];
    a.extend_from_slice(&theta[nb..]);
    let mut b = vec![0.0; nk];
    b.extend_from_slice(&theta[..nb]);
    Ok(ArxModel {
        a,
        b,
        nk,
        covariance,
        std_dev,
        loss: sse / n as f64,
        noise_variance,
    })
}

/// Identifies an OE(nb, nf, nk) model from input `u` and output `y` (same length, offsets
/// removed, record starting at rest) by the prediction-error method.
pub fn oe(
    u: &[f64],
    y: &[f64],
    orders: OeOrders,
    options: &OeOptions,
) -> Result<OeModel, IdentError> {
    validate_options(options)?;
    validate_data(u, y, &orders)?;
    let start = start_point(u, y, &orders)?;
    let mut ws = Workspace::new(u.len(), &orders);
    let (theta, iterations, stop_reason) = levenberg_marquardt(u, y, &orders, options, start, &mut ws)?;
    finish(u, y, &orders, theta, iterations, stop_reason, &mut ws)
}

fn check_finite(signal: &'static str, x: &[f64]) -> Result<(), IdentError> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(IdentError::NonFinite {
            signal,
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), IdentError> {
    if got == expected {
        Ok(())
    } else {
        Err(IdentError::LengthMismatch {
            what,
            got,
            expected,
        })
    }
}

fn validate_options(o: &OeOptions) -> Result<(), IdentError> {
    let ok = |t: f64| t.is_finite() && t >= 0.0;
    if !(ok(o.gradient_tol) && ok(o.step_tol) && ok(o.loss_tol)) {
        return Err(IdentError::InvalidOptions("tolerances must be finite and ≥ 0"));
    }
    Ok(())
}

fn validate_data(u: &[f64], y: &[f64], orders: &OeOrders) -> Result<(), IdentError> {
    check_len("y", y.len(), u.len())?;
    check_finite("u", u)?;
    check_finite("y", y)?;
    if orders.nb == 0 {
        return Err(IdentError::InvalidModel("nb must be at least 1"));
    }
    let parameters = orders.parameters();
    let max_lag = orders.max_lag();
    let required = parameters + max_lag + 1;
    if u.len() < required {
        return Err(IdentError::TooFewSamples {
            samples: u.len(),
            parameters,
            max_lag,
            required,
        });
    }
    let (u_min, u_max) = u
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    if u_min == u_max {
        return Err(IdentError::NoExcitation(
            "input is constant (remove offsets and start the record at rest)",
        ));
    }
    let (y_min, y_max) = y
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    if y_min == y_max {
        return Err(IdentError::ConstantOutput);
    }
    Ok(())
}

/// Regressor matrix `[u_{k-nk} … u_{k-nk-nb+1}, −y_{k-1} … −y_{k-na}]`, zeros before the record.
fn arx_regressors(u: &[f64], y: &[f64], orders: &OeOrders) -> DMatrix<f64> {
    instrument_matrix(u, y, orders)
}

/// Same layout as [`arx_regressors`] with `x` (an instrument) in place of `y`.
fn instrument_matrix(u: &[f64], x: &[f64], orders: &OeOrders) -> DMatrix<f64> {
    let n = u.len();
    let (nb, nf, nk) = (orders.nb, orders.nf, orders.nk);
    DMatrix::from_fn(n, nb + nf, |k, c| {
        if c < nb {
            let lag = nk + c;
            if lag <= k { u[k - lag] } else { 0.0 }
        } else {
            let lag = c - nb + 1;
            if lag <= k { -x[k - lag] } else { 0.0 }
        }
    })
}

/// Start parameters `[b…, f…]`: best stable one of ARX and its IV refinements.
fn start_point(u: &[f64], y: &[f64], orders: &OeOrders) -> Result<Vec<f64>, IdentError> {
    let (nb, nf, nk) = (orders.nb, orders.nf, orders.nk);
    let model = arx(u, y, nf, nb, nk)?;
    let mut theta: Vec<f64> = model.b[nk..].to_vec();
    theta.extend_from_slice(&model.a[1..]);
    if nf == 0 {
        // FIR: the ARX least-squares estimate is the OE optimum.
        return Ok(theta);
    }
    let mut sim = vec![0.0; u.len()];
    let mut candidates: Vec<(f64, Vec<f64>)> = Vec::new();
    let phi = arx_regressors(u, y, orders);
    let yv = DVector::from_column_slice(y);
    for _ in 0..3 {
        let Some(stable) = stabilize(&theta, nb) else {
            break;
        };
        let loss = oe_sse(u, y, &stable, orders, &mut sim);
        if loss.is_finite() {
            candidates.push((loss, stable.clone()));
        } else {
            break;
        }
        // Instrumental-variable refinement with instruments simulated from the candidate.
        let z = instrument_matrix(u, &sim, orders);
        let lhs = z.transpose() * &phi;
        let rhs = z.transpose() * &yv;
        match lhs.lu().solve(&rhs) {
            Some(next) if next.iter().all(|v| v.is_finite()) => theta = next.iter().copied().collect(),
            _ => break,
        }
    }
    candidates
        .into_iter()
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, t)| t)
        .ok_or(IdentError::UnstableStart)
}

/// Output-error sum of squares at `theta`, simulating into `sim`.
fn oe_sse(u: &[f64], y: &[f64], theta: &[f64], orders: &OeOrders, sim: &mut [f64]) -> f64 {
    filter_oe(&theta[..orders.nb], orders.nk, &theta[orders.nb..], u, sim);
    y.iter().zip(sim.iter()).map(|(a, b)| (a - b) * (a - b)).sum()
}

/// `out = B/F · u` with `B = b q^-nk`, `F = 1 + Σ f_j q^-j`; zero initial conditions.
fn filter_oe(b: &[f64], nk: usize, f: &[f64], u: &[f64], out: &mut [f64]) {
    for k in 0..u.len() {
        let mut acc = 0.0;
        for (i, &bi) in b.iter().enumerate() {
            let lag = nk + i;
            if lag <= k {
                acc += bi * u[k - lag];
            }
        }
        for (j, &fj) in f.iter().enumerate() {
            let lag = j + 1;
            if lag <= k {
                acc -= fj * out[k - lag];
            }
        }
        out[k] = acc;
    }
}

/// `out = x / F` with `F = 1 + Σ f_j q^-j`; zero initial conditions.
fn filter_all_pole(f: &[f64], x: &[f64], out: &mut [f64]) {
    for k in 0..x.len() {
        let mut acc = x[k];
        for (j, &fj) in f.iter().enumerate() {
            let lag = j + 1;
            if lag <= k {
                acc -= fj * out[k - lag];
            }
        }
        out[k] = acc;
    }
}

/// Schur–Cohn step-down test: are all roots of `1 + Σ f_j z^-j` strictly inside the unit
/// circle? `scratch` must hold `f.len()` values; no allocation.
fn is_stable(f: &[f64], scratch: &mut [f64]) -> bool {
    let n = f.len();
    let a = &mut scratch[..n];
    a.copy_from_slice(f);
    for m in (1..=n).rev() {
        let k = a[m - 1];
        if !k.is_finite() || k.abs() >= 1.0 - 1e-12 {
            return false;
        }
        let denom = 1.0 - k * k;
        // a_i ← (a_i − k·a_{m−i}) / (1 − k²), i = 1..m−1, done pairwise in place.
        let half = (m - 1) / 2;
        for i in 1..=half {
            let (ai, aj) = (a[i - 1], a[m - i - 1]);
            a[i - 1] = (ai - k * aj) / denom;
            a[m - i - 1] = (aj - k * ai) / denom;
        }
        if (m - 1) % 2 == 1 {
            let mid = m / 2;
            a[mid - 1] = a[mid - 1] * (1.0 - k) / denom;
        }
    }
    true
}

/// Roots of `z^n + c1 z^{n-1} + … + cn` (eigenvalues of the companion matrix).
fn poly_roots(c: &[f64]) -> Option<Vec<Complex<f64>>> {
    let n = c.len();
    if n == 0 {
        return Some(Vec::new());
    }
    let mut comp = DMatrix::zeros(n, n);
    for (j, &cj) in c.iter().enumerate() {
        comp[(0, j)] = -cj;
    }
    for i in 1..n {
        comp[(i, i - 1)] = 1.0;
    }
    let schur = Schur::try_new(comp, f64::EPSILON, 10_000)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

/// Returns `theta` with `F` made stable: roots outside the unit circle reflected to `1/z̄`,
/// roots on or within 1e-3 of it pulled to radius 0.999. `None` if that fails.
fn stabilize(theta: &[f64], nb: usize) -> Option<Vec<f64>> {
    let f = &theta[nb..];
    let mut scratch = vec![0.0; f.len()];
    if is_stable(f, &mut scratch) {
        return Some(theta.to_vec());
    }
    let roots = poly_roots(f)?;
    let mut poly = vec![Complex::new(1.0, 0.0)];
    for r in roots {
        let radius = r.norm();
        let r = if radius > 1.0 + 1e-3 {
            r / (radius * radius)
        } else if radius >= 0.999 {
            r * (0.999 / radius)
        } else {
            r
        };
        // poly ← poly · (1 − r z^-1)
        poly.push(Complex::new(0.0, 0.0));
        for i in (1..poly.len()).rev() {
            let prev = poly[i - 1];
            poly[i] -= r * prev;
        }
    }
    let mut out = theta[..nb].to_vec();
    out.extend(poly[1..].iter().map(|c| c.re));
    if is_stable(&out[nb..], &mut scratch) {
        Some(out)
    } else {
        None
    }
}

/// Buffers for one fit, allocated once.
struct Workspace {
    /// Model output at the current parameters.
    w: Vec<f64>,
    /// Model output at the trial parameters.
    w_trial: Vec<f64>,
    /// `u / F`.
    uf: Vec<f64>,
    /// `ŷ / F`.
    wf: Vec<f64>,
    /// `ΨᵀΨ`, row-major `d × d`.
    h: Vec<f64>,
    /// `Ψᵀe`.
    g: Vec<f64>,
    /// Damped, scaled normal matrix (Cholesky factor in place).
    a: Vec<f64>,
    /// Column scales `sqrt(H_pp)`.
    scale: Vec<f64>,
    /// Step.
    delta: Vec<f64>,
    /// Trial parameters.
    theta_trial: Vec<f64>,
    /// One row of the Jacobian of `ŷ`.
    psi: Vec<f64>,
    /// Scratch for the stability test.
    stab: Vec<f64>,
}

impl Workspace {
    fn new(n: usize, orders: &OeOrders) -> Self {
        let d = orders.parameters();
        Self {
            w: vec![0.0; n],
            w_trial: vec![0.0; n],
            uf: vec![0.0; n],
            wf: vec![0.0; n],
            h: vec![0.0; d * d],
            g: vec![0.0; d],
            a: vec![0.0; d * d],
            scale: vec![0.0; d],
            delta: vec![0.0; d],
            theta_trial: vec![0.0; d],
            psi: vec![0.0; d],
            stab: vec![0.0; orders.nf],
        }
    }
}

/// Given `ws.w` (the model output at `theta`), fills `ws.h = ΨᵀΨ`, `ws.g = Ψᵀe`; returns `Σe²`.
fn normal_equations(u: &[f64], y: &[f64], theta: &[f64], orders: &OeOrders, ws: &mut Workspace) -> f64 {
    let (nb, nk) = (orders.nb, orders.nk);
    let d = orders.parameters();
    let f = &theta[nb..];
    filter_all_pole(f, u, &mut ws.uf);
    filter_all_pole(f, &ws.w, &mut ws.wf);
    ws.h.iter_mut().for_each(|v| *v = 0.0);
    ws.g.iter_mut().for_each(|v| *v = 0.0);
    let mut sse = 0.0;
    for k in 0..u.len() {
        for i in 0..nb {
            let lag = nk + i;
            ws.psi[i] = if lag <= k { ws.uf[k - lag] } else { 0.0 };
        }
        for j in 0..orders.nf {
            let lag = j + 1;
            ws.psi[nb + j] = if lag <= k { -ws.wf[k - lag] } else { 0.0 };
        }
        let e = y[k] - ws.w[k];
        sse += e * e;
        for p in 0..d {
            let pp = ws.psi[p];
            ws.g[p] += pp * e;
            let row = &mut ws.h[p * d..(p + 1) * d];
            for q in p..d {
                row[q] += pp * ws.psi[q];
            }
        }
    }
    for p in 0..d {
        for q in 0..p {
            ws.h[p * d + q] = ws.h[q * d + p];
        }
    }
    sse
}

/// In-place Cholesky of the row-major `d × d` matrix `a` and solve `a x = b` (x into `b`).
/// Returns false if `a` is not numerically positive definite.
fn cholesky_solve(a: &mut [f64], b: &mut [f64], d: usize) -> bool {
    for j in 0..d {
        let mut s = a[j * d + j];
        for k in 0..j {
            s -= a[j * d + k] * a[j * d + k];
        }
        if s <= 0.0 || !s.is_finite() {
            return false;
        }
        let l = s.sqrt();
        a[j * d + j] = l;
        for i in j + 1..d {
            let mut s = a[i * d + j];
            for k in 0..j {
                s -= a[i * d + k] * a[j * d + k];
            }
            a[i * d + j] = s / l;
        }
    }
    for i in 0..d {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * d + k] * b[k];
        }
        b[i] = s / a[i * d + i];
    }
    for i in (0..d).rev() {
        let mut s = b[i];
        for k in i + 1..d {
            s -= a[k * d + i] * b[k];
        }
        b[i] = s / a[i * d + i];
    }
    true
}

/// Levenberg–Marquardt on `Σe²` with Marquardt scaling; returns `(θ, steps tried, reason)`.
/// On return `ws.w`, `ws.h` hold the model output and `ΨᵀΨ` at `θ`.
fn levenberg_marquardt(
    u: &[f64],
    y: &[f64],
    orders: &OeOrders,
    options: &OeOptions,
    mut theta: Vec<f64>,
    ws: &mut Workspace,
) -> Result<(Vec<f64>, usize, StopReason), IdentError> {
    let d = orders.parameters();
    let nb = orders.nb;
    let n = u.len();
    filter_oe(&theta[..nb], orders.nk, &theta[nb..], u, &mut ws.w);
    let mut sse = normal_equations(u, y, &theta, orders, ws);
    if !sse.is_finite() {
        return Err(IdentError::NonFiniteLoss);
    }
    // Residuals at round-off level of the output: nothing left to fit.
    let y_max = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let round_off_sse = n as f64 * (8.0 * f64::EPSILON * y_max).powi(2);
    let mut lambda = 1e-3;
    let mut nu = 2.0;
    let mut iterations = 0;
    loop {
        if sse <= round_off_sse {
            return Ok((theta, iterations, StopReason::LossTolerance));
        }
        for p in 0..d {
            let hpp = ws.h[p * d + p];
            if hpp <= 0.0 || !hpp.is_finite() {
                return Err(IdentError::NotIdentifiable(
                    "a parameter has no influence on the output",
                ));
            }
            ws.scale[p] = hpp.sqrt();
        }
        let e_norm = sse.sqrt();
        let max_cos = (0..d)
            .map(|p| ws.g[p].abs() / (ws.scale[p] * e_norm))
            .fold(0.0, f64::max);
        if max_cos <= options.gradient_tol {
            return Ok((theta, iterations, StopReason::GradientTolerance));
        }
        if iterations >= options.max_iterations {
            return Ok((theta, iterations, StopReason::MaxIterations));
        }
        iterations += 1;
        // Scaled damped system (S⁻¹HS⁻¹ + λI) z = S⁻¹g, step δ = S⁻¹z.
        for p in 0..d {
            for q in 0..d {
                ws.a[p * d + q] = ws.h[p * d + q] / (ws.scale[p] * ws.scale[q]);
            }
            ws.a[p * d + p] += lambda;
            ws.delta[p] = ws.g[p] / ws.scale[p];
        }
        let solved = cholesky_solve(&mut ws.a, &mut ws.delta, d);
        let mut accepted = false;
        if solved {
            // Predicted decrease of Σe²: zᵀ(S⁻¹g) + λ‖z‖² (z the scaled step).
            let mut predicted = 0.0;
            let mut step_norm = 0.0;
            let mut theta_norm = 0.0;
            for p in 0..d {
                let z = ws.delta[p];
                predicted += z * ws.g[p] / ws.scale[p] + lambda * z * z;
                step_norm += z * z;
                theta_norm += (theta[p] * ws.scale[p]).powi(2);
                ws.delta[p] = z / ws.scale[p];
                ws.theta_trial[p] = theta[p] + ws.delta[p];
            }
            let stable = is_stable(&ws.theta_trial[nb..], &mut ws.stab);
            if stable {
                let trial_sse = oe_sse(u, y, &ws.theta_trial, orders, &mut ws.w_trial);
                if trial_sse.is_finite() && trial_sse < sse {
                    accepted = true;
                    let rho = (sse - trial_sse) / predicted;
                    lambda *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                    lambda = lambda.max(1e-12);
                    nu = 2.0;
                    let actual_rel = (sse - trial_sse) / trial_sse.max(f64::MIN_POSITIVE);
                    let predicted_rel = predicted / trial_sse.max(f64::MIN_POSITIVE);
                    theta.copy_from_slice(&ws.theta_trial);
                    std::mem::swap(&mut ws.w, &mut ws.w_trial);
                    sse = normal_equations(u, y, &theta, orders, ws);
                    let step_small = step_norm.sqrt()
                        <= options.step_tol * (theta_norm.sqrt() + options.step_tol);
                    if step_small {
                        return Ok((theta, iterations, StopReason::StepTolerance));
                    }
                    if actual_rel <= options.loss_tol && predicted_rel <= options.loss_tol {
                        return Ok((theta, iterations, StopReason::LossTolerance));
                    }
                }
            }
        }
        if !accepted {
            lambda *= nu;
            nu *= 2.0;
            if lambda > 1e16 {
                return Ok((theta, iterations, StopReason::StepTolerance));
            }
        }
    }
}

/// Builds the model and its statistics at the final `theta` (with `ws` current at `theta`).
fn finish(
    u: &[f64],
    y: &[f64],
    orders: &OeOrders,
    theta: Vec<f64>,
    iterations: usize,
    stop_reason: StopReason,
    ws: &mut Workspace,
) -> Result<OeModel, IdentError> {
    let n = u.len();
    let d = orders.parameters();
    let sse = normal_equations(u, y, &theta, orders, ws);
    let noise_variance = sse / (n - d) as f64;
    // Covariance σ̂²·H⁻¹ through the scaled Cholesky factor, column by column.
    let mut scale = vec![0.0; d];
    for (p, s) in scale.iter_mut().enumerate() {
        let hpp = ws.h[p * d + p];
        if hpp <= 0.0 {
            return Err(IdentError::NotIdentifiable("a parameter has no influence on the output"));
        }
        *s = hpp.sqrt();
    }
    let scaled = DMatrix::from_fn(d, d, |p, q| ws.h[p * d + q] / (scale[p] * scale[q]));
    let chol = scaled.cholesky().ok_or(IdentError::NotIdentifiable(
        "singular Jacobian at the optimum (pole-zero cancellation or too little excitation)",
    ))?;
    let inv = chol.inverse();
    if inv.iter().any(|v| !v.is_finite()) || inv.diagonal().max() > 1e14 {
        return Err(IdentError::NotIdentifiable(
            "Jacobian numerically rank-deficient at the optimum (pole-zero cancellation)",
        ));
    }
    let covariance = DMatrix::from_fn(d, d, |p, q| noise_variance * inv[(p, q)] / (scale[p] * scale[q]));
    let std_dev = (0..d).map(|p| covariance[(p, p)].max(0.0).sqrt()).collect();
    let mut b = vec![0.0; orders.nk];
    b.extend_from_slice(&theta[..orders.nb]);
    let mut f = vec![1.0];
    f.extend_from_slice(&theta[orders.nb..]);
    let fit = fit_percent(y, &ws.w)?;
    Ok(OeModel {
        b,
        f,
        nk: orders.nk,
        covariance,
        std_dev,
        loss: sse / n as f64,
        noise_variance,
        fit_percent: fit,
        iterations,
        stop_reason,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schur_cohn_agrees_with_roots() {
        let mut scratch = [0.0; 3];
        // (1 − 0.9 z⁻¹)(1 − 0.5 z⁻¹)(1 + 0.3 z⁻¹): stable.
        let stable = [-1.1, 0.18, 0.135];
        assert!(is_stable(&stable, &mut scratch));
        // (1 − 1.1 z⁻¹)(1 − 0.5 z⁻¹): one root outside.
        let unstable = [-1.6, 0.55];
        assert!(!is_stable(&unstable, &mut scratch));
        // Complex pair at radius 0.95, angle 0.3, times (1 − 0.2 z⁻¹).
        let (r, w): (f64, f64) = (0.95, 0.3);
        let (c1, c2) = (-2.0 * r * w.cos(), r * r);
        let f3 = [c1 - 0.2, c2 - 0.2 * c1, -0.2 * c2];
        assert!(is_stable(&f3, &mut scratch));
        let (r, w): (f64, f64) = (1.02, 0.3);
        let (c1, c2) = (-2.0 * r * w.cos(), r * r);
        let f3 = [c1 - 0.2, c2 - 0.2 * c1, -0.2 * c2];
        assert!(!is_stable(&f3, &mut scratch));
    }

    #[test]
    fn stabilize_reflects_roots() {
        // b = [1], F = (1 − 2 z⁻¹)(1 − 0.5 z⁻¹) → reflected (1 − 0.5 z⁻¹)².
        let theta = [1.0, -2.5, 1.0];
        let s = stabilize(&theta, 1).expect("stabilizable");
        assert!((s[1] + 1.0).abs() < 1e-12 && (s[2] - 0.25).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn cholesky_solves_spd_system() {
        let mut a = [4.0, 2.0, 2.0, 3.0];
        let mut b = [2.0, 1.0];
        assert!(cholesky_solve(&mut a, &mut b, 2));
        // Solution of [[4,2],[2,3]] x = [2,1] is [0.5, 0].
        assert!((b[0] - 0.5).abs() < 1e-14 && b[1].abs() < 1e-14);
        let mut a = [1.0, 2.0, 2.0, 1.0];
        let mut b = [1.0, 1.0];
        assert!(!cholesky_solve(&mut a, &mut b, 2));
    }
}
