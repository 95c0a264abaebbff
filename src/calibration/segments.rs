//! Where the calibration's windows are in a log: static holds, identification steps, contact
//! holds. Two ways: by the `phase` column the calibration program writes, or, without it, by
//! detection from the reference and the sensor signals.
//!
//! Holds, steps and phases are found from the *commanded* signals only: the position reference
//! and the commanded orientation ([`Log::commanded_orientation`], the `qref_*` columns, or the
//! measured orientation standing in for a log without them). A real arm's measured orientation
//! moves a few µrad every sample; gravity and frame changes use the measured orientation.

use nalgebra::{UnitQuaternion, Vector3};

use super::CalibrationError;
use crate::frames::Axis;
use crate::log::Log;
use crate::phase::{Phase, Pose};
use crate::stats::{mean, variance_of};

/// A run of rows `[start, end)` of one log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Window {
    /// Phase the rows belong to (the `phase` column, or a detected name such as `static_3`).
    pub phase: String,
    /// First row (inclusive).
    pub start: usize,
    /// One past the last row.
    pub end: usize,
}

impl Window {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// Whether the window holds no row.
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }
}

/// One identification step record along a world axis: a static hold, a reference step, a hold,
/// the step back and a hold.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StepRecord {
    /// World axis of the step.
    pub axis: Axis,
    /// The whole record, from the static hold before the first step to the end of the last hold.
    pub record: Window,
    /// The static hold before the first step.
    pub pre: Window,
    /// Rows at which the reference jumps: the step (fit) and the step back (validation).
    pub jumps: [usize; 2],
}

/// One contact record along a world axis: rest before the phase, hold at rest in contact.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ContactRecord {
    /// World axis of the contact.
    pub axis: Axis,
    /// Rest in free space just before the approach.
    pub baseline: Window,
    /// Rest in contact, pressed against the screen.
    pub hold: Window,
}

/// How the windows were found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentSource {
    /// From the log's `phase` column.
    PhaseColumn,
    /// Detected from the signals (the log has no `phase` column).
    Detected,
}

/// The calibration's windows in a log.
#[derive(Clone, Debug, PartialEq)]
pub struct Segmentation {
    /// How they were found.
    pub source: SegmentSource,
    /// Static holds (any number of poses).
    pub statics: Vec<Window>,
    /// One step record per world axis x, y, z.
    pub steps: [StepRecord; 3],
    /// Contact records, at most one per world axis.
    pub contacts: Vec<ContactRecord>,
}

/// Largest reference change per sample still counted as "constant", m.
const CONSTANT_REF_M: f64 = 1e-9;
/// Largest distance of the measured orientation from where a detected static hold ends, for
/// the hold's rows to count as settled, rad (a tilt of 1 mrad changes gravity along an axis by
/// 0.01 m/s², the offsets' accuracy bar).
const SETTLED_ORIENTATION_RAD: f64 = 1e-3;
/// Largest commanded-orientation change per sample still counted as "constant", rad.
const CONSTANT_ORIENTATION_RAD: f64 = 1e-9;

fn ref_step(log: &Log, k: usize) -> Vector3<f64> {
    log.position_ref[k] - log.position_ref[k - 1]
}

/// Rows `k` in `[start, end)` where the reference jumps along `axis` by more than half the
/// largest change in the window (and by more than 1 µm).
fn jumps_in(log: &Log, start: usize, end: usize, axis: Axis) -> Vec<usize> {
    let axis = axis.index();
    let lo = start.max(1);
    let largest = (lo..end)
        .map(|k| ref_step(log, k)[axis].abs())
        .fold(0.0, f64::max);
    if largest <= 1e-6 {
        return Vec::new();
    }
    (lo..end)
        .filter(|&k| ref_step(log, k)[axis].abs() > 0.5 * largest)
        .collect()
}

