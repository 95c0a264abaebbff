//! The paper's figures, rebuilt from our logs: Fig. 3 (x), Fig. 4 (y), Fig. 5 (z), plus the
//! calibration program and the oblique impact.
//!
//! Every function takes what a log holds (measured signals, the `*_hat` online estimate and the
//! desired position, the ground truth of a simulated run) and returns a [`Figure`] ready for
//! [`Figure::save_png`]. Forces are tool frame (N), positions world frame (shown in mm), time in s.

use nalgebra::Vector3;

use super::{Colour, Figure, LegendPosition, Panel, ReportError, Series};
use crate::calibration::Calibration;
use crate::experiment::{DESIRED_COLUMNS, axis_of_interest};
use crate::frames::Axis;
use crate::log::{Log, Truth};
use crate::metrics::psd_welch;
use crate::observer::NamedEstimates;
use crate::program::Approach;

/// Half-width of the SPEC §9 transition window, s (shaded in the experiment figures).
const TRANSITION_HALF_WIDTH_S: f64 = 0.25;
/// Welch segment length for the PSD panels (≈ 1 s at 250 Hz).
const PSD_SEGMENT: usize = 256;

/// Why a paper figure cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum PaperFigureError {
    /// A column the figure needs is absent from the log.
    #[error("the log has no `{0}` column")]
    MissingColumn(String),
    /// An estimator the figure needs is absent from the offline estimates.
    #[error("no `{0}` estimate was computed")]
    MissingEstimate(&'static str),
    /// The log's and the truth's (or the estimates') lengths differ.
    #[error("{what} has {got} rows, the log {expected}")]
    Length {
        /// Which series.
        what: &'static str,
        /// Rows of the log.
        expected: usize,
        /// Rows of the series.
        got: usize,
    },
    /// The calibration's sensor model is unusable.
    #[error(transparent)]
    Calibration(#[from] crate::calibration::CalibrationFileError),
    /// The accelerometers cannot be fused on a row.
    #[error("row {row}: {source}")]
    Fusion {
        /// Row index.
        row: usize,
        /// Cause.
        source: crate::accel::AccelError,
    },
    /// A PSD cannot be computed.
    #[error(transparent)]
    Metrics(#[from] crate::metrics::MetricsError),
    /// The figure toolkit refused the data.
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// One experiment as the figures see it.
#[derive(Clone, Copy, Debug)]
pub struct ExperimentView<'a> {
    /// Direction of the approach.
    pub approach: Approach,
    /// The experiment log (with `*_hat` and `pdes_*` columns).
    pub log: &'a Log,
    /// Its ground truth.
    pub truth: &'a Truth,
    /// Offline estimates of every estimator on this log (observer first).
    pub estimates: &'a NamedEstimates,
    /// The calibration the experiment ran with.
    pub calibration: &'a Calibration,
    /// Contact onset of the true force (SPEC §9), s.
    pub t_on_s: f64,
}

/// Derived per-row signals of an experiment, tool frame.
struct Signals {
    /// `u − b`, N.
    sensor: Vec<Vector3<f64>>,
    /// Fused calibrated specific force `f_acc`, m/s².
    specific_force: Vec<Vector3<f64>>,
}

impl<'a> ExperimentView<'a> {
    fn check(&self) -> Result<(), PaperFigureError> {
        let n = self.log.len();
        if self.truth.contact_force.len() != n {
            return Err(PaperFigureError::Length {
                what: "the ground truth",
                expected: n,
                got: self.truth.contact_force.len(),
            });
        }
        for (_, series) in self.estimates {
            if series.len() != n {
                return Err(PaperFigureError::Length {
                    what: "an estimate",
                    expected: n,
                    got: series.len(),
                });
            }
        }
        Ok(())
    }

    fn estimate(&self, name: &'static str) -> Result<&'a [Vector3<f64>], PaperFigureError> {
        self.estimates
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, s)| s.as_slice())
            .ok_or(PaperFigureError::MissingEstimate(name))
    }

    fn signals(&self) -> Result<Signals, PaperFigureError> {
        let sensors = self.calibration.sensor_model()?;
        let mut volts = vec![Vector3::zeros(); self.log.accelerometer_count()];
        let mut specific_force = Vec::with_capacity(self.log.len());
        for k in 0..self.log.len() {
            for (v, acc) in volts.iter_mut().zip(&self.log.accelerometers) {
                *v = acc[k];
            }
            let f = sensors
                .fusion
                .fuse(&volts)
                .map_err(|source| PaperFigureError::Fusion { row: k, source })?;
            specific_force.push(f);
        }
        let sensor = self
            .log
            .force
            .iter()
            .map(|u| u - sensors.force_bias)
            .collect();
        Ok(Signals {
            sensor,
            specific_force,
        })
    }

    /// Tool-axis index and name of the axis of interest.
    fn axis(&self) -> (usize, &'static str) {
        let a = axis_of_interest(self.approach);
        (a.index(), a.name())
    }

    /// Shades the SPEC §9 phases (free, transition, contact) on `panel`.
    fn phases(&self, panel: Panel, labelled: bool) -> Panel {
        let t0 = self.log.t.first().copied().unwrap_or(0.0);
        let t1 = self.log.t.last().copied().unwrap_or(t0);
        let (a, b) = (
            self.t_on_s - TRANSITION_HALF_WIDTH_S,
            self.t_on_s + TRANSITION_HALF_WIDTH_S,
        );
        let label = |s: &'static str| if labelled { s } else { "" };
        let mut panel = panel;
        if a > t0 {
            panel = panel.span(t0, a, label("free"), Colour::SKY);
        }
        panel = panel.span(a.max(t0), b.min(t1), label("transition"), Colour::ORANGE);
        if b < t1 {
            panel = panel.span(b, t1, label("contact"), Colour::GREEN);
        }
        panel
    }
}

fn component(v: &[Vector3<f64>], i: usize) -> Vec<f64> {
    v.iter().map(|x| x[i]).collect()
}

fn scaled(v: &[f64], s: f64) -> Vec<f64> {
    v.iter().map(|x| x * s).collect()
}

fn column<'a>(log: &'a Log, name: &str) -> Result<&'a [f64], PaperFigureError> {
    log.extra(name)
        .ok_or_else(|| PaperFigureError::MissingColumn(name.to_string()))
}

