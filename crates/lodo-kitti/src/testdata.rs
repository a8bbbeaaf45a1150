//! Locating the real KITTI frames that tests use (`shared/data/kitti-mini`, kept outside the repository).

use std::path::PathBuf;

/// The kitti-mini folder: `$LODO_KITTI_MINI` when set, else the first `shared/data/kitti-mini` found beside the
/// current folder or one of its ancestors (a checkout sits next to `shared/`). `None` when it is absent: tests
/// that need it print why and skip.
pub fn kitti_mini_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("LODO_KITTI_MINI") {
        let dir = PathBuf::from(dir);
        return dir.join("sequences").is_dir().then_some(dir);
    }
    let start = std::env::current_dir().ok()?;
    start.ancestors().map(|a| a.join("shared/data/kitti-mini")).find(|d| d.join("sequences").is_dir())
}

/// Like [`kitti_mini_dir`], printing a skip notice when it is absent.
pub fn kitti_mini_or_skip(test: &str) -> Option<PathBuf> {
    let dir = kitti_mini_dir();
    if dir.is_none() {
        eprintln!(
            "SKIP {test}: kitti-mini not found (set LODO_KITTI_MINI or place shared/data/kitti-mini beside the checkout)"
        );
    }
    dir
}
