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
//! [`oe`] minimises `Σ e_k²` over `θ = [b1 … b_nb, f1 … f_nf]` with Levenberg–Marquardt
//! (Marquardt scaling). The gradient is analytic: `∂ŷ_k/∂b_i = (u/F)_{k-nk-i+1}` and
//! `∂ŷ_k/∂f_j = −(ŷ/F)_{k-j}`. The start is the candidate of lowest output-error loss among an
//! ARX least-squares fit, instrumental-variable refinements of it and Steiglitz–McBride
//! iterations, each with unstable roots of `F` reflected into the unit circle; a step that would
//! leave `F` unstable (Schur–Cohn test) is rejected and damped. All buffers are allocated once
//! per fit. The OE loss is not convex: for systems with near pole-zero cancellations the search
//! can end in a local minimum.

use nalgebra::{Complex, DMatrix, DVector};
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
    /// Also search from the plain ARX estimate when it is not the start of lowest loss, and keep
    /// the lower minimum (the OE loss is multimodal; about twice the time when it runs).
    pub search_from_arx: bool,
}

impl Default for OeOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            gradient_tol: 1e-10,
            step_tol: 1e-11,
            loss_tol: 1e-12,
            search_from_arx: true,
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
    let spread: f64 = y
        .iter()
        .map(|v| (v - mean) * (v - mean))
        .sum::<f64>()
        .sqrt();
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
        _ => {
            return Err(IdentError::InvalidModel(
                "F must have a nonzero leading coefficient",
            ));
        }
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
    let mut rhs = DVector::from_column_slice(y);
    qr.q_tr_mul(&mut rhs);
    let rhs = rhs.rows(0, d).into_owned();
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
    let mut ws = Workspace::new(u.len(), &orders);
    let starts = start_point(u, y, &orders, &mut ws)?;
    let mut run = levenberg_marquardt(u, y, &orders, options, starts.lowest_loss, &mut ws)?;
    // The OE loss is multimodal: the start of lowest loss can lie in another basin than the
    // plain ARX estimate (seen near pole–zero cancellations), so search from both and keep the
    // lower minimum. The second search is an alternative: if it fails, the first result stands;
    // it replaces the first only when its loss is lower by more than 1e-6 (relative), i.e. when it
    // found another minimum, not the same one to rounding.
    if let Some(arx) = starts.arx.filter(|_| options.search_from_arx)
        && let Ok(other) = levenberg_marquardt(u, y, &orders, options, arx, &mut ws)
    {
        let mut sse = |theta: &[f64]| oe_sse(u, y, theta, &orders, &mut ws.w_trial);
        if sse(&other.theta) < sse(&run.theta) * (1.0 - 1e-6) {
            run = other;
        }
    }
    finish(u, y, &orders, run, &mut ws)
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
        return Err(IdentError::InvalidOptions(
            "tolerances must be finite and ≥ 0",
        ));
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
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if u_min == u_max {
        return Err(IdentError::NoExcitation(
            "input is constant (remove offsets and start the record at rest)",
        ));
    }
    let (y_min, y_max) = y
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if y_min == y_max {
        return Err(IdentError::ConstantOutput);
    }
    Ok(())
}

/// Regressor matrix `[u_{k-nk} … u_{k-nk-nb+1}, −y_{k-1} … −y_{k-na}]`, zeros before the record.
fn arx_regressors(u: &[f64], y: &[f64], orders: &OeOrders) -> DMatrix<f64> {
    let n = u.len();
    let (nb, nf, nk) = (orders.nb, orders.nf, orders.nk);
    DMatrix::from_fn(n, nb + nf, |k, c| {
        if c < nb {
            let lag = nk + c;
            if lag <= k { u[k - lag] } else { 0.0 }
        } else {
            let lag = c - nb + 1;
            if lag <= k { -y[k - lag] } else { 0.0 }
        }
    })
}

/// Start parameters `[b…, f…]` of the search.
struct Starts {
    /// The stable candidate of lowest output-error loss.
    lowest_loss: Vec<f64>,
    /// The (stabilised) ARX estimate, when it is not the candidate of lowest loss.
    arx: Option<Vec<f64>>,
}

