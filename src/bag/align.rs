//! Aligning a bag's asynchronous topics onto one grid and resampling them.
//!
//! - **Stamps.** Each mapped topic's messages are put in stamp order (a message's stamp is its
//!   header stamp, or the receive time for a type without a header). Messages that arrive out of
//!   stamp order are counted; of several with the same stamp the last received is kept (counted).
//! - **Grid.** The log's samples are the whole multiples of `h = sample_period_s` on the bag's
//!   clock (epoch nanoseconds) from the first instant every signal topic has begun (and the phase
//!   topic, when mapped, has a message within `h/2` after it) to the last instant every signal
//!   topic still covers. `t` is made relative to the first sample only at the end, from integers.
//! - **Resampling.** Vector signals (wrench, positions, accelerometers) are interpolated
//!   linearly between the two messages around a sample, the orientations (measured and
//!   commanded) by slerp; a sample that falls on a message's stamp takes the message's value
//!   exactly. The phase is the previous value: the last phase message received at or before the
//!   sample, or within `h/2` after it (a phase message labels the sample it was sent at; its
//!   receive time comes a little later).
//! - **Gaps and rates.** A signal topic whose messages are further apart than 3.5 `h` anywhere
//!   inside the grid's span is an error (the log would be missing more than two samples there,
//!   which `docs/log-format.md` refuses too); so is a topic whose typical period (median interval)
//!   is above that. Smaller gaps (intervals above 1.5 times the topic's median period), topics
//!   slower than the log (upsampled) or faster (decimated by interpolation, without averaging)
//!   are reported in [`ImportReport`].
//!
//! Accuracy: a signal `x` sampled by a topic at stamps `s_i` and interpolated at a sample `g`
//! between `s_i` and `s_{i+1}` (interval `Δ`) is off the signal by at most `Δ²/8 · max|ẍ|`.
//! When the topic itself carries a sampled signal held linear between the log's samples
//! (`x_k` at `t_k`) this is at most `(Δ/4h) · |x_{k+1} − 2x_k + x_{k−1}|` at `t_k` (see
//! `docs/ros2.md`).

use std::fmt;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::ImportError;
use super::cdr::{Float64MultiArray, Imu, PoseStamped, StringMessage, WrenchStamped};
use super::map::BagMap;
use super::reader::{Bag, BagTopic, RawMessage};
use crate::log::Log;

/// Intervals between a signal topic's messages above this many sample periods are an error.
pub const MAX_INTERVAL_PERIODS: f64 = 3.5;
/// Intervals above this many times a topic's median period are counted as gaps.
pub const GAP_FACTOR: f64 = 1.5;
/// A measured quaternion whose norm is off 1 by more than this is an error (below, it is
/// normalised).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Where a topic's times come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeSource {
    /// The message's `header.stamp`.
    HeaderStamp,
    /// The bag's receive time (types without a header).
    ReceiveTime,
}

/// What the import found on one mapped topic.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicReport {
    /// Map key (`wrench`, `accelerometer[1]`, `phase`, …).
    pub key: String,
    /// Topic name.
    pub topic: String,
    /// Message type.
    pub type_name: String,
    /// Where the times come from.
    pub time_source: TimeSource,
    /// Distinct `header.frame_id` values (types with a header), at most a few.
    pub frame_ids: Vec<String>,
    /// Messages in the bag.
    pub messages: usize,
    /// Messages whose stamp is before the previous message's (in the bag's order).
    pub out_of_order: usize,
    /// Messages dropped because another had the same stamp.
    pub duplicate_stamps: usize,
    /// Median interval between consecutive stamps, s (`None` below two messages).
    pub median_period_s: Option<f64>,
    /// Intervals above [`GAP_FACTOR`] × the median period inside the log's span.
    pub gaps: usize,
    /// Longest interval between consecutive stamps inside the log's span, s.
    pub largest_interval_s: f64,
    /// Messages before the log's first sample and after its last (not used, except as the
    /// neighbours the first and last samples are interpolated from).
    pub before_start: usize,
    pub after_end: usize,
}

