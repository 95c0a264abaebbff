//! Motion programs that drive a [`crate::cell::RobotCell`].
//!
//! A program yields, sample by sample, the [`Command`] for the coming period and its current
//! [`Phase`]. It sees every reading, so it can react to it (guarded moves stop on a force
//! change). [`run`] is the generic loop.
//!
//! Programs here:
//! - [`CalibrationProgram`]: SPEC §5, poses A, C and B, one reference step and one constant-velocity
//!   sweep per axis, and (optionally) one guarded contact per axis against a screen;
//! - [`FreeContact`]: in pose B, free motion at 300 mm/s toward a screen across one axis, the
//!   impact, and motion in contact (position controlled).
//!
//! Reference trajectories are smooth: translations and reorientations follow a quintic
//! `σ(x) = 10x³ − 15x⁴ + 6x⁵` (zero velocity and acceleration at both ends), velocity ramps follow
//! `σ` in velocity. Only the calibration's identification steps are true reference steps.

use nalgebra::{UnitQuaternion, Vector3};

use crate::cell::{CellError, Command, Plane, RobotCell, Sample};
use crate::frames::pose_b;
use crate::observer::EstimatorError;
pub use crate::phase::{Phase, Pose};

pub use crate::frames::Axis;

/// Errors a motion program reports.
#[derive(Debug, thiserror::Error)]
pub enum ProgramError {
    /// A program parameter is invalid.
    #[error("invalid program parameter `{name}`: {reason}")]
    InvalidParameter { name: &'static str, reason: String },
    /// A guarded move travelled its whole range without the expected force change.
    #[error(
        "phase {phase}: force changed by only {force_change_n:.2} N after {travel_m:.4} m of \
         travel (threshold {threshold_n} N); is there a screen? (omit contact phases otherwise)"
    )]
    NoContact {
        phase: Phase,
        travel_m: f64,
        force_change_n: f64,
        threshold_n: f64,
    },
    /// The measured position did not follow the reference to a target.
    #[error(
        "phase {phase}: the reference leads the measured position by {lead_m:.4} m past the \
         target; is the robot blocked?"
    )]
    TargetNotReached { phase: Phase, lead_m: f64 },
    /// The cell returned a non-finite reading.
    #[error("non-finite reading at t = {t:.4} s")]
    NonFiniteReading { t: f64 },
    /// An estimator inside a closed-loop program rejected a reading.
    #[error("closed loop: {0}")]
    Estimator(#[from] EstimatorError),
}

/// A motion program.
pub trait MotionProgram {
    /// Where the program expects screens (world frame). A simulator is given these.
    fn screens(&self) -> &[Plane];
    /// The command for the coming period and the current phase, given the reading at the
    /// current instant; `None` when the program has finished.
    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError>;
}

/// What [`run`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// Number of commands applied (= rows handed to `on_row`).
    pub rows: usize,
    /// Robot time of the program, s.
    pub duration_s: f64,
}

/// Drive `cell` with `program` until it finishes. Before each step `on_row(cell, sample, command,
/// phase)` receives the reading at `t_k` and the command applied from `t_k` to `t_k + h` (the log
/// convention of [`crate::log`]); it may inspect the cell (e.g. a simulator's ground truth).
pub fn run<C, P, E>(
    cell: &mut C,
    program: &mut P,
    mut on_row: impl FnMut(&C, &Sample, &Command, Phase) -> Result<(), E>,
) -> Result<RunSummary, E>
where
    C: RobotCell,
    P: MotionProgram + ?Sized,
    E: From<CellError> + From<ProgramError>,
{
    let mut sample = Sample::zeros(cell.accelerometer_count());
    cell.read(&mut sample)?;
    let mut next_sample = sample.clone();
    let mut rows = 0usize;
    while let Some((command, phase)) = program.next(&sample)? {
        on_row(cell, &sample, &command, phase)?;
        cell.step(&command, &mut next_sample)?;
        std::mem::swap(&mut sample, &mut next_sample);
        rows += 1;
    }
    Ok(RunSummary {
        rows,
        duration_s: rows as f64 * cell.sample_period(),
    })
}

/// Quintic smoothstep `σ(x) = 10x³ − 15x⁴ + 6x⁵` on `[0, 1]`.
pub(crate) fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
}

