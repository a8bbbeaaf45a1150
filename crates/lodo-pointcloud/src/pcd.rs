//! PCD files (PCL's format): `DATA ascii`, `binary` and `binary_compressed`, read with the `pcd-rs` crate (its
//! header parser for all three; `binary` records are then read here directly, for speed).
//!
//! Before `pcd-rs` reads the data, the header is checked against the bytes that follow it (a binary body as
//! long as `POINTS × record size`, a compressed body whose sizes fit the file and the points), so a truncated or
//! corrupt file is a [`PointCloudError::Pcd`] and never an oversized allocation or an out-of-bounds access
//! inside the parser.

use std::io::Cursor;
use std::path::Path;

use pcd_rs::{DataKind, DynReader, Field, PcdMeta};

use crate::cloud::{Builder, Cloud, find_fields, find_time_field, time_unit_s};
use crate::{PointCloudError, Result};

/// Largest accepted size of one point record, bytes (PCL's richest point types are under 100 bytes).
const MAX_RECORD_BYTES: usize = 1 << 16;
/// LZF expands at most ~88× (a 3-byte back reference copies up to 264 bytes).
const LZF_MAX_RATIO: u64 = 88;

/// Read a `.pcd` file.
pub fn read_pcd(path: &Path) -> Result<Cloud> {
    let bytes = std::fs::read(path).map_err(|e| PointCloudError::io(path, e))?;
    parse_pcd(&bytes, path)
}

/// Parse the bytes of a `.pcd` file (`path` names it in errors).
pub fn parse_pcd(bytes: &[u8], path: &Path) -> Result<Cloud> {
    let err = |message: String| PointCloudError::Pcd { path: path.to_path_buf(), message };
    let mut cursor = Cursor::new(bytes);
    let meta = PcdMeta::from_reader(&mut cursor).map_err(|e| err(format!("header: {e}")))?;
    let body = &bytes[(cursor.position() as usize).min(bytes.len())..];
    check_body(&meta, body).map_err(err)?;

    let usable: Vec<bool> = meta.field_defs.iter().map(|f| f.count == 1).collect();
    let names = meta.field_defs.iter().zip(&usable).map(|(f, &u)| (f.name.as_str(), u));
    let (xyz, intensity) = find_fields(names.clone(), path, "")?;
    let time = find_time_field(names).map(|k| {
        let integer = !matches!(meta.field_defs[k].kind, pcd_rs::ValueKind::F32 | pcd_rs::ValueKind::F64);
        (k, time_unit_s(integer))
    });

    if meta.data == DataKind::Binary {
        return parse_binary(&meta, body, xyz, intensity, time).finish(path, "");
    }
    let reader = DynReader::from_bytes(bytes).map_err(|e| err(e.to_string()))?;
    let n = usize::try_from(meta.num_points).unwrap_or(usize::MAX);
    let mut out = Builder::with_capacity(n.min(body.len()));
    for (i, record) in reader.enumerate() {
        let record = record.map_err(|e| err(format!("point {i}: {e}")))?;
        let value = |k: usize| record.0.get(k).and_then(first_value);
        let (Some(x), Some(y), Some(z)) = (value(xyz[0]), value(xyz[1]), value(xyz[2])) else {
            return Err(err(format!("point {i}: fewer fields than the header declares")));
        };
        let p = [x, y, z, intensity.and_then(value).unwrap_or(0.0)];
        match time {
            Some((k, unit_s)) => out.push_timed(p, value(k).map_or(f64::NAN, |t| t * unit_s)),
            None => out.push(p),
        }
    }
    out.finish(path, "")
}

/// `DATA binary`, read straight from the records: 4–9× faster than pcd-rs's dynamic records (6–13 against
/// 50–55 ms per 114,000-point scan with a time field, `read_speed` example, 2026-12-23, beside a build). The
/// body is known to hold `POINTS` records ([`check_body`]); fields are little-endian, as PCL writes them.
fn parse_binary(
    meta: &PcdMeta,
    body: &[u8],
    xyz: [usize; 3],
    intensity: Option<usize>,
    time: Option<(usize, f64)>,
) -> Builder {
    let mut offsets = Vec::with_capacity(meta.field_defs.len());
    let mut record = 0usize;
    for f in meta.field_defs.iter() {
        offsets.push(record);
        record += f.count as usize * f.kind.byte_size();
    }
    let field = |k: usize| (offsets[k], meta.field_defs[k].kind);
    let [fx, fy, fz] = xyz.map(field);
    let fi = intensity.map(field);
    let ft = time.map(|(k, unit_s)| (field(k), unit_s));
    let n = usize::try_from(meta.num_points).unwrap_or(usize::MAX);
    let mut out = Builder::with_capacity(n);
    for rec in body.chunks_exact(record.max(1)).take(n) {
        let p = [value(rec, fx), value(rec, fy), value(rec, fz), fi.map_or(0.0, |f| value(rec, f))];
        match ft {
            Some((f, unit_s)) => out.push_timed(p, value(rec, f) * unit_s),
            None => out.push(p),
        }
    }
    out
}

