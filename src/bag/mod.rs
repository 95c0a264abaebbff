//! ROS 2 bags in (feature `ros2`): a rosbag2 (MCAP or sqlite3) and a topic map
//! ([`BagMap`]) give a SPEC §8 [`Log`] on one clock. `docs/ros2.md` is the user's page.
//!
//! - [`cdr`]: CDR decoding of the message types read (ours);
//! - [`reader`]: the bag's topics and serialized messages (the `mcap` and `rusqlite` crates);
//! - [`align`]: the topics' stamps, gaps and rates, and the resampling onto the log's grid.
//!
//! Time: a message's time is its header stamp (`WrenchStamped`, `PoseStamped`, `Imu`), or the
//! bag's receive time for a message without a header (`Float64MultiArray`, `String`). Stamps
//! stay integer nanoseconds since the epoch until the log's `t` is made relative to its first
//! sample.

pub mod align;
pub mod cdr;
pub mod map;
pub mod reader;

pub use align::{ImportReport, TopicReport};
pub use map::{BagMap, MapError};
pub use reader::{Bag, BagError, Storage, read_bag};

use crate::log::Log;

/// Why a bag could not be imported. Every variant names the topic (and its map key) where it
/// concerns one.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The map cannot be used.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The bag cannot be read.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// A mapped topic is not in the bag.
    #[error("topic {topic} ({key} in the map) is not in the bag; the bag has: {available}")]
    MissingTopic {
        key: String,
        topic: String,
        available: String,
    },
    /// A mapped topic has another message type than its role needs.
    #[error("topic {topic} ({key} in the map) has type {found}; {key} needs {expected}")]
    WrongType {
        key: String,
        topic: String,
        found: String,
        expected: String,
    },
    /// A mapped topic is not CDR-serialized.
    #[error("topic {topic} ({key} in the map) is serialized as `{found}`; only cdr is read")]
    Serialization {
        key: String,
        topic: String,
        found: String,
    },
    /// A mapped topic has no message.
    #[error("topic {topic} ({key} in the map) has no message")]
    NoMessages { key: String, topic: String },
    /// A message does not decode as its type.
    #[error("topic {topic}, message {index} (received at {receive_ns} ns): {source}")]
    Decode {
        topic: String,
        /// Message number in the topic, from 1, in the bag's order.
        index: usize,
        receive_ns: i64,
        #[source]
        source: cdr::CdrError,
    },
    /// A message decodes but its content cannot be used.
    #[error("topic {topic}, message {index} (stamp {stamp_ns} ns): {reason}")]
    Value {
        topic: String,
        /// Message number in the topic, from 1, in the bag's order.
        index: usize,
        stamp_ns: i64,
        reason: String,
    },
    /// The topics, their gaps or rates do not give a log (no common span, a gap or a rate past
    /// the limit).
    #[error("{0}")]
    Alignment(String),
    /// The log built is not a valid log (should not happen; reported rather than written).
    #[error("imported log: {0}")]
    Log(#[from] crate::log::LogError),
}

/// A bag on the log's grid.
#[derive(Clone, Debug)]
pub struct Imported {
    /// The log: `t` from 0 at the first sample.
    pub log: Log,
    /// Epoch time of the log's first sample (`t = 0`), ns.
    pub start_epoch_ns: i64,
    /// The bag's storage files and storage.
    pub files: Vec<std::path::PathBuf>,
    pub storage: Storage,
    /// What was found on the way: per topic its messages, rate, gaps, and the grid.
    pub report: ImportReport,
}

/// Imports the bag at `path` (an `.mcap` file, a `.db3` file, or a bag directory with its
/// `metadata.yaml`) with the topic map `map`: decodes the mapped topics and resamples them onto
/// the grid of `map.sample_period_s` (see [`align`]).
pub fn import_bag(path: &std::path::Path, map: &BagMap) -> Result<Imported, ImportError> {
    let topics = map.topics();
    let wanted: Vec<&str> = topics.iter().map(|(_, t)| *t).collect();
    let bag = read_bag(path, &wanted)?;
    let (log, start_epoch_ns, report) = align::align(&bag, map)?;
    Ok(Imported {
        log,
        start_epoch_ns,
        files: bag.files,
        storage: bag.storage,
        report,
    })
}