/// Maximal runs of constant reference (position and commanded orientation) within
/// `[start, end)`.
fn constant_runs(log: &Log, start: usize, end: usize) -> Vec<(usize, usize)> {
    let q_ref = log.commanded_orientation();
    let mut runs = Vec::new();
    let mut run_start = start;
    for k in (start + 1)..end {
        let moved = ref_step(log, k).norm() > CONSTANT_REF_M
            || q_ref[k].angle_to(&q_ref[k - 1]) > CONSTANT_ORIENTATION_RAD;
        if moved {
            runs.push((run_start, k));
            run_start = k;
        }
    }
    if end > run_start {
        runs.push((run_start, end));
    }
    runs
}

/// Checks a step record: two jumps, a static hold before, and the robot followed.
fn step_record(
    log: &Log,
    phase: &str,
    axis: Axis,
    start: usize,
    end: usize,
    h: f64,
) -> Result<StepRecord, CalibrationError> {
    let jumps = jumps_in(log, start, end, axis);
    let no_motion = |reason: String| CalibrationError::NoMotion {
        phase: phase.to_string(),
        reason,
    };
    if jumps.is_empty() {
        return Err(no_motion(format!(
            "the position reference never steps along {axis}"
        )));
    }
    if jumps.len() != 2 {
        return Err(CalibrationError::Degenerate {
            phase: phase.to_string(),
            reason: format!(
                "expected two reference steps along {axis} (fit and validation), found {}",
                jumps.len()
            ),
        });
    }
    let (j0, j1) = (jumps[0], jumps[1]);
    let min_hold = (0.1 / h).ceil() as usize;
    if j0 - start < min_hold || j1 - j0 < 2 * min_hold || end - j1 < 2 * min_hold {
        return Err(CalibrationError::Degenerate {
            phase: phase.to_string(),
            reason: "holds before, between or after the steps are shorter than 0.1–0.2 s"
                .to_string(),
        });
    }
    // The robot must follow the step: measured travel at the end of the first hold.
    let i = axis.index();
    let jump = log.position_ref[j0][i] - log.position_ref[j0 - 1][i];
    let travel = log.position[j1 - 1][i] - log.position[j0 - 1][i];
    if (travel / jump).is_nan() || travel / jump <= 0.5 {
        return Err(no_motion(format!(
            "the reference stepped by {jump:.4} m along {axis} but the measured position moved \
             {travel:.4} m"
        )));
    }
    Ok(StepRecord {
        axis,
        record: Window {
            phase: phase.to_string(),
            start,
            end,
        },
        pre: Window {
            phase: phase.to_string(),
            start,
            end: j0,
        },
        jumps: [j0, j1],
    })
}

/// The rest before a contact and the rest in contact, from the constant-reference runs of a
/// contact phase: the first run is the baseline; the hold is the later run (of at least
/// 0.15 s) whose force differs most from the baseline's. The settling part of each is dropped
/// (first half of the baseline, first third of the hold).
fn contact_record(
    log: &Log,
    phase: &str,
    axis: Axis,
    start: usize,
    end: usize,
    h: f64,
) -> Result<ContactRecord, CalibrationError> {
    let runs = constant_runs(log, start, end);
    let degenerate = |reason: &str| CalibrationError::Degenerate {
        phase: phase.to_string(),
        reason: reason.to_string(),
    };
    let Some(&(b0, b1)) = runs.first() else {
        return Err(degenerate("empty contact phase"));
    };
    let min = (0.05 / h).ceil() as usize;
    // The hold in contact: of the later runs long enough to hold, the one whose force moved
    // farthest from the baseline's (a rest after the retreat, or a settle before the guarded
    // approach, is in free space: its force is the baseline's, however long it lasts).
    let force = |k: usize| log.force[k];
    let base_force = mean(b0 + (b1 - b0) / 2..b1, force);
    let pressed =
        |&&(a, b): &&(usize, usize)| (mean(a + (b - a) / 3..b, force) - base_force).norm();
    let Some(&(c0, c1)) = runs
        .iter()
        .skip(1)
        .filter(|(a, b)| b - a >= 3 * min)
        .max_by(|x, y| pressed(x).total_cmp(&pressed(y)))
        .or_else(|| runs.iter().skip(1).max_by_key(|(a, b)| b - a))
    else {
        return Err(degenerate("no hold in contact after the approach"));
    };
    if b1 - b0 < 2 * min || c1 - c0 < 3 * min {
        return Err(degenerate(
            "the rest before the approach or the hold in contact is too short",
        ));
    }
    Ok(ContactRecord {
        axis,
        baseline: Window {
            phase: phase.to_string(),
            start: b0 + (b1 - b0) / 2,
            end: b1,
        },
        hold: Window {
            phase: phase.to_string(),
            start: c0 + (c1 - c0) / 3,
            end: c1,
        },
    })
}

