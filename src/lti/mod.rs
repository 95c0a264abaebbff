//! Linear time-invariant models: state space, `B(q)/F(q)` polynomials, zero-order hold.
//!
//! - [`StateSpace`]: `ẋ = A x + B u` (continuous, `sample_period = None`) or
//!   `x_{k+1} = A x_k + B u_k` (discrete, `sample_period = Some(h)`, h in s), `y = C x + D u`;
//!   any order, SISO or MIMO.
//! - [`TransferFunction`]: discrete SISO `B(q)/F(q)` in Matlab `idpoly` conventions.
//! - Zero-order hold [`StateSpace::c2d_zoh`] (block matrix exponential) and its inverse
//!   [`StateSpace::d2c_zoh`] (block matrix logarithm); [`expm`], [`logm`], [`poly_roots`].
//! - Simulation: [`StateSpace::simulate`] (any size), [`SisoSimulator`] (allocation-free
//!   per-sample stepping in plain `f64`), [`TransferFunction::filter`].
//! - [`matrix`]: fixed-size ↔ dynamic ↔ list-of-rows matrix conversions.
//! - [`Butterworth2`]: the 2nd-order Butterworth low-pass of the SPEC §9 low-pass baseline.

mod butterworth;
mod matfun;
pub mod matrix;
mod poly;
mod tf;

pub use butterworth::Butterworth2;
pub(crate) use matfun::norm1;
pub use matfun::{expm, logm};
pub use poly::{poly_from_roots, poly_roots};
pub use tf::TransferFunction;

use nalgebra::{Complex, DMatrix, DVector, Schur};

