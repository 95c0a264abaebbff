//! Reading a rosbag2: its topics and their serialized messages, from an MCAP file, a sqlite3
//! (`.db3`) file, or a bag directory (its `metadata.yaml` names the storage files).

use std::path::{Path, PathBuf};

/// One serialized message and the time the recorder received it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawMessage {
    /// Receive time (the bag's own timestamp), ns since the epoch.
    pub receive_ns: i64,
    /// The CDR payload, encapsulation header included.
    pub data: Vec<u8>,
}

/// A topic of a bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BagTopic {
    /// Topic name, e.g. `/ft_sensor/wrench`.
    pub name: String,
    /// Message type, e.g. `geometry_msgs/msg/WrenchStamped`.
    pub type_name: String,
    /// Serialization format (`cdr` for ROS 2).
    pub serialization: String,
    /// Messages in the order the bag stores them (receive time), only for the topics asked for.
    pub messages: Vec<RawMessage>,
}

/// The storage of a bag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Storage {
    Mcap,
    Sqlite3,
}

impl Storage {
    /// The name rosbag2 gives it (`storage_identifier`).
    pub fn name(self) -> &'static str {
        match self {
            Storage::Mcap => "mcap",
            Storage::Sqlite3 => "sqlite3",
        }
    }
}

/// A bag's topics.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Bag {
    /// The storage files read, in order.
    pub files: Vec<PathBuf>,
    /// Their storage.
    pub storage: Storage,
    /// Every topic of the bag, in order of first appearance.
    pub topics: Vec<BagTopic>,
}

impl Bag {
    /// A topic by name.
    pub fn topic(&self, name: &str) -> Option<&BagTopic> {
        self.topics.iter().find(|t| t.name == name)
    }
}

/// A bag that cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct BagError {
    /// The file or directory.
    pub path: String,
    /// What is wrong, and what to do where there is something to do.
    pub reason: String,
}

fn bag_error(path: &Path, reason: impl Into<String>) -> BagError {
    BagError {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";
const ZSTD_MAGIC: &[u8] = b"\x28\xb5\x2f\xfd";

/// A storage file's content: on disk as it is, or decompressed in memory (a file-compressed
/// bag, `.mcap.zstd` or `.db3.zstd`).
enum Content {
    Disk,
    Memory(Vec<u8>),
}

/// What a file holds, from its first bytes.
fn sniff(head: &[u8]) -> Option<Storage> {
    if head.starts_with(MCAP_MAGIC) {
        Some(Storage::Mcap)
    } else if head.starts_with(SQLITE_MAGIC) {
        Some(Storage::Sqlite3)
    } else {
        None
    }
}

fn not_a_bag(path: &Path) -> BagError {
    bag_error(
        path,
        "neither an MCAP file nor a sqlite3 database, plain or zstd-compressed (a rosbag2 is an \
         .mcap file, a .db3 file, or the bag directory with its metadata.yaml)",
    )
}

/// Opens a storage file: its storage and its content (decompressed when it is zstd data).
fn load(path: &Path) -> Result<(Storage, Content), BagError> {
    use std::io::Read;
    let mut head = [0u8; 16];
    let mut file = std::fs::File::open(path).map_err(|e| bag_error(path, e.to_string()))?;
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) => return Err(bag_error(path, e.to_string())),
        }
    }
    let head = &head[..n];
    if head.starts_with(ZSTD_MAGIC) {
        let file = std::fs::File::open(path).map_err(|e| bag_error(path, e.to_string()))?;
        let bytes = zstd::decode_all(file).map_err(|e| {
            bag_error(
                path,
                format!("zstd-compressed, but does not decompress: {e}"),
            )
        })?;
        let storage = sniff(&bytes).ok_or_else(|| not_a_bag(path))?;
        return Ok((storage, Content::Memory(bytes)));
    }
    let storage = sniff(head).ok_or_else(|| not_a_bag(path))?;
    Ok((storage, Content::Disk))
}

