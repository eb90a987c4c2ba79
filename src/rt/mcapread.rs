//! Reading our MCAP recordings back, safely: every message of a file, in file order, with each
//! chunk's CRC and the data section's CRC checked, and chunk sizes bounded before anything is
//! allocated. `mcap::MessageStream` trusts a chunk header's uncompressed size (a flipped byte there
//! asked for 360 PB and aborted the process) and checks no CRC (a flipped byte in the data was read
//! as data); `palpate fit-ar` and `palpate replay` read through this instead.

use mcap::Message;
use mcap::sans_io::{LinearReaderOptions, MessageReadEvent, MessageReader};

/// The largest chunk (compressed or not) accepted from a file of `file_len` bytes: 256 times the
/// file (LZ4 expands at most about 255×), at least 16 MiB, at most 1 GiB.
fn record_limit(file_len: usize) -> usize {
    file_len.saturating_mul(256).clamp(16 << 20, 1 << 30)
}

/// Every message of the MCAP file in `bytes`, in file order; the error says what is wrong.
pub(crate) fn messages(bytes: &[u8]) -> Result<Vec<Message<'static>>, String> {
    let options = LinearReaderOptions::default()
        .with_record_length_limit(record_limit(bytes.len()))
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true);
    let mut reader = MessageReader::new_with_options(options);
    let mut rest = bytes;
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            MessageReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                let (now, later) = rest.split_at(n);
                reader.insert(n).copy_from_slice(now);
                reader.notify_read(n);
                rest = later;
            }
            MessageReadEvent::Message(message) => out.push(message),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limit_is_bounded_both_ways() {
        assert_eq!(record_limit(0), 16 << 20);
        assert_eq!(record_limit(1 << 20), 256 << 20);
        assert_eq!(record_limit(usize::MAX), 1 << 30);
    }

    #[test]
    fn garbage_and_truncation_are_errors_not_panics() {
        assert!(messages(b"").is_err());
        assert!(messages(b"not an mcap file at all").is_err());
        assert!(messages(mcap::MAGIC).is_err());
    }
}
