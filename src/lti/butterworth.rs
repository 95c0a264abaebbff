//! Second-order Butterworth low-pass filter (the SPEC §9 "low-pass" baseline).

use serde::{Deserialize, Serialize};

use super::LtiError;

/// Discrete 2nd-order Butterworth low-pass, designed by the bilinear transform with the cutoff
/// prewarped, so that the discrete filter is exactly −3 dB at `cutoff_hz` and has unit DC gain.
///
/// With `K = tan(π·f_c·h)` and `D = 1 + √2·K + K²`:
/// `b = K²/D·[1, 2, 1]`, `a = [1, 2(K² − 1)/D, (1 − √2·K + K²)/D]`, i.e.
/// `y_k = b0 x_k + b1 x_{k−1} + b2 x_{k−2} − a1 y_{k−1} − a2 y_{k−2}`,
/// run in transposed direct form II. [`Butterworth2::step`] does not allocate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Butterworth2 {
    cutoff_hz: f64,
    sample_period_s: f64,
    b: [f64; 3],
    a: [f64; 2],
    s1: f64,
    s2: f64,
}

impl Butterworth2 {
    /// Designs the filter for a cutoff `cutoff_hz` (Hz) at sample period `h` (s). The cutoff must
    /// lie strictly between 0 and the Nyquist frequency `1/(2h)`. The state starts at rest (zero).
    pub fn new(cutoff_hz: f64, h: f64) -> Result<Self, LtiError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(LtiError::InvalidParameter {
                name: "sample period h",
                value: h,
                reason: "must be finite and > 0 s",
            });
        }
        let nyquist = 0.5 / h;
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < nyquist) {
            return Err(LtiError::InvalidParameter {
                name: "cutoff_hz",
                value: cutoff_hz,
                reason: "must lie strictly between 0 and the Nyquist frequency 1/(2h)",
            });
        }
        let k = (std::f64::consts::PI * cutoff_hz * h).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let d = 1.0 + sqrt2 * k + k * k;
        let b0 = k * k / d;
        Ok(Self {
            cutoff_hz,
            sample_period_s: h,
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) / d, (1.0 - sqrt2 * k + k * k) / d],
            s1: 0.0,
            s2: 0.0,
        })
    }

    /// Cutoff frequency (Hz).
    pub fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }

    /// Sample period (s).
    pub fn sample_period_s(&self) -> f64 {
        self.sample_period_s
    }

    /// Numerator coefficients `[b0, b1, b2]` of `B(z⁻¹)`.
    pub fn numerator(&self) -> [f64; 3] {
        self.b
    }

    /// Denominator coefficients `[1, a1, a2]` of `A(z⁻¹)`.
    pub fn denominator(&self) -> [f64; 3] {
        [1.0, self.a[0], self.a[1]]
    }

    /// Filters one sample: input `x`, returns the output (same unit). No allocation. A non-finite
    /// input poisons the state; call [`Butterworth2::reset`] or [`Butterworth2::reset_to`] after.
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.s1;
        self.s1 = self.b[1] * x - self.a[0] * y + self.s2;
        self.s2 = self.b[2] * x - self.a[1] * y;
        y
    }

    /// Returns the state to rest (zero input, zero output).
    pub fn reset(&mut self) {
        self.s1 = 0.0;
        self.s2 = 0.0;
    }

    /// Sets the state to the steady state of a constant input `x`: the next outputs stay `x`
    /// while the input stays `x` (avoids the start-up transient on a signal with an offset).
    pub fn reset_to(&mut self, x: f64) {
        self.s2 = (self.b[2] - self.a[1]) * x;
        self.s1 = (self.b[1] - self.a[0]) * x + self.s2;
    }

    /// Magnitude of the frequency response `|H(e^{j2πfh})|` at `f_hz` (Hz).
    pub fn magnitude_at(&self, f_hz: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f_hz * self.sample_period_s;
        // Evaluate Σ c_k e^{−jkw} for numerator and denominator.
        let eval = |c: [f64; 3]| {
            let re = c[0] + c[1] * w.cos() + c[2] * (2.0 * w).cos();
            let im = -(c[1] * w.sin() + c[2] * (2.0 * w).sin());
            re.hypot(im)
        };
        eval(self.numerator()) / eval(self.denominator())
    }
}
