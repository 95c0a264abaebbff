//! CSV logs (SPEC §8): one row per sample, SI units, header row. The format is documented in
//! `docs/log-format.md`.
//!
//! Columns: `t`; `pref_x pref_y pref_z` (position reference, m, world); `p_x p_y p_z` (measured
//! position, m, world); `qw qx qy qz` (unit quaternion of `R_WT`, Hamilton); optional
//! `qref_w qref_x qref_y qref_z` (commanded orientation, same convention); `fx fy fz` (force
//! sensor, N, tool frame, raw with bias); optional `tx ty tz` (N·m); `acc{j}_x acc{j}_y acc{j}_z`
//! (accelerometer `j` output, V, `j` from 1); optional per-sensor timestamps `t_force` and
//! `t_acc{j}` (s, same clock as `t`); optional `phase`. Ground truth of a simulated log is
//! in columns starting `true_`. Those are kept apart, in [`Truth`], so that estimation code, which
//! takes a [`Log`], cannot read them.
//!
//! Row `k` holds the measurement taken at `t_k` and the reference applied from `t_k` to
//! `t_k + h` (zero-order hold), so a position servo has input delay `nk = 1` from `pref` to `p`.
//!
//! Time: isolated dropped samples (steps of about 2 h or 3 h) and timestamp jitter are tolerated
//! and reported by [`Log::timing`]; a larger gap or time that does not increase is an error.

use crate::frames::Axis;
use nalgebra::{UnitQuaternion, Vector3};

pub mod resample;

/// A log's measured signals (everything but ground truth), struct-of-arrays, one entry per row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Log {
    /// Sample times, s, strictly increasing.
    pub t: Vec<f64>,
    /// Position reference, world, m.
    pub position_ref: Vec<Vector3<f64>>,
    /// Measured position, world, m.
    pub position: Vec<Vector3<f64>>,
    /// Measured orientation `R_WT` (tool → world): what gravity and frame changes use.
    pub orientation: Vec<UnitQuaternion<f64>>,
    /// Commanded orientation `R_WT` (`qref_*`), when logged: what holds, steps and phases are
    /// found from. See [`Log::commanded_orientation`].
    pub orientation_ref: Option<Vec<UnitQuaternion<f64>>>,
    /// Raw force-sensor reading, tool frame, N.
    pub force: Vec<Vector3<f64>>,
    /// Raw torque reading, tool frame, N·m, when logged.
    pub torque: Option<Vec<Vector3<f64>>>,
    /// Accelerometer outputs, V: `accelerometers[j][k]` is accelerometer `j + 1` at row `k`.
    pub accelerometers: Vec<Vec<Vector3<f64>>>,
    /// The force sensor's own timestamp per row (`t_force`), s, same clock as `t`, when logged.
    pub force_time: Option<Vec<f64>>,
    /// Per accelerometer, its own timestamp per row (`t_acc{j}`), s, same clock as `t`: either
    /// empty (none logged) or one entry per accelerometer, `None` for one without stamps.
    pub accelerometer_time: Vec<Option<Vec<f64>>>,
    /// Motion-program segment per row, when logged: index into `phase_names`.
    pub phase: Option<Vec<u16>>,
    /// Distinct phase names, in order of first appearance.
    pub phase_names: Vec<String>,
    /// Any further numeric columns that are not ground truth (for example `fx_hat`), by name.
    pub extra: Vec<(String, Vec<f64>)>,
}

/// Ground truth of a simulated log: the `true_` columns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Truth {
    /// Contact force `F` (force the tool exerts on the environment), tool frame, N
    /// (`true_fx true_fy true_fz`).
    pub contact_force: Vec<Vector3<f64>>,
    /// Every other `true_` column, by full name (for example `true_sfx`).
    pub columns: Vec<(String, Vec<f64>)>,
}

/// A contiguous run of rows sharing one phase name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Segment {
    /// Phase name, e.g. `pose_a`.
    pub name: String,
    /// First row (inclusive).
    pub start: usize,
    /// One past the last row.
    pub end: usize,
}

impl Log {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the log has no rows.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Number of accelerometers.
    pub fn accelerometer_count(&self) -> usize {
        self.accelerometers.len()
    }

    /// Contiguous runs of rows with the same phase, in time order (empty when the log has no
    /// `phase` column).
    pub fn segments(&self) -> Vec<Segment> {
        let Some(phase) = &self.phase else {
            return Vec::new();
        };
        let mut out: Vec<Segment> = Vec::new();
        for (k, &p) in phase.iter().enumerate() {
            let name = &self.phase_names[p as usize];
            match out.last_mut() {
                Some(seg) if seg.name == *name => seg.end = k + 1,
                _ => out.push(Segment {
                    name: name.clone(),
                    start: k,
                    end: k + 1,
                }),
            }
        }
        out
    }

    /// A named extra column.
    pub fn extra(&self, name: &str) -> Option<&[f64]> {
        self.extra
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// The commanded orientation `R_WT` per row: the `qref_*` columns when logged, else the
    /// measured orientation standing in (logs written before `qref_*` existed). Holds, steps
    /// and phases are found from this; gravity and frames use [`Log::orientation`].
    pub fn commanded_orientation(&self) -> &[UnitQuaternion<f64>] {
        self.orientation_ref.as_deref().unwrap_or(&self.orientation)
    }

    /// The timestamps of accelerometer `j` (from 0), when logged.
    pub fn accelerometer_time(&self, j: usize) -> Option<&[f64]> {
        self.accelerometer_time.get(j).and_then(|t| t.as_deref())
    }
}

/// One place where samples are missing: the step from data row `row − 1` to `row` (rows count
/// from 1) spans `missing + 1` sample periods.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DroppedSamples {
    /// Data row (from 1) after the missing samples.
    pub row: usize,
    /// Samples missing before it (1 or 2).
    pub missing: usize,
}

/// How a log's timestamps sit on its sample grid (see [`Log::timing`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimingReport {
    /// Sample period, s: least-squares slope of `t` against the sample index, dropped samples
    /// counted (`None` with fewer than two rows).
    pub sample_period_s: Option<f64>,
    /// Samples missing in all (the sum of [`DroppedSamples::missing`]).
    pub dropped_samples: usize,
    /// Every place where samples are missing, in time order.
    pub drops: Vec<DroppedSamples>,
    /// Standard deviation of the timestamps about the fitted grid `t₀ + h·i`, s (0 with fewer
    /// than three rows).
    pub jitter_std_s: f64,
}

