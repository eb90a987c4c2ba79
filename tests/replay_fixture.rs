//! Replays the committed recording of a short real-time static trial (`palpate run --arm` against
//! `palpate mock`; regenerate with `tests/fixtures/replay/regenerate.sh`). It is the template for
//! turning a capture from a real cell into a regression test: a change to the controller, the
//! session, the glue or a codec that alters one byte sent to the robot fails here.

use std::path::{Path, PathBuf};
use std::process::Command;

use palpate::rt::replay::{Input, Recorded, replay};

const BIN: &str = env!("CARGO_BIN_EXE_palpate");

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/replay/static.mcap")
}

#[test]
fn the_committed_recording_replays_byte_for_byte() {
    let path = fixture();
    let recorded = Recorded::read(&path).expect("the fixture reads");
    let report = replay(&path, &recorded).expect("the fixture replays");
    assert!(report.matches, "{report}");
    assert_eq!(report.mode, "static");
    assert!(report.moves >= 10, "{report}");
    assert!(report.fanuc.recorded >= report.moves, "{report}");
    assert_eq!(report.fanuc.matched, report.fanuc.recorded, "{report}");
    assert_eq!(report.netft.matched, report.netft.recorded, "{report}");
    assert_eq!(
        report.outcome.as_deref(),
        Some("static_complete"),
        "{report}"
    );
}

#[test]
fn a_changed_controller_parameter_shows_up_as_the_first_differing_move() {
    let path = fixture();
    let mut recorded = Recorded::read(&path).expect("the fixture reads");
    recorded
        .checkpoint
        .session
        .controller
        .static_indentation
        .depth_mm -= 0.5;
    let report = replay(&path, &recorded).expect("replays");
    assert!(!report.matches, "{report}");
    let m = report
        .fanuc
        .first_mismatch
        .as_ref()
        .expect("a fanuc mismatch");
    assert_eq!(m.index, report.fanuc.matched);
    assert!(m.index > 0, "the approach is unchanged: {report}");
    assert!(m.recorded.is_some() || m.replayed.is_some(), "{report}");
}

#[test]
fn lost_inputs_are_reported_as_missing_commands() {
    let path = fixture();
    let mut recorded = Recorded::read(&path).expect("the fixture reads");
    let half = recorded.inputs.len() / 2;
    recorded.inputs.truncate(half);
    let report = replay(&path, &recorded).expect("replays");
    assert!(!report.matches, "{report}");
    assert!(report.fanuc.replayed < report.fanuc.recorded, "{report}");
    let m = report.fanuc.first_mismatch.expect("a mismatch");
    assert!(m.recorded.is_some() && m.replayed.is_none());
}

#[test]
fn a_corrupted_sensor_datagram_changes_what_the_robot_is_sent() {
    let path = fixture();
    let mut recorded = Recorded::read(&path).expect("the fixture reads");
    // Every datagram after the first quarter reads 100 N more Fz: the controller sees contact
    // (or over-force) at once and commands something else.
    let start = recorded.inputs.len() / 4;
    let mut changed = 0;
    for (_, input) in recorded.inputs.iter_mut().skip(start) {
        if let Input::Datagram(bytes) = input
            && let Some(fz) = bytes.get_mut(20..24)
        {
            let v = i32::from_be_bytes([fz[0], fz[1], fz[2], fz[3]]).wrapping_add(100_000_000);
            fz.copy_from_slice(&v.to_be_bytes());
            changed += 1;
        }
    }
    assert!(changed > 100, "{changed} datagrams changed");
    let report = replay(&path, &recorded).expect("replays");
    assert!(!report.matches, "{report}");
}

#[test]
fn the_binary_replays_the_fixture_and_exits_0() {
    let out = Command::new(BIN)
        .arg("replay")
        .arg(fixture())
        .output()
        .expect("run palpate replay");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("match the recording"), "{stdout}");
}