/// `∫₀ˣ σ`, for distance under a velocity ramp shaped by `σ`.
fn smoothstep_integral(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    let x4 = x * x * x * x;
    x4 * (2.5 + x * (-3.0 + x))
}

/// When a constant-speed move ends.
#[derive(Clone, Copy, Debug)]
enum Until {
    /// When the force reading has changed from the baseline by at least `threshold` N (norm);
    /// an error after `max_travel` m without it.
    ForceChange { threshold: f64, max_travel: f64 },
    /// When the measured position has reached the plane through `point` normal to the move
    /// direction; an error once the reference leads it by more than `max_lead` m.
    Reach { point: Vector3<f64>, max_lead: f64 },
}

/// Where a [`Seg::MoveTo`] goes.
#[derive(Clone, Copy, Debug)]
enum Target {
    Absolute(Vector3<f64>),
    /// The anchor recorded by the last [`Seg::Baseline`].
    Anchor,
}

/// One segment of a program.
#[derive(Clone, Copy, Debug)]
enum Seg {
    /// Hold the reference.
    Hold { samples: usize },
    /// Hold the reference, record it as the anchor and average the force as the baseline.
    Baseline { samples: usize },
    /// Jump the position reference (a true step) and hold it.
    StepTo {
        to: Vector3<f64>,
        hold_samples: usize,
    },
    /// Smooth translation of the reference.
    MoveTo { to: Target, samples: usize },
    /// Smooth reorientation of the reference (slerp along σ).
    Reorient {
        to: UnitQuaternion<f64>,
        samples: usize,
    },
    /// Velocity ramp along `dir` from `v0` to `v1` (m/s).
    Ramp {
        dir: Vector3<f64>,
        v0: f64,
        v1: f64,
        samples: usize,
    },
    /// Constant speed along `dir` (m/s) until the condition.
    Constant {
        dir: Vector3<f64>,
        speed: f64,
        until: Until,
    },
}

impl Seg {
    /// A velocity ramp along `dir` from `v0` to `v1` (m/s) over `samples` samples.
    fn ramp(dir: Vector3<f64>, v0: f64, v1: f64, samples: usize) -> Seg {
        Seg::Ramp {
            dir,
            v0,
            v1,
            samples,
        }
    }
}

/// The segment sequencer shared by the programs.
#[derive(Clone, Debug)]
struct Sequencer {
    h: f64,
    segs: Vec<(Seg, Phase)>,
    index: usize,
    /// Samples issued in the current segment.
    k: usize,
    entered: bool,
    /// Reference at the start of the current segment.
    seg_start_pos: Vector3<f64>,
    seg_start_q: UnitQuaternion<f64>,
    pos: Vector3<f64>,
    q: UnitQuaternion<f64>,
    anchor: Vector3<f64>,
    baseline_sum: Vector3<f64>,
    baseline: Vector3<f64>,
    started: bool,
}

fn samples_for(h: f64, seconds: f64) -> usize {
    (seconds / h).round().max(1.0) as usize
}

