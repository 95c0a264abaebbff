//! Plans: what a robot controller executes (issue 12, "plans out"; `docs/plans.md`).
//!
//! A [`Plan`] is the open-loop reference of a motion program, one [`PlanRow`] per sample period
//! `h`: position and orientation reference, phase, and an optional *guard* (a force threshold,
//! N) on the rows of a guarded move. It is made for a [`CellDescription`] (sample period, start
//! pose, limits, tool, surfaces), checked against the cell's limits, written and read as CSV
//! (`t,pref_x,pref_y,pref_z,qref_w,qref_x,qref_y,qref_z,phase,guard_force_n`).
//!
//! [`PlanExecutor`] executes a plan on a [`crate::cell::RobotCell`] by the guard rule (a
//! [`MotionProgram`]): one row per sample; in a guarded block, once the force reading has changed
//! by the guard from the phase's baseline hold, hold the reference, skip the rest of the block,
//! and blend the offset out over the rest of the phase's motion. The calibration and
//! free-contact programs of [`crate::program`] are executors of their plans, so a run's
//! reference equals its plan row for row until a guard fires.

use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::cell::{Command, Plane, Sample};
use crate::phase::Phase;
use crate::program::{
    CalibrationOptions, FreeContactOptions, MotionProgram, ProgramError, calibration_plan,
    free_contact_plan,
};

/// The plan file's columns, in order.
pub const PLAN_COLUMNS: [&str; 10] = [
    "t",
    "pref_x",
    "pref_y",
    "pref_z",
    "qref_w",
    "qref_x",
    "qref_y",
    "qref_z",
    "phase",
    "guard_force_n",
];

/// Errors of plans and cell descriptions.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The CSV is malformed.
    #[error("plan CSV: {0}")]
    Csv(#[from] csv::Error),
    /// A required column is missing.
    #[error("plan: missing column `{0}` (the columns are {PLAN_COLUMNS:?})")]
    MissingColumn(&'static str),
    /// A column is not one of the plan's.
    #[error("plan: unknown column `{0}` (the columns are {PLAN_COLUMNS:?})")]
    UnknownColumn(String),
    /// A column appears twice.
    #[error("plan: column `{0}` appears twice")]
    DuplicateColumn(String),
    /// Too few rows to be a plan.
    #[error("plan: {0} row(s); a plan needs at least 2")]
    TooFewRows(usize),
    /// A value cannot be used.
    #[error("plan row {row}, column `{column}`: {reason} (`{value}`)")]
    BadValue {
        row: usize,
        column: &'static str,
        value: String,
        reason: String,
    },
    /// Time does not increase.
    #[error("plan row {row}: t = {t} s does not increase (previous row: {previous} s)")]
    NonMonotonicTime { row: usize, t: f64, previous: f64 },
    /// Time is off the sample grid `t = k·h`.
    #[error("plan row {row}: t = {t} s is not on the sample grid k·h, h = {period} s")]
    OffGrid { row: usize, t: f64, period: f64 },
    /// The orientation reference is not a unit quaternion.
    #[error("plan row {row}: qref has norm {norm}, not a unit quaternion")]
    NonUnitQuaternion { row: usize, norm: f64 },
    /// A guarded phase ends with no motion left to blend a fired guard's offset out.
    #[error(
        "plan row {row}: phase {phase} ends without unguarded motion after its guarded block \
         (a fired guard's offset could not be blended out: end the phase with a move back)"
    )]
    UnblendedGuard { row: usize, phase: Phase },
    /// The plan exceeds one of the cell's limits.
    #[error(
        "plan row {row} (t = {t:.3} s, phase {phase}): {quantity} {value:.4} exceeds the cell's \
         `{limit}` = {max}"
    )]
    LimitExceeded {
        row: usize,
        t: f64,
        phase: Phase,
        quantity: &'static str,
        value: f64,
        limit: &'static str,
        max: f64,
    },
    /// The cell description is not valid TOML for a cell (syntax, unknown or missing key, type).
    #[error("invalid cell description: {0}")]
    CellParse(String),
    /// A value of the cell description is out of its domain.
    #[error("invalid cell description `{key}`: {reason}")]
    CellInvalid { key: String, reason: String },
    /// The program needs a surface the cell does not give.
    #[error("the {program} program needs a [[surface]] {what}; the cell gives none")]
    NoSurface { program: &'static str, what: String },
    /// The program cannot be planned with these parameters.
    #[error(transparent)]
    Program(#[from] ProgramError),
}

/// One row of a plan: the reference sent over one sample period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanRow {
    /// Time, s (`k·h`).
    pub t: f64,
    /// Position reference of the tool-frame origin, world, m.
    pub position_ref: Vector3<f64>,
    /// Orientation reference `R_WT`.
    pub orientation_ref: UnitQuaternion<f64>,
    /// Phase of the program.
    pub phase: Phase,
    /// Guard of a guarded move, N (force change that stops it), or `None`.
    pub guard_force_n: Option<f64>,
}

