//! The online check of every accelerometer channel (`docs/observer.md` §8, `docs/reliability.md`):
//! a dead, stuck, saturated, spiking or drifting channel is found and its accelerometer taken out
//! of the fusion on the tool axes that channel feeds, while the other accelerometers carry on.
//!
//! Two tests, each on one channel `(j, a)` (accelerometer `j`, axis `a` of its own frame):
//!
//! - **Repeats.** A healthy channel carries noise: two consecutive readings are equal only by
//!   the chance of its quantisation. That chance `p`, and the chance `q ≥ p` that a repeat
//!   follows a repeat (readings sampled faster than the sensor's bandwidth are correlated), are
//!   learned from the runs the healthy channel completes (one repeat in two samples before any
//!   is seen); a run of `n` equal readings with `p qⁿ⁻¹` below the false-alarm rate's share of
//!   one sample (`repeat_false_alarms_per_hour · h / 3600 s`) is a dead, stuck or saturated
//!   channel. This test needs nothing but the channel.
//! - **Consensus.** With two accelerometers or more, the channel is compared with the fusion of
//!   the other, fully healthy accelerometers, seen in its own frame: the true specific force
//!   cancels, and the difference `e` has the variance `σ²` of the two calibrated noises. A
//!   sample with `|e| > gross_sigma · σ` (a spike, a jump), or a windowed mean square of `e / σ`
//!   above `window_ratio` (a drift, a slow offset), says that one of them is faulty. With three
//!   or more the channel that disagrees most is the faulty one; with two the disagreement is
//!   symmetric and the accelerometer farther from the robot model's predicted acceleration (in
//!   units of its own uncertainty) is blamed.
//! - **Reference.** Where no other healthy accelerometer is left to compare with, a channel
//!   that disagrees grossly with the force sensor's specific force `(u − b − F̂⁻) / m` (the
//!   reading less the predicted contact force; not where the force itself jumps) is excluded.
//! - **Lone drift.** The force sensor's reference cannot show a slow fault of the last
//!   accelerometer: the contact force estimate absorbs it. The robot model's predicted specific
//!   force can: it follows the measured position, which a drifting accelerometer does not move.
//!   A windowed mean of the last accelerometer's difference from it, normalised by the
//!   accelerometer's noise and the prediction's own uncertainty (large through a transient,
//!   where the model does not know the impact), beyond `mean_sigma` of its standard deviations
//!   is a fault (a drift, an offset). A sample beyond `gross_sigma` enters clipped to it (the
//!   first sample of an impact, before the transient widens the prediction). The bar is
//!   raised to `lone_scale_margin` times the largest such mean the calibration log gave (its
//!   `model_disagreement_max`: the model's own error, large where the model misses a mode).
//!   Without that calibrated scale the test runs only where the calibration found the model
//!   exact and decoupled on every axis.
//! - **Kinematic reference.** Where the model cannot judge the last accelerometer (a servo
//!   measured coupled), its mean over a rectangular window is compared with the measured
//!   position's mean acceleration over it (the second differences telescope to the end
//!   velocities), the lag, cruise ripple and lever arm taken out; once it is excluded the
//!   position's recent acceleration stands in for it, as a measurement of its own variance.
//!
//! An excluded channel is readmitted once it has passed its tests for `readmit_s` (its runs of
//! repeats as short as a healthy channel's). A tool axis with no accelerometer left takes the
//! robot model's predicted specific force. The state is allocated when the observer is made;
//! [`AccelerometerChannels::fuse`] does not allocate.

use nalgebra::{Matrix3, Vector3};

use super::monitor::{Consistency, window_weight};
use crate::accel::{AccelError, AccelerometerFusion};

/// Settings of the accelerometer channel checks (choices, not measurements).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChannelSettings {
    /// False alarms of one healthy channel per hour of operation the repeat test allows: a run
    /// of equal readings is a fault once its chance under the learned repeat probability falls
    /// below this rate's share of one sample (`rate · h / 3600 s`), so the alarm rate does not
    /// grow with the sample rate.
    pub repeat_false_alarms_per_hour: f64,
    /// The shortest run of equal readings taken as a fault (samples after the first).
    pub min_repeat_run: u32,
    /// One sample disagreeing with the other accelerometers by more than this many standard
    /// deviations of the difference is a fault (a spike or a jump).
    pub gross_sigma: f64,
    /// A sample disagreeing with the force sensor's reference by more than this many standard
    /// deviations is a fault where no other accelerometer can say which is wrong (wide: the
    /// reference carries the tool's rotation and the sensors' lags).
    pub reference_gross_sigma: f64,
    /// Time constant of the window over the squared normalised disagreement, s.
    pub window_s: f64,
    /// A windowed mean square of the normalised disagreement above this is a fault (a noisy
    /// or erratic channel).
    pub window_ratio: f64,
    /// A windowed mean of the normalised disagreement further from zero than this many of its
    /// own standard deviations is a fault (a drift, an offset).
    pub mean_sigma: f64,
    /// The lone-drift test's bar is at least this many times the accelerometer's calibrated
    /// `model_disagreement_max` (the largest windowed mean of its normalised difference from the
    /// robot model that the healthy calibration log gave).
    pub lone_scale_margin: f64,
    /// Length of the kinematic reference's rectangular window, s: where the robot model's
    /// prediction cannot judge the last accelerometer (a servo measured coupled), its mean over
    /// this window is compared with the measured position's mean acceleration over it.
    pub kinematic_window_s: f64,
    /// An excluded accelerometer channel comes back after passing its tests for this long, s.
    pub readmit_s: f64,
    /// An excluded force channel comes back after passing its repeat test for this long, s:
    /// shorter than an accelerometer's, because while it is out the estimate rests on the motion
    /// (or is held) and a false alarm costs most there; a clipped or stuck channel that repeats
    /// again is excluded again by the same test.
    pub force_readmit_s: f64,
    /// An excluded force channel whose reading moves this many of the force sensor's noise
    /// standard deviations from the value it repeated comes back at once: no stuck or clipped
    /// channel makes such a change (an impact right after a false alarm does), while a clipped
    /// one that only dips off its rail by its noise waits `force_readmit_s`.
    pub force_readmit_jump_sigma: f64,
}

impl Default for ChannelSettings {
    fn default() -> Self {
        Self {
            repeat_false_alarms_per_hour: 9.0,
            min_repeat_run: 3,
            gross_sigma: 12.0,
            reference_gross_sigma: 100.0,
            window_s: 0.05,
            window_ratio: 9.0,
            mean_sigma: 6.0,
            lone_scale_margin: 2.0,
            kinematic_window_s: 0.1,
            readmit_s: 0.1,
            force_readmit_s: 0.02,
            force_readmit_jump_sigma: 10.0,
        }
    }
}

/// Why a channel is excluded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChannelFault {
    /// Equal readings for longer than a healthy channel's quantisation explains (dead, stuck or
    /// saturated).
    Repeats,
    /// It disagrees with the other accelerometers (a spike, a jump or a drift).
    Disagrees,
}

/// The repeat test of one channel: equal consecutive readings, against the chance of them that
/// the channel's quantisation gives while it is healthy (learned). Consecutive readings of a
/// sensor sampled faster than its bandwidth are correlated, so a repeat makes the next one more
/// likely: the test learns both the chance of a repeat and the chance that a repeat follows a
/// repeat, from the runs the healthy channel completes (a run still going on teaches nothing,
/// so a stuck channel cannot teach the test that it is healthy).
#[derive(Clone, Copy, Debug)]
struct Repeats {
    /// The previous reading (`NaN` before the first).
    last: f64,
    /// Consecutive readings equal to their predecessor.
    run: u32,
    /// Samples seen while healthy, the repeats among them (in completed runs), and the
    /// readings that followed a repeat with the repeats among those.
    samples: u32,
    repeats: u32,
    after_repeat: u32,
    repeat_after_repeat: u32,
    /// The shortest run of repeats taken as a fault, from the learned chances.
    limit: u32,
    /// The chance of a run per sample taken as a fault ([`repeat_chance`]).
    chance: f64,
}

/// Weight, in readings, of the prior that a repeat follows a repeat as often as any reading
/// repeats (no correlation) until runs show otherwise.
const REPEAT_PRIOR_READINGS: f64 = 8.0;