/// Start parameters for the search: the stable candidate of lowest output-error loss among ARX
/// least squares, two instrumental-variable refinements of it (instruments simulated from the
/// previous candidate) and four Steiglitz–McBride iterations (ARX on `u/F̂`, `y/F̂`) from the ARX
/// estimate; and the ARX estimate itself.
fn start_point(
    u: &[f64],
    y: &[f64],
    orders: &OeOrders,
    ws: &mut Workspace,
) -> Result<Starts, IdentError> {
    let (nb, nf, nk) = (orders.nb, orders.nf, orders.nk);
    let d = orders.parameters();
    let model = arx(u, y, nf, nb, nk)?;
    let mut arx_theta: Vec<f64> = model.b[nk..].to_vec();
    arx_theta.extend_from_slice(&model.a[1..]);
    if nf == 0 {
        // FIR: the ARX least-squares estimate is the OE optimum.
        return Ok(Starts {
            lowest_loss: arx_theta,
            arx: None,
        });
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    let Some(arx_stable) = consider_start(u, y, orders, &arx_theta, ws, &mut best) else {
        return Err(IdentError::UnstableStart);
    };
    // Instrumental variables: (ZᵀΦ) θ = Zᵀy, Z built from u and the simulated output.
    let mut current = arx_stable.clone();
    for _ in 0..2 {
        filter_oe(&current[..nb], nk, &current[nb..], u, &mut ws.w_trial);
        cross_gram((u, &ws.w_trial), (u, y), y, orders, &mut ws.h, &mut ws.g);
        let lhs = DMatrix::from_row_slice(d, d, &ws.h);
        let Some(next) = lhs.lu().solve(&DVector::from_column_slice(&ws.g)) else {
            break;
        };
        let next: Vec<f64> = next.iter().copied().collect();
        match consider_start(u, y, orders, &next, ws, &mut best) {
            Some(stable) => current = stable,
            None => break,
        }
    }
    // Steiglitz–McBride: ARX on data prefiltered by the current 1/F̂.
    let arx_stable_start = arx_stable.clone();
    let mut current = arx_stable;
    for _ in 0..4 {
        filter_all_pole(&current[nb..], u, &mut ws.uf);
        filter_all_pole(&current[nb..], y, &mut ws.wf);
        cross_gram(
            (&ws.uf, &ws.wf),
            (&ws.uf, &ws.wf),
            &ws.wf,
            orders,
            &mut ws.h,
            &mut ws.g,
        );
        if !diagonal_scale(&ws.h, d, &mut ws.scale)
            || !damped_scaled_solve(&ws.h, &ws.g, &ws.scale, 0.0, &mut ws.a, &mut ws.delta)
        {
            break;
        }
        let next: Vec<f64> = (0..d).map(|p| ws.delta[p] / ws.scale[p]).collect();
        match consider_start(u, y, orders, &next, ws, &mut best) {
            Some(stable) => current = stable,
            None => break,
        }
    }
    let (_, lowest_loss) = best.ok_or(IdentError::UnstableStart)?;
    let arx = (lowest_loss != arx_stable_start).then_some(arx_stable_start);
    Ok(Starts { lowest_loss, arx })
}

/// Stabilises `theta`, evaluates its output-error loss and keeps it in `best` if lowest so far.
/// Returns the stabilised parameters, or `None` if `F` cannot be stabilised or the loss is not
/// finite.
fn consider_start(
    u: &[f64],
    y: &[f64],
    orders: &OeOrders,
    theta: &[f64],
    ws: &mut Workspace,
    best: &mut Option<(f64, Vec<f64>)>,
) -> Option<Vec<f64>> {
    if theta.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let stable = stabilize(theta, orders.nb)?;
    let loss = oe_sse(u, y, &stable, orders, &mut ws.w_trial);
    if !loss.is_finite() {
        return None;
    }
    if best.as_ref().is_none_or(|(l, _)| loss < *l) {
        *best = Some((loss, stable.clone()));
    }
    Some(stable)
}

/// Output-error sum of squares at `theta`, simulating into `sim`.
fn oe_sse(u: &[f64], y: &[f64], theta: &[f64], orders: &OeOrders, sim: &mut [f64]) -> f64 {
    filter_oe(&theta[..orders.nb], orders.nk, &theta[orders.nb..], u, sim);
    y.iter()
        .zip(sim.iter())
        .map(|(a, b)| (a - b) * (a - b))
        .sum()
}

/// `out = B/F · u` with `B = b q^-nk`, `F = 1 + Σ f_j q^-j`; zero initial conditions.
fn filter_oe(b: &[f64], nk: usize, f: &[f64], u: &[f64], out: &mut [f64]) {
    // Moving-average part (vectorises over k), then the recursion in place.
    out.iter_mut().for_each(|v| *v = 0.0);
    let n = u.len();
    for (i, &bi) in b.iter().enumerate() {
        let lag = (nk + i).min(n);
        for (o, &uk) in out[lag..].iter_mut().zip(&u[..n - lag]) {
            *o += bi * uk;
        }
    }
    all_pole_in_place(f, out);
}

/// `out = x / F` with `F = 1 + Σ f_j q^-j`; zero initial conditions.
fn filter_all_pole(f: &[f64], x: &[f64], out: &mut [f64]) {
    out.copy_from_slice(x);
    all_pole_in_place(f, out);
}

/// `buf ← buf / F` in place, zero initial conditions. Up to order 3 the recursion state stays
/// in registers (missing coefficients are zero); the oldest lag is subtracted first so that only
/// the last multiply-subtract waits for the previous output.
fn all_pole_in_place(f: &[f64], buf: &mut [f64]) {
    let m = f.len();
    if m == 0 {
        return;
    }
    if m <= 3 {
        let coef = |j: usize| f.get(j).copied().unwrap_or(0.0);
        let (c1, c2, c3) = (coef(0), coef(1), coef(2));
        let (mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0);
        for v in buf.iter_mut() {
            let out = *v - c3 * s3 - c2 * s2 - c1 * s1;
            s3 = s2;
            s2 = s1;
            s1 = out;
            *v = out;
        }
    } else {
        for k in 0..buf.len() {
            let mut acc = buf[k];
            for j in (0..m.min(k)).rev() {
                acc -= f[j] * buf[k - 1 - j];
            }
            buf[k] = acc;
        }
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

/// Returns `theta` with `F` made stable: roots outside the unit circle reflected to `1/z̄`,
/// roots on or within 1e-3 of it pulled to radius 0.999. `None` if that fails.
fn stabilize(theta: &[f64], nb: usize) -> Option<Vec<f64>> {
    let f = &theta[nb..];
    let mut scratch = vec![0.0; f.len()];
    if is_stable(f, &mut scratch) {
        return Some(theta.to_vec());
    }
    // Roots of z^n + f1 z^(n-1) + … + fn, the poles of 1/F.
    let mut monic = Vec::with_capacity(f.len() + 1);
    monic.push(1.0);
    monic.extend_from_slice(f);
    let roots = crate::lti::poly_roots(&monic).ok()?;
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
    /// Output error `y − ŷ`.
    e: Vec<f64>,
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
            e: vec![0.0; n],
            stab: vec![0.0; orders.nf],
        }
    }
}

/// Given `ws.w` (the model output at `theta`), fills `ws.h = ΨᵀΨ`, `ws.g = Ψᵀe`; returns `Σe²`.
///
/// `Ψ = ∂ŷ/∂θ` has the regressor layout of [`cross_gram`] built from `uf = u/F`, `wf = ŷ/F`.
fn normal_equations(
    u: &[f64],
    y: &[f64],
    theta: &[f64],
    orders: &OeOrders,
    ws: &mut Workspace,
) -> f64 {
    let f = &theta[orders.nb..];
    filter_all_pole(f, u, &mut ws.uf);
    filter_all_pole(f, &ws.w, &mut ws.wf);
    for ((e, &yk), &wk) in ws.e.iter_mut().zip(y).zip(&ws.w) {
        *e = yk - wk;
    }
    cross_gram(
        (&ws.uf, &ws.wf),
        (&ws.uf, &ws.wf),
        &ws.e,
        orders,
        &mut ws.h,
        &mut ws.g,
    );
    dot(&ws.e, &ws.e)
}

/// Fills `h` (row-major `d × d`) with `LᵀR` and `g` with `Lᵀt`, where a pair `(us, xs)` stands
/// for the regressor matrix whose column `p` is `us` delayed `nk + p` samples (`p < nb`) or
/// `−xs` delayed `p − nb + 1` samples (zero before the record). Every entry is one dot product
/// of two slices; when `left` and `right` are the same signals only the upper half is computed.
fn cross_gram<'a>(
    left: (&'a [f64], &'a [f64]),
    right: (&'a [f64], &'a [f64]),
    target: &[f64],
    orders: &OeOrders,
    h: &mut [f64],
    g: &mut [f64],
) {
    let (nb, nk) = (orders.nb, orders.nk);
    let d = orders.parameters();
    let n = target.len();
    let symmetric = std::ptr::eq(left.0, right.0) && std::ptr::eq(left.1, right.1);
    // (signal, sign, delay) of column p.
    let column = |pair: (&'a [f64], &'a [f64]), p: usize| -> (&'a [f64], f64, usize) {
        if p < nb {
            (pair.0, 1.0, (nk + p).min(n))
        } else {
            (pair.1, -1.0, (p - nb + 1).min(n))
        }
    };
    for p in 0..d {
        let (sp, sign_p, lag_p) = column(left, p);
        g[p] = sign_p * dot(&sp[..n - lag_p], &target[lag_p..]);
        for q in if symmetric { p } else { 0 }..d {
            let (sq, sign_q, lag_q) = column(right, q);
            let start = lag_p.max(lag_q);
            let v =
                sign_p * sign_q * dot(&sp[start - lag_p..n - lag_p], &sq[start - lag_q..n - lag_q]);
            h[p * d + q] = v;
            if symmetric {
                h[q * d + p] = v;
            }
        }
    }
}

