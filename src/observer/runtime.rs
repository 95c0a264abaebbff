//! The real-time observer: per-axis steady-state Kalman filters with a contact-transient mode,
//! and the 3D estimator that feeds them from the sensors. `step` does no allocation and no I/O.

use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};

use nalgebra::RowVector3;

use super::alignment::ChainAlignment;
use super::channels::{
    AccelerometerChannels, ChannelReferences, ChannelSettings, ForceChannels,
    SpecificForcePrediction, rotate_variance,
};
use super::design::{
    ACCELERATION_MEASUREMENT, ACCELEROMETER_ACC_STATE, AxisObserverDesign, FORCE_MEASUREMENT,
    FORCE_STATE, GainMatrix, MODEL_ORDER, MODEL_STATES, OFFSET_STATE, ROBOT_STATES, STATES,
    StateMatrix, StateVector,
};
use super::monitor::{
    Consistency, EstimatorOutput, MonitorSettings, Status, trust_from_ratio, window_weight,
};
use crate::accel::{AccelError, AccelerometerFusion};
use crate::frames::gravity_world;

/// Errors of a running estimator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    /// A sample holds NaN or ±∞.
    #[error("non-finite {signal} in the sample at t = {t} s")]
    NonFinite { signal: &'static str, t: f64 },
    /// The accelerometer readings do not match the calibration.
    #[error(transparent)]
    Accelerometers(#[from] AccelError),
}

/// One sample as an estimator sees it (the same fields as a log row).
#[derive(Clone, Copy, Debug)]
pub struct EstimatorInput<'a> {
    /// Time, s (only for error messages).
    pub t: f64,
    /// Position reference applied from this instant, world, m.
    pub position_ref: &'a Vector3<f64>,
    /// Measured position, world, m.
    pub position: &'a Vector3<f64>,
    /// Measured orientation `R_WT`.
    pub orientation: &'a UnitQuaternion<f64>,
    /// Raw force-sensor reading, tool frame, N.
    pub force: &'a Vector3<f64>,
    /// Accelerometer outputs, V, in log order.
    pub accelerometers: &'a [Vector3<f64>],
}

impl EstimatorInput<'_> {
    fn check(&self) -> Result<(), EstimatorError> {
        let t = self.t;
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if !finite(self.position_ref) {
            return Err(EstimatorError::NonFinite {
                signal: "position reference",
                t,
            });
        }
        if !finite(self.position) {
            return Err(EstimatorError::NonFinite {
                signal: "position",
                t,
            });
        }
        if !self.orientation.coords.iter().all(|x| x.is_finite()) {
            return Err(EstimatorError::NonFinite {
                signal: "orientation",
                t,
            });
        }
        if !finite(self.force) {
            return Err(EstimatorError::NonFinite { signal: "force", t });
        }
        if !self.accelerometers.iter().all(finite) {
            return Err(EstimatorError::NonFinite {
                signal: "accelerometer",
                t,
            });
        }
        Ok(())
    }
}

/// A contact-force estimator: the observer and every baseline share this interface.
pub trait ContactForceEstimator {
    /// Short name (used for column suffixes and reports).
    fn name(&self) -> &'static str;
    /// Contact force estimate `F̂` (tool frame, N) for this sample.
    fn estimate(&mut self, input: &EstimatorInput<'_>) -> Result<Vector3<f64>, EstimatorError>;
    /// Forget all state (the next sample starts afresh).
    fn reset(&mut self);
    /// Contact force estimate (tool frame, N) for a row whose measured signals were interpolated
    /// between samples by a resampler, not sampled. By default the row is taken as any other;
    /// the observer coasts through it while its model predicts the force
    /// ([`ForceObserver::interpolated_output`]).
    fn estimate_interpolated(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<Vector3<f64>, EstimatorError> {
        self.estimate(input)
    }
}

/// Sensor signals common to every estimator: bias removed, calibrated, fused.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorModel {
    /// Tool mass `m`, kg.
    pub mass: f64,
    /// Force-sensor bias `b`, tool frame, N.
    pub force_bias: Vector3<f64>,
    /// Calibrated accelerometers and their fusion weights.
    pub fusion: AccelerometerFusion,
}

impl SensorModel {
    /// `u − b`, tool frame, N.
    #[inline]
    pub fn force_unbiased(&self, input: &EstimatorInput<'_>) -> Vector3<f64> {
        input.force - self.force_bias
    }

    /// Fused specific force `f̂` (tool frame, m/s²).
    #[inline]
    pub fn specific_force(
        &self,
        input: &EstimatorInput<'_>,
    ) -> Result<Vector3<f64>, EstimatorError> {
        Ok(self.fusion.fuse(input.accelerometers)?)
    }

    /// The per-axis observers' measurements in the world frame: the kinematic acceleration
    /// `â_W = R f̂ + g_W` (m/s²) and the gravity-compensated force `u'_W = R (u − b) + m g_W`
    /// (N), so that `u'_W = m a_W + F_W`.
    #[inline]
    pub fn world_signals(
        &self,
        input: &EstimatorInput<'_>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), EstimatorError> {
        self.world_signals_with(input, input.orientation.to_rotation_matrix().matrix())
    }

    /// [`world_signals`](Self::world_signals) with `R_WT` already as a matrix.
    #[inline]
    fn world_signals_with(
        &self,
        input: &EstimatorInput<'_>,
        rot: &Matrix3<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), EstimatorError> {
        let g = gravity_world();
        let acc_w = rot * self.specific_force(input)? + g;
        let force_w = rot * self.force_unbiased(input) + g * self.mass;
        Ok((acc_w, force_w))
    }
}

/// One axis of the observer (world axis), running the steady gains and, for a while after a
/// force innovation above threshold, a transient mode: the transient's process noise and the
/// Kalman gain of the covariance it propagates, until that covariance has settled back on the
/// steady one (`docs/observer.md` §3). It monitors its own innovations against what its design
/// predicts and reduces its trust in the model where they disagree (§8).
#[derive(Clone, Debug)]
pub struct AxisObserver {
    design: AxisObserverDesign,
    monitor: MonitorSettings,
    /// A-priori state `s_{k|k-1}`.
    predicted: StateVector,
    /// A-posteriori state `s_{k|k}` of the last step.
    filtered: StateVector,
    /// A-priori covariance of the state error of the filter as it runs (gain switches
    /// included), under the design's model.
    covariance: StateMatrix,
    /// The steady gains' a-priori covariance (the Riccati solution): the start.
    steady_covariance: StateMatrix,
    /// Whether `covariance` sits at the steady gains' fixed point (it starts at the Riccati
    /// solution): its propagation is skipped until a transient or a gated sample.
    covariance_settled: bool,
    /// The weight of the robot model's own estimate through a transient (`docs/observer.md` §3):
    /// the fraction of the naive-fused estimate's error variance the transient design removes.
    transient_model_weight: f64,
    /// What the monitor predicts on the settled steady path: the innovation covariance
    /// `C P Cᵀ + R` and the variance `L S Lᵀ` of the innovations' part of `d`.
    steady_prediction: (Matrix3<f64>, f64),
    /// The innovation signature `g = C e_F` of a contact-force step and, on the settled steady
    /// path, `S⁻¹ g` and `gᵀ S⁻¹ g` (the force-step test, [`force_step_statistic`]).
    force_signature: Vector3<f64>,
    steady_force_step: Option<(Vector3<f64>, f64)>,
    transient_left: u32,
    /// Whether the last update ran a transient (its hold's last sample, or an impact's one
    /// sample, included).
    ran_transient: bool,
    /// Samples since the last impact on a model that holds in contact (saturating).
    since_exact_impact: u32,
    /// Whether the running transient is a change of an established contact force: it keeps the
    /// calibrated model disturbance and raises the force's random walk (`force_change_q`). Under
    /// a model that holds in contact ([`AxisObserverDesign::model_holds_in_contact`]) the output
    /// stays the observer's own; otherwise the output is the transient's blend and the position
    /// offset follows too (the static deflection of the change is not known).
    force_change: bool,
    /// The process noise of such a transient: the steady one with the transient's force random
    /// walk, and where the model does not hold in contact the position offset's random walk of
    /// that force over the servo stiffness (`q_FF / K²`).
    force_change_q: StateMatrix,
    /// Model rest state per newton of contact force where the force acts on the mechanics
    /// ([`AxisObserverDesign::model_holds_in_contact`]) or on a tool mount; otherwise the force is an equivalent
    /// reference offset `−F/K` and the rest state per input serves.
    rest_state_per_force: Option<SVector<f64, MODEL_STATES>>,
    /// The row of the innovations the transient trigger tests
    /// ([`AxisObserverDesign::force_innovation_row`]).
    force_row: RowVector3<f64>,
    /// The sensor noise covariance the filter runs with: the design's `r`, with the
    /// accelerometer variance scaled by `accelerometer_noise_scale` while an accelerometer
    /// channel is excluded (fewer accelerometers fused, more noise).
    r: Matrix3<f64>,
    accelerometer_noise_scale: f64,
    /// Whether the force reading is not used (its channel is clipped, dead or stuck): the
    /// contact force is then estimated from the motion alone.
    force_excluded: bool,
    /// While the force is excluded: the force estimate it was excluded at (N), and the trust
    /// in the motion's estimate, from how well the position innovations matched their
    /// predicted variance before the exclusion.
    held_force: f64,
    motion_trust: f64,
    started: bool,
    /// Whether the model has been seated on the reference (at the first propagation).
    seated: bool,
    /// Window weight per sample, `1 − exp(−h / window)`.
    alpha: f64,
    /// Window weight per sample of the model lag's check against the chains,
    /// `1 − exp(−h / LAG_CHECK_WINDOW_S)`.
    lag_check_alpha: f64,
    /// Windowed `d = F̂_obs − F̂_nf` against its predicted mean square.
    difference: Consistency,
    /// Windowed position innovation against its predicted variance.
    position: Consistency,
    /// Trust of the last step.
    trust: f64,
    /// The observer's own estimate (before the trust blend) of the last step, N.
    model_estimate: f64,
    /// Consecutive samples whose force reading was gated, and whether the last one was.
    gated_run: u32,
    /// The sensors' own lags the estimate restores while a contact changes
    /// ([`Self::set_sensor_lags`]).
    lag_restoration: SensorLagRestoration,
    /// The restoration's power `c²` (N²) averaged over about [`RATE_SAMPLES`] samples (0 where
    /// no rate is taken), for its gate beyond an impact's ramp on a model that holds in contact.
    restoration_power: f64,
    /// The estimates before the sensors' lags are restored (N) and the kinematic accelerations
    /// (m/s²) of the last measured samples, for their rates.
    readings: ReadingHistory,
    accelerations: ReadingHistory,
    /// The sensor chains' alignment out of contact ([`Self::set_chain_alignment`]).
    alignment: ChainAlignment,
    /// The model's force against naive-fused with the model's lag difference,
    /// `F̂_obs − (F̂_nf + ℓ)` (N), windowed in steady motion outside transients: its mean and
    /// mean square ([`Self::model_force_bias`]).
    force_disagreement: (f64, f64),
    /// Window weight per sample of `force_disagreement`,
    /// `1 − exp(−h / FORCE_BIAS_WINDOW_S)`.
    force_bias_alpha: f64,
    /// Variance of the fused accelerometers' calibrated error at low frequency along this axis,
    /// (m/s²)², and the ripple gains' error per unit velocity, 1/s
    /// ([`Self::set_bias_reference`]; an infinite variance: not known, no correction).
    acceleration_reference_variance: f64,
    ripple_reference_std: f64,
    /// The last measured position (m) and the sample periods since it (for the velocity the
    /// ripple gains' error scales with).
    last_position: f64,
    position_periods: f64,
}

/// What [`AxisObserver::set_sensor_lags`] restores: the force sensor's lag `τ_u` (s; 0: off),
/// the inertial lag difference's gain `m (τ_u − τ_a)` (kg·s), and the variances their terms
/// take from the sensors' white noise through one first difference (N²).
#[derive(Clone, Copy, Debug, Default)]
struct SensorLagRestoration {
    force_sensor: f64,
    inertial: f64,
    force_noise: f64,
    inertial_noise: f64,
}

/// Readings a rate is taken over: their three first differences must agree (see
/// [`ReadingHistory::consistent_rate`]).
const RATE_SAMPLES: usize = 4;

/// The last [`RATE_SAMPLES`] readings of one signal with their ages in sample periods (newest
/// first), fixed-size: no allocation per sample.
#[derive(Clone, Debug, Default)]
struct ReadingHistory {
    values: [f64; RATE_SAMPLES],
    ages: [f64; RATE_SAMPLES],
    len: usize,
    /// Periods coasted since the newest reading (dropped samples).
    coasted: u32,
}

impl ReadingHistory {
    fn push(&mut self, value: f64) {
        let gap = 1.0 + f64::from(self.coasted);
        for i in (1..RATE_SAMPLES).rev() {
            self.values[i] = self.values[i - 1];
            self.ages[i] = self.ages[i - 1] + gap;
        }
        self.values[0] = value;
        self.ages[0] = 0.0;
        self.len = (self.len + 1).min(RATE_SAMPLES);
        self.coasted = 0;
    }

