//! ROS 1 bags (format 2.0, as `rosbag record` writes them), read record by record from
//! the start: chunks (none, bz2, lz4) and the connection and message records inside
//! them. Reading in file order needs no index, so a bag whose recording was cut off
//! (no index, a torn last chunk) still gives every message before the cut; the
//! `rosbag` crate indexes from the header and panics on such files.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::Arc;

use super::{LogError, LogMessage};
use crate::ros::{msgs::normalize_type, Encoding};

pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// Larger chunks than this are refused as corrupt (`rosbag record` writes 768 KiB).
const MAX_CHUNK: u64 = 1 << 30;

const OP_MESSAGE: u8 = 0x02;
const OP_CHUNK: u8 = 0x05;
const OP_CONNECTION: u8 = 0x07;

pub struct Ros1Bag {
    file: String,
    reader: BufReader<File>,
    pos: u64,
    len: u64,
    connections: HashMap<u32, (Arc<str>, Arc<str>)>,
    chunk: Vec<u8>,
    chunk_pos: usize,
    /// File offset of the chunk being read, for errors inside it.
    chunk_offset: u64,
    /// The file ends inside the current chunk: reported once its whole records are read.
    cut: Option<LogError>,
}

/// A record's header fields (`name=value`, values binary).
struct Fields<'a>(Vec<(&'a str, &'a [u8])>);

impl<'a> Fields<'a> {
    fn parse(mut buf: &'a [u8]) -> Result<Self, String> {
        let mut fields = Vec::new();
        while !buf.is_empty() {
            let (len, rest) = split_u32(buf).ok_or("a header field length is cut off")?;
            let field = rest
                .get(..len as usize)
                .ok_or_else(|| format!("a header field of {len} bytes runs past the header"))?;
            let eq = field
                .iter()
                .position(|&b| b == b'=')
                .ok_or("a header field without `=`")?;
            let name = std::str::from_utf8(&field[..eq]).map_err(|_| "a field name not UTF-8")?;
            fields.push((name, &field[eq + 1..]));
            buf = &rest[len as usize..];
        }
        Ok(Self(fields))
    }

    fn get(&self, name: &str) -> Result<&'a [u8], String> {
        self.0
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
            .ok_or_else(|| format!("no `{name}` field"))
    }

    fn u32(&self, name: &str) -> Result<u32, String> {
        let v = self.get(name)?;
        let a: [u8; 4] = v
            .try_into()
            .map_err(|_| format!("`{name}` has {} bytes, not 4", v.len()))?;
        Ok(u32::from_le_bytes(a))
    }

    fn text(&self, name: &str) -> Result<&'a str, String> {
        std::str::from_utf8(self.get(name)?).map_err(|_| format!("`{name}` is not UTF-8"))
    }

    fn op(&self) -> Result<u8, String> {
        match self.get("op")? {
            [op] => Ok(*op),
            v => Err(format!("`op` has {} bytes, not 1", v.len())),
        }
    }
}

fn split_u32(buf: &[u8]) -> Option<(u32, &[u8])> {
    let (head, rest) = buf.split_first_chunk::<4>()?;
    Some((u32::from_le_bytes(*head), rest))
}

