//! Impedance control with the observer in the loop (paper (30)–(31), SPEC §6).
//!
//! Per world axis, the command sent to the position-controlled robot is (31)
//! `r = −L x̂ + l_r (p_d + x_c)`, run in deviations from the rest at the start (see
//! [`AxisImpedance::command`]):
//! - `x̂` the state of the controller's reference model: the identified model (30) in the
//!   observer's coordinates, started as the robot is at the first command (at rest on the
//!   reference it holds) and then driven by the command and the estimated contact force through
//!   the model's contact coupling, `x̂⁺ = Φ x̂ + Γ r + g F̂`. It is the observer's model state
//!   wherever the model and the estimate hold, but it is not corrected by the measured position
//!   or accelerations: whatever the real robot does beyond the model (a lightly damped
//!   structural mode, a coupling, a latency) is not fed back through `L`, a gain designed on a
//!   model that lacks it. With the observer's state in its place, a 15.7 Hz mode (ζ 0.03) rang
//!   up to 60 m/s² under impedance control in free motion (`docs/observer.md` §9);
//! - `L` the discrete LQR gain on that model, cost `Σ (w_y y² + w_r r²)`: it speeds up the
//!   servo's tracking of the compliant target;
//! - `l_r = 1 / (C (I − Φ + Γ L)⁻¹ Γ)` the position gain that makes the closed loop's static
//!   gain 1;
//! - `x_c` the compliant displacement, the output of the target impedance driven by the
//!   estimated contact force: `M_d ẍ_c + D_d ẋ_c + K_d x_c = −F̂` (discretised by ZOH). The
//!   term `l_r x_c` is the paper's `c_i F̂_i`, filtered by the impedance.
//!
//! With the loop closed, the impedance relation `M_d ë + D_d ė + K_d e + F = 0` (`e = y − p_d`)
//! holds to within the servo-tracking error. The LQR makes the model's tracking error small;
//! what the real servo does beyond the model stays its own (the price of not feeding it back).

use nalgebra::{DMatrix, Matrix2, Matrix3, RowVector3, Vector2, Vector3};

use crate::lti::matrix::{to_dynamic, to_static};
use serde::{Deserialize, Serialize};

use crate::lti::{LtiError, StateSpace, eigenvalues};
use crate::observer::AxisObserverDesign;
use crate::observer::design::FORCE_STATE;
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
    /// No target damping up to the search's limit keeps the contact loop damped on every
    /// environment up to the stiffest one.
    #[error(
        "no target damping up to {max_damping_ns_per_m:.0} N·s/m keeps the contact loop damped \
         (ζ ≥ {min_damping_ratio}) on environments up to {max_environment_stiffness_n_per_m:.0} N/m \
         (best ζ {best_damping_ratio:.3}); lower max_environment_stiffness_n_per_m or \
         min_contact_damping_ratio, or raise the target stiffness"
    )]
    ContactUnstable {
        max_environment_stiffness_n_per_m: f64,
        min_damping_ratio: f64,
        max_damping_ns_per_m: f64,
        best_damping_ratio: f64,
    },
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
    /// The stiffest environment (workpiece in series with the tool) the contact loop must stay
    /// stable and damped on, N/m; 0 (the default) turns the check off. See
    /// [`AxisImpedance::new`]. Not every servo can be made damped up to any stiffness: the
    /// PyBullet arm's cannot up to 100 kN/m, which is then an error
    /// ([`ControlError::ContactUnstable`]).
    pub max_environment_stiffness_n_per_m: f64,
    /// The smallest damping ratio any pole of the contact loop may have on environments up to
    /// `max_environment_stiffness_n_per_m`.
    pub min_contact_damping_ratio: f64,
}

impl Default for ImpedanceSettings {
    fn default() -> Self {
        Self {
            stiffness_n_per_m: 1000.0,
            damping_ns_per_m: 600.0,
            mass_kg: 10.0,
            output_weight: 1.0,
            command_weight: 1.0,
            max_environment_stiffness_n_per_m: 0.0,
            min_contact_damping_ratio: 0.2,
        }
    }
}

impl ImpedanceSettings {
    /// The paper's controller as published (the default): no contact-loop check. On the
    /// default servo it stays damped (ζ ≥ 0.2) up to ≈ 13 kN/m and stable up to ≈ 30 kN/m: the
    /// paper's cardboard, not a steel workpiece.
    pub fn paper() -> Self {
        Self::default()
    }

