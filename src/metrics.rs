//! How an observer is judged (SPEC §9).
//!
//! Everything here works on plain time series: time stamps `t` (s) and force series (N, tool
//! frame) as `&[Vector3<f64>]`, so it serves any estimate (observer or baseline) and any log.
//!
//! Definitions, with `e = F̂ − F_true` per axis:
//! - **contact onset** `t_on`: the first instant the contact measure of `F_true` exceeds the
//!   threshold (default 5 N). The measure is the norm `|F_true|` by default (the natural choice
//!   for the oblique 30° impact, where no single axis carries the whole force), or the absolute
//!   axis component (see [`OnsetMeasure`]). The instant is interpolated linearly between the last
//!   sample at or below the threshold and the first above it.
//! - **phases**: free `t < t_on − w`, transition `|t − t_on| ≤ w`, contact `t > t_on + w`, with
//!   the half-width `w = 0.25 s` by default.
//! - **RMS and mean of `e`** per phase and per axis (the mean is the bias).
//! - **high-frequency noise**: RMS of `e` above 25 Hz in the contact phase
//!   ([`band_rms_above`], record detrended by its mean by default). The record is laid on the
//!   log's sample grid: timestamp jitter does not move a sample off it, and an isolated dropped
//!   sample (one or two in a row, SPEC §8) is interpolated linearly between its neighbours.
//! - **onset delay**: the first instant the same measure of `F̂` exceeds the threshold, minus
//!   `t_on`. The search for `F̂` starts at the first sample of the transition window
//!   (`t ≥ t_on − w`), so inertial spikes of a raw baseline during free motion do not count; an
//!   estimate already above the threshold there crosses at that sample (delay ≈ −w). `None` when
//!   the estimate never crosses.

mod spectral;

pub use spectral::{Detrend, band_rms_above, psd_welch};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::log::{GAP_FACTOR, JITTER_FACTOR, grid_fit};

/// Fewest contact-phase samples for which the high-frequency noise is computed.
pub const MIN_HF_SAMPLES: usize = 16;

/// Why metrics could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// A required series has no samples.
    #[error("{what} is empty")]
    Empty {
        /// Which series.
        what: &'static str,
    },
    /// Two series that must be sample-aligned differ in length.
    #[error("length mismatch: {what} has {got} samples, expected {expected}")]
    LengthMismatch {
        /// Which series.
        what: &'static str,
        /// Length of the time series.
        expected: usize,
        /// Length found.
        got: usize,
    },
    /// NaN or infinity in the data.
    #[error("{what} has a non-finite value at sample {index}")]
    NonFinite {
        /// Which series.
        what: &'static str,
        /// First offending sample.
        index: usize,
    },
    /// Time stamps do not strictly increase.
    #[error("time stamps must strictly increase: t[{index}] ≤ t[{}]", index - 1)]
    TimeNotIncreasing {
        /// First sample whose time is not after its predecessor's.
        index: usize,
    },
    /// Sample spacing varies too much for a spectrum.
    #[error(
        "sampling is not uniform in the {what}: interval before sample {index} is {interval_s} s, \
         mean {mean_interval_s} s"
    )]
    NonUniformSampling {
        /// Which record.
        what: &'static str,
        /// Sample after the offending interval.
        index: usize,
        /// The offending interval (s).
        interval_s: f64,
        /// Mean interval (s).
        mean_interval_s: f64,
    },
    /// The true contact force never exceeds the threshold: the log has no contact.
    #[error("no contact in the log: the true contact force never exceeds {threshold_n} N")]
    NoContact {
        /// The onset threshold (N).
        threshold_n: f64,
    },
    /// A parameter is out of its domain.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// A record is shorter than the computation needs.
    #[error("{what} has {got} samples, need at least {need}")]
    TooShort {
        /// Which record.
        what: &'static str,
        /// Samples given.
        got: usize,
        /// Samples needed.
        need: usize,
    },
    /// The caller's mask flags no row.
    #[error("the window mask flags no sample")]
    EmptyWindow,
    /// The FFT library refused its buffers (internal inconsistency).
    #[error("FFT failed: {0}")]
    Fft(String),
}

pub use crate::frames::Axis;

/// One value per tool axis (serialises as `{"x": .., "y": .., "z": ..}`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerAxis {
    /// Tool x.
    pub x: f64,
    /// Tool y.
    pub y: f64,
    /// Tool z.
    pub z: f64,
}

