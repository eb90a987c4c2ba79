//! SplitMix64 (Steele, Lea and Flood, "Fast splittable pseudorandom number generators", OOPSLA
//! 2014; Vigna's reference `splitmix64.c`): the one seeding primitive of palpate. The device models
//! seed their generators with it, and the world, the fault campaign and the experiment derive each
//! part's seed from one printed seed with [`mix`].

/// The golden-ratio increment of the SplitMix64 stream (2⁶⁴ / φ, odd).
pub const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's finaliser (the "mix64" variant 13 of Stafford): a bijection on `u64` whose output
/// bits each depend on every input bit.
#[inline]
#[must_use]
pub const fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The SplitMix64 stream: the state advances by [`GAMMA`], each output is its [`mix`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A stream from `seed` (every seed is valid).
    #[must_use]
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix(self.state)
    }

    /// A uniform number in `[0, 1)` with 53 random bits.
    #[inline]
    pub fn next_unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1_u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_matches_the_reference_outputs() {
        // splitmix64.c with x = 1234567: the first outputs.
        let mut s = SplitMix64::new(1_234_567);
        assert_eq!(s.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(s.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(s.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn mix_is_not_the_identity_and_spreads_one_bit() {
        assert_ne!(mix(1), 1);
        assert!((mix(0) ^ mix(1)).count_ones() > 16);
    }
}