impl Repeats {
    /// The test of a channel sampled every `h` (s) that has learned nothing yet (one repeat in
    /// two readings assumed).
    fn unlearned(h: f64, settings: &ChannelSettings) -> Self {
        let chance = repeat_chance(h, settings);
        Self {
            last: f64::NAN,
            run: 0,
            samples: 0,
            repeats: 0,
            after_repeat: 0,
            repeat_after_repeat: 0,
            limit: repeat_limit(0.5, 0.5, chance, settings),
            chance,
        }
    }

    /// Adds one reading; `healthy`: the channel is in use, so its completed runs teach the
    /// healthy repeat chances. Returns whether the run of repeats is a fault.
    fn add(&mut self, value: f64, healthy: bool, settings: &ChannelSettings) -> bool {
        let repeat = value == self.last;
        self.last = value;
        let ended = if repeat { 0 } else { self.run };
        self.run = if repeat { self.run + 1 } else { 0 };
        if healthy {
            // A memory of about 10⁵ samples.
            if self.samples >= 100_000 {
                self.samples /= 2;
                self.repeats /= 2;
                self.after_repeat /= 2;
                self.repeat_after_repeat /= 2;
            }
            self.samples += 1;
            // A run of `r` repeats that ended: `r` repeats, `r` readings after a repeat of which
            // `r − 1` repeated.
            if ended > 0 {
                self.repeats += ended;
                self.after_repeat += ended;
                self.repeat_after_repeat += ended - 1;
            }
            // The limit moves slowly with the counts: recomputed at the end of a run, and every
            // 64 samples (and at every one of the first 64).
            if ended > 0 || self.samples < 64 || self.samples.is_multiple_of(64) {
                let p = (self.repeats as f64 + 1.0) / (self.samples as f64 + 2.0);
                // Quantised noise repeats no less often after a repeat than at any reading
                // (correlation only makes it likelier): `q ≥ p`, so few runs seen never make
                // the test shorter than the uncorrelated one.
                let q = ((self.repeat_after_repeat as f64 + REPEAT_PRIOR_READINGS * p)
                    / (self.after_repeat as f64 + REPEAT_PRIOR_READINGS))
                    .max(p);
                self.limit = repeat_limit(p, q, self.chance, settings);
            }
        }
        self.run >= self.limit
    }

    /// Whether the current run of repeats is one a healthy channel makes (shorter than the
    /// fault's): an excluded channel passes this test once it reads new values again, though
    /// some of them repeat as its quantisation makes them.
    fn passing(&self) -> bool {
        self.run < self.limit
    }
}

/// What is known of one channel.
#[derive(Clone, Copy, Debug)]
struct Channel {
    repeats: Repeats,
    /// Windowed squared normalised disagreement with the other accelerometers.
    window: Consistency,
    /// Windowed mean of the normalised disagreement (`NaN` before the first).
    mean: f64,
    /// This sample's normalised disagreement `e / σ` with the others (`NaN`: not tested).
    z: f64,
    /// This sample's normalised disagreement with the force sensor's reference (`NaN`: none).
    reference_z: f64,
    /// Windowed mean of the normalised difference from the robot model's prediction while no
    /// other accelerometer is healthy (`NaN`: not tested).
    lone_mean: f64,
    /// This sample's normalised difference from the kinematic reference (`NaN`: not tested).
    kinematic_z: f64,
    fault: Option<ChannelFault>,
    /// Consecutive samples an excluded channel has passed its tests.
    clean_run: u32,
}

impl Channel {
    fn new(repeats: Repeats) -> Self {
        Self {
            repeats,
            window: Consistency::default(),
            mean: f64::NAN,
            z: f64::NAN,
            reference_z: f64::NAN,
            lone_mean: f64::NAN,
            kinematic_z: f64::NAN,
            fault: None,
            clean_run: 0,
        }
    }
}

/// The online accelerometer channel checks of one observer, and the fusion of the channels it
/// keeps.
#[derive(Clone, Debug)]
pub struct AccelerometerChannels {
    settings: ChannelSettings,
    /// Per accelerometer: its three channels.
    channels: Vec<[Channel; 3]>,
    /// Per accelerometer: the mounting `R_TA` as a matrix.
    mounting: Vec<Matrix3<f64>>,
    /// Per accelerometer: its calibrated variance per tool axis, (m/s²)², and its inverse.
    variance: Vec<Vector3<f64>>,
    inverse_variance: Vec<Vector3<f64>>,
    /// Per accelerometer: whether its mounting is the identity (no rotation to apply).
    aligned: Vec<bool>,
    /// Per accelerometer: its lever arm from the tool's centre of mass, tool frame, m (the
    /// lone-drift test adds its rotational specific force to the model's prediction).
    lever_arms: Vec<Vector3<f64>>,
    /// Whether any accelerometer has a lever arm.
    has_lever_arm: bool,
    /// The kinematic reference of the lone-drift test where the robot model's does not run.
    kinematic: KinematicWindow,
    /// Per accelerometer: whether no channel of it is excluded (this sample).
    healthy: Vec<bool>,
    /// Per accelerometer and own axis: `1 / σ` of its difference from the others' fusion, for
    /// the healthy set it was made for (`None`: to be made again).
    inverse_sigma: Vec<[f64; 3]>,
    sigma_for: Option<u64>,
    /// Per accelerometer: whether each tool axis may use it (no excluded channel feeds that axis).
    usable: Vec<[bool; 3]>,
    /// This sample's specific force of each accelerometer, tool frame, m/s² (scratch).
    specific: Vec<Vector3<f64>>,
    /// Per accelerometer: the windowed mean of its difference from the blame reference, tool
    /// frame, m/s² (a slow fault is told apart on it, not on one noisy sample).
    residual_mean: Vec<Vector3<f64>>,
    /// The fused variance of the accelerometers kept over that of all of them, per tool axis
    /// (1: all kept; `IMPUTED_SCALE`: none left, the model's prediction stands in).
    variance_scale: Vector3<f64>,
    /// Window weight per sample.
    alpha: f64,
    /// Standard deviation of the windowed mean of independent unit-variance samples,
    /// `√(α / (2 − α))`.
    mean_std: f64,
    /// Samples an excluded channel must pass before it comes back.
    readmit_samples: u32,
    /// The repeat test before it has learned anything (what a reset starts from).
    unlearned: Repeats,
    /// Per accelerometer: the calibrated scale of the lone-drift test per own axis (the largest
    /// windowed mean of its normalised difference from the model over the calibration log);
    /// `None`: not calibrated.
    lone_scale: Vec<Option<[f64; 3]>>,
    /// Whether the lone-drift test records (every accelerometer, however many are healthy,
    /// never excluding) instead of testing: how the calibration measures its scale.
    recording: bool,
    /// Per accelerometer: the largest `|windowed mean|` of the lone-drift test so far, per own
    /// axis.
    lone_max: Vec<[f64; 3]>,
    /// Channels the lone-drift test has excluded since the start.
    lone_exclusions: u64,
    /// Whether the lone-drift test ran at the last sample (its windows then hold values).
    lone_active: bool,
}

/// The accelerometer noise scale of a tool axis with no accelerometer left: the model's own
/// prediction stands in for the measurement, which then carries no information.
pub const IMPUTED_SCALE: f64 = 1e6;

/// A specific force the accelerometers are compared with, tool frame: value (m/s²) and variance
/// per tool axis ((m/s²)²).
#[derive(Clone, Copy, Debug)]
pub struct SpecificForcePrediction {
    pub value: Vector3<f64>,
    pub variance: Vector3<f64>,
}