impl PerAxis {
    /// The value of `axis`.
    pub fn get(&self, axis: Axis) -> f64 {
        match axis {
            Axis::X => self.x,
            Axis::Y => self.y,
            Axis::Z => self.z,
        }
    }

    fn from_vector(v: &Vector3<f64>) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

/// The scalar that decides when a force "exceeds" the contact threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnsetMeasure {
    /// Euclidean norm of the 3D force (default).
    #[default]
    Norm,
    /// Absolute value of the component on the axis of interest.
    AxisComponent,
}

impl OnsetMeasure {
    fn of(self, f: &Vector3<f64>, axis: Axis) -> f64 {
        match self {
            OnsetMeasure::Norm => f.norm(),
            OnsetMeasure::AxisComponent => f[axis.index()].abs(),
        }
    }
}

/// Parameters of the SPEC §9 metrics. [`Default`] gives the SPEC values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Contact threshold (N), default 5.
    pub contact_threshold_n: f64,
    /// Which measure of the force is compared with the threshold, default the norm.
    pub onset_measure: OnsetMeasure,
    /// Half-width `w` of the transition window around `t_on` (s), default 0.25.
    pub transition_half_width_s: f64,
    /// Lower edge of the high-frequency band (Hz), default 25.
    pub hf_cutoff_hz: f64,
    /// Detrending of the contact-phase error before its spectrum, default the mean.
    pub hf_detrend: Detrend,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            contact_threshold_n: 5.0,
            onset_measure: OnsetMeasure::Norm,
            transition_half_width_s: 0.25,
            hf_cutoff_hz: 25.0,
            hf_detrend: Detrend::Mean,
        }
    }
}

impl MetricsConfig {
    fn validate(&self) -> Result<(), MetricsError> {
        let positive = |name, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(MetricsError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite and > 0",
                })
            }
        };
        positive("contact_threshold_n", self.contact_threshold_n)?;
        positive("hf_cutoff_hz", self.hf_cutoff_hz)?;
        if !(self.transition_half_width_s.is_finite() && self.transition_half_width_s >= 0.0) {
            return Err(MetricsError::InvalidParameter {
                name: "transition_half_width_s",
                value: self.transition_half_width_s,
                reason: "must be finite and ≥ 0",
            });
        }
        Ok(())
    }
}

/// The three phases of an experiment around the contact onset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// `t < t_on − w`.
    Free,
    /// `|t − t_on| ≤ w`.
    Transition,
    /// `t > t_on + w`.
    Contact,
}

impl Phase {
    /// The phase of instant `t` (s) for onset `t_on` (s) and half-width `w` (s).
    pub fn of(t: f64, t_on: f64, half_width: f64) -> Phase {
        if t < t_on - half_width {
            Phase::Free
        } else if t > t_on + half_width {
            Phase::Contact
        } else {
            Phase::Transition
        }
    }
}

/// Error statistics over a set of samples (N, tool frame).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Number of samples.
    pub samples: usize,
    /// Time of the first sample (s).
    pub start_s: f64,
    /// Time of the last sample (s).
    pub end_s: f64,
    /// RMS of `e = F̂ − F_true` per axis (N).
    pub rms_n: PerAxis,
    /// Mean of `e` per axis: the bias (N).
    pub mean_n: PerAxis,
}

/// The SPEC §9 metrics of one estimate on one experiment log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObserverMetrics {
    /// Axis of interest of the experiment.
    pub axis: Axis,
    /// Parameters used.
    pub config: MetricsConfig,
    /// Contact onset `t_on` of the true force (s).
    pub t_on_s: f64,
    /// Errors in free motion; `None` when the log starts inside the transition window.
    pub free: Option<ErrorStats>,
    /// Errors in the transition window; `None` when no sample falls in it.
    pub transition: Option<ErrorStats>,
    /// Errors in contact; `None` when the log ends inside the transition window.
    pub contact: Option<ErrorStats>,
    /// RMS of `e` above the cutoff in the contact phase, per axis (N); `None` when the contact
    /// phase has fewer than [`MIN_HF_SAMPLES`] samples.
    pub hf_noise_n: Option<PerAxis>,
    /// First instant the estimate exceeds the threshold, searched from the transition window (s).
    pub estimate_onset_s: Option<f64>,
    /// `estimate_onset_s − t_on_s` (s); `None` when the estimate never crosses.
    pub onset_delay_s: Option<f64>,
}

