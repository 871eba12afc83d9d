//! The two ways ROS puts a message on the wire: ROS 1 serialization (little-endian,
//! packed, strings without terminator) and ROS 2's CDR (XCDR1: a 4-byte
//! encapsulation header, primitives aligned to their size from the end of that
//! header, strings with their NUL counted). One reader serves both, so each message
//! type is decoded by one function.

/// A decoding failure at a byte offset of the message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("at byte {offset}: {reason}")]
pub struct WireError {
    pub offset: usize,
    pub reason: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Ros1,
    Cdr,
}

impl Encoding {
    /// From an MCAP channel's `message_encoding` (or a bag's: always ROS 1).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "ros1" => Some(Self::Ros1),
            "cdr" => Some(Self::Cdr),
            _ => None,
        }
    }
}

pub struct WireReader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Where CDR alignment counts from (after the encapsulation header).
    origin: usize,
    cdr: bool,
    big_endian: bool,
}

impl<'a> WireReader<'a> {
    pub fn new(buf: &'a [u8], encoding: Encoding) -> Result<Self, WireError> {
        match encoding {
            Encoding::Ros1 => Ok(Self {
                buf,
                pos: 0,
                origin: 0,
                cdr: false,
                big_endian: false,
            }),
            Encoding::Cdr => {
                if buf.len() < 4 {
                    return Err(WireError {
                        offset: 0,
                        reason: "shorter than the CDR encapsulation header".into(),
                    });
                }
                let big_endian = match buf.get(..2) {
                    Some([0, 0]) => true,
                    Some([0, 1]) => false,
                    Some(other) => {
                        return Err(WireError {
                            offset: 0,
                            reason: format!(
                                "CDR encapsulation {other:02x?} is not plain CDR (00 00 or 00 01)"
                            ),
                        })
                    }
                    None => {
                        return Err(WireError {
                            offset: 0,
                            reason: "shorter than the CDR encapsulation header".into(),
                        })
                    }
                };
                Ok(Self {
                    buf,
                    pos: 4,
                    origin: 4,
                    cdr: true,
                    big_endian,
                })
            }
        }
    }

    pub fn offset(&self) -> usize {
        self.pos
    }

    pub fn error(&self, reason: impl Into<String>) -> WireError {
        WireError {
            offset: self.pos,
            reason: reason.into(),
        }
    }

    fn align(&mut self, size: usize) {
        if self.cdr {
            let rel = self.pos - self.origin;
            // Never past the end: an error then names a byte of the message.
            self.pos = (self.pos + (size - rel % size) % size).min(self.buf.len());
        }
    }

    pub fn bytes(&mut self, len: usize) -> Result<&'a [u8], WireError> {
        let end = self
            .pos
            .checked_add(len)
            .filter(|&end| end <= self.buf.len())
            .ok_or_else(|| {
                self.error(format!(
                    "{len} bytes wanted, {} left",
                    self.buf.len().saturating_sub(self.pos)
                ))
            })?;
        let out = &self.buf[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        self.align(N);
        let mut out = [0; N];
        out.copy_from_slice(self.bytes(N)?);
        if self.big_endian {
            out.reverse();
        }
        Ok(out)
    }

    pub fn u8(&mut self) -> Result<u8, WireError> {
        Ok(self.array::<1>()?[0])
    }

    pub fn u16(&mut self) -> Result<u16, WireError> {
        self.array().map(u16::from_le_bytes)
    }

    pub fn u32(&mut self) -> Result<u32, WireError> {
        self.array().map(u32::from_le_bytes)
    }

    pub fn i32(&mut self) -> Result<i32, WireError> {
        self.array().map(i32::from_le_bytes)
    }

    pub fn f64(&mut self) -> Result<f64, WireError> {
        self.array().map(f64::from_le_bytes)
    }

    pub fn f64s<const N: usize>(&mut self) -> Result<[f64; N], WireError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// A sequence's element count, checked against what is left (`min_size` bytes
    /// per element) so a corrupt count cannot ask for gigabytes.
    pub fn len(&mut self, min_size: usize) -> Result<usize, WireError> {
        let at = self.pos;
        let n = self.u32()? as usize;
        let left = self.buf.len().saturating_sub(self.pos);
        if n.saturating_mul(min_size.max(1)) > left {
            return Err(WireError {
                offset: at,
                reason: format!("a sequence of {n} elements, but only {left} bytes are left"),
            });
        }
        Ok(n)
    }

    pub fn string(&mut self) -> Result<String, WireError> {
        let at = self.pos;
        let n = self.len(1)?;
        let mut raw = self.bytes(n)?;
        if self.cdr {
            // CDR counts the terminating NUL.
            raw = raw.strip_suffix(&[0]).unwrap_or(raw);
        }
        String::from_utf8(raw.to_vec()).map_err(|_| WireError {
            offset: at,
            reason: "a string that is not UTF-8".into(),
        })
    }
}

/// CDR (little-endian) writer for the messages pylonloc records.
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        Self {
            buf: vec![0, 1, 0, 0],
        }
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, size: usize) {
        let rel = self.buf.len() - 4;
        let pad = (size - rel % size) % size;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64s(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }

    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `uint8[]`: its length, then the bytes.
    pub fn byte_seq(&mut self, len: usize, fill: impl FnOnce(&mut Vec<u8>)) {
        self.u32(len as u32);
        let start = self.buf.len();
        fill(&mut self.buf);
        debug_assert_eq!(self.buf.len() - start, len);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_from_the_end_of_the_encapsulation_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u32(9);
        let bytes = w.into_bytes();
        // 4 header + 1 + 7 padding + 8 + 4 + 3 + 1 padding + 4
        assert_eq!(bytes.len(), 32);
        let mut r = WireReader::new(&bytes, Encoding::Cdr).unwrap();
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.string().unwrap(), "ab");
        assert_eq!(r.u32().unwrap(), 9);
    }

    #[test]
    fn a_corrupt_length_is_an_error_at_its_offset_not_an_allocation() {
        let mut bytes = vec![0u8; 2];
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        let mut r = WireReader::new(&bytes, Encoding::Ros1).unwrap();
        r.u16().unwrap();
        let e = r.string().unwrap_err();
        assert_eq!(e.offset, 2);
        assert!(e.reason.contains("4294967295 elements"), "{e}");
        assert!(WireReader::new(&[0, 7, 0, 0], Encoding::Cdr).is_err());
        // Fuzz finding: a 3-byte message passed the header check and read past its end.
        let e = WireReader::new(&[0, 0, 0x2e], Encoding::Cdr).err().unwrap();
        assert_eq!(e.offset, 0);
        // Fuzz finding: alignment padding past the end gave an offset beyond it.
        let mut r = WireReader::new(&[0, 1, 0, 0, 7], Encoding::Cdr).unwrap();
        r.u8().unwrap();
        assert_eq!(r.u32().unwrap_err().offset, 5);
    }
}
