//! Figure, panel and series: a thin, validated layer over `plotters`' bitmap backend.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::ticks::{
    linear_label, linear_ticks, log_label, log_labels_plain, log_ticks, needs_scientific, padded,
    snap_to_ticks,
};
use super::{FONT_FAMILY, ReportError, ensure_fonts};

/// Smallest panel the layout stays readable in (px).
const MIN_PANEL_WIDTH: u32 = 200;
/// Smallest panel height (px).
const MIN_PANEL_HEIGHT: u32 = 150;

/// An sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Colour(pub u8, pub u8, pub u8);

impl Colour {
    /// Blue (Okabe–Ito).
    pub const BLUE: Colour = Colour(0, 114, 178);
    /// Vermilion.
    pub const VERMILION: Colour = Colour(213, 94, 0);
    /// Bluish green.
    pub const GREEN: Colour = Colour(0, 158, 115);
    /// Reddish purple.
    pub const PURPLE: Colour = Colour(204, 121, 167);
    /// Orange.
    pub const ORANGE: Colour = Colour(230, 159, 0);
    /// Sky blue.
    pub const SKY: Colour = Colour(86, 180, 233);
    /// Yellow.
    pub const YELLOW: Colour = Colour(240, 228, 66);
    /// Black.
    pub const BLACK: Colour = Colour(0, 0, 0);
    /// Mid grey.
    pub const GREY: Colour = Colour(128, 128, 128);

    fn rgb(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// Colours given to series without an explicit one, in order (colour-blind safe, Okabe–Ito).
pub const PALETTE: [Colour; 7] = [
    Colour::BLUE,
    Colour::VERMILION,
    Colour::GREEN,
    Colour::PURPLE,
    Colour::ORANGE,
    Colour::SKY,
    Colour::BLACK,
];

/// One line: `y` against `x`, sample-aligned. Points where either is non-finite (or, on a log
/// axis, `y ≤ 0`) are skipped and break the line.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    label: String,
    x: Vec<f64>,
    y: Vec<f64>,
    colour: Option<Colour>,
    dashed: bool,
    width: u32,
}

impl Series {
    /// A solid line labelled `label` in the legend (an empty label keeps it out of the legend).
    /// Text is drawn glyph by glyph: use precomposed characters (`²`, `·`, `−`), not combining
    /// marks (`F̂` shows its hat beside the F).
    pub fn new(label: impl Into<String>, x: &[f64], y: &[f64]) -> Self {
        Self {
            label: label.into(),
            x: x.to_vec(),
            y: y.to_vec(),
            colour: None,
            dashed: false,
            width: 2,
        }
    }

    /// Sets the colour (default: the next [`PALETTE`] entry).
    pub fn colour(mut self, colour: Colour) -> Self {
        self.colour = Some(colour);
        self
    }

    /// Draws the line dashed.
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }

    /// Sets the line width (px at a 400 px panel; scaled with the panel), default 2.
    pub fn width(mut self, px: u32) -> Self {
        self.width = px.max(1);
        self
    }
}

/// A shaded x-interval with a label, e.g. a motion phase.
#[derive(Clone, Debug, PartialEq)]
struct Span {
    start: f64,
    end: f64,
    label: String,
    colour: Colour,
}

/// Where a panel's legend goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LegendPosition {
    /// The corner that covers the fewest data points (default).
    #[default]
    Auto,
    /// Upper left corner.
    UpperLeft,
    /// Upper right corner.
    UpperRight,
    /// Lower left corner.
    LowerLeft,
    /// Lower right corner.
    LowerRight,
    /// No legend.
    Hidden,
}

/// One chart of a [`Figure`].
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    spans: Vec<Span>,
    log_y: bool,
    legend: LegendPosition,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
}