impl ObserverMetrics {
    /// The statistics of `phase`, if it has samples.
    pub fn phase(&self, phase: Phase) -> Option<&ErrorStats> {
        match phase {
            Phase::Free => self.free.as_ref(),
            Phase::Transition => self.transition.as_ref(),
            Phase::Contact => self.contact.as_ref(),
        }
    }

    /// RMS error on the axis of interest in `phase` (N).
    pub fn rms_n(&self, phase: Phase) -> Option<f64> {
        self.phase(phase).map(|s| s.rms_n.get(self.axis))
    }

    /// Mean error (bias) on the axis of interest in `phase` (N).
    pub fn mean_n(&self, phase: Phase) -> Option<f64> {
        self.phase(phase).map(|s| s.mean_n.get(self.axis))
    }

    /// High-frequency noise on the axis of interest (N).
    pub fn hf_noise_axis_n(&self) -> Option<f64> {
        self.hf_noise_n.map(|v| v.get(self.axis))
    }
}

fn check_forces(
    what: &'static str,
    f: &[Vector3<f64>],
    expected: usize,
) -> Result<(), MetricsError> {
    if f.len() != expected {
        return Err(MetricsError::LengthMismatch {
            what,
            expected,
            got: f.len(),
        });
    }
    if let Some(index) = f.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
        return Err(MetricsError::NonFinite { what, index });
    }
    Ok(())
}

fn check_time(t: &[f64]) -> Result<(), MetricsError> {
    if t.is_empty() {
        return Err(MetricsError::Empty {
            what: "time series",
        });
    }
    if let Some(index) = t.iter().position(|v| !v.is_finite()) {
        return Err(MetricsError::NonFinite {
            what: "time series",
            index,
        });
    }
    if let Some(k) = t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(MetricsError::TimeNotIncreasing { index: k + 1 });
    }
    Ok(())
}

/// First instant at or after sample `from` where `measure` exceeds `threshold`, linearly
/// interpolated from the previous sample when that one is also in the search range.
fn first_crossing(t: &[f64], measure: &[f64], from: usize, threshold: f64) -> Option<f64> {
    let k = from + measure[from..].iter().position(|&m| m > threshold)?;
    if k == from {
        return Some(t[k]);
    }
    let (m0, m1) = (measure[k - 1], measure[k]);
    let frac = (threshold - m0) / (m1 - m0);
    Some(t[k - 1] + frac * (t[k] - t[k - 1]))
}

/// Statistics of `e = estimate − truth` over `rows` (increasing indices); `None` if no row.
fn accumulate(
    t: &[f64],
    estimate: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    rows: impl Iterator<Item = usize>,
) -> Option<ErrorStats> {
    let (mut n, mut first, mut last) = (0usize, None, 0);
    let (mut sum, mut sum_sq) = (Vector3::zeros(), Vector3::zeros());
    for k in rows {
        let e = estimate[k] - truth[k];
        sum += e;
        sum_sq += e.component_mul(&e);
        n += 1;
        first.get_or_insert(k);
        last = k;
    }
    let first = first?;
    let nf = n as f64;
    Some(ErrorStats {
        samples: n,
        start_s: t[first],
        end_s: t[last],
        rms_n: PerAxis::from_vector(&(sum_sq / nf).map(f64::sqrt)),
        mean_n: PerAxis::from_vector(&(sum / nf)),
    })
}

/// The sample grid of `t` for a spectrum, by the log's rules ([`Log::timing`]): the sample
/// period (the least-squares slope of `t` against the grid index) and each sample's grid index.
/// A step up to [`JITTER_FACTOR`] median intervals is one period (timestamp jitter: the samples
/// themselves are taken on the grid), a step up to [`GAP_FACTOR`] is `round(step / h̃)` periods
/// (dropped samples); a larger one, or one shorter than half an interval, is
/// [`MetricsError::NonUniformSampling`].
///
/// [`Log::timing`]: crate::log::Log::timing
fn sample_grid(what: &'static str, t: &[f64]) -> Result<(f64, Vec<usize>), MetricsError> {
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    let mut index = Vec::with_capacity(t.len());
    index.push(0usize);
    for (k, w) in t.windows(2).enumerate() {
        let dt = w[1] - w[0];
        let periods = dt / median;
        if !(0.5..=GAP_FACTOR).contains(&periods) {
            return Err(MetricsError::NonUniformSampling {
                what,
                index: k + 1,
                interval_s: dt,
                mean_interval_s: median,
            });
        }
        let n = if periods <= JITTER_FACTOR {
            1
        } else {
            periods.round() as usize
        };
        index.push(index[k] + n);
    }
    let grid: Vec<f64> = index.iter().map(|&i| i as f64).collect();
    Ok((grid_fit(&grid, t).0, index))
}

