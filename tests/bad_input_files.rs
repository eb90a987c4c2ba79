//! Bad input files given to the built binary: `palpate mock --faults FILE` (the emulator fault
//! TOML) and `palpate fit-ar FILE` (CSV and MCAP recordings). Each must fail promptly with a clear
//! message naming the file (and the field or column where there is one), never panic, and never
//! start serving on a bad fault file.

mod cli_common;

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use cli_common::{BIN, mock_command, temp_dir};

/// How long a bad file may take to be refused.
const PROMPT: Duration = Duration::from_secs(10);

/// What `palpate mock --faults FILE` did.
#[derive(Debug)]
struct MockRun {
    /// Exit code (None: killed by a signal, or still running and killed by us).
    code: Option<i32>,
    /// It printed "ready": it accepted the file and served.
    served: bool,
    stderr: String,
    took: Duration,
}

/// Runs `palpate mock --faults FILE` on 127.0.0.1 port 0 everywhere (so an accepted file binds
/// nothing fixed); kills it as soon as it reports ready, or after [`PROMPT`].
fn mock_with_faults(file: &Path) -> MockRun {
    let started = Instant::now();
    let file = file.to_str().expect("a UTF-8 temporary path");
    let mut child = mock_command(&["--faults", file])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn palpate mock");
    let stdout = child.stdout.take().expect("stdout");
    let mut stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel();
    let out_reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let ready = line.starts_with("ready");
            if tx.send(line).is_err() || ready {
                break;
            }
        }
    });
    let err_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let mut served = false;
    let code = loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            break status.code();
        }
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(line) if line.starts_with("ready") => {
                served = true;
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            _ if started.elapsed() > PROMPT => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            _ => {}
        }
    };
    let took = started.elapsed();
    let _ = out_reader.join();
    let stderr = err_reader.join().unwrap_or_default();
    MockRun {
        code,
        served,
        stderr,
        took,
    }
}

/// Asserts the usage/config exit (2), promptly, naming the file and each of `names`, no panic.
fn assert_refused(run: &MockRun, file: &Path, names: &[&str]) {
    assert!(
        !run.served,
        "palpate mock accepted {} and started serving; stderr: {}",
        file.display(),
        run.stderr
    );
    assert_eq!(run.code, Some(2), "{run:?}");
    assert!(run.took < PROMPT, "{run:?}");
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    let file_name = file.display().to_string();
    assert!(
        run.stderr.contains(&file_name),
        "the message does not name {file_name}: {}",
        run.stderr
    );
    for name in names {
        assert!(
            run.stderr.contains(name),
            "the message does not name {name}: {}",
            run.stderr
        );
    }
}

/// The `[robot]` table with every required knob, and `extra` lines.
fn robot_table(extra: &str) -> String {
    format!(
        "[robot]\nseed = 1\nreply_delay_ms = 0\nreply_drop_probability = 0.0\nreply_before_execution = false\n{extra}"
    )
}

/// The `[netft]` table with every field, `drop_probability` set to `drop`, and `extra` lines.
fn netft_table(drop: &str, extra: &str) -> String {
    format!(
        r#"[netft]
seed = 1
drop_probability = {drop}
truncate_probability = 0.0
odd_length_probability = 0.0
duplicate_probability = 0.0
reorder_probability = 0.0
reorder_window = 4
delay = {{ secs = 0, nanos = 0 }}
jitter = {{ secs = 0, nanos = 0 }}
forced_status = 0
{extra}"#
    )
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write test file");
    path
}