/// A plan: the rows, one per sample period.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Sample period `h`, s.
    pub sample_period_s: f64,
    /// The rows, `t = k·h` from 0.
    pub rows: Vec<PlanRow>,
}

/// The tool of a [`CellDescription`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellTool {
    /// Contact point (tool tip), tool frame, m.
    pub tip_offset_m: [f64; 3],
    /// Approximate tool mass, kg (for the executing side, e.g. a simulator of the cell; the
    /// calibration measures it).
    pub approximate_mass_kg: f64,
}

/// A surface of a [`CellDescription`]: a plane, world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Surface {
    /// A point of the plane, world, m.
    pub point_m: [f64; 3],
    /// Normal pointing into free space (toward the tool), world.
    pub normal: [f64; 3],
}

impl Surface {
    fn plane(&self) -> Plane {
        Plane {
            point: Vector3::from(self.point_m),
            normal: Vector3::from(self.normal),
        }
    }
}

/// A robot cell as a planner sees it (`CELL.toml`; unknown keys are an error).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellDescription {
    /// Sample period `h`, s.
    pub sample_period_s: f64,
    /// Start position of the tool-frame origin, world, m.
    pub start_position_m: [f64; 3],
    /// Start orientation `R_WT`, unit quaternion `[w, x, y, z]`.
    pub start_orientation_wxyz: [f64; 4],
    /// Largest speed of the tool-frame origin (norm of the reference's velocity), m/s.
    pub max_speed_m_per_s: f64,
    /// Largest acceleration of the reference (norm), m/s².
    pub max_acceleration_m_per_s2: f64,
    /// Largest angular speed of the orientation reference, rad/s.
    pub max_angular_speed_rad_per_s: f64,
    /// Number of accelerometers on the tool.
    pub accelerometers: usize,
    /// Servo lag of the robot at constant velocity, s (the planned lead past a surface and at
    /// the end of a sweep; default [`crate::program::LEAD_TIME_S`]).
    #[serde(default = "default_servo_lag")]
    pub servo_lag_s: f64,
    /// The tool.
    pub tool: CellTool,
    /// Surfaces, one per contact phase; none: no contact phases.
    #[serde(default)]
    pub surface: Vec<Surface>,
}

fn default_servo_lag() -> f64 {
    crate::program::LEAD_TIME_S
}

/// Default limits of a cell description: the default programs stay within them (the sweep's
/// return peaks at 0.447 m/s, the free-contact stop at 13.9 m/s², the reorientation from pose A
/// to pose C at 2.36 rad/s).
pub const DEFAULT_LIMITS: [f64; 3] = [0.45, 15.0, 2.5];

impl CellDescription {
    /// Parses and validates a cell description.
    pub fn from_toml_str(text: &str) -> Result<Self, PlanError> {
        let cell: CellDescription =
            toml::from_str(text).map_err(|e| PlanError::CellParse(e.to_string()))?;
        cell.validate()?;
        Ok(cell)
    }

    /// Loads and validates a cell description file.
    pub fn load(path: &Path) -> Result<Self, PlanError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The start orientation (validated unit quaternion).
    pub fn start_orientation(&self) -> UnitQuaternion<f64> {
        let [w, x, y, z] = self.start_orientation_wxyz;
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
    }

    /// The surfaces as planes.
    pub fn planes(&self) -> Vec<Plane> {
        self.surface.iter().map(Surface::plane).collect()
    }

