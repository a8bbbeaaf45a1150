//! The MKP set of one frame pair and its conversion to fixed-size tensors and labels.

use nalgebra::{Isometry3, Point3};

/// Rows per pair in the network tensors and dataset files (the paper's 1000 MKPs per pair).
pub const ROWS_PER_PAIR: usize = 1000;

/// Default selection-label threshold: an MKP is an inlier ("good") when its ground-truth residual
/// `‖next_from_prev · p_i − p_{i+1}‖` is below 0.3 m. Rationale: at 10–40 m a range-image pixel spans 6–25 cm
/// horizontally and 8–30 cm vertically, and the nearest-point rule can move a keypoint's source point by about a pixel,
/// so correct matches have residuals up to ~0.2–0.3 m, while wrong matches are typically metres off.
pub const DEFAULT_RESIDUAL_THRESHOLD_M: f64 = 0.3;

/// Per-row information of an MKP besides its six coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MkpInfo {
    /// Keypoint coordinates in frame i's image: `[x (column), y (row)]`, OpenCV convention (pixel centres at integers).
    pub pixel_prev: [f32; 2],
    /// Keypoint coordinates in frame i+1's image.
    pub pixel_next: [f32; 2],
    /// Index of the source point in scan i.
    pub point_prev: u32,
    /// Index of the source point in scan i+1.
    pub point_next: u32,
    /// Euclidean SIFT descriptor distance.
    pub descriptor_distance: f32,
    /// Lowe ratio (best / second-best distance; lower is more distinctive).
    pub ratio: f32,
}

/// The matched keypoint pairs of one frame pair: `rows[k] = [x, y, z in LiDAR frame i, x, y, z in LiDAR frame i+1]`,
/// exact measured points, sorted by Lowe ratio (most distinctive first); `info[k]` describes row k.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mkps {
    /// `[x_i, y_i, z_i, x_{i+1}, y_{i+1}, z_{i+1}]`, metres.
    pub rows: Vec<[f32; 6]>,
    /// Per-row details, same order as `rows`.
    pub info: Vec<MkpInfo>,
}

impl Mkps {
    /// Number of MKPs.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True without MKPs.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The fixed-size tensor for the networks: `n_rows × 6` values (row-major) and a mask (1 = real MKP).
    ///
    /// More than `n_rows` MKPs: the first `n_rows` (lowest Lowe ratio) are kept. Fewer: the real rows come first and
    /// the rest is **zero padding with mask 0** — never duplicated or resampled real rows, so a masked loss or a masked
    /// top-k never sees filler as data. Returns `(values, mask)`.
    pub fn to_tensor(&self, n_rows: usize) -> (Vec<f32>, Vec<u8>) {
        let mut values = vec![0.0f32; n_rows * 6];
        let mut mask = vec![0u8; n_rows];
        for (k, row) in self.rows.iter().take(n_rows).enumerate() {
            values[k * 6..k * 6 + 6].copy_from_slice(row);
            mask[k] = 1;
        }
        (values, mask)
    }

    /// Ground-truth residual per row, metres: `‖next_from_prev · p_i − p_{i+1}‖`.
    pub fn residuals_m(&self, next_from_prev: &Isometry3<f64>) -> Vec<f32> {
        self.rows.iter().map(|r| residual_m(r, next_from_prev)).collect()
    }

    /// Selection labels: `true` where the residual is below `threshold_m` (default
    /// [`DEFAULT_RESIDUAL_THRESHOLD_M`]).
    pub fn labels(&self, next_from_prev: &Isometry3<f64>, threshold_m: f64) -> Vec<bool> {
        self.rows.iter().map(|r| f64::from(residual_m(r, next_from_prev)) < threshold_m).collect()
    }

    /// Number of rows with a residual below `threshold_m`.
    pub fn count_good(&self, next_from_prev: &Isometry3<f64>, threshold_m: f64) -> usize {
        self.labels(next_from_prev, threshold_m).iter().filter(|&&g| g).count()
    }
}

/// `‖next_from_prev · p_i − p_{i+1}‖` for one row.
pub fn residual_m(row: &[f32; 6], next_from_prev: &Isometry3<f64>) -> f32 {
    let p = Point3::new(f64::from(row[0]), f64::from(row[1]), f64::from(row[2]));
    let q = Point3::new(f64::from(row[3]), f64::from(row[4]), f64::from(row[5]));
    (next_from_prev * p - q).norm() as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn tensor_pads_with_masked_zeros_and_truncates() {
        let m = Mkps { rows: vec![[1.0; 6], [2.0; 6]], info: vec![] };
        let (v, mask) = m.to_tensor(4);
        assert_eq!(mask, vec![1, 1, 0, 0]);
        assert_eq!(&v[6..12], &[2.0; 6]);
        assert!(v[12..].iter().all(|&x| x == 0.0));
        let (v, mask) = m.to_tensor(1);
        assert_eq!((v.len(), mask), (6, vec![1]));
    }

    #[test]
    fn residuals_and_labels() {
        let t = Isometry3::from_parts(Translation3::new(1.0, 0.0, 0.0), UnitQuaternion::identity());
        let m =
            Mkps { rows: vec![[0.0, 0.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.5, 0.0]], info: vec![] };
        let r = m.residuals_m(&t);
        assert!(r[0].abs() < 1e-6 && (r[1] - 0.5).abs() < 1e-6);
        assert_eq!(m.labels(&t, DEFAULT_RESIDUAL_THRESHOLD_M), vec![true, false]);
        assert_eq!(m.count_good(&t, 0.6), 2);
    }
}
