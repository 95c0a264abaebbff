//! Impedance control with the observer in the loop (paper (30)–(31), SPEC §6).
//!
//! Per world axis, the command sent to the position-controlled robot is (31)
//! `r = −L x̂ + l_r (p_d + x_c)`:
//! - `x̂` the identified model's state (3, from the observer: the model (30) in the observer's
//!   coordinates);
//! - `L` the discrete LQR gain on that model, cost `Σ (w_y y² + w_r r²)`: it speeds up the
//!   servo's tracking of the compliant target;
//! - `l_r = 1 / (C (I − Φ + Γ L)⁻¹ Γ)` the position gain that makes the closed loop's static
//!   gain 1;
//! - `x_c` the compliant displacement, the output of the target impedance driven by the
//!   estimated contact force: `M_d ẍ_c + D_d ẋ_c + K_d x_c = −F̂` (discretised by ZOH). The
//!   term `l_r x_c` is the paper's `c_i F̂_i`, filtered by the impedance.
//!
//! With the loop closed, the impedance relation `M_d ë + D_d ė + K_d e + F = 0` (`e = y − p_d`)
//! holds to within the servo-tracking error, which the LQR makes small.

use nalgebra::{DMatrix, Matrix2, Matrix3, RowVector3, Vector2, Vector3};

use crate::lti::matrix::{to_dynamic, to_static};
use serde::{Deserialize, Serialize};

use crate::lti::{LtiError, StateSpace};
use crate::observer::AxisObserverDesign;
use crate::riccati::{self, RiccatiError};

/// Errors building a controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A setting is out of its domain.
    #[error("impedance setting {name} = {value} must be finite and > 0")]
    BadSetting { name: &'static str, value: f64 },
    /// Discretising the target impedance failed.
    #[error("target impedance: {0}")]
    Lti(#[from] LtiError),
    /// The LQR has no solution.
    #[error("LQR: {0}")]
    Riccati(#[from] RiccatiError),
    /// The closed loop has no finite static gain.
    #[error("closed loop has zero or infinite static gain")]
    StaticGain,
}

/// Target impedance and LQR weights (same for the three axes).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImpedanceSettings {
    /// Target stiffness `K_d`, N/m.
    pub stiffness_n_per_m: f64,
    /// Target damping `D_d`, N·s/m.
    pub damping_ns_per_m: f64,
    /// Target inertia `M_d`, kg.
    pub mass_kg: f64,
    /// LQR weight on the model output (position), 1/m².
    pub output_weight: f64,
    /// LQR weight on the command, 1/m².
    pub command_weight: f64,
}

impl Default for ImpedanceSettings {
    fn default() -> Self {
        Self {
            stiffness_n_per_m: 1000.0,
            damping_ns_per_m: 600.0,
            mass_kg: 10.0,
            output_weight: 1.0,
            command_weight: 1.0,
        }
    }
}

/// The impedance controller of one axis.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisImpedance {
    lqr_gain: RowVector3<f64>,
    position_gain: f64,
    admittance_a: Matrix2<f64>,
    admittance_b: Vector2<f64>,
    compliant: Vector2<f64>,
}

impl AxisImpedance {
    /// The controller for the model of an observer design.
    pub fn new(
        design: &AxisObserverDesign,
        settings: &ImpedanceSettings,
    ) -> Result<Self, ControlError> {
        for (name, value) in [
            ("stiffness_n_per_m", settings.stiffness_n_per_m),
            ("damping_ns_per_m", settings.damping_ns_per_m),
            ("mass_kg", settings.mass_kg),
            ("output_weight", settings.output_weight),
            ("command_weight", settings.command_weight),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::BadSetting { name, value });
            }
        }
        let (phi, gamma, c) = design.robot_model();
        let q = c.transpose() * c * settings.output_weight;
        let lqr = riccati::lqr_discrete(
            &to_dynamic(&phi),
            &to_dynamic(&gamma),
            &to_dynamic(&q),
            &DMatrix::from_element(1, 1, settings.command_weight),
        )?;
        let lqr_gain: RowVector3<f64> = to_static(&lqr.gain);
        let closed = Matrix3::identity() - phi + gamma * lqr_gain;
        let dc = closed
            .lu()
            .solve(&gamma)
            .map(|x| (c * x)[0])
            .ok_or(ControlError::StaticGain)?;
        if !(dc.is_finite() && dc.abs() > 1e-12) {
            return Err(ControlError::StaticGain);
        }
        // Target impedance: [x_c, ẋ_c]' = [[0, 1], [−K/M, −D/M]] [x_c, ẋ_c] + [0, −1/M] F̂.
        let (k, d, m) = (
            settings.stiffness_n_per_m,
            settings.damping_ns_per_m,
            settings.mass_kg,
        );
        let imp = StateSpace::continuous(
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -d / m]),
            DMatrix::from_row_slice(2, 1, &[0.0, -1.0 / m]),
            DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            DMatrix::zeros(1, 1),
        )?
        .c2d_zoh(design.sample_period)?;
        Ok(Self {
            lqr_gain,
            position_gain: 1.0 / dc,
            admittance_a: to_static(imp.a()),
            admittance_b: to_static(imp.b()),
            compliant: Vector2::zeros(),
        })
    }

    /// The LQR state-feedback gain `L`.
    pub fn lqr_gain(&self) -> RowVector3<f64> {
        self.lqr_gain
    }

    /// The position gain `l_r`.
    pub fn position_gain(&self) -> f64 {
        self.position_gain
    }

    /// The compliant displacement `x_c` now, m.
    pub fn compliant_displacement(&self) -> f64 {
        self.compliant[0]
    }

    /// The command for this sample from the model state `x̂` (the observer's robot states), the
    /// desired position `p_d` (m) and the contact-force estimate `F̂` (N); then advances the
    /// target impedance by one sample. Allocation-free.
    #[inline]
    pub fn command(&mut self, model_state: &Vector3<f64>, desired: f64, force: f64) -> f64 {
        let target = desired + self.compliant[0];
        let r = -(self.lqr_gain * model_state)[0] + self.position_gain * target;
        self.compliant = self.admittance_a * self.compliant + self.admittance_b * force;
        r
    }

    /// Forget the compliant displacement.
    pub fn reset(&mut self) {
        self.compliant = Vector2::zeros();
    }
}