/// Median sample period of the log, s.
pub(crate) fn sample_period(log: &Log) -> f64 {
    let mut steps: Vec<f64> = log.t.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.is_empty() {
        return f64::NAN;
    }
    steps.sort_by(f64::total_cmp);
    steps[steps.len() / 2]
}

/// Windows from the `phase` column: every `pose_*` phase is a static hold (`pose_a` and `pose_b`
/// are required), `step_x/y/z` are the step records (their holds before the step are static
/// holds too), `contact_x/y/z` the optional contact records.
pub fn from_phases(log: &Log) -> Result<Segmentation, CalibrationError> {
    let h = sample_period(log);
    let segments = log.segments();
    let find = |phase: Phase| segments.iter().find(|s| s.name == phase.name());
    let mut statics = Vec::new();
    for required in [Phase::Hold(Pose::A), Phase::Hold(Pose::B)] {
        if find(required).is_none() {
            return Err(CalibrationError::MissingPhase {
                phase: required.to_string(),
            });
        }
    }
    let is_hold = |name: &str| matches!(Phase::from_name(name), Some(Phase::Hold(_)));
    for s in segments.iter().filter(|s| is_hold(&s.name)) {
        statics.push(Window {
            phase: s.name.clone(),
            start: s.start,
            end: s.end,
        });
    }
    let step = |axis: Axis| {
        let phase = Phase::Step(axis);
        let s = find(phase).ok_or_else(|| CalibrationError::MissingPhase {
            phase: phase.to_string(),
        })?;
        step_record(log, phase.name(), axis, s.start, s.end, h)
    };
    let steps = [step(Axis::X)?, step(Axis::Y)?, step(Axis::Z)?];
    statics.extend(steps.iter().map(|s| s.pre.clone()));
    let mut contacts = Vec::new();
    for axis in Axis::ALL {
        let phase = Phase::Contact(axis);
        if let Some(s) = find(phase) {
            contacts.push(contact_record(log, phase.name(), axis, s.start, s.end, h)?);
        }
    }
    // A contact loading every axis gives each of them a record on the same windows.
    if let Some(s) = find(Phase::ContactAll) {
        if !contacts.is_empty() {
            return Err(CalibrationError::Degenerate {
                phase: Phase::ContactAll.to_string(),
                reason: "the log has per-axis contact phases too: give one or the other".into(),
            });
        }
        for axis in Axis::ALL {
            let name = Phase::ContactAll.name();
            contacts.push(contact_record(log, name, axis, s.start, s.end, h)?);
        }
    }
    Ok(Segmentation {
        source: SegmentSource::PhaseColumn,
        statics,
        steps,
        contacts,
    })
}

/// Activity of the sensors over rows `[a, b)`: the largest variance among the force axes (N²)
/// and the accelerometer axes (V², scaled to be comparable across runs by the same measure).
fn activity(log: &Log, a: usize, b: usize) -> (f64, f64) {
    let force = (0..3)
        .map(|i| variance_of((a..b).map(|k| log.force[k][i])))
        .fold(0.0, f64::max);
    let accel = log
        .accelerometers
        .iter()
        .flat_map(|acc| (0..3).map(move |i| variance_of((a..b).map(|k| acc[k][i]))))
        .fold(0.0, f64::max);
    (force, accel)
}

/// Whether rows `[a, b)` lie in a step record after its first jump.
fn in_step(steps: &[StepRecord; 3], a: usize, b: usize) -> bool {
    steps
        .iter()
        .any(|s| a >= s.record.start && b <= s.record.end && a >= s.jumps[0])
}