    /// The default target impedance with its contact loop checked, and its damping raised where
    /// needed, on environments up to `max_environment_stiffness_n_per_m` (N/m).
    pub fn for_environments_up_to(max_environment_stiffness_n_per_m: f64) -> Self {
        Self {
            max_environment_stiffness_n_per_m,
            ..Self::default()
        }
    }
}

/// Environment stiffnesses at which the contact loop is checked: this many, geometrically
/// spaced over three decades below the stiffest.
const ENVIRONMENT_GRID: usize = 48;
/// The damping search goes up to this multiple of the requested target damping.
const MAX_DAMPING_FACTOR: f64 = 64.0;

/// The contact loop of one axis, linearised in contact with an environment of stiffness
/// `k_env` (N/m): the robot (the identified model with its contact coupling, the observer
/// design's force column), the controller's reference model (the same model driven by the
/// command and the estimated force), the LQR feedback on the reference model's state, the target
/// impedance, and the force estimate one sample late (a margin for the sensor's and the
/// estimator's lag). Returns the smallest damping ratio of its poles (≤ 0: unstable); poles at
/// the origin count as fully damped.
fn contact_loop_damping_ratio(
    design: &AxisObserverDesign,
    lqr_gain: &RowVector3<f64>,
    position_gain: f64,
    admittance: (&Matrix2<f64>, &Vector2<f64>),
    k_env: f64,
) -> Result<f64, ControlError> {
    let (phi, gamma, c) = design.robot_model();
    let coupling = force_coupling(design);
    let (adm_a, adm_b) = admittance;
    // State: robot x (3), reference model x_m (3), compliant [x_c, ẋ_c] (2), the force of the
    // last sample (1). Command r = −L x_m + l_r x_c (p_d = 0).
    const ROBOT: usize = 0;
    const MODEL: usize = 3;
    const COMPLIANT: usize = 6;
    const FORCE: usize = 8;
    let mut m = DMatrix::<f64>::zeros(9, 9);
    let command_on_model = -(gamma * lqr_gain);
    let command_on_compliant = gamma * position_gain;
    m.view_mut((ROBOT, ROBOT), (3, 3))
        .copy_from(&(phi + coupling * c * k_env));
    m.view_mut((ROBOT, MODEL), (3, 3))
        .copy_from(&command_on_model);
    m.view_mut((ROBOT, COMPLIANT), (3, 1))
        .copy_from(&command_on_compliant);
    m.view_mut((MODEL, MODEL), (3, 3))
        .copy_from(&(phi + command_on_model));
    m.view_mut((MODEL, COMPLIANT), (3, 1))
        .copy_from(&command_on_compliant);
    m.view_mut((MODEL, FORCE), (3, 1)).copy_from(&coupling);
    m.view_mut((COMPLIANT, COMPLIANT), (2, 2)).copy_from(adm_a);
    m.view_mut((COMPLIANT, FORCE), (2, 1)).copy_from(adm_b);
    m.view_mut((FORCE, ROBOT), (1, 3)).copy_from(&(c * k_env));
    let h = design.sample_period;
    let mut worst = f64::INFINITY;
    for z in eigenvalues(&m)? {
        if z.norm() < 1e-12 {
            continue;
        }
        let s = z.ln() / h;
        worst = worst.min(-s.re / s.norm());
    }
    Ok(worst)
}

/// The identified model's input from the contact force (the observer design's force column).
fn force_coupling(design: &AxisObserverDesign) -> Vector3<f64> {
    Vector3::from_fn(|i, _| design.a[(i, FORCE_STATE)])
}

/// The smallest damping ratio of the contact loop over the environment grid up to `k_max`.
fn worst_contact_damping_ratio(
    design: &AxisObserverDesign,
    settings: &ImpedanceSettings,
    lqr_gain: &RowVector3<f64>,
    position_gain: f64,
    damping: f64,
) -> Result<f64, ControlError> {
    let k_max = settings.max_environment_stiffness_n_per_m;
    let (adm_a, adm_b) = target_impedance(
        settings.stiffness_n_per_m,
        damping,
        settings.mass_kg,
        design.sample_period,
    )?;
    let mut worst = f64::INFINITY;
    for i in 0..ENVIRONMENT_GRID {
        let k_env = k_max * 1e-3f64.powf(i as f64 / (ENVIRONMENT_GRID - 1) as f64);
        let zeta =
            contact_loop_damping_ratio(design, lqr_gain, position_gain, (&adm_a, &adm_b), k_env)?;
        worst = worst.min(zeta);
    }
    Ok(worst)
}