/// What the accelerometers are checked against and replaced by, made by the observer before
/// its update.
#[derive(Clone, Copy, Debug, Default)]
pub struct ChannelReferences {
    /// The robot model's predicted specific force: it stands in on a tool axis with no
    /// accelerometer left (none before the first sample).
    pub model: Option<SpecificForcePrediction>,
    /// The force sensor's: `(u − b − F̂⁻) / m`, the reading less the predicted contact force,
    /// which in free motion and in steady contact is the tool's specific force whatever the
    /// robot does. None where the force changes unexpectedly (an impact, a spike) or in a
    /// transient.
    pub force: Option<SpecificForcePrediction>,
    /// Whether the robot model is exact and decoupled on every axis (calibrated:
    /// [`AxisObserverDesign::model_holds_in_contact`](super::AxisObserverDesign)), so that its
    /// prediction can judge the last accelerometer (without a calibrated scale the lone-drift
    /// test runs only then).
    pub model_exact: bool,
    /// Whether any axis runs a transient: the model's prediction does not know the impact, so
    /// a channel the lone-drift test excluded is not readmitted then.
    pub transient: bool,
    /// The tool's body angular velocity (rad/s) and acceleration (rad/s²), tool frame, from the
    /// measured orientations, where [`AccelerometerChannels::needs_body_rotation`] asks for
    /// them: an accelerometer at lever arm `r` reads `α × r + ω × (ω × r)` beyond the model's
    /// prediction.
    pub body_rotation: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The measured position (world, m) and orientation `R_WT` of this sample, where
    /// [`AccelerometerChannels::needs_kinematics`] asks for them: the lone-drift test's
    /// kinematic reference.
    pub kinematics: Option<(Vector3<f64>, Matrix3<f64>)>,
}

/// What an accelerometer at lever arm `r` reads beyond the centre of mass's specific force,
/// `α × r + ω × (ω × r)` (tool frame, m/s²; `body_rotation` = `(ω, α)`, zero where unknown).
#[inline]
fn rotational_specific_force(
    body_rotation: Option<(Vector3<f64>, Vector3<f64>)>,
    r: &Vector3<f64>,
) -> Vector3<f64> {
    body_rotation.map_or_else(Vector3::zeros, |(omega, alpha)| {
        alpha.cross(r) + omega.cross(&omega.cross(r))
    })
}

/// The lone-drift test's kinematic reference: over a rectangular window of `N` samples, the
/// mean of each accelerometer's reading in the world frame (`R_WT f + g`, its rotational part
/// taken out) against the mean acceleration of the measured position, which the second
/// differences give exactly: `(v_k − v_{k−N}) / (N h)`, `v_k = (p_k − p_{k−1}) / h`. It needs no
/// robot model, so it judges the last accelerometer on a servo the per-axis model does not
/// predict (coupled). The rings are allocated when the observer is made.
#[derive(Clone, Debug)]
struct KinematicWindow {
    /// Window length `N`, samples, and the sample period `h`, s.
    len: usize,
    h: f64,
    /// The last `N + 3` positions (world, m), a ring; positions pushed since the last reset.
    positions: Vec<Vector3<f64>>,
    pushed: usize,
    /// Per accelerometer: the last `N` world readings (m/s²), a ring, and their sum.
    readings: Vec<Vec<Vector3<f64>>>,
    sums: Vec<Vector3<f64>>,
    /// Consecutive samples without a transient or a turn since the last reset.
    quiet: usize,
    /// Variance of one measured position coordinate per world axis, m².
    position_variance: Vector3<f64>,
    /// The accelerometers' calibrated lag, s (the mean of the axes').
    lag: f64,
    /// Per world axis, what the accelerometers sample beyond the position's acceleration per
    /// unit of velocity while cruising (the held reference's ripple and the calibrated ripple
    /// gain), 1/s.
    ripple: Vector3<f64>,
    /// Samples of the recent acceleration that stands in for an excluded last accelerometer.
    stand_in_samples: usize,
}

/// Window of the measured position's recent acceleration that stands in for an excluded last
/// accelerometer where the model's prediction cannot, s (0.025 m/s² of noise at 1 µm, 4 ms:
/// 10 ms late).
const STAND_IN_WINDOW_S: f64 = 0.02;

/// The kinematic reference's allowance for an error of the accelerometers' calibrated lag, s.
const LAG_UNCERTAINTY_S: f64 = 1e-3;

/// Positions the kinematic window keeps beyond its `N` samples: the second difference at its
/// far end reaches `N + 2` samples back.
const POSITION_MARGIN: usize = 3;

/// The kinematic reference judges only while the tool turns slower than this (rad/s) and its
/// turn accelerates less than this (rad/s²): the lever arms are measured from the centre of
/// mass, the position at the tool-frame origin.
const KINEMATIC_MAX_RATE_RAD_PER_S: f64 = 0.05;
const KINEMATIC_MAX_ANGULAR_ACCELERATION_RAD_PER_S2: f64 = 0.5;

impl KinematicWindow {
    fn new(accelerometers: usize, h: f64, window_s: f64) -> Self {
        let len = ((window_s / h).round() as usize).max(2);
        Self {
            len,
            h,
            positions: vec![Vector3::zeros(); len + POSITION_MARGIN],
            pushed: 0,
            readings: vec![vec![Vector3::zeros(); len]; accelerometers],
            sums: vec![Vector3::zeros(); accelerometers],
            quiet: 0,
            position_variance: Vector3::zeros(),
            lag: 0.0,
            ripple: Vector3::zeros(),
            stand_in_samples: ((STAND_IN_WINDOW_S / h).round() as usize).max(2),
        }
    }

    fn reset(&mut self) {
        self.pushed = 0;
        self.quiet = 0;
        for s in &mut self.sums {
            *s = Vector3::zeros();
        }
    }

    /// The position `back` samples before the last pushed.
    fn position(&self, back: usize) -> &Vector3<f64> {
        &self.positions[(self.pushed - 1 - back) % (self.len + POSITION_MARGIN)]
    }

    /// Whether the window is full of quiet samples.
    fn ready(&self) -> bool {
        self.pushed >= self.len + POSITION_MARGIN && self.quiet >= self.len + POSITION_MARGIN
    }

    /// The velocity between the positions `back + 1` and `back` samples before the last (m/s).
    fn velocity(&self, back: usize) -> Vector3<f64> {
        (self.position(back) - self.position(back + 1)) / self.h
    }

    /// The second difference centred `back + 1` samples before the last (m/s²).
    fn second_difference(&self, back: usize) -> Vector3<f64> {
        (self.velocity(back) - self.velocity(back + 1)) / self.h
    }

    /// Variance per world axis of a mean acceleration over `samples` from the positions (two
    /// end velocities, each of two positions), (m/s²)².
    fn differencing_variance(&self, samples: usize) -> Vector3<f64> {
        let t = samples as f64 * self.h;
        self.position_variance * (4.0 / (t * t * self.h * self.h))
    }

    /// The measured position's mean acceleration over the `N` samples before the last one
    /// (world, m/s²), as the accelerometers see it through their lag.
    fn mean_acceleration(&self) -> Vector3<f64> {
        let t = self.len as f64 * self.h;
        // The second differences at samples k−1 … k−N telescope to the velocities at the ends.
        let mean = (self.velocity(0) - self.velocity(self.len)) / t;
        // A lag τ shifts the window: mean a(t − τ) = mean a − τ (a_end − a_start) / (N h); the
        // sampled ripple adds γ v (the window's mean velocity).
        let velocity = (self.position(0) - self.position(self.len)) / t;
        mean - (self.second_difference(1) - self.second_difference(self.len)) * (self.lag / t)
            + self.ripple.component_mul(&velocity)
    }

    /// What stands in for an excluded last accelerometer: the measured position's mean
    /// acceleration over the last `stand_in_samples` (`m h / 2` late) as a specific force, tool
    /// frame (`rot` = `R_WT`), with its variance; `None` until `m + 2` positions since the last
    /// reset.
    fn recent_specific_force(&self, rot: &Matrix3<f64>) -> Option<SpecificForcePrediction> {
        let m = self.stand_in_samples;
        if self.pushed < m + 2 || m + 1 >= self.len + POSITION_MARGIN {
            return None;
        }
        let a = (self.velocity(0) - self.velocity(m)) / (m as f64 * self.h);
        Some(SpecificForcePrediction {
            value: rot.transpose() * (a - crate::frames::gravity_world()),
            variance: rotate_variance(&rot.transpose(), &self.differencing_variance(m)),
        })
    }

    /// Variance of [`mean_acceleration`](Self::mean_acceleration) per world axis, (m/s²)²: the
    /// positions' differencing noise and the lag's uncertainty (`τ + 1 ms`: a lag the
    /// calibration fitted on a model that does not hold may be anything of that order) on the
    /// window's change of acceleration, which makes an impact's windows wide instead of
    /// excluded.
    fn mean_acceleration_variance(&self) -> Vector3<f64> {
        let t = self.len as f64 * self.h;
        let change = (self.second_difference(1) - self.second_difference(self.len))
            * ((self.lag + LAG_UNCERTAINTY_S) / t);
        self.differencing_variance(self.len) + change.component_mul(&change)
    }
}

