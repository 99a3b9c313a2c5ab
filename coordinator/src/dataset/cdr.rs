//! Little-endian CDR, the encoding of ros2msg messages: an encoder for the writer and the
//! Foxglove messages, a decoder for the reader.

/// A little-endian CDR encoder (alignment relative to the end of the 4-byte encapsulation).
#[derive(Debug)]
pub(crate) struct Cdr(pub(crate) Vec<u8>);

impl Cdr {
    pub(crate) fn new() -> Self {
        Self(vec![0x00, 0x01, 0x00, 0x00])
    }
    /// Empties the message for the next one, keeping its buffer: a dataset's steps are encoded
    /// one after another into one allocation.
    pub(crate) fn reset(&mut self) {
        self.0.truncate(4);
    }
    pub(crate) fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn i32(&mut self, v: i32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn u64(&mut self, v: u64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn f32s(&mut self, v: &[f32]) {
        self.align(4);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub(crate) fn f64s(&mut self, v: &[f64]) {
        self.align(8);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    pub(crate) fn bool(&mut self, v: bool) {
        self.0.push(v as u8);
    }
    pub(crate) fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
}

/// A CDR decoder matching [`Cdr`].
pub(crate) struct CdrReader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    pub(crate) fn new(b: &'a [u8]) -> crate::Result<Self> {
        crate::ensure!(
            b.len() >= 4 && b[..2] == [0x00, 0x01],
            "not a little-endian CDR message"
        );
        Ok(Self { b, at: 4 })
    }
    pub(crate) fn align(&mut self, n: usize) {
        while !(self.at - 4).is_multiple_of(n) {
            self.at += 1;
        }
    }
    pub(crate) fn take(&mut self, n: usize) -> crate::Result<&'a [u8]> {
        crate::ensure!(self.at + n <= self.b.len(), "message ends early");
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    pub(crate) fn u32(&mut self) -> crate::Result<u32> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take(4)?.try_into()?))
    }
    pub(crate) fn u64(&mut self) -> crate::Result<u64> {
        self.align(8);
        Ok(u64::from_le_bytes(self.take(8)?.try_into()?))
    }
    pub(crate) fn f32s(&mut self, out: &mut [f32]) -> crate::Result<()> {
        self.align(4);
        for v in out.iter_mut() {
            *v = f32::from_le_bytes(self.take(4)?.try_into()?);
        }
        Ok(())
    }
    pub(crate) fn bool(&mut self) -> crate::Result<bool> {
        Ok(self.take(1)?[0] != 0)
    }
    pub(crate) fn string(&mut self) -> crate::Result<String> {
        let n = self.u32()? as usize;
        crate::ensure!(n >= 1, "string without terminator");
        let s = self.take(n)?;
        Ok(String::from_utf8(s[..n - 1].to_vec())?)
    }
}
