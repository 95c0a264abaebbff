//! Figures (PNG, embedded font) and the Markdown report.
//!
//! A [`Figure`] is a grid of [`Panel`]s; a panel holds line [`Series`], optional shaded x-spans
//! (e.g. the free / transition / contact phases of SPEC §9), a legend, and a linear or
//! logarithmic y axis (for PSD panels). Text is drawn with DejaVu Sans embedded in the binary
//! and registered once with `plotters` ([`ensure_fonts`]), so figures render on machines with
//! no system fonts. Non-finite points (and non-positive ones on a log axis) are skipped: the
//! line breaks there. [`markdown_table`] renders tables for the Markdown report.

pub mod demo_report;
mod figure;
pub mod paper_figures;
mod ticks;

pub use figure::{Colour, Figure, LegendPosition, PALETTE, Panel, Series};

use std::sync::OnceLock;

use plotters::style::FontStyle;

/// Why a figure or table could not be produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReportError {
    /// The grid has no row or no column.
    #[error("figure grid must have at least one row and one column, got {rows}×{cols}")]
    InvalidGrid {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// The image is too small for the grid.
    #[error(
        "image {width}×{height} px is too small for a {rows}×{cols} grid \
         (need at least {min_panel_width}×{min_panel_height} px per panel)"
    )]
    ImageTooSmall {
        /// Image width (px).
        width: u32,
        /// Image height (px).
        height: u32,
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
        /// Smallest panel width (px).
        min_panel_width: u32,
        /// Smallest panel height (px).
        min_panel_height: u32,
    },
    /// A panel was placed outside the grid.
    #[error("panel \"{panel}\" at ({row}, {col}) lies outside the {rows}×{cols} grid")]
    PanelOutOfGrid {
        /// Panel title.
        panel: String,
        /// Row given.
        row: usize,
        /// Column given.
        col: usize,
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
    },
    /// Two panels were placed in the same cell.
    #[error("two panels at ({row}, {col})")]
    DuplicatePanel {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// The figure has no panel.
    #[error("figure \"{0}\" has no panel")]
    NoPanels(String),
    /// A panel has no series.
    #[error("panel \"{0}\" has no series")]
    EmptyPanel(String),
    /// A series has no samples.
    #[error("series \"{series}\" of panel \"{panel}\" is empty")]
    EmptySeries {
        /// Panel title.
        panel: String,
        /// Series label.
        series: String,
    },
    /// A series' x and y differ in length.
    #[error("series \"{series}\" of panel \"{panel}\": x has {x_len} values, y has {y_len}")]
    LengthMismatch {
        /// Panel title.
        panel: String,
        /// Series label.
        series: String,
        /// Length of x.
        x_len: usize,
        /// Length of y.
        y_len: usize,
    },
    /// A series has no drawable point (all NaN/inf, or all ≤ 0 on a log axis).
    #[error("series \"{series}\" of panel \"{panel}\" has no drawable point")]
    NoFiniteData {
        /// Panel title.
        panel: String,
        /// Series label.
        series: String,
    },
    /// A user-given axis range or span is not finite, empty, or (log axis) not positive.
    #[error("panel \"{panel}\": invalid {what} [{start}, {end}]")]
    InvalidRange {
        /// Panel title.
        panel: String,
        /// Which range.
        what: &'static str,
        /// Lower end.
        start: f64,
        /// Upper end.
        end: f64,
    },
    /// The output path does not end in `.png`.
    #[error("figure path {0} must end in .png")]
    NotPng(String),
    /// The embedded font could not be registered.
    #[error("cannot register the embedded font: {0}")]
    Font(String),
    /// The plotting library failed while drawing.
    #[error("drawing failed: {0}")]
    Draw(String),
    /// The PNG could not be written.
    #[error("cannot write {path}: {message}")]
    Write {
        /// Output path.
        path: String,
        /// Cause.
        message: String,
    },
    /// A table has no column.
    #[error("a table needs at least one column")]
    NoColumns,
    /// A table row has the wrong number of cells.
    #[error("table row {row} has {got} cells, the header has {expected}")]
    RowWidth {
        /// Row index (0-based, header excluded).
        row: usize,
        /// Header width.
        expected: usize,
        /// Cells in the row.
        got: usize,
    },
}

