//! MKP datasets: one safetensors file per sequence, written by `lodo preprocess` (crate lodo-mkp).
//!
//! Tensors in a file (exactly these names, dtypes and shapes; `n` pairs, `m` rows per pair, 1000 in the paper):
//!
//! | name | dtype | shape | meaning |
//! |---|---|---|---|
//! | `mkps` | f32 | [n, m, 6] | x, y, z in LiDAR frame i, then x, y, z of the matched point in frame i+1 |
//! | `mask` | u8 | [n, m] | 1 = real row, 0 = filler (never counted as data) |
//! | `residual_m` | f32 | [n, m] | ground-truth residual `|next_from_prev · p_i − p_{i+1}|` in metres |
//! | `next_from_prev` | f64 | [n, 4, 4] | ground-truth motion mapping frame-i points into frame i+1 |

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::{ModelError, Result};

/// One sequence of MKP pairs, held in memory (row-major, as in the file).
#[derive(Clone, Debug)]
pub struct MkpSequence {
    /// A name for messages (the sequence id).
    pub name: String,
    /// Rows per pair (`m`).
    pub rows: usize,
    /// `[n, m, 6]` flattened.
    pub mkps: Vec<f32>,
    /// `[n, m]` flattened, 1 = real row.
    pub mask: Vec<u8>,
    /// `[n, m]` flattened, metres.
    pub residual_m: Vec<f32>,
    /// One ground-truth motion per pair.
    pub next_from_prev: Vec<Isometry3<f64>>,
    /// The MKPs were made with the front end's vertical slide ([`lodo_mkp::made_with_vertical_slide`]).
    pub vertical_slide: bool,
    /// What that slide levelled against ([`lodo_mkp::slide_reference_of`]).
    pub slide_reference: lodo_mkp::SlideReference,
    /// How steep a surface that slide moved points on ([`lodo_mkp::slide_steepness_of`]).
    pub slide_steepness: f32,
}

impl MkpSequence {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.next_from_prev.len()
    }
    /// True when there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.next_from_prev.is_empty()
    }
    /// Rows of pair `i`: `m × 6` values.
    pub fn pair_mkps(&self, i: usize) -> &[f32] {
        &self.mkps[i * self.rows * 6..(i + 1) * self.rows * 6]
    }
    /// Mask of pair `i`.
    pub fn pair_mask(&self, i: usize) -> &[u8] {
        &self.mask[i * self.rows..(i + 1) * self.rows]
    }
    /// Residuals of pair `i`.
    pub fn pair_residual_m(&self, i: usize) -> &[f32] {
        &self.residual_m[i * self.rows..(i + 1) * self.rows]
    }
    /// Fraction of real rows with residual below `threshold_m` (the inlier ratio the labels see).
    pub fn inlier_fraction(&self, threshold_m: f64) -> f64 {
        let (mut real, mut inl) = (0usize, 0usize);
        for (&m, &r) in self.mask.iter().zip(&self.residual_m) {
            if m != 0 {
                real += 1;
                inl += usize::from(f64::from(r) < threshold_m);
            }
        }
        if real == 0 { 0.0 } else { inl as f64 / real as f64 }
    }
    /// Mean number of real rows per pair.
    pub fn mean_real_rows(&self) -> f64 {
        if self.is_empty() {
            0.0
        } else {
            self.mask.iter().filter(|&&m| m != 0).count() as f64 / self.len() as f64
        }
    }

    /// Check internal consistency (lengths).
    fn check(&self, path: &Path) -> Result<()> {
        let n = self.len();
        if self.mkps.len() != n * self.rows * 6
            || self.mask.len() != n * self.rows
            || self.residual_m.len() != n * self.rows
        {
            return Err(ModelError::dataset(path, "tensor sizes disagree"));
        }
        Ok(())
    }
}

fn view<'a>(
    st: &'a SafeTensors<'a>,
    path: &Path,
    name: &str,
    dtype: Dtype,
    rank: usize,
) -> Result<TensorView<'a>> {
    let t = st.tensor(name).map_err(|_| ModelError::dataset(path, format!("missing tensor {name:?}")))?;
    if t.dtype() != dtype {
        return Err(ModelError::dataset(path, format!("{name}: dtype {:?}, expected {dtype:?}", t.dtype())));
    }
    if t.shape().len() != rank {
        return Err(ModelError::dataset(
            path,
            format!("{name}: shape {:?}, expected rank {rank}", t.shape()),
        ));
    }
    Ok(t)
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn f64s(b: &[u8]) -> Vec<f64> {
    b.chunks_exact(8).map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect()
}

