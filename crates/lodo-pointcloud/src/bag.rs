//! MCAP files (ROS 2 bags in MCAP storage) with `sensor_msgs/msg/PointCloud2` messages, read with the `mcap`
//! crate; the messages' CDR is decoded here ([`decode_point_cloud2`]).
//!
//! Records are read with a length limit (64× the file size, at most 1 GiB) and chunk CRCs are checked before
//! a chunk is decompressed, so a corrupt length is an error, not an allocation of that size.
//!
//! Opening a bag reads it once: every message of the chosen topic is kept (raw CDR) with its timestamp, so
//! the bag's point clouds must fit in memory; a cloud is decoded when it is read. The timestamp of a message is
//! its `header.stamp` (the sensor's acquisition time), or the MCAP log time when the stamp is zero.

use std::path::{Path, PathBuf};

use crate::cloud::{Builder, Cloud, find_fields};
use crate::{PointCloudError, Result};

/// The ROS 2 type name of the messages read.
pub const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";

/// (topic, raw CDR messages, stamps in seconds) of one topic while a bag is read.
type TopicMessages = (String, Vec<Vec<u8>>, Vec<f64>);

/// The point-cloud messages of one topic of a bag.
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    topic: String,
    messages: Vec<Vec<u8>>,
    stamps_s: Vec<f64>,
}

impl Bag {
    /// Open a bag and take the messages of `topic`, or of its only PointCloud2 topic when `topic` is `None`.
    pub fn open(path: &Path, topic: Option<&str>) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| PointCloudError::io(path, e))?;
        Self::from_bytes(&bytes, path, topic)
    }

    /// [`Bag::open`] on the bytes of an MCAP file (`path` names it in errors).
    pub fn from_bytes(bytes: &[u8], path: &Path, topic: Option<&str>) -> Result<Self> {
        let mcap_err =
            |e: mcap::McapError| PointCloudError::Mcap { path: path.to_path_buf(), message: e.to_string() };
        let mut all_topics: Vec<String> = Vec::new();
        // Per point-cloud topic, in order of first appearance.
        let mut clouds: Vec<TopicMessages> = Vec::new();
        // A corrupt record or chunk length must not become an allocation of that size: cap records at 64× the
        // file (compressed chunks of point clouds shrink 2–4×), within [1 MiB, 1 GiB], and check chunk CRCs
        // before decompressing.
        let limit = bytes.len().saturating_mul(64).clamp(1 << 20, 1 << 30);
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_record_length_limit(limit)
            .with_prevalidate_chunk_crcs(true);
        for message in mcap::io::MessageReader::new_with_options(bytes, options) {
            let message = message.map_err(mcap_err)?;
            let channel = &message.channel;
            if !all_topics.contains(&channel.topic) {
                all_topics.push(channel.topic.clone());
            }
            let is_cloud = channel.schema.as_ref().is_some_and(|s| s.name == POINT_CLOUD2)
                && channel.message_encoding == "cdr";
            if !is_cloud || topic.is_some_and(|t| t != channel.topic) {
                continue;
            }
            let slot = match clouds.iter().position(|c| c.0 == channel.topic) {
                Some(k) => k,
                None => {
                    clouds.push((channel.topic.clone(), Vec::new(), Vec::new()));
                    clouds.len() - 1
                }
            };
            let entry = &mut clouds[slot];
            let index = entry.1.len();
            let stamp = header_stamp_s(&message.data).map_err(|m| PointCloudError::BadMessage {
                path: path.to_path_buf(),
                topic: channel.topic.clone(),
                index,
                message: m,
            })?;
            let stamp_s = stamp.unwrap_or(message.log_time as f64 * 1e-9);
            if let Some(&prev_s) = entry.2.last()
                && stamp_s <= prev_s
            {
                return Err(PointCloudError::Timestamps {
                    path: path.to_path_buf(),
                    topic: channel.topic.clone(),
                    index,
                    stamp_s,
                    prev_s,
                });
            }
            entry.1.push(message.data.into_owned());
            entry.2.push(stamp_s);
        }
        if let Some(t) = topic
            && clouds.is_empty()
        {
            // Say which point-cloud topics there are: read the bag again without the filter.
            let available = match Self::from_bytes(bytes, path, None) {
                Ok(b) => b.topic,
                Err(PointCloudError::AmbiguousTopic { topics, .. }) => topics,
                Err(_) => "none".to_string(),
            };
            return Err(PointCloudError::NoSuchTopic {
                path: path.to_path_buf(),
                topic: t.to_string(),
                available,
            });
        }
        match clouds.len() {
            0 => Err(PointCloudError::NoPointClouds {
                path: path.to_path_buf(),
                topics: if all_topics.is_empty() { "none".into() } else { all_topics.join(", ") },
            }),
            1 => {
                let (topic, messages, stamps_s) = clouds.remove(0);
                Ok(Self { path: path.to_path_buf(), topic, messages, stamps_s })
            }
            _ => Err(PointCloudError::AmbiguousTopic {
                path: path.to_path_buf(),
                topics: clouds.iter().map(|c| c.0.as_str()).collect::<Vec<_>>().join(", "),
            }),
        }
    }

    /// The topic read.
    pub fn topic(&self) -> &str {
        &self.topic
    }
    /// Number of messages.
    pub fn len(&self) -> usize {
        self.messages.len()
    }
    /// True when there are no messages (never for an opened bag).
    pub fn is_empty(&self) -> bool {
        self.messages.is_empty()
    }
    /// The messages' timestamps in seconds, strictly increasing.
    pub fn stamps_s(&self) -> &[f64] {
        &self.stamps_s
    }
    /// Decode message `index`.
    pub fn read(&self, index: usize) -> Result<Cloud> {
        let data = self.messages.get(index).ok_or(PointCloudError::OutOfRange {
            path: self.path.clone(),
            index,
            len: self.messages.len(),
        })?;
        let mut cloud = decode_point_cloud2(data, &self.path, &self.topic, index)?;
        cloud.stamp_s = Some(self.stamps_s[index]);
        Ok(cloud)
    }
}