/// Reads the bag at `path` (an `.mcap` file, a `.db3` file, either zstd-compressed, a bag
/// directory or its `metadata.yaml`), keeping the messages of the topics in `wanted` only.
pub fn read_bag(path: &Path, wanted: &[&str]) -> Result<Bag, BagError> {
    if !path.exists() {
        return Err(bag_error(path, "no such file or directory"));
    }
    let (files, declared, per_message) = match metadata_path(path) {
        Some(meta) => files_of_directory(&meta)?,
        None if path.is_dir() => (files_without_metadata(path)?, None, false),
        None => (vec![path.to_path_buf()], None, false),
    };
    let mut storage = declared;
    let mut topics: Vec<BagTopic> = Vec::new();
    for file in &files {
        let (found, content) = load(file)?;
        match storage {
            Some(s) if s != found => {
                return Err(bag_error(
                    file,
                    format!("a {} file in a {} bag", found.name(), s.name()),
                ));
            }
            _ => storage = Some(found),
        }
        match (found, content) {
            (Storage::Mcap, Content::Disk) => {
                let buf = std::fs::read(file).map_err(|e| bag_error(file, e.to_string()))?;
                read_mcap(file, &buf, wanted, &mut topics)?;
            }
            (Storage::Mcap, Content::Memory(buf)) => read_mcap(file, &buf, wanted, &mut topics)?,
            (Storage::Sqlite3, Content::Disk) => read_sqlite(file, file, wanted, &mut topics)?,
            (Storage::Sqlite3, Content::Memory(buf)) => {
                let temp = TempFile::write(file, &buf)?;
                read_sqlite(file, &temp.path, wanted, &mut topics)?;
            }
        }
    }
    if per_message {
        for t in &mut topics {
            for (i, m) in t.messages.iter_mut().enumerate() {
                m.data = zstd::decode_all(m.data.as_slice()).map_err(|e| {
                    bag_error(
                        path,
                        format!(
                            "topic {}, message {}: compression_mode message, but the message \
                             does not decompress as zstd: {e}",
                            t.name,
                            i + 1
                        ),
                    )
                })?;
            }
        }
    }
    Ok(Bag {
        files,
        storage: storage.expect("at least one file"),
        topics,
    })
}

/// A decompressed sqlite3 database in the temporary directory, removed when dropped.
struct TempFile {
    path: PathBuf,
}