    /// The signal's rate where it ramps, per sample period: the smallest of its last three first
    /// differences where all three have the same sign, else 0 (the "minmod" slope limiter).
    /// A ramp passes (its differences agree); a step shows in one difference only and noise in
    /// differences of random sign, and neither is taken for a rate. `None` until the history
    /// is full.
    fn consistent_rate(&self) -> Option<f64> {
        if self.len < RATE_SAMPLES {
            return None;
        }
        let difference =
            |i: usize| (self.values[i] - self.values[i + 1]) / (self.ages[i + 1] - self.ages[i]);
        let mut rate = difference(0);
        for i in 1..RATE_SAMPLES - 1 {
            let d = difference(i);
            if rate * d <= 0.0 {
                return Some(0.0);
            }
            if d.abs() < rate.abs() {
                rate = d;
            }
        }
        Some(rate)
    }
}

impl AxisObserver {
    /// An observer at rest with the default monitor; it initialises itself from its first sample.
    pub fn new(design: AxisObserverDesign) -> Self {
        Self::with_monitor(design, MonitorSettings::default())
    }

    /// An observer at rest with the given monitor settings.
    pub fn with_monitor(design: AxisObserverDesign, monitor: MonitorSettings) -> Self {
        let steady_covariance = steady_covariance(&design);
        let steady_innovation = design.c * steady_covariance * design.c.transpose() + design.r;
        let steady_l = difference_row(
            &design,
            &design.steady.gain,
            design.steady.newton_correction,
        );
        let steady_prediction = (
            steady_innovation,
            (steady_l * steady_innovation * steady_l.transpose())[0],
        );
        let force_signature: Vector3<f64> = design.c.column(FORCE_STATE).into_owned();
        let steady_force_step = force_step_weights(&steady_innovation, &force_signature);
        let transient_model_weight = transient_model_weight(&design);
        let force_change_q = force_change_process_noise(&design);
        // Where the force acts on the mechanics, or pushes a tool body on its mount, the rest
        // under a force is its own; otherwise that of the equivalent reference `r − F/K`.
        let rest_state_per_force = (design.model_holds_in_contact || design.tool_mount)
            .then(|| rest_state_per_force(&design))
            .flatten();
        Self {
            force_row: design.force_innovation_row(),
            rest_state_per_force,
            force_change: false,
            force_change_q,
            transient_model_weight,
            steady_prediction,
            force_signature,
            steady_force_step,
            alpha: window_weight(design.sample_period, monitor.window_s),
            lag_check_alpha: window_weight(design.sample_period, LAG_CHECK_WINDOW_S),
            monitor,
            predicted: StateVector::zeros(),
            filtered: StateVector::zeros(),
            covariance: steady_covariance,
            steady_covariance,
            covariance_settled: true,
            transient_left: 0,
            ran_transient: false,
            since_exact_impact: u32::MAX,
            r: design.r,
            accelerometer_noise_scale: 1.0,
            force_excluded: false,
            held_force: 0.0,
            motion_trust: 1.0,
            started: false,
            seated: false,
            difference: Consistency::default(),
            position: Consistency::default(),
            trust: 1.0,
            model_estimate: 0.0,
            gated_run: 0,
            lag_restoration: SensorLagRestoration::default(),
            restoration_power: 0.0,
            readings: ReadingHistory::default(),
            accelerations: ReadingHistory::default(),
            alignment: ChainAlignment::default(),
            force_disagreement: (0.0, 0.0),
            force_bias_alpha: window_weight(design.sample_period, FORCE_BIAS_WINDOW_S),
            acceleration_reference_variance: f64::INFINITY,
            ripple_reference_std: 0.0,
            last_position: f64::NAN,
            position_periods: 1.0,
            design,
        }
    }

    /// What naive-fused with the model's lag difference may be off by at low frequency, from
    /// the calibration's standard errors ([`Calibration::observer`] sets it): the fused
    /// accelerometers' error along this axis, one standard deviation (m/s²; offsets,
    /// sensitivities and mountings together), and the ripple gains' error per unit velocity
    /// (1/s; the lag difference's cruise part `m (γ_a − γ_u) ẏ`). Where the model's force
    /// disagrees with it in steady motion beyond that and the window's noise, the model's
    /// force is corrected by the disagreement ([`Self::model_force_bias`]). Either error
    /// negative or not finite: not known, no correction (the default).
    ///
    /// [`Calibration::observer`]: crate::calibration::Calibration::observer
    pub fn set_bias_reference(&mut self, accelerometer_std: f64, ripple_std: f64) {
        let known = |e: f64| e.is_finite() && e >= 0.0;
        if known(accelerometer_std) && known(ripple_std) {
            self.acceleration_reference_variance = accelerometer_std * accelerometer_std;
            self.ripple_reference_std = ripple_std;
        } else {
            self.acceleration_reference_variance = f64::INFINITY;
            self.ripple_reference_std = 0.0;
        }
    }

    /// The bias of the model's force in steady motion, N: the windowed mean `μ` of its
    /// disagreement `δ = F̂_obs − (F̂_nf + ℓ)` with naive-fused corrected by the model's own lag
    /// difference `ℓ`, counted by `max(0, 1 − κ v / μ²)` with `v` the window mean's own
    /// variance plus naive-fused's calibrated error in newtons, `m² (σ_a,ref² + σ_γ² ẏ²)` at the
    /// axis's velocity `ẏ` (m/s; [`Self::set_bias_reference`]; the force sensor's bias and the
    /// mass cancel in `δ`) and
    /// `κ` = [`FORCE_BIAS_SIGMA`]². Both estimates read the same force sensor, so `δ` is
    /// `m` times the accelerometers' residual from the model's sensor states, and where the model
    /// is right it is the accelerometers' calibrated error. A model that mispredicts a cruise
    /// (an integral action it does not have, a ripple it does not sample the same way) sits off
    /// the accelerometers by a few hundredths of a m/s² there, each sample within their noise
    /// but all the same way: on a heavy tool a fraction of a newton. The window runs (`runs`)
    /// in steady motion only (the model's predicted acceleration within [`FORCE_BIAS_SIGMA`]
    /// of the accelerometers' noise: a cruise, a rest, a steady contact) outside transients,
    /// and restarts otherwise: a speed-up's model error changes sign within the window, and an
    /// impact changes what the model gets wrong. And only where the model does not hold in
    /// contact: where it does (decoupled, exact), the measured position holds its force at low
    /// frequency and `F̂_nf + ℓ` is the less certain of the two (`ℓ`'s cruise part also carries
    /// the held reference's ripple, whose error is not in `v`). `learn` false keeps the window
    /// as it is (a gated or excluded force reading). `docs/observer.md` §3, "A model biased in
    /// a cruise".
    fn model_force_bias(
        &mut self,
        disagreement: f64,
        velocity: f64,
        runs: bool,
        learn: bool,
    ) -> f64 {
        if !runs || self.accelerometer_noise_scale != 1.0 {
            self.force_disagreement = (0.0, 0.0);
            return 0.0;
        }
        let alpha = self.force_bias_alpha;
        let (mean, square) = &mut self.force_disagreement;
        if learn && disagreement.is_finite() {
            *mean += alpha * (disagreement - *mean);
            *square += alpha * (disagreement * disagreement - *square);
        }
        let (mean, square) = self.force_disagreement;
        let m = self.design.tool_mass;
        let ripple = self.ripple_reference_std * velocity;
        let v = (square - mean * mean).max(0.0) * alpha / (2.0 - alpha)
            + m * m * (self.acceleration_reference_variance + ripple * ripple);
        wiener_shrink(mean, mean * mean, FORCE_BIAS_SIGMA * FORCE_BIAS_SIGMA * v)
    }

    /// Restores the sensors' own lags while a contact changes: the force sensor's `τ_u` and the
    /// accelerometers' `τ_a` (s, first-order lags, calibrated against the measured position
    /// rather than the robot model). A force sensor low-passes the whole wrench, so it reads a
    /// contact force's ramp `τ_u Ḟ` late, which neither naive-fused nor the observer's lag
    /// difference of the sensors' inertial signals restores. In a transient in contact the
    /// estimate gains `c = τ_u dF̂'/dt + (1 − t) m (τ_u − τ_a) dâ/dt`: the rate of the estimate
    /// before `c` (`F̂'`, naive-fused blended with the model by the trust: with a trusted model
    /// its rate carries less of the accelerometers' noise) and the kinematic acceleration's,
    /// each where its last [`RATE_SAMPLES`] samples ramp (a step, as an impact's damper force,
    /// is over within the sensor's lag at the next sample and is no rate). The second term is
    /// the inertial lag difference for the share `1 − t` of it that the model's own does not
    /// supply (its trust times its agreement). Both are shrunk by their noise,
    /// `max(0, 1 − σ_c² / c²)`; beyond an impact's ramp on a model that holds in contact by
    /// `max(0, 1 − 2 σ_c² / ⟨c²⟩)` with `⟨c²⟩` the power over about the last [`RATE_SAMPLES`]
    /// samples (`docs/observer.md` §3, "The sensors' lags through a changing contact" and
    /// "Beyond an impact's ramp"). Not on a tool-mount axis (the force reaches the sensor
    /// through the mount there); `force_sensor = 0` turns it off.
    pub fn set_sensor_lags(&mut self, force_sensor: f64, accelerometer: f64) {
        let d = &self.design;
        let valid = |l: f64| l.is_finite() && l >= 0.0;
        if d.tool_mount || !(valid(force_sensor) && valid(accelerometer)) || force_sensor == 0.0 {
            self.lag_restoration = SensorLagRestoration::default();
            return;
        }
        let m = d.tool_mass;
        let (r_aa, r_uu) = (
            d.r[(ACCELERATION_MEASUREMENT, ACCELERATION_MEASUREMENT)],
            d.r[(FORCE_MEASUREMENT, FORCE_MEASUREMENT)],
        );
        let h = d.sample_period;
        let inertial = m * (force_sensor - accelerometer);
        self.lag_restoration = SensorLagRestoration {
            force_sensor,
            inertial,
            force_noise: 2.0 * (force_sensor / h).powi(2) * (r_uu + m * m * r_aa),
            inertial_noise: 2.0 * (inertial / h).powi(2) * r_aa,
        };
    }

