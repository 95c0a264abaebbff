//! Step: offsets (paper (19), (23), SPEC §5 steps 2 and 4). Each accelerometer's zero offset
//! `V_0` per axis is solved with its sensitivity matrix `S = diag(K_g) R_TAᵀ` from the static
//! holds (`V̄ = S f + V_0` at each pose's gravity `f`) and the steps (`sensitivities`); this
//! step keeps the offsets with their standard errors and the gravity they are referred to.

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
    /// The holds' weighted mean specific force `f̄` along each axis, m/s² (weights `n / σ²`):
    /// the offset's error is mostly `δV̄ − f̄ δK`, so the calibrated channel's error at a specific
    /// force `f` is about `δV̄ + (f − f̄) δK` (smallest at `f̄`).
    pub reference_mps2: Vec<V3>,
}

/// The offsets of the sensitivities' solve, referred to the holds' mean gravity.
pub(super) fn offsets(holds: &[HoldStats], sens: &Sensitivities) -> Offsets {
    let n_acc = sens.value.len();
    let reference_mps2 = (0..n_acc)
        .map(|j| {
            V3::from_fn(|t, _| {
                let (mut sw, mut swg) = (0.0, 0.0);
                for hold in holds {
                    let w = hold.n as f64 / hold.accel_var[j][t].max(VOLT_VAR_FLOOR_V2);
                    sw += w;
                    swg += w * hold.gravity[t];
                }
                swg / sw
            })
        })
        .collect();
    Offsets {
        value: sens.offset.clone(),
        std: sens.offset_std.clone(),
        reference_mps2,
    }
}