impl TempFile {
    fn write(origin: &Path, bytes: &[u8]) -> Result<Self, BagError> {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let path = std::env::temp_dir().join(format!(
            "forcefuse-import-{}-{}.db3",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::write(&path, bytes).map_err(|e| {
            bag_error(
                origin,
                format!(
                    "cannot write the decompressed database to {}: {e}",
                    path.display()
                ),
            )
        })?;
        Ok(TempFile { path })
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The `metadata.yaml` that `path` is or contains, when there is one.
fn metadata_path(path: &Path) -> Option<PathBuf> {
    if path.is_dir() {
        let m = path.join("metadata.yaml");
        return m.is_file().then_some(m);
    }
    (path.file_name()? == "metadata.yaml").then(|| path.to_path_buf())
}

/// A bag directory without `metadata.yaml`: its `.mcap` or `.db3` files (plain or `.zstd`), in
/// name order.
fn files_without_metadata(dir: &Path) -> Result<Vec<PathBuf>, BagError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| bag_error(dir, e.to_string()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.to_string_lossy();
            [".mcap", ".db3", ".mcap.zstd", ".db3.zstd"]
                .iter()
                .any(|x| name.ends_with(x))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(bag_error(
            dir,
            "a directory with neither metadata.yaml nor an .mcap or .db3 file: not a rosbag2",
        ));
    }
    Ok(files)
}

/// The keys of `metadata.yaml` the import needs.
#[derive(Debug, Default, PartialEq, Eq)]
struct Metadata {
    storage_identifier: Option<String>,
    relative_file_paths: Vec<String>,
    compression_mode: Option<String>,
    compression_format: Option<String>,
}

/// A YAML scalar: unquoted, single- or double-quoted.
fn yaml_scalar(text: &str) -> String {
    let t = text.trim();
    let t = t.split(" #").next().unwrap_or(t).trim();
    if t.len() >= 2
        && ((t.starts_with('\'') && t.ends_with('\'')) || (t.starts_with('"') && t.ends_with('"')))
    {
        t[1..t.len() - 1].to_string()
    } else {
        t.to_string()
    }
}

/// Reads the few keys of `rosbag2_bagfile_information` the import needs: the storage, the
/// files (a block list, or a flow list `[a, b]`), the compression. Other keys are skipped.
fn parse_metadata(text: &str) -> Metadata {
    let mut meta = Metadata::default();
    let mut in_files: Option<usize> = None;
    for line in text.lines() {
        let indent = line.len() - line.trim_start().len();
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        if let Some(files_indent) = in_files {
            if let Some(item) = trimmed.strip_prefix("- ")
                && indent >= files_indent
            {
                meta.relative_file_paths.push(yaml_scalar(item));
                continue;
            }
            in_files = None;
        }
        let Some((key, value)) = trimmed.split_once(':') else {
            continue;
        };
        let value = value.trim();
        match key.trim() {
            "storage_identifier" => meta.storage_identifier = Some(yaml_scalar(value)),
            "compression_mode" => meta.compression_mode = Some(yaml_scalar(value)),
            "compression_format" => meta.compression_format = Some(yaml_scalar(value)),
            "relative_file_paths" => {
                if value.is_empty() {
                    in_files = Some(indent);
                } else if let Some(list) = value.strip_prefix('[').and_then(|v| v.strip_suffix(']'))
                {
                    meta.relative_file_paths = list
                        .split(',')
                        .map(yaml_scalar)
                        .filter(|s| !s.is_empty())
                        .collect();
                }
            }
            _ => {}
        }
    }
    meta
}

/// The storage files that a `metadata.yaml` names, its storage, and whether each message is
/// compressed (`compression_mode: message`).
fn files_of_directory(meta_path: &Path) -> Result<(Vec<PathBuf>, Option<Storage>, bool), BagError> {
    let text =
        std::fs::read_to_string(meta_path).map_err(|e| bag_error(meta_path, e.to_string()))?;
    let dir = meta_path.parent().unwrap_or(Path::new("."));
    let meta = parse_metadata(&text);
    let mode = meta
        .compression_mode
        .as_deref()
        .unwrap_or("")
        .to_ascii_lowercase();
    let format = meta
        .compression_format
        .as_deref()
        .unwrap_or("")
        .to_ascii_lowercase();
    let per_message = match mode.as_str() {
        "" | "none" => false,
        "file" | "message" if format == "zstd" => mode == "message",
        _ => {
            return Err(bag_error(
                meta_path,
                format!(
                    "compression_mode `{mode}` with compression_format `{format}`: only zstd \
                     compression (of files or of messages) is read; decompress the bag first \
                     (`ros2 bag decompress`)"
                ),
            ));
        }
    };
    let storage = match meta.storage_identifier.as_deref() {
        Some("mcap") => Storage::Mcap,
        Some("sqlite3") => Storage::Sqlite3,
        Some(other) => {
            return Err(bag_error(
                meta_path,
                format!("storage_identifier `{other}`: only mcap and sqlite3 are read"),
            ));
        }
        None => {
            return Err(bag_error(
                meta_path,
                "no storage_identifier: not a rosbag2 metadata.yaml",
            ));
        }
    };
    if meta.relative_file_paths.is_empty() {
        return Err(bag_error(
            meta_path,
            "relative_file_paths lists no file: not a rosbag2 metadata.yaml",
        ));
    }
    let mut files = Vec::new();
    for rel in &meta.relative_file_paths {
        let file = dir.join(rel);
        if !file.is_file() {
            return Err(bag_error(
                meta_path,
                format!(
                    "relative_file_paths names {rel}, which is not in {}",
                    dir.display()
                ),
            ));
        }
        files.push(file);
    }
    Ok((files, Some(storage), per_message))
}

/// The topic named `name` in `topics`, added (without messages) when new; a topic seen again
/// with another type or serialization is an error.
fn topic_entry<'t>(
    topics: &'t mut Vec<BagTopic>,
    file: &Path,
    name: &str,
    type_name: &str,
    serialization: &str,
) -> Result<&'t mut BagTopic, BagError> {
    let i = match topics.iter().position(|t| t.name == name) {
        Some(i) => {
            let t = &topics[i];
            if t.type_name != type_name || t.serialization != serialization {
                return Err(bag_error(
                    file,
                    format!(
                        "topic {name} has type {type_name} ({serialization}) here but {} ({}) \
                         before",
                        t.type_name, t.serialization
                    ),
                ));
            }
            i
        }
        None => {
            topics.push(BagTopic {
                name: name.to_string(),
                type_name: type_name.to_string(),
                serialization: serialization.to_string(),
                messages: Vec::new(),
            });
            topics.len() - 1
        }
    };
    Ok(&mut topics[i])
}

fn receive_time(file: &Path, topic: &str, t: u64) -> Result<i64, BagError> {
    i64::try_from(t).map_err(|_| {
        bag_error(
            file,
            format!("topic {topic}: receive time {t} ns is beyond the year 2262"),
        )
    })
}

fn read_mcap(
    file: &Path,
    buf: &[u8],
    wanted: &[&str],
    topics: &mut Vec<BagTopic>,
) -> Result<(), BagError> {
    // The summary lists every channel, also those without messages.
    if let Ok(Some(summary)) = mcap::Summary::read(buf) {
        let mut channels: Vec<_> = summary.channels.values().collect();
        channels.sort_by_key(|c| c.id);
        for c in channels {
            let type_name = c.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
            topic_entry(topics, file, &c.topic, type_name, &c.message_encoding)?;
        }
    }
    let stream = mcap::MessageStream::new(buf)
        .map_err(|e| bag_error(file, format!("not a readable MCAP file: {e}")))?;
    for (index, message) in stream.enumerate() {
        let message = message.map_err(|e| {
            bag_error(
                file,
                format!("MCAP record after message {index} is malformed: {e}"),
            )
        })?;
        let channel = &message.channel;
        let type_name = channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("");
        let entry = topic_entry(
            topics,
            file,
            &channel.topic,
            type_name,
            &channel.message_encoding,
        )?;
        if wanted.contains(&channel.topic.as_str()) {
            entry.messages.push(RawMessage {
                receive_ns: receive_time(file, &channel.topic, message.log_time)?,
                data: message.data.into_owned(),
            });
        }
    }
    Ok(())
}

/// Reads the database at `db_path` (`file` itself, or its decompressed copy).
fn read_sqlite(
    file: &Path,
    db_path: &Path,
    wanted: &[&str],
    topics: &mut Vec<BagTopic>,
) -> Result<(), BagError> {
    use rusqlite::{Connection, OpenFlags};
    let sql =
        |e: rusqlite::Error| bag_error(file, format!("not a readable rosbag2 sqlite3 file: {e}"));
    let db = Connection::open_with_flags(
        db_path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(sql)?;
    let mut ids: Vec<(i64, usize)> = Vec::new();
    {
        let mut stmt = db
            .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
            .map_err(sql)?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(sql)?;
        for row in rows {
            let (id, name, type_name, serialization) = row.map_err(sql)?;
            topic_entry(topics, file, &name, &type_name, &serialization)?;
            if wanted.contains(&name.as_str()) {
                let i = topics.iter().position(|t| t.name == name).expect("added");
                ids.push((id, i));
            }
        }
    }
    let mut stmt = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(sql)?;
    let rows = stmt
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, Vec<u8>>(2)?,
            ))
        })
        .map_err(sql)?;
    for row in rows {
        let (topic_id, receive_ns, data) = row.map_err(sql)?;
        if let Some(&(_, i)) = ids.iter().find(|(id, _)| *id == topic_id) {
            topics[i].messages.push(RawMessage { receive_ns, data });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_keys_are_read_from_block_and_flow_lists() {
        let text = "\
rosbag2_bagfile_information:
  version: 9
  storage_identifier: sqlite3
  relative_file_paths:
  - cal_0.db3
  - 'cal_1.db3'
  duration:
    nanoseconds: 12
  compression_format: ''
  compression_mode: ''
";
        let m = parse_metadata(text);
        assert_eq!(m.storage_identifier.as_deref(), Some("sqlite3"));
        assert_eq!(m.relative_file_paths, vec!["cal_0.db3", "cal_1.db3"]);
        assert_eq!(m.compression_mode.as_deref(), Some(""));
        let m = parse_metadata(
            "rosbag2_bagfile_information:\n  storage_identifier: \"mcap\"\n  \
             relative_file_paths: [a_0.mcap, \"a_1.mcap\"]\n  compression_mode: FILE\n",
        );
        assert_eq!(m.storage_identifier.as_deref(), Some("mcap"));
        assert_eq!(m.relative_file_paths, vec!["a_0.mcap", "a_1.mcap"]);
        assert_eq!(m.compression_mode.as_deref(), Some("FILE"));
    }
}
