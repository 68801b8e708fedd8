//! The cell-key hasher.
//!
//! A cell key is three `i32`s (12 bytes). General byte hashers such as
//! FxHash read those 12 bytes as two overlapping 8-byte words. When the key
//! was just written field by field (every decoded or computed key is), such a
//! wide load cannot be forwarded from the store buffer and waits for all
//! earlier stores to retire, including the previous insert's cache-missing
//! table writes. That serialises the inserts on memory latency: a map
//! load measured 50 MB/s through the extension against 390 MB/s when the
//! compiler happened to keep the key in registers. This hasher reads the
//! key one 4-byte word at a time, so every load matches one store and
//! inserts overlap again; the three words are mixed side by side and
//! finished with one folded multiply, a short dependency chain for the
//! lookup of every run of every beam.

use std::hash::{BuildHasherDefault, Hasher};

const K: u64 = 0x9E37_79B9_7F4A_7C15;
const K2: u64 = 0xC2B2_AE3D_27D4_EB4F;
const K3: u64 = 0x1656_67B1_9E37_79F9;
const K4: u64 = 0x243F_6A88_85A3_08D3;
const K5: u64 = 0x1319_8A2E_0370_7345;

/// Word-at-a-time multiplicative hasher with a folded-multiply finaliser,
/// so the low bits (the table index) depend on every bit of every axis.
#[derive(Default, Clone, Copy, Debug)]
pub struct KeyHasher(u64);

impl KeyHasher {
    #[inline(always)]
    fn word(&mut self, w: u64) {
        self.0 = (self.0.rotate_left(5) ^ w).wrapping_mul(K);
    }
}

impl Hasher for KeyHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        if let [a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3] = *bytes {
            // A cell key: three words mixed side by side (independent
            // multiplies, so a short dependency chain), each read on its own.
            let a = u64::from(u32::from_le_bytes([a0, a1, a2, a3]));
            let b = u64::from(u32::from_le_bytes([b0, b1, b2, b3]));
            let c = u64::from(u32::from_le_bytes([c0, c1, c2, c3]));
            self.0 ^= a.wrapping_mul(K)
                ^ b.wrapping_mul(K2).rotate_left(21)
                ^ c.wrapping_mul(K3).rotate_left(42);
            return;
        }
        let mut chunks = bytes.chunks_exact(4);
        for c in &mut chunks {
            self.word(u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64);
        }
        for &b in chunks.remainder() {
            self.word(b as u64 | 0x100);
        }
    }

    #[inline]
    fn write_u32(&mut self, i: u32) {
        self.word(i as u64);
    }

    #[inline]
    fn write_usize(&mut self, i: usize) {
        self.word(i as u64);
    }

    /// A folded 64 x 64 -> 128-bit multiply: every output bit, the low ones
    /// (the table index) too, depends on every input bit.
    #[inline]
    fn finish(&self) -> u64 {
        let m = u128::from(self.0 ^ K4) * u128::from(K5);
        (m as u64) ^ ((m >> 64) as u64)
    }
}

/// The map's hasher builder.
pub type BuildKeyHasher = BuildHasherDefault<KeyHasher>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::BuildHasher;

    fn h(k: [i32; 3]) -> u64 {
        BuildKeyHasher::default().hash_one(k)
    }

    #[test]
    fn low_bits_spread_over_neighbouring_keys() {
        // Table indices are the low bits: a 64 x 64 x 16 block of
        // neighbouring keys must fill a 2^16-bucket table nearly uniformly.
        let mut seen = vec![0u32; 1 << 16];
        for x in 0..64 {
            for y in 0..64 {
                for z in -8..8 {
                    seen[(h([x, y, z]) & 0xffff) as usize] += 1;
                }
            }
        }
        let empty = seen.iter().filter(|&&c| c == 0).count() as f64 / seen.len() as f64;
        // A uniform hash leaves e^-1 = 36.8% of buckets empty.
        assert!((empty - 0.368).abs() < 0.02, "empty share {empty}");
        assert_ne!(h([1, 0, 0]), h([0, 1, 0]));
        assert_ne!(h([0, 0, 1]), h([0, 0, -1]));
    }

    /// The hasher as its comments state it, written out independently: a word
    /// is `(state rotl 5 ^ w) * K`, a 12-byte key is three words mixed side by
    /// side into the state, a byte left over is the word `b | 0x100`, and the
    /// result is the folded 128-bit product of `(state ^ K4) * K5`.
    fn word(s: u64, w: u64) -> u64 {
        (s.rotate_left(5) ^ w).wrapping_mul(K)
    }

    fn fold(s: u64) -> u64 {
        let m = u128::from(s ^ K4) * u128::from(K5);
        (m as u64) ^ ((m >> 64) as u64)
    }

    #[test]
    fn a_key_hashes_as_its_length_word_then_its_three_axes_side_by_side() {
        for k in [[0, 0, 0], [1, 2, 3], [-1, 0, 7], [i32::MIN, i32::MAX, -8]] {
            // [i32; 3] hashes its length (3) as a usize word, then its 12 bytes.
            let s = word(0, 3);
            let [a, b, c] = k.map(|v| u64::from(v as u32));
            let s = s
                ^ a.wrapping_mul(K)
                ^ b.wrapping_mul(K2).rotate_left(21)
                ^ c.wrapping_mul(K3).rotate_left(42);
            assert_eq!(h(k), fold(s), "{k:?}");
        }
    }

    #[test]
    fn other_writes_take_one_word_at_a_time_and_tag_left_over_bytes() {
        let mut x = KeyHasher::default();
        x.write_u32(0xdead_beef);
        x.write_usize(5);
        x.write_usize(usize::MAX);
        let all = usize::MAX as u64;
        assert_eq!(x.finish(), fold(word(word(word(0, 0xdead_beef), 5), all)));
        // Five bytes: one 4-byte word, then the fifth as a tagged word, so a
        // trailing zero byte still changes the hash.
        let mut y = KeyHasher::default();
        y.write(&[1, 2, 3, 4, 0]);
        let w = u64::from(u32::from_le_bytes([1, 2, 3, 4]));
        assert_eq!(y.finish(), fold(word(word(0, w), 0x100)));
        let mut z = KeyHasher::default();
        z.write(&[1, 2, 3, 4]);
        assert_eq!(z.finish(), fold(word(0, w)));
        assert_ne!(y.finish(), z.finish());
    }
}
