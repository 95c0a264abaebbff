//! CSV logs (SPEC §8): one row per sample, SI units, header row.
//!
//! Columns: `t`; `pref_x pref_y pref_z` (position reference, m, world); `p_x p_y p_z` (measured
//! position, m, world); `qw qx qy qz` (unit quaternion of `R_WT`, Hamilton); `fx fy fz` (force
//! sensor, N, tool frame, raw with bias); optional `tx ty tz` (N·m); `acc{j}_x acc{j}_y acc{j}_z`
//! (accelerometer `j` output, V, `j` from 1); optional `phase`. Ground truth of a simulated log is
//! in columns starting `true_`. Those are kept apart, in [`Truth`], so that estimation code, which
//! takes a [`Log`], cannot read them.
//!
//! Row `k` holds the measurement taken at `t_k` and the reference applied from `t_k` to
//! `t_k + h` (zero-order hold), so a position servo has input delay `nk = 1` from `pref` to `p`.

use nalgebra::{UnitQuaternion, Vector3};

/// A log's measured signals (everything but ground truth), struct-of-arrays, one entry per row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Log {
    /// Sample times, s, strictly increasing.
    pub t: Vec<f64>,
    /// Position reference, world, m.
    pub position_ref: Vec<Vector3<f64>>,
    /// Measured position, world, m.
    pub position: Vec<Vector3<f64>>,
    /// Orientation `R_WT`.
    pub orientation: Vec<UnitQuaternion<f64>>,
    /// Raw force-sensor reading, tool frame, N.
    pub force: Vec<Vector3<f64>>,
    /// Raw torque reading, tool frame, N·m, when logged.
    pub torque: Option<Vec<Vector3<f64>>>,
    /// Accelerometer outputs, V: `accelerometers[j][k]` is accelerometer `j + 1` at row `k`.
    pub accelerometers: Vec<Vec<Vector3<f64>>>,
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
