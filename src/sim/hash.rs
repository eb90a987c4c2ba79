//! The world's trace hash: word-wise and platform-independent, over the hot items field by field and
//! over the rare ones through their serde data model ([`hash_serialized`]), so that no text is
//! formatted to hash an event.

use serde::Serialize;
use serde::ser;

/// The trace hash: word-wise, one 64 × 64 → 128-bit folded multiply (wyhash's "mum") per pair of
/// little-endian 64-bit words, so it is fast on a 1 kHz trace and the same on every platform.
pub(super) struct TraceHash {
    state: u64,
    pending: Option<u64>,
}

const HASH_K0: u64 = 0xa076_1d64_78bd_642f;
const HASH_K1: u64 = 0xe703_7ed1_a0b4_28db;

impl TraceHash {
    pub(super) fn new() -> Self {
        Self {
            state: 0x243f_6a88_85a3_08d3,
            pending: None,
        }
    }

    /// Mixes two words in. The rotated old state is folded back so that no word value can erase
    /// it.
    fn mix(&mut self, a: u64, b: u64) {
        let product = u128::from(a ^ self.state ^ HASH_K0) * u128::from(b ^ HASH_K1);
        self.state = (product as u64) ^ ((product >> 64) as u64) ^ self.state.rotate_left(29);
    }

    /// Adds one word (mixed in pairs).
    pub(super) fn word(&mut self, w: u64) {
        match self.pending.take() {
            Some(a) => self.mix(a, w),
            None => self.pending = Some(w),
        }
    }

    pub(super) fn f64(&mut self, v: f64) {
        self.word(v.to_bits());
    }

    /// Adds several words: exactly `word` for each in turn, with the pairs mixed without the
    /// pending-word bookkeeping in between.
    #[inline]
    pub(super) fn words(&mut self, mut ws: &[u64]) {
        if let Some(a) = self.pending.take() {
            let Some((&b, rest)) = ws.split_first() else {
                self.pending = Some(a);
                return;
            };
            self.mix(a, b);
            ws = rest;
        }
        let mut pairs = ws.chunks_exact(2);
        for pair in &mut pairs {
            if let &[a, b] = pair {
                self.mix(a, b);
            }
        }
        if let &[last] = pairs.remainder() {
            self.pending = Some(last);
        }
    }

    /// Mixes a byte string in: its 8-byte words (the last one zero-padded), then its length.
    pub(super) fn bytes(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for chunk in &mut chunks {
            let mut w = [0u8; 8];
            w.copy_from_slice(chunk);
            self.word(u64::from_le_bytes(w));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut w = [0u8; 8];
            for (d, s) in w.iter_mut().zip(rest) {
                *d = *s;
            }
            self.word(u64::from_le_bytes(w));
        }
        self.word(bytes.len() as u64);
    }

    /// The final value (SplitMix64's finaliser over the state).
    pub(super) fn finish(&self) -> u64 {
        let mut z = self.state;
        if let Some(last) = self.pending {
            // An odd word out: mix it with a marker (on a copy; the stream may go on).
            let product = u128::from(last ^ z ^ HASH_K0) * u128::from(HASH_K1 ^ 1);
            z = (product as u64) ^ ((product >> 64) as u64) ^ z.rotate_left(29);
        }
        mock_hw::seed::mix(z)
    }
}

/// Type tags of the serde data model, one word before each value, so that values of different
/// shapes never hash alike.
mod tag {
    pub(super) const BOOL: u64 = 0x10;
    pub(super) const INT: u64 = 0x11;
    pub(super) const UINT: u64 = 0x12;
    pub(super) const FLOAT: u64 = 0x13;
    pub(super) const CHAR: u64 = 0x14;
    pub(super) const STR: u64 = 0x15;
    pub(super) const BYTES: u64 = 0x16;
    pub(super) const NONE: u64 = 0x17;
    pub(super) const SOME: u64 = 0x18;
    pub(super) const UNIT: u64 = 0x19;
    pub(super) const VARIANT: u64 = 0x1a;
    pub(super) const SEQ: u64 = 0x1b;
    pub(super) const MAP: u64 = 0x1c;
    pub(super) const STRUCT: u64 = 0x1d;
    pub(super) const END: u64 = 0x1e;
    pub(super) const NEWTYPE: u64 = 0x1f;
}

/// Hashes `value` through its serde data model: every primitive as a type tag and its bits
/// (strings and byte strings as their bytes and length), every enum variant by its index and name,
/// every struct field by its name, every sequence and map with its length or an end mark. Only a
/// `Serialize` impl that fails makes this fail; the derived ones of the trace never do.
pub(super) fn hash_serialized<T: Serialize + ?Sized>(
    hash: &mut TraceHash,
    value: &T,
) -> Result<(), HashError> {
    value.serialize(&mut HashSerializer { hash })
}