impl Panel {
    /// A panel with a title and axis labels; put the unit in the labels, e.g. `"t (s)"`.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            spans: Vec::new(),
            log_y: false,
            legend: LegendPosition::Auto,
            x_range: None,
            y_range: None,
        }
    }

    /// Adds a line.
    pub fn line(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// Shades `[start, end]` on the x axis in `colour` (translucent) with `label` at its top.
    pub fn span(mut self, start: f64, end: f64, label: impl Into<String>, colour: Colour) -> Self {
        self.spans.push(Span {
            start,
            end,
            label: label.into(),
            colour,
        });
        self
    }

    /// Uses a logarithmic y axis (e.g. for a PSD).
    pub fn log_y(mut self) -> Self {
        self.log_y = true;
        self
    }

    /// Places the legend.
    pub fn legend(mut self, position: LegendPosition) -> Self {
        self.legend = position;
        self
    }

    /// Fixes the x range instead of fitting the data.
    pub fn x_range(mut self, start: f64, end: f64) -> Self {
        self.x_range = Some((start, end));
        self
    }

    /// Fixes the y range instead of fitting the data (data units, also on a log axis).
    pub fn y_range(mut self, start: f64, end: f64) -> Self {
        self.y_range = Some((start, end));
        self
    }
}

/// A titled grid of panels, saved as PNG.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    title: String,
    rows: usize,
    cols: usize,
    panels: Vec<(usize, usize, Panel)>,
}

/// A panel checked and reduced to drawable runs, in plot coordinates (log10 y on a log axis).
struct Prepared<'a> {
    panel: &'a Panel,
    /// Per series, its runs of consecutive drawable points.
    runs: Vec<Vec<Vec<(f64, f64)>>>,
    /// Displayed x range.
    x: (f64, f64),
    /// y range of the data (padded) or the user's; span labels and legend room go outside it.
    y: (f64, f64),
    /// Whether the user fixed the y range (then nothing is added to it).
    y_fixed: bool,
}

impl Figure {
    /// An empty figure titled `title` (empty for none) with a `rows × cols` grid.
    pub fn new(title: impl Into<String>, rows: usize, cols: usize) -> Self {
        Self {
            title: title.into(),
            rows,
            cols,
            panels: Vec::new(),
        }
    }

    /// Puts `panel` at row `row`, column `col` (0-based). Cells left empty stay blank.
    pub fn panel(mut self, row: usize, col: usize, panel: Panel) -> Self {
        self.panels.push((row, col, panel));
        self
    }

    /// Checks the figure's layout and every panel's data; returns the panels ready to draw.
    fn prepare(
        &self,
        width: u32,
        height: u32,
    ) -> Result<Vec<(usize, usize, Prepared<'_>)>, ReportError> {
        if self.rows == 0 || self.cols == 0 {
            return Err(ReportError::InvalidGrid {
                rows: self.rows,
                cols: self.cols,
            });
        }
        let title_px = if self.title.is_empty() { 0 } else { 40 };
        let too_small = (width as usize) < MIN_PANEL_WIDTH as usize * self.cols
            || (height.saturating_sub(title_px) as usize) < MIN_PANEL_HEIGHT as usize * self.rows;
        if too_small {
            return Err(ReportError::ImageTooSmall {
                width,
                height,
                rows: self.rows,
                cols: self.cols,
                min_panel_width: MIN_PANEL_WIDTH,
                min_panel_height: MIN_PANEL_HEIGHT,
            });
        }
        if self.panels.is_empty() {
            return Err(ReportError::NoPanels(self.title.clone()));
        }
        let mut taken = vec![false; self.rows * self.cols];
        let mut out = Vec::with_capacity(self.panels.len());
        for (row, col, panel) in &self.panels {
            let (row, col) = (*row, *col);
            if row >= self.rows || col >= self.cols {
                return Err(ReportError::PanelOutOfGrid {
                    panel: panel.title.clone(),
                    row,
                    col,
                    rows: self.rows,
                    cols: self.cols,
                });
            }
            let cell = &mut taken[row * self.cols + col];
            if *cell {
                return Err(ReportError::DuplicatePanel { row, col });
            }
            *cell = true;
            out.push((row, col, prepare_panel(panel)?));
        }
        Ok(out)
    }

