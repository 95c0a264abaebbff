//! The sensor chains' alignment: the force sensor and the accelerometers read the tool's motion
//! through chains of different delay (filters, latency). In free motion `u' = m a` exactly, so
//! naive-fused `u' − m â` is wrong by `m (a(t − τ_u) − a(t − τ_a))`: at a 16 Hz structural mode
//! with a 6 ms accelerometer latency that is 60 % of the tool's inertial force. Delaying the
//! earlier chain by the calibrated relative delay `Δ = τ_a − τ_u` removes it at every frequency,
//! model-free. In contact it would cost more than it gains (a force sensor read `Δ` late; early
//! accelerometers' view of an impact's deceleration given up), so the observer uses the aligned
//! difference only out of contact (`docs/observer.md` §3, "The sensor chains' alignment in free
//! motion").

/// Longest relative delay the alignment holds, in sample periods (a fixed-size history: no
/// allocation per sample).
pub const ALIGNMENT_MAX_SAMPLES: usize = 16;

/// A fixed-size history of one chain's readings, newest at `head` (a ring).
#[derive(Clone, Copy, Debug, Default)]
struct History {
    values: [f64; ALIGNMENT_MAX_SAMPLES + 2],
    head: usize,
    len: usize,
}

impl History {
    #[inline]
    fn push(&mut self, value: f64) {
        let n = self.values.len();
        self.head = (self.head + 1) % n;
        self.values[self.head] = value;
        self.len = (self.len + 1).min(n);
    }

    /// The reading `delay` samples ago, linear between samples (the oldest where the history
    /// does not reach back that far; at least one reading pushed).
    #[inline]
    fn at(&self, delay: f64) -> f64 {
        let n = self.values.len();
        let read = |age: usize| self.values[(self.head + n - age.min(self.len - 1)) % n];
        let whole = delay.floor();
        let fraction = delay - whole;
        let age = whole as usize;
        (1.0 - fraction) * read(age) + fraction * read(age + 1)
    }

    fn newest(&self) -> Option<f64> {
        (self.len > 0).then(|| self.values[self.head])
    }
}

/// The chains' histories, the delay the earlier one is read at, and the windows that say how
/// much of the alignment to apply.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct ChainAlignment {
    /// The relative delay, in sample periods (0: off).
    delay: f64,
    /// Whether the accelerometers' chain is the earlier one (it is then the delayed one).
    delay_accelerometers: bool,
    force: History,
    acceleration: History,
    /// This sample's mismatch `plain − aligned` (N) and the inertial part of a mismatch, the
    /// accelerometers' change over the delay times the mass (N).
    mismatch: f64,
    inertial: f64,
    /// Windowed mean squares of the two, N².
    mismatch_window: f64,
    inertial_window: f64,
    /// Windowed mean square of the mismatch over every sample (N²): the jump test's reference
    /// (the weight's windows learn outside transients only).
    jump_window: f64,
    /// The robot model's sensor lag differences of the last samples (N), for
    /// [`Self::model_lag_share`].
    model_lag: History,
    /// Windowed over every sample: the model's lag difference times the measured one, and its
    /// square (N²), for [`Self::model_lag_share`].
    lag_product_window: f64,
    model_lag_window: f64,
    /// Samples, this one included, for which the alignment stands aside after a jump of the
    /// mismatch ([`Self::suspended`]).
    suspended_left: usize,
    /// Windowed mean square of the force reading's change over one sample out of contact
    /// (N²), and how many samples it has learned from, for [`Self::force_jump`].
    force_change_window: f64,
    force_change_samples: usize,
}

/// A mismatch beyond this many standard deviations of its window (with the accelerometers'
/// noise) is a jump, not the motion's inertia (a choice, the transient test's default
/// threshold): a smooth motion's mismatch rises over samples (a sinusoid's peak is √2 of its
/// RMS), an impact's at once.
const JUMP_SIGMA: f64 = 5.0;