    /// Checks every value, naming the offending key.
    pub fn validate(&self) -> Result<(), PlanError> {
        let invalid = |key: &str, reason: &str| PlanError::CellInvalid {
            key: key.to_string(),
            reason: reason.to_string(),
        };
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(key, &format!("must be finite and > 0, got {v}")))
            }
        };
        positive("sample_period_s", self.sample_period_s)?;
        positive("max_speed_m_per_s", self.max_speed_m_per_s)?;
        positive("max_acceleration_m_per_s2", self.max_acceleration_m_per_s2)?;
        positive(
            "max_angular_speed_rad_per_s",
            self.max_angular_speed_rad_per_s,
        )?;
        positive("tool.approximate_mass_kg", self.tool.approximate_mass_kg)?;
        if !(self.servo_lag_s.is_finite() && self.servo_lag_s >= 0.0) {
            return Err(invalid("servo_lag_s", "must be finite and >= 0"));
        }
        if self.accelerometers == 0 {
            return Err(invalid("accelerometers", "must be at least 1"));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&self.start_position_m) {
            return Err(invalid("start_position_m", "must be finite"));
        }
        if !finite(&self.tool.tip_offset_m) {
            return Err(invalid("tool.tip_offset_m", "must be finite"));
        }
        let q = &self.start_orientation_wxyz;
        let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(finite(q) && (norm - 1.0).abs() < 1e-6) {
            return Err(invalid(
                "start_orientation_wxyz",
                &format!("must be a unit quaternion [w, x, y, z], norm {norm}"),
            ));
        }
        for (i, s) in self.surface.iter().enumerate() {
            let n = s.normal.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(finite(&s.point_m) && finite(&s.normal) && n > 1e-9) {
                return Err(invalid(
                    &format!("surface[{i}]"),
                    "needs a finite point_m and a finite, non-zero normal",
                ));
            }
        }
        Ok(())
    }

    /// The description as a commented TOML file (what `forcefuse plan --print-default-cell`
    /// prints); [`CellDescription::from_toml_str`] reads it back to the same value.
    pub fn to_commented_toml(&self) -> String {
        // `+ 0.0` prints −0.0 as 0.0.
        let num = |v: f64| format!("{:?}", v + 0.0);
        let list = |v: &[f64]| {
            let items: Vec<String> = v.iter().map(|&x| num(x)).collect();
            format!("[{}]", items.join(", "))
        };
        let mut out = String::from(
            "# A robot cell for `forcefuse plan --cell CELL.toml` (docs/plans.md). Units are in the\n\
             # key names; world frame (z up); unknown keys are an error.\n",
        );
        let mut line = |key: &str, value: String, comment: &str| {
            let text = format!("{key} = {value}");
            if comment.is_empty() {
                out.push_str(&format!("{text}\n"));
            } else {
                out.push_str(&format!("{text:<38} # {comment}\n"));
            }
        };
        line(
            "sample_period_s",
            num(self.sample_period_s),
            "h: one plan row per period",
        );
        line(
            "start_position_m",
            list(&self.start_position_m),
            "tool-frame origin where the plan starts",
        );
        line(
            "start_orientation_wxyz",
            list(&self.start_orientation_wxyz),
            "R_WT, unit quaternion (Hamilton)",
        );
        line(
            "max_speed_m_per_s",
            num(self.max_speed_m_per_s),
            "on the norm of the tool's (origin's) velocity",
        );
        line(
            "max_acceleration_m_per_s2",
            num(self.max_acceleration_m_per_s2),
            "norm; the identification steps are true steps",
        );
        line(
            "max_angular_speed_rad_per_s",
            num(self.max_angular_speed_rad_per_s),
            "",
        );
        line("accelerometers", self.accelerometers.to_string(), "");
        line(
            "servo_lag_s",
            num(self.servo_lag_s),
            "optional: lag at constant velocity, 2ζ/ωn + τ",
        );
        out.push_str("\n[tool]\n");
        let mut line = |key: &str, value: String, comment: &str| {
            out.push_str(&format!("{:<38} # {comment}\n", format!("{key} = {value}")));
        };
        line(
            "tip_offset_m",
            list(&self.tool.tip_offset_m),
            "contact point, tool frame",
        );
        line(
            "approximate_mass_kg",
            num(self.tool.approximate_mass_kg),
            "for the executing side",
        );
        if self.surface.is_empty() {
            out.push_str("\n# no [[surface]]: no contact phases\n");
        }
        for s in &self.surface {
            out.push_str(&format!(
                "\n{:<38} # one per contact phase; none: no contact phases\n",
                "[[surface]]"
            ));
            out.push_str(&format!("point_m = {}\n", list(&s.point_m)));
            out.push_str(&format!(
                "{:<38} # into free space\n",
                format!("normal = {}", list(&s.normal))
            ));
        }
        out
    }

    /// The cell of a simulator scenario with `surfaces` (its start pose, sample period,
    /// accelerometers and tool; default limits and servo lag).
    #[cfg(feature = "sim")]
    pub fn from_scenario(scenario: &crate::scenario::Scenario, surfaces: &[Plane]) -> Self {
        let q = scenario.initial_orientation();
        Self {
            sample_period_s: scenario.sample_period_s,
            start_position_m: scenario.robot.initial_position_m,
            start_orientation_wxyz: [q.w, q.i, q.j, q.k],
            max_speed_m_per_s: DEFAULT_LIMITS[0],
            max_acceleration_m_per_s2: DEFAULT_LIMITS[1],
            max_angular_speed_rad_per_s: DEFAULT_LIMITS[2],
            accelerometers: scenario.accelerometer.len(),
            servo_lag_s: crate::program::LEAD_TIME_S,
            tool: CellTool {
                tip_offset_m: scenario.tool.tip_offset_m,
                approximate_mass_kg: scenario.tool.mass_kg,
            },
            surface: surfaces
                .iter()
                .map(|p| Surface {
                    point_m: p.point.into(),
                    normal: p.normal.into(),
                })
                .collect(),
        }
    }

    /// The default scenario's cell for `program`, with the surfaces the simulator's run of that
    /// program places (the calibration: one per axis 25 mm from the tool tip; free contact and
    /// the experiment: the one across the approach).
    #[cfg(feature = "sim")]
    pub fn default_for(program: PlanProgram) -> Result<Self, PlanError> {
        let scenario = crate::scenario::Scenario::paper_default();
        let bare = Self::from_scenario(&scenario, &[]);
        let screens = match program {
            PlanProgram::Calibration => {
                calibration_plan(
                    bare.start(),
                    bare.start_orientation(),
                    bare.sample_period_s,
                    &bare.calibration_options(&CalibrationOptions::default()),
                )?
                .1
            }
            PlanProgram::FreeContact(approach) | PlanProgram::Experiment(approach) => {
                let options = FreeContactOptions {
                    tool_tip: Vector3::from(bare.tool.tip_offset_m),
                    ..FreeContactOptions::approach(approach)
                };
                vec![
                    free_contact_plan(
                        bare.start(),
                        bare.start_orientation(),
                        bare.sample_period_s,
                        &options,
                    )?
                    .1,
                ]
            }
        };
        Ok(Self::from_scenario(&scenario, &screens))
    }

    fn start(&self) -> Vector3<f64> {
        Vector3::from(self.start_position_m)
    }

    /// `options` for this cell: its tool tip, servo lag and surfaces (contact phases only with
    /// surfaces). Without surfaces, the default screens (for [`Self::default_for`]).
    fn calibration_options(&self, options: &CalibrationOptions) -> CalibrationOptions {
        CalibrationOptions {
            tool_tip: Vector3::from(self.tool.tip_offset_m),
            lead_time_s: self.servo_lag_s,
            ..options.clone()
        }
    }
}