/// Font family name the figures use; [`ensure_fonts`] binds it to the embedded DejaVu Sans.
pub const FONT_FAMILY: &str = "sans-serif";

/// Registers DejaVu Sans (regular and bold) as [`FONT_FAMILY`] with `plotters`, once per
/// process; thread-safe, cheap after the first call. Called by [`Figure::save_png`].
pub fn ensure_fonts() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "DejaVu Sans regular is not a valid font".to_string())?;
            plotters::style::register_font(FONT_FAMILY, FontStyle::Bold, dejavu::sans::bold())
                .map_err(|_| "DejaVu Sans bold is not a valid font".to_string())
        })
        .clone()
        .map_err(ReportError::Font)
}

/// Formats `value` with `decimals` digits after the point, or `"—"` when absent or not finite.
pub fn format_value(value: Option<f64>, decimals: usize) -> String {
    match value {
        Some(v) if v.is_finite() => {
            let s = format!("{v:.decimals$}");
            // "-0.00" reads as a sign where there is none.
            if s.trim_start_matches('-')
                .chars()
                .all(|c| c == '0' || c == '.')
            {
                s.trim_start_matches('-').to_string()
            } else {
                s
            }
        }
        _ => "—".to_string(),
    }
}

/// Whether a table cell stands for a missing number.
fn is_missing(cell: &str) -> bool {
    matches!(cell, "" | "—" | "-" | "n/a")
}

/// A Markdown (GitHub) table. Columns whose non-missing cells all parse as numbers are
/// right-aligned (`---:`) and, in the source text, padded so their decimal points line up;
/// other columns are left-aligned. Missing numbers may be written `—`, `-`, `n/a` or left empty.
/// `|` in a cell is escaped. Errors: no header, a row of the wrong width.
pub fn markdown_table<H: AsRef<str>, C: AsRef<str>>(
    headers: &[H],
    rows: &[Vec<C>],
) -> Result<String, ReportError> {
    if headers.is_empty() {
        return Err(ReportError::NoColumns);
    }
    let ncol = headers.len();
    if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != ncol) {
        return Err(ReportError::RowWidth {
            row,
            expected: ncol,
            got: r.len(),
        });
    }
    let escape = |s: &str| s.trim().replace('|', "\\|");
    let header: Vec<String> = headers.iter().map(|h| escape(h.as_ref())).collect();
    let mut body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| r.iter().map(|c| escape(c.as_ref())).collect())
        .collect();

    let numeric: Vec<bool> = (0..ncol)
        .map(|c| {
            let cells = || body.iter().map(|r| r[c].as_str());
            cells().any(|s| !is_missing(s))
                && cells().all(|s| is_missing(s) || s.parse::<f64>().is_ok())
        })
        .collect();
    // Align decimal points: pad each number's fraction (including the point) on the right.
    for (c, _) in numeric.iter().enumerate().filter(|(_, n)| **n) {
        let frac_len = |s: &str| s.find('.').map_or(0, |p| s.chars().count() - p);
        let widest = body.iter().map(|r| frac_len(&r[c])).max().unwrap_or(0);
        for r in body.iter_mut() {
            if !is_missing(&r[c]) {
                let pad = widest - frac_len(&r[c]);
                r[c].push_str(&" ".repeat(pad));
            }
        }
    }
    let width: Vec<usize> = (0..ncol)
        .map(|c| {
            body.iter()
                .map(|r| r[c].chars().count())
                .chain([header[c].chars().count(), 3])
                .max()
                .unwrap_or(3)
        })
        .collect();
    let pad = |s: &str, c: usize| {
        let fill = " ".repeat(width[c] - s.chars().count());
        if numeric[c] {
            format!("{fill}{s}")
        } else {
            format!("{s}{fill}")
        }
    };
    let line = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    let mut out = line(header.iter().enumerate().map(|(c, h)| pad(h, c)).collect());
    out.push_str(&line(
        (0..ncol)
            .map(|c| {
                if numeric[c] {
                    format!("{}:", "-".repeat(width[c] - 1))
                } else {
                    "-".repeat(width[c])
                }
            })
            .collect(),
    ));
    for r in &body {
        out.push_str(&line(
            r.iter().enumerate().map(|(c, s)| pad(s, c)).collect(),
        ));
    }
    Ok(out)
}