    /// Aligns the sensor chains out of contact: the accelerometers read the tool's motion
    /// `relative_delay` (s) after the force sensor (negative: before it; calibrated on the
    /// identification steps, where both read the same free motion). Out of contact the
    /// naive-fused part of the estimate (what the trust leaves to it, and what the model's own
    /// lag difference does not supply in a transient) is `u'(t − Δ) − m â` (or `u' − m â(t + Δ)`),
    /// exact in free motion whatever the robot does; in contact the contact force is read
    /// undelayed (`docs/observer.md` §3, "The sensor chains' alignment in free motion"). 0
    /// turns it off; a delay longer than
    /// [`ALIGNMENT_MAX_SAMPLES`](super::alignment::ALIGNMENT_MAX_SAMPLES) sample periods, or not
    /// finite, too.
    pub fn set_chain_alignment(&mut self, relative_delay: f64) {
        self.alignment = ChainAlignment::new(relative_delay, self.design.sample_period);
    }

    /// The relative delay of the chains the estimate aligns out of contact, s (0: none; see
    /// [`Self::set_chain_alignment`]).
    pub fn chain_alignment(&self) -> f64 {
        self.alignment.relative_delay(self.design.sample_period)
    }

    /// The force sensor's lag (s) the estimate restores in a changing contact (0: none; see
    /// [`Self::set_sensor_lags`]).
    pub fn restored_force_sensor_lag(&self) -> f64 {
        self.lag_restoration.force_sensor
    }

    /// The design it runs.
    pub fn design(&self) -> &AxisObserverDesign {
        &self.design
    }

    /// The monitor settings.
    pub fn monitor(&self) -> &MonitorSettings {
        &self.monitor
    }

    /// A-posteriori state of the last step (`x1..x3`, `a_u`, `a_a`, `F`, `d`).
    pub fn state(&self) -> &StateVector {
        &self.filtered
    }

    /// The identified robot model's part of [`state`](Self::state): `x1..x3`, the state a
    /// controller designed on [`AxisObserverDesign::robot_model`] feeds back.
    pub fn robot_state(&self) -> Vector3<f64> {
        self.filtered.fixed_rows::<MODEL_ORDER>(0).into_owned()
    }

    /// The weight of the robot model's own estimate through a transient, `[0, 1]`: the share of
    /// the naive-fused estimate's error variance that the transient design removes
    /// (`docs/observer.md` §3).
    pub fn transient_model_weight(&self) -> f64 {
        self.transient_model_weight
    }

    /// The model's prediction of this axis's accelerometer measurement (the kinematic
    /// acceleration the accelerometers see, m/s²) before the coming update, with its variance
    /// without the sensor noise ((m/s²)²); `None` before the first sample.
    #[inline]
    pub fn predicted_acceleration(&self) -> Option<(f64, f64)> {
        if !self.started {
            return None;
        }
        let d = &self.design;
        let value = (d.c.row(1) * self.predicted)[0];
        let variance = if self.covariance_settled && self.transient_left == 0 {
            self.steady_prediction.0[(1, 1)] - d.r[(1, 1)]
        } else {
            (d.c.row(1) * self.covariance * d.c.row(1).transpose())[0]
        };
        Some((value, variance.max(0.0)))
    }

    /// Runs the filter with the accelerometer noise variance scaled by `scale` (≥ 1; 1: the
    /// design's): fewer accelerometers are fused while a channel is excluded. Off the design's
    /// noise the stored steady gains no longer fit: the filter runs the Kalman gain of the
    /// covariance it propagates under the new noise, until the scale is 1 again and the
    /// covariance has settled back.
    #[inline]
    pub fn set_accelerometer_noise_scale(&mut self, scale: f64) {
        let scale = if scale.is_finite() {
            scale.clamp(1.0, 1e6)
        } else {
            1e6
        };
        if scale != self.accelerometer_noise_scale {
            self.accelerometer_noise_scale = scale;
            self.set_noise();
        }
    }

    /// Stops (`true`) or resumes using the force reading: while it is excluded the filter runs
    /// the Kalman gain of a force noise a million times the design's (the force state is then
    /// estimated from the position and the acceleration through the servo's compliance), the
    /// force innovation starts no transient and the output is the observer's own estimate.
    #[inline]
    pub fn set_force_excluded(&mut self, excluded: bool) {
        if excluded != self.force_excluded {
            self.force_excluded = excluded;
            if excluded {
                self.held_force = self.predicted[FORCE_STATE];
                self.motion_trust =
                    trust_from_ratio(self.position.ratio(), self.monitor.consistency_ratio);
                // Within what was an impact's hold on a model found exact and trusted there, the
                // position's disagreement is the impact's and that of the readings the fault fed
                // before it was found (a clipped channel repeats for a few samples first), not
                // the model's: the motion carries the estimate fully (`docs/observer.md` §3, "An
                // impact on a model that holds in contact").
                if self.within_exact_impact_hold() {
                    self.motion_trust = 1.0;
                }
                // The offset is held while the force is out (see `update`): known, not estimated.
                for j in 0..STATES {
                    self.covariance[(OFFSET_STATE, j)] = 0.0;
                    self.covariance[(j, OFFSET_STATE)] = 0.0;
                }
            }
            self.set_noise();
        }
    }

    /// Whether the last impact on a model that holds in contact lies within what would have
    /// been its transient's hold ([`AxisObserverDesign::transient_hold_samples`]): its ramp.
    #[inline]
    fn within_exact_impact_hold(&self) -> bool {
        self.since_exact_impact <= self.design.transient_hold_samples
    }

    /// Whether the force reading is excluded.
    pub fn force_excluded(&self) -> bool {
        self.force_excluded
    }

    /// Puts the predicted contact force back to `force` (N): the estimate from before a fault
    /// that was found only after it had fed some samples (a clipped channel repeats for a few
    /// samples before it is known to be clipped).
    #[inline]
    pub fn restore_force(&mut self, force: f64) {
        if self.started && force.is_finite() {
            self.predicted[FORCE_STATE] = force;
            if self.force_excluded {
                self.held_force = force;
            }
        }
    }

    /// The noise the filter runs with from the design's and the current scales; off the design
    /// the covariance is propagated with the running gain.
    fn set_noise(&mut self) {
        self.r = self.design.r;
        self.r[(1, 1)] *= self.accelerometer_noise_scale;
        if self.force_excluded {
            self.r[(FORCE_MEASUREMENT, FORCE_MEASUREMENT)] *= super::channels::IMPUTED_SCALE;
        }
        self.covariance_settled = false;
    }

    /// Whether the filter runs with the design's noise.
    fn design_noise(&self) -> bool {
        self.accelerometer_noise_scale == 1.0 && !self.force_excluded
    }

    /// The accelerometer noise scale the filter runs with (1: the design's).
    pub fn accelerometer_noise_scale(&self) -> f64 {
        self.accelerometer_noise_scale
    }

    /// The acceleration the force sensor implies along this axis before the coming update,
    /// `(u' − F̂⁻) / m` (m/s², `force` the gravity-compensated reading in N), with its variance
    /// ((m/s²)²): the tool's acceleration wherever the contact force behaves as predicted.
    /// `None` before the first sample, in a transient, or where the force innovation would
    /// start one (an impact, a spike: the force is not the predicted one).
    #[inline]
    pub fn force_reference(&self, force: f64) -> Option<(f64, f64)> {
        if !self.started || self.transient_left > 0 || self.force_excluded {
            return None;
        }
        let d = &self.design;
        let quiet = self.covariance_settled;
        let (s_ff, p_ff) = if quiet {
            (
                self.steady_prediction.0[(FORCE_MEASUREMENT, FORCE_MEASUREMENT)],
                self.steady_covariance[(FORCE_STATE, FORCE_STATE)],
            )
        } else {
            let c = d.c.row(FORCE_MEASUREMENT);
            (
                (c * self.covariance * c.transpose())[0] + self.r[(2, 2)],
                self.covariance[(FORCE_STATE, FORCE_STATE)],
            )
        };
        let innovation = force - (d.c.row(FORCE_MEASUREMENT) * self.predicted)[0];
        let expected = innovation.abs() <= d.transient_threshold_sigma * s_ff.sqrt();
        if !expected {
            return None;
        }
        let m = d.tool_mass;
        let value = (force - self.predicted[FORCE_STATE]) / m;
        let variance = (self.r[(2, 2)] + p_ff) / (m * m);
        Some((value, variance))
    }

    /// Whether the last step ran the transient mode.
    pub fn in_transient(&self) -> bool {
        self.ran_transient
    }

    /// Whether that transient is a change of an established contact force (`docs/observer.md`
    /// §3): the calibrated model disturbance kept, the force's random walk raised (and, where
    /// the model does not hold in contact, the position offset's with it).
    pub fn in_force_change(&self) -> bool {
        self.ran_transient && self.force_change
    }

    /// Trust in the robot model at the last step, `[0, 1]` (1: the observer's estimate, 0: the
    /// naive-fused one).
    pub fn trust(&self) -> f64 {
        self.trust
    }

    /// Whether the covariance sits on the steady gains' fixed point: the monitor then uses the
    /// steady innovation covariance without propagating (the cheap path of every quiet sample).
    pub fn covariance_settled(&self) -> bool {
        self.covariance_settled
    }

    /// Whether the last step gated (did not use) the force reading.
    pub fn force_gated(&self) -> bool {
        self.gated_run > 0
    }

    /// The observer's own estimate at the last step, before the trust blend, N.
    pub fn model_estimate(&self) -> f64 {
        self.model_estimate
    }

    /// Windowed observed over predicted mean square of `d = F̂_obs − F̂_nf` (1 where the design
    /// explains it) and of the position innovation, at the last step.
    pub fn consistency(&self) -> (f64, f64) {
        (self.difference.ratio(), self.position.ratio())
    }

    /// Forget all state.
    pub fn reset(&mut self) {
        self.started = false;
        self.seated = false;
        self.transient_left = 0;
        self.ran_transient = false;
        self.since_exact_impact = u32::MAX;
        self.force_change = false;
        self.predicted = StateVector::zeros();
        self.filtered = StateVector::zeros();
        self.covariance = self.steady_covariance;
        self.covariance_settled = true;
        self.r = self.design.r;
        self.accelerometer_noise_scale = 1.0;
        self.force_excluded = false;
        self.held_force = 0.0;
        self.motion_trust = 1.0;
        self.difference.reset();
        self.position.reset();
        self.trust = 1.0;
        self.model_estimate = 0.0;
        self.gated_run = 0;
        self.readings = ReadingHistory::default();
        self.restoration_power = 0.0;
        self.accelerations = ReadingHistory::default();
        self.alignment.reset();
        self.force_disagreement = (0.0, 0.0);
        self.last_position = f64::NAN;
        self.position_periods = 1.0;
    }

    /// Start consistent with the first sample: the force `F = u' − m â`, the model at rest on
    /// the measured position and the offset zero, so that no innovation is left; the first
    /// [`propagate`](Self::propagate) then seats the model at rest on the reference the robot
    /// holds ([`seat_on_reference`](Self::seat_on_reference)).
    fn start(&mut self, p: f64, acc: f64, force: f64) {
        let d = &self.design;
        let mut s = StateVector::zeros();
        let contact = force - d.tool_mass * acc;
        put_at_rest(d, self.rest_state_per_force.as_ref(), &mut s, p, contact);
        s[FORCE_STATE] = contact;
        let model_p: f64 = ROBOT_STATES.map(|j| d.c[(0, j)] * s[j]).sum();
        s[OFFSET_STATE] = p - model_p;
        self.predicted = s;
        self.covariance = self.steady_covariance;
        self.covariance_settled = self.design_noise();
        self.started = true;
        self.seated = false;
    }