/// Which program a plan is made of (the CLI's `--program` with its `--axis`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlanProgram {
    /// The self-calibration program (SPEC §5).
    Calibration,
    /// Free motion, impact, motion in contact, position controlled.
    FreeContact(crate::program::Approach),
    /// The paper's experiment: the desired trajectory its impedance controller tracks.
    Experiment(crate::program::Approach),
}

impl Plan {
    /// The calibration program's plan for `cell` (its surfaces give the contact phases; none:
    /// no contact phases), checked against the cell's limits.
    pub fn calibration(
        cell: &CellDescription,
        options: &CalibrationOptions,
    ) -> Result<Plan, PlanError> {
        cell.validate()?;
        let options = CalibrationOptions {
            contact: !cell.surface.is_empty(),
            screens: Some(cell.planes()),
            ..cell.calibration_options(options)
        };
        let (plan, _) = calibration_plan(
            cell.start(),
            cell.start_orientation(),
            cell.sample_period_s,
            &options,
        )?;
        plan.check_limits(cell)?;
        Ok(plan)
    }

    /// The free-contact program's plan for `cell`, toward the cell's surface across the approach
    /// (an error without one), checked against the cell's limits.
    pub fn free_contact(
        cell: &CellDescription,
        options: &FreeContactOptions,
    ) -> Result<Plan, PlanError> {
        cell.validate()?;
        let (dir, _) = options.approach.directions();
        let facing = cell
            .planes()
            .into_iter()
            .filter(|p| -dir.dot(&p.normal.normalize()) >= 5f64.to_radians().cos())
            .min_by(|a, b| {
                let d = |p: &Plane| (p.point - cell.start()).dot(&dir);
                d(a).total_cmp(&d(b))
            });
        let Some(screen) = facing else {
            return Err(PlanError::NoSurface {
                program: "free-contact",
                what: format!(
                    "facing the approach {} (normal within 5° of {:?})",
                    options.approach.name(),
                    [-dir.x, -dir.y, -dir.z]
                ),
            });
        };
        let options = FreeContactOptions {
            tool_tip: Vector3::from(cell.tool.tip_offset_m),
            lead_time_s: cell.servo_lag_s,
            screen: Some(screen),
            ..options.clone()
        };
        let (plan, _) = free_contact_plan(
            cell.start(),
            cell.start_orientation(),
            cell.sample_period_s,
            &options,
        )?;
        plan.check_limits(cell)?;
        Ok(plan)
    }