impl Ros1Bag {
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let file = path.display().to_string();
        let err = |reason: String| LogError {
            file: file.clone(),
            offset: 0,
            reason,
        };
        let f = File::open(path).map_err(|e| err(e.to_string()))?;
        let len = f.metadata().map_err(|e| err(e.to_string()))?.len();
        let mut reader = BufReader::with_capacity(1 << 20, f);
        let mut magic = [0u8; MAGIC.len()];
        reader
            .read_exact(&mut magic)
            .map_err(|e| err(e.to_string()))?;
        if magic != MAGIC {
            return Err(err("not a ROS 1 bag (#ROSBAG V2.0)".into()));
        }
        Ok(Self {
            file,
            reader,
            pos: MAGIC.len() as u64,
            len,
            connections: HashMap::new(),
            chunk: Vec::new(),
            chunk_pos: 0,
            chunk_offset: 0,
            cut: None,
        })
    }

    fn error(&self, offset: u64, reason: impl Into<String>) -> LogError {
        LogError {
            file: self.file.clone(),
            offset,
            reason: reason.into(),
        }
    }

    /// The next top-level record's header and data; None at a clean end of file.
    /// A record whose data the file cuts off comes with what there is of it and the
    /// reason (a recording stopped mid-chunk still has whole messages in it).
    #[allow(clippy::type_complexity)]
    fn read_outer(&mut self) -> Result<Option<(Vec<u8>, Vec<u8>, Option<String>)>, String> {
        if self.pos == self.len {
            return Ok(None);
        }
        let mut part = |what: &str| -> Result<(Vec<u8>, Option<String>), String> {
            let mut len = [0u8; 4];
            self.reader
                .read_exact(&mut len)
                .map_err(|_| format!("the file ends inside a record's {what} length"))?;
            let len = u64::from(u32::from_le_bytes(len));
            let left = self.len.saturating_sub(self.pos + 4);
            let cut = (len > left).then(|| {
                format!("a record {what} of {len} bytes, but the file has {left} left (cut off?)")
            });
            let mut buf = vec![0u8; len.min(left) as usize];
            self.reader
                .read_exact(&mut buf)
                .map_err(|e| format!("reading a record {what}: {e}"))?;
            self.pos += 4 + buf.len() as u64;
            Ok((buf, cut))
        };
        let (header, cut) = part("header")?;
        if let Some(cut) = cut {
            return Err(cut);
        }
        let (data, cut) = part("data")?;
        Ok(Some((header, data, cut)))
    }

    fn connection(&mut self, fields: &Fields<'_>, data: &[u8]) -> Result<(), String> {
        let id = fields.u32("conn")?;
        let topic = fields.text("topic")?;
        let info = Fields::parse(data).map_err(|e| format!("connection {id}: {e}"))?;
        let datatype = info
            .text("type")
            .map_err(|e| format!("connection {id}: {e}"))?;
        self.connections
            .insert(id, (topic.into(), normalize_type(datatype).into()));
        Ok(())
    }

    fn message(
        &self,
        fields: &Fields<'_>,
        data: Vec<u8>,
        offset: u64,
    ) -> Result<LogMessage, String> {
        let id = fields.u32("conn")?;
        let (topic, datatype) = self
            .connections
            .get(&id)
            .ok_or_else(|| format!("a message on connection {id}, which no record declared"))?;
        let time = fields.get("time")?;
        let (sec, rest) = split_u32(time).ok_or("`time` is cut off")?;
        let (nsec, _) = split_u32(rest).ok_or("`time` is cut off")?;
        Ok(LogMessage {
            topic: topic.clone(),
            datatype: datatype.clone(),
            encoding: Some(Encoding::Ros1),
            log_time_ns: u64::from(sec) * 1_000_000_000 + u64::from(nsec),
            data,
            offset,
        })
    }

    /// Unpacks a chunk; `partial` for one the file cuts off, whose whole records
    /// before the cut are still read.
    fn decompress(
        &mut self,
        fields: &Fields<'_>,
        data: Vec<u8>,
        partial: bool,
    ) -> Result<(), String> {
        let size = u64::from(fields.u32("size")?);
        if size > MAX_CHUNK {
            return Err(format!(
                "a chunk of {size} bytes (more than {MAX_CHUNK}: corrupt)"
            ));
        }
        let compression = fields.text("compression")?;
        self.chunk = match compression {
            "none" => data,
            "bz2" => inflate(bzip2::read::BzDecoder::new(&data[..]), size, partial)?,
            "lz4" => inflate(
                lz4::Decoder::new(&data[..]).map_err(|e| format!("lz4: {e}"))?,
                size,
                partial,
            )?,
            other => {
                return Err(format!(
                    "chunk compression `{other}` is not none, bz2 or lz4"
                ))
            }
        };
        if !partial && self.chunk.len() as u64 != size {
            return Err(format!(
                "the chunk holds {} bytes, its header says {size}",
                self.chunk.len()
            ));
        }
        self.chunk.truncate(size as usize);
        self.chunk_pos = 0;
        Ok(())
    }

    /// The next record inside the current chunk: (header, data, offset in the chunk).
    fn read_inner(&mut self) -> Result<(Vec<u8>, Vec<u8>, usize), String> {
        let at = self.chunk_pos;
        let buf = &self.chunk[at..];
        let cut = || format!("a record at byte {at} of the chunk is cut off");
        let (hlen, rest) = split_u32(buf).ok_or_else(cut)?;
        let header = rest.get(..hlen as usize).ok_or_else(cut)?;
        let (dlen, rest) = split_u32(&rest[hlen as usize..]).ok_or_else(cut)?;
        let data = rest.get(..dlen as usize).ok_or_else(cut)?;
        self.chunk_pos = at + 8 + hlen as usize + dlen as usize;
        Ok((header.to_vec(), data.to_vec(), at))
    }

    /// The next message; None at the end of the file.
    pub(super) fn step(&mut self) -> Result<Option<LogMessage>, LogError> {
        loop {
            if self.chunk_pos >= self.chunk.len() {
                if let Some(cut) = self.cut.take() {
                    return Err(cut);
                }
            }
            if self.chunk_pos < self.chunk.len() {
                let chunk_offset = self.chunk_offset;
                let inner = match self.read_inner() {
                    Ok(inner) => inner,
                    // The record the cut went through.
                    Err(_) if self.cut.is_some() => {
                        self.chunk.clear();
                        continue;
                    }
                    Err(e) => return Err(self.error(chunk_offset, format!("in the chunk: {e}"))),
                };
                let (header, data, at) = inner;
                let in_chunk = |e: String| format!("in the chunk, record at byte {at}: {e}");
                let fields =
                    Fields::parse(&header).map_err(|e| self.error(chunk_offset, in_chunk(e)))?;
                match fields
                    .op()
                    .map_err(|e| self.error(chunk_offset, in_chunk(e)))?
                {
                    OP_CONNECTION => self
                        .connection(&fields, &data)
                        .map_err(|e| self.error(chunk_offset, in_chunk(e)))?,
                    OP_MESSAGE => {
                        return self
                            .message(&fields, data, chunk_offset)
                            .map(Some)
                            .map_err(|e| self.error(chunk_offset, in_chunk(e)))
                    }
                    _ => {}
                }
                continue;
            }
            let offset = self.pos;
            let Some((header, data, cut)) = self.read_outer().map_err(|e| self.error(offset, e))?
            else {
                return Ok(None);
            };
            let fields = Fields::parse(&header).map_err(|e| self.error(offset, e))?;
            let op = fields.op().map_err(|e| self.error(offset, e))?;
            if let Some(cut) = cut {
                if op != OP_CHUNK {
                    return Err(self.error(offset, cut));
                }
                self.cut = Some(self.error(offset, cut));
            }
            match op {
                OP_CHUNK => {
                    self.chunk_offset = offset;
                    self.decompress(&fields, data, self.cut.is_some())
                        .map_err(|e| self.error(offset, e))?;
                }
                OP_CONNECTION => self
                    .connection(&fields, &data)
                    .map_err(|e| self.error(offset, e))?,
                OP_MESSAGE => {
                    return self
                        .message(&fields, data, offset)
                        .map(Some)
                        .map_err(|e| self.error(offset, e))
                }
                // Bag header, index data, chunk info: only for random access.
                _ => {}
            }
        }
    }
}

/// At most `size` + 1 bytes out of `decoder`, so a chunk that inflates beyond its
/// declared size stops there. A `partial` chunk keeps what decoded before the cut.
fn inflate(decoder: impl Read, size: u64, partial: bool) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(size.min(64 << 20) as usize);
    match decoder.take(size + 1).read_to_end(&mut out) {
        Err(e) if !partial => Err(format!("the chunk does not decompress: {e}")),
        _ => Ok(out),
    }
}