impl Truth {
    /// A named `true_` column (full name, e.g. `true_sfx`).
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
}

/// Errors reading, writing or building a log.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The output exists and overwriting was not asked for.
    #[error("{path} already exists (use --force to overwrite)")]
    Exists { path: String },
    /// A required column is absent from the header.
    #[error("log header: missing column `{column}`{hint}")]
    MissingColumn { column: String, hint: String },
    /// A column name appears twice.
    #[error("log header: duplicate column `{0}`")]
    DuplicateColumn(String),
    /// The header is malformed in another way.
    #[error("log header: {0}")]
    Header(String),
    /// A cell cannot be parsed or is not finite.
    #[error("data row {row}, column `{column}`: {reason}")]
    Value {
        row: usize,
        column: String,
        reason: String,
    },
    /// Time does not strictly increase.
    #[error("data row {row}: time {t} s does not increase (previous {previous} s)")]
    NonMonotonicTime { row: usize, t: f64, previous: f64 },
    /// Consecutive samples are further apart than 3.5 sample periods (more than two dropped
    /// samples in a row; one or two are tolerated and reported by [`Log::timing`]).
    #[error(
        "data row {row}: time gap of {gap} s exceeds 3.5 sample periods (h = {h} s): more than \
         two consecutive samples missing"
    )]
    Gap { row: usize, gap: f64, h: f64 },
    /// An orientation quaternion is not of unit norm.
    #[error("data row {row}: quaternion (qw qx qy qz) has norm {norm}, not 1 within 1e-6")]
    BadQuaternion { row: usize, norm: f64 },
    /// A commanded-orientation quaternion is not of unit norm.
    #[error(
        "data row {row}: commanded orientation (qref_w qref_x qref_y qref_z) has norm {norm}, \
         not 1 within 1e-6"
    )]
    BadReferenceQuaternion { row: usize, norm: f64 },
    /// A sensor's own timestamp (`t_force`, `t_acc{j}`) goes back in time.
    #[error(
        "data row {row}, column `{column}`: sensor time {t} s is before the previous {previous} s"
    )]
    SensorTimeBackwards {
        row: usize,
        column: String,
        t: f64,
        previous: f64,
    },
    /// The log has a header but no data.
    #[error("log has no data rows")]
    Empty,
    /// The in-memory log is inconsistent (lengths, names, phase indices).
    #[error("inconsistent log: {0}")]
    Inconsistent(String),
    /// The CSV layer failed (row of the wrong length, bad encoding).
    #[error("csv: {0}")]
    Csv(String),
}

/// Tolerance on quaternion norms, as for the reader.
const QUATERNION_TOLERANCE: f64 = 1e-6;
/// A time step up to this many sample periods is one period with jitter.
pub const JITTER_FACTOR: f64 = 1.5;
/// A time step larger than this many sample periods is a gap (more than two dropped samples).
pub const GAP_FACTOR: f64 = 3.5;

const BASE_COLUMNS: [&str; 14] = [
    "t", "pref_x", "pref_y", "pref_z", "p_x", "p_y", "p_z", "qw", "qx", "qy", "qz", "fx", "fy",
    "fz",
];
const TORQUE_COLUMNS: [&str; 3] = ["tx", "ty", "tz"];
/// The commanded orientation, in the order of `qw qx qy qz`.
const ORIENTATION_REF_COLUMNS: [&str; 4] = ["qref_w", "qref_x", "qref_y", "qref_z"];
/// The force sensor's own timestamp.
const FORCE_TIME_COLUMN: &str = "t_force";
fn accel_time_column(j: usize) -> String {
    format!("t_acc{}", j + 1)
}
const CONTACT_TRUTH_COLUMNS: [&str; 3] = ["true_fx", "true_fy", "true_fz"];
fn accel_column(j: usize, axis: usize) -> String {
    format!("acc{}_{}", j + 1, Axis::ALL[axis])
}

/// Names of a log's columns, as the reader and the writer spell them (SPEC §8).
pub mod columns {
    use super::{
        BASE_COLUMNS, FORCE_TIME_COLUMN, ORIENTATION_REF_COLUMNS, TORQUE_COLUMNS, accel_column,
        accel_time_column,
    };
    use crate::frames::Axis;

    /// Time, s.
    pub const TIME: &str = BASE_COLUMNS[0];

    /// Position reference along `axis` (`pref_x`), world, m.
    pub fn position_ref(axis: Axis) -> &'static str {
        BASE_COLUMNS[1 + axis.index()]
    }

    /// Measured position along `axis` (`p_x`), world, m.
    pub fn position(axis: Axis) -> &'static str {
        BASE_COLUMNS[4 + axis.index()]
    }

    /// Orientation quaternion component `i` in nalgebra's storage order (`x, y, z, w`):
    /// `qx`, `qy`, `qz`, `qw`.
    pub fn orientation(i: usize) -> &'static str {
        BASE_COLUMNS[[8, 9, 10, 7][i]]
    }

    /// Force-sensor reading along tool axis `axis` (`fx`), N.
    pub fn force(axis: Axis) -> &'static str {
        BASE_COLUMNS[11 + axis.index()]
    }

    /// Output of accelerometer `j` (from 0) along its axis `axis` (`acc1_x`), V.
    pub fn accelerometer(j: usize, axis: Axis) -> String {
        accel_column(j, axis.index())
    }

    /// Commanded orientation component `i` in nalgebra's storage order (`x, y, z, w`):
    /// `qref_x`, `qref_y`, `qref_z`, `qref_w`.
    pub fn orientation_ref(i: usize) -> &'static str {
        ORIENTATION_REF_COLUMNS[[1, 2, 3, 0][i]]
    }

    /// Torque reading about tool axis `axis` (`tx`), N·m.
    pub fn torque(axis: Axis) -> &'static str {
        TORQUE_COLUMNS[axis.index()]
    }

    /// The force sensor's own timestamp, s.
    pub const FORCE_TIME: &str = FORCE_TIME_COLUMN;

    /// The own timestamp of accelerometer `j` (from 0) (`t_acc1`), s.
    pub fn accelerometer_time(j: usize) -> String {
        accel_time_column(j)
    }
}