fn truth_series(view: &ExperimentView<'_>, i: usize) -> Series {
    Series::new(
        "true contact force (simulator)",
        &view.log.t,
        &component(&view.truth.contact_force, i),
    )
    .colour(Colour::BLACK)
    .dashed()
    .width(1)
}

/// The top row of Fig. 3 and Fig. 5: one panel of the sensor force `u − b` and one of the
/// observer output, on the experiment's axis, each over the true contact force.
fn force_panels(view: &ExperimentView<'_>, sensor: &[f64], observer: &[f64]) -> (Panel, Panel) {
    let (i, name) = view.axis();
    let t = &view.log.t;
    let label = format!("force, tool {name} (N)");
    let panel = |title: String, series: Series| {
        view.phases(Panel::new(title, "t (s)", &label), true)
            .line(series)
            .line(truth_series(view, i))
    };
    (
        panel(
            format!("Sensor force u − b (tool {name})"),
            Series::new("force sensor u − b", t, sensor).colour(Colour::VERMILION),
        ),
        panel(
            format!("Observer output F_obs (tool {name})"),
            Series::new("observer F_obs", t, observer).colour(Colour::BLUE),
        ),
    )
}

/// Fig. 3 (experiment along x): sensor force, observer output, tool acceleration and the
/// observer's compensation `u − b − F_obs` next to the accelerometers' inertial force `m·f_acc`.
pub fn fig3(view: &ExperimentView<'_>) -> Result<Figure, PaperFigureError> {
    view.check()?;
    let (i, name) = view.axis();
    let s = view.signals()?;
    let observer = view.estimate("observer")?;
    let t = &view.log.t;
    let m = view.calibration.mass_kg;
    let sensor = component(&s.sensor, i);
    let hat = component(observer, i);
    let compensation: Vec<f64> = sensor.iter().zip(&hat).map(|(u, f)| u - f).collect();
    let inertial = scaled(&component(&s.specific_force, i), m);
    let (sensor_panel, observer_panel) = force_panels(view, &sensor, &hat);
    let accel_panel = view
        .phases(
            Panel::new(
                format!("Tool acceleration (fused accelerometers, tool {name})"),
                "t (s)",
                format!("specific force f_acc, tool {name} (m/s²)"),
            ),
            false,
        )
        .line(
            Series::new(
                "fused accelerometers f_acc",
                t,
                &component(&s.specific_force, i),
            )
            .colour(Colour::GREEN),
        );
    let comp_panel = view
        .phases(
            Panel::new(
                format!("Observer compensation u − b − F_obs (tool {name})"),
                "t (s)",
                format!("force, tool {name} (N)"),
            ),
            false,
        )
        .line(
            Series::new("observer compensation u − b − F_obs", t, &compensation)
                .colour(Colour::PURPLE),
        )
        .line(
            Series::new("inertial force m·f_acc (accelerometers)", t, &inertial)
                .colour(Colour::BLACK)
                .dashed()
                .width(1),
        );
    Ok(Figure::new(
        format!(
            "Fig. 3 — impedance-controlled impact along x ({} kg tool, 300 mm/s)",
            fmt_mass(m)
        ),
        2,
        2,
    )
    .panel(0, 0, sensor_panel)
    .panel(0, 1, observer_panel)
    .panel(1, 0, accel_panel)
    .panel(1, 1, comp_panel))
}