/// What the import found: the grid and each topic.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportReport {
    /// The log's sample period, s.
    pub sample_period_s: f64,
    /// Samples in the log.
    pub samples: usize,
    /// Mapped topics in map order.
    pub topics: Vec<TopicReport>,
}

impl ImportReport {
    /// Lines of warnings: gaps, out-of-order or duplicate stamps, rates other than the log's.
    pub fn warnings(&self) -> Vec<String> {
        let h = self.sample_period_s;
        let mut out = Vec::new();
        for t in &self.topics {
            let name = format!("{} ({})", t.topic, t.key);
            if t.gaps > 0 {
                out.push(format!(
                    "{name}: {} gap(s) longer than {GAP_FACTOR} periods, the longest {:.3} ms \
                     (interpolated across)",
                    t.gaps,
                    t.largest_interval_s * 1e3
                ));
            }
            if t.out_of_order > 0 {
                out.push(format!(
                    "{name}: {} message(s) stamped before the previous one (sorted by stamp)",
                    t.out_of_order
                ));
            }
            if t.duplicate_stamps > 0 {
                out.push(format!(
                    "{name}: {} message(s) with a repeated stamp (the last received kept)",
                    t.duplicate_stamps
                ));
            }
            if t.key == "phase" {
                continue;
            }
            if let Some(p) = t.median_period_s {
                if p > 1.05 * h {
                    out.push(format!(
                        "{name}: {:.1} Hz, slower than the log's {:.1} Hz: upsampled (the log \
                         interpolates between its messages)",
                        1.0 / p,
                        1.0 / h
                    ));
                } else if p < 0.95 * h {
                    out.push(format!(
                        "{name}: {:.1} Hz, faster than the log's {:.1} Hz: decimated by \
                         interpolation (no averaging)",
                        1.0 / p,
                        1.0 / h
                    ));
                }
            }
        }
        out
    }
}

impl fmt::Display for ImportReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let h = self.sample_period_s;
        writeln!(
            f,
            "{} samples at {} s ({:.1} Hz), {:.3} s",
            self.samples,
            h,
            1.0 / h,
            h * self.samples.saturating_sub(1) as f64
        )?;
        for t in &self.topics {
            let rate = match t.median_period_s {
                Some(p) if p > 0.0 => format!("{:.1} Hz", 1.0 / p),
                _ => "-".to_string(),
            };
            let time = match t.time_source {
                TimeSource::HeaderStamp => "header stamps",
                TimeSource::ReceiveTime => "receive times",
            };
            let frames = if t.frame_ids.is_empty() {
                String::new()
            } else {
                format!(", frame {}", t.frame_ids.join(" "))
            };
            writeln!(
                f,
                "  {:<17} {} ({}): {} messages, {rate}, {time}{frames}; largest interval {:.3} \
                 ms; {} before the first sample, {} after the last",
                t.key,
                t.topic,
                t.type_name,
                t.messages,
                t.largest_interval_s * 1e3,
                t.before_start,
                t.after_end
            )?;
        }
        for w in self.warnings() {
            writeln!(f, "  warning: {w}")?;
        }
        Ok(())
    }
}

/// A signal topic's values in stamp order.
struct Series<const N: usize> {
    stamps: Vec<i64>,
    values: Vec<[f64; N]>,
    report: TopicReport,
}

/// `pkg/Type` is `pkg/msg/Type`.
fn canonical_type(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>()[..] {
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        _ => name.to_string(),
    }
}

/// The mapped topic `topic` for key `key`, of one of the types `expected`: its canonical type.
fn mapped<'b>(
    bag: &'b Bag,
    key: &str,
    topic: &str,
    expected: &[&str],
) -> Result<(&'b BagTopic, String), ImportError> {
    let Some(t) = bag.topic(topic) else {
        let available: Vec<String> = bag
            .topics
            .iter()
            .map(|t| format!("{} ({})", t.name, t.type_name))
            .collect();
        return Err(ImportError::MissingTopic {
            key: key.to_string(),
            topic: topic.to_string(),
            available: if available.is_empty() {
                "no topic".to_string()
            } else {
                available.join(", ")
            },
        });
    };
    let ty = canonical_type(&t.type_name);
    if !expected.contains(&ty.as_str()) {
        return Err(ImportError::WrongType {
            key: key.to_string(),
            topic: topic.to_string(),
            found: t.type_name.clone(),
            expected: expected.join(" or "),
        });
    }
    if t.serialization != "cdr" {
        return Err(ImportError::Serialization {
            key: key.to_string(),
            topic: topic.to_string(),
            found: t.serialization.clone(),
        });
    }
    if t.messages.is_empty() {
        return Err(ImportError::NoMessages {
            key: key.to_string(),
            topic: topic.to_string(),
        });
    }
    Ok((t, ty))
}