/// Parse `t_acc{j}`: `Some(Ok(j − 1))`, `Some(Err(..))` for a non-canonical spelling
/// (`t_acc0`, `t_acc01`), `None` when the name is not of that shape.
fn parse_accel_time_column(name: &str) -> Option<Result<usize, LogError>> {
    let digits = name.strip_prefix("t_acc")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    match digits.parse::<usize>() {
        Ok(j) if j >= 1 && !digits.starts_with('0') => Some(Ok(j - 1)),
        _ => Some(Err(LogError::Header(format!(
            "column `{name}`: accelerometer timestamps are numbered t_acc1, t_acc2, … without \
             leading zeros"
        )))),
    }
}

/// Parse `acc{j}_{x|y|z}`: `Some(Ok((j − 1, axis)))`, `Some(Err(..))` for a non-canonical
/// spelling (`acc0_x`, `acc01_x`), `None` when the name is not of that shape.
fn parse_accel_column(name: &str) -> Option<Result<(usize, usize), LogError>> {
    let rest = name.strip_prefix("acc")?;
    let (digits, axis) = rest.split_once('_')?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let axis = Axis::ALL.iter().position(|a| a.name() == axis)?;
    let bad = || {
        LogError::Header(format!(
            "column `{name}`: accelerometers are numbered acc1, acc2, … without leading zeros"
        ))
    };
    match digits.parse::<usize>() {
        Ok(j) if j >= 1 && !digits.starts_with('0') => Some(Ok((j - 1, axis))),
        _ => Some(Err(bad())),
    }
}

/// A name usable as a phase or column name in CSV without quoting.
fn plain_token(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| !c.is_whitespace() && !matches!(c, ',' | '"' | '\''))
}

fn check_len(what: &str, len: usize, rows: usize) -> Result<(), LogError> {
    if len == rows {
        Ok(())
    } else {
        Err(LogError::Inconsistent(format!(
            "{what} has {len} entries for {rows} rows"
        )))
    }
}

fn check_finite(row: usize, column: &str, v: f64) -> Result<(), LogError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(LogError::Value {
            row: row + 1,
            column: column.to_string(),
            reason: format!("non-finite value {v}"),
        })
    }
}

fn check_vectors(names: &[&str], values: &[Vector3<f64>]) -> Result<(), LogError> {
    for (k, v) in values.iter().enumerate() {
        for i in 0..3 {
            check_finite(k, names[i], v[i])?;
        }
    }
    Ok(())
}

/// Finite components (`names` in the order `w x y z`) and unit norm within
/// [`QUATERNION_TOLERANCE`]; `bad(row, norm)` is the error for a norm off 1.
fn check_quaternions(
    names: &[&str],
    values: &[UnitQuaternion<f64>],
    bad: impl Fn(usize, f64) -> LogError,
) -> Result<(), LogError> {
    for (k, q) in values.iter().enumerate() {
        for (i, &v) in [q.w, q.i, q.j, q.k].iter().enumerate() {
            check_finite(k, names[i], v)?;
        }
        let norm = q.as_ref().norm();
        if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
            return Err(bad(k + 1, norm));
        }
    }
    Ok(())
}

/// Least-squares fit `t ≈ t₀ + h·i` of times `t` against sample indices `index` (at least two
/// distinct): `(h, standard deviation of the residuals)`, the latter 0 with fewer than 3 points.
pub(crate) fn grid_fit(index: &[f64], t: &[f64]) -> (f64, f64) {
    let n = t.len() as f64;
    let mean_i = index.iter().sum::<f64>() / n;
    let mean_t = t.iter().sum::<f64>() / n;
    let (mut sii, mut sit) = (0.0, 0.0);
    for (&i, &tk) in index.iter().zip(t) {
        sii += (i - mean_i) * (i - mean_i);
        sit += (i - mean_i) * (tk - mean_t);
    }
    let h = sit / sii;
    if t.len() < 3 {
        return (h, 0.0);
    }
    let ss: f64 = index
        .iter()
        .zip(t)
        .map(|(&i, &tk)| (tk - mean_t - h * (i - mean_i)).powi(2))
        .sum();
    (h, (ss / (n - 2.0)).sqrt())
}

impl Log {
    /// Check the log: consistent lengths, at least one row and one accelerometer, finite values,
    /// strictly increasing time with at most two consecutive samples missing (see
    /// [`Log::timing`]), unit quaternions (measured and commanded), per-sensor timestamps finite
    /// and never going back, valid phase indices and names. Row numbers in errors count data rows
    /// from 1.
    pub fn validate(&self) -> Result<(), LogError> {
        let n = self.len();
        if n == 0 {
            return Err(LogError::Empty);
        }
        check_len("position_ref", self.position_ref.len(), n)?;
        check_len("position", self.position.len(), n)?;
        check_len("orientation", self.orientation.len(), n)?;
        check_len("force", self.force.len(), n)?;
        if self.accelerometers.is_empty() {
            return Err(LogError::Inconsistent(
                "a log needs at least one accelerometer".to_string(),
            ));
        }
        for (j, acc) in self.accelerometers.iter().enumerate() {
            check_len(&format!("accelerometer {}", j + 1), acc.len(), n)?;
            let names: Vec<String> = (0..3).map(|i| accel_column(j, i)).collect();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            check_vectors(&names, acc)?;
        }
        if let Some(torque) = &self.torque {
            check_len("torque", torque.len(), n)?;
            check_vectors(&TORQUE_COLUMNS, torque)?;
        }
        self.check_phases()?;
        self.check_extra()?;
        for (k, &t) in self.t.iter().enumerate() {
            check_finite(k, "t", t)?;
        }
        check_vectors(&BASE_COLUMNS[1..4], &self.position_ref)?;
        check_vectors(&BASE_COLUMNS[4..7], &self.position)?;
        check_vectors(&BASE_COLUMNS[11..14], &self.force)?;
        check_quaternions(&BASE_COLUMNS[7..11], &self.orientation, |row, norm| {
            LogError::BadQuaternion { row, norm }
        })?;
        if let Some(q_ref) = &self.orientation_ref {
            check_len("orientation_ref", q_ref.len(), n)?;
            check_quaternions(&ORIENTATION_REF_COLUMNS, q_ref, |row, norm| {
                LogError::BadReferenceQuaternion { row, norm }
            })?;
        }
        self.check_sensor_times()?;
        self.timing().map(|_| ())
    }

    fn check_phases(&self) -> Result<(), LogError> {
        if let Some(phase) = &self.phase {
            check_len("phase", phase.len(), self.len())?;
            if let Some(k) = phase
                .iter()
                .position(|&p| p as usize >= self.phase_names.len())
            {
                return Err(LogError::Inconsistent(format!(
                    "row {}: phase index {} out of range",
                    k + 1,
                    phase[k]
                )));
            }
        }
        for name in &self.phase_names {
            if !plain_token(name) {
                return Err(LogError::Inconsistent(format!(
                    "phase name `{name}` is empty or holds a space, comma or quote"
                )));
            }
        }
        Ok(())
    }