impl AccelerometerChannels {
    /// The checks for the accelerometers of `fusion` at sample period `h` (s).
    pub fn new(fusion: &AccelerometerFusion, h: f64, settings: ChannelSettings) -> Self {
        let n = fusion.accelerometers().len();
        let fused = fusion.fused_variance();
        let variance: Vec<Vector3<f64>> = fusion
            .weights()
            .iter()
            .map(|w| Vector3::from_fn(|i, _| fused[i] / w[i]))
            .collect();
        let mounting = fusion
            .accelerometers()
            .iter()
            .map(|a| a.mounting().to_rotation_matrix().into_inner())
            .collect();
        let unlearned = Repeats::unlearned(h, &settings);
        let alpha = window_weight(h, settings.window_s);
        let readmit_samples = readmit_samples(h, settings.readmit_s);
        let inverse_variance = variance.iter().map(|v| v.map(|x| 1.0 / x)).collect();
        let aligned = fusion
            .accelerometers()
            .iter()
            .map(|a| a.mounting().angle() == 0.0)
            .collect();
        let lever_arms: Vec<Vector3<f64>> = fusion
            .accelerometers()
            .iter()
            .map(|a| a.lever_arm())
            .collect();
        let has_lever_arm = lever_arms.iter().any(|r| *r != Vector3::zeros());
        let kinematic = KinematicWindow::new(n, h, settings.kinematic_window_s);
        Self {
            kinematic,
            channels: vec![[Channel::new(unlearned); 3]; n],
            mounting,
            lever_arms,
            has_lever_arm,
            inverse_variance,
            aligned,
            healthy: vec![true; n],
            inverse_sigma: vec![[0.0; 3]; n],
            sigma_for: None,
            variance,
            usable: vec![[true; 3]; n],
            specific: vec![Vector3::zeros(); n],
            residual_mean: vec![Vector3::zeros(); n],
            variance_scale: Vector3::repeat(1.0),
            mean_std: (alpha / (2.0 - alpha)).sqrt(),
            alpha,
            readmit_samples,
            unlearned,
            settings,
            lone_scale: vec![None; n],
            recording: false,
            lone_max: vec![[0.0; 3]; n],
            lone_exclusions: 0,
            lone_active: true,
        }
    }

    /// Sets the calibrated scales of the lone-drift test, one per accelerometer in log order
    /// (`None`: not calibrated; then the test runs only on an exact, decoupled model). A slice
    /// of another length leaves the scales as they are and returns `false`.
    pub fn set_lone_scales(&mut self, scales: &[Option<[f64; 3]>]) -> bool {
        if scales.len() != self.lone_scale.len() {
            return false;
        }
        self.lone_scale.copy_from_slice(scales);
        true
    }

    /// Makes the lone-drift test record the largest windowed mean of every accelerometer
    /// ([`Self::lone_disagreement_max`]) instead of excluding, however many are healthy: how
    /// the calibration measures the scale of that test on a healthy log. With two or more
    /// accelerometers the model's prediction is then informed by all of them, so each one's
    /// recorded difference is at least what it shows once it is left alone.
    pub fn record_lone_disagreement(&mut self) {
        self.recording = true;
    }

    /// The largest `|windowed mean|` of the lone-drift test so far of accelerometer `index`,
    /// per own axis, in standard deviations of the windowed mean's one-sample difference.
    pub fn lone_disagreement_max(&self, index: usize) -> Option<[f64; 3]> {
        self.lone_max.get(index).copied()
    }

    /// How many times the lone-drift test has excluded a channel since the start.
    pub fn lone_exclusions(&self) -> u64 {
        self.lone_exclusions
    }

    /// The settings.
    pub fn settings(&self) -> &ChannelSettings {
        &self.settings
    }

    /// Why channel `axis` (0 = x, 1 = y, 2 = z of its own frame) of accelerometer `index` (from
    /// 0, log order) is excluded at the last sample; `None`: it is used.
    pub fn fault(&self, index: usize, axis: usize) -> Option<ChannelFault> {
        self.channels.get(index).and_then(|c| c[axis].fault)
    }

    /// The fused variance of the accelerometers kept at the last sample over that of all of
    /// them, per tool axis (1 where every accelerometer is used; [`IMPUTED_SCALE`] where none is
    /// left and the robot model's prediction stands in).
    pub fn variance_scale(&self) -> Vector3<f64> {
        self.variance_scale
    }

    /// The last sample's normalised disagreements of channel `axis` of accelerometer `index`:
    /// with the other accelerometers and with the force sensor's reference, in standard
    /// deviations (`NaN` where not tested).
    pub fn disagreement(&self, index: usize, axis: usize) -> (f64, f64) {
        self.channels
            .get(index)
            .map_or((f64::NAN, f64::NAN), |c| (c[axis].z, c[axis].reference_z))
    }

    /// Whether the next sample's checks use the force sensor's reference: only for the last
    /// healthy accelerometer, or to readmit an excluded channel (it costs a little, so the
    /// observer makes it only then).
    pub fn needs_force_reference(&self) -> bool {
        self.channels.len() <= 1 || self.any_excluded()
    }

    /// Whether the lone-drift test will run at this sample with an accelerometer off the
    /// centre of mass: it then needs [`ChannelReferences::body_rotation`].
    #[inline]
    pub fn needs_body_rotation(&self) -> bool {
        // Healthy as of the last sample's checks: an exclusion found at this sample lets the
        // test run one sample without the rotational term.
        self.has_lever_arm && (self.recording || self.healthy.iter().filter(|&&h| h).count() < 2)
    }

    /// Whether the lone-drift test's kinematic reference wants this sample's position and
    /// orientation ([`ChannelReferences::kinematics`]): where some accelerometer has no
    /// model-based lone-drift test.
    #[inline]
    pub fn needs_kinematics(&self, model_exact: bool) -> bool {
        self.kinematic.position_variance != Vector3::zeros()
            && (0..self.channels.len()).any(|j| self.lone_bar(j, model_exact).is_none())
    }

    /// The measured position's noise (variance per world axis, m²) and the accelerometers'
    /// calibrated lag (s) for the kinematic reference; without them (zero variance) it does
    /// not run.
    pub fn set_kinematics(
        &mut self,
        position_variance: Vector3<f64>,
        lag: f64,
        ripple: Vector3<f64>,
    ) {
        self.kinematic.position_variance = position_variance;
        self.kinematic.lag = lag;
        self.kinematic.ripple = ripple;
    }

    /// Whether any channel is excluded at the last sample.
    pub fn any_excluded(&self) -> bool {
        self.channels
            .iter()
            .any(|c| c.iter().any(|ch| ch.fault.is_some()))
    }

    /// Forget everything learned (a fresh start).
    pub fn reset(&mut self) {
        for c in &mut self.channels {
            *c = [Channel::new(self.unlearned); 3];
        }
        for u in &mut self.usable {
            *u = [true; 3];
        }
        self.variance_scale = Vector3::repeat(1.0);
        for m in &mut self.residual_mean {
            *m = Vector3::zeros();
        }
        self.kinematic.reset();
    }

    /// A gap in the samples: the kinematic reference starts its window again.
    pub fn sample_gap(&mut self) {
        self.kinematic.reset();
    }