    /// Duration, s (rows × h).
    pub fn duration_s(&self) -> f64 {
        self.rows.len() as f64 * self.sample_period_s
    }

    /// Checks the plan against the cell's limits: speed and acceleration of the position
    /// reference (finite differences; the true reference steps inside `step_*` phases are the
    /// servo's to shape and are not checked), angular speed of the orientation reference.
    pub fn check_limits(&self, cell: &CellDescription) -> Result<(), PlanError> {
        let h = self.sample_period_s;
        let rows = &self.rows;
        let in_step = |k: usize| matches!(rows[k].phase, Phase::Step(_));
        let exceeded = |k: usize, quantity, value, limit, max| PlanError::LimitExceeded {
            row: k,
            t: rows[k].t,
            phase: rows[k].phase,
            quantity,
            value,
            limit,
            max,
        };
        for k in 1..rows.len() {
            let (a, b) = (&rows[k - 1], &rows[k]);
            let w = b.orientation_ref.angle_to(&a.orientation_ref) / h;
            if w > cell.max_angular_speed_rad_per_s {
                return Err(exceeded(
                    k,
                    "angular speed (rad/s)",
                    w,
                    "max_angular_speed_rad_per_s",
                    cell.max_angular_speed_rad_per_s,
                ));
            }
            if in_step(k) || in_step(k - 1) {
                continue;
            }
            let v = (b.position_ref - a.position_ref).norm() / h;
            if v > cell.max_speed_m_per_s {
                return Err(exceeded(
                    k,
                    "speed (m/s)",
                    v,
                    "max_speed_m_per_s",
                    cell.max_speed_m_per_s,
                ));
            }
            if k + 1 < rows.len() && !in_step(k + 1) {
                let acc = (rows[k + 1].position_ref - b.position_ref * 2.0 + a.position_ref).norm()
                    / (h * h);
                if acc > cell.max_acceleration_m_per_s2 {
                    return Err(exceeded(
                        k,
                        "acceleration (m/s²)",
                        acc,
                        "max_acceleration_m_per_s2",
                        cell.max_acceleration_m_per_s2,
                    ));
                }
            }
        }
        Ok(())
    }

    /// Whether any row has a contact phase (a guarded calibration contact or a free-contact
    /// program's contact).
    pub fn has_contact_phases(&self) -> bool {
        self.rows.iter().any(|r| {
            matches!(
                r.phase,
                Phase::Contact(_)
                    | Phase::Press
                    | Phase::InContact
                    | Phase::Slide
                    | Phase::SlideBack
                    | Phase::ContactHold
            )
        })
    }