/// A CDR reader (OMG CDR as ROS 2 writes it: a 4-byte encapsulation header, then fields aligned to their size
/// relative to the end of that header).
struct Cdr<'a> {
    body: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> Cdr<'a> {
    fn new(bytes: &'a [u8]) -> std::result::Result<Self, String> {
        let little = match bytes.get(0..2) {
            Some([0, 0]) => false,
            Some([0, 1]) => true,
            Some(h) => return Err(format!("encapsulation {h:02x?} is not plain CDR")),
            None => return Err("truncated before the CDR header".into()),
        };
        Ok(Self { body: &bytes[4.min(bytes.len())..], pos: 0, little })
    }
    fn take(&mut self, n: usize, what: &str) -> std::result::Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len()).ok_or_else(|| {
            format!("truncated in {what}: {n} bytes at offset {} of {}", self.pos, self.body.len())
        })?;
        let s = &self.body[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn align(&mut self, n: usize) {
        self.pos = self.pos.div_ceil(n) * n;
    }
    fn u32(&mut self, what: &str) -> std::result::Result<u32, String> {
        self.align(4);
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
}

/// `header.stamp` of a PointCloud2 message in seconds; `None` when it is zero.
fn header_stamp_s(data: &[u8]) -> std::result::Result<Option<f64>, String> {
    let mut c = Cdr::new(data)?;
    let sec = c.u32("header.stamp.sec")? as i32;
    let nanosec = c.u32("header.stamp.nanosec")?;
    Ok((sec != 0 || nanosec != 0).then(|| f64::from(sec) + f64::from(nanosec) * 1e-9))
}

/// One `sensor_msgs/msg/PointField`.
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

/// Decode the CDR bytes of a `sensor_msgs/msg/PointCloud2` into a cloud (stamp not set; `path`, `topic` and
/// `index` name the message in errors).
pub fn decode_point_cloud2(data: &[u8], path: &Path, topic: &str, index: usize) -> Result<Cloud> {
    let bad = |message: String| PointCloudError::BadMessage {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        index,
        message,
    };
    let mut c = Cdr::new(data).map_err(bad)?;
    c.u32("header.stamp.sec").map_err(bad)?;
    c.u32("header.stamp.nanosec").map_err(bad)?;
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
    for row in 0..height {
        for col in 0..width {
            let start = row * row_step + col * point_step;
            let point = &payload[start..start + point_step];
            let i = intensity.map_or(0.0, |k| read(point, &fields[k]));
            out.push([
                read(point, &fields[xyz[0]]),
                read(point, &fields[xyz[1]]),
                read(point, &fields[xyz[2]]),
                i,
            ]);
        }
    }
    out.finish(path, &at)
}
