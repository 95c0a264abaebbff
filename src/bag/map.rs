//! The topic map (`MAP.toml`): which topic of a bag carries which signal of the log.
//!
//! ```toml
//! sample_period_s = 0.004
//! [wrench]
//! topic = "/ft_sensor/wrench"        # geometry_msgs/msg/WrenchStamped, tool frame
//! [pose]
//! topic = "/tool_pose"               # geometry_msgs/msg/PoseStamped: measured p, R_WT
//! [reference]
//! topic = "/tool_pose_reference"     # geometry_msgs/msg/PoseStamped: commanded
//! [[accelerometer]]
//! topic = "/accel1"                  # std_msgs/msg/Float64MultiArray (3 volts) or sensor_msgs/msg/Imu (m/s²)
//! [phase]
//! topic = "/forcefuse/phase"         # std_msgs/msg/String, optional
//! ```

use serde::Deserialize;

/// One mapped topic.
#[derive(Clone, Debug, Deserialize, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct TopicMap {
    /// The topic's name in the bag, e.g. `/ft_sensor/wrench`.
    pub topic: String,
}

/// Which topic carries which signal, and the log's sample period.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BagMap {
    /// The log's sample period `h`, s: the topics are resampled onto `t₀ + k·h`.
    pub sample_period_s: f64,
    /// `geometry_msgs/msg/WrenchStamped` in the tool frame: `fx fy fz` (and `tx ty tz`).
    pub wrench: TopicMap,
    /// `geometry_msgs/msg/PoseStamped`, measured: `p_*` and `qw…qz` (`R_WT`).
    pub pose: TopicMap,
    /// `geometry_msgs/msg/PoseStamped`, commanded: `pref_*` and `qref_*`.
    pub reference: TopicMap,
    /// One per accelerometer, in order (`acc1`, `acc2`, …): `std_msgs/msg/Float64MultiArray`
    /// of three volts, or `sensor_msgs/msg/Imu` (its `linear_acceleration`, m/s²).
    #[serde(default)]
    pub accelerometer: Vec<TopicMap>,
    /// `std_msgs/msg/String`: the `phase` column, optional.
    pub phase: Option<TopicMap>,
}

/// A map that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The TOML does not parse or does not have the map's keys.
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    /// A key has a value that cannot be used.
    #[error("{path}: `{key}`: {reason}")]
    Value {
        path: String,
        key: String,
        reason: String,
    },
}

impl BagMap {
    /// Reads and checks a map file.
    pub fn load(path: &std::path::Path) -> Result<Self, MapError> {
        let display = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| MapError::Io {
            path: display.clone(),
            source,
        })?;
        Self::parse(&text, &display)
    }

    /// Parses and checks a map; `path` names it in errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, MapError> {
        let map: BagMap = toml::from_str(text).map_err(|e| MapError::Parse {
            path: path.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        map.check(path)?;
        Ok(map)
    }

    /// The sample period in integer nanoseconds.
    pub fn sample_period_ns(&self) -> i64 {
        (self.sample_period_s * 1e9).round() as i64
    }

    /// Every mapped topic with the key that maps it (`wrench`, `accelerometer[2]`, …).
    pub fn topics(&self) -> Vec<(String, &str)> {
        let mut out = vec![
            ("wrench".to_string(), self.wrench.topic.as_str()),
            ("pose".to_string(), self.pose.topic.as_str()),
            ("reference".to_string(), self.reference.topic.as_str()),
        ];
        for (j, a) in self.accelerometer.iter().enumerate() {
            out.push((format!("accelerometer[{}]", j + 1), a.topic.as_str()));
        }
        if let Some(p) = &self.phase {
            out.push(("phase".to_string(), p.topic.as_str()));
        }
        out
    }

    fn check(&self, path: &str) -> Result<(), MapError> {
        let bad = |key: &str, reason: String| MapError::Value {
            path: path.to_string(),
            key: key.to_string(),
            reason,
        };
        let h = self.sample_period_s;
        if !(h.is_finite() && (1e-6..=10.0).contains(&h)) {
            return Err(bad(
                "sample_period_s",
                format!("{h} s is not a sample period between 1 µs and 10 s"),
            ));
        }
        let ns = h * 1e9;
        if (ns - ns.round()).abs() > 1e-3 {
            return Err(bad(
                "sample_period_s",
                format!("{h} s is not a whole number of nanoseconds"),
            ));
        }
        if self.accelerometer.is_empty() {
            return Err(bad(
                "accelerometer",
                "no [[accelerometer]]: the log needs at least one".to_string(),
            ));
        }
        let topics = self.topics();
        for (i, (key, topic)) in topics.iter().enumerate() {
            if topic.is_empty() {
                return Err(bad(&format!("{key}.topic"), "empty topic name".to_string()));
            }
            if let Some((other, _)) = topics[..i].iter().find(|(_, t)| t == topic) {
                return Err(bad(
                    &format!("{key}.topic"),
                    format!("topic `{topic}` is also mapped as {other}; map each topic once"),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ISSUE_MAP: &str = r#"
sample_period_s = 0.004
[wrench]
topic = "/ft_sensor/wrench"        # geometry_msgs/msg/WrenchStamped, tool frame
[pose]
topic = "/tool_pose"               # geometry_msgs/msg/PoseStamped: measured p, R_WT
[reference]
topic = "/tool_pose_reference"     # geometry_msgs/msg/PoseStamped: commanded
[[accelerometer]]
topic = "/accel1"                  # std_msgs/msg/Float64MultiArray (3 volts) or sensor_msgs/msg/Imu (m/s²)
[phase]
topic = "/forcefuse/phase"         # std_msgs/msg/String, optional
"#;

    #[test]
    fn the_issue_map_reads() {
        let m = BagMap::parse(ISSUE_MAP, "MAP.toml").unwrap();
        assert_eq!(m.sample_period_ns(), 4_000_000);
        assert_eq!(m.wrench.topic, "/ft_sensor/wrench");
        assert_eq!(m.accelerometer.len(), 1);
        assert_eq!(m.phase.unwrap().topic, "/forcefuse/phase");
    }

    #[test]
    fn bad_maps_name_the_key() {
        let e = BagMap::parse(&ISSUE_MAP.replace("[pose]", "[poses]"), "m.toml").unwrap_err();
        assert!(e.to_string().contains("poses"), "{e}");
        let e = BagMap::parse(&ISSUE_MAP.replace("0.004", "-1"), "m.toml").unwrap_err();
        assert!(e.to_string().contains("sample_period_s"), "{e}");
        let e = BagMap::parse(&ISSUE_MAP.replace("/accel1", "/tool_pose"), "m.toml").unwrap_err();
        assert!(e.to_string().contains("also mapped as pose"), "{e}");
        let no_acc = ISSUE_MAP.replace("[[accelerometer]]\ntopic = \"/accel1\"", "");
        let e = BagMap::parse(&no_acc, "m.toml").unwrap_err();
        assert!(e.to_string().contains("accelerometer"), "{e}");
        let e = BagMap::parse(&ISSUE_MAP.replace("[phase]", "[phase]\nrate = 1"), "m.toml")
            .unwrap_err();
        assert!(e.to_string().contains("rate"), "{e}");
    }
}
