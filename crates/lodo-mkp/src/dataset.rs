//! The MKP dataset file: one safetensors file per sequence.
//!
//! Tensors (exactly these names; `n = n_pairs`, `R = rows_per_pair` = 1000):
//!
//! | name | dtype | shape | content |
//! |---|---|---|---|
//! | `mkps` | F32 | [n, R, 6] | `x, y, z` in LiDAR frame i, `x, y, z` in LiDAR frame i+1; zeros on filler rows |
//! | `mask` | U8 | [n, R] | 1 = real MKP, 0 = filler (pairs without estimate are all 0) |
//! | `residual_m` | F32 | [n, R] | ground-truth residual `‖next_from_prev · p_i − p_{i+1}‖`; **−1 on filler rows**; only when ground truth is known |
//! | `next_from_prev` | F64 | [n, 4, 4] | ground-truth motion in the LiDAR frame (homogeneous, row-major); only when known |
//!
//! The safetensors header metadata (`__metadata__`, string → string) holds `format` (`lodo-mkp/1`),
//! `rows_per_pair`, `pair_status` (a JSON list, one entry per pair: `"ok"`, `"empty_scan"`, `"all_out_of_range"`,
//! `"too_few_mkps"`), and whatever the writer adds (sequence id, preset, config). Python:
//! `safetensors.numpy.load_file(path)`.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Matrix4};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::frontend::{PairOutcome, PairResult};
use crate::mkps::residual_m;
use crate::{MkpError, Result, SlideReference};

/// Metadata keys that describe the file format itself, not what the data was made with: written by
/// [`SequenceDataset::to_bytes`], not handed back in [`SequenceDataset::metadata`].
const FORMAT_KEYS: [&str; 3] = ["format", "rows_per_pair", "pair_status"];

/// Value of `residual_m` on filler rows (never a real residual).
pub const FILLER_RESIDUAL_M: f32 = -1.0;

/// Whether a dataset's MKPs were made with [`crate::FrontEndConfig::vertical_slide`], read from its header
/// metadata's `config` (the front end's settings, as `lodo preprocess` and `lodo corpus` write them); `false`
/// without one.
pub fn made_with_vertical_slide(metadata: &HashMap<String, String>) -> bool {
    metadata.get("config").is_some_and(|c| c.contains("vertical_slide: true"))
}

/// The [`crate::FrontEndConfig::slide_reference`] a dataset's MKPs were made with, read as
/// [`made_with_vertical_slide`] reads the slide: [`SlideReference::Sensor`] for a header written before the
/// setting existed (commit 3b9861e), whose slide levelled against the sensor. Meaningful only where
/// [`made_with_vertical_slide`] is true.
pub fn slide_reference_of(metadata: &HashMap<String, String>) -> SlideReference {
    match metadata.get("config") {
        Some(c) if c.contains("slide_reference: Ground") => SlideReference::Ground,
        _ => SlideReference::Sensor,
    }
}

/// The [`crate::FrontEndConfig::slide_steepness`] a dataset's MKPs were made with, read as
/// [`made_with_vertical_slide`] reads the slide: [`crate::LEGACY_SLIDE_STEEPNESS`] for a header written before the
/// setting existed (commit d5fc2c1), whose slide had that bound built in, or whose value does not parse. Meaningful
/// only where [`made_with_vertical_slide`] is true.
pub fn slide_steepness_of(metadata: &HashMap<String, String>) -> f32 {
    metadata
        .get("config")
        .and_then(|c| c.split("slide_steepness: ").nth(1))
        .and_then(|rest| rest.split([',', ' ', '}']).next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(crate::LEGACY_SLIDE_STEEPNESS)
}

/// Per-pair status recorded in the file's metadata.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PairStatus {
    /// MKPs present.
    Ok,
    /// No estimate; the tag of [`crate::NoEstimate::tag`].
    NoEstimate(String),
}

impl PairStatus {
    fn tag(&self) -> &str {
        match self {
            Self::Ok => "ok",
            Self::NoEstimate(t) => t,
        }
    }
}

/// A whole sequence of MKP tensors, in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceDataset {
    /// Rows per pair (`R`).
    pub rows_per_pair: usize,
    /// `[n_pairs · R · 6]`, row-major.
    pub mkps: Vec<f32>,
    /// `[n_pairs · R]`.
    pub mask: Vec<u8>,
    /// `[n_pairs · R]` when ground truth is known.
    pub residual_m: Option<Vec<f32>>,
    /// Ground-truth motion per pair, when known.
    pub next_from_prev: Option<Vec<Isometry3<f64>>>,
    /// Status per pair.
    pub status: Vec<PairStatus>,
    /// Extra header metadata (sequence, preset, config …).
    pub metadata: HashMap<String, String>,
}

