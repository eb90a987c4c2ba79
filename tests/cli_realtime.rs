//! `--rt-priority` / `PALPATE_RT_PRIORITY`: bad values are usage errors; a good one runs (at FIFO
//! priority where the machine allows it, else with a warning).

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_palpate");

#[test]
fn a_priority_outside_1_to_99_is_a_usage_error() {
    for bad in ["0", "100", "x"] {
        let out = Command::new(BIN)
            .args(["--rt-priority", bad, "demo", "--virtual"])
            .output()
            .expect("run");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {stderr}");
        assert!(stderr.contains("--rt-priority"), "{bad}: {stderr}");
    }
    let out = Command::new(BIN)
        .args(["demo", "--virtual"])
        .env("PALPATE_RT_PRIORITY", "abc")
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("PALPATE_RT_PRIORITY"), "{stderr}");
}

#[test]
fn a_valid_priority_runs_the_command() {
    let dir = std::env::temp_dir().join(format!("palpate-rt-{}", std::process::id()));
    let out = Command::new(BIN)
        .args(["--rt-priority", "5", "demo", "--virtual", "--out"])
        .arg(&dir)
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    // Either the kernel granted it (nothing said) or the warning names what is missing.
    assert!(
        !stderr.contains("warning") || stderr.contains("CAP_SYS_NICE"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
