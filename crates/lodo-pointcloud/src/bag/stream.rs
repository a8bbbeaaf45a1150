//! The bag formats as streams of messages in file order, read with bounded memory: a ROS 1 `.bag` (records
//! parsed here; chunks decompressed with `bzip2` / `lz4`), an MCAP file (the `mcap` crate's sans-io reader fed
//! from the file) and a ROS 2 SQLite `.db3` (`rusqlite`, a few rows at a time).
//!
//! A message is lent from a buffer its stream reuses — read into it from the file, or decompressed into it —
//! and decoded from there: a scan costs one copy of its bytes and no allocation but the cloud's. (A new buffer
//! per message costs more than the copy: its pages fault in anew each time.)
//!
//! Why not the `rosbag` crate for ROS 1: it maps the whole file and slices `[start, index_pos)` from the bag
//! header, which panics on the bags this reader must take — a recording that never closed (`index_pos` 0) or
//! a file cut short (`index_pos` past its end) — and it gives no way to resume after the last complete chunk.

use std::collections::{HashMap, VecDeque};
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::msg::Serialization;
use crate::PointCloudError;

/// Bytes of a message kept by a header-only stream: enough for `std_msgs/Header`'s stamp.
pub(crate) const HEADER_BYTES: usize = 64;

/// The ROS 1 type name of point clouds.
pub const ROS1_POINT_CLOUD2: &str = "sensor_msgs/PointCloud2";
/// The ROS 2 type name of point clouds.
pub const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";

/// One message as a bag stores it, its bytes borrowed from the stream's buffer (valid until the next call).
pub(crate) struct RawMessage<'a> {
    /// Its topic.
    pub topic: Arc<str>,
    /// How it is serialized, when it is a `sensor_msgs/PointCloud2`; `None` for any other type.
    pub cloud: Option<Serialization>,
    /// The time the bag logged it, in ns since the epoch.
    pub log_time_ns: u64,
    /// The serialized message (only its first [`HEADER_BYTES`] in a header-only stream; empty for a SQLite
    /// message that is not a point cloud).
    pub data: &'a [u8],
}

/// What a stream's step gave.
pub(crate) enum Next<'a> {
    /// The next message in file order.
    Message(RawMessage<'a>),
    /// No message yet (the stream read more of the file): call again.
    Pending,
    /// The end of the file.
    End,
}

/// Where a stream stopped on bad bytes: the error, and how far the file was read.
pub(crate) struct Fault {
    pub error: PointCloudError,
    /// The byte offset of the record that did not read, where the format has one.
    pub at_byte: Option<u64>,
}

/// Messages in file order, each borrowed from the stream's buffers: a message is read into (or decompressed
/// into) a buffer the stream reuses, and decoded from there, so the bytes are copied once, from the file.
pub(crate) trait MessageStream: Send {
    /// One step: the next message, [`Next::Pending`] when the stream only read ahead, [`Next::End`] at the
    /// end of the file. (A step, not a loop to the next message: a message borrowed from a reader fed in a
    /// loop cannot be returned from that loop in today's Rust.)
    fn next_message(&mut self) -> Result<Next<'_>, Fault>;
}

/// A message read ahead: its bytes are `range` of the backlog's `held` buffer.
struct Queued {
    topic: Arc<str>,
    cloud: Option<Serialization>,
    log_time_ns: u64,
    range: std::ops::Range<usize>,
}

/// Messages a stream has read ahead (a chunk's: their bytes in `held`, the chunk's records), then the fault
/// that ended the file after them.
#[derive(Default)]
struct Backlog {
    pending: VecDeque<Queued>,
    held: Vec<u8>,
    cut: Option<Fault>,
}

impl Backlog {
    /// True when there is a message or a fault to give.
    fn has_next(&self) -> bool {
        !self.pending.is_empty() || self.cut.is_some()
    }
    /// The next message read ahead, else the fault after them, else the end.
    fn pop(&mut self) -> Result<Next<'_>, Fault> {
        match self.pending.pop_front() {
            Some(q) => Ok(Next::Message(RawMessage {
                topic: q.topic,
                cloud: q.cloud,
                log_time_ns: q.log_time_ns,
                data: &self.held[q.range],
            })),
            None => self.cut.take().map_or(Ok(Next::End), Err),
        }
    }
}

/// Something to read a bag file from.
pub(crate) trait ReadSeek: Read + Seek + Send {}
impl<T: Read + Seek + Send> ReadSeek for T {}

/// The bytes of one bag file: on disk, or in memory ([`super::Bag::from_bytes`]).
#[derive(Debug, Clone)]
pub(crate) enum Bytes {
    File(PathBuf),
    Memory(Arc<[u8]>),
}