impl SequenceDataset {
    /// An empty dataset; `with_ground_truth` decides whether `residual_m` / `next_from_prev` are recorded.
    pub fn new(rows_per_pair: usize, with_ground_truth: bool) -> Self {
        Self {
            rows_per_pair,
            mkps: Vec::new(),
            mask: Vec::new(),
            residual_m: with_ground_truth.then(Vec::new),
            next_from_prev: with_ground_truth.then(Vec::new),
            status: Vec::new(),
            metadata: HashMap::new(),
        }
    }

    /// Pairs stored.
    pub fn n_pairs(&self) -> usize {
        self.status.len()
    }

    /// Append one pair. `next_from_prev` must be given exactly when the dataset records ground truth.
    pub fn push(&mut self, pair: &PairResult, next_from_prev: Option<&Isometry3<f64>>) -> Result<()> {
        let r = self.rows_per_pair;
        match (&mut self.residual_m, next_from_prev) {
            (Some(_), None) => {
                return Err(MkpError::Shape("dataset records ground truth; pair has none".into()));
            }
            (None, Some(_)) => {
                return Err(MkpError::Shape("dataset has no ground truth; pair has one".into()));
            }
            _ => {}
        }
        let (values, mask, status) = match &pair.outcome {
            PairOutcome::Mkps(m) => {
                let (v, mk) = m.to_tensor(r);
                (v, mk, PairStatus::Ok)
            }
            PairOutcome::NoEstimate(reason) => {
                (vec![0.0; r * 6], vec![0; r], PairStatus::NoEstimate(reason.tag().to_string()))
            }
        };
        if let (Some(res), Some(t)) = (&mut self.residual_m, next_from_prev) {
            for k in 0..r {
                if mask[k] == 0 {
                    res.push(FILLER_RESIDUAL_M);
                } else {
                    let row: [f32; 6] = std::array::from_fn(|j| values[k * 6 + j]);
                    res.push(residual_m(&row, t));
                }
            }
        }
        if let (Some(gt), Some(t)) = (&mut self.next_from_prev, next_from_prev) {
            gt.push(*t);
        }
        self.mkps.extend_from_slice(&values);
        self.mask.extend_from_slice(&mask);
        self.status.push(status);
        Ok(())
    }

    /// Serialize to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let n = self.n_pairs();
        let r = self.rows_per_pair;
        let fmt = |e: safetensors::SafeTensorError| MkpError::Shape(format!("safetensors: {e}"));
        let mkps_b: Vec<u8> = self.mkps.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut tensors: Vec<(String, TensorView<'_>)> = Vec::new();
        let res_b: Option<Vec<u8>> =
            self.residual_m.as_ref().map(|v| v.iter().flat_map(|x| x.to_le_bytes()).collect());
        let gt_b: Option<Vec<u8>> = self.next_from_prev.as_ref().map(|v| {
            v.iter()
                .flat_map(|t| {
                    let m = t.to_homogeneous();
                    (0..16).map(move |k| m[(k / 4, k % 4)]).collect::<Vec<f64>>()
                })
                .flat_map(|x| x.to_le_bytes())
                .collect()
        });
        tensors.push(("mkps".into(), TensorView::new(Dtype::F32, vec![n, r, 6], &mkps_b).map_err(fmt)?));
        tensors.push(("mask".into(), TensorView::new(Dtype::U8, vec![n, r], &self.mask).map_err(fmt)?));
        if let Some(b) = &res_b {
            tensors.push(("residual_m".into(), TensorView::new(Dtype::F32, vec![n, r], b).map_err(fmt)?));
        }
        if let Some(b) = &gt_b {
            tensors
                .push(("next_from_prev".into(), TensorView::new(Dtype::F64, vec![n, 4, 4], b).map_err(fmt)?));
        }
        let mut meta = self.metadata.clone();
        meta.insert("format".into(), "lodo-mkp/1".into());
        meta.insert("rows_per_pair".into(), r.to_string());
        let status: Vec<&str> = self.status.iter().map(|s| s.tag()).collect();
        meta.insert(
            "pair_status".into(),
            serde_json::to_string(&status).map_err(|e| MkpError::Shape(e.to_string()))?,
        );
        safetensors::serialize(tensors, Some(meta)).map_err(fmt)
    }

