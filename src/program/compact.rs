//! The compact calibration program ([`Schedule::Compact`], the default): the same data as the
//! long program in about a third of its robot time, won by the order of the phases and shorter
//! holds, not by harsher translation.
//!
//! - **Pose B first.** The program starts where the work is (pose B, the usual start pose): the
//!   pose-B hold, the three identification steps, one sweep and the contact phases come before
//!   any reorientation, and the steps' rests count as pose-B gravity data too.
//! - **Two reorientations of 90°.** Pose C (tool y up) is 90° from pose B, and the compact
//!   program's pose A ([`pose_a_beside_c`], tool x up) is 90° from pose C: 180° of reorientation
//!   in all, against 390° for the long program's start → A → C → B.
//! - **One diagonal sweep** (`sweep_xyz`) moves the three axes at once, away from the screens,
//!   out and back at constant speed: each axis's ripple gain comes from its share of the one
//!   cruise.
//! - **One contact for the three stiffnesses.** The default screen stands across the diagonal
//!   toward the long program's three (`contact_xyz`); its press loads every axis with
//!   `press_force_n`, and each axis's deflection under its share gives its stiffness (a servo
//!   without cross-coupling; the calibration refuses or warns otherwise).
//! - **Contacts approached from close by.** Each contact phase starts `approach_margin_m` in
//!   front of its screen (the cell's description of where the surface is, trusted for the
//!   unguarded move there), and the retreat of one contact goes straight to the start of the
//!   next.
//!
//! Holds are shorter because the estimates' standard errors allow it (the calibration reports
//! them; `docs/error-analysis.md`): the servo settles within 0.15 s on the default cell and each
//! hold keeps a margin over that.

use nalgebra::{UnitQuaternion, Vector3};

use super::{
    CalibrationOptions, ContactScreen, ProgramError, Seg, Sequencer, Target, Until,
    check_swept_path, contact_screens, default_screen_direction, default_screen_toward,
};
use crate::cell::Plane;
use crate::frames::{Axis, pose_a_beside_c, pose_b, pose_c};
use crate::phase::{Phase, Pose};
use crate::plan::Plan;

/// Reorientation time of each 90° reorientation, s (peak angular speed 1.875·(π/2)/1.3 =
/// 2.27 rad/s on the quintic, within the default cell's 2.5 rad/s).
const REORIENT_S: f64 = 1.3;
/// Settling after a reorientation, s. The default cell's orientation servo (1.5 Hz, critically
/// damped) still lags a 1.3 s reorientation by 0.1 rad when the reference stops; after 0.8 s
/// the lag is below 2e-4 rad (the long program's, 1.6e-4 rad at its holds' start).
const SETTLE_S: f64 = 0.8;
/// Static hold in each pose, s.
const POSE_HOLD_S: f64 = 1.0;
/// Static hold in pose B before the steps, s (the steps' rests add to it).
const POSE_B_HOLD_S: f64 = 0.3;
/// Rest before each identification step, s.
const STEP_PRE_S: f64 = 0.3;
/// Hold after each reference jump of an identification step, s.
const STEP_HOLD_S: f64 = 0.5;
/// Velocity ramps of the sweep, s.
const SWEEP_RAMP_S: f64 = 0.2;
/// Baseline hold at the start of a contact phase, s.
const CONTACT_BASELINE_S: f64 = 0.25;
/// Hold in contact, s.
const CONTACT_HOLD_S: f64 = 0.6;
/// Retreat from a contact to the start of the next (or back to the start point), s.
const CONTACT_RETREAT_S: f64 = 0.4;
/// Rest at the end of the retreat, s.
const CONTACT_REST_S: f64 = 0.15;

/// The compact program's plan from the start pose `p0`, `q0` at period `h`, and the screens it
/// expects.
pub(super) fn compact_plan(
    p0: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    h: f64,
    options: &CalibrationOptions,
) -> Result<(Plan, Vec<Plane>), ProgramError> {
    let tip_b = p0 + pose_b() * options.tool_tip;
    let free = sequence(p0, q0, h, options, &[])?.plan(p0, q0);
    let contacts = if options.contact {
        let planes = match &options.screens {
            Some(list) => list.clone(),
            None => vec![default_screen(&free, tip_b, options)],
        };
        contact_screens(tip_b, &planes, options)?
    } else {
        Vec::new()
    };
    let plan = sequence(p0, q0, h, options, &contacts)?.plan(p0, q0);
    check_swept_path(&plan, &options.tool_tip, &contacts)?;
    Ok((plan, contacts.iter().map(|c| c.plane).collect()))
}

