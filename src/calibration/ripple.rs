//! Step: ripple. Per world axis, the ripple gain (1/s) of each sensor chain at constant
//! velocity, from the axis's `sweep` phase: on the sweep's cruise, the least-squares slope of
//! the chain's residual (measured minus the identified model's lagged acceleration) against
//! the model's lagged velocity. Without a sweep the gain is zero and a warning says so.

use std::ops::Range;

use super::CalibrationError;
use super::fusion::Fusion;
use super::lags::{Lags, dynamic_accelerations, position_acceleration};
use super::robot_models::{OePolynomials, RobotModels};
use super::segments::Window;
use crate::frames::Axis;
use crate::log::Log;
use crate::lti::{SisoSimulator, StateSpace};
use crate::observer::design::{lagged_acceleration_model, lagged_velocity_model};
use crate::phase::Phase;
use crate::stats::Estimate;

/// The ripple gains of one world axis, 1/s, with their standard errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisRipple {
    /// The force sensor's chain.
    pub force_sensor: Estimate,
    /// The accelerometers' chain.
    pub accelerometer: Estimate,
}

/// The ripple gains of the three world axes; `None` for an axis without a sweep phase (the
/// observer then uses zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Ripple {
    /// World x, y, z.
    pub axes: [Option<AxisRipple>; 3],
    /// Per world axis, what the fused accelerometers sample beyond the measured position's
    /// acceleration while cruising, per unit of the position's velocity (1/s): the lone-drift
    /// test's kinematic reference takes it out. From the sweep's cruise against the position,
    /// not the model; `None` without a sweep.
    pub against_position: [Option<f64>; 3],
}

impl Ripple {
    /// Gains `(force sensor, accelerometer)` of world axis `i` the observer uses, 1/s.
    pub fn gains(&self, i: usize) -> (f64, f64) {
        self.axes[i].map_or((0.0, 0.0), |r| {
            (r.force_sensor.value, r.accelerometer.value)
        })
    }

    /// One warning per axis without a sweep phase.
    pub fn warnings(&self) -> Vec<String> {
        (0..3)
            .filter(|&i| self.axes[i].is_none())
            .map(|i| {
                format!(
                    "no {} phase: the observer cannot correct the sensors' constant-velocity \
                     ripple on axis {} (expect a small velocity-proportional bias)",
                    sweep_phase(i),
                    Axis::ALL[i]
                )
            })
            .collect()
    }
}

fn sweep_phase(i: usize) -> String {
    Phase::Sweep(Axis::ALL[i]).to_string()
}

/// The ripple gains from the log's sweep phases.
pub(super) fn ripple(
    log: &Log,
    models: &RobotModels,
    fusion: &Fusion,
    lags: &Lags,
    mass: f64,
    h: f64,
) -> Result<Ripple, CalibrationError> {
    let segments = log.segments();
    let mut axes = [None; 3];
    let mut against_position = [None; 3];
    for (i, fit) in models.axes.iter().enumerate() {
        // The axis's own sweep, else the compact program's diagonal one.
        let Some(sweep) = [Phase::Sweep(Axis::ALL[i]), Phase::SweepAll]
            .iter()
            .find_map(|p| segments.iter().find(|s| s.name == p.name()))
        else {
            continue;
        };
        let name = sweep.name.clone();
        let pre = Window {
            phase: name,
            start: sweep.start.saturating_sub((0.3 / h).round() as usize),
            end: sweep.start,
        };
        let rows = sweep.start..sweep.end;
        let measured = dynamic_accelerations(log, &pre, rows.clone(), i, mass, fusion)?;
        let sweep = SweepRecord {
            log,
            rows,
            axis: i,
            model: fit.polynomials(),
            h,
        };
        axes[i] = Some(AxisRipple {
            force_sensor: sweep.ripple(lags.force_sensor_s, &measured.force_sensor)?,
            accelerometer: sweep.ripple(lags.accelerometer_s, &measured.accelerometer)?,
        });
        against_position[i] = sweep.ripple_against_position(&measured.accelerometer);
    }
    Ok(Ripple {
        axes,
        against_position,
    })
}

/// A constant-velocity sweep along one world axis and the axis's identified model.
struct SweepRecord<'a> {
    log: &'a Log,
    rows: Range<usize>,
    axis: usize,
    model: OePolynomials,
    h: f64,
}