impl Bytes {
    /// A reader from the start, and the length in bytes.
    pub(crate) fn open(&self, name: &Path) -> Result<(Box<dyn ReadSeek>, u64), PointCloudError> {
        match self {
            Self::File(path) => {
                let file = std::fs::File::open(path).map_err(|e| PointCloudError::io(name, e))?;
                let len = file.metadata().map_err(|e| PointCloudError::io(name, e))?.len();
                Ok((Box::new(BufReader::with_capacity(64 << 10, file)), len))
            }
            Self::Memory(bytes) => {
                Ok((Box::new(std::io::Cursor::new(Arc::clone(bytes))), bytes.len() as u64))
            }
        }
    }
}

/// An I/O failure reading the record at `at` of `path`.
fn io_fault(path: &Path, at: u64, e: std::io::Error) -> Fault {
    Fault { error: PointCloudError::io(path, e), at_byte: Some(at) }
}

/// Read exactly `n` bytes, or `None` when the file ends first (`Err` for an I/O failure).
fn read_exact_or_eof(r: &mut dyn ReadSeek, buf: &mut [u8]) -> std::io::Result<bool> {
    match r.read_exact(buf) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Ok(false),
        Err(e) => Err(e),
    }
}

// ---------------------------------------------------------------------------------------------------------
// ROS 1

const ROS1_MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const OP_MSG_DATA: u8 = 0x02;
const OP_CHUNK: u8 = 0x05;
const OP_CONNECTION: u8 = 0x07;
/// A record header larger than this is corrupt (ROS 1 record headers hold a few short fields).
const ROS1_HEADER_LIMIT: u32 = 1 << 20;
/// A decompressed chunk larger than this is corrupt (rosbag's chunks are 768 KiB by default; one message can
/// make one larger, but a point cloud of 1 GiB is not a LiDAR scan).
const ROS1_CHUNK_LIMIT: u32 = 1 << 30;

/// The fields of a ROS 1 record header: `name=value` pairs, each prefixed by its length.
fn ros1_fields(mut b: &[u8]) -> Result<Vec<(&str, &[u8])>, String> {
    let mut fields = Vec::new();
    while !b.is_empty() {
        let len = b.get(..4).map(|l| u32::from_le_bytes([l[0], l[1], l[2], l[3]]) as usize);
        let field = len.and_then(|n| b.get(4..4 + n)).ok_or("a header field runs past its record")?;
        let eq = field.iter().position(|&c| c == b'=').ok_or("a header field without `=`")?;
        let name = std::str::from_utf8(&field[..eq]).map_err(|_| "a header field name is not UTF-8")?;
        fields.push((name, &field[eq + 1..]));
        b = &b[4 + field.len()..];
    }
    Ok(fields)
}

fn field<'a>(fields: &[(&str, &'a [u8])], name: &str) -> Option<&'a [u8]> {
    fields.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

fn field_u32(fields: &[(&str, &[u8])], name: &str) -> Result<u32, String> {
    let v = field(fields, name).ok_or_else(|| format!("a record without `{name}`"))?;
    let b: [u8; 4] = v.try_into().map_err(|_| format!("`{name}` is not 4 bytes"))?;
    Ok(u32::from_le_bytes(b))
}

/// A ROS 1 bag (format 2.0), record by record.
pub(crate) struct Ros1Stream {
    path: PathBuf,
    reader: Box<dyn ReadSeek>,
    len: u64,
    pos: u64,
    header_only: bool,
    /// Connection id → (topic, point-cloud serialization if it is one).
    connections: HashMap<u32, (Arc<str>, Option<Serialization>)>,
    /// The messages of the last chunk (their bytes in the backlog's buffer: the chunk's records, read or
    /// decompressed into it, reused), then the fault of a chunk cut short.
    backlog: Backlog,
    /// The last compressed chunk read (reused: a chunk is often one 2 MB scan).
    packed: Vec<u8>,
}

/// The header and data of the ROS 1 record at `start` of `b`, as ranges of `b`; `None` when it is not whole.
fn record_at(b: &[u8], start: usize) -> Option<(Range<usize>, Range<usize>)> {
    let u32_at = |at: usize| {
        b.get(at..at.checked_add(4)?).map(|l| u32::from_le_bytes([l[0], l[1], l[2], l[3]]) as usize)
    };
    let h = u32_at(start)?;
    let header = start + 4..(start + 4).checked_add(h)?;
    let d = u32_at(header.end)?;
    let data = header.end + 4..(header.end + 4).checked_add(d)?;
    (data.end <= b.len()).then_some((header, data))
}