    /// Write atomically (temp file + rename) to `path`.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes()?;
        let mut tmp_name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
        tmp_name.push(".tmp");
        let tmp = path.with_file_name(tmp_name);
        std::fs::write(&tmp, &bytes).map_err(|source| MkpError::Io { path: tmp.clone(), source })?;
        std::fs::rename(&tmp, path).map_err(|source| MkpError::Io { path: path.to_path_buf(), source })
    }

    /// Read a file written by [`SequenceDataset::write`] (or any file with the same tensors).
    pub fn read(path: &Path) -> Result<Self> {
        let bytes =
            std::fs::read(path).map_err(|source| MkpError::Io { path: path.to_path_buf(), source })?;
        Self::from_bytes(&bytes).map_err(|e| match e {
            MkpError::Shape(message) | MkpError::Format { message, .. } => {
                MkpError::Format { path: path.to_path_buf(), message }
            }
            other => other,
        })
    }

    /// The metadata of a file written by [`SequenceDataset::write`], read from its header alone (the settings it
    /// was made with, without the tensors: a few kB instead of the whole file). The file's length must match what
    /// its header describes and the header must name the `mkps` and `mask` tensors, so a truncated file or another
    /// kind of safetensors file is a [`MkpError::Format`] here too; the tensors themselves are not checked.
    pub fn read_metadata(path: &Path) -> Result<HashMap<String, String>> {
        use std::io::Read;
        let io = |source| MkpError::Io { path: path.to_path_buf(), source };
        let bad = |message: String| MkpError::Format { path: path.to_path_buf(), message };
        let mut file = std::fs::File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut len_bytes = [0u8; 8];
        file.read_exact(&mut len_bytes)
            .map_err(|e| bad(format!("not a safetensors file (no header length: {e})")))?;
        let header_len = u64::from_le_bytes(len_bytes);
        // safetensors' own bound on a header (100 MB); ours are a few kB.
        if header_len > 100_000_000 || 8 + header_len > file_len {
            return Err(bad(format!("header of {header_len} bytes in a file of {file_len} bytes")));
        }
        let mut header = vec![0u8; header_len as usize];
        file.read_exact(&mut header).map_err(io)?;
        let header: safetensors::tensor::Metadata =
            serde_json::from_slice(&header).map_err(|e| bad(format!("header: {e}")))?;
        let data_len = file_len - 8 - header_len;
        if header.data_len() as u64 != data_len {
            return Err(bad(format!(
                "the header describes {} bytes of tensors, the file holds {data_len} (truncated?)",
                header.data_len()
            )));
        }
        for name in ["mkps", "mask"] {
            if header.info(name).is_none() {
                return Err(bad(format!("no tensor `{name}`")));
            }
        }
        let mut metadata = header.metadata().clone().unwrap_or_default();
        for k in FORMAT_KEYS {
            metadata.remove(k);
        }
        Ok(metadata)
    }

    /// Parse safetensors bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = |m: String| MkpError::Shape(m);
        let st = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("header: {e}")))?;
        let metadata = header.metadata().clone().unwrap_or_default();
        let get = |name: &str, dtype: Dtype, rank: usize| -> Result<Option<(Vec<usize>, Vec<u8>)>> {
            match st.tensor(name) {
                Ok(t) => {
                    if t.dtype() != dtype || t.shape().len() != rank {
                        return Err(bad(format!(
                            "tensor {name}: {:?} {:?}, expected {dtype:?} of rank {rank}",
                            t.dtype(),
                            t.shape()
                        )));
                    }
                    Ok(Some((t.shape().to_vec(), t.data().to_vec())))
                }
                Err(_) => Ok(None),
            }
        };
        let (mshape, mbytes) = get("mkps", Dtype::F32, 3)?.ok_or_else(|| bad("no tensor `mkps`".into()))?;
        let (n, r) = (mshape[0], mshape[1]);
        if mshape[2] != 6 {
            return Err(bad(format!("mkps shape {mshape:?}, expected [n, R, 6]")));
        }
        let (kshape, mask) = get("mask", Dtype::U8, 2)?.ok_or_else(|| bad("no tensor `mask`".into()))?;
        if kshape != [n, r] {
            return Err(bad(format!("mask shape {kshape:?}, expected [{n}, {r}]")));
        }
        let f32s =
            |b: &[u8]| b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        let residual_m = match get("residual_m", Dtype::F32, 2)? {
            Some((s, b)) if s == [n, r] => Some(f32s(&b)),
            Some((s, _)) => return Err(bad(format!("residual_m shape {s:?}, expected [{n}, {r}]"))),
            None => None,
        };
        let next_from_prev = match get("next_from_prev", Dtype::F64, 3)? {
            Some((s, b)) if s == [n, 4, 4] => {
                let v: Vec<f64> =
                    b.chunks_exact(8).map(|c| f64::from_le_bytes(std::array::from_fn(|k| c[k]))).collect();
                let mut out = Vec::with_capacity(n);
                for m in v.chunks_exact(16) {
                    let m4 = Matrix4::from_row_slice(m);
                    let rot = nalgebra::Rotation3::from_matrix(&m4.fixed_view::<3, 3>(0, 0).into_owned());
                    let t = nalgebra::Translation3::new(m4[(0, 3)], m4[(1, 3)], m4[(2, 3)]);
                    out.push(Isometry3::from_parts(t, nalgebra::UnitQuaternion::from_rotation_matrix(&rot)));
                }
                Some(out)
            }
            Some((s, _)) => return Err(bad(format!("next_from_prev shape {s:?}, expected [{n}, 4, 4]"))),
            None => None,
        };
        let status = match metadata.get("pair_status") {
            Some(js) => {
                let tags: Vec<String> =
                    serde_json::from_str(js).map_err(|e| bad(format!("pair_status metadata: {e}")))?;
                if tags.len() != n {
                    return Err(bad(format!("pair_status has {} entries for {n} pairs", tags.len())));
                }
                tags.into_iter()
                    .map(|t| if t == "ok" { PairStatus::Ok } else { PairStatus::NoEstimate(t) })
                    .collect()
            }
            None => (0..n)
                .map(|p| {
                    if mask[p * r..(p + 1) * r].iter().any(|&m| m != 0) {
                        PairStatus::Ok
                    } else {
                        PairStatus::NoEstimate("unknown".into())
                    }
                })
                .collect(),
        };
        let mut metadata = metadata;
        for k in FORMAT_KEYS {
            metadata.remove(k);
        }
        Ok(Self { rows_per_pair: r, mkps: f32s(&mbytes), mask, residual_m, next_from_prev, status, metadata })
    }

    /// The real rows of pair `p` (mask 1), as `[f32; 6]`.
    pub fn pair_rows(&self, p: usize) -> Vec<[f32; 6]> {
        let r = self.rows_per_pair;
        (0..r)
            .filter(|&k| self.mask.get(p * r + k) == Some(&1))
            .map(|k| std::array::from_fn(|j| self.mkps[(p * r + k) * 6 + j]))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frontend::{NoEstimate, PairStats};
    use crate::mkps::Mkps;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn round_trip_with_and_without_ground_truth() {
        let t = Isometry3::from_parts(
            Translation3::new(0.5, -0.1, 0.02),
            UnitQuaternion::from_euler_angles(0.01, -0.02, 0.05),
        );
        let ok = PairResult {
            outcome: PairOutcome::Mkps(Mkps { rows: vec![[1.0, 2.0, 3.0, 1.5, 1.9, 3.0]; 5], info: vec![] }),
            stats: PairStats::default(),
        };
        let none = PairResult {
            outcome: PairOutcome::NoEstimate(NoEstimate::TooFewMkps { found: 1, min: 3 }),
            stats: PairStats::default(),
        };
        let mut ds = SequenceDataset::new(8, true);
        ds.push(&ok, Some(&t)).expect("push");
        ds.push(&none, Some(&t)).expect("push");
        assert!(ds.push(&ok, None).is_err());
        ds.metadata.insert("sequence".into(), "00".into());
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("00.safetensors");
        ds.write(&path).expect("write");
        let back = SequenceDataset::read(&path).expect("read");
        assert_eq!(back.n_pairs(), 2);
        assert_eq!(back.mask, ds.mask);
        assert_eq!(back.mkps, ds.mkps);
        assert_eq!(back.residual_m, ds.residual_m);
        assert_eq!(back.status, vec![PairStatus::Ok, PairStatus::NoEstimate("too_few_mkps".into())]);
        assert_eq!(back.metadata.get("sequence").map(String::as_str), Some("00"));
        let gt = back.next_from_prev.as_ref().expect("gt");
        assert!((gt[0].to_homogeneous() - t.to_homogeneous()).abs().max() < 1e-12);
        let res = back.residual_m.as_ref().expect("res");
        assert!(res[5..8].iter().all(|&x| x == FILLER_RESIDUAL_M));
        assert_eq!(back.pair_rows(0).len(), 5);
        assert!(back.pair_rows(1).is_empty());

        let mut no_gt = SequenceDataset::new(4, false);
        no_gt.push(&ok, None).expect("push");
        let back = SequenceDataset::from_bytes(&no_gt.to_bytes().expect("bytes")).expect("parse");
        assert!(back.residual_m.is_none() && back.next_from_prev.is_none());
        let bytes = no_gt.to_bytes().expect("bytes");
        let st = SafeTensors::deserialize(&bytes).expect("st");
        let mut names = st.names();
        names.sort();
        assert_eq!(names, vec!["mask", "mkps"]);
    }

    #[test]
    fn the_header_alone_gives_the_same_metadata_and_refuses_truncated_or_foreign_files() {
        let ok = PairResult {
            outcome: PairOutcome::Mkps(Mkps { rows: vec![[1.0, 2.0, 3.0, 1.5, 1.9, 3.0]; 3], info: vec![] }),
            stats: PairStats::default(),
        };
        let mut ds = SequenceDataset::new(4, false);
        ds.push(&ok, None).expect("push");
        ds.push(&ok, None).expect("push");
        ds.metadata.insert("sequence".into(), "07".into());
        ds.metadata.insert("preset".into(), "fast".into());
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("07.safetensors");
        ds.write(&path).expect("write");
        let header = SequenceDataset::read_metadata(&path).expect("header");
        assert_eq!(header, SequenceDataset::read(&path).expect("read").metadata);
        assert_eq!(header.get("preset").map(String::as_str), Some("fast"));
        assert!(!header.contains_key("pair_status"));

        let bytes = std::fs::read(&path).expect("bytes");
        let is_format_error = |b: &[u8], what: &str| {
            let p = dir.path().join(what);
            std::fs::write(&p, b).expect("write");
            match SequenceDataset::read_metadata(&p) {
                Err(MkpError::Format { path, .. }) => assert_eq!(path, p, "{what}"),
                other => panic!("{what}: {other:?}"),
            }
        };
        is_format_error(&bytes[..bytes.len() - 1], "one byte short");
        is_format_error(&bytes[..20], "header cut");
        is_format_error(&bytes[..5], "length cut");
        is_format_error(b"{\"not\": \"safetensors\"}", "json");
        let foreign = safetensors::serialize(
            [("weights", TensorView::new(Dtype::F32, vec![1], &[0u8; 4]).expect("view"))],
            None,
        )
        .expect("serialize");
        is_format_error(&foreign, "foreign tensors");
        assert!(matches!(
            SequenceDataset::read_metadata(&dir.path().join("missing")),
            Err(MkpError::Io { .. })
        ));
    }

    #[test]
    fn garbage_is_an_error() {
        assert!(SequenceDataset::from_bytes(b"not a file").is_err());
        let dir = tempfile::tempdir().expect("tmp");
        assert!(matches!(SequenceDataset::read(&dir.path().join("missing")), Err(MkpError::Io { .. })));
    }

    #[test]
    fn the_slide_settings_are_read_back_from_the_config_and_default_to_their_legacy_values() {
        let meta = |c: &str| HashMap::from([("config".to_string(), c.to_string())]);
        let config = crate::FrontEndConfig {
            vertical_slide: true,
            slide_steepness: 0.3,
            ..crate::FrontEndConfig::default()
        };
        let now = meta(&format!("{config:?}"));
        assert!(made_with_vertical_slide(&now));
        assert_eq!(slide_reference_of(&now), SlideReference::Ground);
        assert_eq!(slide_steepness_of(&now), 0.3);
        // A header written between 3b9861e and d5fc2c1: ground plane, the bound then built in.
        let old = meta("FrontEndConfig { min_mkps: 3, vertical_slide: true, slide_reference: Ground }");
        assert_eq!(slide_steepness_of(&old), crate::LEGACY_SLIDE_STEEPNESS);
        assert_eq!(slide_steepness_of(&HashMap::new()), crate::LEGACY_SLIDE_STEEPNESS);
        assert_eq!(slide_steepness_of(&meta("slide_steepness: x }")), crate::LEGACY_SLIDE_STEEPNESS);
    }
}
