use std::path::PathBuf;

use lodo_kitti::KittiError;
use lodo_metrics::MetricsError;

/// Everything that can go wrong evaluating trajectories and writing a report.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Computing a metric on bad poses (the message names the pose).
    #[error("sequence {sequence}, {method}: {source}")]
    Metrics {
        /// Sequence name.
        sequence: String,
        /// Method label ("ground truth" when the problem is there).
        method: String,
        /// The underlying error.
        source: MetricsError,
    },
    /// A pose file that could not be read.
    #[error("{source}")]
    Read {
        /// The underlying error (it names the file and line).
        #[from]
        source: KittiError,
    },
    /// Inputs that do not fit together (labels, file counts, missing result files).
    #[error("{0}")]
    Input(String),
    /// Writing a report file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// No usable font for the plot labels (plotters' `ttf` feature asks fontconfig for a sans-serif font).
    #[error(
        "no font for plot labels ({message}); install a TrueType font known to fontconfig, e.g. Debian's \
         `fonts-dejavu-core` (then `fc-list` lists it), or run without plots"
    )]
    NoFont {
        /// What the font lookup said.
        message: String,
    },
    /// Drawing or encoding a plot failed.
    #[error("plot {path}: {message}")]
    Plot {
        /// The plot file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}
