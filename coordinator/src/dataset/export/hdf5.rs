//! A minimal HDF5 writer that streams: every object is written once, in order, and only its
//! address is kept, so memory stays flat however many episodes a file holds.
//!
//! Why ours: rust-hdf5 (the pure-Rust writer used before) keeps every object header in memory
//! until the file is closed and its cost per object grows with the file (a 10× dataset took
//! 7.6× the memory and 150× the time); libhdf5 would make its system library a run-time
//! dependency of the binary and of the Python wheel. robomimic needs only a small part of the
//! format, written here from the HDF5 File Format Specification (version 3.0):
//!
//! * superblock version 2 (8-byte offsets and lengths, Jenkins lookup3 checksum), rewritten at
//!   the end with the root group's address and the end of file;
//! * version 2 object headers, one chunk, no times (so the same input gives the same bytes);
//! * groups in the "compact" link storage: a Link Info message (no heap, no index), a Group
//!   Info message and one Link message per child, which must be written before the group;
//! * datasets with contiguous storage, little-endian integers and IEEE floats, fixed-length
//!   strings, and attributes (scalars and fixed-length strings) in the object header.
//!
//! h5py reads the result (tests/py/check_robomimic.py compares it value for value with the
//! MCAP file).

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

const SIGNATURE: [u8; 8] = *b"\x89HDF\r\n\x1a\n";
const UNDEFINED: u64 = u64::MAX;
const SUPERBLOCK_LEN: u64 = 48;
/// A header message's size is a 16-bit field.
const MAX_MESSAGE: usize = u16::MAX as usize;

/// The element types written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// IEEE 754 binary32.
    F32,
    /// IEEE 754 binary64.
    F64,
    /// Signed 64-bit integer.
    I64,
    /// Unsigned integer of 1, 2, 4 or 8 bytes.
    Unsigned(u8),
    /// ASCII string of this many bytes, null-padded (numpy `S<n>`).
    FixedString(u32),
}

impl Dtype {
    /// Bytes per element.
    pub fn size(self) -> u32 {
        match self {
            Dtype::F32 => 4,
            Dtype::F64 | Dtype::I64 => 8,
            Dtype::Unsigned(n) => n as u32,
            Dtype::FixedString(n) => n,
        }
    }

    /// The Datatype message (type 3).
    fn message(self) -> Vec<u8> {
        let mut m = Vec::with_capacity(24);
        let size = self.size();
        match self {
            Dtype::F32 | Dtype::F64 => {
                let (sign, exp_loc, exp_size, mant_size, bias) = if self == Dtype::F32 {
                    (31u8, 23u8, 8u8, 23u8, 127u32)
                } else {
                    (63, 52, 11, 52, 1023)
                };
                // Version 1, class 1 (floating point); little-endian, mantissa normalised
                // with an implied leading bit (2 << 4), the sign bit's position.
                m.extend_from_slice(&[0x11, 0x20, sign, 0]);
                m.extend_from_slice(&size.to_le_bytes());
                m.extend_from_slice(&0u16.to_le_bytes());
                m.extend_from_slice(&((size * 8) as u16).to_le_bytes());
                m.extend_from_slice(&[exp_loc, exp_size, 0, mant_size]);
                m.extend_from_slice(&bias.to_le_bytes());
            }
            Dtype::I64 | Dtype::Unsigned(_) => {
                // Version 1, class 0 (fixed point); little-endian, bit 3 = signed.
                let signed = if self == Dtype::I64 { 0x08 } else { 0 };
                m.extend_from_slice(&[0x10, signed, 0, 0]);
                m.extend_from_slice(&size.to_le_bytes());
                m.extend_from_slice(&0u16.to_le_bytes());
                m.extend_from_slice(&((size * 8) as u16).to_le_bytes());
            }
            Dtype::FixedString(_) => {
                // Version 1, class 3 (string); padding 1 = null pad, character set ASCII.
                m.extend_from_slice(&[0x13, 0x01, 0, 0]);
                m.extend_from_slice(&size.to_le_bytes());
            }
        }
        m
    }
}