/// Fig. 4 (experiment along y): observer vs sensor, and the desired position, the commanded
/// reference and the measured position (world y, mm).
pub fn fig4(view: &ExperimentView<'_>) -> Result<Figure, PaperFigureError> {
    view.check()?;
    let (i, name) = view.axis();
    let w = match view.approach {
        Approach::Axis(a) => a.index(),
        Approach::Oblique { .. } => 0,
    };
    let world = Axis::ALL[w];
    let s = view.signals()?;
    let observer = view.estimate("observer")?;
    let t = &view.log.t;
    let desired = column(view.log, DESIRED_COLUMNS[w])?;
    let mm = |v: &[f64]| scaled(v, 1e3);
    let force = view
        .phases(
            Panel::new(
                format!("Observer vs force sensor (tool {name})"),
                "t (s)",
                format!("force, tool {name} (N)"),
            ),
            true,
        )
        .line(
            Series::new("force sensor u − b", t, &component(&s.sensor, i))
                .colour(Colour::VERMILION),
        )
        .line(Series::new("observer F_obs", t, &component(observer, i)).colour(Colour::BLUE))
        .line(truth_series(view, i));
    let position = view
        .phases(
            Panel::new(
                format!("Reference vs real position (world {world})"),
                "t (s)",
                format!("position, world {world} (mm)"),
            ),
            false,
        )
        .line(
            Series::new("desired position", t, &mm(desired))
                .colour(Colour::BLACK)
                .dashed(),
        )
        .line(
            Series::new(
                "commanded reference (impedance control)",
                t,
                &mm(&component(&view.log.position_ref, w)),
            )
            .colour(Colour::ORANGE),
        )
        .line(
            Series::new(
                "measured position",
                t,
                &mm(&component(&view.log.position, w)),
            )
            .colour(Colour::BLUE),
        );
    Ok(
        Figure::new("Fig. 4 — impedance-controlled impact along y", 2, 1)
            .panel(0, 0, force)
            .panel(1, 0, position),
    )
}