/// The compact program's default screen: one surface across the diagonal toward the long
/// program's three default screens (`+x`, `+y`, down), `screen_distance_m` from the tool tip in
/// pose B, or farther where the free motion (`free`, its plan) carries the tip closer, by the
/// clearance the default keeps over the identification step. Its press loads the three axes
/// equally: one contact gives the three servo stiffnesses.
fn default_screen(free: &Plan, tip_b: Vector3<f64>, options: &CalibrationOptions) -> Plane {
    let dir: Vector3<f64> = Axis::ALL
        .iter()
        .map(|&a| default_screen_direction(a))
        .sum::<Vector3<f64>>()
        .normalize();
    default_screen_toward(free, tip_b, dir, options)
}

/// Where a contact phase starts: `approach_margin_m` in front of its screen along the approach
/// (or at the start point when the screen is closer than that).
fn contact_start(p0: Vector3<f64>, contact: &ContactScreen, margin: f64) -> Vector3<f64> {
    p0 + contact.dir * (contact.distance - margin).max(0.0)
}

/// The compact program's segments; `contacts` (in axis order) gives the contact phases and the
/// sweep's direction away from them.
fn sequence(
    p0: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    h: f64,
    options: &CalibrationOptions,
    contacts: &[ContactScreen],
) -> Result<Sequencer, ProgramError> {
    let mut seq = Sequencer::new(h)?;
    let reorient = seq.secs(REORIENT_S);
    if q0.angle_to(&pose_b()) > 1e-6 {
        // Not started in pose B: go there first (the reorientation is as long as it is large).
        let samples =
            seq.secs(REORIENT_S * (q0.angle_to(&pose_b()) / (0.5 * std::f64::consts::PI)).max(1.0));
        seq.push(
            Phase::MoveTo(Pose::B),
            Seg::Reorient {
                to: pose_b(),
                samples,
            },
        );
        let samples = seq.secs(SETTLE_S);
        seq.push(Phase::Settle(Pose::B), Seg::Hold { samples });
    }
    let samples = seq.secs(POSE_B_HOLD_S);
    seq.push(Phase::Hold(Pose::B), Seg::Hold { samples });
    for axis in Axis::ALL {
        super::push_step_timed(&mut seq, axis, p0, options.step_m, STEP_PRE_S, STEP_HOLD_S);
    }
    let away: Vector3<f64> = Axis::ALL
        .iter()
        .map(|&axis| {
            contacts
                .iter()
                .find_map(|c| c.away_along(axis))
                .unwrap_or(-default_screen_direction(axis))
        })
        .sum();
    let first = contacts
        .first()
        .map_or(p0, |c| contact_start(p0, c, options.approach_margin_m));
    push_diagonal_sweep(&mut seq, away.normalize(), p0, first, options);
    for (i, contact) in contacts.iter().enumerate() {
        let next = contacts
            .get(i + 1)
            .map_or(p0, |c| contact_start(p0, c, options.approach_margin_m));
        let start = contact_start(p0, contact, options.approach_margin_m);
        let rest = i + 1 < contacts.len();
        push_contact(&mut seq, contact, start, next, rest, options);
    }
    for (pose, to) in [(Pose::C, pose_c()), (Pose::A, pose_a_beside_c())] {
        seq.push(
            Phase::MoveTo(pose),
            Seg::Reorient {
                to,
                samples: reorient,
            },
        );
        let samples = seq.secs(SETTLE_S);
        seq.push(Phase::Settle(pose), Seg::Hold { samples });
        let samples = seq.secs(POSE_HOLD_S);
        seq.push(Phase::Hold(pose), Seg::Hold { samples });
    }
    Ok(seq)
}