/// The target damping to run: the requested `D_d` when the contact loop is damped enough on
/// every environment up to `max_environment_stiffness_n_per_m`, else the smallest larger one
/// that is (bisection, to 0.1 %). Against a stiff environment the loop's crossover lies where
/// the servo lags; only damping lowers the admittance there (more target mass does not).
fn contact_damping(
    design: &AxisObserverDesign,
    settings: &ImpedanceSettings,
    lqr_gain: &RowVector3<f64>,
    position_gain: f64,
) -> Result<f64, ControlError> {
    let requested = settings.damping_ns_per_m;
    if settings.max_environment_stiffness_n_per_m == 0.0 {
        return Ok(requested);
    }
    let target = settings.min_contact_damping_ratio;
    let ok = |d: f64| -> Result<(f64, bool), ControlError> {
        let zeta = worst_contact_damping_ratio(design, settings, lqr_gain, position_gain, d)?;
        Ok((zeta, zeta >= target))
    };
    let (mut best, pass) = ok(requested)?;
    if pass {
        return Ok(requested);
    }
    // Bracket: double until the loop is damped enough.
    let (mut lo, mut hi) = (requested, requested);
    loop {
        hi *= 2.0;
        if hi > MAX_DAMPING_FACTOR * requested {
            return Err(ControlError::ContactUnstable {
                max_environment_stiffness_n_per_m: settings.max_environment_stiffness_n_per_m,
                min_damping_ratio: target,
                max_damping_ns_per_m: MAX_DAMPING_FACTOR * requested,
                best_damping_ratio: best,
            });
        }
        let (zeta, pass) = ok(hi)?;
        best = best.max(zeta);
        if pass {
            break;
        }
        lo = hi;
    }
    while hi - lo > 1e-3 * hi {
        let mid = 0.5 * (lo + hi);
        if ok(mid)?.1 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(hi)
}

/// See [`AxisImpedance::damped_up_to_n_per_m`].
fn damped_stiffness_limit(
    design: &AxisObserverDesign,
    settings: &ImpedanceSettings,
    lqr_gain: &RowVector3<f64>,
    position_gain: f64,
    admittance: (&Matrix2<f64>, &Vector2<f64>),
) -> Result<f64, ControlError> {
    const LOWEST: f64 = 100.0;
    const HIGHEST: f64 = 1e7;
    const STEPS: usize = 100;
    let target = settings.min_contact_damping_ratio;
    let damped = |k_env: f64| -> Result<bool, ControlError> {
        Ok(
            contact_loop_damping_ratio(design, lqr_gain, position_gain, admittance, k_env)?
                >= target,
        )
    };
    if !damped(LOWEST)? {
        return Ok(0.0);
    }
    let ratio = (HIGHEST / LOWEST).powf(1.0 / STEPS as f64);
    let mut lo = LOWEST;
    for _ in 0..STEPS {
        let hi = lo * ratio;
        if !damped(hi)? {
            let (mut a, mut b) = (lo, hi);
            while b / a > 1.01 {
                let mid = (a * b).sqrt();
                if damped(mid)? {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            // The damping search verified the grid up to the configured bound.
            return Ok(a.max(settings.max_environment_stiffness_n_per_m));
        }
        lo = hi;
    }
    Ok(f64::INFINITY)
}

/// The discrete target impedance (ZOH): `[x_c, ẋ_c]` driven by `F̂`.
fn target_impedance(
    k: f64,
    d: f64,
    m: f64,
    h: f64,
) -> Result<(Matrix2<f64>, Vector2<f64>), ControlError> {
    // [x_c, ẋ_c]' = [[0, 1], [−K/M, −D/M]] [x_c, ẋ_c] + [0, −1/M] F̂.
    let imp = StateSpace::continuous(
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -d / m]),
        DMatrix::from_row_slice(2, 1, &[0.0, -1.0 / m]),
        DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        DMatrix::zeros(1, 1),
    )?
    .c2d_zoh(h)?;
    Ok((to_static(imp.a()), to_static(imp.b())))
}

/// The impedance controller of one axis.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisImpedance {
    lqr_gain: RowVector3<f64>,
    position_gain: f64,
    damping: f64,
    damped_up_to: f64,
    admittance_a: Matrix2<f64>,
    admittance_b: Vector2<f64>,
    compliant: Vector2<f64>,
    /// The identified model `(Φ, Γ)` and its contact-force input `g`.
    model: (Matrix3<f64>, Vector3<f64>, Vector3<f64>),
    /// The model's deflection at rest per newton of contact force, `(I − Φ)⁻¹ g` (zero where
    /// `I − Φ` is singular).
    rest_per_force: Vector3<f64>,
    /// The reference model's state as a deviation from its rest on the start's reference, and
    /// that reference (m); `None` until the first command starts them.
    reference_state: Option<(Vector3<f64>, f64)>,
}