impl Sequencer {
    fn new(h: f64) -> Result<Self, ProgramError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(ProgramError::InvalidParameter {
                name: "sample_period",
                reason: format!("must be finite and > 0, got {h}"),
            });
        }
        Ok(Self {
            h,
            segs: Vec::new(),
            index: 0,
            k: 0,
            entered: false,
            seg_start_pos: Vector3::zeros(),
            seg_start_q: UnitQuaternion::identity(),
            pos: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            anchor: Vector3::zeros(),
            baseline_sum: Vector3::zeros(),
            baseline: Vector3::zeros(),
            started: false,
        })
    }

    fn push(&mut self, phase: Phase, seg: Seg) {
        self.segs.push((seg, phase));
    }

    fn secs(&self, seconds: f64) -> usize {
        samples_for(self.h, seconds)
    }

    fn command(&self) -> Command {
        Command {
            position_ref: self.pos,
            orientation_ref: self.q,
        }
    }

    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
        if !(last.force.iter().all(|v| v.is_finite())
            && last.position.iter().all(|v| v.is_finite()))
        {
            return Err(ProgramError::NonFiniteReading { t: last.t });
        }
        if !self.started {
            self.started = true;
            self.pos = last.position;
            self.q = last.orientation;
        }
        loop {
            let Some(&(seg, phase)) = self.segs.get(self.index) else {
                return Ok(None);
            };
            if !self.entered {
                self.enter(seg);
            }
            if self.advance(seg, phase, last)? {
                self.index += 1;
                self.entered = false;
                continue;
            }
            if let Seg::Constant { dir, speed, .. } = seg {
                self.pos += dir * (speed * self.h);
            }
            self.k += 1;
            return Ok(Some((self.command(), phase)));
        }
    }

    /// Starts segment `seg` from the current reference.
    fn enter(&mut self, seg: Seg) {
        self.entered = true;
        self.k = 0;
        self.seg_start_pos = self.pos;
        self.seg_start_q = self.q;
        if let Seg::Baseline { .. } = seg {
            self.anchor = self.pos;
            self.baseline_sum = Vector3::zeros();
        }
        if let Seg::StepTo { to, .. } = seg {
            self.pos = to;
        }
    }

    /// Moves the reference along `seg` for sample `k`, given the reading `last`; true when the
    /// segment has ended (nothing issued).
    fn advance(&mut self, seg: Seg, phase: Phase, last: &Sample) -> Result<bool, ProgramError> {
        // Fraction of a timed segment reached after this sample.
        let x = |samples: usize| (self.k + 1) as f64 / samples as f64;
        Ok(match seg {
            Seg::Hold { samples } => self.k >= samples,
            Seg::StepTo { hold_samples, .. } => self.k >= hold_samples,
            Seg::Baseline { samples } => {
                if self.k > 0 {
                    // The reading at the start of sample k reflects the hold so far.
                    self.baseline_sum += last.force;
                }
                if self.k >= samples {
                    self.baseline = self.baseline_sum / samples as f64;
                }
                self.k >= samples
            }
            Seg::MoveTo { samples, .. }
            | Seg::Reorient { samples, .. }
            | Seg::Ramp { samples, .. }
                if self.k >= samples =>
            {
                true
            }
            Seg::MoveTo { to, samples } => {
                let target = match to {
                    Target::Absolute(p) => p,
                    Target::Anchor => self.anchor,
                };
                let s = smoothstep(x(samples));
                self.pos = self.seg_start_pos + (target - self.seg_start_pos) * s;
                false
            }
            Seg::Reorient { to, samples } => {
                self.q = self.seg_start_q.slerp(&to, smoothstep(x(samples)));
                false
            }
            Seg::Ramp {
                dir,
                v0,
                v1,
                samples,
            } => {
                let duration = samples as f64 * self.h;
                let x = x(samples);
                let dist = v0 * x * duration + (v1 - v0) * duration * smoothstep_integral(x);
                self.pos = self.seg_start_pos + dir * dist;
                false
            }
            Seg::Constant { dir, until, .. } => self.constant_done(dir, until, phase, last)?,
        })
    }

    /// Whether a constant-speed move along `dir` has met its condition `until`; an error when it
    /// cannot meet it.
    fn constant_done(
        &self,
        dir: Vector3<f64>,
        until: Until,
        phase: Phase,
        last: &Sample,
    ) -> Result<bool, ProgramError> {
        match until {
            Until::ForceChange {
                threshold,
                max_travel,
            } => {
                let travelled = (self.pos - self.seg_start_pos).dot(&dir);
                let change = (last.force - self.baseline).norm();
                if change >= threshold {
                    Ok(true)
                } else if travelled >= max_travel {
                    Err(ProgramError::NoContact {
                        phase,
                        travel_m: travelled,
                        force_change_n: change,
                        threshold_n: threshold,
                    })
                } else {
                    Ok(false)
                }
            }
            Until::Reach { point, max_lead } => {
                let lead = (self.pos - point).dot(&dir);
                if (last.position - point).dot(&dir) >= 0.0 {
                    Ok(true)
                } else if lead > max_lead {
                    Err(ProgramError::TargetNotReached {
                        phase,
                        lead_m: lead,
                    })
                } else {
                    Ok(false)
                }
            }
        }
    }
}