/// Impedance control on the three world axes (paper (31)), driven by the observer's estimate.
///
/// Per sample: the observer's update gives the contact force, the controller the position
/// reference to send, and the observer propagates with that reference.
///
/// ```
/// use forcefuse::observer::AxisObserver;
/// use forcefuse::{Calibration, EstimatorInput, ImpedanceController, ImpedanceSettings};
/// use nalgebra::{UnitQuaternion, Vector3};
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// # let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/data/calibration.toml"));
/// let mut observer = Calibration::load(path)?.observer()?;
/// let designs = observer.axes().each_ref().map(AxisObserver::design);
/// let mut controller = ImpedanceController::new(designs, &ImpedanceSettings::default())?;
///
/// let desired = Vector3::new(0.8, 0.0, 0.6); // world, m
/// # let orientation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
/// # let (force, accelerometers) = (Vector3::new(5.0, -3.0, -119.5), vec![Vector3::repeat(2.5); 2]);
/// let mut reference = desired;
/// // One sample of the loop, with this sample's readings:
/// let input = EstimatorInput {
///     t: 0.0,
///     position_ref: &reference,
///     position: &desired,
///     orientation: &orientation,
///     force: &force,
///     accelerometers: &accelerometers,
/// };
/// let (_, contact_world) = observer.update(&input)?;
/// let states = observer.axes().each_ref().map(AxisObserver::robot_state);
/// reference = controller.command(states, &desired, &contact_world);
/// observer.propagate(&reference); // and send `reference` to the robot
/// assert!(reference.iter().all(|r| r.is_finite()));
/// # Ok(())
/// # }
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct ImpedanceController {
    axes: [AxisImpedance; 3],
}

impl ImpedanceController {
    /// Controllers for the three axis designs of an observer.
    pub fn new(
        designs: [&AxisObserverDesign; 3],
        settings: &ImpedanceSettings,
    ) -> Result<Self, ControlError> {
        Ok(Self {
            axes: [
                AxisImpedance::new(designs[0], settings)?,
                AxisImpedance::new(designs[1], settings)?,
                AxisImpedance::new(designs[2], settings)?,
            ],
        })
    }

    /// The per-axis controllers.
    pub fn axes(&self) -> &[AxisImpedance; 3] {
        &self.axes
    }

    /// The position reference to send (world, m) from the model states, the desired position
    /// (world, m) and the contact-force estimate (world, N).
    #[inline]
    pub fn command(
        &mut self,
        model_states: [Vector3<f64>; 3],
        desired: &Vector3<f64>,
        force_world: &Vector3<f64>,
    ) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.axes[i].command(&model_states[i], desired[i], force_world[i]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_settings_are_errors() {
        let s = ImpedanceSettings {
            stiffness_n_per_m: -1.0,
            ..Default::default()
        };
        // A design is needed only past validation; any will do for the error path.
        let design = crate::observer::design::paper_cell::example_design();
        assert!(matches!(
            AxisImpedance::new(&design, &s),
            Err(ControlError::BadSetting {
                name: "stiffness_n_per_m",
                ..
            })
        ));
    }

    #[test]
    fn closed_loop_static_gain_is_one_and_compliance_is_one_over_stiffness() {
        let design = crate::observer::design::paper_cell::example_design();
        let settings = ImpedanceSettings::default();
        let mut ctl = AxisImpedance::new(&design, &settings).unwrap();
        // Run the controller on the nominal model (no observer): x⁺ = Φ x + Γ r.
        let (phi, gamma, c) = design.robot_model();
        let mut x = Vector3::zeros();
        let force = 20.0;
        for _ in 0..5000 {
            let r = ctl.command(&x, 0.1, force);
            x = phi * x + gamma * r;
        }
        let y = (c * x)[0];
        let expected = 0.1 - force / settings.stiffness_n_per_m;
        assert!((y - expected).abs() < 1e-9, "y = {y}, expected {expected}");
    }
}
