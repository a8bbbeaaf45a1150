use std::path::PathBuf;

/// Everything that can go wrong reading or writing a KITTI-layout dataset. Each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum KittiError {
    /// The operating system refused a read or write.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A `.bin` scan whose length is not a whole number of 16-byte points.
    #[error(
        "{path}: {len_bytes} bytes is not a multiple of 16 (float32 x, y, z, reflectance per point): truncated or not a KITTI scan"
    )]
    ScanSize {
        /// The scan file.
        path: PathBuf,
        /// Its length.
        len_bytes: u64,
    },
    /// A `.label` file whose length is not a whole number of u32 labels, or does not match its scan.
    #[error("{path}: {message}")]
    Labels {
        /// The label file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A text line that does not parse.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The text file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// `calib.txt` without the LiDAR-to-camera transform.
    #[error(
        "{path}: no `Tr:` line (LiDAR-to-camera transform); lodo needs it to convert KITTI camera-frame poses to the LiDAR frame"
    )]
    MissingTr {
        /// The calibration file.
        path: PathBuf,
    },
    /// A rotation block that is not a proper rotation.
    #[error("{path}:{line}: rotation is not orthonormal (|RᵀR − I| = {deviation:.2e}, det = {det:.6})")]
    NotOrthonormal {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Frobenius norm of RᵀR − I.
        deviation: f64,
        /// Determinant of R.
        det: f64,
    },
    /// Scans not numbered 000000, 000001, … without gaps.
    #[error("{dir}: frame numbering has a gap: expected {expected:06}.bin, found {found}")]
    FrameGap {
        /// The velodyne folder.
        dir: PathBuf,
        /// The frame number expected next.
        expected: usize,
        /// The file name found instead.
        found: String,
    },
    /// A file with a different number of entries than there are scans.
    #[error("{path}: {found} {what} for {expected} scans")]
    CountMismatch {
        /// The file.
        path: PathBuf,
        /// What is counted ("poses", "timestamps").
        what: &'static str,
        /// Entries in the file.
        found: usize,
        /// Scans in the sequence.
        expected: usize,
    },
    /// A sequence folder without scans.
    #[error("{dir}: no scans (NNNNNN.bin) in this folder")]
    EmptySequence {
        /// The velodyne folder.
        dir: PathBuf,
    },
    /// A frame index past the end of the sequence.
    #[error("sequence {sequence}: frame {index} requested, but it has {len} scans")]
    FrameOutOfRange {
        /// The sequence id.
        sequence: String,
        /// The requested frame.
        index: usize,
        /// Number of scans.
        len: usize,
    },
}

impl KittiError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
    pub(crate) fn parse(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        Self::Parse { path: path.into(), line, message: message.into() }
    }
}