/// Fig. 5 (experiment along z): sensor, observer, and the power spectral densities (Welch) of
/// the naive compensation `u − b − m·f_acc1` and of the observer output, and of their errors.
pub fn fig5(view: &ExperimentView<'_>) -> Result<Figure, PaperFigureError> {
    view.check()?;
    let (i, name) = view.axis();
    let s = view.signals()?;
    let observer = component(view.estimate("observer")?, i);
    let naive = component(view.estimate("naive")?, i);
    let truth = component(&view.truth.contact_force, i);
    let h = view.calibration.sample_period_s;
    let (sensor_panel, observer_panel) = force_panels(view, &component(&s.sensor, i), &observer);
    let (freq, psd_naive) = psd_welch(&naive, h, PSD_SEGMENT)?;
    let (_, psd_observer) = psd_welch(&observer, h, PSD_SEGMENT)?;
    let err = |e: &[f64]| -> Vec<f64> { e.iter().zip(&truth).map(|(a, b)| a - b).collect() };
    let (_, psd_naive_err) = psd_welch(&err(&naive), h, PSD_SEGMENT)?;
    let (_, psd_observer_err) = psd_welch(&err(&observer), h, PSD_SEGMENT)?;
    let psd_unit = "PSD (N²/Hz)";
    let psd = Panel::new(
        format!("Power spectral density of the estimates (tool {name})"),
        "frequency (Hz)",
        psd_unit,
    )
    .log_y()
    .line(Series::new("naive u − b − m·f_acc1", &freq, &psd_naive).colour(Colour::VERMILION))
    .line(Series::new("observer F_obs", &freq, &psd_observer).colour(Colour::BLUE));
    let psd_err = Panel::new(
        format!("PSD of the estimation error (tool {name})"),
        "frequency (Hz)",
        psd_unit,
    )
    .log_y()
    .line(Series::new("naive − true force", &freq, &psd_naive_err).colour(Colour::VERMILION))
    .line(Series::new("observer − true force", &freq, &psd_observer_err).colour(Colour::BLUE));
    Ok(Figure::new(
        "Fig. 5 — impedance-controlled impact along z: time signals and spectra",
        2,
        2,
    )
    .panel(0, 0, sensor_panel)
    .panel(0, 1, observer_panel)
    .panel(1, 0, psd)
    .panel(1, 1, psd_err))
}

/// The oblique impact (30° from tool z): force magnitude, components, the path and a zoom on
/// the impact comparing the observer with the baselines.
pub fn oblique(view: &ExperimentView<'_>) -> Result<Figure, PaperFigureError> {
    view.check()?;
    let s = view.signals()?;
    let observer = view.estimate("observer")?;
    let lowpass = view.estimate("lowpass")?;
    let naive = view.estimate("naive_fused")?;
    let t = &view.log.t;
    let norm = |v: &[Vector3<f64>]| -> Vec<f64> { v.iter().map(|x| x.norm()).collect() };
    let magnitude = view
        .phases(
            Panel::new("Contact force magnitude |F|", "t (s)", "|force| (N)"),
            true,
        )
        .line(Series::new("force sensor |u − b|", t, &norm(&s.sensor)).colour(Colour::VERMILION))
        .line(Series::new("observer |F_obs|", t, &norm(observer)).colour(Colour::BLUE))
        .line(
            Series::new("true |F| (simulator)", t, &norm(&view.truth.contact_force))
                .colour(Colour::BLACK)
                .dashed()
                .width(1),
        );
    let mut components = view.phases(
        Panel::new("Observer components (tool frame)", "t (s)", "force (N)"),
        false,
    );
    for (i, (c, name)) in [
        (Colour::BLUE, Axis::X),
        (Colour::GREEN, Axis::Y),
        (Colour::PURPLE, Axis::Z),
    ]
    .into_iter()
    .enumerate()
    {
        components = components
            .line(Series::new(format!("F_obs tool {name}"), t, &component(observer, i)).colour(c))
            .line(
                Series::new(
                    if i == 0 { "true force (simulator)" } else { "" },
                    t,
                    &component(&view.truth.contact_force, i),
                )
                .colour(Colour::BLACK)
                .dashed()
                .width(1),
            );
    }
    let p0 = view.log.position.first().copied().unwrap_or_default();
    let rel = |w: usize, v: &[f64]| -> Vec<f64> { v.iter().map(|p| (p - p0[w]) * 1e3).collect() };
    let measured = |w: usize| rel(w, &component(&view.log.position, w));
    let desired = |w: usize| -> Result<Vec<f64>, PaperFigureError> {
        Ok(rel(w, column(view.log, DESIRED_COLUMNS[w])?))
    };
    let path = view
        .phases(
            Panel::new(
                "Desired vs real position (world frame)",
                "t (s)",
                "position − start (mm)",
            ),
            false,
        )
        .line(
            Series::new("desired x", t, &desired(0)?)
                .colour(Colour::BLACK)
                .dashed(),
        )
        .line(Series::new("measured x", t, &measured(0)).colour(Colour::BLUE))
        .line(
            Series::new("desired z", t, &desired(2)?)
                .colour(Colour::GREY)
                .dashed(),
        )
        .line(Series::new("measured z", t, &measured(2)).colour(Colour::VERMILION));
    let (a, b) = (view.t_on_s - 0.3, view.t_on_s + 0.5);
    let window = t.partition_point(|&x| x < a)..t.partition_point(|&x| x <= b);
    let tw = &t[window.clone()];
    let zoomed = |v: &[Vector3<f64>]| norm(&v[window.clone()]);
    let zoom = Panel::new(
        "The impact, magnified: observer vs baselines",
        "t (s)",
        "|force| (N)",
    )
    .line(Series::new("observer |F_obs|", tw, &zoomed(observer)).colour(Colour::BLUE))
    .line(
        Series::new("naive-fused |u − b − m·f_acc|", tw, &zoomed(naive)).colour(Colour::VERMILION),
    )
    .line(Series::new("low-pass 20 Hz", tw, &zoomed(lowpass)).colour(Colour::ORANGE))
    .line(
        Series::new(
            "true |F| (simulator)",
            tw,
            &zoomed(&view.truth.contact_force),
        )
        .colour(Colour::BLACK)
        .dashed()
        .width(1),
    );
    Ok(
        Figure::new("Oblique impact, 30° from the tool z axis", 2, 2)
            .panel(0, 0, magnitude)
            .panel(0, 1, components)
            .panel(1, 0, path)
            .panel(1, 1, zoom),
    )
}