/// A `Serialize` impl reported an error (the derived ones of the trace never do).
#[derive(Debug, thiserror::Error)]
#[error("trace hash: {message}")]
pub(super) struct HashError {
    message: String,
}

impl ser::Error for HashError {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Self {
            message: msg.to_string(),
        }
    }
}

struct HashSerializer<'a> {
    hash: &'a mut TraceHash,
}

impl HashSerializer<'_> {
    fn tagged(&mut self, tag: u64, word: u64) {
        self.hash.words(&[tag, word]);
    }

    fn name(&mut self, name: &str) {
        self.hash.bytes(name.as_bytes());
    }

    fn variant(&mut self, index: u32, name: &str) {
        self.tagged(tag::VARIANT, u64::from(index));
        self.name(name);
    }

    fn len(&mut self, tag: u64, len: Option<usize>) {
        // An unknown length is marked by `u64::MAX` and the sequence by an END word.
        self.tagged(tag, len.map_or(u64::MAX, |n| n as u64));
    }
}

impl ser::Serializer for &mut HashSerializer<'_> {
    type Ok = ();
    type Error = HashError;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    fn serialize_bool(self, v: bool) -> Result<(), HashError> {
        self.tagged(tag::BOOL, u64::from(v));
        Ok(())
    }
    fn serialize_i8(self, v: i8) -> Result<(), HashError> {
        self.serialize_i64(i64::from(v))
    }
    fn serialize_i16(self, v: i16) -> Result<(), HashError> {
        self.serialize_i64(i64::from(v))
    }
    fn serialize_i32(self, v: i32) -> Result<(), HashError> {
        self.serialize_i64(i64::from(v))
    }
    fn serialize_i64(self, v: i64) -> Result<(), HashError> {
        self.tagged(tag::INT, v as u64);
        Ok(())
    }
    fn serialize_u8(self, v: u8) -> Result<(), HashError> {
        self.serialize_u64(u64::from(v))
    }
    fn serialize_u16(self, v: u16) -> Result<(), HashError> {
        self.serialize_u64(u64::from(v))
    }
    fn serialize_u32(self, v: u32) -> Result<(), HashError> {
        self.serialize_u64(u64::from(v))
    }
    fn serialize_u64(self, v: u64) -> Result<(), HashError> {
        self.tagged(tag::UINT, v);
        Ok(())
    }
    fn serialize_f32(self, v: f32) -> Result<(), HashError> {
        self.serialize_f64(f64::from(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), HashError> {
        self.tagged(tag::FLOAT, v.to_bits());
        Ok(())
    }
    fn serialize_char(self, v: char) -> Result<(), HashError> {
        self.tagged(tag::CHAR, u64::from(v));
        Ok(())
    }
    fn serialize_str(self, v: &str) -> Result<(), HashError> {
        self.hash.word(tag::STR);
        self.name(v);
        Ok(())
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<(), HashError> {
        self.hash.word(tag::BYTES);
        self.hash.bytes(v);
        Ok(())
    }
    fn serialize_none(self) -> Result<(), HashError> {
        self.hash.word(tag::NONE);
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), HashError> {
        self.hash.word(tag::SOME);
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), HashError> {
        self.hash.word(tag::UNIT);
        Ok(())
    }
    fn serialize_unit_struct(self, name: &'static str) -> Result<(), HashError> {
        self.hash.word(tag::UNIT);
        self.name(name);
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _name: &'static str,
        index: u32,
        variant: &'static str,
    ) -> Result<(), HashError> {
        self.variant(index, variant);
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        name: &'static str,
        value: &T,
    ) -> Result<(), HashError> {
        self.hash.word(tag::NEWTYPE);
        self.name(name);
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _name: &'static str,
        index: u32,
        variant: &'static str,
        value: &T,
    ) -> Result<(), HashError> {
        self.variant(index, variant);
        value.serialize(self)
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<Self, HashError> {
        self.len(tag::SEQ, len);
        Ok(self)
    }
    fn serialize_tuple(self, len: usize) -> Result<Self, HashError> {
        self.len(tag::SEQ, Some(len));
        Ok(self)
    }
    fn serialize_tuple_struct(self, name: &'static str, len: usize) -> Result<Self, HashError> {
        self.name(name);
        self.len(tag::SEQ, Some(len));
        Ok(self)
    }
    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        index: u32,
        variant: &'static str,
        len: usize,
    ) -> Result<Self, HashError> {
        self.variant(index, variant);
        self.len(tag::SEQ, Some(len));
        Ok(self)
    }
    fn serialize_map(self, len: Option<usize>) -> Result<Self, HashError> {
        self.len(tag::MAP, len);
        Ok(self)
    }
    fn serialize_struct(self, name: &'static str, len: usize) -> Result<Self, HashError> {
        self.name(name);
        self.len(tag::STRUCT, Some(len));
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _name: &'static str,
        index: u32,
        variant: &'static str,
        len: usize,
    ) -> Result<Self, HashError> {
        self.variant(index, variant);
        self.len(tag::STRUCT, Some(len));
        Ok(self)
    }
}

/// The element-wise compound serializers: each element hashed in turn, then an END word.
macro_rules! elements {
    ($($trait:ident :: $method:ident),+) => {$(
        impl ser::$trait for &mut HashSerializer<'_> {
            type Ok = ();
            type Error = HashError;
            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), HashError> {
                value.serialize(&mut **self)
            }
            fn end(self) -> Result<(), HashError> {
                self.hash.word(tag::END);
                Ok(())
            }
        }
    )+};
}