impl Ros1Stream {
    pub(crate) fn open(path: &Path, bytes: &Bytes, header_only: bool) -> Result<Self, Fault> {
        let (mut reader, len) = bytes.open(path).map_err(|error| Fault { error, at_byte: None })?;
        let mut magic = [0u8; ROS1_MAGIC.len()];
        let ok = read_exact_or_eof(reader.as_mut(), &mut magic)
            .map_err(|e| Fault { error: PointCloudError::io(path, e), at_byte: Some(0) })?;
        if !ok || magic != ROS1_MAGIC {
            return Err(Fault {
                error: PointCloudError::Ros1 {
                    path: path.to_path_buf(),
                    message: "not a ROS 1 bag (no `#ROSBAG V2.0` line at the start)".into(),
                },
                at_byte: Some(0),
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            len,
            pos: ROS1_MAGIC.len() as u64,
            header_only,
            connections: HashMap::new(),
            backlog: Backlog::default(),
            packed: Vec::new(),
        })
    }

    fn fault(&self, at: u64, message: String) -> Fault {
        Fault { error: PointCloudError::Ros1 { path: self.path.clone(), message }, at_byte: Some(at) }
    }

    /// Read `n` bytes at the current position of a record that started at `at`.
    fn take(&mut self, n: u64, at: u64, what: &str) -> Result<Vec<u8>, Fault> {
        let mut buf = Vec::new();
        self.take_into(n, at, what, &mut buf)?;
        Ok(buf)
    }

    /// [`Self::take`] into `buf` (cleared; its allocation reused).
    fn take_into(&mut self, n: u64, at: u64, what: &str, buf: &mut Vec<u8>) -> Result<(), Fault> {
        buf.clear();
        self.append_into(n, at, what, buf)
    }

    /// [`Self::take`] appended to `buf`.
    fn append_into(&mut self, n: u64, at: u64, what: &str, buf: &mut Vec<u8>) -> Result<(), Fault> {
        if n > self.len.saturating_sub(self.pos) {
            return Err(self.fault(
                at,
                format!("the file ends in the middle of a record ({what} of {n} bytes at byte {})", self.pos),
            ));
        }
        let start = buf.len();
        buf.resize(start + n as usize, 0);
        self.reader.read_exact(&mut buf[start..]).map_err(|e| io_fault(&self.path, at, e))?;
        self.pos += n;
        Ok(())
    }

    /// Skip `n` bytes of a record that started at `at`.
    fn skip(&mut self, n: u64, at: u64) -> Result<(), Fault> {
        let step = i64::try_from(n).map_err(|_| self.fault(at, format!("a record of {n} bytes")))?;
        self.reader.seek_relative(step).map_err(|e| io_fault(&self.path, at, e))?;
        self.pos += n;
        Ok(())
    }

    /// The records of an uncompressed chunk of `len` bytes, whole within the file, reading only the start of
    /// each message (a header-only stream needs no more) into `held`.
    fn chunk_headers(&mut self, at: u64, len: u64, held: &mut Vec<u8>) -> Result<(), Fault> {
        held.clear();
        let end = self.pos + len;
        while self.pos < end {
            let short = |s: &Self| s.fault(at, "a record inside a chunk runs past the chunk's end".into());
            if end - self.pos < 4 {
                return Err(short(self));
            }
            let h = u64::from(self.length(at, "a record header length")?);
            if h + 4 > end - self.pos {
                return Err(short(self));
            }
            let header = self.take(h, at, "a record header")?;
            let d = u64::from(self.length(at, "a record data length")?);
            if d > end - self.pos {
                return Err(short(self));
            }
            let op = ros1_fields(&header).ok().and_then(|f| field(&f, "op").and_then(|o| o.first().copied()));
            let keep = if op == Some(OP_CONNECTION) { d } else { d.min(HEADER_BYTES as u64) };
            let start = held.len();
            self.append_into(keep, at, "a record", held)?;
            self.skip(d - keep, at)?;
            self.record(&header, &held[start..], start, at)?;
        }
        Ok(())
    }

    fn length(&mut self, at: u64, what: &str) -> Result<u32, Fault> {
        let mut b = [0u8; 4];
        if self.len.saturating_sub(self.pos) < 4 {
            return Err(self.fault(
                at,
                format!("the file ends in the middle of a record ({what} of 4 bytes at byte {})", self.pos),
            ));
        }
        self.reader.read_exact(&mut b).map_err(|e| io_fault(&self.path, at, e))?;
        self.pos += 4;
        Ok(u32::from_le_bytes(b))
    }

    /// Handle one record (header fields and data) of the file or of a chunk: a connection is remembered, a
    /// message queued (`data` is at `data_at` of the backlog's buffer, where the message's bytes stay).
    fn record(&mut self, header: &[u8], data: &[u8], data_at: usize, at: u64) -> Result<(), Fault> {
        let fields = ros1_fields(header).map_err(|m| self.fault(at, m))?;
        let op = field(&fields, "op")
            .and_then(|o| o.first().copied())
            .ok_or_else(|| self.fault(at, "a record without `op`".into()))?;
        match op {
            OP_CONNECTION => {
                let conn = field_u32(&fields, "conn").map_err(|m| self.fault(at, m))?;
                let topic = field(&fields, "topic")
                    .ok_or_else(|| self.fault(at, "a connection without `topic`".into()))?;
                let described = ros1_fields(data).map_err(|m| self.fault(at, m))?;
                let is_cloud = field(&described, "type") == Some(ROS1_POINT_CLOUD2.as_bytes());
                let topic: Arc<str> = String::from_utf8_lossy(topic).into();
                self.connections.insert(conn, (topic, is_cloud.then_some(Serialization::Ros1)));
            }
            OP_MSG_DATA => {
                let conn = field_u32(&fields, "conn").map_err(|m| self.fault(at, m))?;
                let time = field(&fields, "time")
                    .filter(|t| t.len() == 8)
                    .ok_or_else(|| self.fault(at, "a message without an 8-byte `time`".into()))?;
                let sec = u32::from_le_bytes([time[0], time[1], time[2], time[3]]);
                let nsec = u32::from_le_bytes([time[4], time[5], time[6], time[7]]);
                let (topic, cloud) = self.connections.get(&conn).cloned().ok_or_else(|| {
                    self.fault(at, format!("a message on connection {conn}, which no record defined"))
                })?;
                let keep = if self.header_only { data.len().min(HEADER_BYTES) } else { data.len() };
                self.backlog.pending.push_back(Queued {
                    topic,
                    cloud,
                    log_time_ns: u64::from(sec) * 1_000_000_000 + u64::from(nsec),
                    range: data_at..data_at + keep,
                });
            }
            // Bag header, index data, chunk info: nothing a reader of messages needs.
            _ => {}
        }
        Ok(())
    }

    /// The records inside a decompressed chunk (`body`: the backlog's buffer, taken out of it meanwhile).
    fn chunk(&mut self, body: &[u8], at: u64) -> Result<(), Fault> {
        let mut k = 0;
        while k < body.len() {
            let (header, data) = record_at(body, k)
                .ok_or_else(|| self.fault(at, "a record inside a chunk runs past the chunk's end".into()))?;
            k = data.end;
            self.record(&body[header], &body[data.clone()], data.start, at)?;
        }
        Ok(())
    }

    /// The whole records at the start of a chunk cut short (what follows the last of them is lost).
    fn chunk_prefix(&mut self, body: &[u8], at: u64) {
        let mut k = 0;
        while let Some((header, data)) = record_at(body, k) {
            k = data.end;
            if self.record(&body[header], &body[data.clone()], data.start, at).is_err() {
                break;
            }
        }
    }

    /// Read the record at the current position: a chunk's or a message's messages are queued in the
    /// backlog (empty when this is called, so its buffer is free), a connection remembered, the rest skipped.
    fn read_record(&mut self) -> Result<(), Fault> {
        let at = self.pos;
        let header_len = self.length(at, "the header length")?;
        if header_len > ROS1_HEADER_LIMIT {
            return Err(self.fault(at, format!("a record header of {header_len} bytes (corrupt)")));
        }
        let header = self.take(u64::from(header_len), at, "the header")?;
        let data_len = self.length(at, "the data length")?;
        let fields = ros1_fields(&header).map_err(|m| self.fault(at, m))?;
        let op = field(&fields, "op").and_then(|o| o.first().copied());
        let mut held = std::mem::take(&mut self.backlog.held);
        let read = if op == Some(OP_CHUNK) {
            let compression = field(&fields, "compression").unwrap_or(b"none").to_vec();
            field_u32(&fields, "size")
                .map_err(|m| self.fault(at, m))
                .and_then(|size| self.read_chunk(at, &compression, size, data_len, &mut held))
        } else if op == Some(OP_MSG_DATA) || op == Some(OP_CONNECTION) {
            self.take_into(u64::from(data_len), at, "the data", &mut held)
                .and_then(|()| self.record(&header, &held, 0, at))
        } else if u64::from(data_len) > self.len - self.pos {
            Err(self.fault(at, format!("the file ends in the middle of a record at byte {at}")))
        } else {
            // Skip what is not needed (the bag header's padding, the index section) without reading it.
            self.skip(u64::from(data_len), at)
        };
        self.backlog.held = held;
        read
    }

    /// A chunk record's data (`data_len` bytes, `size` decompressed): its messages queued, their bytes in
    /// `held` (the file's bytes read straight into it when uncompressed).
    fn read_chunk(
        &mut self,
        at: u64,
        compression: &[u8],
        size: u32,
        data_len: u32,
        held: &mut Vec<u8>,
    ) -> Result<(), Fault> {
        if size > ROS1_CHUNK_LIMIT {
            return Err(self.fault(at, format!("a chunk of {size} bytes (corrupt)")));
        }
        let available = self.len - self.pos;
        if u64::from(data_len) > available {
            // Cut short inside this chunk: keep the messages whose records are whole in what is there, then
            // stop.
            let cut = format!(
                "the file ends in the middle of a chunk ({data_len} bytes at byte {}, {available} there)",
                self.pos
            );
            let packed = self.take(available, at, "a chunk")?;
            *held = decompress_prefix(compression, &packed);
            self.chunk_prefix(held, at);
            self.pos = self.len;
            self.backlog.cut = Some(self.fault(at, cut));
            return Ok(());
        }
        if self.header_only && compression == b"none" {
            return self.chunk_headers(at, u64::from(data_len), held);
        }
        if compression == b"none" {
            self.take_into(u64::from(data_len), at, "a chunk", held)?;
            if held.len() != size as usize {
                let m = format!("an uncompressed chunk of {} bytes, its header says {size}", held.len());
                return Err(self.fault(at, m));
            }
        } else {
            let mut packed = std::mem::take(&mut self.packed);
            let read = self
                .take_into(u64::from(data_len), at, "a chunk", &mut packed)
                .and_then(|()| unpack_chunk(compression, &packed, size, held).map_err(|m| self.fault(at, m)));
            self.packed = packed;
            read?;
        }
        self.chunk(held, at)
    }
}

impl MessageStream for Ros1Stream {
    fn next_message(&mut self) -> Result<Next<'_>, Fault> {
        while !self.backlog.has_next() {
            if self.pos >= self.len {
                return Ok(Next::End);
            }
            self.read_record()?;
        }
        self.backlog.pop()
    }
}

