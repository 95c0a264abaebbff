//! The baselines of SPEC §9, computed from the same log and the same calibration as the
//! observer, behind the same [`ContactForceEstimator`] interface:
//! - **raw** `u − b`;
//! - **naive** `u − b − m·f̂₁` (accelerometer 1 only, no filter);
//! - **naive-fused** `u − b − m·f̂` (all accelerometers, fusion (28));
//! - **low-pass** naive-fused through a 2nd-order Butterworth at 20 Hz.
//!
//! All in the tool frame, N. Gravity needs no separate term: the specific force carries it.

use nalgebra::Vector3;

use super::runtime::{ContactForceEstimator, EstimatorError, EstimatorInput, SensorModel};
use crate::lti::{Butterworth2, LtiError};

/// Cutoff of the low-pass baseline, Hz.
pub const LOW_PASS_CUTOFF_HZ: f64 = 20.0;

/// The baseline variants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BaselineKind {
    /// `u − b`.
    Raw,
    /// `u − b − m f̂₁`.
    Naive,
    /// `u − b − m f̂` (fused).
    NaiveFused,
    /// naive-fused through a 20 Hz Butterworth.
    LowPass,
}

impl BaselineKind {
    /// Every baseline, in report order.
    pub const ALL: [BaselineKind; 4] = [
        BaselineKind::Raw,
        BaselineKind::Naive,
        BaselineKind::NaiveFused,
        BaselineKind::LowPass,
    ];

    /// Short name, used as a column suffix (`fx_naive_fused`, …).
    pub fn name(self) -> &'static str {
        match self {
            BaselineKind::Raw => "raw",
            BaselineKind::Naive => "naive",
            BaselineKind::NaiveFused => "naive_fused",
            BaselineKind::LowPass => "lowpass",
        }
    }
}

/// One baseline estimator.
#[derive(Clone, Debug)]
pub struct Baseline {
    kind: BaselineKind,
    sensors: SensorModel,
    filters: Option<[Butterworth2; 3]>,
    started: bool,
}

impl Baseline {
    /// A baseline of `kind` on the calibrated sensors, at sample period `h` (s).
    pub fn new(kind: BaselineKind, sensors: SensorModel, h: f64) -> Result<Self, LtiError> {
        let filters = if kind == BaselineKind::LowPass {
            let f = Butterworth2::new(LOW_PASS_CUTOFF_HZ, h)?;
            Some([f.clone(), f.clone(), f])
        } else {
            None
        };
        Ok(Self {
            kind,
            sensors,
            filters,
            started: false,
        })
    }

    /// Which baseline this is.
    pub fn kind(&self) -> BaselineKind {
        self.kind
    }
}

impl ContactForceEstimator for Baseline {
    fn name(&self) -> &'static str {
        self.kind.name()
    }

    fn estimate(&mut self, input: &EstimatorInput<'_>) -> Result<Vector3<f64>, EstimatorError> {
        let s = &self.sensors;
        let u = s.force_unbiased(input);
        if !u.iter().all(|x| x.is_finite()) {
            return Err(EstimatorError::NonFinite {
                signal: "force",
                t: input.t,
            });
        }
        let out = match self.kind {
            BaselineKind::Raw => u,
            BaselineKind::Naive => {
                let first = input.accelerometers.first().ok_or(
                    crate::accel::AccelError::CountMismatch {
                        expected: s.fusion.accelerometers().len(),
                        found: 0,
                    },
                )?;
                u - s.fusion.accelerometers()[0].specific_force_tool(first) * s.mass
            }
            BaselineKind::NaiveFused | BaselineKind::LowPass => {
                u - s.specific_force(input)? * s.mass
            }
        };
        if !out.iter().all(|x| x.is_finite()) {
            return Err(EstimatorError::NonFinite {
                signal: "accelerometer",
                t: input.t,
            });
        }
        if let Some(filters) = &mut self.filters {
            let mut y = Vector3::zeros();
            for i in 0..3 {
                if !self.started {
                    filters[i].reset_to(out[i]);
                }
                y[i] = filters[i].step(out[i]);
            }
            self.started = true;
            return Ok(y);
        }
        Ok(out)
    }

    fn reset(&mut self) {
        self.started = false;
        if let Some(filters) = &mut self.filters {
            for f in filters {
                f.reset();
            }
        }
    }
}