    /// Checks the structure the guard rule needs: the sample grid, unit quaternions, positive
    /// guards, and every phase with a guarded block ending with unguarded motion after its last
    /// block.
    pub fn validate(&self) -> Result<(), PlanError> {
        let h = self.sample_period_s;
        if self.rows.len() < 2 {
            return Err(PlanError::TooFewRows(self.rows.len()));
        }
        for (k, r) in self.rows.iter().enumerate() {
            if (r.t - k as f64 * h).abs() > 1e-6 * h {
                return Err(PlanError::OffGrid {
                    row: k,
                    t: r.t,
                    period: h,
                });
            }
            if let Some(g) = r.guard_force_n
                && !(g.is_finite() && g > 0.0)
            {
                return Err(PlanError::BadValue {
                    row: k,
                    column: "guard_force_n",
                    value: g.to_string(),
                    reason: "a guard must be finite and > 0 N".to_string(),
                });
            }
        }
        let layout = Layout::new(self);
        for run in &layout.phase_runs {
            let last_guarded = (run.0..run.1)
                .rev()
                .find(|&k| self.rows[k].guard_force_n.is_some());
            if let Some(g) = last_guarded
                && layout.cum[run.1 - 1] - layout.cum[g] <= 1e-12
            {
                return Err(PlanError::UnblendedGuard {
                    row: g,
                    phase: self.rows[g].phase,
                });
            }
        }
        Ok(())
    }

    /// Writes the plan as CSV.
    pub fn write_csv<W: std::io::Write>(&self, out: W) -> Result<(), PlanError> {
        let mut w = csv::Writer::from_writer(out);
        w.write_record(PLAN_COLUMNS)?;
        for r in &self.rows {
            let q = r.orientation_ref;
            let p = r.position_ref;
            let guard = r.guard_force_n.map(|g| g.to_string()).unwrap_or_default();
            w.write_record([
                r.t.to_string(),
                p.x.to_string(),
                p.y.to_string(),
                p.z.to_string(),
                q.w.to_string(),
                q.i.to_string(),
                q.j.to_string(),
                q.k.to_string(),
                r.phase.name().to_string(),
                guard,
            ])?;
        }
        w.flush().map_err(|source| PlanError::Io {
            path: "plan".to_string(),
            source,
        })?;
        Ok(())
    }

    /// Writes the plan to `path` (the caller checks it may be replaced).
    pub fn write(&self, path: &Path) -> Result<(), PlanError> {
        let file = std::fs::File::create(path).map_err(|source| PlanError::Io {
            path: path.display().to_string(),
            source,
        })?;
        self.write_csv(std::io::BufWriter::new(file))
    }

    /// Reads and validates a plan from CSV; the sample period is `t` of the last row over the
    /// row count minus one.
    pub fn read_csv<R: std::io::Read>(input: R) -> Result<Plan, PlanError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(input);
        let header = reader.headers()?.clone();
        let mut index = [usize::MAX; 10];
        for (i, name) in header.iter().enumerate() {
            let Some(c) = PLAN_COLUMNS.iter().position(|&n| n == name) else {
                return Err(PlanError::UnknownColumn(name.to_string()));
            };
            if index[c] != usize::MAX {
                return Err(PlanError::DuplicateColumn(name.to_string()));
            }
            index[c] = i;
        }
        if let Some(c) = index.iter().position(|&i| i == usize::MAX) {
            return Err(PlanError::MissingColumn(PLAN_COLUMNS[c]));
        }
        let mut rows = Vec::new();
        for (row, record) in reader.records().enumerate() {
            rows.push(parse_row(row, &record?, &index)?);
        }
        if rows.len() < 2 {
            return Err(PlanError::TooFewRows(rows.len()));
        }
        for k in 1..rows.len() {
            if rows[k].t.is_nan() || rows[k].t <= rows[k - 1].t {
                return Err(PlanError::NonMonotonicTime {
                    row: k,
                    t: rows[k].t,
                    previous: rows[k - 1].t,
                });
            }
        }
        let plan = Plan {
            sample_period_s: rows[rows.len() - 1].t / (rows.len() - 1) as f64,
            rows,
        };
        plan.validate()?;
        Ok(plan)
    }

    /// Reads and validates a plan file.
    pub fn load(path: &Path) -> Result<Plan, PlanError> {
        let file = std::fs::File::open(path).map_err(|source| PlanError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::read_csv(std::io::BufReader::new(file))
    }
}

