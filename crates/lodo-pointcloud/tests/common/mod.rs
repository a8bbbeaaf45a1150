//! Helpers shared by the integration tests: the committed fixtures and a PointCloud2 / MCAP writer for
//! synthetic bags (bad timestamps, missing fields …) that the fixture script does not make.

#![allow(dead_code, clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::PathBuf;

/// `fixtures/pointcloud` of this repository.
pub fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/pointcloud")
}

/// The KITTI `.bin` subsample of one fixture frame, read byte by byte (not through the code under test).
pub fn reference_points(frame: &str) -> Vec<[f32; 4]> {
    let bytes = std::fs::read(fixtures().join("bin").join(format!("{frame}.bin"))).unwrap();
    bytes
        .chunks_exact(16)
        .map(|c| std::array::from_fn(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap())))
        .collect()
}

/// A field of a synthetic PointCloud2: name, offset, datatype (7 = FLOAT32).
pub type Field = (&'static str, u32, u8);

/// x, y, z, intensity as FLOAT32 at 0, 4, 8, 12.
pub const XYZI: [Field; 4] = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7)];

/// CDR (little-endian) of a `sensor_msgs/msg/PointCloud2` with `height` 1.
pub fn point_cloud2_cdr(stamp: (i32, u32), fields: &[Field], point_step: u32, points: &[Vec<u8>]) -> Vec<u8> {
    let mut b = vec![0u8, 1, 0, 0];
    let align = |b: &mut Vec<u8>, n: usize| {
        while !(b.len() - 4).is_multiple_of(n) {
            b.push(0);
        }
    };
    let u32_ = |b: &mut Vec<u8>, v: u32| {
        align(b, 4);
        b.extend_from_slice(&v.to_le_bytes());
    };
    let string = |b: &mut Vec<u8>, s: &str| {
        u32_(b, s.len() as u32 + 1);
        b.extend_from_slice(s.as_bytes());
        b.push(0);
    };
    u32_(&mut b, stamp.0 as u32);
    u32_(&mut b, stamp.1);
    string(&mut b, "lidar");
    u32_(&mut b, 1);
    u32_(&mut b, points.len() as u32);
    u32_(&mut b, fields.len() as u32);
    for (name, offset, datatype) in fields {
        string(&mut b, name);
        u32_(&mut b, *offset);
        b.push(*datatype);
        u32_(&mut b, 1);
    }
    b.push(0); // is_bigendian
    u32_(&mut b, point_step);
    u32_(&mut b, point_step * points.len() as u32);
    let data: Vec<u8> = points.concat();
    u32_(&mut b, data.len() as u32);
    b.extend_from_slice(&data);
    b.push(1); // is_dense
    b
}

/// One point as FLOAT32 x, y, z, intensity bytes.
pub fn xyzi(p: [f32; 4]) -> Vec<u8> {
    p.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// An MCAP file with the given messages: (topic, schema name, log time ns, CDR bytes).
pub fn mcap_bytes(messages: &[(&str, &str, u64, Vec<u8>)]) -> Vec<u8> {
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    for (seq, (topic, schema, log_time, data)) in messages.iter().enumerate() {
        let id = match channels.get(*topic) {
            Some(&id) => id,
            None => {
                let schema_id = w.add_schema(schema, "ros2msg", b"").unwrap();
                let id = w.add_channel(schema_id, topic, "cdr", &BTreeMap::new()).unwrap();
                channels.insert(topic.to_string(), id);
                id
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: seq as u32,
            log_time: *log_time,
            publish_time: *log_time,
        };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}
