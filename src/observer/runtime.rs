//! The real-time observer: per-axis steady-state Kalman filters with a contact-transient mode,
//! and the 3D estimator that feeds them from the sensors. `step` does no allocation and no I/O.

use nalgebra::{UnitQuaternion, Vector3};

use super::design::{
    AxisObserverDesign, FORCE_MEASUREMENT, FORCE_STATE, GainSet, MODEL_ORDER, OFFSET_STATE,
    ROBOT_STATES, StateVector,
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
        rot: &nalgebra::Matrix3<f64>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), EstimatorError> {
        let g = gravity_world();
        let acc_w = rot * self.specific_force(input)? + g;
        let force_w = rot * self.force_unbiased(input) + g * self.mass;
        Ok((acc_w, force_w))
    }
}

/// One axis of the observer (world axis), running the steady gains and switching to the
/// transient gains for a while after a force innovation above threshold.
#[derive(Clone, Debug)]
pub struct AxisObserver {
    design: AxisObserverDesign,
    /// A-priori state `s_{k|k-1}`.
    predicted: StateVector,
    /// A-posteriori state `s_{k|k}` of the last step.
    filtered: StateVector,
    transient_left: u32,
    started: bool,
    /// Force-innovation thresholds (N) under the steady and the transient gains, from the design.
    thresholds: (f64, f64),
}

impl AxisObserver {
    /// An observer at rest; it initialises itself from its first sample.
    pub fn new(design: AxisObserverDesign) -> Self {
        let sigma = design.transient_threshold_sigma;
        Self {
            thresholds: (
                sigma * design.steady.force_innovation_std(),
                sigma * design.transient.force_innovation_std(),
            ),
            design,
            predicted: StateVector::zeros(),
            filtered: StateVector::zeros(),
            transient_left: 0,
            started: false,
        }
    }

    /// The design it runs.
    pub fn design(&self) -> &AxisObserverDesign {
        &self.design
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

    /// Whether the last step ran the transient gains.
    pub fn in_transient(&self) -> bool {
        self.transient_left > 0
    }

    /// Forget all state.
    pub fn reset(&mut self) {
        self.started = false;
        self.transient_left = 0;
        self.predicted = StateVector::zeros();
        self.filtered = StateVector::zeros();
    }

    /// Start at rest, consistent with the first sample: model at rest at the measured position,
    /// offset absorbing the model's static error, `F = u' − m â`.
    fn start(&mut self, p: f64, acc: f64, force: f64) {
        let d = &self.design;
        let mut s = StateVector::zeros();
        for i in ROBOT_STATES {
            s[i] = d.rest_state_per_input[i] * p;
        }
        s[FORCE_STATE] = force - d.tool_mass * acc;
        let model_p: f64 = ROBOT_STATES.map(|j| d.c[(0, j)] * s[j]).sum();
        s[OFFSET_STATE] = p - model_p;
        self.predicted = s;
        self.started = true;
    }

    /// Measurement update at one sample: position `p` (m), kinematic acceleration `acc` (m/s²)
    /// and gravity-compensated force `force` (N), all along this world axis. Returns `F̂` (N).
    /// Must be followed by [`AxisObserver::propagate`] with the reference applied from this
    /// sample on.
    #[inline]
    pub fn update(&mut self, p: f64, acc: f64, force: f64) -> f64 {
        if !self.started {
            self.start(p, acc, force);
        }
        let d = &self.design;
        let z = nalgebra::Vector3::new(p, acc, force);
        let innovation = z - d.c * self.predicted;
        // The test compares the innovation with what the gains that made this prediction expect:
        // the transient gains expect larger innovations, so a transient ends once the force is
        // quiet again instead of re-triggering itself.
        let threshold = if self.transient_left > 0 {
            self.thresholds.1
        } else {
            self.thresholds.0
        };
        if innovation[FORCE_MEASUREMENT].abs() > threshold {
            self.transient_left = d.transient_hold_samples.max(1);
        }
        let gains: &GainSet = if self.transient_left > 0 {
            self.transient_left -= 1;
            &d.transient
        } else {
            &d.steady
        };
        self.filtered = self.predicted + gains.gain * innovation;
        self.filtered[FORCE_STATE] + gains.newton_correction * innovation[FORCE_MEASUREMENT]
    }

    /// Time update with the position reference `r` (m) applied over the coming period.
    #[inline]
    pub fn propagate(&mut self, r: f64) {
        let d = &self.design;
        self.predicted = d.a * self.filtered + d.b * r;
    }

    /// [`update`](Self::update) then [`propagate`](Self::propagate).
    #[inline]
    pub fn step(&mut self, r: f64, p: f64, acc: f64, force: f64) -> f64 {
        let f = self.update(p, acc, force);
        self.propagate(r);
        f
    }
}

/// The 3D contact-force observer (SPEC §4): one [`AxisObserver`] per world axis, fed with the
/// reference, the measured position, the fused accelerometers and the force sensor.
#[derive(Clone, Debug)]
pub struct ForceObserver {
    sensors: SensorModel,
    axes: [AxisObserver; 3],
}

impl ForceObserver {
    /// An observer from the sensor model and the three axis designs (world x, y, z).
    pub fn new(sensors: SensorModel, axes: [AxisObserverDesign; 3]) -> Self {
        let [x, y, z] = axes;
        Self {
            sensors,
            axes: [
                AxisObserver::new(x),
                AxisObserver::new(y),
                AxisObserver::new(z),
            ],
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

    /// Sample period of the axis designs, s.
    pub fn sample_period(&self) -> f64 {
        self.axes[0].design().sample_period
    }

    /// Measurement update: the estimate in both frames `(F̂_T, F̂_W)`, N. The position
    /// reference of `input` is not used here; call [`ForceObserver::propagate`] with the
    /// reference applied from this sample (a controller computes it from this estimate).
    #[inline]
    pub fn update(
        &mut self,
        input: &EstimatorInput<'_>,
    ) -> Result<(Vector3<f64>, Vector3<f64>), EstimatorError> {
        input.check()?;
        let rot = input.orientation.to_rotation_matrix().into_inner();
        let (acc_w, force_w) = self.sensors.world_signals_with(input, &rot)?;
        let mut f_w = Vector3::zeros();
        for (i, axis) in self.axes.iter_mut().enumerate() {
            f_w[i] = axis.update(input.position[i], acc_w[i], force_w[i]);
        }
        Ok((rot.transpose() * f_w, f_w))
    }

    /// Time update with the position reference (world, m) applied over the coming period.
    #[inline]
    pub fn propagate(&mut self, position_ref: &Vector3<f64>) {
        for (i, axis) in self.axes.iter_mut().enumerate() {
            axis.propagate(position_ref[i]);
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
}

impl ContactForceEstimator for ForceObserver {
    fn name(&self) -> &'static str {
        "observer"
    }

    fn estimate(&mut self, input: &EstimatorInput<'_>) -> Result<Vector3<f64>, EstimatorError> {
        Ok(self.step(input)?.0)
    }

    fn reset(&mut self) {
        for a in &mut self.axes {
            a.reset();
        }
    }
}
