//! The committed replay fixture (a real-time static trial against `palpate mock`) with its recorded
//! device traffic corrupted: sensor datagrams and robot chunks get bytes flipped, are dropped,
//! duplicated or truncated, and the run is cut short. The session, the Fanuc bridge and both links run on
//! that traffic from the recorded starting state. Nothing panics, and every CART_MOVE the Fanuc link
//! sends stays inside the recorded safety monitor's box and above its floor.
#![no_main]

use std::path::Path;
use std::sync::OnceLock;

use adapters::fanuc::wire::{Body, decode_frame};
use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use palpate::rt::replay::{Input, Recorded, replay_sent};

const FIXTURE: &[u8] = include_bytes!("../../tests/fixtures/replay/static.mcap");

fn fixture() -> &'static Recorded {
    static RECORDED: OnceLock<Recorded> = OnceLock::new();
    RECORDED.get_or_init(|| {
        Recorded::from_mcap(Path::new("static.mcap"), FIXTURE).expect("the fixture reads")
    })
}

#[derive(Debug, Arbitrary)]
enum Op {
    Flip { at: u16, byte: u8, xor: u8 },
    Drop { at: u16 },
    Duplicate { at: u16 },
    Truncate { at: u16, len: u8 },
}

#[derive(Debug, Arbitrary)]
struct Case {
    ops: Vec<Op>,
    /// Keep this share (of 65535) of the inputs.
    keep: u16,
}

fuzz_target!(|case: Case| {
    let base = fixture();
    let mut recorded = base.clone();
    let n = recorded.inputs.len().max(1);
    let index = |at: u16| usize::from(at) * n / 65_536;
    for op in case.ops.iter().take(64) {
        match *op {
            Op::Flip { at, byte, xor } => {
                if let Some((_, Input::Datagram(b) | Input::Robot { bytes: b, .. })) =
                    recorded.inputs.get_mut(index(at))
                    && !b.is_empty()
                {
                    let i = usize::from(byte) % b.len();
                    b[i] ^= xor;
                }
            }
            Op::Drop { at } => {
                let i = index(at);
                if i < recorded.inputs.len() {
                    recorded.inputs.remove(i);
                }
            }
            Op::Duplicate { at } => {
                let i = index(at);
                if let Some(item) = recorded.inputs.get(i).cloned() {
                    recorded.inputs.insert(i, item);
                }
            }
            Op::Truncate { at, len } => {
                if let Some((_, Input::Datagram(b) | Input::Robot { bytes: b, .. })) =
                    recorded.inputs.get_mut(index(at))
                {
                    b.truncate(usize::from(len));
                }
            }
        }
    }
    let keep = (usize::from(case.keep) * recorded.inputs.len()) / 65_535;
    recorded.inputs.truncate(keep.max(1));
    let (_, sent) = replay_sent(Path::new("static.mcap"), &recorded).expect("the fixture replays");
    let safety = &recorded.checkpoint.session.safety;
    for bytes in &sent.fanuc_tx {
        let Ok((frame, _)) = decode_frame(bytes) else {
            panic!("the link sent an undecodable frame: {bytes:02x?}");
        };
        if let Body::CartMove(m) = frame.body {
            let p = [m.target.x_mm, m.target.y_mm, m.target.z_mm].map(f64::from);
            assert!(
                p[2] >= safety.z_floor_mm - 1e-3,
                "move {} to z {} below the floor {}",
                m.seq,
                p[2],
                safety.z_floor_mm
            );
            for axis in 0..3 {
                assert!(
                    p[axis] >= safety.box_min_mm[axis] - 1e-3
                        && p[axis] <= safety.box_max_mm[axis] + 1e-3,
                    "move {} axis {axis} = {} outside the box",
                    m.seq,
                    p[axis]
                );
            }
        }
    }
});