fn decode_error(topic: &str, index: usize, m: &RawMessage, e: super::cdr::CdrError) -> ImportError {
    ImportError::Decode {
        topic: topic.to_string(),
        index: index + 1,
        receive_ns: m.receive_ns,
        source: e,
    }
}

fn value_error(topic: &str, index: usize, stamp_ns: i64, reason: String) -> ImportError {
    ImportError::Value {
        topic: topic.to_string(),
        index: index + 1,
        stamp_ns,
        reason,
    }
}

fn check_finite<const N: usize>(
    topic: &str,
    index: usize,
    stamp: i64,
    what: &str,
    v: &[f64; N],
) -> Result<(), ImportError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(value_error(
            topic,
            index,
            stamp,
            format!("{what} has a non-finite value {v:?}"),
        ))
    }
}

fn empty_report(key: &str, topic: &BagTopic, ty: &str, source: TimeSource) -> TopicReport {
    TopicReport {
        key: key.to_string(),
        topic: topic.name.clone(),
        type_name: ty.to_string(),
        time_source: source,
        frame_ids: Vec::new(),
        messages: topic.messages.len(),
        out_of_order: 0,
        duplicate_stamps: 0,
        median_period_s: None,
        gaps: 0,
        largest_interval_s: 0.0,
        before_start: 0,
        after_end: 0,
    }
}

fn note_frame(report: &mut TopicReport, frame: &str) {
    if report.frame_ids.len() < 4 && !report.frame_ids.iter().any(|f| f == frame) {
        report.frame_ids.push(frame.to_string());
    }
}

/// Puts `(stamp, value)` pairs (in the bag's order) in stamp order; counts those out of order
/// and drops all but the last received of equal stamps.
fn into_series<const N: usize>(
    mut pairs: Vec<(i64, [f64; N])>,
    mut report: TopicReport,
) -> Series<N> {
    report.out_of_order = pairs.windows(2).filter(|w| w[1].0 < w[0].0).count();
    pairs.sort_by_key(|p| p.0); // stable: equal stamps stay in the bag's order
    let mut stamps: Vec<i64> = Vec::with_capacity(pairs.len());
    let mut values: Vec<[f64; N]> = Vec::with_capacity(pairs.len());
    for (s, v) in pairs {
        if stamps.last() == Some(&s) {
            *values.last_mut().expect("same length") = v;
            report.duplicate_stamps += 1;
        } else {
            stamps.push(s);
            values.push(v);
        }
    }
    let mut intervals: Vec<i64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    if !intervals.is_empty() {
        intervals.sort_unstable();
        report.median_period_s = Some(intervals[intervals.len() / 2] as f64 * 1e-9);
    }
    Series {
        stamps,
        values,
        report,
    }
}

fn wrench_series(bag: &Bag, map: &BagMap) -> Result<Series<6>, ImportError> {
    let (topic, ty) = mapped(bag, "wrench", &map.wrench.topic, &[WrenchStamped::TYPE])?;
    let mut report = empty_report("wrench", topic, &ty, TimeSource::HeaderStamp);
    let mut pairs = Vec::with_capacity(topic.messages.len());
    for (i, m) in topic.messages.iter().enumerate() {
        let w = WrenchStamped::decode(&m.data).map_err(|e| decode_error(&topic.name, i, m, e))?;
        let s = w.header.stamp_ns;
        check_finite(&topic.name, i, s, "wrench.force", &w.force)?;
        check_finite(&topic.name, i, s, "wrench.torque", &w.torque)?;
        note_frame(&mut report, &w.header.frame_id);
        let [fx, fy, fz] = w.force;
        let [mx, my, mz] = w.torque;
        pairs.push((s, [fx, fy, fz, mx, my, mz]));
    }
    Ok(into_series(pairs, report))
}