impl AxisImpedance {
    /// The controller for the model of an observer design.
    ///
    /// Against a stiff environment `k_e` the loop force → compliant displacement → servo →
    /// position → force has the gain `k_e / |M s² + D s + K|`, and it crosses over where the
    /// position servo lags: the paper's settings on a 150 kN/m servo with a 36 ms lag go
    /// unstable above ≈ 30 kN/m and bounce on the surface. So the contact loop (the identified
    /// model with its contact coupling, the LQR, the target impedance, the estimate one sample
    /// late, the LQR acting on the reference model driven by that estimate) is checked on
    /// environments from `max_environment_stiffness_n_per_m / 1000` up to it;
    /// where a pole's damping ratio is below `min_contact_damping_ratio`, the target damping is
    /// raised to the smallest value that meets it ([`damping_ns_per_m`](Self::damping_ns_per_m)).
    /// The target stiffness, and so the static force, is kept; the price is a slower compliant
    /// response (time constant `D / (K + k_e)`).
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
        let k_max = settings.max_environment_stiffness_n_per_m;
        if !(k_max.is_finite() && k_max >= 0.0) {
            return Err(ControlError::BadSetting {
                name: "max_environment_stiffness_n_per_m",
                value: k_max,
            });
        }
        let zeta = settings.min_contact_damping_ratio;
        if !(zeta.is_finite() && zeta > 0.0 && zeta < 1.0) {
            return Err(ControlError::BadSetting {
                name: "min_contact_damping_ratio",
                value: zeta,
            });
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
        let (k, m) = (settings.stiffness_n_per_m, settings.mass_kg);
        let h = design.sample_period;
        let position_gain = 1.0 / dc;
        let coupling = force_coupling(design);
        let rest_per_force = (Matrix3::identity() - phi)
            .lu()
            .solve(&coupling)
            .filter(|x| x.iter().all(|v| v.is_finite()))
            .unwrap_or_else(Vector3::zeros);
        let damping = contact_damping(design, settings, &lqr_gain, position_gain)?;
        let (admittance_a, admittance_b) = target_impedance(k, damping, m, h)?;
        let damped_up_to = damped_stiffness_limit(
            design,
            settings,
            &lqr_gain,
            position_gain,
            (&admittance_a, &admittance_b),
        )?;
        Ok(Self {
            lqr_gain,
            position_gain,
            damping,
            damped_up_to,
            admittance_a,
            admittance_b,
            compliant: Vector2::zeros(),
            model: (phi, gamma, coupling),
            rest_per_force,
            reference_state: None,
        })
    }

    /// The stiffest environment (N/m, to 1 %) on which every pole of this axis's contact loop
    /// keeps a damping ratio ≥ `min_contact_damping_ratio`, with the damping it runs (searched
    /// from 100 N/m to 10 MN/m; `f64::INFINITY` when even 10 MN/m is, 0 when 100 N/m is not).
    pub fn damped_up_to_n_per_m(&self) -> f64 {
        self.damped_up_to
    }

