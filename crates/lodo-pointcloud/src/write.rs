//! Writing a cloud: binary PLY (`ply-rs-bw`) or binary PCD (`pcd-rs`), by the file's extension, with float32
//! `x y z intensity` per point, the format Open3D, CloudCompare, PCL and plyfile read. The file is written under
//! a temporary name beside the target and renamed when complete, so a failed write never leaves a file that
//! looks whole.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{FileFormat, PointCloudError, Result};

/// Write `points` (`[x, y, z, intensity]`) to `path`, as PLY (`.ply`) or PCD (`.pcd`), atomically.
pub fn write_cloud(path: &Path, points: &[[f32; 4]]) -> Result<()> {
    write_cloud_with_times(path, points, None)
}

/// [`write_cloud`] with a per-point `time` field (float32 seconds, Velodyne's convention, one per point), when
/// `times_s` is given; lodo's readers take it back ([`crate::TIME_FIELDS`]).
pub fn write_cloud_with_times(path: &Path, points: &[[f32; 4]], times_s: Option<&[f32]>) -> Result<()> {
    if let Some(t) = times_s
        && t.len() != points.len()
    {
        return Err(PointCloudError::Unwritable {
            path: path.to_path_buf(),
            message: format!("{} points but {} point times", points.len(), t.len()),
        });
    }
    let format = match FileFormat::from_path(path) {
        Some(f @ (FileFormat::Ply | FileFormat::Pcd)) => f,
        _ => {
            return Err(PointCloudError::Unwritable {
                path: path.to_path_buf(),
                message: "write a map as .ply or .pcd".into(),
            });
        }
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.partial"));
    let written = match format {
        FileFormat::Pcd => write_pcd(&tmp, points, times_s),
        _ => write_ply(&tmp, points, times_s),
    };
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e.renamed(&tmp, path));
    }
    std::fs::rename(&tmp, path).map_err(|e| PointCloudError::io(path, e))
}

/// The fields written: `x y z intensity`, and `time` with per-point times.
fn field_names(with_time: bool) -> &'static [&'static str] {
    const NAMES: [&str; 5] = ["x", "y", "z", "intensity", "time"];
    if with_time { &NAMES } else { &NAMES[..4] }
}

/// One PLY vertex as the writer reads it ([`ply_rs_bw::ply::PropertyAccess`]): 20 bytes, where the crate's
/// `DefaultElement` is a map of named properties per point (a map of 669,000 points took 470 MB more peak
/// memory that way).
struct PlyVertex {
    xyzi: [f32; 4],
    time_s: f32,
}

impl ply_rs_bw::ply::PropertyAccess for PlyVertex {
    fn new() -> Self {
        Self { xyzi: [0.0; 4], time_s: 0.0 }
    }

    fn get_float(&self, property_name: &str) -> Option<f32> {
        match property_name {
            "x" => Some(self.xyzi[0]),
            "y" => Some(self.xyzi[1]),
            "z" => Some(self.xyzi[2]),
            "intensity" => Some(self.xyzi[3]),
            "time" => Some(self.time_s),
            _ => None,
        }
    }
}

fn write_ply(path: &Path, points: &[[f32; 4]], times_s: Option<&[f32]>) -> Result<()> {
    use ply_rs_bw::ply::{Addable, ElementDef, Encoding, Ply, PropertyDef, PropertyType, ScalarType};
    let bad = |message: String| PointCloudError::Ply { path: path.to_path_buf(), message };
    let mut ply = Ply::<PlyVertex>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    ply.header.comments.push("written by lodo".into());
    let mut vertex = ElementDef::new("vertex".into());
    let names = field_names(times_s.is_some());
    for name in names {
        vertex.properties.add(PropertyDef::new((*name).into(), PropertyType::Scalar(ScalarType::Float)));
    }
    vertex.count = points.len();
    ply.header.elements.add(vertex);
    let rows = points
        .iter()
        .enumerate()
        .map(|(i, p)| PlyVertex { xyzi: *p, time_s: times_s.map_or(0.0, |t| t[i]) })
        .collect();
    ply.payload.insert("vertex".into(), rows);
    let file = std::fs::File::create(path).map_err(|e| PointCloudError::io(path, e))?;
    let mut out = std::io::BufWriter::new(file);
    ply_rs_bw::writer::Writer::new().write_ply(&mut out, &mut ply).map_err(|e| bad(e.to_string()))?;
    out.flush().map_err(|e| PointCloudError::io(path, e))
}