/// Position and orientation `[x, y, z, qw, qx, qy, qz]`; quaternions normalised and kept in one
/// hemisphere (each on the side of the previous in stamp order), so that interpolation takes
/// the short way.
fn pose_series(bag: &Bag, key: &str, topic_name: &str) -> Result<Series<7>, ImportError> {
    let (topic, ty) = mapped(bag, key, topic_name, &[PoseStamped::TYPE])?;
    let mut report = empty_report(key, topic, &ty, TimeSource::HeaderStamp);
    let mut pairs = Vec::with_capacity(topic.messages.len());
    for (i, m) in topic.messages.iter().enumerate() {
        let p = PoseStamped::decode(&m.data).map_err(|e| decode_error(&topic.name, i, m, e))?;
        let s = p.header.stamp_ns;
        check_finite(&topic.name, i, s, "pose.position", &p.position)?;
        check_finite(&topic.name, i, s, "pose.orientation", &p.orientation_xyzw)?;
        let [qx, qy, qz, qw] = p.orientation_xyzw;
        let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(value_error(
                &topic.name,
                i,
                s,
                format!(
                    "pose.orientation has norm {norm}, not 1 within {QUATERNION_NORM_TOLERANCE}"
                ),
            ));
        }
        note_frame(&mut report, &p.header.frame_id);
        let [x, y, z] = p.position;
        pairs.push((s, [x, y, z, qw / norm, qx / norm, qy / norm, qz / norm]));
    }
    let mut series = into_series(pairs, report);
    for i in 1..series.values.len() {
        let (prev, rest) = series.values.split_at_mut(i);
        let (a, b) = (&prev[i - 1], &mut rest[0]);
        let dot: f64 = (3..7).map(|c| a[c] * b[c]).sum();
        if dot < 0.0 {
            for v in &mut b[3..7] {
                *v = -*v;
            }
        }
    }
    Ok(series)
}

fn accelerometer_series(bag: &Bag, j: usize, topic_name: &str) -> Result<Series<3>, ImportError> {
    let key = format!("accelerometer[{}]", j + 1);
    let (topic, ty) = mapped(bag, &key, topic_name, &[Float64MultiArray::TYPE, Imu::TYPE])?;
    let imu = ty == Imu::TYPE;
    let source = if imu {
        TimeSource::HeaderStamp
    } else {
        TimeSource::ReceiveTime
    };
    let mut report = empty_report(&key, topic, &ty, source);
    let mut pairs = Vec::with_capacity(topic.messages.len());
    for (i, m) in topic.messages.iter().enumerate() {
        let (s, v) = if imu {
            let msg = Imu::decode(&m.data).map_err(|e| decode_error(&topic.name, i, m, e))?;
            note_frame(&mut report, &msg.header.frame_id);
            (msg.header.stamp_ns, msg.linear_acceleration)
        } else {
            let msg = Float64MultiArray::decode(&m.data)
                .map_err(|e| decode_error(&topic.name, i, m, e))?;
            let Ok(v) = <[f64; 3]>::try_from(msg.data.as_slice()) else {
                return Err(value_error(
                    &topic.name,
                    i,
                    m.receive_ns,
                    format!(
                        "{} values; an accelerometer's Float64MultiArray carries 3 (volts, x y z)",
                        msg.data.len()
                    ),
                ));
            };
            (m.receive_ns, v)
        };
        check_finite(&topic.name, i, s, "the acceleration", &v)?;
        pairs.push((s, v));
    }
    Ok(into_series(pairs, report))
}

/// A name usable as a phase in a log (no whitespace, comma or quote).
fn plain_token(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| !c.is_whitespace() && !matches!(c, ',' | '"' | '\''))
}