/// The calibration program: force, accelerometer and position signals, phases as labelled spans.
pub fn calibration_program(log: &Log) -> Result<Figure, PaperFigureError> {
    if log.is_empty() {
        return Err(PaperFigureError::MissingColumn("t".into()));
    }
    let t = &log.t;
    let segments = log.segments();
    let shade = |panel: Panel, labelled: bool| {
        let mut panel = panel;
        for (k, seg) in segments.iter().enumerate() {
            let start = t[seg.start];
            let end = t[(seg.end).min(t.len() - 1)];
            if end > start {
                let colour = if k % 2 == 0 {
                    Colour::SKY
                } else {
                    Colour::YELLOW
                };
                let label = if labelled { seg.name.as_str() } else { "" };
                panel = panel.span(start, end, label, colour);
            }
        }
        panel
    };
    let axes = [
        (Colour::BLUE, "x"),
        (Colour::VERMILION, "y"),
        (Colour::GREEN, "z"),
    ];
    let mut force = shade(
        Panel::new(
            "Force sensor (raw, bias included)",
            "t (s)",
            "force, tool frame (N)",
        ),
        true,
    );
    for (i, (c, n)) in axes.iter().enumerate() {
        force = force.line(Series::new(format!("u {n}"), t, &component(&log.force, i)).colour(*c));
    }
    let mut accel = shade(
        Panel::new("Accelerometer 1 (raw output)", "t (s)", "output (V)"),
        false,
    );
    if let Some(acc) = log.accelerometers.first() {
        for (i, (c, n)) in axes.iter().enumerate() {
            accel = accel.line(Series::new(format!("V {n}"), t, &component(acc, i)).colour(*c));
        }
    } else {
        return Err(PaperFigureError::MissingColumn("acc1_x".into()));
    }
    let p0 = log.position[0];
    let mut position = shade(
        Panel::new(
            "Position relative to the start (world frame)",
            "t (s)",
            "position − start (mm)",
        ),
        false,
    );
    for (i, (c, n)) in axes.iter().enumerate() {
        let rel: Vec<f64> = log.position.iter().map(|p| (p[i] - p0[i]) * 1e3).collect();
        position = position.line(Series::new(format!("p {n}"), t, &rel).colour(*c));
    }
    Ok(Figure::new(
        "The self-calibration program (poses A, C, B; identification steps; sweeps; contact phases)",
        3,
        1,
    )
    .panel(0, 0, force.legend(LegendPosition::UpperRight))
    .panel(1, 0, accel.legend(LegendPosition::UpperRight))
    .panel(2, 0, position.legend(LegendPosition::UpperRight)))
}

fn fmt_mass(m: f64) -> String {
    format!("{m:.1}")
}