/// As much of a chunk cut short as decompresses (the blocks before the cut): ROS 1's `none`, `bz2` and `lz4`,
/// MCAP's `` (none), `lz4` and `zstd`; nothing for another compression.
fn decompress_prefix(compression: &[u8], packed: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut drain = |r: &mut dyn Read| {
        while let Ok(n) = r.read(&mut buf) {
            if n == 0 {
                break;
            }
            out.extend_from_slice(&buf[..n]);
        }
    };
    match compression {
        b"none" | b"" => return packed.to_vec(),
        b"bz2" => drain(&mut bzip2::read::BzDecoder::new(packed)),
        b"lz4" => {
            if let Ok(mut d) = lz4::Decoder::new(packed) {
                drain(&mut d);
            }
        }
        b"zstd" => {
            if let Ok(mut d) = zstd::stream::read::Decoder::new(packed) {
                drain(&mut d);
            }
        }
        _ => {}
    }
    out
}

/// A compressed ROS 1 chunk's records, `size` bytes, decompressed into `out` (`bz2`, or `lz4`: the LZ4 frame
/// format of `roslz4`).
fn unpack_chunk(compression: &[u8], packed: &[u8], size: u32, out: &mut Vec<u8>) -> Result<(), String> {
    let size = size as usize;
    out.clear();
    let mut unpack = |r: &mut dyn Read| -> Result<(), String> {
        out.reserve(size);
        r.take(size as u64 + 1).read_to_end(out).map_err(|e| format!("a chunk does not decompress: {e}"))?;
        if out.len() != size {
            return Err(format!("a chunk decompresses to {} bytes, its header says {size}", out.len()));
        }
        Ok(())
    };
    match compression {
        b"bz2" => unpack(&mut bzip2::read::BzDecoder::new(packed)),
        b"lz4" => {
            let mut d = lz4::Decoder::new(packed).map_err(|e| format!("an lz4 chunk: {e}"))?;
            unpack(&mut d)
        }
        other => Err(format!(
            "chunk compression `{}` (lodo reads none, bz2 and lz4)",
            String::from_utf8_lossy(other)
        )),
    }
}