#[test]
fn a_virtual_recording_or_a_non_mcap_file_is_refused_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("palpate-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let demo = Command::new(BIN)
        .args(["demo", "--virtual", "--out"])
        .arg(&dir)
        .output()
        .expect("demo --virtual");
    assert_eq!(demo.status.code(), Some(0));
    let out = Command::new(BIN)
        .arg("replay")
        .arg(dir.join("static.mcap"))
        .output()
        .expect("replay");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("/replay/checkpoint"), "{stderr}");
    assert!(stderr.contains("seed"), "{stderr}");
    let bogus = dir.join("not.mcap");
    std::fs::write(&bogus, b"this is not an mcap file").expect("write");
    let out = Command::new(BIN)
        .arg("replay")
        .arg(&bogus)
        .output()
        .expect("replay");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("not.mcap") && stderr.contains("MCAP"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

mod corrupted {
    //! The fuzz target `fuzz/fuzz_targets/replay.rs` as a property: the fixture's device traffic,
    //! corrupted, through the session, the glue and both links from the recorded starting state.

    use super::*;
    use adapters::fanuc::wire::{Body, decode_frame};
    use proptest::prelude::*;

    fn config() -> ProptestConfig {
        let cases = std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(1000u32)
            .max(1000);
        ProptestConfig::with_cases(cases)
    }

    fn base() -> &'static Recorded {
        static BASE: std::sync::OnceLock<Recorded> = std::sync::OnceLock::new();
        BASE.get_or_init(|| Recorded::read(&fixture()).expect("the fixture reads"))
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn corrupted_device_traffic_never_moves_outside_the_box_or_below_the_floor(
            flips in proptest::collection::vec((0.0..1.0f64, any::<u8>(), 1..=255u8), 0..40),
            drops in proptest::collection::vec(0.0..1.0f64, 0..20),
            keep in 0.05..0.6f64,
        ) {
            let unchanged = flips.is_empty() && drops.is_empty();
            let mut recorded = base().clone();
            let n = recorded.inputs.len();
            for (at, byte, xor) in flips {
                let i = ((at * n as f64) as usize).min(n - 1);
                if let Some((_, Input::Datagram(b) | Input::Robot { bytes: b, .. })) =
                    recorded.inputs.get_mut(i)
                    && !b.is_empty()
                {
                    let j = usize::from(byte) % b.len();
                    b[j] ^= xor;
                }
            }
            for at in drops {
                let len = recorded.inputs.len();
                let i = ((at * len as f64) as usize).min(len - 1);
                recorded.inputs.remove(i);
            }
            let len = recorded.inputs.len();
            recorded.inputs.truncate(((keep * len as f64) as usize).max(1));
            let path = fixture();
            let (_, sent) = palpate::rt::replay::replay_sent(&path, &recorded).expect("replays");
            let safety = &recorded.checkpoint.session.safety;
            let mut moves = 0;
            for bytes in &sent.fanuc_tx {
                let (frame, _) = decode_frame(bytes).expect("the link sends whole frames");
                if let Body::CartMove(m) = frame.body {
                    moves += 1;
                    let p = [m.target.x_mm, m.target.y_mm, m.target.z_mm].map(f64::from);
                    prop_assert!(
                        p[2] >= safety.z_floor_mm - 1e-3,
                        "z {} below {}", p[2], safety.z_floor_mm
                    );
                    for (axis, v) in p.iter().enumerate() {
                        prop_assert!(
                            *v >= safety.box_min_mm[axis] - 1e-3
                                && *v <= safety.box_max_mm[axis] + 1e-3,
                            "axis {axis} = {v} outside the box"
                        );
                    }
                }
            }
            // Uncorrupted, every run that keeps the tare's samples moves to the start pose: the
            // checks above see moves.
            if unchanged && keep > 0.1 {
                prop_assert!(moves >= 1, "no move sent");
            }
        }
    }
}