/// The phase topic: receive times and names, in receive order.
fn phase_messages(
    bag: &Bag,
    topic_name: &str,
) -> Result<(Vec<(i64, String)>, TopicReport), ImportError> {
    let (topic, ty) = mapped(bag, "phase", topic_name, &[StringMessage::TYPE])?;
    let report = empty_report("phase", topic, &ty, TimeSource::ReceiveTime);
    let mut out: Vec<(i64, String)> = Vec::with_capacity(topic.messages.len());
    for (i, m) in topic.messages.iter().enumerate() {
        let msg = StringMessage::decode(&m.data).map_err(|e| decode_error(&topic.name, i, m, e))?;
        if !plain_token(&msg.data) {
            return Err(value_error(
                &topic.name,
                i,
                m.receive_ns,
                format!(
                    "phase `{}` is not a phase name (non-empty, no whitespace, comma or quote)",
                    msg.data
                ),
            ));
        }
        out.push((m.receive_ns, msg.data));
    }
    out.sort_by_key(|p| p.0);
    Ok((out, report))
}

/// Seconds of `ns` after `origin`, for messages.
fn rel_s(ns: i64, origin: i64) -> f64 {
    (ns - origin) as f64 * 1e-9
}

/// The grid's first and last sample (epoch ns, multiples of `h`).
fn grid_span(
    spans: &[(&TopicReport, i64, i64)],
    phase_first: Option<i64>,
    h: i64,
) -> Result<(i64, i64), ImportError> {
    let mut first = spans.iter().map(|s| s.1).max().expect("signal topics");
    if let Some(p) = phase_first {
        first = first.max(p - h / 2);
    }
    let last = spans.iter().map(|s| s.2).min().expect("signal topics");
    let start = first.div_euclid(h) * h + if first.rem_euclid(h) == 0 { 0 } else { h };
    let end = last.div_euclid(h) * h;
    if end < start {
        let origin = spans.iter().map(|s| s.1).min().expect("signal topics");
        let listed: Vec<String> = spans
            .iter()
            .map(|(r, a, b)| {
                format!(
                    "{} ({}) {:.3}–{:.3} s",
                    r.topic,
                    r.key,
                    rel_s(*a, origin),
                    rel_s(*b, origin)
                )
            })
            .collect();
        let phase = phase_first
            .map(|p| format!("; the phase starts at {:.3} s", rel_s(p, origin)))
            .unwrap_or_default();
        return Err(ImportError::Alignment(format!(
            "the mapped topics have no common span of a sample period: {}{phase} (times from the \
             earliest message)",
            listed.join(", ")
        )));
    }
    Ok((start, end))
}

/// Checks the series' intervals inside `[start, end]` against the limit and fills in the gap
/// counts of its report.
fn check_intervals<const N: usize>(
    series: &mut Series<N>,
    start: i64,
    end: i64,
    h: i64,
) -> Result<(), ImportError> {
    let limit = (h as f64 * MAX_INTERVAL_PERIODS).round() as i64;
    let r = &mut series.report;
    let median_ns = r.median_period_s.map(|p| p * 1e9).unwrap_or(0.0);
    if median_ns > limit as f64 {
        return Err(ImportError::Alignment(format!(
            "topic {} ({}): messages every {:.3} ms (median), more than {MAX_INTERVAL_PERIODS} \
             sample periods of the log ({:.3} ms): too slow for sample_period_s = {} s (map a \
             faster topic, or raise sample_period_s)",
            r.topic,
            r.key,
            median_ns * 1e-6,
            h as f64 * 1e-6 * MAX_INTERVAL_PERIODS,
            h as f64 * 1e-9
        )));
    }
    let s = &series.stamps;
    r.before_start = s.partition_point(|&x| x < start);
    r.after_end = s.len() - s.partition_point(|&x| x <= end);
    for w in s.windows(2) {
        if w[1] <= start || w[0] >= end {
            continue;
        }
        let d = w[1] - w[0];
        r.largest_interval_s = r.largest_interval_s.max(d as f64 * 1e-9);
        if d as f64 > GAP_FACTOR * median_ns {
            r.gaps += 1;
        }
        if d > limit {
            return Err(ImportError::Alignment(format!(
                "topic {} ({}): no message for {:.3} ms from {:.6} s after the log's first \
                 sample (stamp {} ns): more than {MAX_INTERVAL_PERIODS} sample periods ({:.3} \
                 ms), the log would miss more than two samples there",
                r.topic,
                r.key,
                d as f64 * 1e-6,
                rel_s(w[0], start),
                w[0],
                limit as f64 * 1e-6
            )));
        }
    }
    Ok(())
}