/// Options of the [`CalibrationProgram`] program.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationOptions {
    /// Include the guarded contact phases (needs screens in the cell).
    pub contact: bool,
    /// Contact point of the tool (TCP), tool frame, m: screens are placed relative to it.
    pub tool_tip: Vector3<f64>,
    /// Reference step of each identification step, m.
    pub step_m: f64,
    /// Distance from the tool tip (in pose B) to each screen, m.
    pub screen_distance_m: f64,
    /// Approach speed of the guarded moves, m/s.
    pub approach_speed_mps: f64,
    /// Force change that ends a guarded move (contact detected), N.
    pub contact_threshold_n: f64,
    /// Force change at which the press stops, N.
    pub press_force_n: f64,
    /// Cruise speed of the constant-velocity sweeps, m/s.
    pub sweep_speed_mps: f64,
    /// Distance the measured position sweeps at cruise speed before slowing down, m.
    pub sweep_m: f64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        Self {
            contact: true,
            tool_tip: Vector3::zeros(),
            step_m: 0.01,
            screen_distance_m: 0.025,
            approach_speed_mps: 0.015,
            contact_threshold_n: 3.0,
            press_force_n: 30.0,
            sweep_speed_mps: 0.3,
            sweep_m: 0.15,
        }
    }
}

/// Phases of the [`CalibrationProgram`], in order (the last three only with contact).
pub const CALIBRATION_PHASES: [Phase; 18] = Phase::CALIBRATION;

fn positive_param(name: &'static str, v: f64) -> Result<f64, ProgramError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ProgramError::InvalidParameter {
            name,
            reason: format!("must be finite and > 0, got {v}"),
        })
    }
}

fn check_start(start: &Sample, tool_tip: &Vector3<f64>) -> Result<(), ProgramError> {
    if !start.position.iter().all(|v| v.is_finite()) {
        return Err(ProgramError::NonFiniteReading { t: start.t });
    }
    if !tool_tip.iter().all(|v| v.is_finite()) {
        return Err(ProgramError::InvalidParameter {
            name: "tool_tip",
            reason: "must be finite".to_string(),
        });
    }
    Ok(())
}

/// The self-calibration motion program (SPEC §5).
///
/// From the start pose: reorient to pose A (`move_to_a`, 2.5 s), settle (`settle_a`, 0.7 s), hold
/// (`pose_a`, 2 s); the same to pose C (tool y vertical, beyond the paper: it gives tool y a
/// gravity change) and to pose B; per world axis a reference step (`step_x`…: 0.5 s hold,
/// `+step_m`, 1.2 s hold, back, 1.2 s hold —
/// first step to fit, second to validate) and a constant-velocity sweep (`sweep_x`…: away from
/// the screens at `sweep_speed_mps` until the measured position has gone `sweep_m`, stop, hold
/// 0.2 s, return in 0.8 s, hold 0.5 s); then, with contact, per axis (`contact_x`…): 0.2 s
/// baseline hold, a guarded move toward the screen until the force changes by the threshold, a
/// slow press until it has changed by `press_force_n`, a 1.5 s hold, a 1 s retreat to the start.
/// In pose B the tool points down: the z screen is a floor, the x and y screens are walls on the
/// `+x` and `+y` sides.
#[derive(Clone, Debug)]
pub struct CalibrationProgram {
    seq: Sequencer,
    screens: Vec<Plane>,
}

impl CalibrationProgram {
    /// The program for a cell whose current reading is `start`, sampled at `h` s.
    pub fn new(start: &Sample, h: f64, options: &CalibrationOptions) -> Result<Self, ProgramError> {
        check_start(start, &options.tool_tip)?;
        options.validate()?;
        let mut seq = Sequencer::new(h)?;
        let p0 = start.position;
        let reorient = seq.secs(2.5);
        let settle = seq.secs(0.7);
        let hold = seq.secs(2.0);
        for pose in [Pose::A, Pose::C, Pose::B] {
            seq.push(
                Phase::MoveTo(pose),
                Seg::Reorient {
                    to: pose.orientation(),
                    samples: reorient,
                },
            );
            seq.push(Phase::Settle(pose), Seg::Hold { samples: settle });
            seq.push(Phase::Hold(pose), Seg::Hold { samples: hold });
        }
        for axis in Axis::ALL {
            push_step(&mut seq, axis, p0, options.step_m);
            push_sweep(&mut seq, axis, p0, options);
        }
        let mut screens = Vec::new();
        if options.contact {
            let tip_b = p0 + pose_b() * options.tool_tip;
            for axis in Axis::ALL {
                screens.push(push_contact(&mut seq, axis, tip_b, options));
            }
        }
        Ok(Self { seq, screens })
    }
}