impl ChainAlignment {
    /// The alignment of chains whose accelerometers read `relative_delay` (s) after the force
    /// sensor (negative: before it), sampled every `h` (s). Off for a delay that is not finite,
    /// below a hundredth of a sample, or longer than [`ALIGNMENT_MAX_SAMPLES`] (the calibration
    /// file's check refuses such a delay before it gets here).
    pub(crate) fn new(relative_delay: f64, h: f64) -> Self {
        let delay = (relative_delay / h).abs();
        if !(delay.is_finite() && h > 0.0) || delay < 0.01 || delay > ALIGNMENT_MAX_SAMPLES as f64 {
            return Self::default();
        }
        Self {
            delay,
            delay_accelerometers: relative_delay < 0.0,
            ..Self::default()
        }
    }

    /// Whether it aligns anything.
    pub(crate) fn is_active(&self) -> bool {
        self.delay > 0.0
    }

    /// The relative delay, s (see [`Self::new`]; 0: off), for sample period `h` (s).
    pub(crate) fn relative_delay(&self, h: f64) -> f64 {
        if self.delay_accelerometers {
            -self.delay * h
        } else {
            self.delay * h
        }
    }

    /// Forget the histories and the windows.
    pub(crate) fn reset(&mut self) {
        *self = Self {
            delay: self.delay,
            delay_accelerometers: self.delay_accelerometers,
            ..Self::default()
        };
    }

    /// This sample's naive-fused difference with the chains aligned, `u'(t − Δ) − m â` or
    /// `u' − m â(t + Δ)` (N), from this sample's force `force` (N), kinematic acceleration `acc`
    /// (m/s²) and tool mass `mass` (kg); keeps the sample's mismatch for
    /// [`Self::observe`]. Until the histories reach back `Δ` the oldest reading stands in.
    ///
    /// A mismatch that jumps beyond [`JUMP_SIGMA`] of its window over every sample (weight
    /// `alpha`) and the accelerometers' noise (`acceleration_variance`, (m/s²)²) is a contact
    /// force the earlier chain already reads (an impact: the force sensor's step, or the
    /// accelerometers' view of its deceleration): aligned, it would be hidden until the later
    /// chain reads it too, so the alignment stands aside for that long ([`Self::suspended`]).
    #[inline]
    pub(crate) fn naive(
        &mut self,
        force: f64,
        acc: f64,
        mass: f64,
        acceleration_variance: f64,
        alpha: f64,
    ) -> f64 {
        self.force.push(force);
        self.acceleration.push(acc);
        let delayed_acc = self.acceleration.at(self.delay);
        let inertial = mass * (acc - delayed_acc);
        let aligned = if self.delay_accelerometers {
            force - mass * delayed_acc
        } else {
            self.force.at(self.delay) - mass * acc
        };
        self.mismatch = force - mass * acc - aligned;
        self.inertial = inertial;
        let square = self.mismatch * self.mismatch;
        let spread = self.jump_window + 2.0 * mass * mass * acceleration_variance;
        if square > JUMP_SIGMA * JUMP_SIGMA * spread {
            self.suspended_left = self.delay.ceil() as usize + 1;
        } else {
            self.suspended_left = self.suspended_left.saturating_sub(1);
        }
        if square.is_finite() {
            self.jump_window += alpha * (square - self.jump_window);
        }
        aligned
    }

    /// Where the force sensor is the earlier chain (the accelerometers read `Δ` after it),
    /// whether this sample's force reading changed by more than `threshold` standard deviations
    /// of its one-sample changes (their window, at least `floor` N², the reading's noise twice):
    /// the first sight of a contact, which neither the accelerometers nor a model driven by the
    /// motion have yet. A smooth motion changes the reading over samples, and the window learns
    /// it (weight `alpha`, while `learn`: out of contact, outside transients, never from a jump
    /// itself), and tests nothing before it has learned over its own length. Where the
    /// accelerometers read first they see the impact's deceleration first, and this is
    /// `false`. Must follow this sample's [`Self::naive`].
    #[inline]
    pub(crate) fn force_jump(
        &mut self,
        threshold: f64,
        floor: f64,
        learn: bool,
        alpha: f64,
    ) -> bool {
        if !self.is_active() || self.delay_accelerometers || self.force.len < 2 {
            return false;
        }
        let change = self.force.at(0.0) - self.force.at(1.0);
        let square = change * change;
        // Not before the window has learned over its own length.
        let learned = self.force_change_samples as f64 * alpha >= 1.0;
        let jump = learned && square > threshold * threshold * self.force_change_window.max(floor);
        if learn && !jump && square.is_finite() {
            self.force_change_window += alpha * (square - self.force_change_window);
            self.force_change_samples = self.force_change_samples.saturating_add(1);
        }
        jump
    }

