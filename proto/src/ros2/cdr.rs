//! XCDR1 (plain CDR), little-endian, as ROS 2 serializes messages: the
//! 4-byte encapsulation header `00 01 00 00`, then the fields in order,
//! each aligned to its size counted from the end of the header; a string
//! is a `u32` length that counts its NUL, the bytes and the NUL; a
//! sequence is a `u32` count and its elements.

/// Writes one message.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter::new()
    }
}

impl CdrWriter {
    pub fn new() -> CdrWriter {
        let mut buf = Vec::with_capacity(128);
        buf.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        CdrWriter { buf }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.buf.push(u8::from(v));
        self
    }

    /// A `byte` (an octet).
    pub fn byte(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        v.iter().for_each(|x| {
            self.f64(*x);
        });
        self
    }

    /// A string (an interior NUL would end it early for a C reader: none
    /// of ours has one, the wire's limits refuse control characters).
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// The length of a sequence, before its elements.
    pub fn count(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }

    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one message.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// Why bytes are not a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    #[error("not little-endian CDR (the encapsulation header is {0:02x?})")]
    Header(Vec<u8>),
    #[error("the message ends at byte {0}, before its fields do")]
    Short(usize),
    #[error("a string at byte {0} is not NUL-terminated UTF-8")]
    BadString(usize),
}

impl<'a> CdrReader<'a> {
    pub fn new(buf: &'a [u8]) -> Result<CdrReader<'a>, CdrError> {
        match buf.get(..4) {
            Some([0x00, 0x01, _, _]) => Ok(CdrReader { buf, pos: 4 }),
            h => Err(CdrError::Header(h.unwrap_or(buf).to_vec())),
        }
    }

    fn take(&mut self, align: usize, n: usize) -> Result<&'a [u8], CdrError> {
        while !(self.pos - 4).is_multiple_of(align) {
            self.pos += 1;
        }
        let end = self.pos + n;
        let s = self
            .buf
            .get(self.pos..end)
            .ok_or(CdrError::Short(self.buf.len()))?;
        self.pos = end;
        Ok(s)
    }

    pub fn bool(&mut self) -> Result<bool, CdrError> {
        Ok(self.take(1, 1)?[0] != 0)
    }

    pub fn u32(&mut self) -> Result<u32, CdrError> {
        let b = self.take(4, 4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(self.u32()? as i32)
    }

    pub fn f64(&mut self) -> Result<f64, CdrError> {
        let b = self.take(8, 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    pub fn string(&mut self) -> Result<String, CdrError> {
        let at = self.pos;
        let n = self.u32()? as usize;
        let b = self.take(1, n)?;
        match b.split_last() {
            Some((0, s)) => std::str::from_utf8(s)
                .map(str::to_owned)
                .map_err(|_| CdrError::BadString(at)),
            _ => Err(CdrError::BadString(at)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strings_are_counted_with_their_nul_and_doubles_aligned_after_the_header() {
        let mut w = CdrWriter::new();
        w.i32(1).u32(2).string("armor").f64(1.0);
        let b = w.finish();
        assert_eq!(
            b[..22],
            [
                0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 6, 0, 0, 0, b'a', b'r', b'm', b'o', b'r', 0
            ]
        );
        // 18 bytes of data, padded to 24: the double starts at byte 28.
        assert_eq!(b.len(), 36);
        assert_eq!(b[28..], 1.0f64.to_le_bytes());
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!((r.i32().unwrap(), r.u32().unwrap()), (1, 2));
        assert_eq!(r.string().unwrap(), "armor");
        assert_eq!(r.f64().unwrap(), 1.0);
        assert_eq!(r.f64(), Err(CdrError::Short(36)));
        assert!(matches!(
            CdrReader::new(&[0, 0, 0, 0]),
            Err(CdrError::Header(_))
        ));
    }
}
