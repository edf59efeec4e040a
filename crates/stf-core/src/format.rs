//! The binary container shared by every stf file (`.stfx` features, `.stf` clips).
//!
//! ```text
//! offset  size  field
//! 0       4     magic  0x89 'S' 'T' 'F'   (the high byte catches 7-bit and text-mode damage)
//! 4       4     kind   b"FEAT" | b"CLIP"
//! 8       4     format version, u32 little-endian
//! 12      8     body length in bytes, u64 little-endian
//! 20      4     CRC-32 (IEEE) of the body, u32 little-endian
//! 24      ...   body: bincode 2, fixed-width little-endian integers, serde encoding
//! ```
//!
//! Decoding checks, in order: size of the header, magic, kind, version, that the body length
//! equals the bytes that follow, the checksum, then decodes. Allocation while decoding is
//! bounded by the body: sequences grow only as their elements are read (serde's cautious
//! size hint), and bodies hold no `String` (whose decoder would reserve the declared length
//! up front): text is stored as [`Text`], a byte sequence.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The first four bytes of every stf file.
pub const MAGIC: [u8; 4] = [0x89, b'S', b'T', b'F'];
/// The header's length in bytes; the body starts here.
pub const HEADER_LEN: usize = 24;

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
}

/// Wraps `body` in the container.
pub fn encode_container(kind: [u8; 4], version: u32, body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + body.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&kind);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
    out.extend_from_slice(body);
    out
}

/// Checks the container and returns its body.
pub fn decode_container(bytes: &[u8], kind: [u8; 4], version: u32) -> Result<&[u8]> {
    if bytes.len() < HEADER_LEN {
        return Err(Error::corrupt(format!(
            "{} bytes is shorter than the {HEADER_LEN}-byte header",
            bytes.len()
        )));
    }
    if bytes[0..4] != MAGIC {
        return Err(Error::corrupt("not an stf file (bad magic bytes)"));
    }
    if bytes[4..8] != kind {
        return Err(Error::corrupt(format!(
            "this is a '{}' file, expected '{}'",
            String::from_utf8_lossy(&bytes[4..8]),
            String::from_utf8_lossy(&kind)
        )));
    }
    let v = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if v != version {
        return Err(Error::corrupt(format!(
            "format version {v} is not supported (this build reads version {version})"
        )));
    }
    let mut len8 = [0u8; 8];
    len8.copy_from_slice(&bytes[12..20]);
    let len = u64::from_le_bytes(len8);
    let have = (bytes.len() - HEADER_LEN) as u64;
    if len != have {
        return Err(Error::corrupt(format!(
            "header says the body has {len} bytes, the file has {have}"
        )));
    }
    let crc = u32::from_le_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
    let body = &bytes[HEADER_LEN..];
    if crc32fast::hash(body) != crc {
        return Err(Error::corrupt("checksum mismatch: the file is damaged"));
    }
    Ok(body)
}

/// The format version in a container header, if the bytes start like an stf file.
pub fn version_of(bytes: &[u8]) -> Option<u32> {
    (bytes.len() >= HEADER_LEN && bytes[0..4] == MAGIC)
        .then(|| u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]))
}

/// `value` serialised (bincode) and wrapped in the container.
pub fn encode<T: Serialize>(kind: [u8; 4], version: u32, value: &T) -> Result<Vec<u8>> {
    let body = bincode::serde::encode_to_vec(value, config())
        .map_err(|e| Error::corrupt(format!("cannot encode: {e}")))?;
    Ok(encode_container(kind, version, &body))
}

/// Checks the container (see the module docs) and decodes its body, which must be used
/// up exactly; every failure is [`crate::ErrorKind::Corrupt`].
pub fn decode<T: DeserializeOwned>(bytes: &[u8], kind: [u8; 4], version: u32) -> Result<T> {
    let body = decode_container(bytes, kind, version)?;
    let (value, used) = bincode::serde::decode_from_slice(body, config())
        .map_err(|e| Error::corrupt(format!("cannot decode body: {e}")))?;
    if used != body.len() {
        return Err(Error::corrupt(format!(
            "{} unread bytes after the body",
            body.len() - used
        )));
    }
    Ok(value)
}

/// Text stored as a byte sequence (see the module docs for why not `String`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash)]
pub struct Text(pub String);

impl Serialize for Text {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.as_bytes().to_vec().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Text {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let b = Vec::<u8>::deserialize(d)?;
        String::from_utf8(b)
            .map(Text)
            .map_err(serde::de::Error::custom)
    }
}

impl From<&str> for Text {
    fn from(s: &str) -> Self {
        Text(s.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Sample {
        name: Text,
        values: Vec<u32>,
        x: Option<f64>,
    }

    fn sample() -> Sample {
        Sample {
            name: "drop".into(),
            values: (0..50).collect(),
            x: Some(1.5),
        }
    }

    #[test]
    fn round_trip() {
        let b = encode(*b"TEST", 3, &sample()).unwrap();
        assert_eq!(decode::<Sample>(&b, *b"TEST", 3).unwrap(), sample());
    }

    #[test]
    fn every_flip_and_truncation_is_an_error() {
        let b = encode(*b"TEST", 3, &sample()).unwrap();
        for i in 0..b.len() {
            for bit in 0..8 {
                let mut c = b.clone();
                c[i] ^= 1 << bit;
                assert!(
                    decode::<Sample>(&c, *b"TEST", 3).is_err(),
                    "flip byte {i} bit {bit}"
                );
            }
        }
        for n in 0..b.len() {
            assert!(
                decode::<Sample>(&b[..n], *b"TEST", 3).is_err(),
                "truncated to {n}"
            );
        }
        assert!(decode::<Sample>(&b, *b"CLIP", 3).is_err());
        assert!(decode::<Sample>(&b, *b"TEST", 4).is_err());
    }

    #[test]
    fn hostile_lengths_with_a_valid_checksum_do_not_allocate() {
        // A body that claims a sequence of 2^60 elements, wrapped with a correct CRC.
        let mut body = Vec::new();
        body.extend_from_slice(&(1u64 << 60).to_le_bytes());
        body.extend_from_slice(&[1, 2, 3]);
        let b = encode_container(*b"TEST", 3, &body);
        assert!(decode::<Sample>(&b, *b"TEST", 3).is_err());
        assert!(decode::<Vec<u64>>(&b, *b"TEST", 3).is_err());
    }
}