// ---------------------------------------------------------------------------------------------------------
// MCAP

/// An MCAP file through the `mcap` crate's sans-io [`LinearReader`](mcap::sans_io::LinearReader), fed from
/// the file as much as it asks for (up to 16 MiB). Its records are borrowed from the reader's buffers (the
/// file's bytes for an uncompressed chunk, the decompressed chunk otherwise): the crate's `MessageReader`
/// would copy each message out of them, so schemas and channels are linked here with the crate's
/// `ChannelAccumulator`, as `MessageReader` does.
pub(crate) struct McapStream {
    path: PathBuf,
    reader: Box<dyn ReadSeek>,
    mcap: mcap::sans_io::LinearReader,
    channels: mcap::read::ChannelAccumulator<'static>,
    /// Past the data end record: the summary's records repeat the schemas and channels, unchecked.
    past_data_end: bool,
    /// Bytes the reader asked for at the last step, fed at the next.
    want: Option<usize>,
    /// The reader's error at the last step, handled at the next (a file cut short inside a chunk).
    failed: Option<Fault>,
    done: bool,
    fed: u64,
    header_only: bool,
    topics: HashMap<u16, (Arc<str>, Option<Serialization>)>,
    bytes: Bytes,
    len: u64,
    /// Messages salvaged from a chunk cut short, then the fault that ended the file.
    backlog: Backlog,
}

/// MCAP's record opcodes read when a file is cut short inside a chunk.
const MCAP_OP_SCHEMA: u8 = 0x03;
const MCAP_OP_CHANNEL: u8 = 0x04;
const MCAP_OP_MESSAGE: u8 = 0x05;
const MCAP_OP_CHUNK: u8 = 0x06;