    /// Renders the figure to a PNG file of `width × height` px at `path` (must end in `.png`;
    /// its directory must exist). Errors on bad layout or data before anything is written.
    pub fn save_png(
        &self,
        path: impl AsRef<Path>,
        width: u32,
        height: u32,
    ) -> Result<(), ReportError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let is_png = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if !is_png {
            return Err(ReportError::NotPng(shown));
        }
        let prepared = self.prepare(width, height)?;
        ensure_fonts()?;

        let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let panel_px = (width / self.cols as u32).min(height / self.rows as u32);
        let scale = (f64::from(panel_px) / 400.0).clamp(0.8, 1.8);
        let body = if self.title.is_empty() {
            root.clone()
        } else {
            let style = (FONT_FAMILY, 22.0 * scale)
                .into_font()
                .style(FontStyle::Bold)
                .color(&BLACK);
            let (_, text_h) = root
                .estimate_text_size(&self.title, &style)
                .map_err(draw_err)?;
            let band = text_h + (16.0 * scale) as u32;
            let (top, rest) = root.split_vertically(band);
            let centred = style.pos(Pos::new(HPos::Center, VPos::Center));
            top.draw_text(&self.title, &centred, (width as i32 / 2, band as i32 / 2))
                .map_err(draw_err)?;
            rest
        };
        let cells = body.split_evenly((self.rows, self.cols));
        for (row, col, prep) in &prepared {
            draw_panel(&cells[row * self.cols + col], prep, scale)?;
        }
        root.present().map_err(|e| ReportError::Write {
            path: shown,
            message: e.to_string(),
        })
    }
}

fn draw_err<E: std::fmt::Display>(e: E) -> ReportError {
    ReportError::Draw(e.to_string())
}

fn check_range(
    panel: &Panel,
    what: &'static str,
    r: (f64, f64),
    log: bool,
) -> Result<(), ReportError> {
    let ok = r.0.is_finite() && r.1.is_finite() && r.0 < r.1 && (!log || r.0 > 0.0);
    if ok {
        Ok(())
    } else {
        Err(ReportError::InvalidRange {
            panel: panel.title.clone(),
            what,
            start: r.0,
            end: r.1,
        })
    }
}

fn prepare_panel(panel: &Panel) -> Result<Prepared<'_>, ReportError> {
    if panel.series.is_empty() {
        return Err(ReportError::EmptyPanel(panel.title.clone()));
    }
    if let Some(r) = panel.x_range {
        check_range(panel, "x range", r, false)?;
    }
    if let Some(r) = panel.y_range {
        check_range(panel, "y range", r, panel.log_y)?;
    }
    for span in &panel.spans {
        check_range(panel, "span", (span.start, span.end), false)?;
    }
    let mut runs = Vec::with_capacity(panel.series.len());
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in &panel.series {
        let named = |e: fn(String, String) -> ReportError| e(panel.title.clone(), s.label.clone());
        if s.x.is_empty() && s.y.is_empty() {
            return Err(named(|panel, series| ReportError::EmptySeries {
                panel,
                series,
            }));
        }
        if s.x.len() != s.y.len() {
            return Err(ReportError::LengthMismatch {
                panel: panel.title.clone(),
                series: s.label.clone(),
                x_len: s.x.len(),
                y_len: s.y.len(),
            });
        }
        let mut series_runs: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut current = Vec::new();
        for (&x, &y) in s.x.iter().zip(&s.y) {
            let y = if panel.log_y && y > 0.0 {
                y.log10()
            } else if panel.log_y {
                f64::NAN
            } else {
                y
            };
            if x.is_finite() && y.is_finite() {
                current.push((x, y));
                xmin = xmin.min(x);
                xmax = xmax.max(x);
                ymin = ymin.min(y);
                ymax = ymax.max(y);
            } else if !current.is_empty() {
                series_runs.push(std::mem::take(&mut current));
            }
        }
        if !current.is_empty() {
            series_runs.push(current);
        }
        if series_runs.is_empty() {
            return Err(named(|panel, series| ReportError::NoFiniteData {
                panel,
                series,
            }));
        }
        runs.push(series_runs);
    }
    let x = panel.x_range.unwrap_or_else(|| {
        if xmax > xmin {
            snap_to_ticks(xmin, xmax)
        } else {
            padded(xmin, xmax)
        }
    });
    let y = match panel.y_range {
        Some((a, b)) if panel.log_y => (a.log10(), b.log10()),
        Some(r) => r,
        None if panel.log_y && ymax - ymin < 1e-12 => (ymin - 0.5, ymax + 0.5),
        None => padded(ymin, ymax),
    };
    // Data near ±f64::MAX can overflow the span; such an axis cannot be scaled.
    check_range(panel, "x data range", x, false)?;
    check_range(panel, "y data range", y, false)?;
    if !((x.1 - x.0).is_finite() && (y.1 - y.0).is_finite()) {
        return Err(ReportError::InvalidRange {
            panel: panel.title.clone(),
            what: "data range",
            start: ymin.min(xmin),
            end: ymax.max(xmax),
        });
    }
    Ok(Prepared {
        panel,
        runs,
        x,
        y,
        y_fixed: panel.y_range.is_some(),
    })
}