/// Load one MKP dataset file, checking names, dtypes and shapes.
pub fn load_sequence(path: &Path) -> Result<MkpSequence> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| ModelError::dataset(path, e.to_string()))?;
    let mkps = view(&st, path, "mkps", Dtype::F32, 3)?;
    let (n, m) = (mkps.shape()[0], mkps.shape()[1]);
    if mkps.shape()[2] != 6 {
        return Err(ModelError::dataset(path, format!("mkps: shape {:?}, expected [n, m, 6]", mkps.shape())));
    }
    let mask = view(&st, path, "mask", Dtype::U8, 2)?;
    let residual = view(&st, path, "residual_m", Dtype::F32, 2)?;
    let motion = view(&st, path, "next_from_prev", Dtype::F64, 3)?;
    for (name, t, want) in [
        ("mask", &mask, vec![n, m]),
        ("residual_m", &residual, vec![n, m]),
        ("next_from_prev", &motion, vec![n, 4, 4]),
    ] {
        if t.shape() != want.as_slice() {
            return Err(ModelError::dataset(
                path,
                format!("{name}: shape {:?}, expected {want:?}", t.shape()),
            ));
        }
    }
    let mats = f64s(motion.data());
    let mut next_from_prev = Vec::with_capacity(n);
    for (i, m16) in mats.chunks_exact(16).enumerate() {
        let mat = Matrix4::from_row_slice(m16);
        next_from_prev.push(isometry_from_matrix(&mat).ok_or_else(|| {
            ModelError::dataset(path, format!("next_from_prev[{i}] is not a rigid motion"))
        })?);
    }
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let metadata = st_metadata(&bytes, path)?;
    let seq = MkpSequence {
        name,
        rows: m,
        mkps: f32s(mkps.data()),
        mask: mask.data().to_vec(),
        residual_m: f32s(residual.data()),
        next_from_prev,
        vertical_slide: metadata.as_ref().is_some_and(lodo_mkp::made_with_vertical_slide),
        slide_reference: metadata
            .as_ref()
            .map_or(lodo_mkp::SlideReference::Sensor, lodo_mkp::slide_reference_of),
        slide_steepness: metadata
            .as_ref()
            .map_or(lodo_mkp::LEGACY_SLIDE_STEEPNESS, lodo_mkp::slide_steepness_of),
    };
    if seq.mkps.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::dataset(path, "mkps holds non-finite values"));
    }
    seq.check(path)?;
    Ok(seq)
}

/// The header metadata of a safetensors file's bytes.
fn st_metadata(bytes: &[u8], path: &Path) -> Result<Option<HashMap<String, String>>> {
    let (_, header) =
        SafeTensors::read_metadata(bytes).map_err(|e| ModelError::dataset(path, format!("header: {e}")))?;
    Ok(header.metadata().clone())
}

/// A 4×4 rigid-motion matrix as an isometry (`None` when it is not one within 1e-4).
pub fn isometry_from_matrix(m: &Matrix4<f64>) -> Option<Isometry3<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
    let bottom = (m[(3, 0)].abs() + m[(3, 1)].abs() + m[(3, 2)].abs() + (m[(3, 3)] - 1.0).abs()) < 1e-6;
    if ortho > 1e-4 || r.determinant() < 0.0 || !bottom {
        return None;
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Some(Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot))
}

/// Write an MKP dataset file in the documented format (atomically).
pub fn write_sequence(path: &Path, seq: &MkpSequence) -> Result<()> {
    seq.check(path)?;
    let n = seq.len();
    let mkps: Vec<u8> = seq.mkps.iter().flat_map(|v| v.to_le_bytes()).collect();
    let residual: Vec<u8> = seq.residual_m.iter().flat_map(|v| v.to_le_bytes()).collect();
    let motion: Vec<u8> = seq
        .next_from_prev
        .iter()
        .flat_map(|iso| {
            let m = iso.to_homogeneous();
            let mut row_major = [0.0f64; 16];
            for r in 0..4 {
                for c in 0..4 {
                    row_major[r * 4 + c] = m[(r, c)];
                }
            }
            row_major.into_iter().flat_map(|v| v.to_le_bytes())
        })
        .collect();
    let err = |e: safetensors::SafeTensorError| ModelError::dataset(path, e.to_string());
    let views: HashMap<&str, TensorView<'_>> = HashMap::from([
        ("mkps", TensorView::new(Dtype::F32, vec![n, seq.rows, 6], &mkps).map_err(err)?),
        ("mask", TensorView::new(Dtype::U8, vec![n, seq.rows], &seq.mask).map_err(err)?),
        ("residual_m", TensorView::new(Dtype::F32, vec![n, seq.rows], &residual).map_err(err)?),
        ("next_from_prev", TensorView::new(Dtype::F64, vec![n, 4, 4], &motion).map_err(err)?),
    ]);
    let bytes = safetensors::serialize(views, None).map_err(err)?;
    lodo_kitti::write_atomic(path, &bytes)?;
    Ok(())
}