/// Topic and point-cloud serialization of a channel.
fn mcap_channel(channel: &mcap::Channel<'_>) -> (Arc<str>, Option<Serialization>) {
    let schema = channel.schema.as_ref().map(|s| s.name.as_str());
    (channel.topic.as_str().into(), mcap_cloud(schema, &channel.message_encoding))
}

impl McapStream {
    pub(crate) fn open(path: &Path, bytes: &Bytes, header_only: bool) -> Result<Self, Fault> {
        let (reader, len) = bytes.open(path).map_err(|error| Fault { error, at_byte: None })?;
        // A corrupt record or chunk length must not become an allocation of that size: cap records at 64× the
        // file (compressed chunks of point clouds shrink 2–4×), within [1 MiB, 1 GiB], and check chunk CRCs
        // before decompressing.
        let limit = usize::try_from(len.saturating_mul(64)).unwrap_or(usize::MAX).clamp(1 << 20, 1 << 30);
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_record_length_limit(limit)
            .with_prevalidate_chunk_crcs(true)
            .with_emit_chunks(false);
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            mcap: mcap::sans_io::LinearReader::new_with_options(options),
            channels: mcap::read::ChannelAccumulator::default(),
            past_data_end: false,
            want: None,
            failed: None,
            done: false,
            fed: 0,
            header_only,
            topics: HashMap::new(),
            bytes: bytes.clone(),
            len,
            backlog: Backlog::default(),
        })
    }

    /// A file cut short inside a chunk: the messages whole in what is there of it. The records are walked from
    /// the start by their lengths to the one the file ends in; its chunk is decompressed as far as it goes
    /// (none, or lz4 / zstd block by block) and its whole message records taken, on the channels the reader
    /// has seen. The mcap crate reads chunks whole, so this is done here.
    fn salvage_cut_chunk(&mut self) -> std::io::Result<()> {
        let (mut r, len) = self.bytes.open(&self.path).map_err(|e| std::io::Error::other(e.to_string()))?;
        let mut pos = 8u64; // the magic
        r.seek(SeekFrom::Start(pos))?;
        let mut head = [0u8; 9];
        while pos + 9 <= len {
            r.read_exact(&mut head)?;
            let record = u64::from_le_bytes(head[1..9].try_into().unwrap_or([0; 8]));
            if record <= len - pos - 9 {
                pos += 9 + record;
                r.seek(SeekFrom::Start(pos))?;
                continue;
            }
            if head[0] != MCAP_OP_CHUNK {
                return Ok(());
            }
            let mut body = Vec::new();
            r.read_to_end(&mut body)?;
            self.salvage_chunk(&body);
            return Ok(());
        }
        Ok(())
    }

    /// The whole messages of the start of a chunk record's body.
    fn salvage_chunk(&mut self, body: &[u8]) {
        let u64_at = |b: &[u8], at: usize| {
            b.get(at..at + 8).map(|v| u64::from_le_bytes(v.try_into().unwrap_or([0; 8])))
        };
        let u32_at = |b: &[u8], at: usize| {
            b.get(at..at + 4).map(|v| u32::from_le_bytes(v.try_into().unwrap_or([0; 4])))
        };
        // message_start_time, message_end_time, uncompressed_size (u64 each), uncompressed_crc (u32),
        // compression (string), records (u64 length, then the bytes).
        let Some(n) = u32_at(body, 28).map(|n| n as usize) else { return };
        let Some(compression) = body.get(32..32 + n) else { return };
        let Some(records) = body.get(32 + n + 8..) else { return };
        let plain = decompress_prefix(compression, records);
        // Schemas and channels may be defined inside the chunk itself: id → name, and id → (topic, encoding,
        // schema id).
        let string_at = |b: &[u8], at: usize| -> Option<(String, usize)> {
            let n = u32_at(b, at)? as usize;
            Some((String::from_utf8_lossy(b.get(at + 4..at + 4 + n)?).into_owned(), at + 4 + n))
        };
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut at = 0usize;
        while let (Some(&op), Some(len)) = (plain.get(at), u64_at(&plain, at + 1)) {
            let Some(content) = usize::try_from(len).ok().and_then(|l| plain.get(at + 9..at + 9 + l)) else {
                break;
            };
            let content_at = at + 9;
            at += 9 + content.len();
            let id = content.get(0..2).map(|b| u16::from_le_bytes([b[0], b[1]]));
            match (op, id) {
                (MCAP_OP_SCHEMA, Some(id)) => {
                    if let Some((name, _)) = string_at(content, 2) {
                        schemas.insert(id, name);
                    }
                    continue;
                }
                (MCAP_OP_CHANNEL, Some(id)) => {
                    let schema_id = content.get(2..4).map(|b| u16::from_le_bytes([b[0], b[1]]));
                    let Some((topic, next)) = string_at(content, 4) else { continue };
                    let Some((encoding, _)) = string_at(content, next) else { continue };
                    let schema = schema_id.and_then(|s| schemas.get(&s)).map(String::as_str);
                    self.topics.entry(id).or_insert((topic.as_str().into(), mcap_cloud(schema, &encoding)));
                    continue;
                }
                (MCAP_OP_MESSAGE, Some(_)) if content.len() >= 22 => {}
                _ => continue,
            }
            let id = u16::from_le_bytes([content[0], content[1]]);
            let (topic, cloud) = match (self.topics.get(&id).cloned(), self.channels.get(id)) {
                (Some(known), _) => known,
                (None, Some(channel)) => {
                    self.topics.entry(id).or_insert_with(|| mcap_channel(&channel)).clone()
                }
                (None, None) => continue,
            };
            let log_time_ns = u64_at(content, 6).unwrap_or(0);
            let keep =
                if self.header_only { (content.len() - 22).min(HEADER_BYTES) } else { content.len() - 22 };
            let start = content_at + 22;
            self.backlog.pending.push_back(Queued { topic, cloud, log_time_ns, range: start..start + keep });
        }
        self.backlog.held = plain;
    }

    /// Feed the reader the bytes it asked for.
    fn feed(&mut self, need: usize) -> Result<(), Fault> {
        let buf = self.mcap.insert(need.clamp(1, 16 << 20));
        let n = self.reader.read(buf).map_err(|e| io_fault(&self.path, self.fed, e))?;
        self.mcap.notify_read(n);
        self.fed += n as u64;
        Ok(())
    }
}

