//! The Fanuc simple_message `Decoder` on arbitrary bytes in arbitrary chunkings: it never panics,
//! any chunking gives the same results as one feed, and every decoded frame re-encodes to bytes
//! that decode to the same frame.
#![no_main]

use adapters::fanuc::wire::{Decoder, Frame, WireError, decode_frame};
use libfuzzer_sys::fuzz_target;

/// What a decoder yields, with frames as their encoding (f32 NaN is not equal to itself).
fn drain(decoder: &mut Decoder, out: &mut Vec<Result<Vec<u8>, WireError>>) {
    while let Some(result) = decoder.poll() {
        let fatal = result.as_ref().is_err_and(WireError::is_fatal);
        out.push(result.map(|frame: Frame| frame.to_bytes()));
        if fatal {
            return;
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&chunking, bytes)) = data.split_first() else {
        return;
    };
    let mut whole = Decoder::new();
    let mut expected = Vec::new();
    whole.feed(bytes);
    drain(&mut whole, &mut expected);

    let mut chunked = Decoder::new();
    let mut got = Vec::new();
    for (i, chunk) in bytes.chunks(1 + usize::from(chunking % 64)).enumerate() {
        if chunked.is_failed() {
            break;
        }
        chunked.feed(chunk);
        drain(&mut chunked, &mut got);
        assert!(chunked.buffered_len() <= bytes.len(), "chunk {i}");
    }
    assert_eq!(got, expected, "chunked decoding differs from one feed");

    for encoded in expected.iter().flatten() {
        let (frame, used) = decode_frame(encoded).expect("a re-encoded frame decodes");
        assert_eq!(used, encoded.len());
        assert_eq!(
            &frame.to_bytes(),
            encoded,
            "re-encoding is not a fixed point"
        );
    }
});