/// The diagonal sweep (`sweep_xyz`) along the unit `dir` from `p0` at `diagonal_sweep_speed_mps`:
/// ramp up, cruise `sweep_m` plus the servo lag, ramp down, a short hold, the same back, then a
/// move to `end` (the first contact's start, or `p0`) and a rest.
fn push_diagonal_sweep(
    seq: &mut Sequencer,
    dir: Vector3<f64>,
    p0: Vector3<f64>,
    end: Vector3<f64>,
    options: &CalibrationOptions,
) {
    let phase = Phase::SweepAll;
    let v = options.diagonal_sweep_speed_mps;
    let ramp = seq.secs(SWEEP_RAMP_S);
    let ramp_dist = 0.5 * v * ramp as f64 * seq.h;
    let distance = (options.sweep_m + v * options.lead_time_s - ramp_dist).max(0.0);
    // Where `end` lies on the way back (the default screen faces the sweep's return), the
    // return cruise runs on to it instead of stopping at `p0` and moving there.
    let beyond = (end - p0).dot(&-dir);
    let on_the_way = beyond > 0.0 && (end - p0 + dir * beyond).norm() <= 1e-9;
    let extra = if on_the_way { beyond } else { 0.0 };
    for (d, extra) in [(dir, 0.0), (-dir, extra)] {
        seq.push(phase, Seg::ramp(d, 0.0, v, ramp));
        seq.push(
            phase,
            Seg::Constant {
                dir: d,
                speed: v,
                until: Until::Travel {
                    distance: distance + extra,
                },
            },
        );
        seq.push(phase, Seg::ramp(d, v, 0.0, ramp));
        let samples = seq.secs(0.1);
        seq.push(phase, Seg::Hold { samples });
    }
    // Exactly on `p0`, or on `end` when the return ran on to it (the cruise rounds to whole
    // samples); else on to `end`.
    let back = if on_the_way { end } else { p0 };
    let samples = seq.secs(0.1);
    seq.push(
        phase,
        Seg::MoveTo {
            to: Target::Absolute(back),
            samples,
        },
    );
    if (end - back).norm() > 0.0 {
        let samples = seq.secs(CONTACT_RETREAT_S);
        seq.push(
            phase,
            Seg::MoveTo {
                to: Target::Absolute(end),
                samples,
            },
        );
    }
    let samples = seq.secs(CONTACT_REST_S);
    seq.push(phase, Seg::Hold { samples });
}

/// One compact contact phase from its start point (in front of the screen): baseline hold,
/// guarded approach, guarded press, hold, retreat straight to `next` and, where another
/// contact follows (`rest`), a rest before its baseline.
fn push_contact(
    seq: &mut Sequencer,
    contact: &ContactScreen,
    start: Vector3<f64>,
    next: Vector3<f64>,
    rest: bool,
    options: &CalibrationOptions,
) {
    let (phase, dir) = (contact.phase, contact.dir);
    let v = options.approach_speed_mps;
    let samples = seq.secs(CONTACT_BASELINE_S);
    seq.push(phase, Seg::Anchor { samples });
    let samples = seq.secs(0.2);
    seq.push_guarded(
        phase,
        Seg::ramp(dir, 0.0, v, samples),
        options.contact_threshold_n,
    );
    // The approach over twice the distance left from the start point; the press as far as the
    // long program's (twice the screen's distance from the tool tip): a soft screen needs that
    // travel to reach the press force.
    // (the start point is `approach_margin_m` before the screen, or the screen is closer).
    let approach_travel = 2.0 * contact.distance.min(options.approach_margin_m);
    let press_travel = 2.0 * contact.distance;
    super::push_approach_and_press(seq, contact, approach_travel, press_travel, options);
    let samples = seq.secs(CONTACT_HOLD_S);
    seq.push(phase, Seg::Hold { samples });
    // The planned retreat starts where the guarded rows end (the ramp and both guarded moves
    // run out): at its peak no faster than the diagonal sweep's cruise (the quintic's peak
    // speed is 1.875× its mean).
    let planned_end = start + dir * (0.5 * v * 0.2 + approach_travel + press_travel);
    let retreat_s = CONTACT_RETREAT_S
        .max(1.875 * (next - planned_end).norm() / options.diagonal_sweep_speed_mps);
    let samples = seq.secs(retreat_s);
    seq.push(
        phase,
        Seg::MoveTo {
            to: Target::Absolute(next),
            samples,
        },
    );
    if rest {
        let samples = seq.secs(CONTACT_REST_S);
        seq.push(phase, Seg::Hold { samples });
    }
}
