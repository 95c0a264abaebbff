//! Motion programs that drive a [`crate::cell::RobotCell`].
//!
//! A program yields, sample by sample, the [`Command`] for the coming period and its current
//! [`Phase`]. It sees every reading, so it can react to it. [`run`] is the generic loop.
//!
//! The two programs here are open loop: each is a [`Plan`] (built by the segment sequencer from
//! the start pose, the one code path `forcefuse plan` exports too) executed by a
//! [`crate::plan::PlanExecutor`]. The only reaction to readings is the guard rule of the guarded
//! contact moves (`docs/plans.md`); the sweeps and the free-contact cruise run a planned lead
//! (the servo lag, [`LEAD_TIME_S`]) instead of watching the measured position.
//!
//! Programs here:
//! - [`CalibrationProgram`]: SPEC §5, three poses, one reference step per axis, constant-
//!   velocity sweeps, and (optionally) one guarded contact per axis against a screen; long
//!   (the default, [`Schedule::Long`]) or compact ([`Schedule::Compact`]);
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
use crate::plan::{Plan, PlanExecutor, PlanRow};

mod compact;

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
    /// The planned reference would carry the tool through one of the cell's surfaces.
    #[error(
        "phase {phase}: at t = {t:.3} s the planned {point} would be {depth_m:.4} m through the \
         screen across {axis} (its point [{:.4}, {:.4}, {:.4}] m): place the screen farther from \
         the tool, or start the program from a pose whose reorientations keep the tool clear of it",
        screen_point[0], screen_point[1], screen_point[2]
    )]
    SweptThroughScreen {
        /// Phase of the offending plan row.
        phase: Phase,
        /// Its time, s.
        t: f64,
        /// Which point of the tool: `tool tip` or `tool-frame origin`.
        point: &'static str,
        /// How far behind the surface, m.
        depth_m: f64,
        /// The world axis the screen stands across.
        axis: &'static str,
        /// A point of the screen, world, m.
        screen_point: [f64; 3],
    },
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

/// When a constant-speed move ends. Both are planned open loop: the rows are fixed in advance.
#[derive(Clone, Copy, Debug)]
enum Until {
    /// A guarded move: its rows cover `max_travel` m and carry the guard `threshold` N; the
    /// executor stops it once the force changes by that much (the guard rule of [`crate::plan`]),
    /// and reports no contact if it runs out.
    ForceChange { threshold: f64, max_travel: f64 },
    /// After `distance` m of reference travel.
    Travel { distance: f64 },
}

/// Where a [`Seg::MoveTo`] goes.
#[derive(Clone, Copy, Debug)]
enum Target {
    Absolute(Vector3<f64>),
    /// The anchor recorded by the last [`Seg::Anchor`].
    Anchor,
}