/// Dot product with four independent partial sums (lets the compiler use SIMD).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// Column scales `scale_p = sqrt(h_pp)`; false if a diagonal entry is not positive and finite.
fn diagonal_scale(h: &[f64], d: usize, scale: &mut [f64]) -> bool {
    for (p, s) in scale.iter_mut().enumerate().take(d) {
        let hpp = h[p * d + p];
        if hpp <= 0.0 || !hpp.is_finite() {
            return false;
        }
        *s = hpp.sqrt();
    }
    true
}

/// Solves `(S⁻¹hS⁻¹ + λI) z = S⁻¹g` (`S = diag(scale)`) into `z`, using `a` as scratch; the
/// unscaled solution of `(h + λ·diag(h)) x = g` is `x = S⁻¹z`. False if not positive definite.
fn damped_scaled_solve(
    h: &[f64],
    g: &[f64],
    scale: &[f64],
    lambda: f64,
    a: &mut [f64],
    z: &mut [f64],
) -> bool {
    let d = g.len();
    for p in 0..d {
        for q in 0..d {
            a[p * d + q] = h[p * d + q] / (scale[p] * scale[q]);
        }
        a[p * d + p] += lambda;
        z[p] = g[p] / scale[p];
    }
    cholesky_solve(a, z, d)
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

/// End point of the Levenberg–Marquardt search.
struct SearchResult {
    theta: Vec<f64>,
    iterations: usize,
    stop_reason: StopReason,
}

/// Levenberg–Marquardt on `Σe²` with Marquardt scaling, from `theta` (F stable).
fn levenberg_marquardt(
    u: &[f64],
    y: &[f64],
    orders: &OeOrders,
    options: &OeOptions,
    mut theta: Vec<f64>,
    ws: &mut Workspace,
) -> Result<SearchResult, IdentError> {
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
    // Damping relative to the unit diagonal of the scaled normal matrix.
    let mut lambda = 1e-6;
    let mut nu = 2.0;
    let mut iterations = 0;
    loop {
        if sse <= round_off_sse {
            return Ok(SearchResult {
                theta,
                iterations,
                stop_reason: StopReason::LossTolerance,
            });
        }
        if !diagonal_scale(&ws.h, d, &mut ws.scale) {
            return Err(IdentError::NotIdentifiable(
                "a parameter has no influence on the output",
            ));
        }
        let e_norm = sse.sqrt();
        let max_cos = (0..d)
            .map(|p| ws.g[p].abs() / (ws.scale[p] * e_norm))
            .fold(0.0, f64::max);
        if max_cos <= options.gradient_tol {
            return Ok(SearchResult {
                theta,
                iterations,
                stop_reason: StopReason::GradientTolerance,
            });
        }
        if iterations >= options.max_iterations {
            return Ok(SearchResult {
                theta,
                iterations,
                stop_reason: StopReason::MaxIterations,
            });
        }
        iterations += 1;
        // Scaled damped system (S⁻¹HS⁻¹ + λI) z = S⁻¹g, step δ = S⁻¹z.
        let mut accepted = false;
        if damped_scaled_solve(&ws.h, &ws.g, &ws.scale, lambda, &mut ws.a, &mut ws.delta) {
            // Predicted decrease of Σe² under the Gauss–Newton model: zᵀ(S⁻¹g) + λ‖z‖².
            let mut predicted = 0.0;
            let mut step_norm = 0.0;
            let mut theta_norm = 0.0;
            for (p, (&t, trial)) in theta.iter().zip(ws.theta_trial.iter_mut()).enumerate() {
                let (z, s) = (ws.delta[p], ws.scale[p]);
                predicted += z * ws.g[p] / s + lambda * z * z;
                step_norm += z * z;
                theta_norm += (t * s).powi(2);
                *trial = t + z / s;
            }
            if is_stable(&ws.theta_trial[nb..], &mut ws.stab) {
                let trial_sse = oe_sse(u, y, &ws.theta_trial, orders, &mut ws.w_trial);
                if trial_sse.is_finite() {
                    let actual_rel = (sse - trial_sse) / sse;
                    let predicted_rel = predicted / sse;
                    let rho = (sse - trial_sse) / predicted;
                    // MINPACK-style: neither the model nor the data promise any further decrease.
                    let loss_converged = actual_rel.abs() <= options.loss_tol
                        && predicted_rel <= options.loss_tol
                        && rho <= 2.0;
                    if trial_sse < sse {
                        accepted = true;
                        lambda = (lambda * (1.0 - (2.0 * rho - 1.0).powi(3)).max(0.1)).max(1e-15);
                        nu = 2.0;
                        theta.copy_from_slice(&ws.theta_trial);
                        std::mem::swap(&mut ws.w, &mut ws.w_trial);
                        sse = normal_equations(u, y, &theta, orders, ws);
                        let step_small = step_norm.sqrt()
                            <= options.step_tol * (theta_norm.sqrt() + options.step_tol);
                        if step_small {
                            return Ok(SearchResult {
                                theta,
                                iterations,
                                stop_reason: StopReason::StepTolerance,
                            });
                        }
                    }
                    if loss_converged {
                        return Ok(SearchResult {
                            theta,
                            iterations,
                            stop_reason: StopReason::LossTolerance,
                        });
                    }
                }
            }
        }
        if !accepted {
            lambda *= nu;
            nu *= 2.0;
            if lambda > 1e16 {
                return Ok(SearchResult {
                    theta,
                    iterations,
                    stop_reason: StopReason::StepTolerance,
                });
            }
        }
    }
}

/// Builds the model and its statistics at the end point of the search.
fn finish(
    u: &[f64],
    y: &[f64],
    orders: &OeOrders,
    run: SearchResult,
    ws: &mut Workspace,
) -> Result<OeModel, IdentError> {
    let theta = run.theta;
    let n = u.len();
    let d = orders.parameters();
    filter_oe(
        &theta[..orders.nb],
        orders.nk,
        &theta[orders.nb..],
        u,
        &mut ws.w,
    );
    let sse = normal_equations(u, y, &theta, orders, ws);
    let noise_variance = sse / (n - d) as f64;
    // Covariance σ̂²·H⁻¹ through the Cholesky factor of the unit-diagonal S⁻¹HS⁻¹; a scaled
    // inverse beyond 1e14 (condition number of that order) means no usable estimate.
    let mut scale = vec![0.0; d];
    if !diagonal_scale(&ws.h, d, &mut scale) {
        return Err(IdentError::NotIdentifiable(
            "a parameter has no influence on the output",
        ));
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
    let covariance = DMatrix::from_fn(d, d, |p, q| {
        noise_variance * inv[(p, q)] / (scale[p] * scale[q])
    });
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
        iterations: run.iterations,
        stop_reason: run.stop_reason,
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
        assert!(
            (s[1] + 1.0).abs() < 1e-12 && (s[2] - 0.25).abs() < 1e-12,
            "{s:?}"
        );
    }

    #[test]
    fn fast_filters_match_direct_form() {
        let u: Vec<f64> = (0..200).map(|k| ((k * 7919) % 13) as f64 - 6.0).collect();
        // Stable F of orders 0..=6 (products of (1 − 0.6 z⁻¹)), B of 3 taps, delays 0..=2.
        for nf in 0..=6 {
            // (1 − 0.6 z⁻¹)^nf: f_i = C(nf, i)·(−0.6)^i.
            let mut f = vec![1.0; nf + 1];
            for i in 1..=nf {
                f[i] = f[i - 1] * (nf + 1 - i) as f64 / i as f64 * -0.6;
            }
            for nk in 0..=2 {
                let taps = [0.5, -0.25, 0.125];
                let mut b = vec![0.0; nk];
                b.extend_from_slice(&taps);
                let mut direct = vec![0.0; u.len()];
                simulate_tf(&b, &f, &u, &mut direct).expect("valid model");
                let mut fast = vec![0.0; u.len()];
                filter_oe(&taps, nk, &f[1..], &u, &mut fast);
                let err = direct
                    .iter()
                    .zip(&fast)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let scale = direct.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
                assert!(err <= 1e-12 * scale, "nf {nf} nk {nk}: {err:e}");
            }
        }
    }

    #[test]
    fn dot_handles_every_remainder() {
        for n in 0..11 {
            let a: Vec<f64> = (0..n).map(|i| i as f64 + 1.0).collect();
            let expected: f64 = a.iter().map(|v| v * v).sum();
            assert_eq!(dot(&a, &a), expected);
        }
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
