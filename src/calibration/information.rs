//! How much a calibration program taught, per second of robot time: the D-optimality criterion
//! of the calibrated parameters (issue 14; `docs/error-analysis.md` §5).
//!
//! For a block of `p` parameters with covariance `Σ` (the inverse of their Fisher information
//! `F`), `det(F)^(1/p) = det(Σ)^(−1/p)` is the geometric mean of the information per parameter:
//! it does not depend on how the parameters are combined, and a program that repeats the same
//! motion twice doubles it. Divided by the program's robot time it is the information per
//! second, so two programs on one cell compare by their ratio (the units cancel) and a shorter
//! program is better only where it excites better, not where it merely runs longer. The blocks
//! are the calibration's independent fits: mass and bias, each accelerometer's joint solve
//! (sensitivities, mounting, offsets), each axis's robot model, the servo stiffnesses. A block
//! whose covariance is not positive definite (a parameter the data did not determine) has no
//! information figure.

use super::estimate::Provenance;
use super::file::Calibration;
use crate::frames::Axis;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// One block of calibrated parameters and its covariance's determinant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InformationBlock {
    /// What the block holds.
    pub name: String,
    /// Number of parameters.
    pub parameters: usize,
    /// `ln det Σ` of the block (mixed units; `None` if `Σ` is not positive definite).
    pub log_det_covariance: Option<f64>,
}

impl InformationBlock {
    fn of(name: String, covariance: DMatrix<f64>) -> Self {
        let parameters = covariance.nrows();
        let log_det_covariance = covariance
            .iter()
            .all(|v| v.is_finite())
            .then(|| covariance.cholesky())
            .flatten()
            .map(|c| 2.0 * c.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>())
            .filter(|v| v.is_finite());
        Self {
            name,
            parameters,
            log_det_covariance,
        }
    }

    /// Geometric mean of the parameters' standard errors, `det(Σ)^(1/2p)` (in the block's
    /// units, correlations included).
    pub fn mean_std(&self) -> Option<f64> {
        self.log_det_covariance
            .map(|l| (l / (2.0 * self.parameters as f64)).exp())
    }

    /// Information per parameter and second of robot time, `det(Σ)^(−1/p) / T`.
    pub fn per_second(&self, robot_time_s: f64) -> Option<f64> {
        self.log_det_covariance
            .map(|l| (-l / self.parameters as f64).exp() / robot_time_s)
    }
}

/// The information of every block of a calibration, and the program's robot time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProgramInformation {
    /// Robot time of the calibration program, s.
    pub robot_time_s: f64,
    /// The blocks, in report order.
    pub blocks: Vec<InformationBlock>,
}

impl ProgramInformation {
    /// The blocks of `cal` with the covariances `prov` kept.
    pub fn of(cal: &Calibration, prov: &Provenance) -> Self {
        let matrix = |rows: &[&[f64]]| DMatrix::from_fn(rows.len(), rows.len(), |r, c| rows[r][c]);
        let mut blocks = vec![InformationBlock::of(
            "mass and force bias".into(),
            matrix(&prov.mass_bias_covariance.each_ref().map(|r| &r[..])),
        )];
        for (j, c) in prov.accelerometer_covariance.iter().enumerate() {
            blocks.push(InformationBlock::of(
                format!("accelerometer {}: sensitivities, mounting, offsets", j + 1),
                matrix(&c.each_ref().map(|r| &r[..])),
            ));
        }
        for axis in Axis::ALL {
            let c = &prov.robot_model_covariance[axis.index()];
            blocks.push(InformationBlock::of(
                format!("robot model, axis {axis}"),
                matrix(&c.each_ref().map(|r| &r[..])),
            ));
        }
        let stiffness: Vec<f64> = Axis::ALL
            .iter()
            .filter_map(|&a| cal.axis[a].servo_stiffness_std_n_per_m)
            .collect();
        if !stiffness.is_empty() {
            blocks.push(InformationBlock::of(
                "servo stiffnesses".into(),
                DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                    stiffness.len(),
                    stiffness.iter().map(|s| s * s),
                )),
            ));
        }
        Self {
            robot_time_s: cal.robot_time_s,
            blocks,
        }
    }

    /// The D-criterion of all blocks together per second of robot time, `det(Σ)^(−1/p) / T`
    /// over every parameter (the blocks independent); `None` if a block has none.
    pub fn per_second(&self) -> Option<f64> {
        let mut log_det = 0.0;
        let mut p = 0usize;
        for b in &self.blocks {
            log_det += b.log_det_covariance?;
            p += b.parameters;
        }
        (p > 0).then(|| (-log_det / p as f64).exp() / self.robot_time_s)
    }
}