/// One segment of a program.
#[derive(Clone, Copy, Debug)]
enum Seg {
    /// Hold the reference.
    Hold { samples: usize },
    /// Hold the reference and record it as the anchor (the guard rule's baseline hold).
    Anchor { samples: usize },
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

/// The segment sequencer shared by the programs: it turns their segments into plan rows, open
/// loop (nothing here sees a reading; the guarded moves become guarded rows).
#[derive(Clone, Debug)]
struct Sequencer {
    h: f64,
    /// Segments with their phase and the guard of their rows (N), if any.
    segs: Vec<(Seg, Phase, Option<f64>)>,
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
        })
    }

    /// Appends `seg`; a guarded constant-speed move carries its threshold as the rows' guard.
    fn push(&mut self, phase: Phase, seg: Seg) {
        let guard = match seg {
            Seg::Constant {
                until: Until::ForceChange { threshold, .. },
                ..
            } => Some(threshold),
            _ => None,
        };
        self.segs.push((seg, phase, guard));
    }

    /// Appends `seg` with its rows guarded at `guard` N (the start of a guarded move).
    fn push_guarded(&mut self, phase: Phase, seg: Seg, guard: f64) {
        self.segs.push((seg, phase, Some(guard)));
    }

    fn secs(&self, seconds: f64) -> usize {
        samples_for(self.h, seconds)
    }

    /// The plan: one row per sample from the start pose `p0`, `q0`.
    fn plan(&self, p0: Vector3<f64>, q0: UnitQuaternion<f64>) -> Plan {
        let h = self.h;
        let mut rows: Vec<PlanRow> = Vec::new();
        let mut pos = p0;
        let mut q = q0;
        let mut anchor = p0;
        for &(seg, phase, guard_force_n) in &self.segs {
            let (start_pos, start_q) = (pos, q);
            let mut emit = |pos: Vector3<f64>, q: UnitQuaternion<f64>| {
                rows.push(PlanRow {
                    t: rows.len() as f64 * h,
                    position_ref: pos,
                    orientation_ref: q,
                    phase,
                    guard_force_n,
                })
            };
            // Fraction of a timed segment reached after its sample k.
            let x = |k: usize, samples: usize| (k + 1) as f64 / samples as f64;
            match seg {
                Seg::Hold { samples } => (0..samples).for_each(|_| emit(pos, q)),
                Seg::Anchor { samples } => {
                    anchor = pos;
                    (0..samples).for_each(|_| emit(pos, q));
                }
                Seg::StepTo { to, hold_samples } => {
                    pos = to;
                    (0..hold_samples).for_each(|_| emit(pos, q));
                }
                Seg::MoveTo { to, samples } => {
                    let target = match to {
                        Target::Absolute(p) => p,
                        Target::Anchor => anchor,
                    };
                    for k in 0..samples {
                        pos = start_pos + (target - start_pos) * smoothstep(x(k, samples));
                        emit(pos, q);
                    }
                }
                Seg::Reorient { to, samples } => {
                    for k in 0..samples {
                        q = start_q.slerp(&to, smoothstep(x(k, samples)));
                        emit(pos, q);
                    }
                }
                Seg::Ramp {
                    dir,
                    v0,
                    v1,
                    samples,
                } => {
                    let duration = samples as f64 * h;
                    for k in 0..samples {
                        let x = x(k, samples);
                        let dist =
                            v0 * x * duration + (v1 - v0) * duration * smoothstep_integral(x);
                        pos = start_pos + dir * dist;
                        emit(pos, q);
                    }
                }
                Seg::Constant { dir, speed, until } => {
                    let per_sample = speed * h;
                    let samples = match until {
                        Until::ForceChange { max_travel, .. } => {
                            (max_travel / per_sample).ceil().max(1.0) as usize
                        }
                        Until::Travel { distance } => {
                            (distance / per_sample).round().max(1.0) as usize
                        }
                    };
                    for _ in 0..samples {
                        pos += dir * per_sample;
                        emit(pos, q);
                    }
                }
            }
        }
        Plan {
            sample_period_s: h,
            rows,
        }
    }
}

/// Default servo lag, s: the reference runs `speed · LEAD_TIME_S` past where the robot must
/// still be cruising. The default scenario's servo lags a constant-velocity reference by
/// `2ζ/ωn + τ = 2·0.7/(2π·8 Hz) + 8 ms ≈ 35.9 ms`.
pub const LEAD_TIME_S: f64 = 0.036;

/// Options of the [`CalibrationProgram`] program.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationOptions {
    /// Include the guarded contact phases (needs screens in the cell).
    pub contact: bool,
    /// Contact point of the tool (TCP), tool frame, m: screens are placed relative to it.
    pub tool_tip: Vector3<f64>,
    /// Reference step of each identification step, m.
    pub step_m: f64,
    /// Distance from the tool tip (in pose B) to each default screen, m.
    pub screen_distance_m: f64,
    /// Where the contact phases' screens stand (world): one per contact phase, each across a
    /// world axis (its normal within 5° of it). `None`: one per axis at `screen_distance_m` from
    /// the tool tip in pose B (walls on `+x` and `+y`, a floor). Unused without `contact`.
    pub screens: Option<Vec<Plane>>,
    /// Approach speed of the guarded moves, m/s.
    pub approach_speed_mps: f64,
    /// Force change that ends a guarded move (contact detected), N.
    pub contact_threshold_n: f64,
    /// Force change at which the press stops, N.
    pub press_force_n: f64,
    /// Cruise speed of the constant-velocity sweeps, m/s.
    pub sweep_speed_mps: f64,
    /// Distance the robot sweeps at cruise speed before slowing down, m.
    pub sweep_m: f64,
    /// Servo lag, s: the sweep's reference cruises `sweep_m + sweep_speed_mps · lead_time_s`, so
    /// the robot, lagging, still cruises over `sweep_m` (open loop).
    pub lead_time_s: f64,
    /// Which layout of the phases: the long program (default) or the compact one.
    pub schedule: Schedule,
    /// [`Schedule::Compact`]: speed of the diagonal sweep (norm of the velocity), m/s.
    pub diagonal_sweep_speed_mps: f64,
    /// [`Schedule::Compact`]: each contact phase starts this far in front of its screen (the
    /// unguarded move there trusts the cell's description of the surface to this margin), m.
    pub approach_margin_m: f64,
}