    /// Checks this sample's readings `volts` (V, log order) and fuses the accelerometers it
    /// keeps: the specific force, tool frame, m/s². Allocation-free.
    pub fn fuse(
        &mut self,
        fusion: &AccelerometerFusion,
        volts: &[Vector3<f64>],
        references: &ChannelReferences,
    ) -> Result<Vector3<f64>, AccelError> {
        let n = fusion.accelerometers().len();
        if volts.len() != n {
            return Err(AccelError::CountMismatch {
                expected: n,
                found: volts.len(),
            });
        }
        for (j, (acc, v)) in fusion.accelerometers().iter().zip(volts).enumerate() {
            self.specific[j] = acc.specific_force_tool(v);
        }
        self.check_repeats(volts);
        self.check_reference(references.force.as_ref());
        if let Some((p, _)) = &references.kinematics {
            // A turn or an unknown rotation spoils the window (the centre of mass's offset from
            // the tool-frame origin is not in the comparison).
            let quiet = references.body_rotation.is_some_and(|(w, a)| {
                w.norm() <= KINEMATIC_MAX_RATE_RAD_PER_S
                    && a.norm() <= KINEMATIC_MAX_ANGULAR_ACCELERATION_RAD_PER_S2
            });
            let k = &mut self.kinematic;
            let slot = k.pushed % (k.len + POSITION_MARGIN);
            k.positions[slot] = *p;
            k.pushed += 1;
            k.quiet = if quiet { k.quiet + 1 } else { 0 };
        }
        self.check_lone_drift(
            references.model.as_ref(),
            references.model_exact,
            references.body_rotation,
            references.kinematics.as_ref(),
        );
        if let Some((_, rot)) = &references.kinematics {
            self.push_readings(rot, references.body_rotation);
        }
        if n >= 2 {
            // The robot model's prediction decides between two that disagree: it follows the
            // measured position, so a slow fault does not drag it along (the force sensor's
            // reference does: the contact force estimate absorbs a slow error of the fused
            // accelerometers).
            let blame = references.model.as_ref().or(references.force.as_ref());
            self.check_consensus(fusion, blame);
        }
        self.readmit(references);
        self.update_usable();
        // Where the model's prediction cannot judge the accelerometers it does not stand in
        // for them either: the measured position's recent acceleration does.
        let stand_in = references.kinematics.as_ref().and_then(|(_, rot)| {
            let untrusted = (0..self.channels.len())
                .any(|j| self.lone_bar(j, references.model_exact).is_none());
            untrusted
                .then(|| self.kinematic.recent_specific_force(rot))
                .flatten()
        });
        let measured = stand_in.is_some();
        let prediction = stand_in.as_ref().or(references.model.as_ref());
        Ok(self.fused(fusion, prediction, measured))
    }

    /// The repeat test of every channel.
    fn check_repeats(&mut self, volts: &[Vector3<f64>]) {
        let settings = self.settings;
        for (channels, v) in self.channels.iter_mut().zip(volts) {
            for (a, ch) in channels.iter_mut().enumerate() {
                let healthy = ch.fault.is_none();
                if ch.repeats.add(v[a], healthy, &settings) && healthy {
                    ch.fault = Some(ChannelFault::Repeats);
                    ch.clean_run = 0;
                }
            }
        }
    }

    /// The reference test: each channel against the force sensor's specific force. It excludes
    /// a channel on its own only where no other healthy accelerometer can be compared with
    /// (with two or more, a gross disagreement must show in the consensus too: the reference
    /// could be the one that is wrong).
    fn check_reference(&mut self, reference: Option<&SpecificForcePrediction>) {
        let healthy = self
            .channels
            .iter()
            .filter(|c| c.iter().all(|ch| ch.fault.is_none()))
            .count();
        let any_excluded = healthy < self.channels.len();
        for (j, channels) in self.channels.iter_mut().enumerate() {
            // Needed only to decide for the last healthy accelerometer, or to readmit one.
            let needed = healthy <= 1 || any_excluded;
            let Some(reference) = reference.filter(|_| needed) else {
                for ch in channels.iter_mut() {
                    ch.reference_z = f64::NAN;
                }
                continue;
            };
            let r = &self.mounting[j];
            let e = r.transpose() * (self.specific[j] - reference.value);
            let own = rotate_variance(r, &self.variance[j]);
            let seen = rotate_variance(r, &reference.variance);
            let lone = healthy <= 1;
            for (a, ch) in channels.iter_mut().enumerate() {
                let z = e[a] / (own[a] + seen[a]).sqrt();
                ch.reference_z = z;
                if lone && ch.fault.is_none() && z.abs() > self.settings.reference_gross_sigma {
                    ch.fault = Some(ChannelFault::Disagrees);
                    ch.clean_run = 0;
                }
            }
        }
    }

    /// The lone-drift test: where at most one accelerometer is healthy, its channels (and those
    /// of excluded accelerometers, to readmit them) against the robot model's predicted specific
    /// force; it excludes a healthy channel whose windowed mean drifts beyond `mean_sigma` of
    /// its standard deviations.
    fn check_lone_drift(
        &mut self,
        model: Option<&SpecificForcePrediction>,
        model_exact: bool,
        body_rotation: Option<(Vector3<f64>, Vector3<f64>)>,
        kinematics: Option<&(Vector3<f64>, Matrix3<f64>)>,
    ) {
        let healthy = self
            .channels
            .iter()
            .filter(|c| c.iter().all(|ch| ch.fault.is_none()))
            .count();
        let recording = self.recording;
        if healthy >= 2 && !recording {
            // The usual case: the consensus judges; nothing to keep.
            if self.lone_active {
                for ch in self.channels.iter_mut().flatten() {
                    ch.lone_mean = f64::NAN;
                }
                self.lone_active = false;
            }
            return;
        }
        self.lone_active = true;
        self.check_lone_channels(model, model_exact, body_rotation, kinematics);
    }

    /// [`Self::check_lone_drift`] where it runs (at most one healthy accelerometer, or
    /// recording).
    #[cold]
    #[inline(never)]
    fn check_lone_channels(
        &mut self,
        model: Option<&SpecificForcePrediction>,
        model_exact: bool,
        body_rotation: Option<(Vector3<f64>, Vector3<f64>)>,
        kinematics: Option<&(Vector3<f64>, Matrix3<f64>)>,
    ) {
        let recording = self.recording;
        for j in 0..self.channels.len() {
            let bar = self.lone_bar(j, model_exact);
            let limit = match bar {
                Some(limit) => limit,
                None if recording => [f64::INFINITY; 3],
                None => {
                    for ch in self.channels[j].iter_mut() {
                        ch.lone_mean = f64::NAN;
                    }
                    if let Some((_, rot)) = kinematics {
                        self.check_kinematic(j, rot);
                    }
                    continue;
                }
            };
            let channels = &mut self.channels[j];
            let Some(model) = model else {
                continue;
            };
            // What this accelerometer reads beyond the centre of mass's specific force.
            let rotational = rotational_specific_force(body_rotation, &self.lever_arms[j]);
            let r = &self.mounting[j];
            let e = r.transpose() * (self.specific[j] - model.value - rotational);
            let own = rotate_variance(r, &self.variance[j]);
            let seen = rotate_variance(r, &model.variance);
            for (a, ch) in channels.iter_mut().enumerate() {
                let z = e[a] / (own[a] + seen[a]).sqrt();
                // From zero, as the consensus window: one sample is not a windowed mean. A gross
                // sample enters clipped to `gross_sigma` (one impact sample moves the mean by
                // at most `α·gross_sigma`; a large lasting difference still drives it out).
                let mean = if ch.lone_mean.is_nan() {
                    0.0
                } else {
                    ch.lone_mean
                };
                let gross = self.settings.gross_sigma;
                ch.lone_mean = mean + self.alpha * (z.clamp(-gross, gross) - mean);
                if recording {
                    let m = &mut self.lone_max[j][a];
                    *m = m.max(ch.lone_mean.abs());
                } else if ch.fault.is_none() && ch.lone_mean.abs() > limit[a] {
                    ch.fault = Some(ChannelFault::Disagrees);
                    ch.clean_run = 0;
                    self.lone_exclusions += 1;
                }
            }
        }
    }

    /// The kinematic reference's test of accelerometer `j` (no model-based test for it): over
    /// the window of the `N` samples before this one, its mean world reading against the
    /// measured position's mean acceleration, in its own axes, beyond `mean_sigma` standard
    /// deviations of the difference (the window mean of its noise and the position's
    /// differencing noise) is a fault. `rot` = `R_WT` of this sample.
    fn check_kinematic(&mut self, j: usize, rot: &Matrix3<f64>) {
        let k = &self.kinematic;
        if !k.ready() {
            for ch in self.channels[j].iter_mut() {
                ch.kinematic_z = f64::NAN;
            }
            return;
        }
        let n = k.len as f64;
        let difference = k.sums[j] / n - k.mean_acceleration();
        let to_own = self.mounting[j].transpose() * rot.transpose();
        let e = to_own * difference;
        // The accelerometer's variance (tool frame) to its own frame, per window; the
        // position's (world) likewise.
        let own = rotate_variance(&self.mounting[j], &self.variance[j]) / n;
        let seen = rotate_variance(&to_own.transpose(), &k.mean_acceleration_variance());
        let bar = self.settings.mean_sigma;
        for (a, ch) in self.channels[j].iter_mut().enumerate() {
            let z = e[a] / (own[a] + seen[a]).sqrt();
            ch.kinematic_z = z;
            if ch.fault.is_none() && z.abs() > bar {
                ch.fault = Some(ChannelFault::Disagrees);
                ch.clean_run = 0;
                self.lone_exclusions += 1;
            }
        }
    }