/// Rows at which the reference jumps: single-sample changes larger than half the largest one
/// (and the largest more than 1 mm).
fn reference_jumps(log: &Log) -> Vec<usize> {
    let n = log.len();
    let largest = (1..n).map(|k| ref_step(log, k).norm()).fold(0.0, f64::max);
    if largest > 1e-3 {
        (1..n)
            .filter(|&k| ref_step(log, k).norm() > 0.5 * largest)
            .collect()
    } else {
        Vec::new()
    }
}

/// One step record per world axis: the first pair of reference jumps along the axis, there
/// and back, each record from the start of the constant run before the first jump to the end
/// of the run after the second.
fn detect_steps(
    log: &Log,
    runs: &[(usize, usize)],
    jumps: &[usize],
    h: f64,
) -> Result<[StepRecord; 3], CalibrationError> {
    let mut steps: [Option<StepRecord>; 3] = [None, None, None];
    let mut i = 0;
    while i + 1 < jumps.len() {
        let (j0, j1) = (jumps[i], jumps[i + 1]);
        let d = ref_step(log, j0);
        let c = d.iamax();
        let axis = Axis::ALL[c];
        let back = ref_step(log, j1);
        if back.iamax() == c && back[c] * d[c] < 0.0 {
            let pre = runs.iter().find(|(a, b)| *a < j0 && *b == j0);
            let post = runs.iter().find(|(a, _)| *a == j1);
            if let (Some(&(a, _)), Some(&(_, b))) = (pre, post)
                && steps[c].is_none()
            {
                let name = Phase::Step(axis).name();
                steps[c] = Some(step_record(log, name, axis, a, b, h)?);
            }
            i += 2;
        } else {
            i += 1;
        }
    }
    let missing = |axis: Axis| CalibrationError::NoMotion {
        phase: format!("{} (detected)", Phase::Step(axis)),
        reason: format!("no reference step along {axis} and back was found"),
    };
    let [x, y, z] = steps;
    Ok([
        x.ok_or_else(|| missing(Axis::X))?,
        y.ok_or_else(|| missing(Axis::Y))?,
        z.ok_or_else(|| missing(Axis::Z))?,
    ])
}

/// Contact records, at most one per world axis, sorted by axis, and the start rows of every
/// constant run taken for a contact hold: a constant run of at least `min_len` rows after a
/// slow move (no jump), in the same commanded orientation, whose force moved by more than 5 N
/// from the rest (at least 0.15 s) before it.
fn detect_contacts(
    log: &Log,
    runs: &[(usize, usize)],
    jumps: &[usize],
    steps: &[StepRecord; 3],
    min_len: usize,
    h: f64,
) -> (Vec<ContactRecord>, Vec<usize>) {
    let q_ref = log.commanded_orientation();
    let min_rest = (0.15 / h).round() as usize;
    let mut contacts: Vec<ContactRecord> = Vec::new();
    let mut contact_runs: Vec<usize> = Vec::new();
    for (ci, &(c0, c1)) in runs.iter().enumerate() {
        if c1 - c0 < min_len || in_step(steps, c0, c1) {
            continue;
        }
        let Some(&(a0, a1)) = runs[..ci].iter().rev().find(|(a, b)| b - a >= min_rest) else {
            continue;
        };
        let slow = jumps.iter().all(|&j| j < a1 || j >= c0);
        let same_pose = q_ref[a1 - 1].angle_to(&q_ref[c0]) < 1e-3;
        let moved = log.position_ref[c0] - log.position_ref[a1 - 1];
        let force = |k: usize| log.force[k];
        let change = mean(c0 + (c1 - c0) / 3..c1, force) - mean(a0 + (a1 - a0) / 2..a1, force);
        if slow && same_pose && moved.norm() > 1e-4 && change.norm() > 5.0 {
            contact_runs.push(c0);
            // Every axis the move went along (a move toward an oblique screen loads them all).
            let largest = moved.amax();
            for axis in Axis::ALL {
                if moved[axis.index()].abs() < 0.5 * largest
                    || contacts.iter().any(|c| c.axis == axis)
                {
                    continue;
                }
                let phase = format!("{} (detected)", Phase::Contact(axis));
                contacts.push(ContactRecord {
                    axis,
                    baseline: Window {
                        phase: phase.clone(),
                        start: a0 + (a1 - a0) / 2,
                        end: a1,
                    },
                    hold: Window {
                        phase,
                        start: c0 + (c1 - c0) / 3,
                        end: c1,
                    },
                });
            }
        }
    }
    contacts.sort_by_key(|c| c.axis.index());
    (contacts, contact_runs)
}

