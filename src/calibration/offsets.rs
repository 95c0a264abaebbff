//! Step: offsets (paper (19), (23), SPEC §5 steps 2 and 4). Each accelerometer's zero offset
//! `V_0` per axis, the weighted mean over every static hold of `V̄ − K_g f` given the
//! sensitivities.
//!
//! The holds are weighted by their own noise only (`n / σ²`). The sensitivity's error `δK` is
//! common to every hold, so it is not a per-hold variance: it shifts the mean by `−f̄ δK`, `f̄`
//! the weighted mean specific force along the axis. The standard error is therefore
//! `√(1/Σw + f̄² σ_K²)`; the two terms are uncorrelated because the static part of `K` is the
//! weighted regression slope on the same holds, whose error is uncorrelated with the weighted
//! mean (and the dynamic part comes from the step records).

use nalgebra::Vector3;

use super::noise::{HoldStats, VOLT_VAR_FLOOR_V2};
use super::sensitivities::Sensitivities;

type V3 = Vector3<f64>;

/// Zero offsets of every accelerometer, V, per tool axis.
#[derive(Clone, Debug)]
pub(super) struct Offsets {
    /// `V_0` of each accelerometer.
    pub value: Vec<V3>,
    /// Their standard errors.
    pub std: Vec<V3>,
    /// The holds' weighted mean specific force `f̄` along each axis, m/s²: the offset's error is
    /// `δV̄ − f̄ δK`, so the calibrated channel's error at a specific force `f` is
    /// `δV̄ + (f − f̄) δK` (smallest at `f̄`).
    pub reference_mps2: Vec<V3>,
}

/// The offsets from the static holds' statistics and the sensitivities.
pub(super) fn offsets(holds: &[HoldStats], sens: &Sensitivities) -> Offsets {
    let n_acc = sens.value.len();
    let mut offsets = Offsets {
        value: vec![V3::zeros(); n_acc],
        std: vec![V3::zeros(); n_acc],
        reference_mps2: vec![V3::zeros(); n_acc],
    };
    for j in 0..n_acc {
        for t in 0..3 {
            let (mut sw, mut swg, mut swy) = (0.0, 0.0, 0.0);
            for s in holds {
                let w = s.n as f64 / s.accel_var[j][t].max(VOLT_VAR_FLOOR_V2);
                sw += w;
                swg += w * s.gravity[t];
                swy += w * s.accel_mean[j][t];
            }
            let g_mean = swg / sw;
            offsets.value[j][t] = swy / sw - sens.value[j][t] * g_mean;
            offsets.std[j][t] = (1.0 / sw + (g_mean * sens.std[j][t]).powi(2)).sqrt();
            offsets.reference_mps2[j][t] = g_mean;
        }
    }
    offsets
}
