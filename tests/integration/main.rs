//! The integration tests: one test crate (one binary linking forcefuse once), one module per
//! topic, helpers in `support`. Run one module with
//!
//! ```sh
//! cargo test --release --test integration riccati_reference
//! ```
//!
//! The allocation-counting tests (`tests/observer_alloc.rs`, `tests/sim_alloc.rs`) are binaries of
//! their own: they install a process-wide counting global allocator.

mod support;

#[cfg(feature = "ros2")]
mod bag_import;
mod calibration_budget;
mod calibration_default;
mod calibration_errors;
mod calibration_file_integrity;
mod calibration_montecarlo;
mod calibration_proptest;
mod cli_bad_input;
mod cli_outputs;
mod cli_resample;
mod demo_cli;
mod demo_outputs;
mod fuzz;
mod ident_errors;
mod ident_orders;
mod ident_proptest;
mod ident_reference;
mod impedance_stiff;
mod log_csv;
mod log_format;
mod lti_reference;
mod metrics_core;
mod metrics_spectral;
mod never_worse;
mod observer_design;
mod observer_experiments;
mod observer_faults;
mod observer_monitor;
mod plan;
mod reliability_rows;
mod report_figure;
mod report_markdown;
mod riccati_reference;
mod score_cli;
mod sim_cli;
mod sim_contact;
mod sim_faults;
mod sim_keys;
mod sim_programs;
mod sim_rest;
mod sim_scenario;
mod sim_step;
mod study_cli;
