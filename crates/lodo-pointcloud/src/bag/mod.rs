//! Bags as robots record them, with `sensor_msgs/PointCloud2` messages on one topic:
//!
//! | [`BagFormat`] | what | read with |
//! |---|---|---|
//! | `Ros1` | a ROS 1 `.bag` (format 2.0; chunks uncompressed, bz2 or lz4) | records parsed here ([`stream`]), `bzip2`, `lz4` |
//! | `Mcap` | an `.mcap` file (ROS 2's MCAP storage; CDR or ROS 1 messages) | the `mcap` crate's sans-io reader |
//! | `Ros2Sqlite` | a ROS 2 `.db3` file (rosbag2's SQLite storage, Humble's default) | `rusqlite` (SQLite built in) |
//! | `Ros2Folder` | a ROS 2 bag folder: `metadata.yaml` and its split files, `.db3` or `.mcap`, in its order | `serde_yaml_ng`, then the above |
//!
//! **Streamed.** Opening a bag reads it once, keeping each message's stamp and nothing else (the first 64 bytes
//! of each point-cloud message, for its `header.stamp`); [`Bag::read`] then reads the file again, forward, and
//! decodes the message asked for. Reading the messages in order (as `lodo odometry` does, one scan ahead) reads
//! the file once more in all; memory holds one message, one ROS 1 chunk or one MCAP chunk at a time, never the
//! bag. Going back restarts the read from the start.
//!
//! **Bags cut short** — by a crash, a full disk or a copy that stopped — have no index or summary, and their
//! last record is incomplete. They are read up to the last complete message: in the chunk the file ends in, as
//! far as its compression decompresses block by block (none, lz4 and zstd do; a bz2 chunk is one 900 kB block);
//! [`Bag::truncation`] says how many point clouds were read and where the file stopped. A bag with no complete
//! point-cloud message is an error.
//!
//! **Time.** A message's time is its `header.stamp` (the sensor's acquisition time), or the time the bag logged
//! it when the stamp is zero. Stamps must strictly increase on the topic read ([`PointCloudError::Timestamps`]).
//!
//! Records are read with length limits (MCAP: 64× the file size, at most 1 GiB, chunk CRCs checked before a
//! chunk is decompressed; ROS 1: headers up to 1 MiB, chunks up to 1 GiB and never past the file's end), so a
//! corrupt length is an error, not an allocation of that size.

mod metadata;
pub(crate) mod msg;
pub mod stream;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub use msg::{Serialization, decode_point_cloud2, decode_point_cloud2_as};
pub use stream::{POINT_CLOUD2, ROS1_POINT_CLOUD2};

use crate::cloud::Cloud;
use crate::{PointCloudError, Result};
use stream::{Bytes, Fault, McapStream, MessageStream, Next, RawMessage, Ros1Stream, SqliteStream};

/// The kinds of bag lodo reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BagFormat {
    /// A ROS 1 `.bag` file.
    Ros1,
    /// An `.mcap` file.
    Mcap,
    /// A ROS 2 SQLite `.db3` file.
    Ros2Sqlite,
    /// A ROS 2 bag folder (`metadata.yaml` and split files).
    Ros2Folder,
}

impl BagFormat {
    /// The format of a bag file by its extension (`.bag`, `.mcap`, `.db3`; case-insensitive).
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "bag" => Some(Self::Ros1),
            "mcap" => Some(Self::Mcap),
            "db3" => Some(Self::Ros2Sqlite),
            _ => None,
        }
    }
    /// For messages: "ROS 1 bag", "MCAP bag" ….
    pub fn describe(self) -> &'static str {
        match self {
            Self::Ros1 => "ROS 1 bag",
            Self::Mcap => "MCAP bag",
            Self::Ros2Sqlite => "ROS 2 SQLite bag",
            Self::Ros2Folder => "ROS 2 bag folder",
        }
    }
}

/// One file of a bag.
#[derive(Debug, Clone)]
struct Part {
    path: PathBuf,
    bytes: Bytes,
    format: BagFormat,
}

