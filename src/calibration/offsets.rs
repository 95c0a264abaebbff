//! Step: offsets (paper (19), (23), SPEC §5 steps 2 and 4). Each accelerometer's zero offset
//! `V_0` per axis is solved with its sensitivity matrix `S = diag(K_g) R_TAᵀ` from the static
//! holds (`V̄ = S f + V_0` at each pose's gravity `f`) and the steps (`sensitivities`); their
//! correlations with the sensitivities and the mounting are in that solve's covariance
//! (`Provenance::accelerometer_covariance`, used by `budget`).

use nalgebra::Vector3;

use super::sensitivities::Sensitivities;

type V3 = Vector3<f64>;

/// Zero offsets of every accelerometer, V, per axis of its own frame.
#[derive(Clone, Debug)]
pub(super) struct Offsets {
    /// `V_0` of each accelerometer.
    pub value: Vec<V3>,
    /// Their standard errors.
    pub std: Vec<V3>,
}

/// The offsets of the sensitivities' solve.
pub(super) fn offsets(sens: &Sensitivities) -> Offsets {
    Offsets {
        value: sens.offset.clone(),
        std: sens.offset_std.clone(),
    }
}