/// The Dataspace message (type 1, version 2): scalar for `None`, else simple with `dims`.
fn dataspace(dims: Option<&[u64]>) -> Vec<u8> {
    match dims {
        None => vec![2, 0, 0, 0],
        Some(d) => {
            let mut m = vec![2, d.len() as u8, 0, 1];
            for x in d {
                m.extend_from_slice(&x.to_le_bytes());
            }
            m
        }
    }
}

/// An attribute: a scalar number or a fixed-length string.
#[derive(Debug, Clone)]
pub struct Attr {
    name: String,
    dtype: Dtype,
    value: Vec<u8>,
}

impl Attr {
    /// A signed 64-bit scalar.
    pub fn i64(name: &str, v: i64) -> Self {
        Self::raw(name, Dtype::I64, v.to_le_bytes().to_vec())
    }

    /// An unsigned 64-bit scalar.
    pub fn u64(name: &str, v: u64) -> Self {
        Self::raw(name, Dtype::Unsigned(8), v.to_le_bytes().to_vec())
    }

    /// An unsigned 32-bit scalar.
    pub fn u32(name: &str, v: u32) -> Self {
        Self::raw(name, Dtype::Unsigned(4), v.to_le_bytes().to_vec())
    }

    /// An unsigned 8-bit scalar.
    pub fn u8(name: &str, v: u8) -> Self {
        Self::raw(name, Dtype::Unsigned(1), vec![v])
    }

    /// A string, stored as a fixed-length ASCII (h5py: `bytes`) of its length (at least 1).
    pub fn string(name: &str, s: &str) -> Self {
        let mut v = s.as_bytes().to_vec();
        if v.is_empty() {
            v.push(0);
        }
        Self::raw(name, Dtype::FixedString(v.len() as u32), v)
    }

    fn raw(name: &str, dtype: Dtype, value: Vec<u8>) -> Self {
        Self {
            name: name.to_string(),
            dtype,
            value,
        }
    }

    /// The Attribute message (type 12, version 3).
    fn message(&self) -> Vec<u8> {
        let dt = self.dtype.message();
        let ds = dataspace(None);
        let mut m = vec![3, 0];
        m.extend_from_slice(&((self.name.len() + 1) as u16).to_le_bytes());
        m.extend_from_slice(&(dt.len() as u16).to_le_bytes());
        m.extend_from_slice(&(ds.len() as u16).to_le_bytes());
        m.push(0); // the name's character set: ASCII
        m.extend_from_slice(self.name.as_bytes());
        m.push(0);
        m.extend_from_slice(&dt);
        m.extend_from_slice(&ds);
        m.extend_from_slice(&self.value);
        m
    }
}

/// An HDF5 file being written front to back.
#[derive(Debug)]
pub struct H5Writer {
    out: BufWriter<File>,
    pos: u64,
}

impl H5Writer {
    /// Creates `path` (truncating it) with room for the superblock.
    pub fn create(path: &Path) -> io::Result<Self> {
        let mut w = Self {
            out: BufWriter::with_capacity(1 << 20, File::create(path)?),
            pos: 0,
        };
        w.put(&[0u8; SUPERBLOCK_LEN as usize])?;
        Ok(w)
    }

    fn put(&mut self, b: &[u8]) -> io::Result<u64> {
        let at = self.pos;
        self.out.write_all(b)?;
        self.pos += b.len() as u64;
        Ok(at)
    }

