//! The 64-bit FNV-1a hash (Fowler, Noll, Vo): stable across builds and machines, unlike
//! `std`'s hasher, for the digests that tell farm chunks of different sequences apart
//! (ARCHITECTURE.md D18) and that key values kept with their source (D22). Not a
//! defence against a chosen collision.

/// FNV-1a's state; [`Fnv1a::write_word`] is its step on a 64-bit word instead of a byte.
pub(crate) struct Fnv1a(pub(crate) u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    const PRIME: u64 = 0x0100_0000_01b3;

    /// Each byte, one step each.
    pub(crate) fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(Self::PRIME);
        }
    }

    /// One 64-bit word as one step.
    pub(crate) fn write_word(&mut self, word: u64) {
        self.0 = (self.0 ^ word).wrapping_mul(Self::PRIME);
    }

    /// The whole little-endian words of `bytes`, one step each; the bytes left over
    /// (fewer than eight), for the next call or for [`Fnv1a::write_tail`].
    pub(crate) fn write_words<'a>(&mut self, bytes: &'a [u8]) -> &'a [u8] {
        let words = bytes.chunks_exact(8);
        let rest = words.remainder();
        for w in words {
            self.write_word(u64::from_le_bytes([
                w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7],
            ]));
        }
        rest
    }

    /// The bytes left after the whole words, as one word padded with zeros, then the
    /// length `len` of all the bytes (so that trailing zero bytes are not lost in the
    /// padding).
    pub(crate) fn write_tail(&mut self, rest: &[u8], len: u64) {
        if !rest.is_empty() {
            let mut w = [0u8; 8];
            w[..rest.len()].copy_from_slice(rest);
            self.write_word(u64::from_le_bytes(w));
        }
        self.write_word(len);
    }
}

/// FNV-1a over the 64-bit little-endian words of `bytes`, the last padded with zeros, and
/// their length.
pub(crate) fn words_digest(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a::default();
    let rest = h.write_words(bytes);
    h.write_tail(rest, bytes.len() as u64);
    h.0
}