    fn check_extra(&self) -> Result<(), LogError> {
        let mut seen: Vec<&str> = Vec::new();
        for (name, col) in &self.extra {
            let reserved = BASE_COLUMNS.contains(&name.as_str())
                || TORQUE_COLUMNS.contains(&name.as_str())
                || ORIENTATION_REF_COLUMNS.contains(&name.as_str())
                || name == FORCE_TIME_COLUMN
                || name == "phase"
                || name.starts_with("true_")
                || parse_accel_column(name).is_some()
                || parse_accel_time_column(name).is_some();
            if reserved || !plain_token(name) || seen.contains(&name.as_str()) {
                return Err(LogError::Inconsistent(format!(
                    "extra column name `{name}` is reserved, repeated or not a plain token"
                )));
            }
            seen.push(name);
            check_len(&format!("extra column `{name}`"), col.len(), self.len())?;
            for (k, &v) in col.iter().enumerate() {
                check_finite(k, name, v)?;
            }
        }
        Ok(())
    }

    /// Per-sensor timestamps: lengths, finite, never going back. A repeated stamp is accepted
    /// (a sensor slower than the log delivered nothing new).
    fn check_sensor_times(&self) -> Result<(), LogError> {
        let n = self.len();
        if !self.accelerometer_time.is_empty()
            && self.accelerometer_time.len() != self.accelerometers.len()
        {
            return Err(LogError::Inconsistent(format!(
                "accelerometer timestamps for {} accelerometers, the log has {}",
                self.accelerometer_time.len(),
                self.accelerometers.len()
            )));
        }
        let mut columns: Vec<(String, &Vec<f64>)> = Vec::new();
        if let Some(t) = &self.force_time {
            columns.push((FORCE_TIME_COLUMN.to_string(), t));
        }
        for (j, t) in self.accelerometer_time.iter().enumerate() {
            if let Some(t) = t {
                columns.push((accel_time_column(j), t));
            }
        }
        for (name, col) in columns {
            check_len(&format!("column `{name}`"), col.len(), n)?;
            for (k, &t) in col.iter().enumerate() {
                check_finite(k, &name, t)?;
                if k > 0 && t < col[k - 1] {
                    return Err(LogError::SensorTimeBackwards {
                        row: k + 1,
                        column: name,
                        t,
                        previous: col[k - 1],
                    });
                }
            }
        }
        Ok(())
    }

    /// How the timestamps `t` sit on a regular grid. Against the median step `h̃`: a step up to
    /// 1.5 h̃ is one sample period (with jitter); a step of 1.5–3.5 h̃ is one or two dropped
    /// samples (counted, with their row); a larger step is [`LogError::Gap`], and time that does
    /// not increase is [`LogError::NonMonotonicTime`]. The sample period is then the
    /// least-squares slope of `t` against the sample index (dropped samples counted), and the
    /// jitter the standard deviation of `t` about that grid.
    ///
    /// ```
    /// use forcefuse::log::Log;
    ///
    /// // 4 ms samples, the one at 12 ms missing.
    /// let log = Log { t: vec![0.0, 0.004, 0.008, 0.016, 0.020], ..Log::default() };
    /// let timing = log.timing()?;
    /// assert_eq!(timing.dropped_samples, 1);
    /// assert_eq!(timing.drops[0].row, 4);
    /// assert!((timing.sample_period_s.unwrap() - 0.004).abs() < 1e-12);
    /// # Ok::<(), forcefuse::log::LogError>(())
    /// ```
    pub fn timing(&self) -> Result<TimingReport, LogError> {
        let mut steps: Vec<f64> = Vec::with_capacity(self.t.len().saturating_sub(1));
        for k in 1..self.t.len() {
            let (previous, t) = (self.t[k - 1], self.t[k]);
            if t <= previous || !(t - previous).is_finite() {
                return Err(LogError::NonMonotonicTime {
                    row: k + 1,
                    t,
                    previous,
                });
            }
            steps.push(t - previous);
        }
        let mut report = TimingReport {
            sample_period_s: None,
            dropped_samples: 0,
            drops: Vec::new(),
            jitter_std_s: 0.0,
        };
        if steps.is_empty() {
            return Ok(report);
        }
        let mut sorted = steps.clone();
        sorted.sort_by(f64::total_cmp);
        let h = sorted[sorted.len() / 2];
        let mut index = vec![0.0; self.t.len()];
        for (k, &dt) in steps.iter().enumerate() {
            if dt > GAP_FACTOR * h {
                return Err(LogError::Gap {
                    row: k + 2,
                    gap: dt,
                    h,
                });
            }
            let periods = if dt <= JITTER_FACTOR * h {
                1
            } else {
                ((dt / h).round() as usize).clamp(2, 3)
            };
            if periods > 1 {
                report.drops.push(DroppedSamples {
                    row: k + 2,
                    missing: periods - 1,
                });
                report.dropped_samples += periods - 1;
            }
            index[k + 1] = index[k] + periods as f64;
        }
        let (period, jitter) = grid_fit(&index, &self.t);
        report.sample_period_s = Some(period);
        report.jitter_std_s = jitter;
        Ok(report)
    }

