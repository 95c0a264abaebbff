//! Step: tool mount (part of the lags step). Per world axis, whether the tool body sits on a
//! compliant mount behind the measured flange (the paper's Optidrive between the wrist sensor
//! and the tool) rather than rigidly on it, and if so the mount's natural frequency and damping.
//!
//! Both sensor chains see the tool body. On a rigid tool that is the identified model's
//! acceleration `ÿ` through each chain's short lag; on a mount it is `ÿ` through the mount's
//! `(2ζω s + ω²)/(s² + 2ζω s + ω²)`. Per step record (one world axis) both structures are
//! fitted to both chains' measured accelerations in least squares: the rigid one by each chain's
//! best lag on `[0, MAX_LAG_S]`, the mount by `(f, ζ)` over a log-spaced grid refined by golden
//! sections. The mount is kept where it explains the chains far better: its RMS residual below
//! [`MOUNT_RESIDUAL_RATIO_MAX`] of the rigid one, a damping ratio below [`MOUNT_DAMPING_MAX`]
//! (a mode that rings), its frequency inside the search range (not at a bound) and below a
//! quarter of the sampling rate. The fit runs on the axis's robot model refitted with a
//! continuous realisation of relative degree 3 (`robot_models::relative_degree_three`), which
//! then replaces the axis's model. The choice is a model-structure choice
//! on the data the lags are fitted on, and is reported (`[axis.*.tool_mount]`).

use super::CalibrationError;
use super::lags::{LagRecord, cost_at_lag, rigid_cost};
use super::robot_models::{AxisModelFit, smooth_axis_model};
use super::segments::Segmentation;
use crate::frames::Axis;
use crate::log::Log;
use crate::lti::SisoSimulator;
use crate::observer::design::{ToolMount, mounted_acceleration_model};
use crate::stats::{golden_section, variance_of};

/// Largest RMS residual of the mount's fit as a fraction of the rigid tool's at which the mount
/// is kept (a choice: the mount must explain the chains four times better). Measured: 0.07
/// along the paper cell's compliant axis, 0.15 on every axis with a 25 Hz structural mode
/// between motor and flange (the same physics: the tool rings on a spring behind the measured
/// position), 0.48–0.49 along y on the PyBullet arm (an overdamped fit, ζ 1.9, of the arm's
/// coupled dynamics, which made its observer worse: free motion 0.42 → 0.55 of naive-fused),
/// above 1 on rigid axes.
pub const MOUNT_RESIDUAL_RATIO_MAX: f64 = 0.25;

/// Largest damping ratio of a mount that is kept: the tool body rings on it. An overdamped
/// "mount" is a lag, which the sensor lags describe.
pub const MOUNT_DAMPING_MAX: f64 = 1.0;

/// Search range of the mount's natural frequency, Hz: from a mount so soft the tool hangs on it
/// to a quarter of the sampling rate (above, the lags describe it).
const MIN_FREQ_HZ: f64 = 0.5;
/// Search range of the mount's damping ratio.
const DAMPING_RANGE: (f64, f64) = (0.01, 2.0);

/// A mount fitted on one axis's step record.
#[derive(Clone, Debug)]
pub(super) struct MountFit {
    /// The fitted mount.
    pub mount: ToolMount,
    /// Its RMS residual over the rigid tool's (both chains).
    pub residual_ratio: f64,
    /// The axis's robot model refitted with a continuous realisation of relative degree 3
    /// (`robot_models::relative_degree_three`): the flange's velocity, which the mount's damper
    /// follows, free of the reference's steps. It replaces the axis's model.
    pub model: AxisModelFit,
}

/// Per world axis, the compliant tool mount its step record (`records`,
/// [`super::lags::step_records`] of `seg`) shows, if any.
pub(super) fn tool_mounts(
    log: &Log,
    seg: &Segmentation,
    records: &[LagRecord],
    h: f64,
) -> Result<[Option<MountFit>; 3], CalibrationError> {
    let mut mounts = [None, None, None];
    for (record, step) in records.iter().zip(&seg.steps) {
        // No fit explains the chains below their noise: where the rigid tool's residual is
        // within `1 / MOUNT_RESIDUAL_RATIO_MAX²` of the noise floor, no mount can pass, and the
        // lag fits, the refit and the mount's fit are not run. The residual without lag bounds
        // the rigid one from above, so it decides first (the default cell: both within 2 of
        // the floor).
        let rest = step.jumps[0].saturating_sub(step.record.start);
        let floor = noise_floor(record, rest) / MOUNT_RESIDUAL_RATIO_MAX.powi(2);
        if floor.is_finite() && cost_at_lag(record, h, 0.0)? <= floor {
            continue;
        }
        let rigid = rigid_cost(record, h)?;
        if floor.is_finite() && rigid <= floor {
            continue;
        }
        let Some(smooth) = smooth_axis_model(log, step) else {
            continue;
        };
        let mut smooth_record = record.clone();
        smooth_record.model = smooth.whole_record;
        if let Some((mount, residual_ratio)) = fit_mount(&smooth_record, record.axis, h, rigid)? {
            mounts[record.axis.index()] = Some(MountFit {
                mount,
                residual_ratio,
                model: smooth,
            });
        }
    }
    Ok(mounts)
}