    /// Writes an object header holding `messages` (type, data); returns its address.
    fn object(&mut self, messages: &[(u8, Vec<u8>)]) -> io::Result<u64> {
        let mut body = Vec::new();
        for (kind, data) in messages {
            if data.len() > MAX_MESSAGE {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!(
                        "an HDF5 header message of type {kind} would hold {} bytes (at most {MAX_MESSAGE})",
                        data.len()
                    ),
                ));
            }
            body.push(*kind);
            body.extend_from_slice(&(data.len() as u16).to_le_bytes());
            body.push(0); // message flags
            body.extend_from_slice(data);
        }
        // "OHDR", version 2, flags 2: the chunk's size is a 4-byte field; no times, no
        // attribute phase change values.
        let mut h = Vec::with_capacity(body.len() + 14);
        h.extend_from_slice(b"OHDR");
        h.extend_from_slice(&[2, 2]);
        h.extend_from_slice(&(body.len() as u32).to_le_bytes());
        h.extend_from_slice(&body);
        let sum = lookup3(&h);
        h.extend_from_slice(&sum.to_le_bytes());
        self.put(&h)
    }

    /// Writes a dataset of `dims` elements of `dtype` from `data` (little-endian element bytes,
    /// row-major); returns its object header's address.
    pub fn dataset(
        &mut self,
        dtype: Dtype,
        dims: &[u64],
        data: &[u8],
        attrs: &[Attr],
    ) -> io::Result<u64> {
        let want: u64 = dims.iter().product::<u64>() * dtype.size() as u64;
        if want != data.len() as u64 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "a dataset of shape {dims:?} needs {want} bytes, got {}",
                    data.len()
                ),
            ));
        }
        let addr = if data.is_empty() {
            UNDEFINED
        } else {
            self.put(data)?
        };
        // Data Layout message version 3, class 1 (contiguous): address and size.
        let mut layout = vec![3, 1];
        layout.extend_from_slice(&addr.to_le_bytes());
        layout.extend_from_slice(&(data.len() as u64).to_le_bytes());
        // Fill Value message version 3: allocated late, fill written if set, none set.
        let fill = vec![3, 0x0a];
        let mut msgs = vec![
            (1, dataspace(Some(dims))),
            (3, dtype.message()),
            (5, fill),
            (8, layout),
        ];
        msgs.extend(attrs.iter().map(|a| (12, a.message())));
        self.object(&msgs)
    }

    /// Writes a group whose children (already written) are `links` (name, object header
    /// address); returns its object header's address.
    pub fn group(&mut self, links: &[(&str, u64)], attrs: &[Attr]) -> io::Result<u64> {
        // Link Info message version 0: no creation order; no fractal heap and no name index
        // (the links are the messages below).
        let mut linfo = vec![0, 0];
        linfo.extend_from_slice(&UNDEFINED.to_le_bytes());
        linfo.extend_from_slice(&UNDEFINED.to_le_bytes());
        let mut msgs = vec![(2, linfo), (10, vec![0, 0])];
        for (name, addr) in links {
            // Link message version 1, a hard link (the type field left out); the name's length
            // in a 1- or 2-byte field.
            let n = name.len();
            let mut m = if n < 256 {
                vec![1, 0, n as u8]
            } else {
                let mut m = vec![1, 1];
                m.extend_from_slice(&(n as u16).to_le_bytes());
                m
            };
            m.extend_from_slice(name.as_bytes());
            m.extend_from_slice(&addr.to_le_bytes());
            msgs.push((6, m));
        }
        msgs.extend(attrs.iter().map(|a| (12, a.message())));
        self.object(&msgs)
    }

    /// Writes the superblock naming `root` the root group and flushes the file.
    pub fn finish(mut self, root: u64) -> io::Result<()> {
        let eof = self.pos;
        let mut sb = Vec::with_capacity(SUPERBLOCK_LEN as usize);
        sb.extend_from_slice(&SIGNATURE);
        // Version 2, 8-byte offsets and lengths, no consistency flags.
        sb.extend_from_slice(&[2, 8, 8, 0]);
        sb.extend_from_slice(&0u64.to_le_bytes()); // base address
        sb.extend_from_slice(&UNDEFINED.to_le_bytes()); // no superblock extension
        sb.extend_from_slice(&eof.to_le_bytes());
        sb.extend_from_slice(&root.to_le_bytes());
        let sum = lookup3(&sb);
        sb.extend_from_slice(&sum.to_le_bytes());
        self.out.seek(SeekFrom::Start(0))?;
        self.out.write_all(&sb)?;
        let f = self.out.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()
    }
}