/// The layout of the calibration program's phases.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Schedule {
    /// Pose B first (hold, steps, one diagonal sweep, the contact with one oblique screen), then
    /// poses C and A: 14.9 s of robot time on the default cell (`--program
    /// calibration-compact`). Not yet the default: outside our model class (the PyBullet arm,
    /// the paper's compliant mount, an integral servo) its shorter records make the observer
    /// worse (docs/plans.md).
    Compact,
    /// The first version's program: poses A, C, B with 2 s holds, then per axis a step and a
    /// sweep, then the contacts, each approached from 25 mm: 45.1 s on the default cell
    /// (`--program calibration`, the default).
    #[default]
    Long,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        Self {
            contact: true,
            tool_tip: Vector3::zeros(),
            step_m: 0.01,
            screen_distance_m: 0.025,
            screens: None,
            approach_speed_mps: 0.015,
            contact_threshold_n: 3.0,
            press_force_n: 30.0,
            sweep_speed_mps: 0.3,
            sweep_m: 0.15,
            lead_time_s: LEAD_TIME_S,
            schedule: Schedule::Long,
            diagonal_sweep_speed_mps: 0.42,
            approach_margin_m: 0.008,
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
    if !(start.position.iter().all(|v| v.is_finite())
        && start.orientation.coords.iter().all(|v| v.is_finite()))
    {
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

/// The self-calibration motion program (SPEC §5), executed from its [`Plan`].
///
/// Two layouts ([`CalibrationOptions::schedule`]):
///
/// - [`Schedule::Compact`] (`--program calibration-compact`; `src/program/compact.rs` gives the
///   reasons): in pose B a 0.3 s hold (`pose_b`), per world axis a reference step (`step_x`…:
///   0.3 s rest, `+step_m`, 0.5 s hold, back, 0.5 s hold), one diagonal sweep out and back
///   (`sweep_xyz`), with contact the contact phase with the default screen across the diagonal
///   (`contact_xyz`: from 8 mm in front of it, 0.25 s baseline, guarded approach and a press
///   that loads every axis with `press_force_n`, 0.6 s hold, a retreat; given screens across
///   the axes make `contact_x`… instead), then pose C and pose A (`move_to_c`, `settle_c`,
///   `pose_c`, …: 1.3 s reorientation of 90°, 0.8 s settle, 1 s hold). 14.9 s of robot time on
///   the default cell, 12.2 s without contact.
/// - [`Schedule::Long`] (the default, `--program calibration`, the first version's): reorient to pose
///   A (`move_to_a`, 2.5 s), settle (`settle_a`, 0.7 s), hold
///   (`pose_a`, 2 s); the same to pose C (tool y vertical, beyond the paper: it gives tool y a
///   gravity change) and to pose B; per world axis a reference step (`step_x`…: 0.5 s hold,
///   `+step_m`, 1.2 s hold, back, 1.2 s hold —
///   first step to fit, second to validate) and a constant-velocity sweep (`sweep_x`…: away from
///   the screens at `sweep_speed_mps`, the reference cruising `sweep_m` plus the servo lag
///   `lead_time_s`, stop, hold 0.2 s, return in 0.8 s, hold 0.5 s); then, with contact, per
///   screen (`contact_x`…): 0.2 s baseline hold, a guarded move toward the screen (guard:
///   the force changes by the threshold), a slow guarded press (guard: `press_force_n`), a 1.2 s
///   hold, a 1 s retreat to the start. 45.1 s on the default cell, 31.3 s without contact.
///
/// By default, in pose B the tool points down: the z screen
/// is a floor, the x and y screens are walls on the `+x` and `+y` sides.
///
/// The program is open loop: [`CalibrationProgram::plan`] is the plan `forcefuse plan` exports,
/// and the program executes it by the guard rule ([`PlanExecutor`]).
#[derive(Clone, Debug)]
pub struct CalibrationProgram {
    executor: PlanExecutor,
}

impl CalibrationProgram {
    /// The program for a cell whose current reading is `start` (its start pose), sampled at
    /// `h` s.
    pub fn new(start: &Sample, h: f64, options: &CalibrationOptions) -> Result<Self, ProgramError> {
        check_start(start, &options.tool_tip)?;
        let (plan, screens) = calibration_plan(start.position, start.orientation, h, options)?;
        Ok(Self {
            executor: PlanExecutor::from_planner(plan, screens),
        })
    }

    /// The plan this program executes.
    pub fn plan(&self) -> &Plan {
        self.executor.plan()
    }
}

/// Smallest component of an all-axes screen's unit normal along each world axis: the press
/// then loads every axis with at least 0.3 of its force.
const ALL_AXES_MIN_COMPONENT: f64 = 0.3;

/// The contact phase a screen gives and the unit direction of the move toward it: a screen whose
/// normal is within 5° of a world axis stands across that axis (`contact_x`…, the move along
/// the axis); one whose normal has a component of at least [`ALL_AXES_MIN_COMPONENT`] along
/// every world axis loads all three at once (`contact_xyz`, the move along the normal: the
/// servo's deflection on each axis under its share of the force gives the three stiffnesses).
/// Any other screen is an error.
fn screen_kind(index: usize, plane: &Plane) -> Result<(Phase, Vector3<f64>), ProgramError> {
    let n = plane.normal;
    let norm = n.norm();
    let bad = |reason: String| ProgramError::InvalidParameter {
        name: "screens",
        reason: format!("screen {index}: {reason}"),
    };
    if !(norm.is_finite() && norm > 0.0 && plane.point.iter().all(|v| v.is_finite())) {
        return Err(bad("needs a finite point and a non-zero normal".to_string()));
    }
    let n = n / norm;
    let i = n.iamax();
    let axis = Axis::ALL[i];
    if n[i].abs() >= 5f64.to_radians().cos() {
        return Ok((Phase::Contact(axis), -axis.unit() * n[i].signum()));
    }
    if n.iter().all(|c| c.abs() >= ALL_AXES_MIN_COMPONENT) {
        return Ok((Phase::ContactAll, -n));
    }
    Err(bad(format!(
        "normal {:?} is neither within 5° of a world axis (a contact across that axis) nor \
         loads every world axis (each component of the unit normal at least \
         {ALL_AXES_MIN_COMPONENT}: one contact for the three stiffnesses)",
        [n.x, n.y, n.z]
    )))
}

/// The calibration program's plan from the start pose `p0`, `q0` at period `h`, and the
/// screens it expects.
pub(crate) fn calibration_plan(
    p0: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    h: f64,
    options: &CalibrationOptions,
) -> Result<(Plan, Vec<Plane>), ProgramError> {
    options.validate()?;
    if options.schedule == Schedule::Compact {
        return compact::compact_plan(p0, q0, h, options);
    }
    let tip_b = p0 + pose_b() * options.tool_tip;
    // The free-motion part sweeps away from the default screens unless the cell gives others.
    let mut seq = free_motion(p0, h, options, &[])?;
    let contacts = if options.contact {
        let planes = match &options.screens {
            Some(list) => list.clone(),
            None => default_screens(&seq.plan(p0, q0), tip_b, options),
        };
        contact_screens(tip_b, &planes, options)?
    } else {
        Vec::new()
    };
    if options.screens.is_some() {
        let away: Vec<(Axis, Vector3<f64>)> = Axis::ALL
            .iter()
            .filter_map(|&a| {
                contacts
                    .iter()
                    .find_map(|c| c.away_along(a))
                    .map(|d| (a, d))
            })
            .collect();
        seq = free_motion(p0, h, options, &away)?;
    }
    let mut screens = Vec::new();
    for contact in &contacts {
        push_contact(&mut seq, contact, p0, options);
        screens.push(contact.plane);
    }
    let plan = seq.plan(p0, q0);
    check_swept_path(&plan, &options.tool_tip, &contacts)?;
    Ok((plan, screens))
}

/// The direction from the tool tip in pose B toward the default screen across `axis`: walls on
/// `+x` and `+y`, a floor below.
fn default_screen_direction(axis: Axis) -> Vector3<f64> {
    if axis == Axis::Z {
        -axis.unit()
    } else {
        axis.unit()
    }
}

/// The program up to the contact phases: the reorientations to poses A, C and B with their
/// holds, then per world axis the identification step and the sweep, away from the screen
/// across that axis where `away` names one (else away from the default screen).
fn free_motion(
    p0: Vector3<f64>,
    h: f64,
    options: &CalibrationOptions,
    away: &[(Axis, Vector3<f64>)],
) -> Result<Sequencer, ProgramError> {
    let mut seq = Sequencer::new(h)?;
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
        let dir = away
            .iter()
            .find(|a| a.0 == axis)
            .map_or(-default_screen_direction(axis), |a| a.1);
        push_sweep(&mut seq, dir, p0, options);
    }
    Ok(seq)
}

/// The default screens, planned for the tool's geometry: one per world axis (walls on `+x` and
/// `+y`, a floor), each `screen_distance_m` from the tool tip in pose B, or farther where the
/// free-motion part of the program (`free`, its plan) would carry the tip closer: a tip away
/// from the tool-frame origin sweeps an arc around it in the reorientations, and the screen then
/// stands beyond that arc's reach toward it by the clearance the default keeps over the
/// identification step (`screen_distance_m − step_m`).
fn default_screens(free: &Plan, tip_b: Vector3<f64>, options: &CalibrationOptions) -> Vec<Plane> {
    Axis::ALL
        .iter()
        .map(|&axis| default_screen_toward(free, tip_b, default_screen_direction(axis), options))
        .collect()
}

/// A default screen in the unit direction `dir` from the tool tip in pose B (`tip_b`), facing
/// it: `screen_distance_m` away, or farther where the free motion (`free`, its plan) carries the
/// tip closer, by the clearance the default keeps over the identification step
/// (`screen_distance_m − step_m`).
fn default_screen_toward(
    free: &Plan,
    tip_b: Vector3<f64>,
    dir: Vector3<f64>,
    options: &CalibrationOptions,
) -> Plane {
    let clearance = options.screen_distance_m - options.step_m;
    let reach = free
        .rows
        .iter()
        .map(|row| (row.position_ref + row.orientation_ref * options.tool_tip - tip_b).dot(&dir))
        .fold(0.0, f64::max);
    // Within rounding of the default (a bare tip's reach is the step itself).
    let needed = reach + clearance;
    let distance = if needed > options.screen_distance_m + PRE_APPROACH_MIN_M {
        needed
    } else {
        options.screen_distance_m
    };
    Plane {
        point: tip_b + dir * distance,
        normal: -dir,
    }
}

/// Checks the plan's reference path against the screens: neither the tool tip nor the
/// tool-frame origin may pass behind a screen's surface at any row, except in the contact phase
/// made for that screen (whose guarded move goes toward it on purpose and stops at the contact).
/// The reorientations matter most: a tip `tool_tip` (tool frame, m) away from the origin sweeps
/// an arc of that radius around it. The error names the deepest point.
fn check_swept_path(
    plan: &Plan,
    tool_tip: &Vector3<f64>,
    contacts: &[ContactScreen],
) -> Result<(), ProgramError> {
    let normals: Vec<Vector3<f64>> = contacts
        .iter()
        .map(|c| c.plane.normal.normalize())
        .collect();
    let mut deepest: Option<ProgramError> = None;
    let mut worst = 0.0;
    for row in &plan.rows {
        let tip = row.position_ref + row.orientation_ref * tool_tip;
        for (contact, n) in contacts.iter().zip(&normals) {
            if row.phase == contact.phase {
                continue;
            }
            let plane = contact.plane;
            for (point, name) in [(tip, "tool tip"), (row.position_ref, "tool-frame origin")] {
                let depth = -(point - plane.point).dot(n);
                if depth > worst {
                    worst = depth;
                    deepest = Some(ProgramError::SweptThroughScreen {
                        phase: row.phase,
                        t: row.t,
                        point: name,
                        depth_m: depth,
                        axis: contact.name(),
                        screen_point: plane.point.into(),
                    });
                }
            }
        }
    }
    deepest.map_or(Ok(()), Err)
}

/// A contact phase's screen.
#[derive(Clone, Copy, Debug)]
struct ContactScreen {
    /// Its contact phase: across one world axis (`contact_x`…) or loading all three
    /// (`contact_xyz`).
    phase: Phase,
    /// Unit direction of the move toward it.
    dir: Vector3<f64>,
    /// Distance from the tool tip in pose B along `dir`, m.
    distance: f64,
    /// The screen.
    plane: Plane,
}

impl ContactScreen {
    /// Its name in messages: the world axis it stands across, or `xyz`.
    fn name(&self) -> &'static str {
        self.phase.axis().map_or("xyz", Axis::name)
    }

    /// Sort key: the per-axis screens in axis order, an all-axes screen after them.
    fn order(&self) -> usize {
        self.phase.axis().map_or(3, Axis::index)
    }

    /// Force change at which its press stops, N: `press_force_n` along a world axis, or, for an
    /// all-axes screen, along the normal so that every axis gets at least `press_force_n`.
    fn press_force(&self, options: &CalibrationOptions) -> f64 {
        if self.phase.axis().is_some() {
            return options.press_force_n;
        }
        let least = self.dir.iter().fold(1.0f64, |m, c| m.min(c.abs()));
        options.press_force_n / least
    }

    /// The direction of the free-motion sweep along `axis` that moves away from it, if it
    /// faces that axis.
    fn away_along(&self, axis: Axis) -> Option<Vector3<f64>> {
        match self.phase.axis() {
            Some(a) if a == axis => Some(-self.dir),
            Some(_) => None,
            None => Some(-axis.unit() * self.dir[axis.index()].signum()),
        }
    }
}