#[test]
fn the_fault_tables_used_here_are_accepted_when_valid() {
    // The baseline: without it, every refusal below could be a refusal of the table itself.
    let dir = temp_dir("bad-faults-valid");
    for (name, text) in [
        ("robot.toml", robot_table("")),
        ("netft.toml", netft_table("0.05", "")),
    ] {
        let file = write(&dir, name, &text);
        let run = mock_with_faults(&file);
        assert!(run.served, "{name} refused: {run:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_fault_file_exits_2_naming_it() {
    let dir = temp_dir("bad-faults-missing");
    let file = dir.join("no-such-faults.toml");
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["No such file"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn invalid_toml_exits_2_naming_the_file_and_line() {
    let dir = temp_dir("bad-faults-syntax");
    let file = write(&dir, "faults.toml", "[netft\nseed = 1\n");
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["line 1", "[netft"]);
    let file = write(&dir, "faults2.toml", &robot_table("reply_delay_ms = = 3\n"));
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["reply_delay_ms"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unknown_table_exits_2_naming_it() {
    let dir = temp_dir("bad-faults-unknown-table");
    let file = write(&dir, "faults.toml", "[robto]\nseed = 1\n");
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["robto"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unknown_knob_exits_2_naming_it() {
    let dir = temp_dir("bad-faults-unknown-knob");
    let file = write(
        &dir,
        "robot.toml",
        &robot_table("reply_dorp_probability = 0.5\n"),
    );
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["reply_dorp_probability"]);
    let file = write(&dir, "netft.toml", &netft_table("0.0", "stal = 3\n"));
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["stal"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_out_of_range_probability_exits_2_naming_the_field() {
    let dir = temp_dir("bad-faults-range");
    let file = write(
        &dir,
        "robot.toml",
        &robot_table("").replace(
            "reply_drop_probability = 0.0",
            "reply_drop_probability = 1.5",
        ),
    );
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["reply_drop_probability"]);
    let file = write(&dir, "netft.toml", &netft_table("-0.1", ""));
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["drop_probability"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_wrong_type_exits_2_naming_the_field_and_a_missing_knob_takes_its_default() {
    let dir = temp_dir("bad-faults-type");
    let file = write(
        &dir,
        "type.toml",
        &robot_table("").replace("seed = 1", "seed = \"one\""),
    );
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["seed", "invalid type"]);
    let file = write(&dir, "bool.toml", &netft_table("\"often\"", ""));
    let run = mock_with_faults(&file);
    assert_refused(&run, &file, &["drop_probability", "invalid type"]);
    // A partial table is fine: the knobs left out are off.
    let file = write(
        &dir,
        "partial.toml",
        "[netft]\nseed = 1\ndrop_probability = 0.1\n",
    );
    let run = mock_with_faults(&file);
    assert!(run.served, "a partial table was refused: {run:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------------
// fit-ar
// ---------------------------------------------------------------------------------------------

/// What `palpate fit-ar` did.
#[derive(Debug)]
struct FitRun {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn fit_ar(file: &Path, extra: &[&str]) -> FitRun {
    let out = Command::new(BIN)
        .arg("fit-ar")
        .args(extra)
        .arg(file)
        .output()
        .expect("run palpate fit-ar");
    FitRun {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Asserts an orderly failure (a non-zero exit code, not a signal or a panic) naming `names`.
fn assert_fails_clearly(run: &FitRun, what: &str, names: &[&str]) {
    assert!(
        !run.stderr.contains("panicked") && !run.stderr.contains("memory allocation"),
        "{what}: crashed: {}",
        run.stderr
    );
    assert!(
        matches!(run.code, Some(c) if c != 0 && c != 101),
        "{what}: exit {:?}, stdout {}, stderr {}",
        run.code,
        run.stdout,
        run.stderr
    );
    for name in names {
        assert!(
            run.stderr.contains(name),
            "{what}: the message does not name {name}: {}",
            run.stderr
        );
    }
}

/// A real recording: `palpate demo --virtual --out DIR`, its static trial.
fn demo_mcap(dir: &Path) -> Vec<u8> {
    let out = Command::new(BIN)
        .args(["--json", "demo", "--virtual", "--out"])
        .arg(dir)
        .output()
        .expect("run palpate demo");
    assert_eq!(
        out.status.code(),
        Some(0),
        "demo failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = dir.join("static.mcap");
    let bytes = std::fs::read(&path).expect("read the demo recording");
    // The intact recording fits: the failures below come from the damage alone.
    let run = fit_ar(&path, &[]);
    assert_eq!(run.code, Some(0), "intact recording: {run:?}");
    assert!(
        run.stdout.contains("[session.controller.ar]"),
        "{}",
        run.stdout
    );
    bytes
}

#[test]
fn an_empty_file_fails_clearly() {
    let dir = temp_dir("fitar-empty");
    for name in ["empty.csv", "empty.mcap", "empty"] {
        let file = write(&dir, name, "");
        let run = fit_ar(&file, &[]);
        assert_fails_clearly(&run, name, &[&file.display().to_string()]);
    }
    let file = dir.join("does-not-exist.csv");
    let run = fit_ar(&file, &[]);
    assert_fails_clearly(&run, "missing file", &[&file.display().to_string()]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_truncated_mcap_fails_clearly() {
    let dir = temp_dir("fitar-truncated");
    let bytes = demo_mcap(&dir);
    let n = bytes.len();
    // Inside the magic, just after it, in the first records, mid-file, in the summary, one short.
    for cut in [4, 8, 100, 1000, n / 2, n - 100, n - 1] {
        let file = write_bytes(
            &dir,
            &format!("cut-{cut}.mcap"),
            bytes.get(..cut).unwrap_or_default(),
        );
        let run = fit_ar(&file, &[]);
        // Even cut inside its 8-byte magic, a `.mcap` file is read (and refused) as MCAP.
        assert_fails_clearly(
            &run,
            &format!("truncated at {cut} of {n} bytes"),
            &[&file.display().to_string(), "MCAP"],
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn write_bytes(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("write test file");
    path
}

/// The demo recording with 16 bytes inverted at each twentieth of its length.
fn flipped(dir: &Path) -> Vec<(usize, PathBuf)> {
    let bytes = demo_mcap(dir);
    let n = bytes.len();
    (1..20)
        .map(|k| {
            let at = n * k / 20;
            let mut damaged = bytes.clone();
            for b in damaged.iter_mut().skip(at).take(16) {
                *b ^= 0xFF;
            }
            (at, write_bytes(dir, &format!("flip-{k}.mcap"), &damaged))
        })
        .collect()
}

#[test]
fn flipped_bytes_in_an_mcap_never_crash_fit_ar() {
    let dir = temp_dir("fitar-flip-crash");
    for (at, file) in flipped(&dir) {
        let run = fit_ar(&file, &[]);
        assert!(
            !run.stderr.contains("panicked") && !run.stderr.contains("memory allocation"),
            "16 bytes flipped at {at}: crashed (exit {:?}): {}",
            run.code,
            run.stderr.lines().take(3).collect::<Vec<_>>().join(" | ")
        );
        assert!(matches!(run.code, Some(0..=2)), "flipped at {at}: {run:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn flipped_bytes_in_an_mcap_are_reported_not_fitted() {
    let dir = temp_dir("fitar-flip-detect");
    for (at, file) in flipped(&dir) {
        let run = fit_ar(&file, &[]);
        assert_fails_clearly(
            &run,
            &format!("16 bytes flipped at {at}"),
            &[&file.display().to_string()],
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_csv_files_fail_naming_the_file_and_column() {
    let dir = temp_dir("fitar-csv");
    let series: String = (0..40)
        .map(|i| format!("{},{}\n", f64::from(i) * 0.01, 1.0 + 0.1 * f64::from(i % 7)))
        .collect();
    // The baseline: the same shape with good values fits.
    let good = write(&dir, "good.csv", &format!("t_s,fz\n{series}"));
    let run = fit_ar(&good, &[]);
    assert_eq!(run.code, Some(0), "{run:?}");
    let file = write(&dir, "no-fz.csv", &format!("t_s,fy\n{series}"));
    let run = fit_ar(&file, &[]);
    assert_fails_clearly(
        &run,
        "missing column",
        &[&file.display().to_string(), "\"fz\"", "fy"],
    );
    let file = write(&dir, "text.csv", &format!("t_s,fz\n{series}0.5,abc\n"));
    let run = fit_ar(&file, &[]);
    assert_fails_clearly(
        &run,
        "non-numeric value",
        &[&file.display().to_string(), "\"fz\"", "abc"],
    );
    let file = write(&dir, "nan.csv", &format!("t_s,fz\n{series}0.5,NaN\n"));
    let run = fit_ar(&file, &[]);
    assert_fails_clearly(
        &run,
        "non-finite value",
        &[&file.display().to_string(), "\"fz\""],
    );
    let file = write(&dir, "ragged.csv", &format!("t_s,fz\n{series}0.5,1,2\n"));
    let run = fit_ar(&file, &[]);
    assert_fails_clearly(&run, "ragged row", &[&file.display().to_string()]);
    let file = write_bytes(&dir, "binary.csv", b"\xff\xfe\x00\x01garbage\n\x02,\x03\n");
    let run = fit_ar(&file, &[]);
    assert_fails_clearly(&run, "binary", &[&file.display().to_string()]);
    // Too few rows for the order: 4 samples for AR(3), and for the default AR(2).
    let file = write(&dir, "short.csv", "t_s,fz\n0,1\n1,2\n2,1.5\n3,1.7\n");
    let run = fit_ar(&file, &["--order", "3"]);
    assert_fails_clearly(&run, "too few rows", &["order 3", "4 samples"]);
    let run = fit_ar(&file, &[]);
    assert_fails_clearly(&run, "too few rows", &["order 2"]);
    let _ = std::fs::remove_dir_all(&dir);
}