    /// This sample's world readings into the kinematic reference's window.
    fn push_readings(
        &mut self,
        rot: &Matrix3<f64>,
        body_rotation: Option<(Vector3<f64>, Vector3<f64>)>,
    ) {
        let g = crate::frames::gravity_world();
        let k = &mut self.kinematic;
        let slot = (k.pushed - 1) % k.len;
        let full = k.pushed > k.len;
        for (j, f) in self.specific.iter().enumerate() {
            let rotational = rotational_specific_force(body_rotation, &self.lever_arms[j]);
            let y = rot * (f - rotational) + g;
            if full {
                k.sums[j] -= k.readings[j][slot];
            }
            k.readings[j][slot] = y;
            k.sums[j] += y;
        }
    }

    /// The lone-drift test's bar per own axis of accelerometer `j`: the white-noise bar
    /// (`mean_sigma` standard deviations of the windowed mean) raised to `lone_scale_margin`
    /// times its calibrated scale; without a scale the white-noise bar where the model is exact
    /// and decoupled, and `None` (no test) elsewhere.
    fn lone_bar(&self, j: usize, model_exact: bool) -> Option<[f64; 3]> {
        let white = self.settings.mean_sigma * self.mean_std;
        let margin = self.settings.lone_scale_margin;
        match self.lone_scale[j] {
            Some(scale) => Some(scale.map(|s| white.max(margin * s))),
            None => model_exact.then_some([white; 3]),
        }
    }

    /// The consensus test: each channel against the fusion of the other fully healthy
    /// accelerometers; at most one new exclusion per sample.
    fn check_consensus(
        &mut self,
        fusion: &AccelerometerFusion,
        blame: Option<&SpecificForcePrediction>,
    ) {
        let n = self.channels.len();
        if let Some(p) = blame {
            for (m, f) in self.residual_mean.iter_mut().zip(&self.specific) {
                *m += (f - p.value - *m) * self.alpha;
            }
        }
        // Which accelerometers are healthy, as a bit set (the σ below are made once per set).
        let mut set = 0u64;
        for (j, c) in self.channels.iter().enumerate() {
            self.healthy[j] = c.iter().all(|ch| ch.fault.is_none());
            if self.healthy[j] && j < 64 {
                set |= 1 << j;
            }
        }
        let active = self.healthy.iter().filter(|&&h| h).count();
        // The healthy accelerometers' weighted sums; each one's "others" are these without it.
        let weights = fusion.weights();
        let mut sum_w = Vector3::zeros();
        let mut sum_wf = Vector3::zeros();
        let mut sum_inverse = Vector3::zeros();
        for k in (0..n).filter(|&k| self.healthy[k]) {
            sum_w += weights[k];
            sum_wf += self.specific[k].component_mul(&weights[k]);
            sum_inverse += self.inverse_variance[k];
        }
        let remake = self.sigma_for != Some(set) || n > 64;
        // The worst failing channel of a healthy accelerometer: (accelerometer, axis, score,
        // whether one sample failed grossly).
        let mut worst: Option<(usize, usize, f64, bool)> = None;
        for (j, w_j) in weights.iter().enumerate() {
            let is_healthy = self.healthy[j];
            // The others' fusion, tool frame, and its variance.
            let (weight, sum, inverse) = if is_healthy {
                (
                    sum_w - w_j,
                    sum_wf - self.specific[j].component_mul(w_j),
                    sum_inverse - self.inverse_variance[j],
                )
            } else {
                (sum_w, sum_wf, sum_inverse)
            };
            if weight.iter().any(|&w| w <= 1e-12) {
                for ch in &mut self.channels[j] {
                    ch.z = f64::NAN;
                    ch.mean = f64::NAN;
                    ch.window.reset();
                }
                continue;
            }
            let others = sum.component_div(&weight);
            let r = &self.mounting[j];
            let (own, seen) = if self.aligned[j] {
                (self.specific[j], others)
            } else {
                (r.transpose() * self.specific[j], r.transpose() * others)
            };
            if remake {
                let others_variance = inverse.map(|x| 1.0 / x);
                let own_var = rotate_variance(r, &self.variance[j]);
                let seen_var = rotate_variance(r, &others_variance);
                for a in 0..3 {
                    self.inverse_sigma[j][a] = 1.0 / (own_var[a] + seen_var[a]).sqrt();
                }
            }
            for a in 0..3 {
                let z = (own[a] - seen[a]) * self.inverse_sigma[j][a];
                let ch = &mut self.channels[j][a];
                ch.z = z;
                // A gross sample is judged on its own: it does not enter the windows, which
                // would otherwise keep a channel out long after a one-sample spike.
                if z.abs() <= self.settings.gross_sigma {
                    ch.window.add(z, 1.0, self.alpha);
                    ch.mean = if ch.mean.is_nan() {
                        0.0
                    } else {
                        ch.mean + self.alpha * (z - ch.mean)
                    };
                }
                let drift = ch.mean.abs() / (self.settings.mean_sigma * self.mean_std);
                let score = if z.abs() > self.settings.gross_sigma {
                    z.abs() / self.settings.gross_sigma
                } else if ch.window.ratio() > self.settings.window_ratio {
                    ch.window.ratio() / self.settings.window_ratio
                } else if drift > 1.0 {
                    drift
                } else {
                    0.0
                };
                let gross = z.abs() > self.settings.gross_sigma;
                if is_healthy && score > 0.0 && worst.is_none_or(|(_, _, s, _)| score > s) {
                    worst = Some((j, a, score, gross));
                }
            }
        }
        if remake {
            self.sigma_for = Some(set);
        }
        let Some((j, a, _, gross)) = worst else {
            return;
        };
        let blamed = if active >= 3 {
            Some(j)
        } else {
            // Two disagree: the one the reference explains less is blamed.
            blame.and_then(|p| self.farther_from(j, a, p, gross))
        };
        if let Some(k) = blamed {
            // The blamed accelerometer's channel that disagrees most.
            let ch = self.channels[k]
                .iter()
                .enumerate()
                .map(|(b, ch)| (b, ch.z.abs().max(ch.window.ratio().sqrt())))
                .fold((a, f64::NEG_INFINITY), |best, (b, s)| {
                    if s > best.1 { (b, s) } else { best }
                })
                .0;
            let channel = &mut self.channels[k][ch];
            channel.fault = Some(ChannelFault::Disagrees);
            channel.clean_run = 0;
        }
    }

    /// Of accelerometer `j` and the other healthy one, the one farther from the reference along
    /// channel `a` of `j`, in units of its own uncertainty: this sample's reading after a gross
    /// disagreement (a spike, a jump), the windowed mean otherwise (a drift: one sample's noise
    /// is larger than the drift when it is found).
    fn farther_from(
        &self,
        j: usize,
        a: usize,
        reference: &SpecificForcePrediction,
        gross: bool,
    ) -> Option<usize> {
        let direction = self.mounting[j].column(a).into_owned();
        let score = |k: usize| {
            let along = |v: &Vector3<f64>| {
                (0..3)
                    .map(|i| direction[i] * direction[i] * v[i])
                    .sum::<f64>()
            };
            if gross {
                let e = direction.dot(&(self.specific[k] - reference.value));
                e * e / (along(&self.variance[k]) + along(&reference.variance))
            } else {
                let e = direction.dot(&self.residual_mean[k]);
                e * e / along(&self.variance[k])
            }
        };
        let other = (0..self.channels.len())
            .find(|&k| k != j && self.channels[k].iter().all(|ch| ch.fault.is_none()))?;
        let (sj, so) = (score(j), score(other));
        if !(sj.is_finite() && so.is_finite()) {
            return None;
        }
        Some(if sj >= so { j } else { other })
    }