elements!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

/// The field-wise compound serializers: each field hashed by name and value (a skipped field by
/// name and NONE), then an END word.
macro_rules! fields {
    ($($trait:ident),+) => {$(
        impl ser::$trait for &mut HashSerializer<'_> {
            type Ok = ();
            type Error = HashError;
            fn serialize_field<T: Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                value: &T,
            ) -> Result<(), HashError> {
                self.name(key);
                value.serialize(&mut **self)
            }
            fn skip_field(&mut self, key: &'static str) -> Result<(), HashError> {
                self.name(key);
                self.hash.word(tag::NONE);
                Ok(())
            }
            fn end(self) -> Result<(), HashError> {
                self.hash.word(tag::END);
                Ok(())
            }
        }
    )+};
}

fields!(SerializeStruct, SerializeStructVariant);

impl ser::SerializeMap for &mut HashSerializer<'_> {
    type Ok = ();
    type Error = HashError;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), HashError> {
        key.serialize(&mut **self)
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), HashError> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), HashError> {
        self.hash.word(tag::END);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn of<T: Serialize + ?Sized>(value: &T) -> u64 {
        let mut hash = TraceHash::new();
        hash_serialized(&mut hash, value).expect("hashes");
        hash.finish()
    }

    #[test]
    fn words_hash_exactly_like_one_word_at_a_time() {
        // Every split of a stream of words into batches gives the hash of the word-wise stream,
        // whatever the parity before a batch.
        let stream: Vec<u64> = (0..23_u64)
            .map(|i| i.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (i << 7))
            .collect();
        let mut one = TraceHash::new();
        for &w in &stream {
            one.word(w);
        }
        for first in 0..stream.len() {
            for second in first..stream.len() {
                let mut batched = TraceHash::new();
                batched.words(&stream[..first]);
                batched.words(&stream[first..second]);
                batched.words(&stream[second..]);
                assert_eq!(batched.finish(), one.finish(), "split at {first}, {second}");
                assert_eq!(batched.pending, one.pending);
            }
        }
        let mut other = TraceHash::new();
        other.words(&stream[1..]);
        assert_ne!(
            other.finish(),
            one.finish(),
            "a different stream hashes differently"
        );
    }

    #[derive(Serialize, Clone)]
    enum Item {
        Move {
            target_mm: [f64; 3],
            speed_mm_s: f64,
            kind: Kind,
        },
        Note(String),
        Stop,
    }

    #[derive(Serialize, Clone, Copy)]
    enum Kind {
        Step,
        Retract,
    }

    #[test]
    fn equal_values_hash_alike_and_any_change_shows() {
        let base = Item::Move {
            target_mm: [400.0, 0.0, 41.5],
            speed_mm_s: 5.0,
            kind: Kind::Step,
        };
        assert_eq!(of(&base), of(&base.clone()));
        let changes = [
            Item::Move {
                target_mm: [400.0, 0.0, 41.25],
                speed_mm_s: 5.0,
                kind: Kind::Step,
            },
            Item::Move {
                target_mm: [400.0, 0.0, 41.5],
                speed_mm_s: 5.0,
                kind: Kind::Retract,
            },
            Item::Move {
                target_mm: [0.0, 400.0, 41.5],
                speed_mm_s: 5.0,
                kind: Kind::Step,
            },
            Item::Note("Move".into()),
            Item::Stop,
        ];
        for (i, changed) in changes.iter().enumerate() {
            assert_ne!(of(&base), of(changed), "change {i}");
        }
        // -0.0 and 0.0 print alike in some formats; their bits differ.
        assert_ne!(of(&0.0_f64), of(&-0.0_f64));
    }

    #[test]
    fn boundaries_between_values_are_kept() {
        // Strings and sequences carry their lengths: moving a boundary changes the hash.
        assert_ne!(of(&("ab", "c")), of(&("a", "bc")));
        assert_ne!(
            of(&vec![vec![1_u32, 2], vec![3]]),
            of(&vec![vec![1_u32], vec![2, 3]])
        );
        assert_ne!(of(&Some(0_u64)), of(&0_u64));
        assert_ne!(of(&None::<u64>), of(&()));
        // The same bits as another type are another value.
        assert_ne!(of(&1_u64), of(&1_i64));
        assert_ne!(of(&1.0_f64), of(&1.0_f64.to_bits()));
    }
}