/// The mount of the axis of `record` (world axis `axis`), where the record shows one; the rigid
/// structure's residual `rigid_cost` (sum of squares over both chains, at each chain's best
/// lag) is what it is weighed against.
fn fit_mount(
    record: &LagRecord,
    axis: Axis,
    h: f64,
    rigid_cost: f64,
) -> Result<Option<(ToolMount, f64)>, CalibrationError> {
    let max_freq = 0.25 / h;
    let (b, f) = record.model;
    mounted_acceleration_model(
        b,
        f,
        h,
        ToolMount {
            natural_freq_hz: 1.0,
            damping_ratio: 0.5,
        },
    )
    .map_err(|source| CalibrationError::Design { axis, source })?;
    let mut out = vec![0.0; record.reference.len()];
    let mut cost = |freq: f64, zeta: f64| {
        mount_cost(
            record,
            h,
            ToolMount {
                natural_freq_hz: freq,
                damping_ratio: zeta,
            },
            &mut out,
        )
    };
    // Coarse grid in log frequency and log damping.
    const FREQS: usize = 40;
    const DAMPINGS: usize = 16;
    let (lf0, lf1) = (MIN_FREQ_HZ.ln(), max_freq.ln());
    let (lz0, lz1) = (DAMPING_RANGE.0.ln(), DAMPING_RANGE.1.ln());
    let grid = |i: usize, n: usize, lo: f64, hi: f64| lo + (hi - lo) * i as f64 / (n - 1) as f64;
    let mut best = (f64::INFINITY, 0usize, 0usize);
    for i in 0..FREQS {
        for j in 0..DAMPINGS {
            let c = cost(
                grid(i, FREQS, lf0, lf1).exp(),
                grid(j, DAMPINGS, lz0, lz1).exp(),
            );
            if c < best.0 {
                best = (c, i, j);
            }
        }
    }
    if !best.0.is_finite() {
        return Ok(None);
    }
    let (_, bi, bj) = best;
    // A best grid point on the frequency bounds: no mount inside the range.
    if bi == 0 || bi == FREQS - 1 {
        return Ok(None);
    }
    // Refine: alternate golden sections on log f and log ζ within the neighbouring grid cells.
    let step_f = (lf1 - lf0) / (FREQS - 1) as f64;
    let step_z = (lz1 - lz0) / (DAMPINGS - 1) as f64;
    let mut lf = grid(bi, FREQS, lf0, lf1);
    let mut lz = grid(bj, DAMPINGS, lz0, lz1);
    for _ in 0..4 {
        lf = golden_section(lf - step_f, lf + step_f, 1e-5, &mut |x: f64| {
            cost(x.exp(), lz.exp())
        });
        lz = golden_section(
            (lz - step_z).max(lz0),
            (lz + step_z).min(lz1),
            1e-5,
            &mut |x: f64| cost(lf.exp(), x.exp()),
        );
    }
    let mount = ToolMount {
        natural_freq_hz: lf.exp(),
        damping_ratio: lz.exp(),
    };
    let mount_cost = cost(mount.natural_freq_hz, mount.damping_ratio);
    let residual_ratio = (mount_cost / rigid_cost).sqrt();
    let inside = mount.natural_freq_hz > MIN_FREQ_HZ * 1.05 && mount.natural_freq_hz < max_freq;
    let rings = mount.damping_ratio < MOUNT_DAMPING_MAX;
    Ok((inside
        && rings
        && residual_ratio.is_finite()
        && residual_ratio <= MOUNT_RESIDUAL_RATIO_MAX)
        .then_some((mount, residual_ratio)))
}

/// The chains' noise floor over `record`: the record's length times the sum of both chains'
/// variances over its first `rest` rows (at rest before the step); `NaN` with fewer than 10.
fn noise_floor(record: &LagRecord, rest: usize) -> f64 {
    let m = &record.measured;
    if rest < 10 || rest > m.force_sensor.len() {
        return f64::NAN;
    }
    let variance = |x: &[f64]| variance_of(x.iter().copied());
    record.reference.len() as f64
        * (variance(&m.force_sensor[..rest]) + variance(&m.accelerometer[..rest]))
}

/// Sum over both chains of the squared difference between the mount's tool-body acceleration,
/// driven by the record's reference, and the chain's measured acceleration; `+∞` where the
/// model cannot be built or simulated. `out` is scratch of the record's length.
fn mount_cost(record: &LagRecord, h: f64, mount: ToolMount, out: &mut [f64]) -> f64 {
    let (b, f) = record.model;
    let Ok(model) = mounted_acceleration_model(b, f, h, mount) else {
        return f64::INFINITY;
    };
    if SisoSimulator::new(&model)
        .and_then(|mut sim| sim.run(&record.reference, out))
        .is_err()
    {
        return f64::INFINITY;
    }
    let m = &record.measured;
    out.iter()
        .zip(&m.force_sensor)
        .zip(&m.accelerometer)
        .map(|((a, u), f)| (a - u).powi(2) + (a - f).powi(2))
        .sum()
}