/// How an MCAP channel's messages are serialized when they are point clouds (schema name and message encoding).
fn mcap_cloud(schema: Option<&str>, encoding: &str) -> Option<Serialization> {
    match (schema, encoding) {
        (Some(POINT_CLOUD2), "cdr") => Some(Serialization::Cdr),
        (Some(ROS1_POINT_CLOUD2), "ros1") => Some(Serialization::Ros1),
        _ => None,
    }
}

impl MessageStream for McapStream {
    fn next_message(&mut self) -> Result<Next<'_>, Fault> {
        use mcap::records::Record;
        use mcap::sans_io::LinearReadEvent;
        if self.backlog.has_next() {
            return self.backlog.pop();
        }
        if let Some(need) = self.want.take() {
            self.feed(need)?;
        }
        if let Some(fault) = self.failed.take() {
            // Read to the end of the file: cut short, maybe inside a chunk whose start holds messages.
            if self.fed >= self.len && self.salvage_cut_chunk().is_ok() && !self.backlog.pending.is_empty() {
                self.backlog.cut = Some(fault);
                return self.backlog.pop();
            }
            return Err(fault);
        }
        if self.done {
            return Ok(Next::End);
        }
        // From here the reader's buffer is borrowed by the event: the other fields are used, not `self`.
        let (opcode, data) = match self.mcap.next_event() {
            None => {
                self.done = true;
                return Ok(Next::End);
            }
            Some(Err(e)) => {
                self.done = true;
                let error = PointCloudError::Mcap { path: self.path.clone(), message: e.to_string() };
                self.failed = Some(Fault { error, at_byte: Some(self.fed) });
                return Ok(Next::Pending);
            }
            Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                self.want = Some(need);
                return Ok(Next::Pending);
            }
            Some(Ok(LinearReadEvent::Record { opcode, data })) => (opcode, data),
        };
        let fault = |e: mcap::McapError, fed: u64, path: &Path| Fault {
            error: PointCloudError::Mcap { path: path.to_path_buf(), message: e.to_string() },
            at_byte: Some(fed),
        };
        let record = match mcap::parse_record(opcode, data) {
            Ok(r) => r,
            Err(e) => {
                self.done = true;
                return Err(fault(e, self.fed, &self.path));
            }
        };
        if opcode == mcap::records::op::DATA_END {
            self.past_data_end = true;
        }
        if self.past_data_end {
            return Ok(Next::Pending);
        }
        let added = match record {
            Record::Schema { header, data } => self.channels.add_schema_from_slice(header, &data),
            Record::Channel(channel) => {
                let id = channel.id;
                let added = self.channels.add_channel(channel);
                if let (Ok(()), Some(linked)) = (&added, self.channels.get(id)) {
                    self.topics.entry(id).or_insert_with(|| mcap_channel(&linked));
                }
                added
            }
            Record::Message { header, data: std::borrow::Cow::Borrowed(data) } => {
                let Some((topic, cloud)) = self.topics.get(&header.channel_id).cloned() else {
                    self.done = true;
                    let e = mcap::McapError::UnknownChannel(header.sequence, header.channel_id);
                    return Err(fault(e, self.fed, &self.path));
                };
                let data = if self.header_only { &data[..data.len().min(HEADER_BYTES)] } else { data };
                return Ok(Next::Message(RawMessage { topic, cloud, log_time_ns: header.log_time, data }));
            }
            _ => Ok(()),
        };
        match added {
            Ok(()) => Ok(Next::Pending),
            Err(e) => {
                self.done = true;
                Err(fault(e, self.fed, &self.path))
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// ROS 2 SQLite

/// Rows read per query.
const SQLITE_BATCH: usize = 8;

/// A rosbag2 SQLite file (`.db3`): its `messages` table in insertion order, a few rows per query.
pub(crate) struct SqliteStream {
    path: PathBuf,
    db: rusqlite::Connection,
    header_only: bool,
    topics: HashMap<i64, (Arc<str>, Option<Serialization>)>,
    last_id: i64,
    /// Rows read ahead: id, topic id, timestamp.
    rows: VecDeque<(i64, i64, i64)>,
    /// The last point cloud's bytes (reused).
    buf: Vec<u8>,
    done: bool,
}

impl SqliteStream {
    pub(crate) fn open(path: &Path, header_only: bool) -> Result<Self, Fault> {
        let fault = |e: rusqlite::Error| Fault {
            error: PointCloudError::Sqlite { path: path.to_path_buf(), message: e.to_string() },
            at_byte: None,
        };
        if !path.is_file() {
            let e = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
            return Err(Fault { error: PointCloudError::io(path, e), at_byte: None });
        }
        let flags = rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let db = rusqlite::Connection::open_with_flags(path, flags).map_err(fault)?;
        let mut topics = HashMap::new();
        {
            let mut q =
                db.prepare("SELECT id, name, type, serialization_format FROM topics").map_err(fault)?;
            let rows = q
                .query_map([], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                        r.get::<_, String>(3)?,
                    ))
                })
                .map_err(fault)?;
            for row in rows {
                let (id, name, ty, format) = row.map_err(fault)?;
                let cloud = (ty == POINT_CLOUD2 && format == "cdr").then_some(Serialization::Cdr);
                topics.insert(id, (Arc::<str>::from(name.as_str()), cloud));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            db,
            header_only,
            topics,
            last_id: i64::MIN,
            rows: VecDeque::new(),
            buf: Vec::new(),
            done: false,
        })
    }

    /// The next rows' ids, topics and stamps.
    fn batch(&mut self) -> Result<(), rusqlite::Error> {
        let sql = "SELECT id, topic_id, timestamp FROM messages WHERE id > ?1 ORDER BY id LIMIT ?2";
        let mut q = self.db.prepare_cached(sql)?;
        let mut rows = q.query(rusqlite::params![self.last_id, SQLITE_BATCH as i64])?;
        let mut n = 0;
        while let Some(row) = rows.next()? {
            self.rows.push_back((row.get::<_, i64>(0)?, row.get::<_, i64>(1)?, row.get::<_, i64>(2)?));
            n += 1;
        }
        self.done = n < SQLITE_BATCH;
        Ok(())
    }

    fn fault(&self, e: rusqlite::Error, after: i64) -> Fault {
        Fault {
            error: PointCloudError::Sqlite {
                path: self.path.clone(),
                message: if after == i64::MIN {
                    e.to_string()
                } else {
                    format!("{e} (reading the messages after row {after})")
                },
            },
            at_byte: None,
        }
    }
}