    /// At the first sample the robot is at rest on the reference `r` it holds: the model is put
    /// at rest on it, loaded by the contact force (equivalent input `v = r − F/K`), and the
    /// offset takes what the measured position differs from the model's (a payload's sag, the
    /// model's static error). The first sample's estimate does not change (its innovations are
    /// zero either way); the model no longer sees a sag as a reference step.
    fn seat_on_reference(&mut self, r: f64) {
        let d = &self.design;
        let s = &mut self.filtered;
        let model_p: f64 = ROBOT_STATES.map(|j| d.c[(0, j)] * s[j]).sum();
        let p = model_p + s[OFFSET_STATE];
        let force = s[FORCE_STATE];
        put_at_rest(d, self.rest_state_per_force.as_ref(), s, r, force);
        let model_p: f64 = ROBOT_STATES.map(|j| d.c[(0, j)] * s[j]).sum();
        s[OFFSET_STATE] = p - model_p;
        self.seated = true;
    }

    /// Measurement update at one sample: position `p` (m), kinematic acceleration `acc` (m/s²)
    /// and gravity-compensated force `force` (N), all along this world axis. Returns `F̂` (N):
    /// the observer's estimate blended with the naive-fused one `force − m acc` by the trust.
    /// Must be followed by [`AxisObserver::propagate`] with the reference applied from this
    /// sample on.
    #[inline]
    pub fn update(&mut self, p: f64, acc: f64, force: f64) -> f64 {
        if !self.started {
            self.start(p, acc, force);
        }
        self.accelerations.push(acc);
        // Every sample enters the chains' histories, the ones whose force reading is not used
        // too: the delay is counted in samples.
        let acceleration_variance = self.r[(ACCELERATION_MEASUREMENT, ACCELERATION_MEASUREMENT)];
        let aligned = self.alignment.is_active().then(|| {
            self.alignment.naive(
                force,
                acc,
                self.design.tool_mass,
                acceleration_variance,
                self.alpha,
            )
        });
        let d = &self.design;
        let z = nalgebra::Vector3::new(p, acc, force);
        let mut innovation = z - d.c * self.predicted;
        // What the running filter expects of this innovation: on the quiet path the steady
        // prediction made once, otherwise from the covariance it propagates.
        let quiet = self.covariance_settled && self.transient_left == 0;
        let mut s = if quiet {
            self.steady_prediction.0
        } else {
            d.c * self.covariance * d.c.transpose() + self.r
        };
        // A reading no physical force change explains (a spike, a glitch) is not used, for at
        // most a few samples in a row: a force that stays is real.
        let gated = !self.force_excluded
            && innovation[FORCE_MEASUREMENT].abs()
                > self.monitor.force_gate_sigma * d.transient.force_innovation_std()
            && self.gated_run < self.monitor.force_gate_max_samples;
        if self.force_excluded {
            // The reading is not used: no innovation, no transient, no gate count.
            innovation[FORCE_MEASUREMENT] = 0.0;
            self.gated_run = 0;
        } else if gated {
            innovation[FORCE_MEASUREMENT] = 0.0;
            self.gated_run += 1;
        } else {
            self.gated_run = 0;
        }
        // A force change the running filter does not expect starts (or extends) a transient.
        // The test uses the innovation covariance of the filter as it runs, so a transient ends
        // once the force is quiet again instead of re-triggering itself. The transient's
        // process noise enters the covariance at once (as if the last period had been one of
        // the transient), and the force variance takes at least what this innovation shows:
        // the gain computed from it catches the step at this sample.
        //
        // In established contact, between transients, on a model whose force is an equivalent
        // reference offset (not one that holds in contact: there the force acts on the
        // mechanics and the steady filter follows its changes through the motion), the force
        // step is also tested on all three channels at once (a generalised likelihood ratio).
        // Where the steady random walk falls behind a force the impedance loop keeps changing,
        // the position and acceleration innovations disagree in the way that force error makes
        // while the force innovation alone stays below its threshold (`docs/observer.md` §3,
        // "A force change seen on every channel").
        // The innovation of the force reading (with a tool mount, of the naive-fused reading:
        // `AxisObserverDesign::force_innovation_row`).
        let w = &self.force_row;
        let nu_f = (w * innovation)[0];
        let threshold = d.transient_threshold_sigma;
        let force_step = !gated
            && !d.model_holds_in_contact
            && !self.force_excluded
            && self.transient_left == 0
            && self.filtered[FORCE_STATE].abs() > IN_CONTACT_N
            && {
                let weights = if quiet {
                    self.steady_force_step
                } else {
                    force_step_weights(&s, &self.force_signature)
                };
                weights
                    .is_some_and(|w| force_step_statistic(w, &innovation) > threshold * threshold)
            };
        // Where the force sensor reads first, a jump of its reading out of contact is a contact's
        // first sample: neither the accelerometers nor the model have it yet, and the model's
        // steady correction would hold the estimate back by as much (`docs/observer.md` §3, "A
        // contact the force sensor reads first").
        let out_of_contact = self.filtered[FORCE_STATE].abs() <= IN_CONTACT_N;
        let quiet_free = self.transient_left == 0 && out_of_contact;
        let force_jump = aligned.is_some()
            && self.alignment.force_jump(
                threshold,
                2.0 * self.r[(FORCE_MEASUREMENT, FORCE_MEASUREMENT)],
                quiet_free,
                self.alpha,
            )
            && quiet_free
            && !gated
            && !self.force_excluded;
        if force_jump || force_step || nu_f.abs() > threshold * (w * s * w.transpose())[0].sqrt() {
            // In established contact the trigger is a change of the contact force (the impedance
            // loop's swing after an impact, its settling), not a failure of the robot model: the
            // model disturbance stays the calibrated one and the force's random walk is raised.
            // Where the model holds in contact this needs a monitor that finds it consistent.
            // Where it does not, the static deflection a force change makes is not known either
            // (the stiffness varies over the workspace, the arm sags): the position offset takes
            // it (`force_change_q`). Otherwise the steady filter sits on a static mismatch it
            // cannot absorb, its innovations retrigger a transient as soon as one ends, and the
            // output stays the naive-fused blend through the whole contact (`docs/observer.md`
            // §3, "A force change frees the static deflection"). A trigger inside another
            // transient keeps that one's kind.
            let force_change = (!d.model_holds_in_contact || self.trust >= 1.0)
                && self.filtered[FORCE_STATE].abs() > IN_CONTACT_N
                && (self.transient_left == 0 || self.force_change);
            // An impact from free motion on a model that holds in contact (decoupled, exact,
            // trusted): the model misses the impact's own sample only (the contact began within
            // the last period, and the tool decelerated at once), not what follows, where the
            // contact force acts on the mechanics the model has. So the impact's transient holds
            // for that sample alone; the force's swings after it are force changes of the
            // contact it begins, the model kept (`docs/observer.md` §3, "An impact on a model
            // that holds in contact").
            let impact_on_exact_model = !force_change
                && d.model_holds_in_contact
                && self.trust >= 1.0
                && self.transient_left == 0
                && self.filtered[FORCE_STATE].abs() <= IN_CONTACT_N
                && (force - d.tool_mass * acc).abs() > IN_CONTACT_N;
            self.force_change = force_change;
            if impact_on_exact_model {
                self.since_exact_impact = 0;
            }
            self.transient_left = if impact_on_exact_model {
                1
            } else {
                d.transient_hold_samples.max(1)
            };
            if force_change {
                let q = &self.force_change_q;
                self.covariance[(FORCE_STATE, FORCE_STATE)] += q[(FORCE_STATE, FORCE_STATE)];
                self.covariance[(OFFSET_STATE, OFFSET_STATE)] +=
                    q[(OFFSET_STATE, OFFSET_STATE)] - d.steady.q[(OFFSET_STATE, OFFSET_STATE)];
            } else {
                self.covariance += d.transient.q;
            }
            let s_ff = (w * (d.c * self.covariance * d.c.transpose() + self.r) * w.transpose())[0];
            let unexplained = nu_f * nu_f - s_ff;
            if unexplained > 0.0 {
                self.covariance[(FORCE_STATE, FORCE_STATE)] += unexplained;
            }
            self.covariance_settled = false;
            s = d.c * self.covariance * d.c.transpose() + self.r;
        }
        let quiet = self.covariance_settled && self.transient_left == 0;
        let transient = self.transient_left > 0;
        self.ran_transient = transient;
        self.since_exact_impact = self.since_exact_impact.saturating_add(1);
        if transient {
            self.transient_left -= 1;
        }
        // The gain: the stored steady one on the quiet path; otherwise the Kalman gain of the
        // covariance as it runs, `K = P Cᵀ S⁻¹`, which returns to the steady gain smoothly as
        // the covariance settles (no switch between gain sets).
        let (mut gain, newton) = if quiet {
            (d.steady.gain, d.steady.newton_correction)
        } else {
            match running_gain(d, &self.covariance, &s) {
                Some(k) => (k, 0.0),
                None => (d.steady.gain, d.steady.newton_correction),
            }
        };
        if gated {
            gain.column_mut(FORCE_MEASUREMENT).fill(0.0);
        }
        self.filtered = self.predicted + gain * innovation;
        // The model's lag difference in the filtered states and, where the model is not trusted
        // through contact, the share of it the chains' measured delay confirms (its windows take
        // every sample). Where it is, the lag states are the sensors' calibrated dynamics,
        // which a pure delay fits less well than they do through an impact.
        let filtered_lag = d.sensor_lag_difference(&self.filtered);
        let measured_lag_share = if d.model_holds_in_contact {
            1.0
        } else {
            self.alignment
                .model_lag_share(filtered_lag, self.lag_check_alpha)
        };
        let newton = if gated { 0.0 } else { newton };
        // The model's force, where the model does not hold in contact, corrected for a bias in
        // steady motion beyond naive-fused's calibrated error (`docs/observer.md` §3, "A model
        // biased in a cruise").
        let own = self.filtered[FORCE_STATE] + newton * innovation[FORCE_MEASUREMENT];
        let m = d.tool_mass;
        let naive = force - m * acc;
        let disagreement = own - naive - filtered_lag;
        let predicted_acceleration = (d.c.row(ACCELERATION_MEASUREMENT) * self.filtered)[0];
        let steady = predicted_acceleration.abs()
            <= FORCE_BIAS_SIGMA * d.r[(ACCELERATION_MEASUREMENT, ACCELERATION_MEASUREMENT)].sqrt();
        let runs = steady && !transient && !d.model_holds_in_contact;
        let velocity = (p - self.last_position) / (self.position_periods * d.sample_period);
        self.last_position = p;
        self.position_periods = 1.0;
        let velocity = if velocity.is_finite() { velocity } else { 0.0 };
        let own = own
            - self.model_force_bias(disagreement, velocity, runs, !gated && !self.force_excluded);
        let d = &self.design;
        self.model_estimate = own;
        let q = if transient && self.force_change {
            &self.force_change_q
        } else if transient {
            &d.transient.q
        } else {
            &d.steady.q
        };
        if gated || self.force_excluded {
            // The naive-fused estimate uses the reading that was refused: the observer's own.
            // Without the force reading a steady deflection of the servo is either contact force
            // or a slow position offset: the offset is held (no process noise) so that the
            // deflection measures the force.
            let q = if self.force_excluded {
                let mut held = *q;
                held[(OFFSET_STATE, OFFSET_STATE)] = 0.0;
                held
            } else {
                *q
            };
            self.covariance = propagate_covariance(d, &self.covariance, &q, &gain, &self.r);
            self.covariance_settled = false;
            if self.force_excluded {
                // The motion carries the estimate only as far as the position channel was
                // explained before (its innovations against their predicted variance): where
                // the coupling model is wrong, the estimate stays near the force it was
                // excluded at instead of following a deflection the model misreads.
                let held = self.held_force + self.motion_trust * (own - self.held_force);
                self.readings.push(held);
                return held;
            }
            self.readings.push(own);
            return own;
        }
        let l_variance = if quiet {
            self.steady_prediction.1
        } else {
            let l = difference_row(d, &gain, newton);
            (l * s * l.transpose())[0]
        };
        // d = F̂_obs − F̂_nf = m (â_a − â_u)⁻ + L ν, L = K_F + δ e_u − e_u + m e_a.
        // The sensors' lag difference counts where the model predicts it. On a model that is
        // not trusted through contact (cross-coupled, inexact, integral action) a transient in
        // free motion (no contact force, `F̂_nf` and `F̂` within the contact threshold) was
        // started by the model's own error, not by a force change: there the lag states carry
        // that error, pulled onto the measurements by the transient's gains (1–3 N of "lag" on
        // a cross-coupled servo cruising obliquely at constant velocity, where the true
        // difference is nil), and the estimate is the naive-fused one. An impact, and every
        // change of an established contact, keeps it (`docs/observer.md` §3, "No lag
        // correction in a free-motion transient").
        let free_motion_transient = transient
            && !d.model_holds_in_contact
            && naive.abs() <= IN_CONTACT_N
            && self.filtered[FORCE_STATE].abs() <= IN_CONTACT_N;
        let lag_weight = if free_motion_transient { 0.0 } else { 1.0 };
        let lag_difference = lag_weight * d.sensor_lag_difference(&self.predicted);
        let predicted_variance = lag_difference * lag_difference + l_variance;
        self.difference
            .add(own - naive, predicted_variance, self.alpha);
        self.position.add(innovation[0], s[(0, 0)], self.alpha);
        self.trust = trust_from_ratio(self.difference.ratio(), self.monitor.consistency_ratio);
        // On the quiet path the covariance stays where it is: no work. After a transient it
        // converges back geometrically; once a step moves it by no more than rounding it is
        // taken as settled and the stored steady gains run again.
        if !quiet {
            let next = propagate_covariance(d, &self.covariance, q, &gain, &self.r);
            // With the accelerometer noise changed the steady gains' fixed point is not the one
            // to settle on: the running gain goes on.
            self.covariance_settled =
                !transient && self.design_noise() && settled(&next, &self.covariance);
            self.covariance = if self.covariance_settled {
                self.steady_covariance
            } else {
                next
            };
        }
        // During a transient the robot model is suspect (the transient's disturbance says so, or,
        // in a force change, the model does not hold in contact): the estimate is the
        // naive-fused one corrected by what the calibrated sensor dynamics add to it (the lag
        // difference of the two sensors), plus the model's own contribution weighed by the share
        // of the sensors' noise the transient design says it removes, both as far as the model
        // agrees with the measurements (`docs/observer.md` §3); otherwise (and in a force
        // change on a model that holds in contact) the observer's own estimate. Both are blended
        // by the trust.
        // The share of the model's inertial lag difference the output takes (before the trust).
        let mut lag_share = 1.0;
        let naive_based = transient && !(self.force_change && d.model_holds_in_contact);
        let model_part = if naive_based {
            let lag = lag_weight * measured_lag_share * filtered_lag;
            // Both corrections come from the model's states, so both count only as far as its
            // acceleration agrees with the accelerometers: beyond the trigger's threshold (χ² of
            // the acceleration innovation above `threshold²`) they are weighed down by
            // `threshold² / χ²`. After an impact's transient on a model that does not hold in
            // contact the model's states can sit far from the measurements (60–90 σ), and a
            // force change keeps them there for tens of milliseconds; on a coupled model whose
            // transient runs on through the free motion the lag states carry the coupling's
            // error (`docs/observer.md` §3).
            let agreement = chi2_weight(innovation[1] * innovation[1] / s[(1, 1)], threshold);
            // The model's own correction beyond the lag counts as far as it stays within the
            // spread the steady design predicts for the difference `d` (χ² of the deviation
            // against `L S Lᵀ` of the steady filter): a mode the model misses (a flex mode
            // ringing after the impact) moves it far beyond that.
            let deviation = own - naive - lag;
            let consistency =
                chi2_weight(deviation * deviation / self.steady_prediction.1, threshold);
            lag_share = agreement;
            agreement * (lag + self.transient_model_weight * consistency * deviation)
        } else {
            // Outside a transient the model's correction counts as far as it stays within the
            // spread the design predicts for `d` at this sample: at a contact's first samples,
            // before the force test starts a transient, the model has not seen the contact yet.
            let deviation = own - naive;
            chi2_weight(deviation * deviation / predicted_variance, threshold) * deviation
        };
        // While a contact changes and the estimate is built on naive-fused, the sensors' own lags
        // restored from the readings' rates (their properties, not the robot model's: not
        // weighed by the trust): the force sensor's on the contact force, `τ_u dF̂'/dt`, and
        // the part of the inertial lag difference the model's share above leaves,
        // `m (τ_u − τ_a) dâ/dt` (naive-fused's two lag errors partly cancel: restoring one alone
        // would be worse than neither).
        let in_contact =
            naive.abs() > IN_CONTACT_N || self.filtered[FORCE_STATE].abs() > IN_CONTACT_N;
        // Out of contact the naive-fused part of the estimate (the share the trust and, in a
        // transient, the model's agreement leave to it) is read with the chains aligned.
        let free_share = 1.0 - self.trust * lag_share;
        let alignment = if let Some(aligned) = aligned {
            let weight =
                self.alignment
                    .weight(acceleration_variance, m, self.monitor.consistency_ratio);
            // The windows learn outside transients (an impact's first samples are no chain
            // mismatch); in contact the contact force is read undelayed.
            if !transient {
                self.alignment.observe(self.alpha);
            }
            let term = free_share * weight * (aligned - naive);
            if aligned.abs() > IN_CONTACT_N || self.alignment.suspended() || !term.is_finite() {
                0.0
            } else {
                term
            }
        } else {
            0.0
        };
        let estimate = naive + self.trust * model_part + alignment;
        self.readings.push(estimate);
        // Every transient in contact restores it: one built on naive-fused, and a force change
        // on a model that holds in contact, whose estimate is the observer's own (it reads the
        // force through the motion as well as through the force sensor, but the measurement
        // model takes the sensor to read the contact force itself unlagged, `u' = F + m a_u`;
        // `docs/observer.md` §3, "The sensors' lags through a changing contact").
        let force_change_on_exact_model = transient && !naive_based;
        let restore = transient && in_contact && self.lag_restoration.force_sensor > 0.0;
        let rates = restore
            .then(|| {
                self.readings
                    .consistent_rate()
                    .zip(self.accelerations.consistent_rate())
            })
            .flatten();
        let (c, noise) = match rates {
            Some((estimate_rate, acc_rate)) => {
                let l = &self.lag_restoration;
                let c = (l.force_sensor * estimate_rate + free_share * l.inertial * acc_rate)
                    / d.sample_period;
                (
                    c,
                    l.force_noise + free_share * free_share * l.inertial_noise,
                )
            }
            None => (0.0, 0.0),
        };
        self.restoration_power += (c * c - self.restoration_power) / RATE_SAMPLES as f64;
        // Beyond an impact's ramp (what would have been its hold) the force changes on a model
        // that holds in contact are the controller's, and the estimate's rate is that of the
        // force-change transient's high gain: a rate at the level of its noise is mostly that
        // noise. There the restoration counts as far as its power over the last samples
        // exceeds twice its noise's (a Wiener gain with over-subtraction), so a sustained
        // ramp (a stiff screen's swings) passes and isolated rates do not (`docs/observer.md`
        // §3, "Beyond an impact's ramp").
        let beyond_impact_ramp = force_change_on_exact_model && !self.within_exact_impact_hold();
        let (power, noise) = if beyond_impact_ramp {
            (self.restoration_power, 2.0 * noise)
        } else {
            (c * c, noise)
        };
        estimate + wiener_shrink(c, power, noise)
    }

