//! KITTI odometry dataset I/O for lodo.
//!
//! Reads and writes the layout of the KITTI odometry benchmark:
//!
//! ```text
//! ROOT/sequences/XX/velodyne/NNNNNN.bin   float32 x, y, z, reflectance per point (LiDAR frame)
//! ROOT/sequences/XX/labels/NNNNNN.label   optional, SemanticKITTI: u32 per point (class | instance << 16)
//! ROOT/sequences/XX/calib.txt             P0..P3 (optional) and Tr (LiDAR -> left camera), 3x4 row-major
//! ROOT/sequences/XX/times.txt             seconds since the sequence start, one per scan
//! ROOT/poses/XX.txt                       optional ground truth: 3x4 row-major camera pose per scan
//! ```
//!
//! Poses in KITTI files are camera-frame (`cam0_from_cam_i`); everything inside lodo is LiDAR-frame. The
//! conversion happens once, here: `T_lidar = Tr⁻¹ · T_cam · Tr` ([`lidar_poses_from_cam`]), and back for output
//! ([`cam_poses_from_lidar`]).
//!
//! Non-finite points in a `.bin` are dropped and counted ([`Scan::dropped_non_finite`]), never passed on: a real
//! sensor driver can emit them, and one bad point should not discard a scan.
//!
//! Every error is a [`KittiError`] naming the file (and line, where there is one). Nothing here panics on input.
//!
//! The KITTI odometry metrics are not here: they are the `lodo-metrics` crate (poses in, figures out). [`metrics`]
//! re-exports it under its old path, for code written before the split; new code uses `lodo_metrics` directly.
//!
//! Architecture invariant: this crate depends on no other lodo crate but `lodo-metrics` (for that re-export
//! only), and on neither OpenCV nor libtorch.

mod calib;
mod error;
mod fsutil;
mod poses;
mod scan;
mod sequence;
pub mod testdata;

/// The KITTI odometry metrics, moved to the `lodo-metrics` crate; this is its old path.
pub use lodo_metrics as metrics;

pub use calib::{Calibration, read_calibration};
pub use error::KittiError;
pub use fsutil::write_atomic;
pub use poses::{
    cam_poses_from_lidar, check_rotation, format_pose_line, lidar_poses_from_cam, next_from_prev,
    poses_from_motions, read_poses, write_poses,
};
pub use scan::{
    KITTI_VERTICAL_OFFSET_DEG, Scan, read_labels, read_scan, read_scan_into, write_labels, write_scan,
};
pub use sequence::{Sequence, list_sequences};

/// Result alias for this crate.
pub type Result<T, E = KittiError> = std::result::Result<T, E>;