/// The series `values` at grid indices `index` (increasing) on every index from the first to
/// the last: the missing ones interpolated linearly.
fn on_grid(values: &[f64], index: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(index[index.len() - 1] - index[0] + 1);
    for k in 0..values.len() {
        if k > 0 {
            let gap = index[k] - index[k - 1];
            for j in 1..gap {
                let s = j as f64 / gap as f64;
                out.push(values[k - 1] + (values[k] - values[k - 1]) * s);
            }
        }
        out.push(values[k]);
    }
    out
}

/// Computes the SPEC §9 metrics of `estimate` against `truth` (both N, tool frame, one row per
/// time stamp of `t`, s) for an experiment on `axis`. See the module documentation for the
/// definitions. Errors: empty or non-increasing `t`, mismatched lengths, NaN/inf anywhere,
/// invalid `config`, no contact (`truth` never above the threshold), non-uniform sampling in the
/// contact phase.
pub fn evaluate(
    t: &[f64],
    estimate: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    axis: Axis,
    config: &MetricsConfig,
) -> Result<ObserverMetrics, MetricsError> {
    config.validate()?;
    check_time(t)?;
    check_forces("estimate", estimate, t.len())?;
    check_forces("truth", truth, t.len())?;

    let threshold = config.contact_threshold_n;
    let w = config.transition_half_width_s;
    let measure = |f: &[Vector3<f64>]| -> Vec<f64> {
        f.iter().map(|v| config.onset_measure.of(v, axis)).collect()
    };
    let truth_measure = measure(truth);
    let t_on = first_crossing(t, &truth_measure, 0, threshold).ok_or(MetricsError::NoContact {
        threshold_n: threshold,
    })?;

    // Phases are contiguous because t increases.
    let transition_start = t.partition_point(|&ti| Phase::of(ti, t_on, w) == Phase::Free);
    let contact_start = t.partition_point(|&ti| Phase::of(ti, t_on, w) != Phase::Contact);
    let free = accumulate(t, estimate, truth, 0..transition_start);
    let transition = accumulate(t, estimate, truth, transition_start..contact_start);
    let contact = accumulate(t, estimate, truth, contact_start..t.len());

    let contact_len = t.len() - contact_start;
    let hf_noise_n = if contact_len >= MIN_HF_SAMPLES {
        let tc = &t[contact_start..];
        let (h, index) = sample_grid("contact phase", tc)?;
        let mut values = [0.0; 3];
        let mut error = vec![0.0; contact_len];
        for (i, value) in values.iter_mut().enumerate() {
            for (r, k) in error.iter_mut().zip(contact_start..) {
                *r = estimate[k][i] - truth[k][i];
            }
            let record = on_grid(&error, &index);
            *value = band_rms_above(&record, h, config.hf_cutoff_hz, config.hf_detrend)?;
        }
        Some(PerAxis {
            x: values[0],
            y: values[1],
            z: values[2],
        })
    } else {
        None
    };

    let estimate_onset_s = if transition_start < t.len() {
        first_crossing(t, &measure(estimate), transition_start, threshold)
    } else {
        None
    };

    Ok(ObserverMetrics {
        axis,
        config: *config,
        t_on_s: t_on,
        free,
        transition,
        contact,
        hf_noise_n,
        estimate_onset_s,
        onset_delay_s: estimate_onset_s.map(|te| te - t_on),
    })
}

/// Error statistics over the rows flagged by `mask`, e.g. a constant-velocity stretch of free
/// motion where the inertial terms vanish and the mean error exposes a calibration bias.
/// `estimate`, `truth` (N, tool frame) and `mask` must have equal lengths; `t` (s) too.
pub fn masked_error_stats(
    t: &[f64],
    estimate: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    mask: &[bool],
) -> Result<ErrorStats, MetricsError> {
    check_time(t)?;
    check_forces("estimate", estimate, t.len())?;
    check_forces("truth", truth, t.len())?;
    if mask.len() != t.len() {
        return Err(MetricsError::LengthMismatch {
            what: "mask",
            expected: t.len(),
            got: mask.len(),
        });
    }
    let rows = (0..t.len()).filter(|&k| mask[k]);
    accumulate(t, estimate, truth, rows).ok_or(MetricsError::EmptyWindow)
}
