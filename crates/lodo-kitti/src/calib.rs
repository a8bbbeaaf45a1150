use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Matrix3x4, Translation3, UnitQuaternion, Vector3};

use crate::poses::check_rotation;
use crate::{KittiError, Result};

/// The calibration of one KITTI sequence (`calib.txt`).
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// `Tr`: maps LiDAR coordinates to left-camera coordinates.
    pub cam_from_lidar: Isometry3<f64>,
    /// `P0`..`P3`, the camera projection matrices, where present.
    pub projections: [Option<Matrix3x4<f64>>; 4],
}

impl Calibration {
    /// The inverse of `Tr`.
    pub fn lidar_from_cam(&self) -> Isometry3<f64> {
        self.cam_from_lidar.inverse()
    }

    /// Render as `calib.txt` text (P0..P3 where present, then `Tr`), in KITTI's number format.
    pub fn to_kitti_string(&self) -> String {
        let mut out = String::new();
        for (i, p) in self.projections.iter().enumerate() {
            if let Some(p) = p {
                out.push_str(&format!("P{i}: {}\n", format_row_major(p)));
            }
        }
        out.push_str(&format!(
            "Tr: {}\n",
            format_row_major(&self.cam_from_lidar.to_matrix().fixed_view::<3, 4>(0, 0).into_owned())
        ));
        out
    }
}

fn format_row_major(m: &Matrix3x4<f64>) -> String {
    let mut parts = Vec::with_capacity(12);
    for r in 0..3 {
        for c in 0..4 {
            parts.push(format!("{:.12e}", m[(r, c)]));
        }
    }
    parts.join(" ")
}

/// Parse 12 numbers into a row-major 3x4 matrix.
pub(crate) fn parse_3x4(path: &Path, line_no: usize, text: &str) -> Result<Matrix3x4<f64>> {
    let mut vals = [0.0f64; 12];
    let mut n = 0;
    for tok in text.split_whitespace() {
        if n == 12 {
            return Err(KittiError::parse(
                path,
                line_no,
                "more than 12 numbers (expected a 3x4 row-major matrix)",
            ));
        }
        let v: f64 =
            tok.parse().map_err(|_| KittiError::parse(path, line_no, format!("`{tok}` is not a number")))?;
        if !v.is_finite() {
            return Err(KittiError::parse(path, line_no, format!("non-finite value `{tok}`")));
        }
        vals[n] = v;
        n += 1;
    }
    if n != 12 {
        return Err(KittiError::parse(
            path,
            line_no,
            format!("{n} numbers, expected 12 (a 3x4 row-major matrix)"),
        ));
    }
    Ok(Matrix3x4::from_row_slice(&vals))
}

/// Turn a 3x4 [R | t] into an isometry after checking that R is a rotation.
pub(crate) fn isometry_from_3x4(path: &Path, line_no: usize, m: &Matrix3x4<f64>) -> Result<Isometry3<f64>> {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    check_rotation(&r).map_err(|(deviation, det)| KittiError::NotOrthonormal {
        path: path.to_path_buf(),
        line: line_no,
        deviation,
        det,
    })?;
    let t = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    let rot = nalgebra::Rotation3::from_matrix(&r);
    Ok(Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&rot)))
}

/// Read `calib.txt`. `Tr` is required; `P0`..`P3` are kept when present; other keys are ignored.
pub fn read_calibration(path: &Path) -> Result<Calibration> {
    let text = std::fs::read_to_string(path).map_err(|e| KittiError::io(path, e))?;
    let mut tr = None;
    let mut projections = [None; 4];
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let Some((key, rest)) = line.split_once(':') else {
            return Err(KittiError::parse(path, line_no, "expected `KEY: v1 v2 ...`"));
        };
        match key.trim() {
            "Tr" | "Tr_velo_to_cam" => {
                let m = parse_3x4(path, line_no, rest)?;
                tr = Some(isometry_from_3x4(path, line_no, &m)?);
            }
            k @ ("P0" | "P1" | "P2" | "P3") => {
                let idx = usize::from(k.as_bytes()[1] - b'0');
                projections[idx] = Some(parse_3x4(path, line_no, rest)?);
            }
            _ => {}
        }
    }
    let cam_from_lidar = tr.ok_or_else(|| KittiError::MissingTr { path: path.to_path_buf() })?;
    Ok(Calibration { cam_from_lidar, projections })
}
