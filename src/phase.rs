//! The phases of the motion programs: the one protocol between the programs that write a log's
//! `phase` column ([`crate::program`]) and the calibration and experiments that read it.
//!
//! A phase is typed ([`Phase`]), with its pose or world axis; its name in a log (`pose_a`,
//! `step_x`, `cruise`, …) is [`Phase::name`], and [`Phase::from_name`] reads it back. No other
//! module spells a phase name.

use nalgebra::UnitQuaternion;

use crate::frames::{Axis, pose_a, pose_b, pose_c};

/// A static pose of the calibration program (SPEC §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Pose {
    /// Tool x axis vertical.
    A,
    /// Tool z axis vertical, pointing down: the working pose.
    B,
    /// Tool y axis vertical.
    C,
}

impl Pose {
    /// The orientation `R_WT` of the pose.
    pub fn orientation(self) -> UnitQuaternion<f64> {
        match self {
            Pose::A => pose_a(),
            Pose::B => pose_b(),
            Pose::C => pose_c(),
        }
    }
}

/// A phase of a motion program.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Reorientation to a pose (`move_to_a`).
    MoveTo(Pose),
    /// Settling in a pose after the reorientation (`settle_a`).
    Settle(Pose),
    /// Static hold in a pose: gravity data (`pose_a`).
    Hold(Pose),
    /// Reference step along a world axis and back: identification data (`step_x`).
    Step(Axis),
    /// Constant-velocity sweep along a world axis and back (`sweep_x`).
    Sweep(Axis),
    /// Constant-velocity sweep along a diagonal, the three world axes at once, and back
    /// (`sweep_xyz`, the compact calibration program).
    SweepAll,
    /// Guarded contact across a world axis: baseline, approach, press, hold, retreat
    /// (`contact_x`).
    Contact(Axis),
    /// Guarded contact with a screen oblique to the three world axes, which loads them all
    /// (`contact_xyz`, the compact calibration program's default).
    ContactAll,
    /// Free-contact program: smooth acceleration to cruise speed (`accelerate`).
    Accelerate,
    /// Free-contact program: constant velocity toward the screen (`cruise`).
    Cruise,
    /// Free-contact program: the reference moving past the surface (`press`).
    Press,
    /// Free-contact program: holding the reference past the surface (`contact`).
    InContact,
    /// Free-contact program: sliding along the surface (`slide`).
    Slide,
    /// Free-contact program: sliding back (`slide_back`).
    SlideBack,
    /// Free-contact program: holding in contact after the slide (`contact_hold`).
    ContactHold,
    /// Free-contact program: retreat off the surface (`retreat`).
    Retreat,
}

const POSES: [Pose; 3] = [Pose::A, Pose::C, Pose::B];

/// `first` followed by `rest`.
const fn prepend(first: [Phase; 2], rest: [Phase; 8]) -> [Phase; 10] {
    let mut out = [first[0]; 10];
    out[1] = first[1];
    let mut i = 0;
    while i < rest.len() {
        out[i + 2] = rest[i];
        i += 1;
    }
    out
}

/// `a` followed by `b`.
const fn concat(a: [Phase; 18], b: [Phase; 10]) -> [Phase; 28] {
    let mut out = [Phase::Cruise; 28];
    let mut i = 0;
    while i < a.len() {
        out[i] = a[i];
        i += 1;
    }
    while i < out.len() {
        out[i] = b[i - a.len()];
        i += 1;
    }
    out
}

impl Phase {
    /// The phases of the calibration program, in order (the last three only with contact).
    pub const CALIBRATION: [Phase; 18] = [
        Phase::MoveTo(Pose::A),
        Phase::Settle(Pose::A),
        Phase::Hold(Pose::A),
        Phase::MoveTo(Pose::C),
        Phase::Settle(Pose::C),
        Phase::Hold(Pose::C),
        Phase::MoveTo(Pose::B),
        Phase::Settle(Pose::B),
        Phase::Hold(Pose::B),
        Phase::Step(Axis::X),
        Phase::Sweep(Axis::X),
        Phase::Step(Axis::Y),
        Phase::Sweep(Axis::Y),
        Phase::Step(Axis::Z),
        Phase::Sweep(Axis::Z),
        Phase::Contact(Axis::X),
        Phase::Contact(Axis::Y),
        Phase::Contact(Axis::Z),
    ];

