use std::path::PathBuf;

use crate::Method;

/// Everything that can go wrong in [`crate::Odometry`]: bad input (refused before any state changes), a bad
/// configuration, or an error of the stage crates (their own message, unchanged).
#[derive(Debug, thiserror::Error)]
pub enum LodoError {
    /// A scan without points (with [`crate::EmptyScans::Refuse`], the default).
    #[error("scan {frame}: no points")]
    EmptyScan {
        /// Index of the scan in the stream (0 = the first pushed).
        frame: usize,
    },
    /// A point with a NaN or infinite coordinate or intensity.
    #[error("scan {frame}: point {index} is not finite ({point:?})")]
    NonFinitePoint {
        /// Index of the scan in the stream.
        frame: usize,
        /// Index of the point in the scan.
        index: usize,
        /// The point `[x, y, z, intensity]`.
        point: [f32; 4],
    },
    /// A timestamp that is not finite or not after the previous scan's.
    #[error("scan {frame}: timestamp {stamp_s} s is {}", match prev_stamp_s {
        Some(prev) => format!("not after the previous scan's ({prev} s)"),
        None => "not finite".to_string(),
    })]
    BadTimestamp {
        /// Index of the scan in the stream.
        frame: usize,
        /// The timestamp given, seconds.
        stamp_s: f64,
        /// The previous scan's timestamp, when the problem is the order (`None`: not finite).
        prev_stamp_s: Option<f64>,
    },
    /// Per-point times ([`crate::Odometry::push_with_point_times`]) that are not one finite time per point.
    #[error("scan {frame}: {times} point times for {points} points (or a time that is not finite)")]
    BadPointTimes {
        /// Index of the scan in the stream.
        frame: usize,
        /// Points in the scan.
        points: usize,
        /// Times given.
        times: usize,
    },
    /// A method name that is not one of [`Method::ALL`]'s.
    #[error(
        "unknown method {0:?} (one of mkp-ransac, linearized, icp-po2po, icp-po2pl, gicp, hybrid, lodonet, lodonet-kabsch, cv-prior)"
    )]
    UnknownMethod(String),
    /// A configuration value out of its domain, or missing for the method.
    #[error("{method}: {message}")]
    InvalidConfig {
        /// The method being set up.
        method: Method,
        /// What is wrong.
        message: String,
    },
    /// The MKP front end refused its configuration.
    #[error("setting up the MKP front end")]
    FrontEndSetup(#[source] lodo_mkp::MkpError),
    /// The model folder could not be loaded.
    #[error("loading the model in {}", dir.display())]
    LoadModel {
        /// The run folder.
        dir: PathBuf,
        /// Why.
        #[source]
        source: lodo_model::ModelError,
    },
    /// The model embedded in this crate could not be loaded.
    #[error("loading the shipped model")]
    LoadShippedModel(#[source] lodo_model::ModelError),
    /// A replayed MKP cache has fewer pairs than scans were pushed.
    #[error("the MKP cache has {pairs} pairs; pair {asked} asked for")]
    CacheExhausted {
        /// Pairs in the cache.
        pairs: usize,
        /// The pair asked for (0-based).
        asked: usize,
    },
    /// The MKP front end failed on a scan.
    #[error(transparent)]
    FrontEnd(#[from] lodo_mkp::MkpError),
    /// A registration solver refused its input (not a "no estimate", which falls back instead).
    #[error(transparent)]
    Register(#[from] lodo_register::RegisterError),
    /// The networks failed (not "too few MKPs", which falls back instead).
    #[error(transparent)]
    Model(#[from] lodo_model::ModelError),
}

/// `Result` with [`LodoError`].
pub type Result<T, E = LodoError> = std::result::Result<T, E>;