    /// The target damping `D_d` the controller runs, N·s/m: the requested one, or more where
    /// the contact loop needed it (see [`AxisImpedance::new`]).
    pub fn damping_ns_per_m(&self) -> f64 {
        self.damping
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

    /// The command for this sample from the desired position `p_d` (m) and the contact-force
    /// estimate `F̂` (N); then advances the reference model and the target impedance by one
    /// sample. Allocation-free.
    ///
    /// The first command after construction or [`reset`](Self::reset) starts the reference
    /// model as the robot is then: at rest on the reference it holds, `p_0 = p_d`, deflected by
    /// `F̂`. The model runs in deviations from that rest, `r = p_0 − L δ + l_r (p_d + x_c − p_0)`,
    /// `δ⁺ = Φ δ + Γ (r − p_0) + g F̂`: the identified model's static gain (1 within its fit)
    /// scales the motion, never the absolute position, so holding still at the start sends
    /// `p_0` itself and not a step to `p_0 / C (I − Φ)⁻¹ Γ` (0.33 mm on the PyBullet arm at
    /// z = 0.6 m).
    #[inline]
    pub fn command(&mut self, desired: f64, force: f64) -> f64 {
        let target = desired + self.compliant[0];
        let (x, origin) = *self
            .reference_state
            .get_or_insert_with(|| (self.rest_per_force * force, desired));
        let r = origin - (self.lqr_gain * x)[0] + self.position_gain * (target - origin);
        let (phi, gamma, coupling) = &self.model;
        self.reference_state = Some((phi * x + gamma * (r - origin) + coupling * force, origin));
        self.compliant = self.admittance_a * self.compliant + self.admittance_b * force;
        r
    }

    /// Forget the compliant displacement and the reference model's state (the next command
    /// starts it again at rest).
    pub fn reset(&mut self) {
        self.compliant = Vector2::zeros();
        self.reference_state = None;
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
/// reference = controller.command(&desired, &contact_world);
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

    /// The position reference to send (world, m) from the desired position (world, m) and the
    /// contact-force estimate (world, N); see [`AxisImpedance::command`].
    #[inline]
    pub fn command(&mut self, desired: &Vector3<f64>, force_world: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.axes[i].command(desired[i], force_world[i]))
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
        // The paper's controller and the one whose damping the contact-loop check raised: the
        // static compliance is 1/K (plus the servo's) either way (the damping only slows the
        // way there).
        for settings in [
            ImpedanceSettings::paper(),
            ImpedanceSettings::for_environments_up_to(1e5),
        ] {
            let mut ctl = AxisImpedance::new(&design, &settings).unwrap();
            // Run the controller on the nominal model (no observer), started at rest on its
            // reference 0.1 m (a servo's static gain is 1 about where it rests), the contact
            // force acting on it through the model's coupling: y = 0.1 + C δ,
            // δ⁺ = Φ δ + Γ (r − 0.1) + g F.
            let (phi, gamma, c) = design.robot_model();
            let coupling = force_coupling(&design);
            let mut x = Vector3::zeros();
            let force = 20.0;
            let time_constant = ctl.damping_ns_per_m() / settings.stiffness_n_per_m;
            let steps = (40.0 * time_constant / design.sample_period).ceil() as usize;
            for _ in 0..steps.max(5000) {
                let r = ctl.command(0.1, force);
                x = phi * x + gamma * (r - 0.1) + coupling * force;
            }
            let y = 0.1 + (c * x)[0];
            // The servo's own static deflection under the force, which the LQR stiffens but
            // does not remove: `C (I − Φ + Γ L)⁻¹ g F`.
            let closed = Matrix3::identity() - phi + gamma * ctl.lqr_gain();
            let servo = (c * closed.lu().solve(&coupling).unwrap())[0] * force;
            let expected = 0.1 - force / settings.stiffness_n_per_m + servo;
            assert!(
                (y - expected).abs() < 1e-9,
                "D {}: y = {y}, expected {expected}",
                ctl.damping_ns_per_m()
            );
        }
    }

    #[test]
    fn the_loop_starts_at_rest_on_the_first_desired_position() {
        // The robot starts at rest on the reference it holds; the controller's reference model
        // starts there too, so holding still in free space sends that reference from the first
        // sample on, whatever the identified model's static gain, never a step to another.
        // An identified model's static gain is 1 only within its fit: here 1.001.
        let mut design = crate::observer::design::paper_cell::example_design();
        for i in 0..crate::observer::design::MODEL_ORDER {
            design.b[i] *= 1.001;
        }
        let (phi, gamma, c) = design.robot_model();
        let open_loop_gain = (c * (Matrix3::identity() - phi).lu().solve(&gamma).unwrap())[0];
        assert!((open_loop_gain - 1.001).abs() < 1e-4, "{open_loop_gain}");
        let rest = 0.6;
        let mut ctl = AxisImpedance::new(&design, &ImpedanceSettings::paper()).unwrap();
        for k in 0..2000 {
            let r = ctl.command(0.6, 0.0);
            assert!((r - rest).abs() < 1e-12, "sample {k}: {r} against {rest}");
        }
        // After a press, a reset starts it at rest again.
        for _ in 0..500 {
            ctl.command(0.6, 25.0);
        }
        ctl.reset();
        assert!((ctl.command(0.6, 0.0) - rest).abs() < 1e-12);
    }
}
