//! Step: offsets (paper (19), (23), SPEC §5 steps 2 and 4). Each accelerometer's zero offset
//! `V_0` per axis, the weighted mean over every static hold of `V̄ − K_g f` given the
//! sensitivities.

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
}

/// The offsets from the static holds' statistics and the sensitivities.
pub(super) fn offsets(holds: &[HoldStats], sens: &Sensitivities) -> Offsets {
    let n_acc = sens.value.len();
    let mut offsets = Offsets {
        value: vec![V3::zeros(); n_acc],
        std: vec![V3::zeros(); n_acc],
    };
    for j in 0..n_acc {
        for t in 0..3 {
            let (mut sw, mut swx) = (0.0, 0.0);
            for s in holds {
                let g = s.gravity[t];
                let var = s.accel_var[j][t].max(VOLT_VAR_FLOOR_V2) / s.n as f64
                    + (g * sens.std[j][t]).powi(2);
                sw += 1.0 / var;
                swx += (s.accel_mean[j][t] - sens.value[j][t] * g) / var;
            }
            offsets.value[j][t] = swx / sw;
            offsets.std[j][t] = (1.0 / sw).sqrt();
        }
    }
    offsets
}
