use std::path::PathBuf;

/// Everything that can go wrong in the front end or with an MKP dataset file.
#[derive(Debug, thiserror::Error)]
pub enum MkpError {
    /// The range-image stage refused its input or config.
    #[error("range image: {0}")]
    Range(#[from] lodo_range::RangeError),
    /// The depth-completion stage failed.
    #[error("depth completion: {0}")]
    Depth(#[from] lodo_depth::DepthError),
    /// SIFT or matching failed.
    #[error("keypoints: {0}")]
    Keypoints(#[from] lodo_keypoints::KeypointError),
    /// Reading or writing a dataset file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A safetensors file that does not parse or lacks a tensor.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Arrays whose sizes do not fit together.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A config value out of its domain.
    #[error("invalid front-end config: {0}")]
    InvalidConfig(String),
}