    /// Whether the alignment stands aside at this sample: within the relative delay after a
    /// jump of the mismatch (see [`Self::naive`]), until the later chain reads what the
    /// earlier one did.
    #[inline]
    pub(crate) fn suspended(&self) -> bool {
        self.suspended_left > 0
    }

    /// How much of the robot model's sensor lag difference `model_lag` (N, this sample's, in
    /// its filtered states: `ℓ_m = m (â_a − â_u)`, what the estimate adds to naive-fused for
    /// the sensors' lags) the measured chains confirm, `[0, 1]`: the least-squares share
    /// `E[ℓ_m ℓ] / E[ℓ_m²]` (windows of weight `alpha` over every sample) of the model's `ℓ_m`
    /// in the one the accelerometers measure, `ℓ`. The true `ℓ = m (a(t − τ_a) − a(t − τ_u))`
    /// is the accelerometers' own change over the relative delay, in contact as in free
    /// motion: exactly `m (â(t) − â(t − |Δ|))` where they read first; one delay later
    /// `−m (â(t + Δ) − â(t))` where they read last (so the model's is taken `Δ` back). The
    /// accelerometers' noise does not enter the share's expectation (it is uncorrelated with
    /// the model's states). A model that misses the servo's coupling or its contact dynamics
    /// moves its lag states to explain the innovations it cannot, and reads a lag difference
    /// the accelerometers do not show: its share falls. Must follow this sample's
    /// [`Self::naive`]; 1 where the alignment is off.
    #[inline]
    pub(crate) fn model_lag_share(&mut self, model_lag: f64, alpha: f64) -> f64 {
        if !self.is_active() {
            return 1.0;
        }
        let model_lag = if model_lag.is_finite() {
            model_lag
        } else {
            0.0
        };
        let (lag, measured) = if self.delay_accelerometers {
            (model_lag, self.inertial)
        } else {
            // Compared a delay back: only then is the model's history kept.
            self.model_lag.push(model_lag);
            (self.model_lag.at(self.delay), -self.inertial)
        };
        let product = lag * measured;
        if product.is_finite() {
            self.lag_product_window += alpha * (product - self.lag_product_window);
            self.model_lag_window += alpha * (lag * lag - self.model_lag_window);
        }
        let share = self.lag_product_window / self.model_lag_window;
        if share.is_finite() {
            share.clamp(0.0, 1.0)
        } else {
            // No model lag yet: nothing to scale.
            1.0
        }
    }

    /// Adds this sample's mismatch and its inertial part to their windows (weight `alpha`).
    #[inline]
    pub(crate) fn observe(&mut self, alpha: f64) {
        self.mismatch_window += alpha * (self.mismatch * self.mismatch - self.mismatch_window);
        self.inertial_window += alpha * (self.inertial * self.inertial - self.inertial_window);
    }

    /// A sample without readings (dropped): the newest readings are held for it.
    #[inline]
    pub(crate) fn coast(&mut self) {
        if let (Some(f), Some(a)) = (self.force.newest(), self.acceleration.newest()) {
            self.force.push(f);
            self.acceleration.push(a);
        }
        if let Some(l) = self.model_lag.newest() {
            self.model_lag.push(l);
        }
    }

