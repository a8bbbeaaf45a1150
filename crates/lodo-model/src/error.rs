use std::path::PathBuf;

/// Everything that can go wrong loading data, training, saving or loading a LodoNet model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The operating system refused a read or write.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An MKP dataset file that is not the documented format (missing tensor, wrong dtype or shape).
    #[error("{path}: not an MKP dataset file: {message}")]
    Dataset {
        /// The dataset file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No dataset file found for a sequence.
    #[error("no MKP dataset for sequence {sequence} in {dir} (looked for {tried})")]
    MissingSequence {
        /// The sequence id.
        sequence: String,
        /// The cache folder.
        dir: PathBuf,
        /// The file names tried.
        tried: String,
    },
    /// A checkpoint that cannot be used: unreadable, missing tensors, or shapes that do not match its config.
    #[error("{path}: bad checkpoint: {message}")]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A configuration that is invalid or does not parse.
    #[error("config: {0}")]
    Config(String),
    /// Input rows of the wrong shape.
    #[error("bad input: {0}")]
    Input(String),
    /// Too few real MKP rows in a pair to estimate a motion.
    #[error("only {got} usable MKPs in the pair, need at least {need}")]
    TooFewMkps {
        /// Real rows found.
        got: usize,
        /// Minimum required.
        need: usize,
    },
    /// The run folder was made with a different configuration than the one asked for.
    #[error(
        "{path}: run folder holds a different configuration ({message}); use a new --out or the same config"
    )]
    ResumeMismatch {
        /// The run folder.
        path: PathBuf,
        /// The first difference found.
        message: String,
    },
    /// An error from libtorch.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// An error from the front end that produces MKPs.
    #[error("front end: {0}")]
    FrontEnd(String),
    /// An error writing through lodo-kitti (atomic writes).
    #[error(transparent)]
    Kitti(#[from] lodo_kitti::KittiError),
}

impl ModelError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), source }
    }
    pub(crate) fn dataset(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Dataset { path: path.into(), message: message.into() }
    }
    pub(crate) fn checkpoint(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Checkpoint { path: path.into(), message: message.into() }
    }
}
