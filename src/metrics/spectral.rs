//! Spectral tools: Welch power spectral density and the RMS of a signal above a frequency.

use realfft::RealFftPlanner;
use realfft::num_complex::Complex;
use serde::{Deserialize, Serialize};

use super::MetricsError;

/// How a record is detrended before its spectrum is taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Detrend {
    /// Subtract the record's mean (SPEC §9).
    #[default]
    Mean,
    /// Subtract the least-squares straight line: a slow drift then does not leak into the high
    /// bins through the record's ends (a rectangular window's periodic extension of a ramp is a
    /// saw-tooth, whose harmonics decay only as 1/f).
    Linear,
}

/// Checks that `x` is non-empty and finite, and that `h` is a valid sample period.
fn check_record(what: &'static str, x: &[f64], h: f64) -> Result<(), MetricsError> {
    if !(h.is_finite() && h > 0.0) {
        return Err(MetricsError::InvalidParameter {
            name: "sample period h",
            value: h,
            reason: "must be finite and > 0 s",
        });
    }
    if x.is_empty() {
        return Err(MetricsError::Empty { what });
    }
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(MetricsError::NonFinite { what, index });
    }
    Ok(())
}

/// Removes the trend `detrend` from `x` in place.
pub(crate) fn detrend_in_place(x: &mut [f64], detrend: Detrend) {
    let n = x.len() as f64;
    if x.is_empty() {
        return;
    }
    let mean = x.iter().sum::<f64>() / n;
    match detrend {
        Detrend::Mean => x.iter_mut().for_each(|v| *v -= mean),
        Detrend::Linear => {
            // Regress on the centred index k − (n−1)/2, so slope and intercept decouple.
            let centre = (n - 1.0) / 2.0;
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for (k, v) in x.iter().enumerate() {
                let d = k as f64 - centre;
                sxy += d * (v - mean);
                sxx += d * d;
            }
            let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
            for (k, v) in x.iter_mut().enumerate() {
                *v -= mean + slope * (k as f64 - centre);
            }
        }
    }
}

/// RMS of the part of `x` above `cutoff_hz` (same unit as `x`).
///
/// `x` is sampled every `h` seconds. After detrending, the record is transformed with a real FFT
/// (rectangular window) and Parseval's relation is summed over the bins with frequency strictly
/// above `cutoff_hz`: `rms² = (1/N²) Σ w_k |X_k|²`, with `w_k = 2` for the bins that stand for a
/// ± pair and `w_k = 1` for DC and, when `N` is even, the Nyquist bin. White noise of standard
/// deviation σ thus gives ≈ `σ·sqrt((f_N − cutoff)/f_N)`, `f_N = 1/(2h)`.
///
/// Returns 0 when `cutoff_hz` is at or above the Nyquist frequency (no bin lies above it).
pub fn band_rms_above(
    x: &[f64],
    h: f64,
    cutoff_hz: f64,
    detrend: Detrend,
) -> Result<f64, MetricsError> {
    check_record("band-RMS record", x, h)?;
    if !(cutoff_hz.is_finite() && cutoff_hz >= 0.0) {
        return Err(MetricsError::InvalidParameter {
            name: "cutoff_hz",
            value: cutoff_hz,
            reason: "must be finite and ≥ 0 Hz",
        });
    }
    let n = x.len();
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n);
    let mut input = x.to_vec();
    detrend_in_place(&mut input, detrend);
    let mut spectrum = fft.make_output_vec();
    fft.process(&mut input, &mut spectrum)
        .map_err(|e| MetricsError::Fft(e.to_string()))?;
    let df = 1.0 / (n as f64 * h);
    let power: f64 = spectrum
        .iter()
        .enumerate()
        .filter(|(k, _)| *k as f64 * df > cutoff_hz)
        .map(|(k, c)| one_sided_weight(k, n) * c.norm_sqr())
        .sum();
    Ok(power.sqrt() / n as f64)
}

/// Weight of real-FFT bin `k` of an `n`-point transform in a one-sided sum: 1 for DC and (n even)
/// Nyquist, 2 for every other bin, which stands for itself and its negative-frequency mirror.
fn one_sided_weight(k: usize, n: usize) -> f64 {
    if k == 0 || (n.is_multiple_of(2) && k == n / 2) {
        1.0
    } else {
        2.0
    }
}

/// Welch estimate of the one-sided power spectral density of `x` sampled every `h` seconds.
///
/// Segments of `segment_len` samples with 50 % overlap (hop `segment_len − segment_len/2`),
/// each detrended by its mean and weighted by a periodic Hann window; the periodograms are
/// averaged. Density units: `unit²/Hz`, scaled so that `Σ psd·df` is the signal's variance
/// (white noise of standard deviation σ gives a flat `2σ²h`). Samples after the last full
/// segment are not used. Returns `(freqs_hz, psd)`, frequencies `k/(segment_len·h)` for
/// `k = 0..=segment_len/2`.
pub fn psd_welch(
    x: &[f64],
    h: f64,
    segment_len: usize,
) -> Result<(Vec<f64>, Vec<f64>), MetricsError> {
    check_record("PSD record", x, h)?;
    if segment_len < 4 {
        return Err(MetricsError::InvalidParameter {
            name: "segment_len",
            value: segment_len as f64,
            reason: "must be at least 4 samples",
        });
    }
    if x.len() < segment_len {
        return Err(MetricsError::TooShort {
            what: "PSD record",
            got: x.len(),
            need: segment_len,
        });
    }
    let l = segment_len;
    let hop = l - l / 2;
    let window: Vec<f64> = (0..l)
        .map(|k| {
            let s = (std::f64::consts::PI * k as f64 / l as f64).sin();
            s * s
        })
        .collect();
    let window_energy: f64 = window.iter().map(|w| w * w).sum();

    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(l);
    let mut input = fft.make_input_vec();
    let mut spectrum: Vec<Complex<f64>> = fft.make_output_vec();
    let mut scratch = fft.make_scratch_vec();
    let mut acc = vec![0.0; spectrum.len()];
    let segments = (x.len() - l) / hop + 1;
    for s in 0..segments {
        let seg = &x[s * hop..s * hop + l];
        input.copy_from_slice(seg);
        detrend_in_place(&mut input, Detrend::Mean);
        input.iter_mut().zip(&window).for_each(|(v, w)| *v *= w);
        fft.process_with_scratch(&mut input, &mut spectrum, &mut scratch)
            .map_err(|e| MetricsError::Fft(e.to_string()))?;
        acc.iter_mut()
            .zip(&spectrum)
            .for_each(|(a, c)| *a += c.norm_sqr());
    }
    let scale = h / (window_energy * segments as f64);
    let psd = acc
        .iter()
        .enumerate()
        .map(|(k, a)| a * scale * one_sided_weight(k, l))
        .collect();
    let freqs = (0..acc.len()).map(|k| k as f64 / (l as f64 * h)).collect();
    Ok((freqs, psd))
}