/// Bob Jenkins' lookup3 `hashlittle` with seed 0: the checksum of HDF5's metadata.
pub fn lookup3(key: &[u8]) -> u32 {
    fn mix(a: &mut u32, b: &mut u32, c: &mut u32) {
        *a = a.wrapping_sub(*c) ^ c.rotate_left(4);
        *c = c.wrapping_add(*b);
        *b = b.wrapping_sub(*a) ^ a.rotate_left(6);
        *a = a.wrapping_add(*c);
        *c = c.wrapping_sub(*b) ^ b.rotate_left(8);
        *b = b.wrapping_add(*a);
        *a = a.wrapping_sub(*c) ^ c.rotate_left(16);
        *c = c.wrapping_add(*b);
        *b = b.wrapping_sub(*a) ^ a.rotate_left(19);
        *a = a.wrapping_add(*c);
        *c = c.wrapping_sub(*b) ^ b.rotate_left(4);
        *b = b.wrapping_add(*a);
    }
    fn last(a: &mut u32, b: &mut u32, c: &mut u32) {
        *c = (*c ^ *b).wrapping_sub(b.rotate_left(14));
        *a = (*a ^ *c).wrapping_sub(c.rotate_left(11));
        *b = (*b ^ *a).wrapping_sub(a.rotate_left(25));
        *c = (*c ^ *b).wrapping_sub(b.rotate_left(16));
        *a = (*a ^ *c).wrapping_sub(c.rotate_left(4));
        *b = (*b ^ *a).wrapping_sub(a.rotate_left(14));
        *c = (*c ^ *b).wrapping_sub(b.rotate_left(24));
    }
    let word = |k: &[u8], i: usize| {
        let mut w = [0u8; 4];
        let end = (i + 4).min(k.len());
        if i < end {
            w[..end - i].copy_from_slice(&k[i..end]);
        }
        u32::from_le_bytes(w)
    };
    let init = 0xdead_beef_u32.wrapping_add(key.len() as u32);
    let (mut a, mut b, mut c) = (init, init, init);
    let mut k = key;
    while k.len() > 12 {
        a = a.wrapping_add(word(k, 0));
        b = b.wrapping_add(word(k, 4));
        c = c.wrapping_add(word(k, 8));
        mix(&mut a, &mut b, &mut c);
        k = &k[12..];
    }
    if k.is_empty() {
        return c;
    }
    // The tail, zero-padded to 12 bytes (zeros add nothing).
    a = a.wrapping_add(word(k, 0));
    b = b.wrapping_add(word(k, 4));
    c = c.wrapping_add(word(k, 8));
    last(&mut a, &mut b, &mut c);
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference values of lookup3.c's own driver (`hashlittle(s, len, 0)`).
    #[test]
    fn lookup3_matches_the_reference() {
        assert_eq!(lookup3(b""), 0xdead_beef);
        assert_eq!(lookup3(b"Four score and seven years ago"), 0x1777_0551);
    }

    #[test]
    fn a_dataset_of_the_wrong_size_is_refused() {
        let dir = std::env::temp_dir().join(format!("vfaug-h5-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("mkdir");
        let mut w = H5Writer::create(&dir.join("x.h5")).expect("create");
        let e = w
            .dataset(Dtype::F32, &[2, 3], &[0u8; 20], &[])
            .expect_err("20 bytes for 6 floats");
        assert!(e.to_string().contains("needs 24 bytes"), "{e}");
        let big = Attr::string("big", &"x".repeat(70_000));
        let e = w.group(&[], &[big]).expect_err("too big a message");
        assert!(e.to_string().contains("at most 65535"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
