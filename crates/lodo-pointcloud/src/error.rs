use std::path::PathBuf;

/// Everything that can go wrong reading point clouds. Each variant names the file (and, inside a bag, the
/// message; inside a text file, the line where the parser reports one).
#[derive(Debug, thiserror::Error)]
pub enum PointCloudError {
    /// The operating system refused a read.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A KITTI `.bin` scan that cannot be read (truncated: not a whole number of 16-byte points).
    #[error(transparent)]
    Kitti(#[from] lodo_kitti::KittiError),
    /// A `.pcd` file that is truncated or corrupt, or whose header does not describe its data.
    #[error("{path}: PCD: {message}")]
    Pcd {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the header line, where the parser names one).
        message: String,
    },
    /// A `.ply` file that is truncated or corrupt, or has no `vertex` element.
    #[error("{path}: PLY: {message}")]
    Ply {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the line, where the parser names one).
        message: String,
    },
    /// An MCAP file that is truncated or corrupt.
    #[error("{path}: MCAP: {message}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A ROS 1 `.bag` that is not one, or is corrupt (one cut short is read up to its last complete chunk:
    /// [`crate::bag::Truncation`]).
    #[error("{path}: ROS 1 bag: {message}")]
    Ros1 {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A ROS 2 `.db3` that SQLite cannot read, or that is not a rosbag2 database.
    #[error("{path}: ROS 2 SQLite bag: {message}")]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// What is wrong (SQLite's message).
        message: String,
    },
    /// A ROS 2 bag folder whose `metadata.yaml` does not parse or names files that are not there.
    #[error("{path}: {message}")]
    BagMetadata {
        /// The `metadata.yaml`.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A `sensor_msgs/msg/PointCloud2` message that does not decode (CDR truncated, sizes that do not fit, a
    /// field outside the point).
    #[error("{path}: {topic} message {index}: PointCloud2: {message}")]
    BadMessage {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// 0-based index of the message on that topic.
        index: usize,
        /// What is wrong.
        message: String,
    },
    /// A bag without any `sensor_msgs/PointCloud2` topic.
    #[error("{path}: no sensor_msgs/PointCloud2 topic in this bag (topics: {topics})")]
    NoPointClouds {
        /// The bag.
        path: PathBuf,
        /// The topics it has, comma-separated.
        topics: String,
    },
    /// `--topic` names a topic that is not a point-cloud topic of the bag.
    #[error("{path}: no PointCloud2 topic {topic:?} (point-cloud topics: {available})")]
    NoSuchTopic {
        /// The bag.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The point-cloud topics there are, comma-separated.
        available: String,
    },
    /// More than one point-cloud topic and none chosen.
    #[error("{path}: {topics} are all PointCloud2 topics: choose one (--topic NAME)")]
    AmbiguousTopic {
        /// The bag.
        path: PathBuf,
        /// The point-cloud topics, comma-separated.
        topics: String,
    },
    /// A cloud without an `x`, `y` or `z` field (or with one of an unsupported type).
    #[error("{path}{at}: no usable `{field}` field (fields: {fields})")]
    MissingField {
        /// The file.
        path: PathBuf,
        /// Where in the file (empty for a whole file, ` message N` in a bag).
        at: String,
        /// The field that is missing.
        field: &'static str,
        /// The fields there are, comma-separated.
        fields: String,
    },
    /// A cloud with no finite point (none at all, or every one with a NaN / infinite coordinate).
    #[error("{path}{at}: empty cloud ({dropped_non_finite} non-finite points dropped, none left)")]
    EmptyCloud {
        /// The file.
        path: PathBuf,
        /// Where in the file (empty for a whole file, ` message N` in a bag).
        at: String,
        /// Points dropped for a non-finite coordinate.
        dropped_non_finite: usize,
    },
    /// Message timestamps that do not strictly increase (unsorted or duplicate).
    #[error(
        "{path}: {topic} message {index}: timestamp {stamp_s:.9} s is not after the previous message's {prev_s:.9} s (unsorted or duplicate timestamps)"
    )]
    Timestamps {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// 0-based index of the message on that topic.
        index: usize,
        /// Its timestamp.
        stamp_s: f64,
        /// The previous message's.
        prev_s: f64,
    },
    /// A folder without any scan file.
    #[error("{dir}: no point-cloud files (.bin, .pcd, .ply) in this folder")]
    NoScans {
        /// The folder.
        dir: PathBuf,
    },
    /// A folder with scan files of more than one format.
    #[error("{dir}: both .{first} and .{second} files: one format per folder")]
    MixedFormats {
        /// The folder.
        dir: PathBuf,
        /// One extension found.
        first: String,
        /// Another.
        second: String,
    },
    /// A path that is neither a folder of scans nor a bag.
    #[error(
        "{path}: not a folder of scans (.bin, .pcd, .ply) nor a bag (.bag, .db3, .mcap, or a ROS 2 bag folder)"
    )]
    NotASource {
        /// The path.
        path: PathBuf,
    },
    /// A cloud that cannot be written to this path (its extension names no format lodo writes).
    #[error("{path}: {message}")]
    Unwritable {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A frame index past the end of the source.
    #[error("{path}: frame {index} requested, but it has {len} clouds")]
    OutOfRange {
        /// The folder or bag.
        path: PathBuf,
        /// The requested frame.
        index: usize,
        /// Number of clouds.
        len: usize,
    },
}

impl PointCloudError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
}
