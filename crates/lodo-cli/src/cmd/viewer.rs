//! `lodo odometry --rerun run.rrd`: a recording of the run for the [Rerun](https://rerun.io) viewer
//! (`rerun run.rrd`), made by the `lodo-rerun` crate, whose SDK this crate's `rerun` cargo feature turns on (off
//! by default: the SDK is a large dependency). What the recording holds: `lodo_rerun`'s docs and docs/viewer.md.
//! Without the feature, [`Recording::create`] refuses with the command that builds it.

use std::path::Path;

use anyhow::Result;
use nalgebra::Isometry3;

pub use lodo_rerun::{MkpSegment, PairEvent, Recording};

/// Default of `--rerun-scan-points`: enough to see the scene, small enough for a long drive (about 140 KB per
/// scan in the recording).
pub const DEFAULT_SCAN_POINTS: usize = 8_192;

/// An MKP counts as carried onto its match by the pair's motion within this distance (RANSAC's default inlier
/// threshold), metres.
pub const MKP_FIT_M: f32 = 0.3;

/// Check `--rerun PATH` before the run starts: an `.rrd` file.
pub fn check_path(path: &Path) -> Result<()> {
    if path.extension().and_then(|e| e.to_str()) != Some("rrd") {
        anyhow::bail!("--rerun {}: name the recording with the .rrd extension", path.display());
    }
    Ok(())
}

/// A pair's MKP rows drawn at the earlier scan's pose, each marked by whether the pair's motion carries the
/// keypoint onto its match within [`MKP_FIT_M`].
pub fn mkp_segments(
    rows: &[[f32; 6]],
    world_from_prev: &Isometry3<f64>,
    next_from_prev: &Isometry3<f64>,
) -> Vec<MkpSegment> {
    lodo_rerun::mkp_segments(rows, world_from_prev, |r| lodo_mkp::residual_m(r, next_from_prev) < MKP_FIT_M)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn an_mkp_fits_when_the_motion_carries_it_onto_its_match() {
        // The sensor moves 1 m forward: a wall point 10 m ahead is 9 m ahead in the next scan.
        let next_from_prev =
            Isometry3::from_parts(Translation3::new(-1.0, 0.0, 0.0), UnitQuaternion::identity());
        let world_from_prev =
            Isometry3::from_parts(Translation3::new(5.0, 0.0, 0.0), UnitQuaternion::identity());
        let rows = [[10.0, 0.0, 0.0, 9.0, 0.0, 0.0], [10.0, 0.0, 0.0, 10.0, 2.0, 0.0]];
        let segments = mkp_segments(&rows, &world_from_prev, &next_from_prev);
        assert_eq!(segments[0], MkpSegment { ends: [[15.0, 0.0, 0.0], [14.0, 0.0, 0.0]], fits: true });
        assert!(!segments[1].fits, "a match 2.2 m off the motion does not fit");
    }

    #[test]
    fn the_recording_is_an_rrd_file() {
        assert!(check_path(Path::new("run.rrd")).is_ok());
        assert!(check_path(Path::new("run.ply")).is_err());
    }
}