    /// This log with the samples `drops` names as missing put back on its grid: each missing
    /// measured value interpolated linearly between its two neighbours (orientations by
    /// spherical interpolation), the position reference continued from the two rows before the
    /// gap (a ramp stays a ramp, a reference held before a step stays held: a commanded signal
    /// is not smooth across a step), the phase held from the row before. For procedures that
    /// need every sample period, such as identification; the rows kept are unchanged. `drops`
    /// from [`Log::timing`] of this log.
    ///
    /// ```
    /// use forcefuse::log::Log;
    ///
    /// // 4 ms samples, the one at 12 ms missing.
    /// let log = Log { t: vec![0.0, 0.004, 0.008, 0.016], ..Log::default() };
    /// let filled = log.with_drops_filled(&log.timing()?.drops);
    /// assert_eq!(filled.len(), 5);
    /// assert!((filled.t[3] - 0.012).abs() < 1e-15);
    /// # Ok::<(), forcefuse::log::LogError>(())
    /// ```
    pub fn with_drops_filled(&self, drops: &[DroppedSamples]) -> Log {
        // Row `k` (from 0) of the output is preceded by `before[k]` inserted rows.
        let mut inserts = vec![0usize; self.len()];
        for d in drops {
            if let Some(slot) = d.row.checked_sub(1).and_then(|k| inserts.get_mut(k))
                && d.row >= 2
            {
                *slot += d.missing;
            }
        }
        fn fill<T: Clone>(v: &[T], inserts: &[usize], lerp: impl Fn(&T, &T, f64) -> T) -> Vec<T> {
            if v.len() != inserts.len() {
                return v.to_vec();
            }
            let mut out = Vec::with_capacity(v.len() + inserts.iter().sum::<usize>());
            for (k, item) in v.iter().enumerate() {
                let n = inserts[k];
                for j in 1..=n {
                    out.push(lerp(&v[k - 1], item, j as f64 / (n + 1) as f64));
                }
                out.push(item.clone());
            }
            out
        }
        // The reference before each gap continued by its last increment.
        let mut position_ref: Vec<Vector3<f64>> =
            Vec::with_capacity(self.len() + inserts.iter().sum::<usize>());
        for (r, &missing) in self.position_ref.iter().zip(&inserts) {
            for _ in 0..missing {
                let n = position_ref.len();
                let step = if n >= 2 {
                    position_ref[n - 1] - position_ref[n - 2]
                } else {
                    Vector3::zeros()
                };
                position_ref.push(position_ref[n - 1] + step);
            }
            position_ref.push(*r);
        }
        let scalar = |a: &f64, b: &f64, s: f64| a + (b - a) * s;
        let vector = |a: &Vector3<f64>, b: &Vector3<f64>, s: f64| a + (b - a) * s;
        let rotation = |a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, s: f64| {
            a.try_slerp(b, s, 1e-12).unwrap_or(*a)
        };
        let held = |a: &u16, _: &u16, _: f64| *a;
        Log {
            t: fill(&self.t, &inserts, scalar),
            position_ref: if self.position_ref.len() == inserts.len() {
                position_ref
            } else {
                self.position_ref.clone()
            },
            position: fill(&self.position, &inserts, vector),
            orientation: fill(&self.orientation, &inserts, rotation),
            orientation_ref: self
                .orientation_ref
                .as_ref()
                .map(|q| fill(q, &inserts, rotation)),
            force: fill(&self.force, &inserts, vector),
            torque: self.torque.as_ref().map(|v| fill(v, &inserts, vector)),
            accelerometers: self
                .accelerometers
                .iter()
                .map(|a| fill(a, &inserts, vector))
                .collect(),
            force_time: self.force_time.as_ref().map(|v| fill(v, &inserts, scalar)),
            accelerometer_time: self
                .accelerometer_time
                .iter()
                .map(|t| t.as_ref().map(|v| fill(v, &inserts, scalar)))
                .collect(),
            phase: self.phase.as_ref().map(|p| fill(p, &inserts, held)),
            phase_names: self.phase_names.clone(),
            extra: self
                .extra
                .iter()
                .map(|(name, v)| (name.clone(), fill(v, &inserts, scalar)))
                .collect(),
        }
    }

    /// The column names [`write_log_to`] writes for this log (and `truth`), in order.
    pub fn column_names(&self, truth: Option<&Truth>) -> Vec<String> {
        let own = |c: &[&str]| c.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let mut names = own(&BASE_COLUMNS[..11]);
        if self.orientation_ref.is_some() {
            names.extend(own(&ORIENTATION_REF_COLUMNS));
        }
        names.extend(own(&BASE_COLUMNS[11..]));
        if self.torque.is_some() {
            names.extend(own(&TORQUE_COLUMNS));
        }
        for j in 0..self.accelerometers.len() {
            names.extend((0..3).map(|i| accel_column(j, i)));
        }
        if self.force_time.is_some() {
            names.push(FORCE_TIME_COLUMN.to_string());
        }
        for (j, t) in self.accelerometer_time.iter().enumerate() {
            if t.is_some() {
                names.push(accel_time_column(j));
            }
        }
        names.extend(self.extra.iter().map(|(n, _)| n.clone()));
        if let Some(truth) = truth {
            names.extend(CONTACT_TRUTH_COLUMNS.iter().map(|s| s.to_string()));
            names.extend(truth.columns.iter().map(|(n, _)| n.clone()));
        }
        if self.phase.is_some() {
            names.push("phase".to_string());
        }
        names
    }
}

impl Truth {
    /// Check lengths against `rows`, names (`true_…`, no clash with the contact force, no
    /// repeats) and finiteness.
    pub fn validate(&self, rows: usize) -> Result<(), LogError> {
        check_len("true contact force", self.contact_force.len(), rows)?;
        check_vectors(&CONTACT_TRUTH_COLUMNS, &self.contact_force)?;
        let mut seen: Vec<&str> = Vec::new();
        for (name, col) in &self.columns {
            if !name.starts_with("true_")
                || CONTACT_TRUTH_COLUMNS.contains(&name.as_str())
                || !plain_token(name)
                || seen.contains(&name.as_str())
            {
                return Err(LogError::Inconsistent(format!(
                    "truth column `{name}` must be a unique `true_…` name other than true_f*"
                )));
            }
            seen.push(name);
            check_len(&format!("truth column `{name}`"), col.len(), rows)?;
            for (k, &v) in col.iter().enumerate() {
                check_finite(k, name, v)?;
            }
        }
        Ok(())
    }
}

/// Builds a [`Log`] row by row from what a motion program drives: the sample at `t_k` and the
/// command applied from `t_k`.
#[derive(Clone, Debug)]
pub struct LogBuilder {
    log: Log,
}

impl LogBuilder {
    /// An empty log for `accelerometer_count` accelerometers, with torque columns when
    /// `with_torque`, the commanded orientation (`qref_*`) and a `phase` column.
    pub fn new(accelerometer_count: usize, with_torque: bool) -> Self {
        Self {
            log: Log {
                orientation_ref: Some(Vec::new()),
                torque: with_torque.then(Vec::new),
                accelerometers: vec![Vec::new(); accelerometer_count],
                phase: Some(Vec::new()),
                ..Log::default()
            },
        }
    }