/// The contact phases' screens, in axis order (an all-axes screen last).
fn contact_screens(
    tip_b: Vector3<f64>,
    planes: &[Plane],
    options: &CalibrationOptions,
) -> Result<Vec<ContactScreen>, ProgramError> {
    let mut out: Vec<ContactScreen> = Vec::new();
    for (index, plane) in planes.iter().enumerate() {
        let (phase, dir) = screen_kind(index, plane)?;
        let n = plane.normal.normalize();
        let distance = (tip_b - plane.point).dot(&n) / -dir.dot(&n);
        let screen = ContactScreen {
            phase,
            dir,
            distance,
            plane: *plane,
        };
        let bad = |reason: String| ProgramError::InvalidParameter {
            name: "screens",
            reason: format!("screen {index} (across {}): {reason}", screen.name()),
        };
        if out.iter().any(|c| c.phase == phase) {
            return Err(bad("a second screen across the same axis".to_string()));
        }
        if out
            .iter()
            .any(|c| (c.phase == Phase::ContactAll) != (phase == Phase::ContactAll))
        {
            return Err(bad(
                "a screen loading every axis replaces the per-axis ones: give one or the other"
                    .to_string(),
            ));
        }
        if distance.is_nan() || distance <= options.step_m {
            return Err(bad(format!(
                "the tool tip in pose B is {distance:.4} m from it: the identification step of \
                 {} m would reach it (it must be in front of the tool, farther than the step)",
                options.step_m
            )));
        }
        out.push(screen);
    }
    out.sort_by_key(ContactScreen::order);
    Ok(out)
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
        non_negative_param("lead_time_s", self.lead_time_s)?;
        positive_param("diagonal_sweep_speed_mps", self.diagonal_sweep_speed_mps)?;
        positive_param("approach_margin_m", self.approach_margin_m)?;
        if self.press_force_n <= self.contact_threshold_n {
            return Err(ProgramError::InvalidParameter {
                name: "press_force_n",
                reason: "must exceed contact_threshold_n".to_string(),
            });
        }
        if self.screens.is_none() && self.step_m >= self.screen_distance_m {
            return Err(ProgramError::InvalidParameter {
                name: "step_m",
                reason: "the identification step would reach the screen".to_string(),
            });
        }
        Ok(())
    }
}