    /// Excluded channels that have passed their tests for `readmit_s` come back.
    fn readmit(&mut self, references: &ChannelReferences) {
        let gross = self.settings.gross_sigma;
        let ratio = self.settings.window_ratio;
        let mean_limit = self.settings.mean_sigma * self.mean_std / 2.0;
        let reference_limit = self.settings.reference_gross_sigma / 4.0;
        let needed = self.readmit_samples;
        for j in 0..self.channels.len() {
            // Half the lone-drift bar (the test's `lone_mean` is `NaN` where it does not run).
            let lone_limit = self
                .lone_bar(j, references.model_exact)
                .map_or([f64::INFINITY; 3], |bar| bar.map(|b| b / 2.0));
            for (a, ch) in self.channels[j].iter_mut().enumerate() {
                if ch.fault.is_none() {
                    continue;
                }
                let passing = ch.repeats.passing();
                // Without a consensus (no other healthy accelerometer) only the repeats can be
                // judged.
                let consistent = (ch.z.is_nan()
                    || (ch.z.abs() < gross / 4.0
                        && ch.window.ratio() < ratio / 2.0
                        && (ch.mean.is_nan() || ch.mean.abs() < mean_limit)))
                    && (ch.reference_z.is_nan() || ch.reference_z.abs() < reference_limit)
                    && (ch.lone_mean.is_nan() || ch.lone_mean.abs() < lone_limit[a])
                    && (ch.kinematic_z.is_nan()
                        || ch.kinematic_z.abs() < self.settings.mean_sigma / 2.0);
                // Through a transient the prediction is wide: a drift would look consistent.
                let lone_judged = !ch.lone_mean.is_nan() || !ch.kinematic_z.is_nan();
                let clean = passing && consistent && !(references.transient && lone_judged);
                ch.clean_run = if clean { ch.clean_run + 1 } else { 0 };
                if ch.clean_run >= needed {
                    ch.fault = None;
                    ch.clean_run = 0;
                }
            }
        }
    }

    /// Which tool axes may use which accelerometer: an excluded channel removes its
    /// accelerometer from every tool axis its mounting feeds it into.
    fn update_usable(&mut self) {
        for ((usable, channels), r) in self
            .usable
            .iter_mut()
            .zip(&self.channels)
            .zip(&self.mounting)
        {
            *usable = [true; 3];
            for (a, ch) in channels.iter().enumerate() {
                if ch.fault.is_some() {
                    for (i, u) in usable.iter_mut().enumerate() {
                        if r[(i, a)].abs() > 1e-12 {
                            *u = false;
                        }
                    }
                }
            }
        }
    }

    /// The fusion of the usable accelerometers per tool axis, renormalised; an axis with none
    /// left takes the model's prediction (or, at the first sample, every accelerometer).
    fn fused(
        &mut self,
        fusion: &AccelerometerFusion,
        prediction: Option<&SpecificForcePrediction>,
        measured: bool,
    ) -> Vector3<f64> {
        let weights = fusion.weights();
        let fused_variance = fusion.fused_variance();
        let mut f = Vector3::zeros();
        for i in 0..3 {
            let mut sum = 0.0;
            let mut total = 0.0;
            for (j, s) in self.specific.iter().enumerate() {
                if self.usable[j][i] {
                    sum += weights[j][i] * s[i];
                    total += weights[j][i];
                }
            }
            // The normalised weights are `P_fused / P_j`: the kept ones' fused variance is
            // `P_fused / total`.
            self.variance_scale[i] = if total >= 1.0 - 1e-12 {
                1.0
            } else if total > 0.0 {
                1.0 / total
            } else {
                match prediction {
                    // The measured position's acceleration is a measurement of its variance;
                    // the model's own prediction carries no information back to the model.
                    Some(p) if measured && p.variance[i] > 0.0 && fused_variance[i] > 0.0 => {
                        (p.variance[i] / fused_variance[i]).max(1.0)
                    }
                    _ => IMPUTED_SCALE,
                }
            };
            f[i] = if total > 0.0 {
                sum / total
            } else if let Some(p) = prediction {
                p.value[i]
            } else {
                self.specific
                    .iter()
                    .zip(weights)
                    .map(|(s, w)| s[i] * w[i])
                    .sum()
            };
        }
        f
    }
}

/// The online check of the three force-sensor channels (tool frame): a channel that repeats its
/// reading for longer than its quantisation explains — clipped at the sensor's range, dead or
/// stuck — is excluded; the observer then estimates the contact force on the world axes it
/// feeds from the robot's motion alone (the servo's deflection), until its runs of repeats are a
/// healthy channel's again for `readmit_s`. (A one-sample spike is the innovation gate's, `MonitorSettings`.)
#[derive(Clone, Debug)]
pub struct ForceChannels {
    settings: ChannelSettings,
    repeats: [Repeats; 3],
    excluded: [bool; 3],
    /// Per channel: the length of the run of repeats that excluded it at this sample (0: not
    /// newly excluded).
    onset_run: [u32; 3],
    clean_run: [u32; 3],
    readmit_samples: u32,
    /// Per channel: the reading it repeated when it was excluded (N).
    stuck_at: [f64; 3],
    /// A move from `stuck_at` beyond this readmits at once (N; infinite: never).
    readmit_jump_n: f64,
    /// The repeat test before it has learned anything (what a reset starts from).
    unlearned: Repeats,
}

impl ForceChannels {
    /// The checks at sample period `h` (s), with no readmission on a jump.
    pub fn new(h: f64, settings: ChannelSettings) -> Self {
        Self::with_noise(h, settings, f64::INFINITY)
    }

    /// The checks at sample period `h` (s) of a force sensor whose noise standard deviation is
    /// `noise_std_n` (N): an excluded channel whose reading moves `force_readmit_jump_sigma` of
    /// it from the value it repeated comes back at once.
    pub fn with_noise(h: f64, settings: ChannelSettings, noise_std_n: f64) -> Self {
        let jump = settings.force_readmit_jump_sigma * noise_std_n;
        Self::from_parts(
            settings,
            readmit_samples(h, settings.force_readmit_s),
            if jump.is_finite() && jump > 0.0 {
                jump
            } else {
                f64::INFINITY
            },
            Repeats::unlearned(h, &settings),
        )
    }

    /// Checks this sample's reading (N, tool frame); returns which channels are excluded.
    #[inline]
    pub fn check(&mut self, force: &Vector3<f64>) -> [bool; 3] {
        for i in 0..3 {
            let healthy = !self.excluded[i];
            let stuck = self.repeats[i].add(force[i], healthy, &self.settings);
            self.onset_run[i] = 0;
            if healthy && stuck {
                self.excluded[i] = true;
                self.onset_run[i] = self.repeats[i].run;
                self.clean_run[i] = 0;
                self.stuck_at[i] = force[i];
            } else if !healthy && (force[i] - self.stuck_at[i]).abs() > self.readmit_jump_n {
                self.excluded[i] = false;
                self.clean_run[i] = 0;
            } else if !healthy {
                self.clean_run[i] = if self.repeats[i].passing() {
                    self.clean_run[i] + 1
                } else {
                    0
                };
                if self.clean_run[i] >= self.readmit_samples {
                    self.excluded[i] = false;
                }
            }
        }
        self.excluded
    }

    /// Which channels (tool x, y, z) are excluded at the last sample.
    pub fn excluded(&self) -> [bool; 3] {
        self.excluded
    }

    /// Per channel: if it was excluded at the last sample, the number of samples before it
    /// that already repeated its reading (the fault began that many samples earlier); 0
    /// otherwise.
    pub fn onset_run(&self) -> [u32; 3] {
        self.onset_run
    }

    /// Forget everything learned.
    pub fn reset(&mut self) {
        *self = Self::from_parts(
            self.settings,
            self.readmit_samples,
            self.readmit_jump_n,
            self.unlearned,
        );
    }

    fn from_parts(
        settings: ChannelSettings,
        readmit_samples: u32,
        readmit_jump_n: f64,
        unlearned: Repeats,
    ) -> Self {
        Self {
            repeats: [unlearned; 3],
            excluded: [false; 3],
            onset_run: [0; 3],
            clean_run: [0; 3],
            readmit_samples,
            stuck_at: [f64::NAN; 3],
            readmit_jump_n,
            unlearned,
            settings,
        }
    }
}