/// Number of data points of `prep` that a legend box would cover in corner `corner`, the box
/// being fractions `w × h` of a plot whose y axis shows `y_range` (plot coordinates).
fn points_under(
    prep: &Prepared<'_>,
    corner: SeriesLabelPosition,
    w: f64,
    h: f64,
    y_range: (f64, f64),
) -> usize {
    let (x0, x1) = prep.x;
    let (y0, y1) = y_range;
    let (right, upper) = match corner {
        SeriesLabelPosition::UpperLeft => (false, true),
        SeriesLabelPosition::LowerLeft => (false, false),
        SeriesLabelPosition::LowerRight => (true, false),
        _ => (true, true),
    };
    prep.runs
        .iter()
        .flatten()
        .flatten()
        .filter(|(x, y)| {
            let u = (x - x0) / (x1 - x0);
            let v = (y - y0) / (y1 - y0);
            let in_x = if right { u >= 1.0 - w } else { u <= w };
            let in_y = if upper { v >= 1.0 - h } else { v <= h };
            in_x && in_y
        })
        .count()
}

/// Formats a tick value (plot coordinates) as its label.
type TickFormatter = Box<dyn Fn(&f64) -> String>;

/// A linear f64 axis with our own major (labelled) and minor (light grid) tick positions.
#[derive(Clone)]
struct TickAxis {
    inner: RangedCoordf64,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for TickAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.major.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// Where the legend goes and how much room (px) is reserved above the data for it.
fn place_legend(
    prep: &Prepared<'_>,
    entries: u32,
    legend_w: f64,
    plot_h: f64,
    band_px: f64,
    scale: f64,
) -> (Option<SeriesLabelPosition>, f64) {
    let panel = prep.panel;
    let fixed = match panel.legend {
        _ if entries == 0 => return (None, 0.0),
        LegendPosition::Hidden => return (None, 0.0),
        LegendPosition::UpperLeft => SeriesLabelPosition::UpperLeft,
        LegendPosition::UpperRight => SeriesLabelPosition::UpperRight,
        LegendPosition::LowerLeft => SeriesLabelPosition::LowerLeft,
        LegendPosition::LowerRight => SeriesLabelPosition::LowerRight,
        LegendPosition::Auto => {
            let legend_h = (f64::from(entries) * 20.0 + 18.0) * scale;
            let h = (legend_h / plot_h).min(1.0);
            // The y range the plot shows with only the span-label band added below the data.
            let (d0, d1) = prep.y;
            let per_px = (d1 - d0) / (plot_h - band_px).max(1.0);
            let shown = (d0 - band_px * per_px, d1);
            // Lower corners would hide the span labels: only use them when there are none.
            let candidates: &[SeriesLabelPosition] = if band_px > 0.0 {
                &[
                    SeriesLabelPosition::UpperRight,
                    SeriesLabelPosition::UpperLeft,
                ]
            } else {
                &[
                    SeriesLabelPosition::UpperRight,
                    SeriesLabelPosition::UpperLeft,
                    SeriesLabelPosition::LowerRight,
                    SeriesLabelPosition::LowerLeft,
                ]
            };
            let (best, covered) = candidates
                .iter()
                .map(|c| (c.clone(), points_under(prep, c.clone(), legend_w, h, shown)))
                .min_by_key(|(_, n)| *n)
                .unwrap_or((SeriesLabelPosition::UpperRight, 0));
            if covered == 0 || prep.y_fixed {
                return (Some(best), 0.0);
            }
            // No free corner: raise the data below an empty band that holds the legend.
            let upper = candidates[..2]
                .iter()
                .min_by_key(|c| points_under(prep, (*c).clone(), legend_w, 1.0, shown))
                .cloned()
                .unwrap_or(SeriesLabelPosition::UpperRight);
            return (Some(upper), legend_h + 6.0 * scale);
        }
    };
    (Some(fixed), 0.0)
}

/// A panel's chart: both axes are [`TickAxis`].
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<TickAxis, TickAxis>>;

/// Tick positions and label formatters of a panel's axes.
struct PanelTicks {
    x: Vec<f64>,
    x_fmt: TickFormatter,
    y: Vec<f64>,
    y_minor: Vec<f64>,
    y_fmt: TickFormatter,
}

/// Ticks over the data range of a panel whose inner area is `inner_w × inner_h` px; `px`
/// scales a length in reference pixels.
fn panel_ticks(
    prep: &Prepared<'_>,
    inner_w: u32,
    inner_h: u32,
    px: impl Fn(f64) -> u32,
) -> PanelTicks {
    let (x, x_dec) = linear_ticks(
        prep.x.0,
        prep.x.1,
        (inner_w / px(85.0)).clamp(3, 10) as usize,
    );
    let x_sci = needs_scientific(prep.x.0, prep.x.1, x_dec);
    let x_fmt: TickFormatter = Box::new(move |v: &f64| linear_label(*v, x_dec, x_sci));
    let (y, y_minor, y_fmt): (Vec<f64>, Vec<f64>, TickFormatter) = if prep.panel.log_y {
        let (major, minor) = log_ticks(prep.y.0, prep.y.1);
        let plain = log_labels_plain(&major);
        (major, minor, Box::new(move |v: &f64| log_label(*v, plain)))
    } else {
        let (t, d) = linear_ticks(
            prep.y.0,
            prep.y.1,
            (inner_h / px(60.0)).clamp(3, 8) as usize,
        );
        let sci = needs_scientific(prep.y.0, prep.y.1, d);
        (
            t,
            Vec::new(),
            Box::new(move |v: &f64| linear_label(*v, d, sci)),
        )
    };
    PanelTicks {
        x,
        x_fmt,
        y,
        y_minor,
        y_fmt,
    }
}

/// Where a panel's shaded spans, their labels and its legend go.
struct PanelLayout<'p> {
    /// The spans clipped to the displayed x range: `(start, end, span)`.
    spans: Vec<(f64, f64, &'p Span)>,
    /// Rows of span labels in the band under the data (0, 1 or 2).
    label_rows: f64,
    /// Height of one label row, px.
    row_px: f64,
    /// Legend corner, if any.
    legend_at: Option<SeriesLabelPosition>,
    /// The y range of the chart, with the label band below and the legend room above the data.
    y: (f64, f64),
}

/// Lays out a panel whose plot area is `plot_w × plot_h` px: a band under the data for span
/// labels, and room above it for the legend if needed. `text_w` measures a text, px.
fn panel_layout<'p>(
    prep: &Prepared<'p>,
    plot_w: f64,
    plot_h: f64,
    scale: f64,
    label_style: &TextStyle,
    legend_style: &TextStyle,
    text_w: &dyn Fn(&str, &TextStyle) -> u32,
) -> PanelLayout<'p> {
    let panel = prep.panel;
    let px = |v: f64| (v * scale).round() as u32;
    let spans: Vec<(f64, f64, &Span)> = panel
        .spans
        .iter()
        .filter_map(|s| {
            let (a, b) = (s.start.max(prep.x.0), s.end.min(prep.x.1));
            (a < b).then_some((a, b, s))
        })
        .collect();
    let narrow = spans.iter().any(|(a, b, s)| {
        let span_px = (b - a) / (prep.x.1 - prep.x.0) * plot_w;
        f64::from(text_w(&s.label, label_style) + px(6.0)) > span_px
    });
    let label_rows = if spans.iter().any(|(_, _, s)| !s.label.is_empty()) {
        if narrow { 2.0 } else { 1.0 }
    } else {
        0.0
    };
    let row_px = 16.0 * scale;
    let band_px = if label_rows > 0.0 && !prep.y_fixed {
        label_rows * row_px + 6.0 * scale
    } else {
        0.0
    };
    let entries = panel.series.iter().filter(|s| !s.label.is_empty()).count() as u32;
    let longest = panel
        .series
        .iter()
        .map(|s| text_w(&s.label, legend_style))
        .max()
        .unwrap_or(0);
    let legend_w = (f64::from(longest) + 50.0 * scale) / plot_w;
    let (legend_at, headroom_px) =
        place_legend(prep, entries, legend_w.min(1.0), plot_h, band_px, scale);
    let (d0, d1) = prep.y;
    let per_px = (d1 - d0) / (plot_h - band_px - headroom_px).max(1.0);
    PanelLayout {
        spans,
        label_rows,
        row_px,
        legend_at,
        y: (d0 - band_px * per_px, d1 + headroom_px * per_px),
    }
}