fn write_pcd(path: &Path, points: &[[f32; 4]], times_s: Option<&[f32]>) -> Result<()> {
    use pcd_rs::{DataKind, DynRecord, Field, Schema, ValueKind, WriterInit};
    let bad = |e: pcd_rs::Error| PointCloudError::Pcd { path: path.to_path_buf(), message: e.to_string() };
    let names = field_names(times_s.is_some());
    let schema: Schema = names.iter().map(|n| (*n, ValueKind::F32, 1)).collect();
    let mut writer = WriterInit {
        width: points.len() as u64,
        height: 1,
        viewpoint: Default::default(),
        data_kind: DataKind::Binary,
        schema: Some(schema),
        version: None,
    }
    .create::<DynRecord, _>(path)
    .map_err(bad)?;
    for (i, p) in points.iter().enumerate() {
        let mut fields: Vec<Field> = p.iter().map(|&v| Field::F32(vec![v])).collect();
        if let Some(t) = times_s {
            fields.push(Field::F32(vec![t[i]]));
        }
        writer.push(&DynRecord(fields)).map_err(bad)?;
    }
    writer.finish().map_err(bad)
}

impl PointCloudError {
    /// The same error naming `to` where it named the temporary file `from`.
    fn renamed(self, from: &Path, to: &Path) -> Self {
        let fix = |p: PathBuf| if p == from { to.to_path_buf() } else { p };
        match self {
            Self::Io { path, source } => Self::Io { path: fix(path), source },
            Self::Ply { path, message } => Self::Ply { path: fix(path), message },
            Self::Pcd { path, message } => Self::Pcd { path: fix(path), message },
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_map_written_as_ply_or_pcd_reads_back_the_same() {
        let dir = tempfile::tempdir().expect("tempdir");
        let points: Vec<[f32; 4]> =
            (0..50).map(|i| [i as f32 * 0.5, -1.25, 3.0 + i as f32, 0.1 * i as f32]).collect();
        for name in ["map.ply", "map.pcd"] {
            let path = dir.path().join(name);
            write_cloud(&path, &points).expect(name);
            assert_eq!(crate::read_file(&path).expect(name).points, points, "{name}");
            assert!(!dir.path().join(format!(".{name}.partial")).exists());
        }
        // With per-point times (written relative to any origin; read back relative to the earliest point).
        let times: Vec<f32> = (0..50).map(|i| 0.05 + 0.001 * i as f32).collect();
        for name in ["timed.ply", "timed.pcd"] {
            let path = dir.path().join(name);
            write_cloud_with_times(&path, &points, Some(&times)).expect(name);
            let cloud = crate::read_file(&path).expect(name);
            assert_eq!(cloud.points, points, "{name}");
            let got = cloud.point_times_s.expect("a time field");
            assert!(got.iter().zip(&times).all(|(g, t)| (g - (t - 0.05)).abs() < 1e-6), "{name}: {got:?}");
        }
        let err = write_cloud(&dir.path().join("map.bin"), &points).expect_err("not a map format");
        assert!(err.to_string().contains("map.bin") && err.to_string().contains(".ply or .pcd"), "{err}");
        let err = write_cloud(&dir.path().join("no/such/dir/map.ply"), &points).expect_err("no folder");
        assert!(err.to_string().contains("map.ply"), "{err}");
    }
}
