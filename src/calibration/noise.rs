//! Step: noise at rest. Means and variances of every static hold, and the within-hold
//! variances pooled over the holds (force N², position m², accelerometer output V²).

use nalgebra::Vector3;

use super::segments::Window;
use crate::frames::gravity_world;
use crate::log::Log;
use crate::stats::{mean_var, pooled_variance};

type V3 = Vector3<f64>;

/// Variance floor of an accelerometer output in the least-squares weights, V² per sample.
pub(super) const VOLT_VAR_FLOOR_V2: f64 = 1e-14;

/// Means and variances of one static hold. Force and accelerometer outputs in the tool frame,
/// position in the world frame.
#[derive(Clone, Debug)]
pub(super) struct HoldStats {
    /// Number of rows.
    pub n: usize,
    /// Mean force, N.
    pub force_mean: V3,
    /// Force variance, N².
    pub force_var: V3,
    /// Mean output of each accelerometer, V.
    pub accel_mean: Vec<V3>,
    /// Output variance of each accelerometer, V².
    pub accel_var: Vec<V3>,
    /// Position variance, m².
    pub position_var: V3,
    /// Mean of `R_WTᵀ(−g_W)` over the hold, tool frame, m/s².
    pub gravity: V3,
}

fn hold_stats(log: &Log, w: &Window) -> HoldStats {
    let rows = || w.start..w.end;
    let (force_mean, force_var) = mean_var(rows(), |k| log.force[k]);
    let (_, position_var) = mean_var(rows(), |k| log.position[k]);
    let (gravity, _) = mean_var(rows(), |k| {
        log.orientation[k].inverse_transform_vector(&(-gravity_world()))
    });
    let (accel_mean, accel_var) = log
        .accelerometers
        .iter()
        .map(|acc| mean_var(rows(), |k| acc[k]))
        .unzip();
    HoldStats {
        n: w.len(),
        force_mean,
        force_var,
        accel_mean,
        accel_var,
        position_var,
        gravity,
    }
}

/// Statistics of each static hold, in the order of `statics`.
pub(super) fn hold_statistics(log: &Log, statics: &[Window]) -> Vec<HoldStats> {
    statics.iter().map(|w| hold_stats(log, w)).collect()
}

/// Noise at rest, pooled over the static holds.
#[derive(Clone, Debug)]
pub(super) struct RestNoise {
    /// Force variance per tool axis, N².
    pub force_var: V3,
    /// Position variance per world axis, m².
    pub position_var: V3,
    /// Output variance of each accelerometer per axis, V².
    pub volt_var: Vec<V3>,
}

/// The noise at rest of the force sensor, the position and the `n_acc` accelerometers.
pub(super) fn noise_at_rest(holds: &[HoldStats], n_acc: usize) -> RestNoise {
    let pooled = |f: &dyn Fn(&HoldStats) -> V3| pooled_variance(holds.iter().map(|s| (f(s), s.n)));
    RestNoise {
        force_var: pooled(&|s| s.force_var),
        position_var: pooled(&|s| s.position_var),
        volt_var: (0..n_acc).map(|j| pooled(&|s| s.accel_var[j])).collect(),
    }
}