    /// Append one row. Errors when the sample does not match the log's layout.
    pub fn push(
        &mut self,
        sample: &crate::cell::Sample,
        command: &crate::cell::Command,
        phase: &str,
    ) -> Result<(), LogError> {
        let log = &mut self.log;
        if sample.accelerometers.len() != log.accelerometers.len() {
            return Err(LogError::Inconsistent(format!(
                "sample has {} accelerometers, the log {}",
                sample.accelerometers.len(),
                log.accelerometers.len()
            )));
        }
        if sample.torque.is_some() != log.torque.is_some() {
            return Err(LogError::Inconsistent(
                "sample and log disagree on torque".to_string(),
            ));
        }
        let index = match log.phase_names.iter().position(|n| n == phase) {
            Some(i) => i,
            None => {
                log.phase_names.push(phase.to_string());
                log.phase_names.len() - 1
            }
        };
        let index = u16::try_from(index)
            .map_err(|_| LogError::Inconsistent("more than 65535 phase names".to_string()))?;
        log.t.push(sample.t);
        log.position_ref.push(command.position_ref);
        log.position.push(sample.position);
        log.orientation.push(sample.orientation);
        if let Some(col) = log.orientation_ref.as_mut() {
            col.push(command.orientation_ref);
        }
        log.force.push(sample.force);
        if let (Some(col), Some(tq)) = (log.torque.as_mut(), sample.torque) {
            col.push(tq);
        }
        for (col, v) in log.accelerometers.iter_mut().zip(&sample.accelerometers) {
            col.push(*v);
        }
        if let Some(p) = log.phase.as_mut() {
            p.push(index);
        }
        Ok(())
    }

    /// Rows so far.
    pub fn len(&self) -> usize {
        self.log.len()
    }

    /// Whether no row was pushed.
    pub fn is_empty(&self) -> bool {
        self.log.is_empty()
    }

    /// The finished log.
    pub fn finish(self) -> Log {
        self.log
    }
}