    /// Time update with the position reference `r` (m) applied over the coming period (after
    /// the first sample: the model seated at rest on it first).
    #[inline]
    pub fn propagate(&mut self, r: f64) {
        if self.started && !self.seated {
            self.seat_on_reference(r);
        }
        let d = &self.design;
        self.predicted = d.a * self.filtered + d.b * r;
    }

    /// A sample without measurements (dropped between two that arrived): the prediction stands
    /// as the estimate, its covariance grows by the process noise, and the model runs on with
    /// the reference `r` (m) applied over the period. Keeps the model in step with the robot
    /// across the gap; a no-op before the first sample.
    #[inline]
    pub fn coast(&mut self, r: f64) {
        if !self.started || !self.seated {
            return;
        }
        let d = &self.design;
        let q = if self.transient_left > 0 && self.force_change {
            &self.force_change_q
        } else if self.transient_left > 0 {
            &d.transient.q
        } else {
            &d.steady.q
        };
        let next = d.a * self.covariance * d.a.transpose() + q;
        self.covariance = (next + next.transpose()) * 0.5;
        self.covariance_settled = false;
        self.position_periods += 1.0;
        self.readings.coasted += 1;
        self.accelerations.coasted += 1;
        self.alignment.coast();
        self.filtered = self.predicted;
        self.predicted = d.a * self.filtered + d.b * r;
    }

    /// A sample that was not measured: the estimate is the model's prediction of the contact
    /// force (N), then [`coast`](Self::coast) with the reference `r` (m) applied over the coming
    /// period.
    #[inline]
    pub fn coast_estimate(&mut self, r: f64) -> f64 {
        let force = self.predicted[FORCE_STATE];
        self.coast(r);
        force
    }