fn non_negative_param(name: &'static str, v: f64) -> Result<f64, ProgramError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(ProgramError::InvalidParameter {
            name,
            reason: format!("must be finite and >= 0, got {v}"),
        })
    }
}

/// Hold time after each identification step, s (also the contact hold).
const STEP_HOLD_S: f64 = 1.2;

/// The identification step along `axis` from `p0`: 0.5 s hold, `+step_m`, hold, back, hold.
fn push_step(seq: &mut Sequencer, axis: Axis, p0: Vector3<f64>, step_m: f64) {
    push_step_timed(seq, axis, p0, step_m, 0.5, STEP_HOLD_S);
}

/// The identification step along `axis` from `p0`: `pre_s` hold, `+step_m`, `hold_s` hold,
/// back, `hold_s` hold.
fn push_step_timed(
    seq: &mut Sequencer,
    axis: Axis,
    p0: Vector3<f64>,
    step_m: f64,
    pre_s: f64,
    hold_s: f64,
) {
    let phase = Phase::Step(axis);
    let samples = seq.secs(pre_s);
    seq.push(phase, Seg::Hold { samples });
    let to = p0 + axis.unit() * step_m;
    let hold_samples = seq.secs(hold_s);
    seq.push(phase, Seg::StepTo { to, hold_samples });
    seq.push(
        phase,
        Seg::StepTo {
            to: p0,
            hold_samples,
        },
    );
}

