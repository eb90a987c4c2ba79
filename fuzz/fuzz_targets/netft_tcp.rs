//! The Net F/T TCP 49151 command and reply decoders on arbitrary bytes, and the `netftapi2.xml`
//! parser on arbitrary text: nothing panics, a decoded message re-encodes to one that decodes to
//! itself, and a parsed configuration gives finite, positive scale factors.
#![no_main]

use adapters::netft::config::{parse_netftapi2, xml_leaves};
use adapters::netft::wire::{CalInfo, ReadFtReply, TcpCommand, WriteReply};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    match which % 5 {
        0 => {
            if let Ok(c) = TcpCommand::decode(bytes) {
                assert_eq!(TcpCommand::decode(&c.encode()), Ok(c))
            }
        }
        1 => {
            if let Ok(r) = ReadFtReply::decode(bytes) {
                assert_eq!(ReadFtReply::decode(&r.encode()), Ok(r))
            }
        }
        2 => {
            if let Ok(c) = CalInfo::decode(bytes) {
                assert_eq!(CalInfo::decode(&c.encode()), Ok(c));
                assert!(
                    c.readft_to_si(&[i16::MIN, i16::MAX, -1, 1, 0, i16::MAX])
                        .iter()
                        .all(|v| v.is_finite())
                );
            }
        }
        3 => {
            if let Ok(w) = WriteReply::decode(bytes) {
                assert_eq!(WriteReply::decode(&w.encode()), Ok(w))
            }
        }
        _ => {
            let text = String::from_utf8_lossy(bytes);
            let _ = xml_leaves(&text);
            if let Ok(cfg) = parse_netftapi2(&text) {
                let (f, t) = (
                    cfg.scaling.force_n_per_count(),
                    cfg.scaling.torque_nm_per_count(),
                );
                assert!(
                    f.is_finite() && f > 0.0 && t.is_finite() && t > 0.0,
                    "{cfg:?}"
                );
                assert!(cfg.rdt_rate_hz > 0 && cfg.rdt_buffer_size > 0, "{cfg:?}");
            }
        }
    }
});
