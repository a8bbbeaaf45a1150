//! `sensor_msgs/PointCloud2` as ROS 1 and ROS 2 serialize it, decoded into a [`Cloud`].
//!
//! - **ROS 2** (CDR, what rosbag2 stores in SQLite and MCAP): a 4-byte encapsulation header (big- or
//!   little-endian), then every field aligned to its size relative to the end of that header; strings carry a
//!   trailing NUL; `std_msgs/Header` is `stamp` (`int32 sec`, `uint32 nanosec`) and `frame_id`.
//! - **ROS 1** (the ROS 1 wire format, what `.bag` files store): little-endian, packed (no alignment), strings
//!   without a NUL; `std_msgs/Header` is `uint32 seq`, `stamp` (`uint32 secs`, `uint32 nsecs`) and `frame_id`.

use std::path::Path;

use crate::cloud::{Builder, Cloud, find_fields, find_time_field, time_unit_s};
use crate::{PointCloudError, Result};

/// How a bag serializes its messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Serialization {
    /// ROS 2: OMG CDR with its encapsulation header.
    Cdr,
    /// ROS 1: packed little-endian.
    Ros1,
}

/// A reader over one serialized message.
struct Reader<'a> {
    body: &'a [u8],
    pos: usize,
    little: bool,
    aligned: bool,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], serialization: Serialization) -> std::result::Result<Self, String> {
        match serialization {
            Serialization::Ros1 => Ok(Self { body: bytes, pos: 0, little: true, aligned: false }),
            Serialization::Cdr => {
                let little = match bytes.get(0..2) {
                    Some([0, 0]) => false,
                    Some([0, 1]) => true,
                    Some(h) => return Err(format!("encapsulation {h:02x?} is not plain CDR")),
                    None => return Err("truncated before the CDR header".into()),
                };
                Ok(Self { body: &bytes[4.min(bytes.len())..], pos: 0, little, aligned: true })
            }
        }
    }
    fn take(&mut self, n: usize, what: &str) -> std::result::Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len()).ok_or_else(|| {
            format!("truncated in {what}: {n} bytes at offset {} of {}", self.pos, self.body.len())
        })?;
        let s = &self.body[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> std::result::Result<u32, String> {
        if self.aligned {
            self.pos = self.pos.div_ceil(4) * 4;
        }
        let b: [u8; 4] = self.take(4, what)?.try_into().map_err(|_| what.to_string())?;
        Ok(if self.little { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    }
    fn u8(&mut self, what: &str) -> std::result::Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }
    fn bytes(&mut self, what: &str) -> std::result::Result<&'a [u8], String> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
    fn string(&mut self, what: &str) -> std::result::Result<String, String> {
        let b = self.bytes(what)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
    }
    /// `std_msgs/Header`'s stamp in seconds (`None` when zero); leaves the reader after the stamp.
    fn header_stamp(&mut self, serialization: Serialization) -> std::result::Result<Option<f64>, String> {
        if serialization == Serialization::Ros1 {
            self.u32("header.seq")?;
        }
        let sec = self.u32("header.stamp.sec")?;
        let nanosec = self.u32("header.stamp.nanosec")?;
        // ROS 2's `sec` is signed, ROS 1's `secs` unsigned.
        let sec = if serialization == Serialization::Cdr { f64::from(sec as i32) } else { f64::from(sec) };
        Ok((sec != 0.0 || nanosec != 0).then(|| sec + f64::from(nanosec) * 1e-9))
    }
}

/// `header.stamp` of a PointCloud2 message in seconds; `None` when it is zero. Reads only the message's first
/// bytes (16 are enough).
pub(crate) fn header_stamp_s(
    data: &[u8],
    serialization: Serialization,
) -> std::result::Result<Option<f64>, String> {
    Reader::new(data, serialization)?.header_stamp(serialization)
}

/// One `sensor_msgs/PointField`.
struct PointField {
    name: String,
    offset: usize,
    datatype: u8,
    count: u32,
}

/// Bytes of a PointField datatype (1 INT8 … 8 FLOAT64); `None` for an unknown one.
fn datatype_size(datatype: u8) -> Option<usize> {
    match datatype {
        1 | 2 => Some(1),
        3 | 4 => Some(2),
        5..=7 => Some(4),
        8 => Some(8),
        _ => None,
    }
}

/// Decode the CDR bytes of a ROS 2 `sensor_msgs/msg/PointCloud2` into a cloud (stamp not set; `path`, `topic`
/// and `index` name the message in errors). [`decode_point_cloud2_as`] reads ROS 1 messages too.
pub fn decode_point_cloud2(data: &[u8], path: &Path, topic: &str, index: usize) -> Result<Cloud> {
    decode_point_cloud2_as(data, Serialization::Cdr, path, topic, index)
}

/// Decode a `sensor_msgs/PointCloud2` serialized as `serialization` into a cloud (stamp not set; `path`,
/// `topic` and `index` name the message in errors).
pub fn decode_point_cloud2_as(
    data: &[u8],
    serialization: Serialization,
    path: &Path,
    topic: &str,
    index: usize,
) -> Result<Cloud> {
    let bad = |message: String| PointCloudError::BadMessage {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        index,
        message,
    };
    let mut c = Reader::new(data, serialization).map_err(bad)?;
    c.header_stamp(serialization).map_err(bad)?;
    c.string("header.frame_id").map_err(bad)?;
    let height = c.u32("height").map_err(bad)? as usize;
    let width = c.u32("width").map_err(bad)? as usize;
    let n_fields = c.u32("fields").map_err(bad)? as usize;
    let mut fields = Vec::new();
    for _ in 0..n_fields {
        let name = c.string("fields[].name").map_err(bad)?;
        let offset = c.u32("fields[].offset").map_err(bad)? as usize;
        let datatype = c.u8("fields[].datatype").map_err(bad)?;
        let count = c.u32("fields[].count").map_err(bad)?;
        fields.push(PointField { name, offset, datatype, count });
    }
    let big_endian = c.u8("is_bigendian").map_err(bad)? != 0;
    let point_step = c.u32("point_step").map_err(bad)? as usize;
    let row_step = c.u32("row_step").map_err(bad)? as usize;
    let payload = c.bytes("data").map_err(bad)?;

    let at = format!(" {topic} message {index}");
    let usable = |f: &PointField| {
        f.count >= 1
            && datatype_size(f.datatype)
                .is_some_and(|s| f.offset.checked_add(s).is_some_and(|e| e <= point_step))
    };
    let (xyz, intensity) = find_fields(fields.iter().map(|f| (f.name.as_str(), usable(f))), path, &at)?;
    let time = find_time_field(fields.iter().map(|f| (f.name.as_str(), usable(f))))
        .map(|k| (k, time_unit_s(!matches!(fields[k].datatype, 7 | 8))));
    let points =
        height.checked_mul(width).ok_or_else(|| bad(format!("{height} × {width} points overflow")))?;
    if width > 0 && height > 0 {
        let row_bytes = (width - 1).checked_mul(point_step).and_then(|b| b.checked_add(point_step));
        let need = (height - 1).checked_mul(row_step).and_then(|b| row_bytes.and_then(|r| b.checked_add(r)));
        let rows_fit = row_bytes.is_some_and(|r| r <= row_step || height == 1);
        if !rows_fit || need.is_none_or(|n| n > payload.len()) {
            return Err(bad(format!(
                "{height} × {width} points of {point_step} bytes (row_step {row_step}) do not fit in {} data bytes",
                payload.len()
            )));
        }
    }
    let read = |point: &[u8], f: &PointField| -> f64 {
        let b = &point[f.offset..];
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().unwrap_or([0; $n]);
                (if big_endian { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
            }};
        }
        match f.datatype {
            1 => f64::from(b[0] as i8),
            2 => f64::from(b[0]),
            3 => num!(i16, 2),
            4 => num!(u16, 2),
            5 => num!(i32, 4),
            6 => num!(u32, 4),
            7 => num!(f32, 4),
            _ => num!(f64, 8),
        }
    };
    let mut out = Builder::with_capacity(points);
    // The common layout — little-endian float32 coordinates and intensity — read without conversions, row by
    // row, point by point of a known size where it is a usual one.
    let is_f32 = |k: usize| fields[k].datatype == 7;
    if !big_endian && time.is_none() && xyz.iter().all(|&k| is_f32(k)) && intensity.is_none_or(is_f32) {
        let xyz = xyz.map(|k| fields[k].offset);
        let oi = intensity.map(|k| fields[k].offset);
        let row_bytes = width * point_step;
        // Checked above to fit in the payload when there are points (none when `width` is 0).
        let rows = (0..if width == 0 { 0 } else { height })
            .map(|row| &payload[row * row_step..row * row_step + row_bytes]);
        match point_step {
            16 => push_f32_points::<16>(&mut out, rows, xyz, oi),
            32 => push_f32_points::<32>(&mut out, rows, xyz, oi),
            _ => {
                for row in rows {
                    for point in row.chunks_exact(point_step) {
                        out.push_f32(f32_point(point, xyz, oi));
                    }
                }
            }
        }
        return out.finish(path, &at);
    }
    for row in 0..height {
        for col in 0..width {
            let start = row * row_step + col * point_step;
            let point = &payload[start..start + point_step];
            let i = intensity.map_or(0.0, |k| read(point, &fields[k]));
            let p =
                [read(point, &fields[xyz[0]]), read(point, &fields[xyz[1]]), read(point, &fields[xyz[2]]), i];
            match time {
                Some((k, unit_s)) => out.push_timed(p, read(point, &fields[k]) * unit_s),
                None => out.push(p),
            }
        }
    }
    out.finish(path, &at)
}

