//! Axis ranges, tick positions and tick labels.

/// A tick step from the 1-2-5 series close to `span / target`, with its decimal exponent.
fn nice_step(span: f64, target: usize) -> (f64, i32) {
    let raw = span / target.max(1) as f64;
    let exp = raw.log10().floor() as i32;
    let base = 10f64.powi(exp);
    let m = raw / base;
    let mult = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    let exp = if mult == 10.0 { exp + 1 } else { exp };
    (mult * base, exp)
}

/// Linear axis ticks: positions in `[lo, hi]` on a 1-2-5 grid, about `target` of them, and the
/// number of decimals their labels need.
pub(crate) fn linear_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, usize) {
    let (step, exp) = nice_step(hi - lo, target);
    if !(step.is_finite() && step > 0.0) {
        return (Vec::new(), 0);
    }
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    // Multiply rather than accumulate, so ticks stay exact multiples of the step.
    let ticks = (first..=last).map(|k| k as f64 * step).collect();
    (ticks, (-exp).max(0) as usize)
}

/// Formats a linear tick label: fixed `decimals`, or scientific for very large or small steps.
pub(crate) fn linear_label(value: f64, decimals: usize, scientific: bool) -> String {
    if scientific {
        if value == 0.0 {
            return "0".to_string();
        }
        let s = format!("{value:.2e}");
        // Trim "1.50e-5" to "1.5e-5".
        let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        return format!("{mantissa}e{exponent}");
    }
    crate::report::format_value(Some(value), decimals)
}

/// Whether a linear axis over `[lo, hi]` with this tick step should use scientific labels.
pub(crate) fn needs_scientific(lo: f64, hi: f64, decimals: usize) -> bool {
    lo.abs().max(hi.abs()) >= 1e5 || decimals > 4
}

/// Ticks for a log10 axis given in decades `[lo, hi]` (log10 of the data): major ticks at whole
/// decades, with 2× and 5× added when the range spans fewer than two decades; minor ticks at
/// 2..9 × each decade.
pub(crate) fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let first = lo.floor() as i32;
    let last = hi.ceil() as i32;
    let inside = |v: &f64| *v >= lo - 1e-9 && *v <= hi + 1e-9;
    let mut major: Vec<f64> = (first..=last).map(f64::from).filter(inside).collect();
    let mut minor = Vec::new();
    for d in first..=last {
        for m in 2..=9 {
            minor.push(f64::from(d) + f64::from(m).log10());
        }
    }
    minor.retain(inside);
    if major.len() < 3 {
        let extra: Vec<f64> = (first..=last)
            .flat_map(|d| [2.0f64, 5.0].map(|m| f64::from(d) + m.log10()))
            .filter(inside)
            .collect();
        major.extend(extra);
        major.sort_by(f64::total_cmp);
    }
    (major, minor)
}

/// Whether every log tick (log10 values) can be written as a plain number (1e-3 ≤ v < 1e5);
/// otherwise all ticks of the axis use powers of ten, so one axis never mixes the two styles.
pub(crate) fn log_labels_plain(ticks: &[f64]) -> bool {
    ticks
        .iter()
        .all(|v| (-3.0..=4.0).contains(&(v + 1e-9).floor()))
}

/// Label of a log-axis tick at log10 value `decade_value`: a plain number when `plain`
/// (see [`log_labels_plain`]), else `10ⁿ` or `m·10ⁿ`.
pub(crate) fn log_label(decade_value: f64, plain: bool) -> String {
    let v = 10f64.powf(decade_value);
    let d = decade_value.round();
    let whole = (decade_value - d).abs() < 1e-9;
    if plain {
        // Significant digits: mantissa 1, 2 or 5, so decimals follow the decade.
        let decimals = (-decade_value.floor()).max(0.0) as usize;
        return format!("{v:.decimals$}");
    }
    if whole {
        format!("10{}", superscript(d as i64))
    } else {
        let m = (v / 10f64.powf(decade_value.floor())).round();
        format!("{m}·10{}", superscript(decade_value.floor() as i64))
    }
}

fn superscript(n: i64) -> String {
    let digits = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s: String = n
        .unsigned_abs()
        .to_string()
        .chars()
        .filter_map(|c| c.to_digit(10).map(|d| digits[d as usize]))
        .collect();
    if n < 0 {
        s.insert(0, '⁻');
    }
    s
}

/// Fitted range `[lo, hi]` of data such as time, extended to a neighbouring tick when one lies
/// within 2 % of the span outside it (so an axis over 0..5.996 s ends at a labelled 6).
pub(crate) fn snap_to_ticks(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    let (step, _) = nice_step(span, 8);
    let near = |v: f64, tick: f64| (v - tick).abs() <= 0.02 * span;
    let lo_tick = (lo / step).floor() * step;
    let hi_tick = (hi / step).ceil() * step;
    (
        if near(lo, lo_tick) { lo_tick } else { lo },
        if near(hi, hi_tick) { hi_tick } else { hi },
    )
}

/// Padded display range for data spanning `[lo, hi]`: 5 % each side; a constant series gets a
/// band of ±5 % of its magnitude (±1 for zero).
pub(crate) fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span > 1e-12 * lo.abs().max(hi.abs()) {
        (lo - 0.05 * span, hi + 0.05 * span)
    } else {
        let half = if lo.abs() > 0.0 { 0.05 * lo.abs() } else { 1.0 };
        (lo - half, hi + half)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ticks_are_round_and_inside() {
        let (t, d) = linear_ticks(-0.13, 1.07, 6);
        let labels: Vec<String> = t.iter().map(|v| linear_label(*v, d, false)).collect();
        assert_eq!(labels, ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        let (t, d) = linear_ticks(0.0, 6.0, 8);
        assert_eq!(t.len(), 7);
        assert_eq!(d, 0);
        assert_eq!(linear_label(-0.0001, 2, false), "0.00");
        assert_eq!(linear_label(1.5e-5, 6, true), "1.5e-5");
    }

    #[test]
    fn log_ticks_cover_decades() {
        let (major, minor) = log_ticks(-6.2, -1.5);
        assert_eq!(major, vec![-6.0, -5.0, -4.0, -3.0, -2.0]);
        assert!(minor.iter().all(|v| (-6.2..=-1.5).contains(v)));
        assert!(!log_labels_plain(&major));
        assert_eq!(log_label(-6.0, false), "10⁻⁶");
        assert_eq!(log_label(-2.0, true), "0.01");
        assert_eq!(log_label(2f64.log10(), true), "2");
        assert_eq!(log_label(-5.0 + 2f64.log10(), false), "2·10⁻⁵");
        assert!(log_labels_plain(&[-3.0, 0.0, 4.0]));
        let (major, _) = log_ticks(0.1, 1.2);
        assert!(major.len() >= 3, "{major:?}");
    }

    #[test]
    fn time_axes_snap_to_a_close_tick() {
        assert_eq!(snap_to_ticks(0.0, 5.996), (0.0, 6.0));
        assert_eq!(snap_to_ticks(0.3, 5.2), (0.3, 5.2));
    }

    #[test]
    fn constant_data_gets_a_band() {
        assert_eq!(padded(0.0, 0.0), (-1.0, 1.0));
        assert_eq!(padded(100.0, 100.0), (95.0, 105.0));
        let (a, b) = padded(0.0, 10.0);
        assert!((a + 0.5).abs() < 1e-12 && (b - 10.5).abs() < 1e-12);
    }
}