impl Part {
    fn stream(&self, header_only: bool) -> std::result::Result<Box<dyn MessageStream>, Fault> {
        Ok(match self.format {
            BagFormat::Ros1 => Box::new(Ros1Stream::open(&self.path, &self.bytes, header_only)?),
            BagFormat::Mcap => Box::new(McapStream::open(&self.path, &self.bytes, header_only)?),
            BagFormat::Ros2Sqlite | BagFormat::Ros2Folder => {
                Box::new(SqliteStream::open(&self.path, header_only)?)
            }
        })
    }
}

/// Where a bag cut short stopped being read.
#[derive(Debug, Clone, PartialEq)]
pub struct Truncation {
    /// The file that stopped (a split folder's part).
    pub file: PathBuf,
    /// Point clouds read on the topic, all before the stop.
    pub messages_read: usize,
    /// The byte offset of the first record that did not read, where the format has one.
    pub at_byte: Option<u64>,
    /// Its size in bytes.
    pub file_bytes: Option<u64>,
    /// What did not read.
    pub reason: String,
}

impl std::fmt::Display for Truncation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} is cut short or corrupt", self.file.display())?;
        match (self.at_byte, self.file_bytes) {
            (Some(at), Some(len)) => write!(f, " at byte {at} of {len}")?,
            (Some(at), None) => write!(f, " at byte {at}")?,
            _ => {}
        }
        write!(f, ": read {} point clouds, up to the last complete one ({})", self.messages_read, self.reason)
    }
}

/// The point-cloud messages of one topic of a bag, streamed from its files ([module docs](self)).
pub struct Bag {
    path: PathBuf,
    format: BagFormat,
    topic: String,
    parts: Vec<Part>,
    stamps_s: Vec<f64>,
    truncation: Option<Truncation>,
    notes: Vec<String>,
    cursor: Mutex<Option<Cursor>>,
}

impl std::fmt::Debug for Bag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bag")
            .field("path", &self.path)
            .field("format", &self.format)
            .field("topic", &self.topic)
            .field("messages", &self.stamps_s.len())
            .field("truncation", &self.truncation)
            .finish_non_exhaustive()
    }
}

/// A forward read of the bag: the stream of part `part`, which yields message `next` of the topic next.
struct Cursor {
    part: usize,
    stream: Box<dyn MessageStream>,
    next: usize,
}

/// Per point-cloud topic while a bag is indexed: its name and stamps.
struct TopicIndex {
    topic: Arc<str>,
    stamps_s: Vec<f64>,
}

impl Bag {
    /// Open a bag — a `.bag`, `.mcap` or `.db3` file, or a ROS 2 bag folder — and index the messages of
    /// `topic`, or of its only point-cloud topic when `topic` is `None`.
    pub fn open(path: &Path, topic: Option<&str>) -> Result<Self> {
        if path.is_dir() {
            let metadata::FolderParts { files, notes } = metadata::folder_parts(path)?;
            let parts = files
                .into_iter()
                .map(|(file, format)| Part { bytes: Bytes::File(file.clone()), path: file, format })
                .collect();
            return Self::index(path, BagFormat::Ros2Folder, parts, notes, topic);
        }
        let format = BagFormat::from_path(path)
            .ok_or_else(|| PointCloudError::NotASource { path: path.to_path_buf() })?;
        let part = Part { path: path.to_path_buf(), bytes: Bytes::File(path.to_path_buf()), format };
        Self::index(path, format, vec![part], Vec::new(), topic)
    }

    /// [`Bag::open`] on the bytes of an MCAP file held in memory (`path` names it in errors).
    pub fn from_bytes(bytes: &[u8], path: &Path, topic: Option<&str>) -> Result<Self> {
        let part =
            Part { path: path.to_path_buf(), bytes: Bytes::Memory(bytes.into()), format: BagFormat::Mcap };
        Self::index(path, BagFormat::Mcap, vec![part], Vec::new(), topic)
    }