    /// [`update`](Self::update) then [`propagate`](Self::propagate).
    #[inline]
    pub fn step(&mut self, r: f64, p: f64, acc: f64, force: f64) -> f64 {
        let f = self.update(p, acc, force);
        self.propagate(r);
        f
    }
}

/// Puts the model states of `s` at rest on the reference `r` (m) under the contact force `force`
/// (N): through the force's own rest state where it acts on the mechanics, otherwise on the
/// equivalent reference `v = r − F/K`.
#[inline]
fn put_at_rest(
    d: &AxisObserverDesign,
    per_force: Option<&SVector<f64, MODEL_STATES>>,
    s: &mut StateVector,
    r: f64,
    force: f64,
) {
    match per_force {
        Some(per_force) => {
            for i in 0..MODEL_STATES {
                s[i] = d.rest_state_per_input[i] * r + per_force[i] * force;
            }
        }
        None => {
            let v = r - force / d.servo_stiffness;
            for i in 0..MODEL_STATES {
                s[i] = d.rest_state_per_input[i] * v;
            }
        }
    }
}

/// The model's rest state per newton of contact force, `(I − Φ)⁻¹ a_F` over the model states
/// (`a_F` the force's column of the transition); `None` if `I − Φ` is singular.
fn rest_state_per_force(d: &AxisObserverDesign) -> Option<SVector<f64, MODEL_STATES>> {
    let phi =
        d.a.fixed_view::<MODEL_STATES, MODEL_STATES>(0, 0)
            .into_owned();
    let column =
        d.a.fixed_view::<MODEL_STATES, 1>(0, FORCE_STATE)
            .into_owned();
    (nalgebra::SMatrix::<f64, MODEL_STATES, MODEL_STATES>::identity() - phi)
        .lu()
        .solve(&column)
}

/// `x` counted as far as its `power` clears the `noise` power it carries:
/// `x · max(0, 1 − noise / power)` (a Wiener gain; an over-subtraction is in `noise`).
#[inline]
fn wiener_shrink(x: f64, power: f64, noise: f64) -> f64 {
    if power > noise {
        x * (1.0 - noise / power)
    } else {
        0.0
    }
}

/// Weight of a correction whose normalised square `chi2` (χ²(1) under the design) is tested at
/// `threshold` σ: 1 up to the threshold, then `threshold² / χ²` (the correction's contribution
/// falls as the disagreement grows). NaN (0/0: no correction, no spread) weighs 1.
#[inline]
fn chi2_weight(chi2: f64, threshold: f64) -> f64 {
    (threshold * threshold / chi2).min(1.0)
}

/// A force estimate above this (N) is an established contact (the contact threshold of SPEC §9).
const IN_CONTACT_N: f64 = 5.0;

/// Time constant of the windows that check the model's sensor lag difference against the
/// chains' measured one, s (a choice): long enough that the accelerometers' noise (about 1 N
/// of the measured difference on a 13 kg tool) averages out of the share, short against a
/// contact's settling.
const LAG_CHECK_WINDOW_S: f64 = 0.2;

/// Window of the model's force disagreement whose mean [`AxisObserver::model_force_bias`]
/// takes, s (a choice: the mean's noise, ≈ `m σ_a √(h / 2T)`, near the accelerometers'
/// calibrated error; short against a cruise. Measured on the never-worse worlds: 0.5 s keeps
/// less of the gain, a second, shorter window that must agree changes nothing).
const FORCE_BIAS_WINDOW_S: f64 = 0.25;

/// How many standard deviations of its own noise and the accelerometers' calibrated error the
/// window's mean must clear before the model's force is taken as biased, and how many of the
/// accelerometers' noise the model's predicted acceleration may reach in steady motion
/// ([`AxisObserver::model_force_bias`]; choices).
const FORCE_BIAS_SIGMA: f64 = 3.0;

/// The process noise of a change of an established contact force: the steady one with the
/// transient's force random walk; where the model does not hold in contact, with the position
/// offset's random walk of that force over the servo stiffness, `q_FF / K²` (the change's static
/// deflection, known no better than the change itself).
///
/// On an axis with a compliant tool mount the force's walk is [`MOUNT_FORCE_CHANGE_SHARE`] of
/// the transient's: a change of the contact force moves the tool body (the accelerometers) at
/// once and the mount's force (the force sensor) only as the mount deflects, so the
/// transient's walk, made for a force sensor that reads the change at once, would let the force
/// follow the accelerometers' noise sample by sample, and the accelerometers could not be
/// judged against the model through the contact (`docs/observer.md` §2).
fn force_change_process_noise(design: &AxisObserverDesign) -> StateMatrix {
    let mut q = design.steady.q;
    let mut q_ff = design.transient.q[(FORCE_STATE, FORCE_STATE)];
    if design.tool_mount {
        q_ff *= MOUNT_FORCE_CHANGE_SHARE;
    }
    q[(FORCE_STATE, FORCE_STATE)] = q_ff;
    if !design.model_holds_in_contact {
        q[(OFFSET_STATE, OFFSET_STATE)] += q_ff / design.servo_stiffness.powi(2);
    }
    q
}

/// Share of the transient's force random walk that a change of an established contact force
/// takes on an axis with a compliant tool mount (a choice). Measured on the structural-mode
/// world with one accelerometer (the mount model on every axis): a 0.05 V/s drift found after
/// 1.05 s at the full walk, 0.74 s at 0.1, 0.72 s at 0.01; the worlds table and the never-worse
/// counts the same at 1 and 0.1 (contact phases within ±0.07 of naive-fused).
const MOUNT_FORCE_CHANGE_SHARE: f64 = 0.1;

/// Most samples coasted through at one gap (a log allows two missing in a row; a longer
/// interruption online is coasted this far, then the filter goes on from there).
const MAX_COASTED_SAMPLES: usize = 8;

/// The row `L` with `d = F̂_obs − F̂_nf = m (â_a − â_u)⁻ + L ν`: the force row of the gain, the
/// Newton correction on the force entry, minus the naive-fused estimate's `e_u − m e_a`.
#[inline]
fn difference_row(d: &AxisObserverDesign, gain: &GainMatrix, newton: f64) -> RowVector3<f64> {
    let mut l: RowVector3<f64> = gain.row(FORCE_STATE).into_owned();
    l[FORCE_MEASUREMENT] += newton - 1.0;
    l[1] += d.tool_mass;
    l
}

/// `S⁻¹ g` and `gᵀ S⁻¹ g` for the force-step test with innovation covariance `S` and the
/// innovation signature `g` of a contact-force step (`None` if `S` is not positive definite or
/// `g` carries no information).
#[inline]
fn force_step_weights(s: &Matrix3<f64>, g: &Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
    let w = s.cholesky()?.solve(g);
    let information = g.dot(&w);
    (information.is_finite() && information > 0.0).then_some((w, information))
}

/// The generalised likelihood-ratio statistic of a step of the contact force at this sample:
/// with innovations `ν ~ N(g ΔF, S)` the likely step is `ΔF̂ = gᵀS⁻¹ν / gᵀS⁻¹g` and twice its
/// log-likelihood ratio `(gᵀS⁻¹ν)² / gᵀS⁻¹g` is χ² with one degree of freedom where no step
/// happened. With `g = e_F` (a step of the last period shows first in the force reading) it is
/// the force innovation's own test (`ν_F² / S_FF`) made given the other two innovations: the
/// part of `ν_F` that the position and acceleration innovations do not predict, against its
/// variance given them. `weights` = `(S⁻¹ g, gᵀ S⁻¹ g)`.
#[inline]
fn force_step_statistic(weights: (Vector3<f64>, f64), innovation: &Vector3<f64>) -> f64 {
    let (w, information) = weights;
    let projected = w.dot(innovation);
    projected * projected / information
}

/// The fraction `1 − P⁺_FF / (m² R_aa + R_uu)` of the naive-fused estimate's error variance that
/// the transient design's own estimate removes, by the design (its steady a-posteriori force
/// variance against the sensors' noise), clamped to `[0, 1]`; 0 if it cannot be computed.
fn transient_model_weight(d: &AxisObserverDesign) -> f64 {
    use crate::lti::matrix::{to_dynamic, to_static};
    let Ok(k) = crate::riccati::kalman_discrete(
        &to_dynamic(&d.a),
        &to_dynamic(&d.c),
        &to_dynamic(&d.transient.q),
        &to_dynamic(&d.r),
    ) else {
        return 0.0;
    };
    let prior: StateMatrix = to_static(&k.prior_covariance);
    let posterior = (StateMatrix::identity() - d.transient.gain * d.c) * prior;
    let m = d.tool_mass;
    let naive = m * m * d.r[(1, 1)] + d.r[(FORCE_MEASUREMENT, FORCE_MEASUREMENT)];
    let w = 1.0 - posterior[(FORCE_STATE, FORCE_STATE)] / naive;
    if w.is_finite() {
        w.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The Kalman gain `K = P Cᵀ S⁻¹` of the a-priori covariance `P` with innovation covariance
/// `S = C P Cᵀ + R` (`None` if `S` is not positive definite).
#[inline]
fn running_gain(
    d: &AxisObserverDesign,
    covariance: &StateMatrix,
    s: &Matrix3<f64>,
) -> Option<GainMatrix> {
    let cp = d.c * covariance;
    let chol = s.cholesky()?;
    let k = chol.solve(&cp).transpose();
    k.iter().all(|v| v.is_finite()).then_some(k)
}

/// The filter's a-priori covariance after this sample's update with `gain` (Joseph form: right
/// for any gain) and the model's propagation with the running gain set's `q`.
#[inline]
fn propagate_covariance(
    d: &AxisObserverDesign,
    covariance: &StateMatrix,
    q: &StateMatrix,
    gain: &GainMatrix,
    r: &Matrix3<f64>,
) -> StateMatrix {
    let ikc = StateMatrix::identity() - gain * d.c;
    let posterior = ikc * covariance * ikc.transpose() + gain * r * gain.transpose();
    let next = d.a * posterior * d.a.transpose() + q;
    // Symmetric to rounding.
    (next + next.transpose()) * 0.5
}

/// Whether one propagation under the steady gains moved the covariance by no more than 1e-10
/// of its largest entry: it has reached the steady gains' fixed point to rounding.
#[inline]
fn settled(next: &StateMatrix, previous: &StateMatrix) -> bool {
    (next - previous).amax() <= 1e-10 * next.amax()
}

/// The steady gains' a-priori covariance: the fixed point of their covariance recursion, reached
/// from the Riccati solution of the design's `(a, c, q, r)` (the gains are that solution's, to the
/// rounding of a calibration file) or, if that cannot be recomputed, from `q`.
fn steady_covariance(d: &AxisObserverDesign) -> StateMatrix {
    use crate::lti::matrix::{to_dynamic, to_static};
    let riccati = crate::riccati::kalman_discrete(
        &to_dynamic(&d.a),
        &to_dynamic(&d.c),
        &to_dynamic(&d.steady.q),
        &to_dynamic(&d.r),
    )
    .ok()
    .map(|k| to_static::<STATES, STATES>(&k.prior_covariance))
    .filter(|p: &StateMatrix| p.iter().all(|v| v.is_finite()));
    let mut p = riccati.unwrap_or(d.steady.q);
    for _ in 0..20_000 {
        let next = propagate_covariance(d, &p, &d.steady.q, &d.steady.gain, &d.r);
        let done = settled(&next, &p);
        p = next;
        if done {
            break;
        }
    }
    p
}

/// Samples of contact force state kept to undo a force fault found late.
const FORCE_HISTORY: usize = 32;

/// The 3D contact-force observer (SPEC §4): one [`AxisObserver`] per world axis, fed with the
/// reference, the measured position, the fused accelerometers and the force sensor.
#[derive(Clone, Debug)]
pub struct ForceObserver {
    sensors: SensorModel,
    axes: [AxisObserver; 3],
    /// The online checks of the accelerometer channels and the fusion of those it keeps.
    channels: AccelerometerChannels,
    /// The online checks of the force-sensor channels.
    force_channels: ForceChannels,
    /// The axes' contact force states of the last `FORCE_HISTORY` samples (world, N), a ring:
    /// restored when a force fault is found after it began.
    force_history: [Vector3<f64>; FORCE_HISTORY],
    /// Samples written into `force_history`.
    force_history_len: usize,
    /// Time of the previous sample, s (`NaN` before the first).
    last_t: f64,
    /// The position references of the last two propagations, world, m.
    last_reference: Vector3<f64>,
    previous_reference: Vector3<f64>,
    /// Propagations since the start (saturating).
    propagated: u32,
    /// The output of the last update.
    output: EstimatorOutput,
    /// The last measured orientations: the tool's body rotation for accelerometers off the
    /// centre of mass.
    orientations: OrientationHistory,
}

/// Most orientations [`OrientationHistory`] keeps (a stencil of up to 16 samples each way).
const ORIENTATION_HISTORY: usize = 33;

/// Half-width of the body-rotation stencil, s (as the calibration's, `calibration::lever_arm`).
const ROTATION_STENCIL_S: f64 = 0.01;

/// The tool's body angular velocity and acceleration from the last measured orientations,
/// causal: differences over `m` samples each, a ring without allocation.
#[derive(Clone, Debug)]
struct OrientationHistory {
    ring: [UnitQuaternion<f64>; ORIENTATION_HISTORY],
    /// Orientations pushed since the last clear.
    len: usize,
    /// Stencil `m`, samples, and its span `m h`, s.
    stencil: usize,
    span: f64,
}

impl OrientationHistory {
    fn new(h: f64) -> Self {
        let stencil =
            ((ROTATION_STENCIL_S / h).round() as usize).clamp(1, (ORIENTATION_HISTORY - 1) / 2);
        Self {
            ring: [UnitQuaternion::identity(); ORIENTATION_HISTORY],
            len: 0,
            stencil,
            span: stencil as f64 * h,
        }
    }

    #[inline]
    fn push(&mut self, q: &UnitQuaternion<f64>) {
        self.ring[self.len % ORIENTATION_HISTORY] = *q;
        self.len += 1;
    }

    fn clear(&mut self) {
        self.len = 0;
    }

    /// Body angular velocity (rad/s, extrapolated to the last sample) and angular acceleration
    /// (rad/s², at `m` samples back), tool frame of the last sample; `None` until `2m + 1`
    /// orientations since the last gap.
    fn motion(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let m = self.stencil;
        if self.len < 2 * m + 1 {
            return None;
        }
        let at = |back: usize| &self.ring[(self.len - 1 - back) % ORIENTATION_HISTORY];
        let (first, mid, last) = (at(2 * m), at(m), at(0));
        // Each rotation vector is the same in the frames at both its ends (a rotation leaves
        // its axis): both are in the frame of `mid`.
        let turn_in = first.inverse() * mid;
        let turn_out = mid.inverse() * last;
        let w_in = turn_in.scaled_axis() / self.span;
        let w_out = turn_out.scaled_axis() / self.span;
        let alpha = turn_out.inverse_transform_vector(&((w_out - w_in) / self.span));
        let omega = (w_out * 3.0 - w_in) / 2.0;
        Some((omega, alpha))
    }
}

impl ForceObserver {
    /// An observer from the sensor model and the three axis designs (world x, y, z), with the
    /// default monitor.
    pub fn new(sensors: SensorModel, axes: [AxisObserverDesign; 3]) -> Self {
        Self::with_monitor(sensors, axes, MonitorSettings::default())
    }

    /// An observer with the given monitor settings.
    pub fn with_monitor(
        sensors: SensorModel,
        axes: [AxisObserverDesign; 3],
        monitor: MonitorSettings,
    ) -> Self {
        let [x, y, z] = axes;
        let x_period = x.sample_period;
        let settings = ChannelSettings::default();
        let mut channels = AccelerometerChannels::new(&sensors.fusion, x.sample_period, settings);
        // The kinematic reference of the lone-drift test: the measured position's noise per
        // world axis and the accelerometers' lag (from its state's decay, `e^{−h/τ}`).
        // Axes with a tool mount have no lag state.
        let lagged: Vec<f64> = [&x, &y, &z]
            .iter()
            .filter(|d| !d.tool_mount)
            .map(|d| {
                let decay = d.a[(ACCELEROMETER_ACC_STATE, ACCELEROMETER_ACC_STATE)];
                if decay > 0.0 && decay < 1.0 {
                    -d.sample_period / decay.ln()
                } else {
                    0.0
                }
            })
            .collect();
        let lag = if lagged.is_empty() {
            0.0
        } else {
            lagged.iter().sum::<f64>() / lagged.len() as f64
        };
        channels.set_kinematics(
            Vector3::new(x.r[(0, 0)], y.r[(0, 0)], z.r[(0, 0)]),
            lag,
            Vector3::new(
                x.accelerometer_cruise_ripple(),
                y.accelerometer_cruise_ripple(),
                z.accelerometer_cruise_ripple(),
            ),
        );
        // The force sensor's noise, from the designs' force-measurement variance (the same
        // sensor on every world axis; the largest, so that noise never readmits).
        let force_noise = [&x, &y, &z]
            .iter()
            .map(|d| d.r[(FORCE_MEASUREMENT, FORCE_MEASUREMENT)])
            .fold(0.0, f64::max)
            .sqrt();
        let force_channels = ForceChannels::with_noise(x.sample_period, settings, force_noise);
        Self {
            channels,
            force_channels,
            force_history: [Vector3::zeros(); FORCE_HISTORY],
            force_history_len: 0,
            sensors,
            axes: [
                AxisObserver::with_monitor(x, monitor),
                AxisObserver::with_monitor(y, monitor),
                AxisObserver::with_monitor(z, monitor),
            ],
            last_t: f64::NAN,
            last_reference: Vector3::zeros(),
            previous_reference: Vector3::zeros(),
            propagated: 0,
            output: EstimatorOutput::default(),
            orientations: OrientationHistory::new(x_period),
        }
    }

    /// The lone-drift test's kinematic reference calibrated against the measured position: the
    /// accelerometers' lag `lag` (s) and cruise ripple per world axis `ripple` (1/s) against
    /// the position's acceleration, in place of the ones the designs give.
    pub fn set_kinematic_reference(&mut self, lag: f64, ripple: Vector3<f64>) {
        let [x, y, z] = &self.axes;
        let variance = Vector3::new(
            x.design().r[(0, 0)],
            y.design().r[(0, 0)],
            z.design().r[(0, 0)],
        );
        self.channels.set_kinematics(variance, lag, ripple);
    }

    /// Turns the lone-drift test's kinematic reference off (a calibration whose fitted sensor
    /// lags sit at their search bound, without a reference calibrated against the position:
    /// its model does not explain the sensors, and the cruise ripple the reference must take
    /// out is not known).
    pub fn without_kinematic_reference(&mut self) {
        self.channels
            .set_kinematics(Vector3::zeros(), 0.0, Vector3::zeros());
    }

    /// Aligns the sensor chains out of contact on every world axis: the accelerometers read
    /// `relative_delay` (s) after the force sensor ([`AxisObserver::set_chain_alignment`]); 0
    /// turns it off.
    pub fn set_chain_alignment(&mut self, relative_delay: f64) {
        for axis in &mut self.axes {
            axis.set_chain_alignment(relative_delay);
        }
    }

    /// What naive-fused may be off by at low frequency ([`AxisObserver::set_bias_reference`]):
    /// the calibrated accelerometers' error, one standard deviation (m/s², every world axis),
    /// and each world axis's ripple gains' error per unit velocity (1/s; not finite: not known,
    /// that axis's correction off).
    pub fn set_bias_reference(&mut self, accelerometer_std: f64, ripple_std: [f64; 3]) {
        for (axis, ripple) in self.axes.iter_mut().zip(ripple_std) {
            axis.set_bias_reference(accelerometer_std, ripple);
        }
    }

    /// The sensors' own lags (s), restored on every world axis without a tool mount while a
    /// contact changes ([`AxisObserver::set_sensor_lags`]); a force-sensor lag of 0 turns it
    /// off.
    pub fn set_sensor_lags(&mut self, force_sensor: f64, accelerometer: f64) {
        for axis in &mut self.axes {
            axis.set_sensor_lags(force_sensor, accelerometer);
        }
    }

    /// The per-axis observers.
    pub fn axes(&self) -> &[AxisObserver; 3] {
        &self.axes
    }

    /// The sensor model.
    pub fn sensors(&self) -> &SensorModel {
        &self.sensors
    }

    /// The online accelerometer channel checks: which channel is excluded, and why.
    pub fn accelerometer_channels(&self) -> &AccelerometerChannels {
        &self.channels
    }

    /// The online force-sensor channel checks: which channel is excluded.
    pub fn force_channels(&self) -> &ForceChannels {
        &self.force_channels
    }

    /// Sets the calibrated scales of the lone-drift test, one per accelerometer in log order
    /// (`model_disagreement_max` of the calibration file; [`AccelerometerChannels`]); `false`
    /// (and nothing set) for a slice of another length.
    pub fn set_lone_drift_scales(&mut self, scales: &[Option<[f64; 3]>]) -> bool {
        self.channels.set_lone_scales(scales)
    }

    /// Makes the lone-drift test record instead of exclude, for every accelerometer: how the
    /// calibration measures that test's scale on its own, healthy log
    /// (`AccelerometerChannels::lone_disagreement_max`).
    pub fn record_lone_disagreement(&mut self) {
        self.channels.record_lone_disagreement();
    }

    /// What the accelerometer channels are checked against before this sample's update: the
    /// robot model's predicted specific force and the force sensor's (`R_WTᵀ (u'_W − F̂⁻_W) / m −
    /// R_WTᵀ g_W`, where the force behaves as predicted), tool frame.
    #[inline]
    fn channel_references(
        &self,
        rot: &Matrix3<f64>,
        force_w: &Vector3<f64>,
        position: &Vector3<f64>,
    ) -> ChannelReferences {
        let g = gravity_world();
        let to_tool = |value_w: Vector3<f64>, variance_w: Vector3<f64>| SpecificForcePrediction {
            value: rot.transpose() * (value_w - g),
            variance: rotate_variance(rot, &variance_w),
        };
        let mut model = Some((Vector3::zeros(), Vector3::zeros()));
        let want_force = self.channels.needs_force_reference();
        let mut force = want_force.then(|| (Vector3::zeros(), Vector3::zeros()));
        for (i, axis) in self.axes.iter().enumerate() {
            match (model.as_mut(), axis.predicted_acceleration()) {
                (Some((v, var)), Some((a, a_var))) => {
                    v[i] = a;
                    var[i] = a_var;
                }
                _ => model = None,
            }
            let reference = if want_force {
                axis.force_reference(force_w[i])
            } else {
                None
            };
            match (force.as_mut(), reference) {
                (Some((v, var)), Some((a, a_var))) => {
                    v[i] = a;
                    var[i] = a_var;
                }
                _ => force = None,
            }
        }
        let model_exact = self.axes.iter().all(|a| a.design().model_holds_in_contact);
        let kinematics = self.channels.needs_kinematics(model_exact);
        ChannelReferences {
            body_rotation: if kinematics || self.channels.needs_body_rotation() {
                self.orientations.motion()
            } else {
                None
            },
            kinematics: kinematics.then_some((*position, *rot)),
            model: model.map(|(v, var)| to_tool(v, var)),
            force: force.map(|(v, var)| to_tool(v, var)),
            model_exact: self.axes.iter().all(|a| a.design().model_holds_in_contact),
            transient: self.axes.iter().any(AxisObserver::in_transient),
        }
    }

    /// Sample period of the axis designs, s.
    pub fn sample_period(&self) -> f64 {
        self.axes[0].design().sample_period
    }

    /// The output of the last update: the estimate with its trust and status flags.
    pub fn output(&self) -> &EstimatorOutput {
        &self.output
    }

    /// Measurement update: the estimate in both frames `(F̂_T, F̂_W)`, N (its trust and status:
    /// [`output`](Self::output), or use [`update_output`](Self::update_output)). The position
    /// reference of `input` is not used here; call [`ForceObserver::propagate`] with the
    /// reference applied from this sample (a controller computes it from this estimate; at the
    /// first sample the observer seats its model at rest on it).
    #[inline]
    pub fn update(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), EstimatorError> {
        let out = self.update_output(input)?;
        Ok((out.force_tool, out.force_world))
    }

    /// [`update`](Self::update) returning the whole [`EstimatorOutput`]: the estimate in both
    /// frames, the trust per world axis and the status flags.
    #[inline]
    pub fn update_output(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<EstimatorOutput, EstimatorError> {
        input.check()?;
        let rot = input.orientation.to_rotation_matrix().into_inner();
        if input.t - self.last_t > self.axes[0].monitor().gap_periods * self.sample_period() {
            self.orientations.clear();
            self.channels.sample_gap();
        }
        self.orientations.push(input.orientation);
        // The accelerometers the channel checks keep, fused; the force as every estimator
        // sees it.
        let g = gravity_world();
        let force_w = rot * self.sensors.force_unbiased(input) + g * self.sensors.mass;
        // A clipped, dead or stuck force channel is not used on any world axis it feeds.
        let force_excluded = self.force_channels.check(input.force);
        let onset = self.force_channels.onset_run();
        for (k, axis) in self.axes.iter_mut().enumerate() {
            let feeds = |i: usize| rot[(k, i)].abs() > 1e-6;
            axis.set_force_excluded((0..3).any(|i| force_excluded[i] && feeds(i)));
            // Found only now: its first repeated samples were used. The force state goes back
            // to its value before them.
            let back = (0..3)
                .filter(|&i| feeds(i))
                .map(|i| onset[i])
                .max()
                .unwrap_or(0);
            if back > 0 {
                let back = (back as usize + 1)
                    .min(self.force_history_len)
                    .min(FORCE_HISTORY);
                if back > 0 {
                    let slot = (self.force_history_len - back) % FORCE_HISTORY;
                    axis.restore_force(self.force_history[slot][k]);
                }
            }
        }
        let references = self.channel_references(&rot, &force_w, input.position);
        let specific =
            self.channels
                .fuse(&self.sensors.fusion, input.accelerometers, &references)?;
        let acc_w = rot * specific + g;
        let mut status = Status::NONE;
        if self.channels.any_excluded() {
            status |= Status::ACCELEROMETER_EXCLUDED;
        }
        if force_excluded.iter().any(|&e| e) {
            status |= Status::FORCE_CHANNEL_EXCLUDED;
        }
        // Fewer accelerometers fused: each world axis's filter runs with the noise of those
        // that are left, `Σ_i R_ki² v_i` against the design's (tool-axis variances `v`).
        let tool_scale = self.channels.variance_scale();
        let design_variance = self.sensors.fusion.fused_variance();
        for (k, axis) in self.axes.iter_mut().enumerate() {
            let scale = if tool_scale == Vector3::repeat(1.0) {
                1.0
            } else {
                let weights =
                    Vector3::from_fn(|i, _| rot[(k, i)] * rot[(k, i)] * design_variance[i]);
                weights.dot(&tool_scale) / weights.sum()
            };
            axis.set_accelerometer_noise_scale(scale);
        }
        let h = self.sample_period();
        let gap = self.axes[0].monitor().gap_periods * h;
        let since = input.t - self.last_t;
        if since > gap {
            status |= Status::SAMPLE_GAP;
            // The samples that did not arrive: each a time update without measurements, the
            // reference continued from the last two propagated (a ramp stays a ramp, a held
            // reference stays held). This sample's reference is not used: `update` does not
            // take it (a C or Python caller may pass anything there).
            let missing = ((since / h).round() as usize)
                .saturating_sub(1)
                .min(MAX_COASTED_SAMPLES);
            let step = self.last_reference - self.previous_reference;
            for j in 1..=missing {
                let r = self.last_reference + step * j as f64;
                for (i, axis) in self.axes.iter_mut().enumerate() {
                    axis.coast(r[i]);
                }
            }
        }
        self.last_t = input.t;
        let mut f_w = Vector3::zeros();
        let mut trust = Vector3::zeros();
        for (i, axis) in self.axes.iter_mut().enumerate() {
            f_w[i] = axis.update(input.position[i], acc_w[i], force_w[i]);
            trust[i] = axis.trust();
            if axis.in_transient() {
                status |= Status::transient(i);
            }
            if axis.trust() < axis.monitor().reduced_trust_below {
                status |= Status::reduced_trust(i);
            }
            if axis.force_gated() {
                status |= Status::FORCE_GATED;
            }
        }
        let slot = self.force_history_len % FORCE_HISTORY;
        for (k, axis) in self.axes.iter().enumerate() {
            self.force_history[slot][k] = axis.state()[FORCE_STATE];
        }
        self.force_history_len += 1;
        Ok(self.set_output(&rot, f_w, trust, status))
    }

    /// Records the output of this sample: the world-frame estimate `f_w` (N) in both frames
    /// (`rot` tool to world), the trust per world axis and the status.
    fn set_output(
        &mut self,
        rot: &Matrix3<f64>,
        f_w: Vector3<f64>,
        trust: Vector3<f64>,
        status: Status,
    ) -> EstimatorOutput {
        self.output = EstimatorOutput {
            force_tool: rot.transpose() * f_w,
            force_world: f_w,
            trust,
            status,
        };
        self.output
    }

    /// Time update with the position reference (world, m) applied over the coming period.
    #[inline]
    pub fn propagate(&mut self, position_ref: &Vector3<f64>) {
        for (i, axis) in self.axes.iter_mut().enumerate() {
            axis.propagate(position_ref[i]);
        }
        self.record_reference(position_ref);
    }

    /// The last two references the model ran on (a gap continues them).
    fn record_reference(&mut self, position_ref: &Vector3<f64>) {
        // Before the second propagation both are this one (a held reference).
        self.previous_reference = if self.propagated == 0 {
            *position_ref
        } else {
            self.last_reference
        };
        self.last_reference = *position_ref;
        self.propagated = self.propagated.saturating_add(1);
    }

    /// A row whose measured signals were not sampled (a resampler interpolated them between two
    /// samples): no measurement update, the model's prediction is the estimate and the model runs
    /// on with the row's reference applied over the coming period, as through a dropped sample.
    /// Only the row's time, orientation and reference are read. Its status carries
    /// [`Status::SAMPLE_GAP`]. Replaces [`step`](Self::step) for that row.
    pub fn coast_output(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<EstimatorOutput, EstimatorError> {
        input.check()?;
        let rot = input.orientation.to_rotation_matrix().into_inner();
        let mut f_w = Vector3::zeros();
        let mut trust = Vector3::zeros();
        let mut status = Status::SAMPLE_GAP;
        self.orientations.push(input.orientation);
        for (i, axis) in self.axes.iter_mut().enumerate() {
            f_w[i] = axis.coast_estimate(input.position_ref[i]);
            trust[i] = axis.trust();
            if axis.in_transient() {
                status |= Status::transient(i);
            }
        }
        // The force history counts measured readings (the force channels' repeat runs are in
        // readings): a coasted row adds none.
        self.record_reference(input.position_ref);
        self.last_t = input.t;
        Ok(self.set_output(&rot, f_w, trust, status))
    }

    /// A row a resampler interpolated between two samples: coasted through
    /// ([`coast_output`](Self::coast_output)) while the model predicts the force (no axis in a
    /// transient), otherwise taken as a measurement ([`step_output`](Self::step_output)): through
    /// a transient the force changes faster than the model predicts, and the interpolation of
    /// the two readings around the row is the best that is known of it.
    pub fn interpolated_output(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<EstimatorOutput, EstimatorError> {
        if self.axes.iter().any(|a| a.in_transient()) {
            self.step_output(input)
        } else {
            self.coast_output(input)
        }
    }

    /// [`update`](Self::update) then [`propagate`](Self::propagate) with the input's reference.
    #[inline]
    pub fn step(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), EstimatorError> {
        let out = self.update(input)?;
        self.propagate(input.position_ref);
        Ok(out)
    }

    /// [`update_output`](Self::update_output) then [`propagate`](Self::propagate) with the
    /// input's reference.
    #[inline]
    pub fn step_output(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<EstimatorOutput, EstimatorError> {
        let out = self.update_output(input)?;
        self.propagate(input.position_ref);
        Ok(out)
    }
}

impl ContactForceEstimator for ForceObserver {
    fn name(&self) -> &'static str {
        "observer"
    }

    fn estimate(&mut self, input: &EstimatorInput<'_>) -> Result<Vector3<f64>, EstimatorError> {
        Ok(self.step(input)?.0)
    }

    fn estimate_interpolated(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<Vector3<f64>, EstimatorError> {
        Ok(self.interpolated_output(input)?.force_tool)
    }

    fn reset(&mut self) {
        for a in &mut self.axes {
            a.reset();
        }
        self.channels.reset();
        self.force_channels.reset();
        self.force_history_len = 0;
        self.last_t = f64::NAN;
        self.last_reference = Vector3::zeros();
        self.previous_reference = Vector3::zeros();
        self.propagated = 0;
        self.output = EstimatorOutput::default();
        self.orientations.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::{AxisObserver, ReadingHistory};
    use crate::observer::design::paper_cell;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// An axis of the paper's cell (an 8 Hz servo, a 13 kg tool, 4 ms).
    fn axis_observer() -> AxisObserver {
        AxisObserver::new(paper_cell::example_design())
    }

    /// The model's force disagreeing with naive-fused by the accelerometers' noise (`m σ_a`,
    /// 0.65 N) and by `offset` (N), in a 0.3 m/s cruise, for 5 s: the bias found per sample.
    fn biases(observer: &mut AxisObserver, offset: f64, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 13.0 * 0.05).unwrap();
        (0..1250)
            .map(|_| observer.model_force_bias(offset + noise.sample(&mut rng), 0.3, true, true))
            .collect()
    }

    #[test]
    fn a_model_force_bias_counts_only_beyond_the_noise_and_the_calibrated_error() {
        let mut observer = axis_observer();
        // Unknown calibrated error: no correction, whatever the disagreement.
        assert!(biases(&mut observer, 2.0, 1).iter().all(|&b| b == 0.0));
        observer.set_bias_reference(0.005, f64::INFINITY);
        assert!(biases(&mut observer, 2.0, 2).iter().all(|&b| b == 0.0));
        // Known (5 mm/s², ripple 0.02 /s): noise alone gives none, or nearly none, on 20 seeds.
        observer.set_bias_reference(0.005, 0.02);
        for seed in 0..20 {
            observer.reset();
            let b = biases(&mut observer, 0.0, seed);
            let rms = (b.iter().map(|b| b * b).sum::<f64>() / b.len() as f64).sqrt();
            assert!(rms < 0.02, "seed {seed}: {rms} N RMS from noise alone");
        }
        // A bias of 0.6 N, five standard deviations of the window mean's noise (0.058 N) and
        // the calibrated error (13 kg × 7.8 mm/s² = 0.10 N) together: found within the
        // window's length and held, counted by `1 − 9 v / μ²` ≈ 0.66 (0.395 N).
        observer.reset();
        let b = biases(&mut observer, 0.6, 3);
        let settled = &b[250..];
        let mean = settled.iter().sum::<f64>() / settled.len() as f64;
        assert!((0.35..=0.44).contains(&mean), "{mean}");
        // Outside steady motion (and through a transient) the window restarts.
        assert_eq!(observer.model_force_bias(0.6, 0.3, false, true), 0.0);
        assert_eq!(observer.force_disagreement, (0.0, 0.0));
        assert_eq!(observer.model_force_bias(0.6, 0.3, true, true), 0.0);
    }

    fn history(values: &[f64]) -> ReadingHistory {
        let mut h = ReadingHistory::default();
        for &v in values {
            h.push(v);
        }
        h
    }

    #[test]
    fn a_ramp_has_its_rate_and_a_step_or_noise_has_none() {
        assert_eq!(history(&[0.0, 1.0, 2.0]).consistent_rate(), None);
        // A ramp of 2 per period (with a little curvature: the smallest difference).
        assert_eq!(history(&[0.0, 2.0, 4.0, 6.5]).consistent_rate(), Some(2.0));
        assert_eq!(history(&[6.0, 4.0, 2.0, 0.0]).consistent_rate(), Some(-2.0));
        // A step of 24 after rest, and one the ramp carries: the step is no rate.
        assert_eq!(history(&[0.0, 0.0, 0.0, 24.0]).consistent_rate(), Some(0.0));
        assert_eq!(
            history(&[0.0, 1.0, 26.0, 27.0]).consistent_rate(),
            Some(1.0)
        );
        // Noise: differences of both signs.
        assert_eq!(history(&[0.3, -0.2, 0.4, 0.1]).consistent_rate(), Some(0.0));
        // A dropped sample: the difference across it is per period.
        let mut h = history(&[0.0, 2.0]);
        h.coasted = 1;
        h.push(6.0);
        h.push(8.0);
        assert_eq!(h.consistent_rate(), Some(2.0));
    }
}