/// One CSV record as a row (`index[c]`: the record field of column `PLAN_COLUMNS[c]`).
fn parse_row(
    row: usize,
    record: &csv::StringRecord,
    index: &[usize; 10],
) -> Result<PlanRow, PlanError> {
    let field = |c: usize| record.get(index[c]).unwrap_or("");
    let mut v = [0.0; 8];
    for (c, slot) in v.iter_mut().enumerate() {
        let text = field(c);
        *slot = match text.parse::<f64>() {
            Ok(x) if x.is_finite() => x,
            _ => {
                return Err(PlanError::BadValue {
                    row,
                    column: PLAN_COLUMNS[c],
                    value: text.to_string(),
                    reason: "not a finite number".to_string(),
                });
            }
        };
    }
    let quaternion = Quaternion::new(v[4], v[5], v[6], v[7]);
    let norm = quaternion.norm();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(PlanError::NonUnitQuaternion { row, norm });
    }
    let orientation_ref = if (norm - 1.0).abs() <= 4.0 * f64::EPSILON {
        UnitQuaternion::new_unchecked(quaternion)
    } else {
        UnitQuaternion::from_quaternion(quaternion)
    };
    let name = field(8);
    let phase = Phase::from_name(name).ok_or_else(|| PlanError::BadValue {
        row,
        column: "phase",
        value: name.to_string(),
        reason: "not a phase name of SPEC (e.g. pose_a, step_x, contact_z, cruise)".to_string(),
    })?;
    let guard = field(9);
    let guard_force_n = if guard.is_empty() {
        None
    } else {
        match guard.parse::<f64>() {
            Ok(g) if g.is_finite() && g > 0.0 => Some(g),
            _ => {
                return Err(PlanError::BadValue {
                    row,
                    column: "guard_force_n",
                    value: guard.to_string(),
                    reason: "empty, or a force threshold > 0 N".to_string(),
                });
            }
        }
    };
    Ok(PlanRow {
        t: v[0],
        position_ref: Vector3::new(v[1], v[2], v[3]),
        orientation_ref,
        phase,
        guard_force_n,
    })
}

/// Where a plan's phases and guarded blocks are.
#[derive(Clone, Debug)]
struct Layout {
    /// Maximal runs of one phase, `[start, end)`.
    phase_runs: Vec<(usize, usize)>,
    /// Per row, the end of its phase run.
    phase_end: Vec<usize>,
    /// Per row, the end of its guarded block (the row itself + 1 when unguarded).
    block_end: Vec<usize>,
    /// Per row, the path length of the reference between consecutive unguarded rows of its
    /// phase run, up to and including it, m.
    cum: Vec<f64>,
}

impl Layout {
    fn new(plan: &Plan) -> Self {
        let rows = &plan.rows;
        let n = rows.len();
        let mut phase_runs = Vec::new();
        let mut start = 0;
        for k in 1..=n {
            if k == n || rows[k].phase != rows[start].phase {
                phase_runs.push((start, k));
                start = k;
            }
        }
        let mut phase_end = vec![0; n];
        let mut cum = vec![0.0; n];
        for &(s, e) in &phase_runs {
            let mut total = 0.0;
            for k in s..e {
                phase_end[k] = e;
                // Motion between two unguarded rows (the step out of a skipped block is not).
                if k > s && rows[k].guard_force_n.is_none() && rows[k - 1].guard_force_n.is_none() {
                    total += (rows[k].position_ref - rows[k - 1].position_ref).norm();
                }
                cum[k] = total;
            }
        }
        let mut block_end = vec![0; n];
        for k in (0..n).rev() {
            block_end[k] = match rows[k].guard_force_n {
                Some(g) if k + 1 < phase_end[k] && rows[k + 1].guard_force_n == Some(g) => {
                    block_end[k + 1]
                }
                _ => k + 1,
            };
        }
        Self {
            phase_runs,
            phase_end,
            block_end,
            cum,
        }
    }
}

/// Executes a [`Plan`] by the guard rule (`docs/plans.md`): a [`MotionProgram`].
#[derive(Clone, Debug)]
pub struct PlanExecutor {
    plan: Plan,
    layout: Layout,
    screens: Vec<Plane>,
    /// Next row to consume.
    next: usize,
    /// Reference sent at the previous sample.
    last_sent: Option<Vector3<f64>>,
    /// Offset of a fired guard, world, m, and the `cum` at the fire.
    delta: Vector3<f64>,
    fire_cum: f64,
    /// Sum and count of the readings over the phase's rows before its first guarded block.
    base_sum: Vector3<f64>,
    base_count: usize,
    /// The guard signal's baseline, once the phase's first guarded block has started.
    base: Option<Vector3<f64>>,
    /// The block in progress (start row), not fired yet.
    open_block: Option<usize>,
}

impl PlanExecutor {
    /// An executor of `plan` (validated) on a cell whose surfaces the plan expects at `screens`.
    pub fn new(plan: Plan, screens: Vec<Plane>) -> Result<Self, PlanError> {
        plan.validate()?;
        Ok(Self::from_planner(plan, screens))
    }