    /// Read the bag once for the stamps of its point-cloud topics and choose the topic.
    fn index(
        path: &Path,
        format: BagFormat,
        parts: Vec<Part>,
        notes: Vec<String>,
        topic: Option<&str>,
    ) -> Result<Self> {
        let mut all_topics: Vec<Arc<str>> = Vec::new();
        // Every point-cloud topic seen, for the error when `topic` is none of them.
        let mut cloud_topics: Vec<Arc<str>> = Vec::new();
        let mut clouds: Vec<TopicIndex> = Vec::new();
        let mut stop: Option<(Fault, PathBuf, Option<u64>)> = None;
        'parts: for part in &parts {
            let file_bytes = std::fs::metadata(&part.path).ok().map(|m| m.len()).or(match &part.bytes {
                Bytes::Memory(b) => Some(b.len() as u64),
                Bytes::File(_) => None,
            });
            let mut stream = match part.stream(true) {
                Ok(s) => s,
                Err(fault) => {
                    stop = Some((fault, part.path.clone(), file_bytes));
                    break;
                }
            };
            loop {
                let message = match stream.next_message() {
                    Ok(Next::Message(m)) => m,
                    Ok(Next::Pending) => continue,
                    Ok(Next::End) => break,
                    Err(fault) => {
                        stop = Some((fault, part.path.clone(), file_bytes));
                        break 'parts;
                    }
                };
                if !all_topics.contains(&message.topic) {
                    all_topics.push(Arc::clone(&message.topic));
                }
                if message.cloud.is_none() {
                    continue;
                }
                if !cloud_topics.contains(&message.topic) {
                    cloud_topics.push(Arc::clone(&message.topic));
                }
                if topic.is_some_and(|t| t != &*message.topic) {
                    continue;
                }
                let slot = match clouds.iter().position(|c| c.topic == message.topic) {
                    Some(k) => k,
                    None => {
                        clouds.push(TopicIndex { topic: Arc::clone(&message.topic), stamps_s: Vec::new() });
                        clouds.len() - 1
                    }
                };
                let entry = &mut clouds[slot];
                let stamp_s = message_stamp_s(&message, path, entry.stamps_s.len())?;
                if let Some(&prev_s) = entry.stamps_s.last()
                    && stamp_s <= prev_s
                {
                    return Err(PointCloudError::Timestamps {
                        path: path.to_path_buf(),
                        topic: message.topic.to_string(),
                        index: entry.stamps_s.len(),
                        stamp_s,
                        prev_s,
                    });
                }
                entry.stamps_s.push(stamp_s);
            }
        }
        let chosen = match (clouds.len(), topic) {
            (1, _) => Some(clouds.remove(0)),
            _ => None,
        };
        let Some(chosen) = chosen else {
            // Nothing usable: a fault that stopped the read before any point cloud explains it best.
            if let Some((fault, ..)) = stop
                && clouds.is_empty()
            {
                return Err(fault.error);
            }
            return Err(match topic {
                Some(t) => PointCloudError::NoSuchTopic {
                    path: path.to_path_buf(),
                    topic: t.to_string(),
                    available: topic_list(&cloud_topics),
                },
                None if clouds.is_empty() => PointCloudError::NoPointClouds {
                    path: path.to_path_buf(),
                    topics: topic_list(&all_topics),
                },
                None => PointCloudError::AmbiguousTopic {
                    path: path.to_path_buf(),
                    topics: clouds.iter().map(|c| &*c.topic).collect::<Vec<_>>().join(", "),
                },
            });
        };
        let truncation = stop.map(|(fault, file, file_bytes)| Truncation {
            file,
            messages_read: chosen.stamps_s.len(),
            at_byte: fault.at_byte,
            file_bytes,
            reason: fault.error.to_string(),
        });
        Ok(Self {
            path: path.to_path_buf(),
            format,
            topic: chosen.topic.to_string(),
            parts,
            stamps_s: chosen.stamps_s,
            truncation,
            notes,
            cursor: Mutex::new(None),
        })
    }

    /// The bag's format.
    pub fn format(&self) -> BagFormat {
        self.format
    }
    /// The topic read.
    pub fn topic(&self) -> &str {
        &self.topic
    }
    /// Number of messages.
    pub fn len(&self) -> usize {
        self.stamps_s.len()
    }
    /// True when there are no messages (never for an opened bag).
    pub fn is_empty(&self) -> bool {
        self.stamps_s.is_empty()
    }
    /// The messages' timestamps in seconds, strictly increasing.
    pub fn stamps_s(&self) -> &[f64] {
        &self.stamps_s
    }
    /// Where a bag cut short stopped ([module docs](self)); `None` for a whole bag.
    pub fn truncation(&self) -> Option<&Truncation> {
        self.truncation.as_ref()
    }
    /// What a user should know about how the bag was read (a folder without `metadata.yaml` …).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }
    /// The files read, in order (one, or a split folder's parts).
    pub fn files(&self) -> Vec<&Path> {
        self.parts.iter().map(|p| p.path.as_path()).collect()
    }

    /// Decode message `index` of the topic. Reads forward from the last message read (from the start when
    /// `index` is before it).
    pub fn read(&self, index: usize) -> Result<Cloud> {
        if index >= self.stamps_s.len() {
            return Err(PointCloudError::OutOfRange {
                path: self.path.clone(),
                index,
                len: self.stamps_s.len(),
            });
        }
        // A poisoned lock only means another read panicked; the cursor is then restarted.
        let mut guard = self.cursor.lock().unwrap_or_else(|p| p.into_inner());
        if guard.as_ref().is_none_or(|c| c.next > index) {
            *guard = None;
        }
        loop {
            let cursor = match guard.as_mut() {
                Some(c) => c,
                None => {
                    let stream = self.parts[0].stream(false).map_err(|f| f.error)?;
                    guard.insert(Cursor { part: 0, stream, next: 0 })
                }
            };
            let message = match cursor.stream.next_message() {
                Ok(Next::Message(m)) => m,
                Ok(Next::Pending) => continue,
                Ok(Next::End) => {
                    let part = cursor.part + 1;
                    let Some(next_part) = self.parts.get(part) else {
                        *guard = None;
                        return Err(self.vanished(index, "the bag ended"));
                    };
                    let stream = next_part.stream(false).map_err(|f| f.error)?;
                    let next = cursor.next;
                    *guard = Some(Cursor { part, stream, next });
                    continue;
                }
                Err(fault) => {
                    *guard = None;
                    return Err(fault.error);
                }
            };
            let Some(serialization) = message.cloud.filter(|_| *message.topic == *self.topic) else {
                continue;
            };
            let k = cursor.next;
            cursor.next += 1;
            if k == index {
                let mut cloud =
                    msg::decode_point_cloud2_as(message.data, serialization, &self.path, &self.topic, index)?;
                cloud.stamp_s = Some(self.stamps_s[index]);
                return Ok(cloud);
            }
        }
    }

    /// The error for a message indexed at open that the second read does not find (the file changed).
    fn vanished(&self, index: usize, what: &str) -> PointCloudError {
        PointCloudError::BadMessage {
            path: self.path.clone(),
            topic: self.topic.clone(),
            index,
            message: format!(
                "{what} before this message, which was there when the bag was opened (did the file change?)"
            ),
        }
    }
}

/// Topics for a message: comma-separated, or "none".
fn topic_list(topics: &[Arc<str>]) -> String {
    if topics.is_empty() { "none".into() } else { topics.iter().map(|t| &**t).collect::<Vec<_>>().join(", ") }
}

/// The time of a point-cloud message: its `header.stamp`, or the bag's log time when the stamp is zero.
fn message_stamp_s(message: &RawMessage<'_>, path: &Path, index: usize) -> Result<f64> {
    let serialization = message.cloud.unwrap_or(Serialization::Cdr);
    let stamp =
        msg::header_stamp_s(message.data, serialization).map_err(|m| PointCloudError::BadMessage {
            path: path.to_path_buf(),
            topic: message.topic.to_string(),
            index,
            message: m,
        })?;
    Ok(stamp.unwrap_or(message.log_time_ns as f64 * 1e-9))
}