/// The little-endian value of kind `kind` at byte `offset` of a record.
fn value(rec: &[u8], (offset, kind): (usize, pcd_rs::ValueKind)) -> f64 {
    use pcd_rs::ValueKind as K;
    let b = &rec[offset..];
    macro_rules! num {
        ($t:ty, $n:expr) => {{
            let a: [u8; $n] = b[..$n].try_into().unwrap_or([0; $n]);
            <$t>::from_le_bytes(a) as f64
        }};
    }
    match kind {
        K::U8 => f64::from(b[0]),
        K::I8 => f64::from(b[0] as i8),
        K::U16 => num!(u16, 2),
        K::I16 => num!(i16, 2),
        K::U32 => num!(u32, 4),
        K::I32 => num!(i32, 4),
        K::U64 => num!(u64, 8),
        K::I64 => num!(i64, 8),
        K::F32 => num!(f32, 4),
        K::F64 => num!(f64, 8),
    }
}

/// The body fits the header (see the module docs).
fn check_body(meta: &PcdMeta, body: &[u8]) -> std::result::Result<(), String> {
    let mut record = 0usize;
    for f in meta.field_defs.iter() {
        let size = usize::try_from(f.count).ok().and_then(|c| c.checked_mul(f.kind.byte_size()));
        record =
            size.and_then(|s| record.checked_add(s)).filter(|&r| r <= MAX_RECORD_BYTES).ok_or_else(|| {
                format!(
                    "field {}: COUNT {} makes a point record larger than {MAX_RECORD_BYTES} bytes",
                    f.name, f.count
                )
            })?;
    }
    let data_bytes = u64::try_from(record).ok().and_then(|r| r.checked_mul(meta.num_points));
    let body_len = body.len() as u64;
    match meta.data {
        DataKind::Ascii => Ok(()),
        DataKind::Binary => match data_bytes {
            Some(need) if need <= body_len => Ok(()),
            _ => Err(format!(
                "truncated: {} points of {record} bytes need {} bytes of binary data, the file has {body_len}",
                meta.num_points,
                data_bytes.map_or_else(|| "more than 2^64".to_string(), |b| b.to_string())
            )),
        },
        DataKind::BinaryCompressed => {
            let (Some(c), Some(u)) = (body.get(0..4), body.get(4..8)) else {
                return Err("truncated: no compressed / uncompressed sizes after the header".into());
            };
            let le = |b: &[u8]| u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            let (compressed, uncompressed) = (le(c), le(u));
            if compressed > body_len - 8 {
                return Err(format!(
                    "truncated: {compressed} compressed bytes declared, {} in the file",
                    body_len - 8
                ));
            }
            if Some(uncompressed) != data_bytes {
                return Err(format!(
                    "{uncompressed} uncompressed bytes declared, but {} points of {record} bytes are {}",
                    meta.num_points,
                    data_bytes.map_or_else(|| "more than 2^64".to_string(), |b| b.to_string())
                ));
            }
            if uncompressed > compressed.saturating_mul(LZF_MAX_RATIO).saturating_add(8) {
                return Err(format!("corrupt: {compressed} LZF bytes cannot hold {uncompressed} bytes"));
            }
            Ok(())
        }
    }
}

/// The first value of a PCD field as f64 (fields used here have COUNT 1).
fn first_value(f: &Field) -> Option<f64> {
    Some(match f {
        Field::I8(v) => f64::from(*v.first()?),
        Field::I16(v) => f64::from(*v.first()?),
        Field::I32(v) => f64::from(*v.first()?),
        Field::I64(v) => *v.first()? as f64,
        Field::U8(v) => f64::from(*v.first()?),
        Field::U16(v) => f64::from(*v.first()?),
        Field::U32(v) => f64::from(*v.first()?),
        Field::U64(v) => *v.first()? as f64,
        Field::F32(v) => f64::from(*v.first()?),
        Field::F64(v) => *v.first()?,
    })
}