/// Windows detected without a `phase` column.
///
/// - Static holds: runs of constant reference of at least 0.5 s, the first 0.3 s dropped for
///   settling (and more until the measured orientation is within 1 mrad of where the run
///   ends), whose force and accelerometer variances are at noise level (at most 4× the
///   quietest such run's), outside the step records and the contact holds.
/// - Steps: a reference jump along one axis (more than half the largest jump in the log, and
///   more than 1 mm) followed by a jump back; the hold before the first is the record's start.
/// - Contacts: after a slow move, a constant-reference run whose force differs from the rest
///   before the move by more than 5 N.
///
/// The poses are told apart by orientation (see [`super::pose_label`]).
pub fn detect(log: &Log) -> Result<Segmentation, CalibrationError> {
    let h = sample_period(log);
    let runs = constant_runs(log, 0, log.len());
    let settle = (0.3 / h).round() as usize;
    let min_len = (0.5 / h).round() as usize;
    let jumps = reference_jumps(log);
    let steps = detect_steps(log, &runs, &jumps, h)?;
    let (contacts, contact_runs) = detect_contacts(log, &runs, &jumps, &steps, min_len, h);

    let long: Vec<(usize, usize)> = runs
        .iter()
        .copied()
        .filter(|(a, b)| b - a >= min_len)
        .collect();
    // Each run from where the measured orientation has settled (after the first 0.3 s): within
    // `SETTLED_ORIENTATION_RAD` of where it ends. A fast reorientation leaves a slow orientation
    // servo still moving well into the hold.
    // `(run start, settled start, end)`.
    let long: Vec<(usize, usize, usize)> = long
        .into_iter()
        .map(|(a, b)| {
            let end_q = log.orientation[b - 1];
            let start = (a + settle..b)
                .find(|&k| log.orientation[k].angle_to(&end_q) <= SETTLED_ORIENTATION_RAD)
                .unwrap_or(b);
            (a, start, b)
        })
        .filter(|(_, s, b)| b - s >= min_len - settle)
        .collect();
    let acts: Vec<(f64, f64)> = long.iter().map(|&(_, s, b)| activity(log, s, b)).collect();
    let quiet_f = acts.iter().map(|a| a.0).fold(f64::INFINITY, f64::min);
    let quiet_a = acts.iter().map(|a| a.1).fold(f64::INFINITY, f64::min);
    let is_static =
        |(f, a): (f64, f64)| f <= 4.0 * quiet_f.max(1e-12) && a <= 4.0 * quiet_a.max(1e-12);
    let mut statics = Vec::new();
    for (&(a, start, b), &act) in long.iter().zip(&acts) {
        if is_static(act) && !in_step(&steps, a, b) && !contact_runs.contains(&a) {
            statics.push(Window {
                phase: format!("static_{}", statics.len() + 1),
                start,
                end: b,
            });
        }
    }
    Ok(Segmentation {
        source: SegmentSource::Detected,
        statics,
        steps,
        contacts,
    })
}

/// Mean orientation of a window (normalised quaternion mean, sign-aligned to the first).
pub(crate) fn mean_orientation(log: &Log, w: &Window) -> UnitQuaternion<f64> {
    let q0 = log.orientation[w.start].into_inner();
    let mut sum = nalgebra::Quaternion::new(0.0, 0.0, 0.0, 0.0);
    for k in w.start..w.end {
        let q = log.orientation[k].into_inner();
        sum += if q.dot(&q0) < 0.0 { -q } else { q };
    }
    UnitQuaternion::from_quaternion(sum)
}