impl CalibrationOptions {
    fn validate(&self) -> Result<(), ProgramError> {
        positive_param("step_m", self.step_m)?;
        positive_param("screen_distance_m", self.screen_distance_m)?;
        positive_param("approach_speed_mps", self.approach_speed_mps)?;
        positive_param("contact_threshold_n", self.contact_threshold_n)?;
        positive_param("press_force_n", self.press_force_n)?;
        positive_param("sweep_speed_mps", self.sweep_speed_mps)?;
        positive_param("sweep_m", self.sweep_m)?;
        if self.press_force_n <= self.contact_threshold_n {
            return Err(ProgramError::InvalidParameter {
                name: "press_force_n",
                reason: "must exceed contact_threshold_n".to_string(),
            });
        }
        if self.step_m >= self.screen_distance_m {
            return Err(ProgramError::InvalidParameter {
                name: "step_m",
                reason: "the identification step would reach the screen".to_string(),
            });
        }
        Ok(())
    }
}

/// Hold time after each identification step, s (also the contact hold).
const STEP_HOLD_S: f64 = 1.2;

/// The identification step along `axis` from `p0`: 0.5 s hold, `+step_m`, hold, back, hold.
fn push_step(seq: &mut Sequencer, axis: Axis, p0: Vector3<f64>, step_m: f64) {
    let phase = Phase::Step(axis);
    let samples = seq.secs(0.5);
    seq.push(phase, Seg::Hold { samples });
    let to = p0 + axis.unit() * step_m;
    let hold_samples = seq.secs(STEP_HOLD_S);
    seq.push(phase, Seg::StepTo { to, hold_samples });
    seq.push(
        phase,
        Seg::StepTo {
            to: p0,
            hold_samples,
        },
    );
}

/// A constant-velocity sweep along `axis`, away from the screens and back to `p0`: what the
/// sensors sample while cruising (the ripple of the held reference, through their lags).
fn push_sweep(seq: &mut Sequencer, axis: Axis, p0: Vector3<f64>, options: &CalibrationOptions) {
    let phase = Phase::Sweep(axis);
    let dir = if axis == Axis::Z {
        axis.unit()
    } else {
        -axis.unit()
    };
    let v = options.sweep_speed_mps;
    let ramp = seq.secs(0.2);
    seq.push(phase, Seg::ramp(dir, 0.0, v, ramp));
    seq.push(
        phase,
        Seg::Constant {
            dir,
            speed: v,
            until: Until::Reach {
                point: p0 + dir * options.sweep_m,
                max_lead: 0.1,
            },
        },
    );
    seq.push(phase, Seg::ramp(dir, v, 0.0, ramp));
    let samples = seq.secs(0.2);
    seq.push(phase, Seg::Hold { samples });
    let samples = seq.secs(0.8);
    seq.push(
        phase,
        Seg::MoveTo {
            to: Target::Absolute(p0),
            samples,
        },
    );
    let samples = seq.secs(0.5);
    seq.push(phase, Seg::Hold { samples });
}

/// The guarded contact along `axis` with the tool tip at `tip_b` (pose B): baseline hold,
/// guarded approach, press, hold, retreat. Returns the screen it expects: walls on `+x` and
/// `+y`, a floor under the tool for z.
fn push_contact(
    seq: &mut Sequencer,
    axis: Axis,
    tip_b: Vector3<f64>,
    options: &CalibrationOptions,
) -> Plane {
    let phase = Phase::Contact(axis);
    let dir = if axis == Axis::Z {
        -axis.unit()
    } else {
        axis.unit()
    };
    let v = options.approach_speed_mps;
    let samples = seq.secs(0.2);
    seq.push(phase, Seg::Baseline { samples });
    seq.push(phase, Seg::ramp(dir, 0.0, v, samples));
    let max_travel = 2.0 * options.screen_distance_m;
    for threshold in [options.contact_threshold_n, options.press_force_n] {
        seq.push(
            phase,
            Seg::Constant {
                dir,
                speed: v,
                until: Until::ForceChange {
                    threshold,
                    max_travel,
                },
            },
        );
    }
    let samples = seq.secs(STEP_HOLD_S);
    seq.push(phase, Seg::Hold { samples });
    let samples = seq.secs(1.0);
    seq.push(
        phase,
        Seg::MoveTo {
            to: Target::Anchor,
            samples,
        },
    );
    Plane {
        point: tip_b + dir * options.screen_distance_m,
        normal: -dir,
    }
}