    /// How much of the alignment to apply, `[0, 1]`: the share of the windowed mismatch
    /// `J = E[(plain − aligned)²]` that the motion's inertia explains, `(J_i − χ₀ σ²) / J`,
    /// where `J_i` is the windowed square of the accelerometers' change over the delay times
    /// the mass, `σ² = 2 m² σ_a²` (`acceleration_variance` (m/s²)², `mass` kg) its noise and `χ₀`
    /// (`room`) the room for the window's scatter. In free motion the mismatch is all inertia
    /// and this is `1 − χ₀ σ² / J`: in a cruise, where it stays within the noise, the
    /// alignment has nothing to remove and would read an impact's first samples late (the
    /// earlier chain sees them first); where the motion makes the chains disagree
    /// (accelerations, a structural mode ringing) it applies in full. Where the force sensor
    /// reads first, a change of the contact force adds to `J` and not to `J_i`, so it lowers
    /// the weight too; where the accelerometers read first the mismatch is their own change
    /// (`J = J_i`), and an impact is held off by the jump test instead ([`Self::suspended`]).
    #[inline]
    pub(crate) fn weight(&self, acceleration_variance: f64, mass: f64, room: f64) -> f64 {
        let noise = 2.0 * mass * mass * acceleration_variance;
        let weight = (self.inertial_window - room * noise) / self.mismatch_window;
        // No window yet, or readings beyond any sensor's range (an overflowing window): none.
        if weight.is_finite() {
            weight.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic stand-in for white noise of unit variance (a fixed xorshift sequence
    /// from `seed`, uniform).
    fn unit_noise(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state as f64 / u64::MAX as f64 - 0.5) * 12f64.sqrt()
        }
    }

    #[test]
    fn a_delayed_chain_is_read_at_its_delay_between_samples() {
        let h = 0.004;
        // Accelerometers 6 ms after the force sensor: the force is read 1.5 samples late.
        let mut a = ChainAlignment::new(0.006, h);
        assert!(a.is_active());
        assert!((a.relative_delay(h) - 0.006).abs() < 1e-15);
        let mut last = 0.0;
        for k in 0..10 {
            last = a.naive(k as f64, 0.0, 2.0, 0.0, 0.1);
        }
        assert!((last - 7.5).abs() < 1e-12, "{last}");
        // The other way round: the acceleration is delayed, weighed by the mass.
        let mut b = ChainAlignment::new(-0.002, h);
        for k in 0..10 {
            last = b.naive(0.0, k as f64, 2.0, 0.0, 0.1);
        }
        assert!((last + 2.0 * 8.5).abs() < 1e-12, "{last}");
    }

    #[test]
    fn free_motion_through_mismatched_delays_is_aligned_exactly() {
        // A 16 Hz oscillation read by a force sensor without delay and accelerometers 6 ms late:
        // naive-fused is wrong by 56 % of the inertial force; aligned, by the linear
        // interpolation's error only.
        let (h, delta, m, w) = (0.004, 0.006, 13.0, 2.0 * std::f64::consts::PI * 16.0);
        let mut a = ChainAlignment::new(delta, h);
        let (mut worst_naive, mut worst_aligned) = (0.0_f64, 0.0_f64);
        for k in 0..500 {
            let t = k as f64 * h;
            let (u, acc) = (m * (w * t).sin(), (w * (t - delta)).sin());
            let aligned = a.naive(u, acc, m, 0.0, 0.1);
            if k > 10 {
                worst_naive = worst_naive.max((u - m * acc).abs());
                worst_aligned = worst_aligned.max(aligned.abs());
            }
        }
        assert!(worst_naive > 0.5 * m, "{worst_naive}");
        assert!(worst_aligned < 0.05 * m, "{worst_aligned}");
    }

    #[test]
    fn the_alignment_applies_where_inertia_makes_the_chains_disagree_and_not_in_a_cruise() {
        let (h, delta, m) = (0.004, 0.006, 13.0);
        let alpha = 1.0 - (-h / 0.05f64).exp();
        let (sigma_a, sigma_u) = (0.06, 0.5);
        let mut noise = unit_noise(0x2545_f491);
        let run = |oscillation: f64, contact_ramp: f64, noise: &mut dyn FnMut() -> f64| {
            let mut a = ChainAlignment::new(delta, h);
            let w = 2.0 * std::f64::consts::PI * 16.0;
            for k in 0..250 {
                let t = k as f64 * h;
                let acc = oscillation * (w * (t - delta)).sin() + sigma_a * noise();
                let u = m * oscillation * (w * t).sin() + contact_ramp * t + sigma_u * noise();
                a.naive(u, acc, m, sigma_a * sigma_a, alpha);
                a.observe(alpha);
            }
            a.weight(sigma_a * sigma_a, m, 2.0)
        };
        // A cruise: nothing but noise, nothing to align.
        assert!(run(0.0, 0.0, &mut noise) < 0.05);
        // A structural mode ringing at 2 m/s²: the mismatch is the motion's inertia.
        assert!(run(2.0, 0.0, &mut noise) > 0.9);
        // A contact force ramping at 2 kN/s: the mismatch is the force's change, which the
        // plain difference reads undelayed.
        assert!(run(0.0, 2000.0, &mut noise) < 0.05);
    }

    #[test]
    fn an_impact_read_by_the_earlier_chain_suspends_the_alignment_until_the_later_reads_it() {
        let (h, m, sigma_a) = (0.004, 13.0, 0.06);
        let alpha = 1.0 - (-h / 0.05f64).exp();
        let w = 2.0 * std::f64::consts::PI * 16.0;
        // Force sensor first (accelerometers 6 ms late) or accelerometers first (7.2 ms): a
        // cruise with a 16 Hz mode ringing at 0.3 m/s², then a contact force stepping to
        // 100 N, which the tool's 60 kg of robot decelerates at 1.7 m/s².
        for delta in [0.006, -0.0072] {
            let mut a = ChainAlignment::new(delta, h);
            let (tau_u, tau_a) = (delta.min(0.0).abs(), delta.max(0.0));
            let force = |t: f64| if t >= 1.0 { 100.0 } else { 0.0 };
            let acc = |t: f64| 0.3 * (w * t).sin() - force(t) / 60.0;
            let mut suspended = Vec::new();
            for k in 0..300 {
                let t = k as f64 * h;
                let u = force(t - tau_u) + m * acc(t - tau_u);
                a.naive(u, acc(t - tau_a), m, sigma_a * sigma_a, alpha);
                a.observe(alpha);
                if a.suspended() {
                    suspended.push(k);
                }
            }
            let lasting = (delta.abs() / h).ceil() as usize + 1;
            let first = suspended.first().copied();
            // The ringing never suspends it; the step does, from the sample the earlier chain
            // reads it, for as long as the later one takes (no more than the hold after the
            // last jump it finds).
            assert!(
                first.is_some_and(|k| k as f64 * h >= 1.0),
                "{delta}: {suspended:?}"
            );
            let first = first.unwrap();
            assert!((first as f64 * h) <= 1.0 + h, "{delta}: {suspended:?}");
            assert!(suspended.len() >= lasting, "{delta}: {suspended:?}");
            assert!(suspended.len() <= 3 * lasting, "{delta}: {suspended:?}");
        }
    }

    #[test]
    fn a_force_reading_that_jumps_where_the_force_sensor_reads_first_is_a_contact() {
        let (h, m, sigma_u, sigma_a) = (0.004, 13.0, 0.2, 0.06);
        let alpha = 1.0 - (-h / 0.05f64).exp();
        let w = 2.0 * std::f64::consts::PI * 16.0;
        // Accelerometers 1.7 ms after the force sensor, or 1.7 ms before it: the tool speeds up
        // (a half sine of 2 m/s² over the first second) with a 16 Hz mode ringing at 0.3 m/s²
        // throughout, then a contact force steps to 10 N (a stiff screen's first sample through
        // the sensor's filter).
        for (delta, expected) in [(0.0017, true), (-0.0017, false)] {
            let mut a = ChainAlignment::new(delta, h);
            let mut noise = unit_noise(0x2545_f491);
            let acc = |t: f64| {
                2.0 * (std::f64::consts::PI * t).sin().max(0.0) * (t < 1.0) as u8 as f64
                    + 0.3 * (w * t).sin()
            };
            let mut jumps = Vec::new();
            for k in 0..500 {
                let t = k as f64 * h;
                let contact = if k >= 400 { 10.0 } else { 0.0 };
                let u = contact + m * acc(t) + sigma_u * noise();
                a.naive(
                    u,
                    acc(t - delta) + sigma_a * noise(),
                    m,
                    sigma_a * sigma_a,
                    alpha,
                );
                let learn = k < 400;
                if a.force_jump(5.0, 2.0 * sigma_u * sigma_u, learn, alpha) {
                    jumps.push(k);
                }
            }
            // The motion and the ringing never jump; the contact does at its first sample, and
            // only where the force sensor reads first.
            if expected {
                assert_eq!(jumps.first(), Some(&400), "{delta}: {jumps:?}");
                assert!(jumps.iter().all(|&k| k >= 400), "{delta}: {jumps:?}");
            } else {
                assert!(jumps.is_empty(), "{delta}: {jumps:?}");
            }
        }
    }

    #[test]
    fn the_models_lag_difference_counts_as_far_as_the_accelerometers_confirm_it() {
        let (h, m, sigma_a) = (0.004, 13.0, 0.06);
        let alpha = 1.0 - (-h / 0.2f64).exp();
        let w = 2.0 * std::f64::consts::PI * 5.0;
        let mut noise = unit_noise(0x9e37_79b9);
        // Accelerometers 4 ms late, or the force sensor 7.2 ms late, on a tool swinging at
        // 5 Hz and 3 m/s². The true lag difference the estimate adds to naive-fused is
        // `m (a(t − τ_a) − a(t − τ_u))`.
        for delta in [0.004_f64, -0.0072] {
            let (tau_u, tau_a) = (delta.min(0.0).abs(), delta.max(0.0));
            let acc = |t: f64| 3.0 * (w * t).sin();
            let share = |scale: f64, bias: f64, noise: &mut dyn FnMut() -> f64| {
                let mut a = ChainAlignment::new(delta, h);
                let mut share = 0.0;
                for k in 0..500 {
                    let t = k as f64 * h;
                    let u = m * acc(t - tau_u);
                    a.naive(
                        u,
                        acc(t - tau_a) + sigma_a * noise(),
                        m,
                        sigma_a * sigma_a,
                        alpha,
                    );
                    let truth = m * (acc(t - tau_a) - acc(t - tau_u));
                    share = a.model_lag_share(scale * truth + bias, alpha);
                }
                share
            };
            // A model that reads the lag difference as it is, or twice too large, or as a
            // static 1 N its states carry.
            let right = share(1.0, 0.0, &mut noise);
            let double = share(2.0, 0.0, &mut noise);
            let mut static_part = share(0.0, 1.0, &mut noise);
            assert!(right > 0.9, "{delta}: {right}");
            assert!((double - 0.5).abs() < 0.1, "{delta}: {double}");
            assert!(static_part < 0.2, "{delta}: {static_part}");
            static_part = share(-1.0, 0.0, &mut noise);
            assert!(static_part == 0.0, "{delta}: the wrong sign: {static_part}");
        }
        // No alignment: the model's lag stands.
        assert_eq!(ChainAlignment::new(0.0, h).model_lag_share(5.0, alpha), 1.0);
    }

    #[test]
    fn no_or_impossible_delays_turn_it_off() {
        for d in [0.0, 1e-6, f64::NAN, f64::INFINITY, 1.0] {
            assert!(!ChainAlignment::new(d, 0.004).is_active(), "{d}");
        }
        let mut off = ChainAlignment::new(0.0, 0.004);
        assert_eq!(off.naive(3.0, 1.0, 2.0, 0.0, 0.1), 1.0);
    }
}