/// Shaded spans under the data; labels in the band at the bottom, alternating between two
/// rows when a span is too narrow for its label.
fn draw_spans(
    chart: &mut Chart<'_, '_>,
    layout: &PanelLayout<'_>,
    label_font: &FontDesc<'_>,
    scale: f64,
) -> Result<(), ReportError> {
    let (y0, y1) = layout.y;
    for (i, (a, b, span)) in layout.spans.iter().enumerate() {
        let c = span.colour.rgb();
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(*a, y0), (*b, y1)],
                c.mix(0.14).filled(),
            )))
            .map_err(draw_err)?;
        if !span.label.is_empty() {
            let dark = RGBColor(
                (f64::from(c.0) * 0.55) as u8,
                (f64::from(c.1) * 0.55) as u8,
                (f64::from(c.2) * 0.55) as u8,
            );
            let style = label_font
                .color(&dark)
                .pos(Pos::new(HPos::Center, VPos::Bottom));
            let row = if layout.label_rows > 1.0 {
                (i % 2) as f64
            } else {
                0.0
            };
            let offset = -((3.0 * scale + row * layout.row_px).round() as i32);
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((0.5 * (a + b), y0))
                        + Text::new(span.label.clone(), (0, offset), style),
                ))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// Draws every series (lines, dashed lines, single points) with its legend sample; returns