impl MotionProgram for CalibrationProgram {
    fn screens(&self) -> &[Plane] {
        &self.screens
    }
    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
        self.seq.next(last)
    }
}

/// Which way a [`FreeContact`] program approaches its screen (the screen faces the motion).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Approach {
    /// Across a world axis: toward `+x`, `+y` or down (`−z`).
    Axis(Axis),
    /// The paper's oblique impact: in pose B, along the direction `angle_rad` from the tool z axis
    /// toward the tool x axis (world `(sin θ, 0, −cos θ)`).
    Oblique { angle_rad: f64 },
}

impl Approach {
    /// The paper's oblique impact at 30° from the tool z axis.
    pub const OBLIQUE_30: Approach = Approach::Oblique {
        angle_rad: std::f64::consts::FRAC_PI_6,
    };

    /// Unit direction of motion (world) and a unit tangent of the screen for sliding.
    pub fn directions(self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Approach::Axis(Axis::X) => (Vector3::x(), Vector3::y()),
            Approach::Axis(Axis::Y) => (Vector3::y(), Vector3::x()),
            Approach::Axis(Axis::Z) => (-Vector3::z(), Vector3::x()),
            Approach::Oblique { angle_rad } => (
                pose_b() * Vector3::new(angle_rad.sin(), 0.0, angle_rad.cos()),
                Vector3::y(),
            ),
        }
    }

    /// Short name: `x`, `y`, `z` or `oblique`.
    pub fn name(self) -> &'static str {
        match self {
            Approach::Axis(a) => a.name(),
            Approach::Oblique { .. } => "oblique",
        }
    }
}

impl std::str::FromStr for Approach {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "oblique" => Ok(Approach::OBLIQUE_30),
            other => other
                .parse::<Axis>()
                .map(Approach::Axis)
                .map_err(|_| format!("approach must be x, y, z or oblique, got `{s}`")),
        }
    }
}

/// Options of the [`FreeContact`] program.
#[derive(Clone, Debug, PartialEq)]
pub struct FreeContactOptions {
    /// Direction of the approach (the screen is placed across it).
    pub approach: Approach,
    /// Contact point of the tool (TCP), tool frame, m.
    pub tool_tip: Vector3<f64>,
    /// Cruise speed, m/s.
    pub speed_mps: f64,
    /// Duration of the smooth acceleration to cruise speed, s.
    pub accel_time_s: f64,
    /// Cruise time of the reference before it reaches the screen, s (the robot, lagging, cruises
    /// a little longer).
    pub cruise_time_s: f64,
    /// How far past the surface the reference stops, m.
    pub stop_depth_m: f64,
    /// Tangential slide along the screen (and back), m.
    pub slide_m: f64,
    /// Whether the program ends by retreating 50 mm off the surface.
    pub retreat: bool,
}

impl FreeContactOptions {
    /// The paper's experiment on `axis`: 300 mm/s, 0.5 s acceleration, 1.2 s cruise, reference
    /// stopping 6 mm past the surface, 40 mm slide.
    pub fn new(axis: Axis) -> Self {
        Self::approach(Approach::Axis(axis))
    }

    /// The same experiment along any [`Approach`].
    pub fn approach(approach: Approach) -> Self {
        Self {
            approach,
            tool_tip: Vector3::zeros(),
            speed_mps: 0.3,
            accel_time_s: 0.5,
            cruise_time_s: 1.2,
            stop_depth_m: 0.006,
            slide_m: 0.04,
            retreat: true,
        }
    }
}