/// Write `log` (and `truth`) as CSV to `out`. Floats use the shortest representation that
/// round-trips exactly. The log is validated first.
pub fn write_log_to<W: std::io::Write>(
    out: W,
    log: &Log,
    truth: Option<&Truth>,
) -> Result<(), LogError> {
    log.validate()?;
    if let Some(truth) = truth {
        truth.validate(log.len())?;
    }
    use std::io::Write as _;
    let io = |source| LogError::Io {
        path: "<output>".to_string(),
        source,
    };
    let mut w = std::io::BufWriter::new(out);
    writeln!(w, "{}", log.column_names(truth).join(",")).map_err(io)?;
    let mut line = String::with_capacity(1024);
    for k in 0..log.len() {
        use std::fmt::Write as _;
        line.clear();
        let mut put = |v: f64| {
            // Writing into a String cannot fail.
            let _ = write!(line, "{v:?},");
        };
        put(log.t[k]);
        log.position_ref[k].iter().for_each(|&v| put(v));
        log.position[k].iter().for_each(|&v| put(v));
        let q = &log.orientation[k];
        [q.w, q.i, q.j, q.k].into_iter().for_each(&mut put);
        if let Some(q_ref) = &log.orientation_ref {
            let q = &q_ref[k];
            [q.w, q.i, q.j, q.k].into_iter().for_each(&mut put);
        }
        log.force[k].iter().for_each(|&v| put(v));
        if let Some(tq) = &log.torque {
            tq[k].iter().for_each(|&v| put(v));
        }
        for acc in &log.accelerometers {
            acc[k].iter().for_each(|&v| put(v));
        }
        if let Some(t) = &log.force_time {
            put(t[k]);
        }
        for t in log.accelerometer_time.iter().flatten() {
            put(t[k]);
        }
        for (_, col) in &log.extra {
            put(col[k]);
        }
        if let Some(truth) = truth {
            truth.contact_force[k].iter().for_each(|&v| put(v));
            for (_, col) in &truth.columns {
                put(col[k]);
            }
        }
        if let Some(phase) = &log.phase {
            line.push_str(&log.phase_names[phase[k] as usize]);
        } else {
            line.pop();
        }
        line.push('\n');
        w.write_all(line.as_bytes()).map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Write `log` (and `truth`) to the file `path`. An existing file is an error unless `force`.
pub fn write_log(
    path: &std::path::Path,
    log: &Log,
    truth: Option<&Truth>,
    force: bool,
) -> Result<(), LogError> {
    let display = path.display().to_string();
    // Validate before touching the file system, so a bad log leaves no file behind.
    log.validate()?;
    if let Some(truth) = truth {
        truth.validate(log.len())?;
    }
    let mut options = std::fs::OpenOptions::new();
    options.write(true);
    if force {
        options.create(true).truncate(true);
    } else {
        options.create_new(true);
    }
    let file = options.open(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::AlreadyExists {
            LogError::Exists {
                path: display.clone(),
            }
        } else {
            LogError::Io {
                path: display.clone(),
                source,
            }
        }
    })?;
    write_log_to(file, log, truth).map_err(|e| match e {
        LogError::Io { source, .. } => LogError::Io {
            path: display,
            source,
        },
        other => other,
    })
}

/// Where each column of a header goes.
#[derive(Clone, Copy, Debug)]
enum Slot {
    Base(usize),
    OrientationRef(usize),
    Torque(usize),
    Accel(usize, usize),
    ForceTime,
    AccelTime(usize),
    ContactTruth(usize),
    Truth(usize),
    Extra(usize),
    Phase,
}

/// The columns of a log's header, each classified into its [`Slot`].
struct Header {
    names: Vec<String>,
    slots: Vec<Slot>,
    accel_count: usize,
    /// Accelerometers (from 0) whose `t_acc{j}` column is present.
    accel_times: Vec<usize>,
    truth_names: Vec<String>,
    extra_names: Vec<String>,
}

impl Header {
    /// Classifies every column; rejects duplicate, empty and malformed accelerometer names.
    fn parse(names: Vec<String>) -> Result<Self, LogError> {
        for (i, name) in names.iter().enumerate() {
            if names[..i].contains(name) {
                return Err(LogError::DuplicateColumn(name.clone()));
            }
        }
        let mut header = Header {
            slots: Vec::with_capacity(names.len()),
            names: Vec::new(),
            accel_count: 0,
            accel_times: Vec::new(),
            truth_names: Vec::new(),
            extra_names: Vec::new(),
        };
        for name in &names {
            let slot = header.classify(name)?;
            header.slots.push(slot);
        }
        header.names = names;
        Ok(header)
    }

    fn classify(&mut self, name: &str) -> Result<Slot, LogError> {
        Ok(
            if let Some(i) = BASE_COLUMNS.iter().position(|c| *c == name) {
                Slot::Base(i)
            } else if let Some(i) = ORIENTATION_REF_COLUMNS.iter().position(|c| *c == name) {
                Slot::OrientationRef(i)
            } else if let Some(i) = TORQUE_COLUMNS.iter().position(|c| *c == name) {
                Slot::Torque(i)
            } else if name == FORCE_TIME_COLUMN {
                Slot::ForceTime
            } else if let Some(parsed) = parse_accel_time_column(name) {
                let j = parsed?;
                self.accel_times.push(j);
                Slot::AccelTime(j)
            } else if let Some(parsed) = parse_accel_column(name) {
                let (j, axis) = parsed?;
                self.accel_count = self.accel_count.max(j + 1);
                Slot::Accel(j, axis)
            } else if let Some(i) = CONTACT_TRUTH_COLUMNS.iter().position(|c| *c == name) {
                Slot::ContactTruth(i)
            } else if name.starts_with("true_") {
                self.truth_names.push(name.to_string());
                Slot::Truth(self.truth_names.len() - 1)
            } else if name == "phase" {
                Slot::Phase
            } else {
                if name.is_empty() {
                    return Err(LogError::Header("empty column name".to_string()));
                }
                self.extra_names.push(name.to_string());
                Slot::Extra(self.extra_names.len() - 1)
            },
        )
    }

    fn has(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    fn with_torque(&self) -> bool {
        TORQUE_COLUMNS.iter().any(|c| self.has(c))
    }

    fn with_orientation_ref(&self) -> bool {
        ORIENTATION_REF_COLUMNS.iter().any(|c| self.has(c))
    }

    fn with_truth(&self) -> bool {
        !self.truth_names.is_empty() || CONTACT_TRUTH_COLUMNS.iter().any(|c| self.has(c))
    }

    /// Every required column is present: the base columns, all three of each accelerometer,
    /// and all of a group (torques, contact truth) once one of it is.
    fn check_complete(&self) -> Result<(), LogError> {
        let missing = |column: String| LogError::MissingColumn {
            column,
            hint: self.unrecognised_hint(),
        };
        if let Some(c) = self.first_missing(&BASE_COLUMNS) {
            return Err(missing(c.to_string()));
        }
        if self.with_torque()
            && let Some(c) = self.first_missing(&TORQUE_COLUMNS)
        {
            return Err(missing(c.to_string()));
        }
        if self.with_orientation_ref()
            && let Some(c) = self.first_missing(&ORIENTATION_REF_COLUMNS)
        {
            return Err(missing(c.to_string()));
        }
        if self.accel_count == 0 {
            return Err(missing(accel_column(0, 0)));
        }
        if let Some(&j) = self.accel_times.iter().find(|&&j| j >= self.accel_count) {
            return Err(LogError::Header(format!(
                "column `{}` without the columns of accelerometer {}",
                accel_time_column(j),
                j + 1
            )));
        }
        for j in 0..self.accel_count {
            for i in 0..3 {
                let c = accel_column(j, i);
                if !self.has(&c) {
                    return Err(missing(c));
                }
            }
        }
        if self.with_truth()
            && let Some(c) = self.first_missing(&CONTACT_TRUTH_COLUMNS)
        {
            return Err(missing(c.to_string()));
        }
        Ok(())
    }

    /// The first of `columns` that the header lacks.
    fn first_missing(&self, columns: &[&'static str]) -> Option<&'static str> {
        columns.iter().find(|c| !self.has(c)).copied()
    }

    /// `" (unrecognised columns: `a`, `b`)"`, or empty: a hint for a misnamed column.
    fn unrecognised_hint(&self) -> String {
        if self.extra_names.is_empty() {
            return String::new();
        }
        let listed: Vec<String> = self.extra_names.iter().map(|n| format!("`{n}`")).collect();
        format!(" (unrecognised columns: {})", listed.join(", "))
    }

    /// An empty log (and truth, when the header has `true_` columns) with these columns.
    fn empty_log(&self) -> (Log, Option<Truth>) {
        let accelerometer_time = if self.accel_times.is_empty() {
            Vec::new()
        } else {
            (0..self.accel_count)
                .map(|j| self.accel_times.contains(&j).then(Vec::new))
                .collect()
        };
        let log = Log {
            orientation_ref: self.with_orientation_ref().then(Vec::new),
            torque: self.with_torque().then(Vec::new),
            accelerometers: vec![Vec::new(); self.accel_count],
            force_time: self.has(FORCE_TIME_COLUMN).then(Vec::new),
            accelerometer_time,
            phase: self
                .slots
                .iter()
                .any(|s| matches!(s, Slot::Phase))
                .then(Vec::new),
            extra: self
                .extra_names
                .iter()
                .map(|n| (n.clone(), Vec::new()))
                .collect(),
            ..Log::default()
        };
        let truth = self.with_truth().then(|| Truth {
            contact_force: Vec::new(),
            columns: self
                .truth_names
                .iter()
                .map(|n| (n.clone(), Vec::new()))
                .collect(),
        });
        (log, truth)
    }
}

/// One data row's fixed-size values, refilled for every row.
struct Row {
    base: [f64; 14],
    /// `qref_w qref_x qref_y qref_z`.
    orientation_ref: [f64; 4],
    torque: [f64; 3],
    accel: Vec<Vector3<f64>>,
    force_time: f64,
    accel_time: Vec<f64>,
    contact: Vector3<f64>,
    phase: u16,
    /// Per further `true_` column, whether a field of it was text (the column is then dropped:
    /// ground truth beyond the contact force is nobody's input, so a text note is no error).
    text_truth: Vec<bool>,
}

impl Row {
    fn new(accel_count: usize) -> Self {
        Row {
            base: [0.0; 14],
            orientation_ref: [0.0; 4],
            torque: [0.0; 3],
            accel: vec![Vector3::zeros(); accel_count],
            force_time: 0.0,
            accel_time: vec![0.0; accel_count],
            contact: Vector3::zeros(),
            phase: 0,
            text_truth: Vec::new(),
        }
    }

    /// Parses data row `k` (0-based) into `self`; the variable-length columns (extra, `true_`)
    /// go straight to `log` and `truth`, and a new phase name to `log.phase_names`.
    fn parse(
        &mut self,
        record: &csv::StringRecord,
        k: usize,
        header: &Header,
        log: &mut Log,
        truth: &mut Option<Truth>,
    ) -> Result<(), LogError> {
        self.phase = 0;
        for ((field, slot), name) in record.iter().zip(&header.slots).zip(&header.names) {
            if let Slot::Phase = slot {
                self.phase = phase_index(field, k, &mut log.phase_names)?;
                continue;
            }
            if let Slot::Truth(i) = *slot
                && field.parse::<f64>().is_err()
            {
                if self.text_truth.len() <= i {
                    self.text_truth.resize(i + 1, false);
                }
                self.text_truth[i] = true;
                if let Some(tr) = truth.as_mut() {
                    tr.columns[i].1.push(f64::NAN);
                }
                continue;
            }
            let v: f64 = field.parse().map_err(|_| LogError::Value {
                row: k + 1,
                column: name.clone(),
                reason: format!("not a number: `{field}`"),
            })?;
            check_finite(k, name, v)?;
            match *slot {
                Slot::Base(i) => self.base[i] = v,
                Slot::OrientationRef(i) => self.orientation_ref[i] = v,
                Slot::Torque(i) => self.torque[i] = v,
                Slot::Accel(j, i) => self.accel[j][i] = v,
                Slot::ForceTime => self.force_time = v,
                Slot::AccelTime(j) => self.accel_time[j] = v,
                Slot::ContactTruth(i) => self.contact[i] = v,
                Slot::Truth(i) => {
                    if let Some(tr) = truth.as_mut() {
                        tr.columns[i].1.push(v);
                    }
                }
                Slot::Extra(i) => log.extra[i].1.push(v),
                Slot::Phase => {}
            }
        }
        Ok(())
    }

    /// Appends the parsed row to the log's fixed columns (and the contact truth).
    fn push(&self, log: &mut Log, truth: &mut Option<Truth>) {
        let base = &self.base;
        let v3 = |i: usize| Vector3::new(base[i], base[i + 1], base[i + 2]);
        log.t.push(base[0]);
        log.position_ref.push(v3(1));
        log.position.push(v3(4));
        log.orientation
            .push(UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                base[7], base[8], base[9], base[10],
            )));
        if let Some(col) = log.orientation_ref.as_mut() {
            let [w, x, y, z] = self.orientation_ref;
            col.push(UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                w, x, y, z,
            )));
        }
        log.force.push(v3(11));
        if let Some(col) = log.torque.as_mut() {
            col.push(Vector3::from(self.torque));
        }
        for (col, v) in log.accelerometers.iter_mut().zip(&self.accel) {
            col.push(*v);
        }
        if let Some(col) = log.force_time.as_mut() {
            col.push(self.force_time);
        }
        for (col, &t) in log.accelerometer_time.iter_mut().zip(&self.accel_time) {
            if let Some(col) = col {
                col.push(t);
            }
        }
        if let Some(p) = log.phase.as_mut() {
            p.push(self.phase);
        }
        if let Some(tr) = truth.as_mut() {
            tr.contact_force.push(self.contact);
        }
    }
}

