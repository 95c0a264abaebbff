//! The observer's watch on itself: per-sample status flags, the settings of its innovation
//! monitor and the per-sample output that carries both (derivation in `docs/observer.md` §8).
//!
//! The observer compares what its sensors say with what its own design predicts they should say.
//! The statistic it trusts its model by is the difference `d = F̂_obs − F̂_nf` between its own
//! estimate and the naive-fused one (`u' − m â`, lag-free): the true force cancels in `d`, so `d`
//! is observable, and under the design it is `m (â_a − â_u) + L ν` (the predicted lag difference
//! of the two sensors plus a known combination `L` of the innovations `ν`, variance `L S Lᵀ`).
//! A model error adds to `d` what the design does not explain; the trust `τ ∈ [0, 1]` blends the
//! estimate `F̂ = F̂_nf + τ d` continuously down to the naive-fused estimate.

use std::ops::{BitOr, BitOrAssign};

use nalgebra::Vector3;

/// Bit flags of one sample's estimate (the `status` column of `forcefuse observe`; the bit
/// values are part of the log format, `docs/observer.md` §8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Status(u32);

impl Status {
    /// Nothing to report: steady gains, full trust, every channel used.
    pub const NONE: Status = Status(0);
    /// World axis x ran its contact-transient mode (bit 0, value 1).
    pub const TRANSIENT_X: Status = Status(1 << 0);
    /// World axis y ran its contact-transient mode (bit 1, value 2).
    pub const TRANSIENT_Y: Status = Status(1 << 1);
    /// World axis z ran its contact-transient mode (bit 2, value 4).
    pub const TRANSIENT_Z: Status = Status(1 << 2);
    /// World axis x's trust in its model is reduced (bit 3, value 8).
    pub const REDUCED_TRUST_X: Status = Status(1 << 3);
    /// World axis y's trust in its model is reduced (bit 4, value 16).
    pub const REDUCED_TRUST_Y: Status = Status(1 << 4);
    /// World axis z's trust in its model is reduced (bit 5, value 32).
    pub const REDUCED_TRUST_Z: Status = Status(1 << 5);
    /// The force reading failed the innovation gate on some world axis and was not used at this
    /// sample (bit 6, value 64).
    pub const FORCE_GATED: Status = Status(1 << 6);
    /// An accelerometer channel is excluded from the fusion: dead, stuck, saturated, spiking or
    /// drifting (`observer::channels`); the other accelerometers carry on, or the robot model's
    /// prediction where none is left (bit 7, value 128).
    pub const ACCELEROMETER_EXCLUDED: Status = Status(1 << 7);
    /// The time since the previous sample exceeds the sample period by more than half a period
    /// (a dropped or late sample, bit 8, value 256). The observer has coasted through the
    /// missing samples: a time update each, without measurements, the reference continued
    /// from the last two propagated. Also set on a row a resampler interpolated that the
    /// observer coasted through (`ForceObserver::coast_output`, with the row's reference).
    pub const SAMPLE_GAP: Status = Status(1 << 8);
    /// A force-sensor channel repeats its reading for longer than its quantisation explains
    /// (clipped at the sensor's range, dead or stuck) and is not used: the contact force on the
    /// world axes it feeds comes from the robot's motion alone (bit 9, value 512).
    pub const FORCE_CHANNEL_EXCLUDED: Status = Status(1 << 9);

    /// The transient flag of world axis `axis` (0 = x, 1 = y, 2 = z).
    pub const fn transient(axis: usize) -> Status {
        Status(1 << axis)
    }

    /// The reduced-trust flag of world axis `axis` (0 = x, 1 = y, 2 = z).
    pub const fn reduced_trust(axis: usize) -> Status {
        Status(1 << (3 + axis))
    }

    /// The flags as an integer.
    pub const fn bits(self) -> u32 {
        self.0
    }

    /// Flags from an integer (unknown bits are kept).
    pub const fn from_bits(bits: u32) -> Status {
        Status(bits)
    }

    /// Whether every flag of `other` is set.
    pub const fn contains(self, other: Status) -> bool {
        self.0 & other.0 == other.0
    }

    /// Whether no flag is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether any axis ran its transient mode.
    pub const fn any_transient(self) -> bool {
        self.0 & 0b111 != 0
    }
}

impl BitOr for Status {
    type Output = Status;
    fn bitor(self, rhs: Status) -> Status {
        Status(self.0 | rhs.0)
    }
}

