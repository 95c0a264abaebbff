//! Discrete SISO transfer functions `B(q)/F(q)` in Matlab `idpoly` conventions.

use nalgebra::{Complex, DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::poly::{poly_from_roots, poly_roots};
use super::{LtiError, StateSpace, eigenvalues};

/// Discrete SISO transfer function `y_k = B(q)/F(q) · u_k` in powers of the delay `q⁻¹`
/// (Matlab `idpoly`/`oe` conventions):
///
/// - `b = [b0, b1, …, bm]` is `B(q) = b0 + b1 q⁻¹ + … + bm q⁻ᵐ`, **including** the `nk` leading
///   zeros of the input delay (nk = 1, nb = 3: `[0, b1, b2, b3]`);
/// - `f = [1, f1, …, fn]` is the monic `F(q) = 1 + f1 q⁻¹ + … + fn q⁻ⁿ`;
/// - `sample_period` in seconds.
///
/// Multiplying by `z^N`, `N = max(m, n)`, gives the rational function of `z` whose poles are the
/// roots of `z^N F` (so `N − n` poles at the origin when `B` is longer than `F`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TransferFunctionData", into = "TransferFunctionData")]
pub struct TransferFunction {
    b: Vec<f64>,
    f: Vec<f64>,
    sample_period: f64,
}

/// Serialised form of [`TransferFunction`] (validated on load).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TransferFunctionData {
    b: Vec<f64>,
    f: Vec<f64>,
    sample_period_s: f64,
}

impl TryFrom<TransferFunctionData> for TransferFunction {
    type Error = LtiError;
    fn try_from(d: TransferFunctionData) -> Result<Self, LtiError> {
        TransferFunction::new(d.b, d.f, d.sample_period_s)
    }
}

impl From<TransferFunction> for TransferFunctionData {
    fn from(t: TransferFunction) -> Self {
        TransferFunctionData {
            b: t.b,
            f: t.f,
            sample_period_s: t.sample_period,
        }
    }
}

