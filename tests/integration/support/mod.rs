//! Helpers shared by the integration-test modules (not tests themselves).

pub mod calibration_common;
pub mod cli;
pub mod randomised;
pub mod reference_vectors;
pub mod sim_common;