/// A constant-velocity sweep along the unit `dir` (a world axis, away from the screens) and back
/// to `p0`: what the sensors sample while cruising (the ripple of the held reference, through
/// their lags). The reference cruises `sweep_m` plus the servo lag, open loop.
fn push_sweep(
    seq: &mut Sequencer,
    dir: Vector3<f64>,
    p0: Vector3<f64>,
    options: &CalibrationOptions,
) {
    let axis = Axis::ALL[dir.iamax()];
    let phase = Phase::Sweep(axis);
    let v = options.sweep_speed_mps;
    let ramp = seq.secs(0.2);
    seq.push(phase, Seg::ramp(dir, 0.0, v, ramp));
    let ramp_dist = 0.5 * v * ramp as f64 * seq.h;
    let distance = (options.sweep_m + v * options.lead_time_s - ramp_dist).max(0.0);
    seq.push(
        phase,
        Seg::Constant {
            dir,
            speed: v,
            until: Until::Travel { distance },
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

/// The guarded contact along the unit `dir` toward a screen `distance` m from the tool tip:
/// baseline hold, guarded approach (ramp and constant speed, guard: the contact threshold), a
/// guarded press (guard: the press force), hold, retreat to the anchor.
/// A screen less than this farther than `screen_distance_m` is approached guarded all the way
/// (no pre-approach for a rounding difference), m.
const PRE_APPROACH_MIN_M: f64 = 1e-6;

fn push_contact(
    seq: &mut Sequencer,
    contact: &ContactScreen,
    p0: Vector3<f64>,
    options: &CalibrationOptions,
) {
    let (phase, dir, distance) = (contact.phase, contact.dir, contact.distance);
    let v = options.approach_speed_mps;
    let samples = seq.secs(0.2);
    seq.push(phase, Seg::Anchor { samples });
    // A screen farther than `screen_distance_m` (placed beyond a long tip's swept reach, or
    // given so by the cell): the reference first moves, unguarded and no faster than the
    // sweeps, to `screen_distance_m` before it, and settles there; the guarded approach at
    // `approach_speed_mps` covers only the last part.
    let pre = distance - options.screen_distance_m;
    let distance = if pre > PRE_APPROACH_MIN_M {
        let move_s = (2.0 * pre / options.sweep_speed_mps).max(0.5);
        let samples = seq.secs(move_s);
        seq.push(
            phase,
            Seg::MoveTo {
                to: Target::Absolute(p0 + dir * pre),
                samples,
            },
        );
        let samples = seq.secs(0.3);
        seq.push(phase, Seg::Hold { samples });
        options.screen_distance_m
    } else {
        distance
    };
    seq.push_guarded(
        phase,
        Seg::ramp(dir, 0.0, v, samples),
        options.contact_threshold_n,
    );
    push_approach_and_press(seq, contact, 2.0 * distance, 2.0 * distance, options);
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
}

/// The constant-speed guarded moves of a contact phase toward its screen: the approach until
/// the force changes by the contact threshold, then the press until it changes by the screen's
/// press force ([`ContactScreen::press_force`]), over at most `approach_travel` and
/// `press_travel` m.
fn push_approach_and_press(
    seq: &mut Sequencer,
    contact: &ContactScreen,
    approach_travel: f64,
    press_travel: f64,
    options: &CalibrationOptions,
) {
    for (threshold, max_travel) in [
        (options.contact_threshold_n, approach_travel),
        (contact.press_force(options), press_travel),
    ] {
        seq.push(
            contact.phase,
            Seg::Constant {
                dir: contact.dir,
                speed: options.approach_speed_mps,
                until: Until::ForceChange {
                    threshold,
                    max_travel,
                },
            },
        );
    }
}

impl MotionProgram for CalibrationProgram {
    fn screens(&self) -> &[Plane] {
        self.executor.screens()
    }
    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
        self.executor.next(last)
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
    /// Cruise time of the reference before it reaches the default screen, s (places the screen
    /// when `screen` is `None`; unused otherwise).
    pub cruise_time_s: f64,
    /// The screen (world), facing the approach (its normal within 5° of the reverse of the
    /// approach direction). `None`: across the approach, `accel_time_s` of acceleration and
    /// `cruise_time_s` of cruise from the tool tip.
    pub screen: Option<Plane>,
    /// Servo lag, s: the reference cruises `speed_mps · lead_time_s` past the surface before it
    /// stops (the planned lead), so the robot, lagging by about that, strikes at cruise speed.
    pub lead_time_s: f64,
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
            screen: None,
            lead_time_s: LEAD_TIME_S,
            stop_depth_m: 0.006,
            slide_m: 0.04,
            retreat: true,
        }
    }
}

/// Free motion toward a screen, impact, and motion in contact (SPEC §6), position controlled,
/// executed from its [`Plan`] (open loop: the plan is exactly what the robot is sent).
///
/// In pose B (reoriented first if the start is not pose B): accelerate smoothly to the cruise
/// speed toward the screen (`accelerate`), cruise until the *reference* is `speed ·
/// lead_time_s` past the surface (`cruise`; the robot lags the reference by about that, ~11 mm
/// at 300 mm/s on the default cell, so it strikes at the full cruise speed), stop the reference
/// smoothly and bring it back to `stop_depth_m` past the surface (`press`, 0.04 s + 0.3 s), hold
/// (`contact`, 0.75 s), slide tangentially by `slide_m` and back (`slide`, `slide_back`, 1 s
/// each), hold (`contact_hold`, 0.5 s), and retreat 50 mm off the surface (`retreat`, 0.8 s).
#[derive(Clone, Debug)]
pub struct FreeContact {
    executor: PlanExecutor,
}

impl FreeContact {
    /// The program for a cell whose current reading is `start` (its start pose), sampled at
    /// `h` s.
    pub fn new(start: &Sample, h: f64, options: &FreeContactOptions) -> Result<Self, ProgramError> {
        check_start(start, &options.tool_tip)?;
        let (plan, screen) = free_contact_plan(start.position, start.orientation, h, options)?;
        Ok(Self {
            executor: PlanExecutor::from_planner(plan, vec![screen]),
        })
    }

    /// The plan this program executes.
    pub fn plan(&self) -> &Plan {
        self.executor.plan()
    }
}

/// Distance along the unit `dir` from `from` to `plane` (through a plane whose normal faces
/// `dir` within 5°); an error otherwise or when `from` is not in front of it.
fn distance_to_screen(
    from: Vector3<f64>,
    dir: Vector3<f64>,
    plane: &Plane,
) -> Result<f64, ProgramError> {
    let bad = |reason: String| ProgramError::InvalidParameter {
        name: "screen",
        reason,
    };
    let norm = plane.normal.norm();
    if !(norm.is_finite() && norm > 0.0 && plane.point.iter().all(|v| v.is_finite())) {
        return Err(bad("needs a finite point and a non-zero normal".to_string()));
    }
    let n = plane.normal / norm;
    if -dir.dot(&n) < 5f64.to_radians().cos() {
        return Err(bad(format!(
            "normal {:?} does not face the approach {:?} (within 5°)",
            [n.x, n.y, n.z],
            [dir.x, dir.y, dir.z]
        )));
    }
    let distance = (from - plane.point).dot(&n) / -dir.dot(&n);
    if distance.is_nan() || distance <= 0.0 {
        return Err(bad(format!(
            "the tool tip is not in front of it (distance {distance:.4} m)"
        )));
    }
    Ok(distance)
}

/// The free-contact program's plan from the start pose `p0`, `q0` at period `h`, and its screen.
pub(crate) fn free_contact_plan(
    p0: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    h: f64,
    options: &FreeContactOptions,
) -> Result<(Plan, Plane), ProgramError> {
    let v = positive_param("speed_mps", options.speed_mps)?;
    positive_param("accel_time_s", options.accel_time_s)?;
    positive_param("cruise_time_s", options.cruise_time_s)?;
    non_negative_param("lead_time_s", options.lead_time_s)?;
    positive_param("stop_depth_m", options.stop_depth_m)?;
    positive_param("slide_m", options.slide_m)?;
    let mut seq = Sequencer::new(h)?;
    if q0.angle_to(&pose_b()) > 1e-6 {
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
    let tip_b = p0 + pose_b() * options.tool_tip;
    let screen = options.screen.unwrap_or(Plane {
        point: tip_b + dir * (accel_dist + v * options.cruise_time_s),
        normal: -dir,
    });
    let surface_dist = distance_to_screen(tip_b, dir, &screen)?;
    let cruise = surface_dist + v * options.lead_time_s - accel_dist;
    if cruise.is_nan() || cruise <= 0.0 {
        return Err(ProgramError::InvalidParameter {
            name: "screen",
            reason: format!(
                "the surface is {surface_dist:.4} m from the tool tip: accelerating to \
                 {v} m/s takes {accel_dist:.4} m"
            ),
        });
    }
    seq.push(Phase::Accelerate, Seg::ramp(dir, 0.0, v, accel_samples));
    seq.push(
        Phase::Cruise,
        Seg::Constant {
            dir,
            speed: v,
            until: Until::Travel { distance: cruise },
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
    Ok((seq.plan(p0, q0), screen))
}

impl MotionProgram for FreeContact {
    fn screens(&self) -> &[Plane] {
        self.executor.screens()
    }
    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
        self.executor.next(last)
    }
}