/// The dataset file of `sequence` in `dir`: the first of `SEQ.safetensors`, `SEQ/mkps.safetensors`,
/// `mkps_SEQ.safetensors`, `mkp-SEQ.safetensors` that exists.
pub fn sequence_path(dir: &Path, sequence: &str) -> Result<PathBuf> {
    let names = [
        format!("{sequence}.safetensors"),
        format!("{sequence}/mkps.safetensors"),
        format!("mkps_{sequence}.safetensors"),
        format!("mkp-{sequence}.safetensors"),
    ];
    names.iter().map(|n| dir.join(n)).find(|p| p.is_file()).ok_or_else(|| ModelError::MissingSequence {
        sequence: sequence.into(),
        dir: dir.into(),
        tried: names.join(", "),
    })
}

/// Load the named sequences from a cache folder.
pub fn load_sequences(dir: &Path, sequences: &[String]) -> Result<Vec<MkpSequence>> {
    sequences
        .iter()
        .map(|s| {
            let mut seq = load_sequence(&sequence_path(dir, s)?)?;
            seq.name = s.clone();
            Ok(seq)
        })
        .collect()
}

/// Settings of a synthetic MKP sequence (tests, benches): static points seen under a known smooth motion, plus
/// outlier rows (wrong matches, moving objects) and filler rows.
#[derive(Clone, Debug)]
pub struct SyntheticSpec {
    /// Pairs.
    pub pairs: usize,
    /// Rows per pair.
    pub rows: usize,
    /// Fraction of rows that are outliers.
    pub outlier_fraction: f64,
    /// Fraction of rows that are filler (mask 0).
    pub filler_fraction: f64,
    /// Gaussian noise on each matched point, metres.
    pub noise_m: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for SyntheticSpec {
    fn default() -> Self {
        Self { pairs: 64, rows: 128, outlier_fraction: 0.3, filler_fraction: 0.1, noise_m: 0.02, seed: 7 }
    }
}

/// A synthetic sequence: forward speed 0.5–1.5 m per pair, yaw ±3°, small pitch/roll, points 3–40 m away.
pub fn synthetic_sequence(spec: &SyntheticSpec) -> MkpSequence {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(spec.seed);
    let m = spec.rows;
    let mut seq = MkpSequence {
        name: format!("synthetic-{}", spec.seed),
        rows: m,
        mkps: Vec::with_capacity(spec.pairs * m * 6),
        mask: Vec::with_capacity(spec.pairs * m),
        residual_m: Vec::with_capacity(spec.pairs * m),
        next_from_prev: Vec::with_capacity(spec.pairs),
        vertical_slide: false,
        slide_reference: lodo_mkp::SlideReference::default(),
        slide_steepness: lodo_mkp::FrontEndConfig::default().slide_steepness,
    };
    let gauss = |rng: &mut rand_chacha::ChaCha8Rng, s: f64| -> f64 {
        // Box–Muller.
        let u1: f64 = rng.random::<f64>().max(1e-12);
        let u2: f64 = rng.random::<f64>();
        s * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    for _ in 0..spec.pairs {
        let yaw = rng.random_range(-0.05..0.05);
        let pitch = rng.random_range(-0.005..0.005);
        let roll = rng.random_range(-0.005..0.005);
        let fwd = rng.random_range(0.5..1.5);
        let motion = Isometry3::from_parts(
            Translation3::new(-fwd, rng.random_range(-0.05..0.05), rng.random_range(-0.02..0.02)),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        seq.next_from_prev.push(motion);
        for _ in 0..m {
            let u: f64 = rng.random();
            let filler = u < spec.filler_fraction;
            if filler {
                seq.mkps.extend([0.0; 6]);
                seq.mask.push(0);
                seq.residual_m.push(0.0);
                continue;
            }
            let range = rng.random_range(3.0..40.0);
            let az = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let el = rng.random_range(-0.4f64..0.05);
            let p = Point3::new(range * el.cos() * az.cos(), range * el.cos() * az.sin(), range * el.sin());
            let outlier = rng.random::<f64>() < spec.outlier_fraction;
            let noise = Vector3::new(
                gauss(&mut rng, spec.noise_m),
                gauss(&mut rng, spec.noise_m),
                gauss(&mut rng, spec.noise_m),
            );
            let q = if outlier {
                let off = Vector3::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-0.5..0.5),
                );
                motion * p + off + noise
            } else {
                motion * p + noise
            };
            let residual = (motion * p - q).norm();
            seq.mkps.extend([p.x, p.y, p.z, q.x, q.y, q.z].map(|v| v as f32));
            seq.mask.push(1);
            seq.residual_m.push(residual as f32);
        }
    }
    seq
}
