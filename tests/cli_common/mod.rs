//! Shared helpers of the CLI end-to-end tests: a `palpate mock` subprocess on loopback (port 0),
//! readiness from its printed endpoint lines, and a cell config with shortened timings.

#![allow(dead_code, reason = "each test binary uses a different subset")]

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub(crate) const BIN: &str = env!("CARGO_BIN_EXE_palpate");

/// A running `palpate mock`; killed on drop.
pub(crate) struct Mock {
    pub(crate) child: Child,
    pub(crate) endpoints: HashMap<String, String>,
    /// What it printed up to `ready`.
    pub(crate) lines: Vec<String>,
}

impl Drop for Mock {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `palpate mock EXTRA…` on 127.0.0.1 port 0 for every endpoint (nothing fixed is bound).
pub(crate) fn mock_command(extra: &[&str]) -> Command {
    let mut command = Command::new(BIN);
    command.arg("mock").args(extra).args([
        "--fanuc",
        "127.0.0.1:0",
        "--fanuc-state",
        "127.0.0.1:0",
        "--netft",
        "127.0.0.1:0",
        "--netft-tcp",
        "127.0.0.1:0",
        "--netft-http",
        "127.0.0.1:0",
    ]);
    command
}

/// Starts `palpate mock` on 127.0.0.1 port 0 everywhere and waits (at most 30 s) for its
/// endpoint lines.
pub(crate) fn spawn_mock() -> Mock {
    spawn_mock_with(&[])
}

/// As [`spawn_mock`], with extra arguments (e.g. `--faults FILE`).
pub(crate) fn spawn_mock_with(extra: &[&str]) -> Mock {
    let mut child = mock_command(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn palpate mock");
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut endpoints = HashMap::new();
    let mut lines = Vec::new();
    loop {
        let line = rx
            .recv_timeout(Duration::from_secs(30))
            .expect("palpate mock printed its endpoints");
        lines.push(line.clone());
        if line.starts_with("ready") {
            break;
        }
        let parts: Vec<&str> = line.split_whitespace().collect();
        if let [name, _protocol, addr] = parts.as_slice() {
            endpoints.insert((*name).to_owned(), (*addr).to_owned());
        }
    }
    Mock {
        child,
        endpoints,
        lines,
    }
}

impl Mock {
    pub(crate) fn port(&self, name: &str) -> u16 {
        self.endpoints[name]
            .rsplit(':')
            .next()
            .and_then(|p| p.parse().ok())
            .expect("a port")
    }

    /// A cell config pointing at this mock, with shortened timings, written into `dir`.
    pub(crate) fn write_config(&self, dir: &Path, extra: &str) -> PathBuf {
        let text = format!(
            r#"
[fanuc]
motion = "{motion}"
state = "{state}"

[netft]
box_ip = "127.0.0.1"
rdt_port = {rdt}
tcp_port = {tcp}
http_port = {http}

[geometry]
approach_height_mm = 2.0

[session]
tare_ms = 100.0

[session.controller.static_indentation]
settle_ms = 200.0
measure_ms = 100.0

[session.controller.autonomous]
post_threshold_window_s = 2.0

[session.controller.limits]
max_trial_s = 12.0

[protocol]
rest_s = 0.5

[recording]
out_dir = "{out}"
{extra}
"#,
            motion = self.endpoints["fanuc-motion"],
            state = self.endpoints["fanuc-state"],
            rdt = self.port("netft-rdt"),
            tcp = self.port("netft-tcp"),
            http = self.port("netft-http"),
            out = dir.join("out").display(),
        );
        let path = dir.join("cell.toml");
        std::fs::write(&path, text).expect("write config");
        path
    }
}

/// Runs the binary with `args` and returns the exit code, stdout and stderr.
pub(crate) fn palpate(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(BIN).args(args).output().expect("run palpate");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Starts the binary with `args`, waits (at most 60 s) until a line of its stdout contains
/// `ready_when`, sends it SIGINT and returns its exit code and everything it printed on stdout.
pub(crate) fn interrupt_when(args: &[&str], ready_when: &str) -> (i32, String) {
    let mut command = Command::new(BIN);
    command.args(args).stderr(Stdio::inherit());
    let (code, printed) = interrupt_command(
        command,
        Watch::Stdout,
        ready_when,
        Duration::from_secs(60),
        Duration::from_secs(30),
    );
    (code, printed.join("\n"))
}

/// The output of a child process that carries its readiness line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Watch {
    Stdout,
    Stderr,
}

/// Spawns `command` with the `watch`ed output piped (the other one left as `command` set it),
/// waits at most `ready_within` in all until a line of it contains `ready_when` (readiness, never
/// a sleep), sends the child SIGINT, and waits at most `exit_within` for it to exit. Returns its
/// exit code (-1 for a signal) and every line of the watched output. A child that is not ready or
/// does not exit in time is killed before the test fails.
pub(crate) fn interrupt_command(
    mut command: Command,
    watch: Watch,
    ready_when: &str,
    ready_within: Duration,
    exit_within: Duration,
) -> (i32, Vec<String>) {
    match watch {
        Watch::Stdout => command.stdout(Stdio::piped()),
        Watch::Stderr => command.stderr(Stdio::piped()),
    };
    let mut child = command.spawn().expect("spawn palpate");
    let output: Box<dyn std::io::Read + Send> = match watch {
        Watch::Stdout => Box::new(child.stdout.take().expect("stdout")),
        Watch::Stderr => Box::new(child.stderr.take().expect("stderr")),
    };
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(output).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut printed = Vec::new();
    let ready_by = Instant::now() + ready_within;
    loop {
        let Ok(line) = rx.recv_timeout(ready_by.saturating_duration_since(Instant::now())) else {
            let _ = child.kill();
            panic!(
                "{command:?} printed no line with {ready_when:?} within {ready_within:?}: {printed:?}"
            );
        };
        let ready = line.contains(ready_when);
        printed.push(line);
        if ready {
            break;
        }
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill -INT");
    assert!(status.success());
    let pid = child.id().to_string();
    let (done_tx, done_rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = done_tx.send(child.wait());
    });
    let Ok(exit) = done_rx.recv_timeout(exit_within) else {
        // The child moved to the waiting thread: kill it by its pid.
        let _ = Command::new("kill").args(["-KILL", &pid]).status();
        panic!("{command:?} did not exit within {exit_within:?} of SIGINT");
    };
    let exit = exit.expect("wait");
    // The reader thread ends with the pipe.
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(5)) {
        printed.push(line);
    }
    (exit.code().unwrap_or(-1), printed)
}

/// A fresh temporary directory for one test.
pub(crate) fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("palpate-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Every message of an MCAP file (which must have a summary: closed properly).
pub(crate) fn mcap_messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("read mcap");
    let summary = mcap::Summary::read(&bytes)
        .expect("mcap parses")
        .expect("mcap has a summary section (closed properly)");
    assert!(
        summary.channels.values().all(|c| c.schema.is_some()),
        "every channel has a schema"
    );
    mcap::MessageStream::new(&bytes)
        .expect("stream")
        .map(|m| {
            let m = m.expect("message");
            (m.channel.topic.clone(), m.data.to_vec())
        })
        .collect()
}