/// A point of little-endian float32 `x`, `y`, `z` and intensity at these offsets (checked to fit the point).
#[inline(always)]
fn f32_point(point: &[u8], [ox, oy, oz]: [usize; 3], oi: Option<usize>) -> [f32; 4] {
    let at = |o: usize| f32::from_le_bytes(point[o..o + 4].try_into().unwrap_or([0; 4]));
    [at(ox), at(oy), at(oz), oi.map_or(0.0, at)]
}

/// The points of `rows` (whole rows of `STEP`-byte points) in the float32 layout of [`f32_point`].
fn push_f32_points<'a, const STEP: usize>(
    out: &mut Builder,
    rows: impl Iterator<Item = &'a [u8]>,
    xyz: [usize; 3],
    oi: Option<usize>,
) {
    for row in rows {
        let (points, _) = row.as_chunks::<STEP>();
        for point in points {
            out.push_f32(f32_point(point, xyz, oi));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ROS 1 PointCloud2 of `height` rows of `width` points, `point_step` bytes each (float32 x, y, z,
    /// intensity at offsets 0, 4, 8 and `oi`), rows `pad` bytes longer than their points.
    fn ros1_cloud(height: u32, width: u32, point_step: u32, oi: u32, pad: u32) -> (Vec<u8>, Vec<[f32; 4]>) {
        let mut b = Vec::new();
        let u32le = |b: &mut Vec<u8>, v: u32| b.extend_from_slice(&v.to_le_bytes());
        let string = |b: &mut Vec<u8>, s: &str| {
            b.extend_from_slice(&(s.len() as u32).to_le_bytes());
            b.extend_from_slice(s.as_bytes());
        };
        for v in [7, 1_317_000_000, 5] {
            u32le(&mut b, v);
        }
        string(&mut b, "velodyne");
        u32le(&mut b, height);
        u32le(&mut b, width);
        u32le(&mut b, 4);
        for (name, offset) in [("x", 0), ("y", 4), ("z", 8), ("intensity", oi)] {
            string(&mut b, name);
            u32le(&mut b, offset);
            b.push(7);
            u32le(&mut b, 1);
        }
        b.push(0);
        let row_step = width * point_step + pad;
        u32le(&mut b, point_step);
        u32le(&mut b, row_step);
        let mut data = vec![0xAAu8; (height * row_step) as usize];
        let mut points = Vec::new();
        for row in 0..height {
            for col in 0..width {
                let k = (row * width + col) as f32;
                let p = [k, -k, 0.5 * k, 100.0 + k];
                let start = (row * row_step + col * point_step) as usize;
                for (v, o) in p.iter().zip([0, 4, 8, oi]) {
                    data[start + o as usize..start + o as usize + 4].copy_from_slice(&v.to_le_bytes());
                }
                points.push(p);
            }
        }
        u32le(&mut b, data.len() as u32);
        b.extend_from_slice(&data);
        b.push(1);
        (b, points)
    }

    #[test]
    fn float32_layouts_of_any_point_step_and_padded_rows_decode_alike() {
        // 16 and 32 bytes per point take the fixed-size path, 20 and 24 the general one.
        for (point_step, oi, pad) in [(16, 12, 0), (32, 16, 0), (20, 16, 0), (24, 12, 8), (16, 12, 4)] {
            let (bytes, want) = ros1_cloud(3, 5, point_step, oi, pad);
            let cloud = decode_point_cloud2_as(&bytes, Serialization::Ros1, Path::new("t.bag"), "/p", 0)
                .unwrap_or_else(|e| panic!("point_step {point_step}: {e}"));
            assert_eq!(cloud.points, want, "point_step {point_step}, row padding {pad}");
        }
    }

    #[test]
    fn a_cloud_of_no_columns_is_empty_not_a_panic() {
        let (bytes, _) = ros1_cloud(3, 0, 16, 12, 100);
        let e = decode_point_cloud2_as(&bytes, Serialization::Ros1, Path::new("t.bag"), "/p", 0);
        assert!(matches!(e, Err(PointCloudError::EmptyCloud { .. })), "{e:?}");
    }
}