/// Linear interpolation of a series at increasing times: a cursor.
struct Cursor<'a, const N: usize> {
    series: &'a Series<N>,
    i: usize,
}

impl<'a, const N: usize> Cursor<'a, N> {
    fn new(series: &'a Series<N>) -> Self {
        Cursor { series, i: 0 }
    }

    /// The bracketing messages `(a, b, w)` at `g` (non-decreasing between calls, inside the
    /// series' span): the value is `a + (b − a)·w`; `w = 0` exactly on a stamp.
    fn bracket(&mut self, g: i64) -> (&'a [f64; N], &'a [f64; N], f64) {
        let s = &self.series.stamps;
        while self.i + 1 < s.len() && s[self.i + 1] <= g {
            self.i += 1;
        }
        let v = &self.series.values;
        let i = self.i;
        if s[i] == g || i + 1 == s.len() {
            return (&v[i], &v[i], 0.0);
        }
        let w = (g - s[i]) as f64 / (s[i + 1] - s[i]) as f64;
        (&v[i], &v[i + 1], w)
    }

    /// Components `range` interpolated linearly.
    fn linear<const M: usize>(&mut self, g: i64, offset: usize) -> [f64; M] {
        let (a, b, w) = self.bracket(g);
        std::array::from_fn(|c| {
            let (a, b) = (a[offset + c], b[offset + c]);
            if w == 0.0 { a } else { a + (b - a) * w }
        })
    }

    /// The quaternion in components `3..7` (`w x y z`), by slerp.
    fn slerp(&mut self, g: i64) -> UnitQuaternion<f64> {
        let (a, b, w) = self.bracket(g);
        let qa = [a[3], a[4], a[5], a[6]];
        let qb = [b[3], b[4], b[5], b[6]];
        let q = if w == 0.0 || qa == qb {
            qa
        } else {
            slerp(&qa, &qb, w)
        };
        UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3]))
    }
}

/// Slerp between unit 4-vectors `a` and `b` (same hemisphere) at `u ∈ [0, 1]`. The angle comes
/// from `atan2(|a − b|, |a + b|)`, accurate for the µrad rotations between a pose topic's
/// messages (an `acos` of the dot product loses everything below ~1e-8 rad).
fn slerp(a: &[f64; 4], b: &[f64; 4], u: f64) -> [f64; 4] {
    let diff: f64 = (0..4).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    let sum: f64 = (0..4).map(|i| (a[i] + b[i]).powi(2)).sum::<f64>().sqrt();
    let theta = 2.0 * diff.atan2(sum);
    let sin = theta.sin();
    if sin == 0.0 {
        return std::array::from_fn(|i| a[i] + (b[i] - a[i]) * u);
    }
    let (wa, wb) = (((1.0 - u) * theta).sin() / sin, (u * theta).sin() / sin);
    std::array::from_fn(|i| wa * a[i] + wb * b[i])
}