/// Errors of the LTI toolbox.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LtiError {
    /// A matrix, polynomial or signal holds NaN or ±∞.
    #[error("{what} contains a non-finite value")]
    NonFinite { what: &'static str },
    /// A matrix that must be square is not.
    #[error("{what} must be square, got {rows}×{cols}")]
    NotSquare {
        what: &'static str,
        rows: usize,
        cols: usize,
    },
    /// A matrix has the wrong shape for the model.
    #[error("{what} must be {}×{}, got {}×{}", expected.0, expected.1, found.0, found.1)]
    DimensionMismatch {
        what: &'static str,
        expected: (usize, usize),
        found: (usize, usize),
    },
    /// Two signals (or a signal and a state) have different lengths.
    #[error("length mismatch: expected {expected}, got {found}")]
    LengthMismatch { expected: usize, found: usize },
    /// The sample period is not a finite positive number of seconds.
    #[error("sample period must be finite and > 0 s, got {value}")]
    InvalidSamplePeriod { value: f64 },
    /// A polynomial has no coefficients.
    #[error("polynomial {what} is empty")]
    EmptyPolynomial { what: &'static str },
    /// All coefficients of a polynomial are zero: it has no defined roots.
    #[error("the zero polynomial has no defined roots")]
    ZeroPolynomial,
    /// `F(q)` has a zero leading coefficient `f0`.
    #[error("denominator F must have a non-zero leading coefficient")]
    ZeroLeadingCoefficient,
    /// The operation needs one input and one output.
    #[error("operation needs a SISO model, got {inputs} inputs and {outputs} outputs")]
    NotSiso { inputs: usize, outputs: usize },
    /// A continuous model was given where a discrete one is needed, or the reverse.
    #[error("operation needs {expected}")]
    WrongDomain { expected: &'static str },
    /// A linear solve met a singular matrix.
    #[error("singular matrix in {what}")]
    Singular { what: &'static str },
    /// The matrix has an eigenvalue on the closed negative real axis: no real principal
    /// logarithm (for `d2c_zoh`: a discrete pole at z ≤ 0 has no continuous ZOH equivalent).
    #[error("no real matrix logarithm: eigenvalue {eigenvalue} on the closed negative real axis")]
    NoRealLogarithm { eigenvalue: Complex<f64> },
    /// An iteration failed to converge.
    #[error("{what} did not converge")]
    NoConvergence { what: &'static str },
    /// A design parameter is out of its domain.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// The static gain is infinite (a pole at s = 0 or z = 1).
    #[error("infinite DC gain: pole at s = 0 (continuous) or z = 1 (discrete)")]
    InfiniteDcGain,
}

/// Eigenvalues of a real square matrix (balanced, then real Schur form).
pub(crate) fn eigenvalues(m: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, LtiError> {
    if m.nrows() == 0 {
        return Ok(Vec::new());
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(LtiError::NoConvergence {
            what: "eigenvalues of a matrix with a non-finite entry",
        });
    }
    // Scaled by a power of two (exact) to a largest entry near 1 first: nalgebra's balancing
    // loops for ever once its row and column norms overflow (entries near 1e300, e.g. a
    // hand-edited calibration), and the eigenvalues scale back exactly.
    let largest = m.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
    if largest == 0.0 {
        return Ok(vec![Complex::new(0.0, 0.0); m.nrows()]);
    }
    let scale = 2f64.powi(-(largest.log2().round().clamp(-1000.0, 1000.0) as i32));
    let mut balanced = m * scale;
    nalgebra::linalg::balancing::balance_parlett_reinsch(&mut balanced);
    if balanced.iter().any(|v| !v.is_finite()) {
        balanced = m * scale;
    }
    let schur = Schur::try_new(balanced, f64::EPSILON, 100 * m.nrows().max(10)).ok_or(
        LtiError::NoConvergence {
            what: "eigenvalue (Schur) iteration",
        },
    )?;
    Ok(schur
        .complex_eigenvalues()
        .iter()
        .map(|z| z / scale)
        .collect())
}

/// Linear time-invariant state-space model, `y = C x + D u` with
/// `ẋ = A x + B u` (continuous, `sample_period() == None`) or
/// `x_{k+1} = A x_k + B u_k` (discrete, `sample_period() == Some(h)`, h in seconds).
///
/// Shapes: `A` n×n, `B` n×m, `C` p×n, `D` p×m (n ≥ 0 states, m ≥ 1 inputs, p ≥ 1 outputs).
/// Units are those of the signals; the model itself is unit-agnostic.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    sample_period: Option<f64>,
}

impl StateSpace {
    /// Validated constructor: shapes consistent, all entries finite, at least one input and
    /// one output, sample period (if any) finite and positive.
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        sample_period: Option<f64>,
    ) -> Result<Self, LtiError> {
        if !a.is_square() {
            return Err(LtiError::NotSquare {
                what: "A",
                rows: a.nrows(),
                cols: a.ncols(),
            });
        }
        let n = a.nrows();
        let (m, p) = (d.ncols(), d.nrows());
        if m == 0 || p == 0 {
            return Err(LtiError::DimensionMismatch {
                what: "D",
                expected: (p.max(1), m.max(1)),
                found: (p, m),
            });
        }
        for (what, mat, expected) in [("B", &b, (n, m)), ("C", &c, (p, n))] {
            if mat.shape() != expected {
                return Err(LtiError::DimensionMismatch {
                    what,
                    expected,
                    found: mat.shape(),
                });
            }
        }
        for (what, mat) in [("A", &a), ("B", &b), ("C", &c), ("D", &d)] {
            if mat.iter().any(|v| !v.is_finite()) {
                return Err(LtiError::NonFinite { what });
            }
        }
        if let Some(h) = sample_period {
            tf::check_sample_period(h)?;
        }
        Ok(Self::from_parts_unchecked(a, b, c, d, sample_period))
    }

    /// Continuous-time model `ẋ = A x + B u`, `y = C x + D u`.
    pub fn continuous(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
    ) -> Result<Self, LtiError> {
        Self::new(a, b, c, d, None)
    }

    /// Discrete-time model `x_{k+1} = A x_k + B u_k`, `y_k = C x_k + D u_k`, period `h` (s).
    pub fn discrete(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        h: f64,
    ) -> Result<Self, LtiError> {
        Self::new(a, b, c, d, Some(h))
    }

    pub(crate) fn from_parts_unchecked(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        sample_period: Option<f64>,
    ) -> Self {
        StateSpace {
            a,
            b,
            c,
            d,
            sample_period,
        }
    }

    /// State matrix `A` (n×n).
    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }
    /// Input matrix `B` (n×m).
    pub fn b(&self) -> &DMatrix<f64> {
        &self.b
    }
    /// Output matrix `C` (p×n).
    pub fn c(&self) -> &DMatrix<f64> {
        &self.c
    }
    /// Feedthrough `D` (p×m).
    pub fn d(&self) -> &DMatrix<f64> {
        &self.d
    }
    /// Sample period in seconds; `None` for a continuous model.
    pub fn sample_period(&self) -> Option<f64> {
        self.sample_period
    }
    /// True for a discrete-time model.
    pub fn is_discrete(&self) -> bool {
        self.sample_period.is_some()
    }
    /// Number of states n.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }
    /// Number of inputs m.
    pub fn n_inputs(&self) -> usize {
        self.d.ncols()
    }
    /// Number of outputs p.
    pub fn n_outputs(&self) -> usize {
        self.d.nrows()
    }

    /// Poles: eigenvalues of `A` (rad/s for continuous, z-plane for discrete), unordered.
    pub fn poles(&self) -> Result<Vec<Complex<f64>>, LtiError> {
        eigenvalues(&self.a)
    }

    /// Asymptotic stability: every pole has Re < 0 (continuous) or |z| < 1 (discrete).
    pub fn is_stable(&self) -> Result<bool, LtiError> {
        let poles = self.poles()?;
        Ok(match self.sample_period {
            None => poles.iter().all(|p| p.re < 0.0),
            Some(_) => poles.iter().all(|p| p.norm() < 1.0),
        })
    }

    /// Static gain (p×m): `D − C A⁻¹ B` (continuous) or `D + C (I − A)⁻¹ B` (discrete).
    /// Errors with [`LtiError::InfiniteDcGain`] for a pole at s = 0 / z = 1.
    pub fn dc_gain(&self) -> Result<DMatrix<f64>, LtiError> {
        let n = self.n_states();
        let m = match self.sample_period {
            None => -self.a.clone(),
            Some(_) => DMatrix::identity(n, n) - &self.a,
        };
        let x = m.lu().solve(&self.b).ok_or(LtiError::InfiniteDcGain)?;
        let g = &self.d + &self.c * x;
        if g.iter().all(|v| v.is_finite()) {
            Ok(g)
        } else {
            Err(LtiError::InfiniteDcGain)
        }
    }

    /// Zero-order-hold discretisation with period `h` (s): `[[Ad, Bd], [0, I]] =
    /// exp([[A, B], [0, 0]]·h)`; `C`, `D` unchanged. Errors on a discrete model.
    pub fn c2d_zoh(&self, h: f64) -> Result<StateSpace, LtiError> {
        if self.is_discrete() {
            return Err(LtiError::WrongDomain {
                expected: "a continuous-time model",
            });
        }
        tf::check_sample_period(h)?;
        let (n, m) = (self.n_states(), self.n_inputs());
        let mut block = DMatrix::<f64>::zeros(n + m, n + m);
        block.view_mut((0, 0), (n, n)).copy_from(&(&self.a * h));
        block.view_mut((0, n), (n, m)).copy_from(&(&self.b * h));
        let e = expm(&block)?;
        Ok(StateSpace::from_parts_unchecked(
            e.view((0, 0), (n, n)).into_owned(),
            e.view((0, n), (n, m)).into_owned(),
            self.c.clone(),
            self.d.clone(),
            Some(h),
        ))
    }

    /// Inverse of [`c2d_zoh`](Self::c2d_zoh): `[[A, B], [0, 0]]·h = log([[Ad, Bd], [0, I]])`
    /// (principal real logarithm). Errors on a continuous model and with
    /// [`LtiError::NoRealLogarithm`] for a discrete pole on the closed negative real axis
    /// (z ≤ 0: such a model is not the ZOH image of any real continuous model).
    pub fn d2c_zoh(&self) -> Result<StateSpace, LtiError> {
        let h = self.sample_period.ok_or(LtiError::WrongDomain {
            expected: "a discrete-time model",
        })?;
        let (n, m) = (self.n_states(), self.n_inputs());
        let mut block = DMatrix::<f64>::identity(n + m, n + m);
        block.view_mut((0, 0), (n, n)).copy_from(&self.a);
        block.view_mut((0, n), (n, m)).copy_from(&self.b);
        let l = logm(&block)?;
        Ok(StateSpace::from_parts_unchecked(
            l.view((0, 0), (n, n)) / h,
            l.view((0, n), (n, m)) / h,
            self.c.clone(),
            self.d.clone(),
            None,
        ))
    }

    /// Simulates a discrete model from state `x0` (zero if `None`). `u` holds one **column per
    /// sample** (m × N); the result holds one column per sample (p × N): `y_k = C x_k + D u_k`.
    /// SISO models take the plain-`f64` path of [`SisoSimulator`]; no per-sample allocation.
    pub fn simulate(
        &self,
        u: &DMatrix<f64>,
        x0: Option<&DVector<f64>>,
    ) -> Result<DMatrix<f64>, LtiError> {
        if !self.is_discrete() {
            return Err(LtiError::WrongDomain {
                expected: "a discrete-time model (discretise with c2d_zoh first)",
            });
        }
        let n = self.n_states();
        if u.nrows() != self.n_inputs() {
            return Err(LtiError::DimensionMismatch {
                what: "input signal",
                expected: (self.n_inputs(), u.ncols()),
                found: u.shape(),
            });
        }
        if u.iter().any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite {
                what: "input signal",
            });
        }
        let mut x = match x0 {
            Some(x0) if x0.len() != n => {
                return Err(LtiError::LengthMismatch {
                    expected: n,
                    found: x0.len(),
                });
            }
            Some(x0) if x0.iter().any(|v| !v.is_finite()) => {
                return Err(LtiError::NonFinite {
                    what: "initial state",
                });
            }
            Some(x0) => x0.clone(),
            None => DVector::zeros(n),
        };
        let samples = u.ncols();
        let mut y = DMatrix::<f64>::zeros(self.n_outputs(), samples);
        if self.n_inputs() == 1 && self.n_outputs() == 1 {
            let mut sim = SisoSimulator::new(self)?;
            sim.set_state(x.as_slice())?;
            let (us, ys) = (u.as_slice(), y.as_mut_slice());
            for (uk, yk) in us.iter().zip(ys.iter_mut()) {
                *yk = sim.step(*uk);
            }
            return Ok(y);
        }
        let mut x_next = DVector::<f64>::zeros(n);
        for k in 0..samples {
            let uk = u.column(k);
            let mut yk = y.column_mut(k);
            yk.gemv(1.0, &self.c, &x, 0.0);
            yk.gemv(1.0, &self.d, &uk, 1.0);
            x_next.gemv(1.0, &self.a, &x, 0.0);
            x_next.gemv(1.0, &self.b, &uk, 1.0);
            std::mem::swap(&mut x, &mut x_next);
        }
        Ok(y)
    }
}