/// Free motion toward a screen, impact, and motion in contact (SPEC §6), position controlled.
///
/// In pose B (reoriented first if the start is not pose B): accelerate smoothly to the cruise
/// speed toward the screen (`accelerate`), cruise until the *measured* position reaches the
/// surface (`cruise`; the robot lags the reference by ~10 mm, so the reference is then past the
/// surface and the robot strikes at the full cruise speed), stop the reference smoothly and bring
/// it back to `stop_depth_m` past the surface (`press`, 0.04 s + 0.3 s), hold (`contact`, 0.75 s), slide
/// tangentially by `slide_m` and back (`slide`, `slide_back`, 1 s each), hold (`contact_hold`,
/// 0.5 s), and retreat 50 mm off the surface (`retreat`, 0.8 s).
#[derive(Clone, Debug)]
pub struct FreeContact {
    seq: Sequencer,
    screens: Vec<Plane>,
}

impl FreeContact {
    /// The program for a cell whose current reading is `start`, sampled at `h` s.
    pub fn new(start: &Sample, h: f64, options: &FreeContactOptions) -> Result<Self, ProgramError> {
        check_start(start, &options.tool_tip)?;
        let v = positive_param("speed_mps", options.speed_mps)?;
        positive_param("accel_time_s", options.accel_time_s)?;
        positive_param("cruise_time_s", options.cruise_time_s)?;
        positive_param("stop_depth_m", options.stop_depth_m)?;
        positive_param("slide_m", options.slide_m)?;
        let mut seq = Sequencer::new(h)?;
        let p0 = start.position;
        if start.orientation.angle_to(&pose_b()) > 1e-6 {
            let samples = seq.secs(3.0);
            seq.push(
                Phase::MoveTo(Pose::B),
                Seg::Reorient {
                    to: pose_b(),
                    samples,
                },
            );
        }
        let samples = seq.secs(0.5);
        seq.push(Phase::Settle(Pose::B), Seg::Hold { samples });

        let (dir, tangent) = options.approach.directions();
        let accel_samples = seq.secs(options.accel_time_s);
        let accel_dist = 0.5 * v * accel_samples as f64 * h;
        let cruise_dist = v * options.cruise_time_s;
        let surface_dist = accel_dist + cruise_dist;
        let tip_b = p0 + pose_b() * options.tool_tip;
        let screen = Plane {
            point: tip_b + dir * surface_dist,
            normal: -dir,
        };
        seq.push(Phase::Accelerate, Seg::ramp(dir, 0.0, v, accel_samples));
        seq.push(
            Phase::Cruise,
            Seg::Constant {
                dir,
                speed: v,
                until: Until::Reach {
                    point: p0 + dir * surface_dist,
                    max_lead: 0.1,
                },
            },
        );
        let samples = seq.secs(0.04);
        seq.push(Phase::Press, Seg::ramp(dir, v, 0.0, samples));
        let stop = p0 + dir * (surface_dist + options.stop_depth_m);
        let samples = seq.secs(0.3);
        seq.push(
            Phase::Press,
            Seg::MoveTo {
                to: Target::Absolute(stop),
                samples,
            },
        );
        let samples = seq.secs(0.75);
        seq.push(Phase::InContact, Seg::Hold { samples });
        let samples = seq.secs(1.0);
        seq.push(
            Phase::Slide,
            Seg::MoveTo {
                to: Target::Absolute(stop + tangent * options.slide_m),
                samples,
            },
        );
        seq.push(
            Phase::SlideBack,
            Seg::MoveTo {
                to: Target::Absolute(stop),
                samples,
            },
        );
        let samples = seq.secs(0.5);
        seq.push(Phase::ContactHold, Seg::Hold { samples });
        if options.retreat {
            let samples = seq.secs(0.8);
            seq.push(
                Phase::Retreat,
                Seg::MoveTo {
                    to: Target::Absolute(p0 + dir * (surface_dist - 0.05)),
                    samples,
                },
            );
        }
        Ok(Self {
            seq,
            screens: vec![screen],
        })
    }
}

impl MotionProgram for FreeContact {
    fn screens(&self) -> &[Plane] {
        &self.screens
    }
    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
        self.seq.next(last)
    }
}