impl MessageStream for SqliteStream {
    fn next_message(&mut self) -> Result<Next<'_>, Fault> {
        if self.rows.is_empty() && !self.done {
            let after = self.last_id;
            self.batch().map_err(|e| self.fault(e, after))?;
        }
        let Some((id, topic_id, stamp)) = self.rows.pop_front() else { return Ok(Next::End) };
        let after = self.last_id;
        self.last_id = id;
        let (topic, cloud) = self
            .topics
            .get(&topic_id)
            .cloned()
            .unwrap_or_else(|| (format!("topic #{topic_id}").into(), None));
        // Point clouds are read through SQLite's incremental blob I/O, straight into the stream's buffer (a
        // header-only stream: only their start; a query's `substr(data, …)` would load the whole blob); other
        // messages' data is not needed.
        let mut want = 0;
        if cloud.is_some() {
            let read = |db: &rusqlite::Connection, buf: &mut Vec<u8>| -> Result<usize, rusqlite::Error> {
                let blob = db.blob_open(rusqlite::MAIN_DB, "messages", "data", id, true)?;
                let want = if self.header_only { HEADER_BYTES.min(blob.len()) } else { blob.len() };
                if buf.len() < want {
                    buf.resize(want, 0);
                }
                blob.read_at_exact(&mut buf[..want], 0)?;
                Ok(want)
            };
            let mut buf = std::mem::take(&mut self.buf);
            let got = read(&self.db, &mut buf);
            self.buf = buf;
            want = got.map_err(|e| self.fault(e, after))?;
        }
        let log_time_ns = stamp.max(0) as u64;
        Ok(Next::Message(RawMessage { topic, cloud, log_time_ns, data: &self.buf[..want] }))
    }
}