    /// An executor of a plan the planner made (valid by construction).
    pub(crate) fn from_planner(plan: Plan, screens: Vec<Plane>) -> Self {
        debug_assert!(plan.rows.len() < 2 || plan.validate().is_ok());
        Self {
            layout: Layout::new(&plan),
            plan,
            screens,
            next: 0,
            last_sent: None,
            delta: Vector3::zeros(),
            fire_cum: 0.0,
            base_sum: Vector3::zeros(),
            base_count: 0,
            base: None,
            open_block: None,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The screens given at construction.
    pub fn screens(&self) -> &[Plane] {
        &self.screens
    }

    /// The error of a block that ran out without firing.
    fn no_contact(&self, start: usize, end: usize, force: &Vector3<f64>) -> ProgramError {
        let rows = &self.plan.rows;
        ProgramError::NoContact {
            phase: rows[start].phase,
            travel_m: (rows[end - 1].position_ref - rows[start].position_ref).norm(),
            force_change_n: self.base.map_or(0.0, |b| (force - b).norm()),
            threshold_n: rows[start].guard_force_n.unwrap_or(0.0),
        }
    }

    /// Handles a guarded row `j` given the reading `force`: the row to send (after a fire, the
    /// first row after the block).
    fn guard(&mut self, mut j: usize, force: &Vector3<f64>) -> usize {
        while j < self.plan.rows.len() {
            let Some(threshold) = self.plan.rows[j].guard_force_n else {
                break;
            };
            let base = match self.base {
                Some(b) => b,
                None => {
                    let b = if self.base_count > 0 {
                        self.base_sum / self.base_count as f64
                    } else {
                        *force
                    };
                    self.base = Some(b);
                    b
                }
            };
            if self.open_block.is_none() {
                self.open_block = Some(j);
            }
            if (force - base).norm() < threshold {
                break;
            }
            // Fire: hold the last reference, skip the block, carry the offset.
            let end = self.layout.block_end[j];
            self.open_block = None;
            if end >= self.layout.phase_end[j] {
                // The phase ends with the block (a plan reader rejects this): hold.
                self.delta = Vector3::zeros();
                j = end;
                break;
            }
            let held = self
                .last_sent
                .unwrap_or(self.plan.rows[j].position_ref + self.delta);
            self.delta = held - self.plan.rows[end].position_ref;
            self.fire_cum = self.layout.cum[end - 1];
            j = end;
        }
        j
    }
}

impl MotionProgram for PlanExecutor {
    fn screens(&self) -> &[Plane] {
        &self.screens
    }

    fn next(&mut self, last: &Sample) -> Result<Option<(Command, Phase)>, ProgramError> {
        if !(last.force.iter().all(|v| v.is_finite())
            && last.position.iter().all(|v| v.is_finite()))
        {
            return Err(ProgramError::NonFiniteReading { t: last.t });
        }
        let mut j = self.next;
        if let Some(start) = self.open_block
            && self.layout.block_end[start] <= j
        {
            // The block ran out without its guard firing: the contact did not happen.
            return Err(self.no_contact(start, self.layout.block_end[start], &last.force));
        }
        if j >= self.plan.rows.len() {
            return Ok(None);
        }
        let run_start = j == 0 || self.plan.rows[j - 1].phase != self.plan.rows[j].phase;
        if run_start {
            self.delta = Vector3::zeros();
            self.base_sum = Vector3::zeros();
            self.base_count = 0;
            self.base = None;
        }
        if self.plan.rows[j].guard_force_n.is_some() {
            j = self.guard(j, &last.force);
        } else if self.base.is_none() {
            self.base_sum += last.force;
            self.base_count += 1;
        }
        if j >= self.plan.rows.len() {
            return Ok(None);
        }
        let row = self.plan.rows[j];
        let total = self.layout.cum[self.layout.phase_end[j] - 1] - self.fire_cum;
        let sigma = if total > 0.0 {
            ((self.layout.cum[j] - self.fire_cum) / total).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let reference = if self.delta == Vector3::zeros() {
            row.position_ref
        } else {
            row.position_ref + self.delta * (1.0 - sigma)
        };
        self.last_sent = Some(reference);
        self.next = j + 1;
        Ok(Some((
            Command {
                position_ref: reference,
                orientation_ref: row.orientation_ref,
            },
            row.phase,
        )))
    }
}
