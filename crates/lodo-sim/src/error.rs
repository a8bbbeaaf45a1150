use std::path::PathBuf;

/// Everything that can go wrong in `lodo-sim`.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing KITTI files failed.
    #[error(transparent)]
    Kitti(#[from] lodo_kitti::KittiError),
    /// Writing a scan with per-point time (`SimConfig::point_time_pcd`) failed.
    #[error(transparent)]
    PointCloud(#[from] lodo_pointcloud::PointCloudError),
    /// A sensor name that is neither built in nor a `.json` file.
    #[error("unknown sensor `{name}` (built in: {known}; or give a path to a sensor .json file)")]
    UnknownSensor {
        /// What was asked for.
        name: String,
        /// The built-in names.
        known: String,
    },
    /// A sensor description that does not parse or has unusable numbers.
    #[error("sensor {origin}: {message}")]
    BadSensor {
        /// Where it came from.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// A configuration value outside its range.
    #[error("bad simulation setting: {0}")]
    BadConfig(String),
    /// A scan rate outside what the simulator makes (5–20 Hz).
    #[error("scan rate {hz} Hz outside 5–20 Hz")]
    BadScanRate {
        /// The rate asked for (1 / frame period).
        hz: f64,
    },
    /// A frame-drop probability outside [0, 1).
    #[error("{what} {value} outside [0, 1)")]
    BadDropRate {
        /// Which probability (`drop rate`, `burst probability`).
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// The output sequence exists and overwriting was not allowed.
    #[error("{}: exists and is not empty (allow overwriting to replace it)", path.display())]
    OutputExists {
        /// The folder.
        path: PathBuf,
    },
    /// The generator produced no geometry (should not happen; reported rather than rendered).
    #[error("the world generator produced no geometry")]
    EmptyWorld,
}