    /// The phases only the free-contact program has, in order (it starts with
    /// `MoveTo(Pose::B)` and `Settle(Pose::B)`).
    pub const FREE_CONTACT_OWN: [Phase; 8] = [
        Phase::Accelerate,
        Phase::Cruise,
        Phase::Press,
        Phase::InContact,
        Phase::Slide,
        Phase::SlideBack,
        Phase::ContactHold,
        Phase::Retreat,
    ];

    /// Every phase, in the order the programs use them.
    pub const ALL: [Phase; 28] = concat(Phase::CALIBRATION, Phase::OTHERS);

    /// The phases of the compact calibration program with its default screen, in order (it
    /// starts with `MoveTo(Pose::B)` and `Settle(Pose::B)` when it does not start in pose B;
    /// the contact phase only with contact; given screens across the axes make `contact_x`…
    /// instead of `contact_xyz`).
    pub const CALIBRATION_COMPACT: [Phase; 12] = [
        Phase::Hold(Pose::B),
        Phase::Step(Axis::X),
        Phase::Step(Axis::Y),
        Phase::Step(Axis::Z),
        Phase::SweepAll,
        Phase::ContactAll,
        Phase::MoveTo(Pose::C),
        Phase::Settle(Pose::C),
        Phase::Hold(Pose::C),
        Phase::MoveTo(Pose::A),
        Phase::Settle(Pose::A),
        Phase::Hold(Pose::A),
    ];

    /// The phases not in [`Phase::CALIBRATION`]: the compact calibration's sweep and all-axes
    /// contact, and the free-contact program's own.
    const OTHERS: [Phase; 10] = prepend(
        [Phase::SweepAll, Phase::ContactAll],
        Phase::FREE_CONTACT_OWN,
    );

    /// The phase's name in a log's `phase` column.
    pub const fn name(self) -> &'static str {
        use Axis::{X, Y, Z};
        match self {
            Phase::MoveTo(Pose::A) => "move_to_a",
            Phase::MoveTo(Pose::B) => "move_to_b",
            Phase::MoveTo(Pose::C) => "move_to_c",
            Phase::Settle(Pose::A) => "settle_a",
            Phase::Settle(Pose::B) => "settle_b",
            Phase::Settle(Pose::C) => "settle_c",
            Phase::Hold(Pose::A) => "pose_a",
            Phase::Hold(Pose::B) => "pose_b",
            Phase::Hold(Pose::C) => "pose_c",
            Phase::Step(X) => "step_x",
            Phase::Step(Y) => "step_y",
            Phase::Step(Z) => "step_z",
            Phase::Sweep(X) => "sweep_x",
            Phase::Sweep(Y) => "sweep_y",
            Phase::Sweep(Z) => "sweep_z",
            Phase::SweepAll => "sweep_xyz",
            Phase::Contact(X) => "contact_x",
            Phase::Contact(Y) => "contact_y",
            Phase::Contact(Z) => "contact_z",
            Phase::ContactAll => "contact_xyz",
            Phase::Accelerate => "accelerate",
            Phase::Cruise => "cruise",
            Phase::Press => "press",
            Phase::InContact => "contact",
            Phase::Slide => "slide",
            Phase::SlideBack => "slide_back",
            Phase::ContactHold => "contact_hold",
            Phase::Retreat => "retreat",
        }
    }

    /// The phase a log's `phase` column names, if any program writes that name.
    pub fn from_name(name: &str) -> Option<Phase> {
        Phase::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The static hold phases of the calibration program, in program order.
    pub fn pose_holds() -> impl Iterator<Item = Phase> {
        POSES.into_iter().map(Phase::Hold)
    }

    /// The world axis of a step, sweep or contact phase.
    pub fn axis(self) -> Option<Axis> {
        match self {
            Phase::Step(a) | Phase::Sweep(a) | Phase::Contact(a) => Some(a),
            _ => None,
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Phase {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Phase::from_name(s).ok_or_else(|| format!("no program has a phase named `{s}`"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_distinct_and_read_back() {
        for (i, p) in Phase::ALL.iter().enumerate() {
            assert_eq!(Phase::from_name(p.name()), Some(*p));
            assert!(Phase::ALL[..i].iter().all(|q| q.name() != p.name()));
        }
        assert_eq!(Phase::from_name("pose_d"), None);
    }
}