/// how many series carry a legend entry.
fn draw_series<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    prep: &Prepared<'_>,
    scale: f64,
) -> Result<usize, ReportError> {
    let px = |v: f64| (v * scale).round() as u32;
    let mut labelled = 0usize;
    for (i, (s, runs)) in prep.panel.series.iter().zip(&prep.runs).enumerate() {
        let colour = s.colour.unwrap_or(PALETTE[i % PALETTE.len()]).rgb();
        let style = ShapeStyle {
            color: colour.to_rgba(),
            filled: false,
            stroke_width: px(f64::from(s.width)).max(1),
        };
        for (j, run) in runs.iter().enumerate() {
            let anno = if run.len() == 1 {
                chart.draw_series(std::iter::once(Circle::new(
                    run[0],
                    style.stroke_width + 1,
                    style.filled(),
                )))
            } else if s.dashed {
                chart.draw_series(DashedLineSeries::new(
                    run.iter().copied(),
                    px(7.0),
                    px(5.0),
                    style,
                ))
            } else {
                chart.draw_series(LineSeries::new(run.iter().copied(), style))
            }
            .map_err(draw_err)?;
            if j == 0 && !s.label.is_empty() {
                labelled += 1;
                let (seg, gap) = (px(8.0) as i32, px(4.0) as i32);
                // A dashed sample leaves a gap between its two strokes; a solid one closes it.
                let second = if s.dashed { seg + gap } else { seg };
                anno.label(s.label.as_str()).legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (seg, 0)], style)
                        + PathElement::new(vec![(second, 0), (2 * seg + gap, 0)], style)
                });
            }
        }
    }
    Ok(labelled)
}

fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    prep: &Prepared<'_>,
    scale: f64,
) -> Result<(), ReportError> {
    let panel = prep.panel;
    let px = |v: f64| (v * scale).round() as u32;
    let font = |size: f64| (FONT_FAMILY, size * scale).into_font();
    let tick_style = TextStyle::from(font(13.0));
    let legend_style = TextStyle::from(font(13.0));
    let text_w =
        |text: &str, style: &TextStyle| area.estimate_text_size(text, style).map_or(0, |(w, _)| w);

    let inner = if panel.title.is_empty() {
        area.clone()
    } else {
        area.titled(
            &panel.title,
            font(16.0).style(FontStyle::Bold).color(&BLACK),
        )
        .map_err(draw_err)?
    };
    let (inner_w, inner_h) = inner.dim_in_pixel();
    let (margin, margin_right, x_area) = (px(10.0), px(18.0), px(48.0));

    // Ticks first: the y label area must fit the widest label.
    let ticks = panel_ticks(prep, inner_w, inner_h, px);
    let widest_y = ticks
        .y
        .iter()
        .map(|v| text_w(&(ticks.y_fmt)(v), &tick_style))
        .max()
        .unwrap_or(0);
    let y_area = widest_y + px(36.0);

    let plot_w = f64::from(
        inner_w
            .saturating_sub(margin + margin_right + y_area)
            .max(1),
    );
    let plot_h = f64::from(inner_h.saturating_sub(2 * margin + x_area).max(1));
    let label_font = font(12.0);
    let label_style = TextStyle::from(label_font.clone());
    let layout = panel_layout(
        prep,
        plot_w,
        plot_h,
        scale,
        &label_style,
        &legend_style,
        &text_w,
    );

    let x_axis = TickAxis {
        inner: (prep.x.0..prep.x.1).into(),
        major: ticks.x,
        minor: Vec::new(),
    };
    let y_axis = TickAxis {
        inner: (layout.y.0..layout.y.1).into(),
        major: ticks.y,
        minor: ticks.y_minor,
    };
    let mut chart = ChartBuilder::on(&inner)
        .margin(margin)
        .margin_right(margin_right)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x_axis, y_axis)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .x_label_formatter(&ticks.x_fmt)
        .y_label_formatter(&ticks.y_fmt)
        .label_style(tick_style.clone())
        .axis_desc_style(font(14.0))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240))
        .axis_style(RGBColor(90, 90, 90))
        .draw()
        .map_err(draw_err)?;

    draw_spans(&mut chart, &layout, &label_font, scale)?;
    let labelled = draw_series(&mut chart, prep, scale)?;
    if let Some(position) = layout.legend_at.filter(|_| labelled > 0) {
        chart
            .configure_series_labels()
            .position(position)
            .margin(px(8.0))
            .label_font(font(13.0))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}