impl BitOrAssign for Status {
    fn bitor_assign(&mut self, rhs: Status) {
        self.0 |= rhs.0;
    }
}

/// One sample's estimate with what the observer knows about it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorOutput {
    /// Contact force `F̂`, tool frame, N.
    pub force_tool: Vector3<f64>,
    /// Contact force `F̂`, world frame, N.
    pub force_world: Vector3<f64>,
    /// Trust in the robot model per world axis, `[0, 1]`: 1 is the observer's estimate, 0 the
    /// naive-fused one (`u' − m â`), in between a blend.
    pub trust: Vector3<f64>,
    /// Bit flags of this sample.
    pub status: Status,
}

impl Default for EstimatorOutput {
    fn default() -> Self {
        Self {
            force_tool: Vector3::zeros(),
            force_world: Vector3::zeros(),
            trust: Vector3::repeat(1.0),
            status: Status::NONE,
        }
    }
}

/// Settings of the innovation monitor (choices, not measurements; `docs/observer.md` §8).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MonitorSettings {
    /// Time constant of the exponential windows over which the mean squares of `d` and of the
    /// position innovation are compared with the design's prediction, s.
    pub window_s: f64,
    /// The windowed mean square of `d` may exceed the design's prediction by this factor before
    /// trust is reduced (room for the window's own scatter).
    pub consistency_ratio: f64,
    /// The status reports reduced trust below this trust.
    pub reduced_trust_below: f64,
    /// A force innovation above this many standard deviations of the transient gains' force
    /// innovation is no physical force change: the reading is not used (gated).
    pub force_gate_sigma: f64,
    /// At most this many consecutive samples are gated; a reading that stays is real.
    pub force_gate_max_samples: u32,
    /// A sample further than this many sample periods from the previous one is a gap.
    pub gap_periods: f64,
}

impl Default for MonitorSettings {
    fn default() -> Self {
        Self {
            window_s: 0.05,
            consistency_ratio: 2.0,
            reduced_trust_below: 0.99,
            force_gate_sigma: 1000.0,
            force_gate_max_samples: 2,
            gap_periods: 1.5,
        }
    }
}

/// The windowed consistency test of one statistic: exponential windows over its observed and its
/// predicted mean square.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Consistency {
    observed: f64,
    predicted: f64,
}

impl Consistency {
    /// Adds one sample: `value²` observed against `variance` predicted, window weight `alpha`.
    #[inline]
    pub(crate) fn add(&mut self, value: f64, variance: f64, alpha: f64) {
        if self.predicted <= 0.0 {
            // A fresh window starts as a full window the design explains: one sample alone
            // says little.
            self.observed = variance;
            self.predicted = variance;
        }
        self.observed += alpha * (value * value - self.observed);
        self.predicted += alpha * (variance - self.predicted);
    }

    /// Observed over predicted mean square (1 when the design explains the statistic; 1 before
    /// any sample).
    #[inline]
    pub(crate) fn ratio(&self) -> f64 {
        if self.predicted > 0.0 {
            self.observed / self.predicted
        } else {
            1.0
        }
    }

    /// Forget the window.
    pub(crate) fn reset(&mut self) {
        *self = Self::default();
    }
}

/// Window weight per sample of an exponential window of time constant `window` (s), sampled
/// every `h` (s).
#[inline]
pub(crate) fn window_weight(h: f64, window: f64) -> f64 {
    if window > 0.0 && h > 0.0 {
        1.0 - (-h / window).exp()
    } else {
        1.0
    }
}

/// Trust from the ratio `χ` of observed to predicted mean square of `d`: `1` up to the
/// consistency ratio `χ₀`, then `1 / (1 + χ − χ₀)`. With `d = d₀ + b` (`d₀` the design's part,
/// `b` a model error independent of the noise), the blend `F̂_nf + τ d` has least error variance
/// at `τ = E[d₀²] / E[d²] = 1/χ`; the margin `χ₀` keeps the window's scatter from reducing trust
/// where the model is right.
#[inline]
pub(crate) fn trust_from_ratio(ratio: f64, consistency_ratio: f64) -> f64 {
    let excess = (ratio - consistency_ratio).max(0.0);
    if excess.is_finite() {
        1.0 / (1.0 + excess)
    } else {
        0.0
    }
}
