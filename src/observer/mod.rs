//! The 3D contact-force observer (SPEC §4) and the baselines of SPEC §9.
//!
//! - [`design`]: the augmented per-axis model, `Q`/`R`, discrete Riccati gains (and the paper's
//!   continuous design for comparison), the Newton constraint (27).
//! - [`runtime`]: the real-time estimator ([`ForceObserver`]); `step` does no allocation and no
//!   I/O.
//! - [`channels`]: the online checks of every accelerometer channel (dead, stuck, saturated,
//!   spiking, drifting) and the fusion of the channels they keep.
//! - [`monitor`]: the observer's watch on itself: trust, status flags ([`Status`]) and the
//!   per-sample [`EstimatorOutput`].
//! - [`baselines`]: raw, naive, naive-fused and low-pass, behind the same
//!   [`ContactForceEstimator`] interface.
//! - [`offline`]: the observer and every baseline run over a recorded log
//!   ([`estimate_offline`]).
//!
//! The derivation is written down in `docs/observer.md`.

pub mod alignment;
pub mod baselines;
pub mod channels;
pub mod design;
pub mod monitor;
pub mod offline;
pub mod runtime;

pub use baselines::{Baseline, BaselineKind};
pub use channels::{AccelerometerChannels, ChannelFault, ChannelSettings, ForceChannels};
pub use design::{
    AxisModel, AxisNoise, AxisObserverDesign, DesignError, GainSet, ObserverTuning, RobotModel,
    SensorChannels, ToolMount, design_axis, design_axis_continuous,
};
pub use monitor::{EstimatorOutput, MonitorSettings, Status};
pub use offline::{
    ESTIMATE_COLUMNS, NamedEstimates, OfflineError, SAMPLE_PERIOD_TOLERANCE, check_sample_period,
    estimate_offline, estimate_offline_resampled, log_row, run_estimator, run_observer,
    run_observer_resampled,
};
pub use runtime::{
    AxisObserver, ContactForceEstimator, EstimatorError, EstimatorInput, ForceObserver, SensorModel,
};