/// Index of phase name `field` (data row `k`, 0-based) in `names`, appended when new.
fn phase_index(field: &str, k: usize, names: &mut Vec<String>) -> Result<u16, LogError> {
    if !plain_token(field) {
        return Err(LogError::Value {
            row: k + 1,
            column: "phase".to_string(),
            reason: format!("invalid phase name `{field}`"),
        });
    }
    let i = match names.iter().position(|n| n == field) {
        Some(i) => i,
        None => {
            names.push(field.to_string());
            names.len() - 1
        }
    };
    u16::try_from(i)
        .map_err(|_| LogError::Header("more than 65535 distinct phase names".to_string()))
}

/// Read a CSV log. Returns the measured signals and, when the file has `true_` columns, the
/// ground truth apart. See [`LogError`] for what is rejected. Isolated dropped samples and
/// timestamp jitter are accepted; [`Log::timing`] reports them.
///
/// ```
/// use forcefuse::log::read_log_from;
///
/// let csv = "\
/// t,pref_x,pref_y,pref_z,p_x,p_y,p_z,qw,qx,qy,qz,fx,fy,fz,acc1_x,acc1_y,acc1_z,phase
/// 0.000,0.8,0,0.6,0.8,0,0.6,0,1,0,0,5.0,-3.0,-119.5,2.5,2.5,2.01,pose_b
/// 0.004,0.8,0,0.6,0.8,0,0.6,0,1,0,0,5.1,-3.0,-119.4,2.5,2.5,2.01,pose_b
/// ";
/// let (log, truth) = read_log_from(csv.as_bytes())?;
/// assert_eq!(log.len(), 2);
/// assert_eq!(log.accelerometer_count(), 1);
/// assert_eq!(log.segments()[0].name, "pose_b");
/// assert!(truth.is_none()); // no `true_` columns
///
/// // A misnamed column is an error that names it.
/// let err = read_log_from(csv.replace("fz", "f_z").as_bytes()).unwrap_err();
/// assert!(err.to_string().contains("fz"));
/// # Ok::<(), forcefuse::log::LogError>(())
/// ```
pub fn read_log_from<R: std::io::Read>(input: R) -> Result<(Log, Option<Truth>), LogError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(input);
    let names = reader
        .headers()
        .map_err(|e| LogError::Csv(e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let header = Header::parse(names)?;
    header.check_complete()?;
    let (mut log, mut truth) = header.empty_log();
    let mut row = Row::new(header.accel_count);
    for (k, record) in reader.records().enumerate() {
        let record = record.map_err(|e| LogError::Csv(format!("data row {}: {e}", k + 1)))?;
        row.parse(&record, k, &header, &mut log, &mut truth)?;
        row.push(&mut log, &mut truth);
    }
    if let Some(tr) = truth.as_mut() {
        let mut i = 0;
        tr.columns.retain(|_| {
            let keep = !row.text_truth.get(i).copied().unwrap_or(false);
            i += 1;
            keep
        });
    }
    log.validate()?;
    if let Some(tr) = &truth {
        tr.validate(log.len())?;
    }
    Ok((log, truth))
}

/// Read a CSV log file; see [`read_log_from`].
pub fn read_log(path: &std::path::Path) -> Result<(Log, Option<Truth>), LogError> {
    let file = std::fs::File::open(path).map_err(|source| LogError::Io {
        path: path.display().to_string(),
        source,
    })?;
    read_log_from(file).map_err(|e| match e {
        LogError::Csv(msg) => LogError::Csv(format!("{}: {msg}", path.display())),
        other => other,
    })
}