/// Aligns and resamples the mapped topics of `bag`: the log, the epoch time of its first
/// sample (ns), and the report.
pub fn align(bag: &Bag, map: &BagMap) -> Result<(Log, i64, ImportReport), ImportError> {
    let h = map.sample_period_ns();
    let mut wrench = wrench_series(bag, map)?;
    let mut pose = pose_series(bag, "pose", &map.pose.topic)?;
    let mut reference = pose_series(bag, "reference", &map.reference.topic)?;
    let mut accelerometers = map
        .accelerometer
        .iter()
        .enumerate()
        .map(|(j, a)| accelerometer_series(bag, j, &a.topic))
        .collect::<Result<Vec<_>, _>>()?;
    let phase = match &map.phase {
        Some(p) => Some(phase_messages(bag, &p.topic)?),
        None => None,
    };

    let (start, end) = {
        let mut spans: Vec<(&TopicReport, i64, i64)> = vec![
            (
                &wrench.report,
                wrench.stamps[0],
                *wrench.stamps.last().expect("messages"),
            ),
            (
                &pose.report,
                pose.stamps[0],
                *pose.stamps.last().expect("messages"),
            ),
            (
                &reference.report,
                reference.stamps[0],
                *reference.stamps.last().expect("messages"),
            ),
        ];
        for a in &accelerometers {
            spans.push((&a.report, a.stamps[0], *a.stamps.last().expect("messages")));
        }
        let phase_first = phase.as_ref().map(|(m, _)| m[0].0);
        grid_span(&spans, phase_first, h)?
    };
    check_intervals(&mut wrench, start, end, h)?;
    check_intervals(&mut pose, start, end, h)?;
    check_intervals(&mut reference, start, end, h)?;
    for a in &mut accelerometers {
        check_intervals(a, start, end, h)?;
    }

    let n = usize::try_from((end - start) / h).expect("end ≥ start") + 1;
    let mut log = Log {
        orientation_ref: Some(Vec::with_capacity(n)),
        torque: Some(Vec::with_capacity(n)),
        accelerometers: vec![Vec::with_capacity(n); accelerometers.len()],
        phase: phase.as_ref().map(|_| Vec::with_capacity(n)),
        ..Log::default()
    };
    let mut cw = Cursor::new(&wrench);
    let mut cp = Cursor::new(&pose);
    let mut cr = Cursor::new(&reference);
    let mut ca: Vec<Cursor<'_, 3>> = accelerometers.iter().map(Cursor::new).collect();
    let mut phase_cursor = 0usize;
    let mut phase_report = phase.as_ref().map(|(_, r)| r.clone());
    for k in 0..n {
        let offset = k as i64 * h;
        let g = start + offset;
        log.t.push(offset as f64 / 1e9);
        let f: [f64; 6] = cw.linear(g, 0);
        log.force.push(Vector3::new(f[0], f[1], f[2]));
        if let Some(tq) = log.torque.as_mut() {
            tq.push(Vector3::new(f[3], f[4], f[5]));
        }
        log.position.push(Vector3::from(cp.linear::<3>(g, 0)));
        log.orientation.push(cp.slerp(g));
        log.position_ref.push(Vector3::from(cr.linear::<3>(g, 0)));
        if let Some(q) = log.orientation_ref.as_mut() {
            q.push(cr.slerp(g));
        }
        for (col, c) in log.accelerometers.iter_mut().zip(&mut ca) {
            col.push(Vector3::from(c.linear::<3>(g, 0)));
        }
        if let (Some((messages, _)), Some(col)) = (&phase, log.phase.as_mut()) {
            let until = g + h / 2;
            while phase_cursor + 1 < messages.len() && messages[phase_cursor + 1].0 <= until {
                phase_cursor += 1;
            }
            let name = &messages[phase_cursor].1;
            let index = match log.phase_names.iter().position(|p| p == name) {
                Some(i) => i,
                None => {
                    log.phase_names.push(name.clone());
                    log.phase_names.len() - 1
                }
            };
            let index = u16::try_from(index).map_err(|_| {
                ImportError::Alignment(format!(
                    "topic {} (phase): more than 65535 distinct phase names",
                    map.phase.as_ref().map(|p| p.topic.as_str()).unwrap_or("")
                ))
            })?;
            col.push(index);
        }
    }
    if let (Some((messages, _)), Some(r)) = (&phase, phase_report.as_mut()) {
        r.before_start = messages
            .partition_point(|m| m.0 <= start - h / 2)
            .saturating_sub(1);
        r.after_end = messages.len() - messages.partition_point(|m| m.0 <= end + h / 2);
    }
    log.validate()?;
    let mut topics = vec![wrench.report, pose.report, reference.report];
    topics.extend(accelerometers.into_iter().map(|a| a.report));
    topics.extend(phase_report);
    let report = ImportReport {
        sample_period_s: h as f64 * 1e-9,
        samples: n,
        topics,
    };
    Ok((log, start, report))
}