impl SweepRecord<'_> {
    fn design_err(&self, source: crate::observer::DesignError) -> CalibrationError {
        CalibrationError::Design {
            axis: Axis::ALL[self.axis],
            source,
        }
    }

    /// `model` driven by the sweep's reference (relative to its start).
    fn simulate(&self, model: StateSpace, reference: &[f64]) -> Result<Vec<f64>, CalibrationError> {
        let mut out = vec![0.0; reference.len()];
        SisoSimulator::new(&model)
            .and_then(|mut sim| sim.run(reference, &mut out))
            .map_err(|e| self.design_err(e.into()))?;
        Ok(out)
    }

    /// The sweep's position reference along its axis relative to its first row, m.
    fn reference(&self) -> Vec<f64> {
        let (log, axis) = (self.log, self.axis);
        let r0 = log.position_ref[self.rows.start][axis];
        self.rows
            .clone()
            .map(|k| log.position_ref[k][axis] - r0)
            .collect()
    }

    /// What a chain samples beyond the measured position's acceleration on the sweep's cruise,
    /// per unit of the position's velocity (1/s): the least-squares slope of `measured` minus
    /// the position's second difference against its central-difference velocity (with an
    /// intercept where the cruises go both ways, as [`Self::ripple`]). `None` where the cruise
    /// is too short or shows no velocity.
    fn ripple_against_position(&self, measured: &[f64]) -> Option<f64> {
        let (log, axis, h) = (self.log, self.axis, self.h);
        let reference = self.reference();
        let acc = position_acceleration(log, self.rows.clone(), axis, h);
        let cruises = cruise_rows(&reference, h);
        let (mut n, mut sv, mut svv, mut sr, mut srv) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &i in cruises
            .rows
            .iter()
            .filter(|&&i| i > 0 && i + 1 < reference.len())
        {
            let k = self.rows.start + i;
            let v = (log.position[k + 1][axis] - log.position[k - 1][axis]) / (2.0 * h);
            let r = measured[i] - acc[i];
            n += 1.0;
            sv += v;
            svv += v * v;
            sr += r;
            srv += r * v;
        }
        if n < 10.0 {
            return None;
        }
        let gamma = if cruises.both_ways {
            let det = n * svv - sv * sv;
            (det > 0.0).then(|| (n * srv - sv * sr) / det)?
        } else {
            (svv > 0.0).then(|| srv / svv)?
        };
        gamma.is_finite().then_some(gamma)
    }

    /// Ripple gain of a chain with lag `lag` (s) whose measured acceleration over the sweep's
    /// rows is `measured` (m/s², dynamic part).
    fn ripple(&self, lag: f64, measured: &[f64]) -> Result<Estimate, CalibrationError> {
        let (b, f) = self.model;
        let (axis, h) = (self.axis, self.h);
        let reference = self.reference();
        let model = lagged_acceleration_model(b, f, h, lag).map_err(|e| self.design_err(e))?;
        let acc = self.simulate(model, &reference)?;
        let model = lagged_velocity_model(b, f, h, lag).map_err(|e| self.design_err(e))?;
        let vel = self.simulate(model, &reference)?;
        let cruises = cruise_rows(&reference, h);
        let rows_used = &cruises.rows;
        let degenerate = |reason: &str| CalibrationError::Degenerate {
            phase: sweep_phase(axis),
            reason: reason.into(),
        };
        if rows_used.len() < 10 {
            return Err(degenerate(
                "the sweep has no constant-velocity cruise to measure the ripple on",
            ));
        }
        // Residual `r = measured − model acceleration` against the model's velocity `v`. With
        // cruises both ways (the compact program's out-and-back sweep) `r = c + γ·v`: the
        // intercept `c` takes up an error of the static baseline (the hold before the sweep,
        // still settling after a short step), which a one-way cruise, at one velocity, cannot
        // tell from the ripple. One way only: `r = γ·v`.
        let with_intercept = cruises.both_ways;
        let (mut n, mut sv, mut svv, mut sr, mut srv) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &i in rows_used {
            let r = measured[i] - acc[i];
            n += 1.0;
            sv += vel[i];
            svv += vel[i] * vel[i];
            sr += r;
            srv += r * vel[i];
        }
        let (c, gamma, sxx) = if with_intercept {
            let det = n * svv - sv * sv;
            if det.is_nan() || det <= 0.0 {
                return Err(degenerate(
                    "the model predicts no velocity change on the sweep",
                ));
            }
            let gamma = (n * srv - sv * sr) / det;
            ((sr - gamma * sv) / n, gamma, det / n)
        } else {
            if svv <= 0.0 {
                return Err(degenerate("the model predicts no velocity on the sweep"));
            }
            (0.0, srv / svv, svv)
        };
        let dof = n - if with_intercept { 2.0 } else { 1.0 };
        let sse: f64 = rows_used
            .iter()
            .map(|&i| (measured[i] - acc[i] - c - gamma * vel[i]).powi(2))
            .sum();
        let se = (sse / dof.max(1.0) / sxx).sqrt();
        Ok(Estimate::new(gamma, se))
    }
}

/// The cruises of a sweep's reference.
struct Cruises {
    /// Rows used, from 0.1 s after each cruise starts.
    rows: Vec<usize>,
    /// Whether the cruises go both ways (an out-and-back sweep).
    both_ways: bool,
}

/// The cruises of a sweep's reference (m, sample period `h` s): the longest run of rows over
/// which the reference advances by the same non-zero step and, if the sweep comes back at
/// constant speed too, the longest run the other way when it is at least half as long; each
/// from 0.1 s after it starts.
fn cruise_rows(reference: &[f64], h: f64) -> Cruises {
    let incr: Vec<f64> = reference.windows(2).map(|w| w[1] - w[0]).collect();
    let same = |a: f64, b: f64| a != 0.0 && (a - b).abs() <= 1e-9 * a.abs();
    // Longest run per direction: (start, end) of increments.
    let mut best = [(0usize, 0usize); 2];
    let mut run_start = 0;
    for i in 1..=incr.len() {
        if i == incr.len() || !same(incr[i], incr[i - 1]) {
            if incr[run_start] != 0.0 {
                let d = usize::from(incr[run_start] < 0.0);
                if i - run_start > best[d].1 - best[d].0 {
                    best[d] = (run_start, i);
                }
            }
            run_start = i;
        }
    }
    let len = |r: (usize, usize)| r.1 - r.0;
    let (long, short) = if len(best[0]) >= len(best[1]) {
        (best[0], best[1])
    } else {
        (best[1], best[0])
    };
    let settle = (0.1 / h).round() as usize;
    let usable = |r: (usize, usize)| r.0 + 1 + settle..r.1;
    let both_ways = 2 * len(short) >= len(long) && usable(short).len() >= 10;
    let mut rows: Vec<usize> = usable(long).collect();
    if both_ways {
        rows.extend(usable(short));
    }
    Cruises { rows, both_ways }
}