/// Allocation-free stepping of a discrete SISO state-space model in plain `f64` arithmetic
/// (for real-time loops): `y_k = c·x_k + d u_k`, `x_{k+1} = A x_k + b u_k`.
#[derive(Debug, Clone)]
pub struct SisoSimulator {
    n: usize,
    /// `A` row-major.
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    x: Vec<f64>,
    x_next: Vec<f64>,
}

impl SisoSimulator {
    /// Prepares a simulator at zero state. Errors for a continuous or non-SISO model.
    pub fn new(ss: &StateSpace) -> Result<Self, LtiError> {
        if !ss.is_discrete() {
            return Err(LtiError::WrongDomain {
                expected: "a discrete-time model",
            });
        }
        if ss.n_inputs() != 1 || ss.n_outputs() != 1 {
            return Err(LtiError::NotSiso {
                inputs: ss.n_inputs(),
                outputs: ss.n_outputs(),
            });
        }
        let n = ss.n_states();
        let a = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| ss.a()[(i, j)])
            .collect();
        Ok(SisoSimulator {
            n,
            a,
            b: ss.b().iter().copied().collect(),
            c: ss.c().iter().copied().collect(),
            d: ss.d()[(0, 0)],
            x: vec![0.0; n],
            x_next: vec![0.0; n],
        })
    }

    /// One sample: returns `y_k` for input `u_k` and advances the state.
    #[inline]
    pub fn step(&mut self, u: f64) -> f64 {
        let n = self.n;
        let mut y = self.d * u;
        for (ci, xi) in self.c.iter().zip(&self.x) {
            y += ci * xi;
        }
        for i in 0..n {
            let row = &self.a[i * n..(i + 1) * n];
            let mut acc = self.b[i] * u;
            for (aij, xj) in row.iter().zip(&self.x) {
                acc += aij * xj;
            }
            self.x_next[i] = acc;
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        y
    }

    /// Runs `u` through the model into `y` from the current state. Errors on length mismatch.
    pub fn run(&mut self, u: &[f64], y: &mut [f64]) -> Result<(), LtiError> {
        if u.len() != y.len() {
            return Err(LtiError::LengthMismatch {
                expected: u.len(),
                found: y.len(),
            });
        }
        for (uk, yk) in u.iter().zip(y.iter_mut()) {
            *yk = self.step(*uk);
        }
        Ok(())
    }

    /// Current state.
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// Sets the state. Errors on wrong length or non-finite values.
    pub fn set_state(&mut self, x: &[f64]) -> Result<(), LtiError> {
        if x.len() != self.n {
            return Err(LtiError::LengthMismatch {
                expected: self.n,
                found: x.len(),
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(LtiError::NonFinite { what: "state" });
        }
        self.x.copy_from_slice(x);
        Ok(())
    }

    /// Resets the state to zero.
    pub fn reset(&mut self) {
        self.x.iter_mut().for_each(|v| *v = 0.0);
    }
}
