//! PLY files (ASCII, binary little- and big-endian): the `vertex` element's `x`, `y`, `z` and intensity
//! properties, read with the `ply-rs-bw` crate.

use std::path::Path;

use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

use crate::cloud::{Builder, Cloud, find_fields, find_time_field, time_unit_s};
use crate::{PointCloudError, Result};

/// Read a `.ply` file.
pub fn read_ply(path: &Path) -> Result<Cloud> {
    let bytes = std::fs::read(path).map_err(|e| PointCloudError::io(path, e))?;
    parse_ply(&bytes, path)
}

/// Parse the bytes of a `.ply` file (`path` names it in errors).
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<Cloud> {
    let err = |message: String| PointCloudError::Ply { path: path.to_path_buf(), message };
    let ply = Parser::<DefaultElement>::new().read_ply(&mut &bytes[..]).map_err(|e| err(e.to_string()))?;
    let def = ply.header.elements.get("vertex").ok_or_else(|| err("no `vertex` element".into()))?;
    let names: Vec<(&str, bool)> = def
        .properties
        .iter()
        .map(|(name, p)| (name.as_str(), matches!(p.data_type, ply_rs_bw::ply::PropertyType::Scalar(_))))
        .collect();
    let (xyz, intensity) = find_fields(names.iter().copied(), path, "")?;
    let time = find_time_field(names.iter().copied()).map(|k| {
        let float = matches!(
            def.properties.get(names[k].0).map(|p| &p.data_type),
            Some(ply_rs_bw::ply::PropertyType::Scalar(
                ply_rs_bw::ply::ScalarType::Float | ply_rs_bw::ply::ScalarType::Double
            ))
        );
        (k, time_unit_s(!float))
    });
    let key = |k: usize| names[k].0;
    let vertices = ply.payload.get("vertex").map_or(&[][..], |v| &v[..]);
    let mut out = Builder::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        let value = |k: usize| v.get(key(k)).and_then(scalar);
        let (Some(x), Some(y), Some(z)) = (value(xyz[0]), value(xyz[1]), value(xyz[2])) else {
            return Err(err(format!("vertex {i}: x, y or z missing")));
        };
        let p = [x, y, z, intensity.and_then(value).unwrap_or(0.0)];
        match time {
            Some((k, unit_s)) => out.push_timed(p, value(k).map_or(f64::NAN, |t| t * unit_s)),
            None => out.push(p),
        }
    }
    out.finish(path, "")
}

/// A scalar property as f64 (`None` for lists).
fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => f64::from(v),
        Property::UChar(v) => f64::from(v),
        Property::Short(v) => f64::from(v),
        Property::UShort(v) => f64::from(v),
        Property::Int(v) => f64::from(v),
        Property::UInt(v) => f64::from(v),
        Property::Float(v) => f64::from(v),
        Property::Double(v) => v,
        _ => return None,
    })
}