/// Samples an excluded channel must pass its tests before it comes back.
fn readmit_samples(h: f64, readmit_s: f64) -> u32 {
    if h > 0.0 {
        ((readmit_s / h).ceil() as u32).max(1)
    } else {
        1
    }
}

/// The diagonal of `Rᵀ diag(v) R`: per-axis variances `v` of the tool frame seen in the frame
/// `R` maps from.
pub(crate) fn rotate_variance(r: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|a, _| (0..3).map(|i| r[(i, a)] * r[(i, a)] * v[i]).sum())
}

/// The chance per sample of a healthy channel's run of repeats that the repeat test may take as
/// a fault at sample period `h` (s): the settings' false alarms per hour, per sample.
fn repeat_chance(h: f64, settings: &ChannelSettings) -> f64 {
    let chance = settings.repeat_false_alarms_per_hour * h / 3600.0;
    if chance.is_finite() && chance > 0.0 {
        chance.min(0.5)
    } else {
        1e-12
    }
}

/// The shortest run of `n` repeats whose chance `p qⁿ⁻¹` (a repeat with chance `p`, each
/// further one with chance `q`) is at most `chance` ([`repeat_chance`]; at least the settings'
/// minimum).
fn repeat_limit(p: f64, q: f64, chance: f64, settings: &ChannelSettings) -> u32 {
    let p = p.clamp(1e-12, 0.999);
    let q = q.clamp(1e-12, 0.999);
    let n = 1.0 + ((chance / p).ln() / q.ln()).ceil().max(0.0);
    if n.is_finite() {
        (n as u32).clamp(settings.min_repeat_run, 10_000)
    } else {
        10_000
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::Accelerometer;

    fn fusion(n: usize) -> AccelerometerFusion {
        let accs = (0..n)
            .map(|j| {
                Accelerometer::new(j + 1, Vector3::repeat(0.05), Vector3::repeat(2.5)).unwrap()
            })
            .collect();
        AccelerometerFusion::new(accs, &vec![Vector3::repeat(0.0032); n]).unwrap()
    }

    #[test]
    fn the_repeat_limit_follows_the_learned_probability() {
        let s = ChannelSettings::default();
        // 9 false alarms an hour at 4 ms: a chance of 1e-5 per sample.
        let chance = repeat_chance(0.004, &s);
        assert!((chance - 1e-5).abs() < 1e-12, "{chance}");
        // Uncorrelated repeats: the run's chance is pⁿ.
        assert_eq!(repeat_limit(0.5, 0.5, chance, &s), 17);
        assert_eq!(repeat_limit(0.008, 0.008, chance, &s), 3);
        assert_eq!(repeat_limit(0.09, 0.09, chance, &s), 5);
        assert!(repeat_limit(0.99, 0.99, chance, &s) > 1000);
        // Correlated readings (a repeat makes the next one likelier) ask for a longer run.
        assert_eq!(repeat_limit(0.1, 0.3, chance, &s), 9);
        // A faster sample rate asks for a longer run: the alarm rate per hour stays.
        assert_eq!(repeat_limit(0.1, 0.1, repeat_chance(0.001, &s), &s), 6);
    }

    #[test]
    fn rotated_variances_follow_the_mounting() {
        let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let v = rotate_variance(&r, &Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(v, Vector3::new(2.0, 1.0, 3.0));
    }

    #[test]
    fn a_lone_accelerometer_that_stops_moving_is_excluded_and_the_prediction_used() {
        let f = fusion(1);
        let mut c = AccelerometerChannels::new(&f, 0.004, ChannelSettings::default());
        let p = SpecificForcePrediction {
            value: Vector3::new(0.0, 0.0, 9.81),
            variance: Vector3::repeat(1e-4),
        };
        // Noise-like readings: no repeats.
        let references = ChannelReferences {
            model: Some(p),
            force: None,
            model_exact: false,
            transient: false,
            body_rotation: None,
            kinematics: None,
        };
        for k in 0..1000 {
            let v = Vector3::repeat(2.5 + 1e-3 * ((k * 7919 % 101) as f64 - 50.0) / 50.0);
            let v = Vector3::new(v[0], v[1] + 1e-6, v[2] + 2e-6);
            c.fuse(&f, &[v], &references).unwrap();
            assert!(!c.any_excluded(), "sample {k}");
        }
        let stuck = Vector3::new(2.5, 2.5, 2.0);
        let mut flagged = None;
        for k in 0..10 {
            let out = c.fuse(&f, &[stuck], &references).unwrap();
            if c.any_excluded() {
                flagged = Some(k);
                assert_eq!(out, p.value, "every tool axis takes the prediction");
                break;
            }
        }
        assert_eq!(flagged, Some(3), "three repeats after the first reading");
        assert_eq!(c.fault(0, 2), Some(ChannelFault::Repeats));
    }

    /// Quantised readings that repeat now and then (about one in 33), from a fixed sequence.
    fn quantised_noise(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let level = (*state >> 33) % 33;
        10.0 + 0.025 * level as f64
    }

    #[test]
    fn an_excluded_force_channel_that_jumps_is_readmitted_at_once_and_one_off_its_rail_waits() {
        let h = 0.001;
        let noise = 0.2;
        let mut c = ForceChannels::with_noise(h, ChannelSettings::default(), noise);
        let mut rng = 7u64;
        for _ in 0..5000 {
            let x = quantised_noise(&mut rng);
            c.check(&Vector3::new(x, x, x));
        }
        let excluded_after = |c: &mut ForceChannels, value: f64| {
            for _ in 0..40 {
                c.check(&Vector3::new(value, 10.0, 10.0 + value));
            }
            c.excluded()[0]
        };
        // A false alarm just before an impact: the reading then jumps by 17 N (85 σ).
        assert!(excluded_after(&mut c, 10.3), "the repeats exclude it");
        assert!(
            !c.check(&Vector3::new(27.3, 10.1, 11.0))[0],
            "back at the jump"
        );
        // Clipped at a rail: dipping off it by its noise (2.5 σ) does not readmit it at once.
        let mut c = ForceChannels::with_noise(h, ChannelSettings::default(), noise);
        for _ in 0..5000 {
            let x = quantised_noise(&mut rng);
            c.check(&Vector3::new(x, x, x));
        }
        assert!(excluded_after(&mut c, 100.0));
        assert!(c.check(&Vector3::new(99.5, 10.1, 11.0))[0], "still out");
        // Without a noise level there is no readmission on a jump.
        let mut c = ForceChannels::new(h, ChannelSettings::default());
        assert!(excluded_after(&mut c, 10.3));
        assert!(c.check(&Vector3::new(27.3, 10.1, 11.0))[0]);
    }

    #[test]
    fn a_force_channel_comes_back_though_its_healthy_readings_repeat_now_and_then() {
        // At 1 kHz: readmission asks for runs as short as a healthy channel's for 0.1 s, not for
        // no repeat at all (which a channel repeating one reading in 33 passes 5 % of the time).
        let h = 0.001;
        let mut c = ForceChannels::new(h, ChannelSettings::default());
        let mut rng = 7u64;
        for k in 0..5000 {
            let x = quantised_noise(&mut rng);
            assert_eq!(
                c.check(&Vector3::new(x, x + 1.0, x + 2.0)),
                [false; 3],
                "{k}"
            );
        }
        for _ in 0..40 {
            c.check(&Vector3::new(12.5, 11.0, 12.0));
        }
        assert_eq!(c.excluded(), [true; 3], "a stuck sensor is excluded");
        let (mut back, mut repeats, mut last) = (None, 0, f64::NAN);
        for k in 0..400 {
            let x = quantised_noise(&mut rng);
            repeats += usize::from(x == last);
            last = x;
            if c.check(&Vector3::new(x, x + 1.0, x + 2.0)) == [false; 3] {
                back = Some(k);
                break;
            }
        }
        let readmit = readmit_samples(h, ChannelSettings::default().force_readmit_s) as usize;
        let back = back.expect("readmitted");
        assert!(repeats > 0, "the healthy stretch repeats");
        assert!(
            back <= readmit + 1,
            "back after {back} samples (readmit {readmit})"
        );
    }
}