impl TransferFunction {
    /// Builds `B(q)/F(q)`. `b` and `f` must be non-empty and finite, `f[0] ≠ 0`; if
    /// `f[0] ≠ 1` both polynomials are divided by `f[0]` (same transfer function, monic `F`).
    /// `sample_period` (s) must be finite and positive.
    pub fn new(b: Vec<f64>, f: Vec<f64>, sample_period: f64) -> Result<Self, LtiError> {
        if b.is_empty() {
            return Err(LtiError::EmptyPolynomial { what: "B" });
        }
        if f.is_empty() {
            return Err(LtiError::EmptyPolynomial { what: "F" });
        }
        if b.iter().chain(&f).any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite {
                what: "transfer-function coefficients",
            });
        }
        check_sample_period(sample_period)?;
        let f0 = f[0];
        if f0 == 0.0 {
            return Err(LtiError::ZeroLeadingCoefficient);
        }
        let (b, f) = if f0 == 1.0 {
            (b, f)
        } else {
            (
                b.into_iter().map(|v| v / f0).collect(),
                f.into_iter().map(|v| v / f0).collect(),
            )
        };
        Ok(TransferFunction {
            b,
            f,
            sample_period,
        })
    }

    /// Numerator coefficients `[b0, …, bm]` (powers of `q⁻¹`, delay zeros included).
    pub fn b(&self) -> &[f64] {
        &self.b
    }

    /// Monic denominator coefficients `[1, f1, …, fn]` (powers of `q⁻¹`).
    pub fn f(&self) -> &[f64] {
        &self.f
    }

    /// Sample period, s.
    pub fn sample_period(&self) -> f64 {
        self.sample_period
    }

    /// Input delay `nk`: the number of leading zeros of `b` (`b.len()` if `B ≡ 0`).
    pub fn nk(&self) -> usize {
        self.b.iter().take_while(|&&v| v == 0.0).count()
    }

    /// Number of numerator coefficients after the delay (Matlab `nb`).
    pub fn nb(&self) -> usize {
        self.b.len() - self.nk().min(self.b.len())
    }

    /// Denominator order (Matlab `nf`).
    pub fn nf(&self) -> usize {
        self.f.len() - 1
    }

    /// Order `N = max(m, n)` of the realisation.
    pub fn order(&self) -> usize {
        (self.b.len().max(self.f.len())) - 1
    }

    /// Poles in the z-plane (N of them, see the type's doc).
    pub fn poles(&self) -> Result<Vec<Complex<f64>>, LtiError> {
        let mut p = poly_roots(&self.f)?;
        p.resize(self.order(), Complex::new(0.0, 0.0));
        Ok(p)
    }

    /// Finite zeros in the z-plane: roots of `z^N B(z⁻¹)` (delay zeros of `b` become missing,
    /// i.e. infinite, zeros; a shorter `B` than `F` adds zeros at the origin).
    pub fn zeros(&self) -> Result<Vec<Complex<f64>>, LtiError> {
        if self.b.iter().all(|&v| v == 0.0) {
            return Ok(Vec::new());
        }
        let mut z = poly_roots(&self.b)?;
        let at_origin = self.order() + 1 - self.b.len();
        z.extend(std::iter::repeat_n(Complex::new(0.0, 0.0), at_origin));
        Ok(z)
    }

    /// Static gain `B(1)/F(1)`. Errors when `F(1) = 0` (a pole at z = 1).
    pub fn dc_gain(&self) -> Result<f64, LtiError> {
        let fsum: f64 = self.f.iter().sum();
        let fscale: f64 = self.f.iter().map(|v| v.abs()).sum();
        if fsum.abs() <= 4.0 * f64::EPSILON * fscale {
            return Err(LtiError::InfiniteDcGain);
        }
        Ok(self.b.iter().sum::<f64>() / fsum)
    }

    /// True when every pole lies strictly inside the unit circle.
    pub fn is_stable(&self) -> Result<bool, LtiError> {
        Ok(self.poles()?.iter().all(|p| p.norm() < 1.0))
    }

    /// Discrete state-space realisation in **controllable canonical (controller) form**, the
    /// layout of SciPy's `tf2ss`: with `B`, `F` padded with zeros to length `N + 1`,
    /// `A` has first row `[−f1, …, −fN]` and ones on the subdiagonal, `B = e1`,
    /// `C = [b1 − b0 f1, …, bN − b0 fN]`, `D = b0`.
    pub fn to_state_space(&self) -> StateSpace {
        let n = self.order();
        let coeff = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        let b0 = self.b[0];
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut bm = DMatrix::<f64>::zeros(n, 1);
        let mut c = DMatrix::<f64>::zeros(1, n);
        for j in 0..n {
            a[(0, j)] = -coeff(&self.f, j + 1);
            c[(0, j)] = coeff(&self.b, j + 1) - b0 * coeff(&self.f, j + 1);
        }
        for i in 1..n {
            a[(i, i - 1)] = 1.0;
        }
        if n > 0 {
            bm[(0, 0)] = 1.0;
        }
        StateSpace::from_parts_unchecked(
            a,
            bm,
            c,
            DMatrix::from_element(1, 1, b0),
            Some(self.sample_period),
        )
    }

    /// Transfer function of a discrete SISO state-space model (order `N` = number of states, so
    /// `b` and `f` both have `N + 1` coefficients). `F` is the characteristic polynomial of `A`
    /// (from its eigenvalues); `B` follows from the Markov parameters `h0 = D`,
    /// `hk = C Aᵏ⁻¹ B`: `b_i = Σ_{j≤i} f_j h_{i−j}`. No pole–zero cancellation is done.
    pub fn from_state_space(ss: &StateSpace) -> Result<Self, LtiError> {
        let h = ss.sample_period().ok_or(LtiError::WrongDomain {
            expected: "a discrete-time model",
        })?;
        if ss.n_inputs() != 1 || ss.n_outputs() != 1 {
            return Err(LtiError::NotSiso {
                inputs: ss.n_inputs(),
                outputs: ss.n_outputs(),
            });
        }
        let n = ss.n_states();
        let f = poly_from_roots(&eigenvalues(ss.a())?);
        let mut markov = Vec::with_capacity(n + 1);
        markov.push(ss.d()[(0, 0)]);
        let mut v: DVector<f64> = ss.b().column(0).into_owned();
        for _ in 0..n {
            markov.push((ss.c() * &v)[(0, 0)]);
            v = ss.a() * v;
        }
        let b = (0..=n)
            .map(|i| (0..=i).map(|j| f[j] * markov[i - j]).sum())
            .collect();
        TransferFunction::new(b, f, h)
    }

    /// Filters `u` through `B(q)/F(q)` from zero initial conditions into `y`
    /// (`y_k = Σ b_i u_{k−i} − Σ f_i y_{k−i}`). No allocation.
    /// Errors: `u.len() ≠ y.len()`, non-finite input samples.
    pub fn filter(&self, u: &[f64], y: &mut [f64]) -> Result<(), LtiError> {
        if u.len() != y.len() {
            return Err(LtiError::LengthMismatch {
                expected: u.len(),
                found: y.len(),
            });
        }
        if u.iter().any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite {
                what: "input signal",
            });
        }
        for k in 0..u.len() {
            let mut acc = 0.0;
            for (i, &bi) in self.b.iter().enumerate().take(k + 1) {
                acc += bi * u[k - i];
            }
            for (i, &fi) in self.f.iter().enumerate().skip(1).take(k) {
                acc -= fi * y[k - i];
            }
            y[k] = acc;
        }
        Ok(())
    }

    /// [`filter`](Self::filter) into a new vector.
    pub fn simulate(&self, u: &[f64]) -> Result<Vec<f64>, LtiError> {
        let mut y = vec![0.0; u.len()];
        self.filter(u, &mut y)?;
        Ok(y)
    }
}

pub(crate) fn check_sample_period(h: f64) -> Result<(), LtiError> {
    if h.is_finite() && h > 0.0 {
        Ok(())
    } else {
        Err(LtiError::InvalidSamplePeriod { value: h })
    }
}
