//! `palpate netft`: the Net F/T sensor alone, through the runner's transport ([`SensorBench`]):
//! `info`, `stream`, `bias`, `stats`, `record`. No robot is needed.

use std::io::{IsTerminal, Write};
use std::net::IpAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use adapters::netft::link::{Event as LinkEvent, LinkCounters, Order, Sample};
use adapters::netft::wire::Status;
use clap::{ArgGroup, Args, Subcommand};
use serde::Serialize;

use super::common::{Spinner, load_config};
use super::exit;
use crate::host::trace::NullSink;
use crate::host::words;
use crate::rt::bench::{self, BoxInfo, SensorBench, SensorWake};
use crate::rt::cellconfig::CellConfig;
use crate::rt::recording::{CsvTable, ForceRecord, Recorder, RecorderOptions};

/// Where the sensor is: a cell config's `[netft]`, or a box address.
#[derive(Debug, Clone, Args)]
#[command(group(ArgGroup::new("sensor").required(true).args(["config", "box_ip"])))]
pub struct SensorArgs {
    /// The cell configuration: its `[netft]` table (address, ports, receive buffer, timeouts).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The box's IP address instead of a config (the standard ports unless given).
    #[arg(long = "box", value_name = "IP")]
    pub box_ip: Option<IpAddr>,
    /// RDT UDP port, with --box (default 49152).
    #[arg(long, value_name = "PORT", requires = "box_ip")]
    pub rdt_port: Option<u16>,
    /// TCP command port (READCALINFO), with --box (default 49151).
    #[arg(long, value_name = "PORT", requires = "box_ip")]
    pub tcp_port: Option<u16>,
    /// HTTP port (netftapi2.xml), with --box (default 80).
    #[arg(long, value_name = "PORT", requires = "box_ip")]
    pub http_port: Option<u16>,
}

/// `palpate netft` subcommands.
#[derive(Debug, Subcommand)]
pub enum NetftCommand {
    /// The box's configuration: product, calibration, counts per unit, units, RDT rate, firmware,
    /// and the granted UDP receive buffer. Nothing is streamed.
    Info {
        /// The sensor.
        #[command(flatten)]
        sensor: SensorArgs,
    },
    /// A live table of Fx..Tz in N and N·m, refreshed in place (with --json: one line per sample),
    /// until --duration or Ctrl-C; lost, duplicate and late records in the footer.
    Stream {
        /// The sensor.
        #[command(flatten)]
        sensor: SensorArgs,
        /// Stop after S seconds (default: at Ctrl-C).
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Table refreshes per second (default 10); with --json, at most HZ lines per second
        /// (default: every sample).
        #[arg(long, value_name = "HZ")]
        rate: Option<f64>,
    },
    /// Zeroes the reading and shows the wrench before and after: the device bias (RDT 0x0042,
    /// kept by the box), or with --host-tare a host tare (this process only).
    Bias {
        /// The sensor.
        #[command(flatten)]
        sensor: SensorArgs,
        /// A host tare (the mean over the window is subtracted here) instead of the device bias.
        #[arg(long)]
        host_tare: bool,
        /// Averaging window before and after, milliseconds.
        #[arg(long, value_name = "MS", default_value_t = 200)]
        window_ms: u64,
    },
    /// Rate, loss and per-axis mean, SD and peak-to-peak noise over --duration, with the SD
    /// against the Nano17's published resolution.
    Stats {
        /// The sensor.
        #[command(flatten)]
        sensor: SensorArgs,
        /// Seconds to measure.
        #[arg(long, value_name = "S", default_value_t = 2.0)]
        duration: f64,
    },
    /// The stream to FILE.mcap (the trial recordings' /netft/force channel and raw traffic) and
    /// FILE.csv (one row per sample).
    Record {
        /// The sensor.
        #[command(flatten)]
        sensor: SensorArgs,
        /// Seconds to record.
        #[arg(long, value_name = "S")]
        duration: f64,
        /// The MCAP file to write (the CSV goes beside it).
        #[arg(long, value_name = "FILE.mcap")]
        out: PathBuf,
    },
}

/// Runs one `palpate netft` subcommand.
pub(super) async fn netft(command: NetftCommand, json: bool) -> i32 {
    match command {
        NetftCommand::Info { sensor } => info(&sensor, json).await,
        NetftCommand::Stream {
            sensor,
            duration,
            rate,
        } => stream(&sensor, duration, rate, json).await,
        NetftCommand::Bias {
            sensor,
            host_tare,
            window_ms,
        } => bias(&sensor, host_tare, window_ms, json).await,
        NetftCommand::Stats { sensor, duration } => stats(&sensor, duration, json).await,
        NetftCommand::Record {
            sensor,
            duration,
            out,
        } => record(&sensor, duration, &out, json).await,
    }
}

/// The cell configuration the sensor tools use: the file's, or the default cell at `--box`.
fn cell_of(args: &SensorArgs) -> Result<CellConfig, i32> {
    if let Some(path) = &args.config {
        return load_config(path);
    }
    let mut cell = CellConfig::default();
    if let Some(ip) = args.box_ip {
        cell.netft.box_ip = ip;
    }
    if let Some(p) = args.rdt_port {
        cell.netft.rdt_port = p;
    }
    if let Some(p) = args.tcp_port {
        cell.netft.tcp_port = p;
    }
    if let Some(p) = args.http_port {
        cell.netft.http_port = p;
    }
    Ok(cell)
}

/// Checks a `--duration`-like value: finite, positive, at most a day.
fn seconds(flag: &str, value: f64) -> Result<Duration, i32> {
    if value.is_finite() && value > 0.0 && value <= 86_400.0 {
        Ok(Duration::from_secs_f64(value))
    } else {
        eprintln!("palpate netft: {flag} {value}: expected seconds in (0, 86400]");
        Err(exit::USAGE)
    }
}

async fn open(cell: &CellConfig, command: &str) -> Result<SensorBench, i32> {
    SensorBench::open(&cell.netft).await.map_err(|e| {
        eprintln!(
            "palpate netft {command}: {e} (box {}, HTTP {}, TCP {})",
            cell.netft.box_ip, cell.netft.http_port, cell.netft.tcp_port
        );
        exit::DEVICE
    })
}

fn print_json<T: Serialize>(value: &T) {
    match serde_json::to_string(value) {
        Ok(text) => println!("{text}"),
        Err(e) => eprintln!("palpate netft: json: {e}"),
    }
}

/// How long the stream may take to deliver its first sample.
const FIRST_SAMPLE_WITHIN: Duration = Duration::from_secs(3);

/// Longest a stream without `--duration` runs.
const FOREVER: Duration = Duration::from_secs(86_400 * 365);

/// The stream one wake at a time: samples arrive in batches; non-sample events become notes.
struct Batches {
    started: Duration,
    any: bool,
    buf: Vec<(Duration, Sample)>,
}

impl Batches {
    fn new(bench: &SensorBench) -> Self {
        Self {
            started: bench.now(),
            any: false,
            buf: Vec::new(),
        }
    }

    /// Waits once (until `until` at the latest) and collects what arrived into the buffer; `Some`
    /// when the stream is over (the buffer may still hold the last samples).
    async fn next(
        &mut self,
        bench: &mut SensorBench,
        until: Duration,
        sink: &mut dyn crate::host::trace::TraceSink,
        notes: &mut Vec<String>,
    ) -> Option<Ended> {
        let now = bench.now();
        if now >= until {
            return Some(Ended::Duration);
        }
        let first_by = self.started + FIRST_SAMPLE_WITHIN;
        if !self.any && now >= first_by {
            return Some(Ended::NoData);
        }
        let deadline = if self.any { until } else { until.min(first_by) };
        let wake = bench.wait(deadline, sink).await;
        let now = bench.now();
        while let Some(event) = bench.poll_event() {
            match event {
                LinkEvent::Sample(s) => {
                    self.any = true;
                    self.buf.push((now, s));
                }
                LinkEvent::Streaming => {}
                other => {
                    if notes.len() < 64 {
                        notes.push(words::netft_event(&other));
                    }
                }
            }
        }
        (wake == SensorWake::Interrupt).then_some(Ended::Interrupted)
    }

    /// The samples collected since the last call.
    fn take(&mut self) -> std::vec::Drain<'_, (Duration, Sample)> {
        self.buf.drain(..)
    }
}

/// Streams until `until` (or Ctrl-C), handing every sample to `each`. Returns how it ended.
async fn pump(
    bench: &mut SensorBench,
    until: Duration,
    notes: &mut Vec<String>,
    mut each: impl FnMut(&Sample, Duration),
) -> Ended {
    let mut batches = Batches::new(bench);
    loop {
        let ended = batches.next(bench, until, &mut NullSink, notes).await;
        for (now, s) in batches.take() {
            each(&s, now);
        }
        if let Some(e) = ended {
            return e;
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ended {
    Duration,
    Interrupted,
    NoData,
}

fn no_data(command: &str, cell: &CellConfig) -> i32 {
    eprintln!(
        "palpate netft {command}: no sample from {}:{} within {} s (is the box streaming to another client? is UDP {} reachable?)",
        cell.netft.box_ip,
        cell.netft.rdt_port,
        FIRST_SAMPLE_WITHIN.as_secs(),
        cell.netft.rdt_port
    );
    exit::DEVICE
}

// ---------------------------------------------------------------------------------------------
// info
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Serialize)]
struct InfoJson<'a> {
    command: &'static str,
    box_ip: IpAddr,
    config: &'a adapters::netft::config::DeviceConfig,
    info: Option<&'a BoxInfo>,
    info_error: Option<String>,
    calinfo: Option<adapters::netft::wire::CalInfo>,
    calinfo_error: Option<String>,
    rcvbuf_requested_bytes: usize,
    rcvbuf_granted_bytes: usize,
    exit_code: i32,
}

async fn info(args: &SensorArgs, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let bench = match open(&cell, "info").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let box_info = bench::read_box_info(&cell.netft).await;
    let calinfo = bench::read_calinfo(&cell.netft).await;
    let d = bench.config();
    if json {
        print_json(&InfoJson {
            command: "netft info",
            box_ip: cell.netft.box_ip,
            config: d,
            info: box_info.as_ref().ok(),
            info_error: box_info.as_ref().err().cloned(),
            calinfo: calinfo.as_ref().ok().copied(),
            calinfo_error: calinfo.as_ref().err().map(ToString::to_string),
            rcvbuf_requested_bytes: cell.netft.rcvbuf_bytes,
            rcvbuf_granted_bytes: bench.granted_rcvbuf_bytes(),
            exit_code: exit::OK,
        });
    } else {
        let n = &cell.netft;
        println!(
            "net f/t box {} (HTTP {}, TCP {}, RDT {}/udp)",
            n.box_ip, n.http_port, n.tcp_port, n.rdt_port
        );
        let row = |name: &str, value: String| println!("  {name:<17} {value}");
        let or_dash = |v: &Option<String>| v.clone().unwrap_or_else(|| "-".into());
        match &box_info {
            Ok(i) => {
                row("product", or_dash(&i.product));
                row("firmware", or_dash(&i.firmware));
                row("board serial", or_dash(&i.board_serial));
                row("MAC address", or_dash(&i.mac_address));
                row(
                    "calibration",
                    format!(
                        "serial {}, part {}, dated {}, slot {}",
                        or_dash(&i.calibration_serial),
                        or_dash(&i.calibration_part),
                        or_dash(&i.calibration_date),
                        i.calibration_slot
                            .map_or_else(|| "-".into(), |s| s.to_string())
                    ),
                );
                if let Some(mr) = &i.max_rating {
                    row(
                        "rated range",
                        format!(
                            "{} ({} Fx Fy Fz, {} Tx Ty Tz)",
                            mr.replace(';', " "),
                            d.scaling.force_unit.name(),
                            d.scaling.torque_unit.name()
                        ),
                    );
                }
            }
            Err(e) => row("web pages", format!("not read: {e}")),
        }
        row(
            "configuration",
            format!(
                "{}, slot {}, from {}",
                d.config_name
                    .as_deref()
                    .map_or_else(|| "unnamed".to_owned(), |n| format!("\"{n}\"")),
                d.active_config
                    .map_or_else(|| "-".into(), |s| s.to_string()),
                words::config_source(d.source)
            ),
        );
        row(
            "units",
            format!(
                "force {}, torque {}",
                d.scaling.force_unit.name(),
                d.scaling.torque_unit.name()
            ),
        );
        row(
            "counts per unit",
            format!(
                "{} per {} (force), {} per {} (torque)",
                d.scaling.counts_per_force,
                d.scaling.force_unit.name(),
                d.scaling.counts_per_torque,
                d.scaling.torque_unit.name()
            ),
        );
        row(
            "RDT rate",
            format!(
                "{} Hz, {} record(s) per datagram{}",
                d.rdt_rate_hz,
                d.rdt_buffer_size,
                d.internal_rate_hz
                    .map_or_else(String::new, |r| format!(", internal rate {r} Hz"))
            ),
        );
        if let Some(f) = d.user_filter {
            row("low-pass filter", format!("setuserfilter {f}"));
        }
        if let Some(s) = d.runstat {
            row("box status", format!("{s} (runstat)"));
        }
        match &calinfo {
            Ok(c) => {
                let agrees = c.scaling() == d.scaling;
                row(
                    "READCALINFO",
                    format!(
                        "{} counts per {}, {} counts per {}: {}",
                        c.counts_per_force,
                        c.force_unit.name(),
                        c.counts_per_torque,
                        c.torque_unit.name(),
                        if agrees {
                            "agrees with the configuration"
                        } else {
                            "DIFFERS from the configuration in use"
                        }
                    ),
                );
            }
            Err(e) => row("READCALINFO", format!("not read: {e}")),
        }
        let granted = bench.granted_rcvbuf_bytes();
        row(
            "SO_RCVBUF",
            format!(
                "{granted} bytes granted ({} requested{})",
                n.rcvbuf_bytes,
                if granted < n.rcvbuf_bytes {
                    "; raise net.core.rmem_max"
                } else {
                    ""
                }
            ),
        );
    }
    bench.close(&mut NullSink).await;
    exit::OK
}

// ---------------------------------------------------------------------------------------------
// stream
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Serialize)]
struct SampleJson {
    t_s: f64,
    rdt_sequence: u32,
    ft_sequence: u32,
    status: u32,
    late: bool,
    wrench: [f64; 6],
}

/// The counters a stream's footer shows.
#[derive(Debug, Clone, Serialize)]
struct StreamSummary {
    command: &'static str,
    samples: u64,
    duration_s: f64,
    rate_hz: f64,
    lost: u64,
    duplicates: u64,
    late: u64,
    malformed_datagrams: u64,
    last_status: String,
    interrupted: bool,
    notes: Vec<String>,
    exit_code: i32,
}

fn summary(
    counters: &LinkCounters,
    last_status: Status,
    samples: u64,
    duration_s: f64,
    ended: Ended,
    notes: Vec<String>,
) -> StreamSummary {
    StreamSummary {
        command: "netft stream",
        samples,
        duration_s,
        rate_hz: if duration_s > 0.0 {
            samples as f64 / duration_s
        } else {
            0.0
        },
        lost: counters.lost,
        duplicates: counters.duplicates,
        late: counters.late,
        malformed_datagrams: counters.malformed_datagrams,
        last_status: last_status.to_string(),
        interrupted: ended == Ended::Interrupted,
        notes,
        exit_code: exit::OK,
    }
}

fn footer(s: &StreamSummary) -> String {
    format!(
        "{} samples in {:.2} s ({:.1} Hz); lost {}, duplicate {}, late {}, malformed {}; status {}{}",
        s.samples,
        s.duration_s,
        s.rate_hz,
        s.lost,
        s.duplicates,
        s.late,
        s.malformed_datagrams,
        s.last_status,
        if s.interrupted {
            " (ended by Ctrl-C)"
        } else {
            ""
        }
    )
}

const TABLE_HEADER: &str =
    "  rdt_seq       Fx N      Fy N      Fz N      Tx N·m      Ty N·m      Tz N·m  status";

fn table_row(s: &Sample) -> String {
    let w = s.wrench;
    format!(
        "{:>9} {:>10.4} {:>9.4} {:>9.4} {:>11.6} {:>11.6} {:>11.6}  0x{:08x}",
        s.rdt_sequence, w[0], w[1], w[2], w[3], w[4], w[5], s.status.0
    )
}

async fn stream(args: &SensorArgs, duration: Option<f64>, rate: Option<f64>, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let duration = match duration.map(|d| seconds("--duration", d)).transpose() {
        Ok(d) => d,
        Err(code) => return code,
    };
    if let Some(r) = rate
        && !(r.is_finite() && r > 0.0 && r <= 10_000.0)
    {
        eprintln!("palpate netft stream: --rate {r}: expected Hz in (0, 10000]");
        return exit::USAGE;
    }
    let mut bench = match open(&cell, "stream").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    bench.start();
    let tty = std::io::stdout().is_terminal();
    let refresh = rate
        .or((!json).then_some(10.0))
        .map(|hz| Duration::from_secs_f64(1.0 / hz));
    let start = bench.now();
    let until = start + duration.unwrap_or(FOREVER);
    let mut out = std::io::BufWriter::new(std::io::stdout());
    if !json {
        let _ = writeln!(
            out,
            "net f/t {}:{} at {} Hz (Ctrl-C to stop)",
            cell.netft.box_ip,
            cell.netft.rdt_port,
            bench.config().rdt_rate_hz
        );
        let _ = writeln!(out, "{TABLE_HEADER}");
        let _ = out.flush();
    }
    let mut notes = Vec::new();
    let mut samples = 0_u64;
    let mut first_at: Option<Duration> = None;
    let mut last_at = start;
    let mut next_show = Duration::ZERO;
    let mut newest: Option<Sample> = None;
    let mut broken_pipe = false;
    let ended = pump(&mut bench, until, &mut notes, |s, now| {
        if s.order == Order::InOrder {
            samples += 1;
            first_at.get_or_insert(now);
            last_at = now;
            newest = Some(*s);
        }
        if broken_pipe {
            return;
        }
        let show = refresh.is_none_or(|_| now >= next_show);
        if !show {
            return;
        }
        if let Some(period) = refresh {
            next_show = now + period;
        }
        let written = if json {
            serde_json::to_string(&SampleJson {
                t_s: now.saturating_sub(start).as_secs_f64(),
                rdt_sequence: s.rdt_sequence,
                ft_sequence: s.ft_sequence,
                status: s.status.0,
                late: s.order == Order::Late,
                wrench: s.wrench,
            })
            .map_err(std::io::Error::other)
            .and_then(|line| writeln!(out, "{line}"))
        } else if s.order == Order::InOrder {
            if tty {
                write!(out, "\r\x1b[2K{}", table_row(s))
            } else {
                writeln!(out, "{}", table_row(s))
            }
        } else {
            Ok(())
        };
        if written.and_then(|()| out.flush()).is_err() {
            broken_pipe = true;
        }
    })
    .await;
    let last_status = bench.link().last_status();
    let counters = *bench.link().counters();
    bench.close(&mut NullSink).await;
    if ended == Ended::NoData {
        return no_data("stream", &cell);
    }
    let span = first_at.map_or(0.0, |f| last_at.saturating_sub(f).as_secs_f64());
    let s = summary(&counters, last_status, samples, span, ended, notes);
    if broken_pipe {
        return exit::OK;
    }
    if json {
        let _ = out.flush();
        drop(out);
        print_json(&s);
    } else {
        if tty {
            let _ = writeln!(out);
        }
        if let (false, Some(n)) = (tty, newest) {
            // The last sample, so that a pipe always sees the newest reading.
            let _ = writeln!(out, "{}", table_row(&n));
        }
        for n in &s.notes {
            let _ = writeln!(out, "note: {n}");
        }
        let _ = writeln!(out, "{}", footer(&s));
        let _ = out.flush();
    }
    exit::OK
}

// ---------------------------------------------------------------------------------------------
// bias
// ---------------------------------------------------------------------------------------------

/// Mean of the in-order samples' wrenches.
#[derive(Debug, Default)]
struct Mean {
    sum: [f64; 6],
    n: u64,
}

impl Mean {
    fn add(&mut self, w: &[f64; 6]) {
        for (s, v) in self.sum.iter_mut().zip(w) {
            *s += v;
        }
        self.n += 1;
    }
    fn get(&self) -> Option<[f64; 6]> {
        (self.n > 0).then(|| self.sum.map(|s| s / self.n as f64))
    }
}

#[derive(Debug, Serialize)]
struct BiasJson {
    command: &'static str,
    method: &'static str,
    window_ms: u64,
    before: Option<[f64; 6]>,
    after: Option<[f64; 6]>,
    samples_before: u64,
    samples_after: u64,
    notes: Vec<String>,
    exit_code: i32,
}

async fn bias(args: &SensorArgs, host_tare: bool, window_ms: u64, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if !(10..=10_000).contains(&window_ms) {
        eprintln!("palpate netft bias: --window-ms {window_ms}: expected 10 to 10000");
        return exit::USAGE;
    }
    let window = Duration::from_millis(window_ms);
    let mut bench = match open(&cell, "bias").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    bench.start();
    let mut notes = Vec::new();
    // Before: one window from the first sample on.
    let mut before = Mean::default();
    let mut until = bench.now() + FIRST_SAMPLE_WITHIN + window;
    let mut batches = Batches::new(&bench);
    let ended = loop {
        let ended = batches
            .next(&mut bench, until, &mut NullSink, &mut notes)
            .await;
        for (now, s) in batches.take() {
            if s.order == Order::InOrder {
                if before.n == 0 {
                    until = now + window;
                }
                before.add(&s.wrench);
            }
        }
        if let Some(e) = ended {
            break e;
        }
    };
    if ended == Ended::NoData || before.n == 0 {
        bench.close(&mut NullSink).await;
        return no_data("bias", &cell);
    }
    if ended == Ended::Interrupted {
        bench.close(&mut NullSink).await;
        eprintln!("palpate netft bias: interrupted before the bias was set (exit 130)");
        return exit::INTERRUPTED;
    }
    // Set it, then let the box (or the tare window) settle before measuring again.
    let settle = if host_tare {
        bench.tare(window);
        window + Duration::from_millis(20)
    } else {
        bench.device_bias();
        Duration::from_millis(50)
    };
    let settled = bench.now() + settle;
    let mut after = Mean::default();
    let mut tare_done = false;
    let mut ended = pump(&mut bench, settled, &mut notes, |_, _| {}).await;
    if host_tare {
        tare_done = notes.iter().any(|n| n.starts_with("host tare over"));
    }
    if ended == Ended::Duration {
        let measured = bench.now() + window;
        ended = pump(&mut bench, measured, &mut notes, |s, _| {
            if s.order == Order::InOrder {
                after.add(&s.wrench);
            }
        })
        .await;
    }
    bench.close(&mut NullSink).await;
    let mut code = exit::OK;
    if ended == Ended::Interrupted {
        code = exit::INTERRUPTED;
    } else if after.n == 0 || (host_tare && !tare_done) {
        code = exit::DEVICE;
    }
    let method = if host_tare { "host" } else { "device" };
    if json {
        print_json(&BiasJson {
            command: "netft bias",
            method,
            window_ms,
            before: before.get(),
            after: after.get(),
            samples_before: before.n,
            samples_after: after.n,
            notes,
            exit_code: code,
        });
    } else {
        let show = |m: &Mean| {
            m.get()
                .map_or_else(|| "no samples".into(), |w| words::wrench(&w))
        };
        println!("before: {} (mean of {} samples)", show(&before), before.n);
        println!("after:  {} (mean of {} samples)", show(&after), after.n);
        for n in &notes {
            println!("note: {n}");
        }
        println!(
            "{}",
            if host_tare {
                "host tare: subtracted in this process only; the box is unchanged (trials tare themselves, session.tare_ms)"
            } else {
                "device bias set (RDT 0x0042): the box subtracts this reading until it is biased again or power-cycled"
            }
        );
        match code {
            exit::INTERRUPTED => eprintln!("palpate netft bias: interrupted (exit 130)"),
            exit::DEVICE => eprintln!(
                "palpate netft bias: no reading after the {} (exit 4)",
                if host_tare { "tare" } else { "bias" }
            ),
            _ => {}
        }
    }
    code
}

// ---------------------------------------------------------------------------------------------
// stats
// ---------------------------------------------------------------------------------------------

/// Running mean, variance (Welford) and range of one axis.
#[derive(Debug, Clone, Copy, Default)]
struct Axis {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Axis {
    fn add(&mut self, v: f64) {
        if self.n == 0 {
            self.min = v;
            self.max = v;
        }
        self.n += 1;
        let d = v - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (v - self.mean);
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }
    fn sd(&self) -> f64 {
        if self.n > 1 {
            (self.m2 / (self.n - 1) as f64).sqrt()
        } else {
            0.0
        }
    }
}

/// A Nano17 calibration's published resolution: force N, torque N·m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
struct Resolution {
    calibration: &'static str,
    force_n: f64,
    torque_nm: f64,
    /// The box did not say which calibration it has: SI-12-0.12 is assumed.
    assumed: bool,
}

/// ATI's published Nano17 resolutions (with the Net F/T): SI-12-0.12 1/320 N and 1/64 N·mm;
/// SI-25-0.25 1/160 N and 1/32 N·mm; SI-50-0.5 1/80 N and 1/16 N·mm.
fn nano17_resolution(part: Option<&str>) -> Resolution {
    let table = [
        ("SI-12-0.12", 1.0 / 320.0, 1.0 / 64_000.0),
        ("SI-25-0.25", 1.0 / 160.0, 1.0 / 32_000.0),
        ("SI-50-0.5", 1.0 / 80.0, 1.0 / 16_000.0),
    ];
    let found = part.and_then(|p| {
        table
            .iter()
            .find(|(name, _, _)| p.trim().eq_ignore_ascii_case(name))
    });
    let (calibration, force_n, torque_nm) = found.copied().unwrap_or(table[0]);
    Resolution {
        calibration,
        force_n,
        torque_nm,
        assumed: found.is_none(),
    }
}

#[derive(Debug, Serialize)]
struct AxisJson {
    axis: &'static str,
    unit: &'static str,
    mean: f64,
    sd: f64,
    peak_to_peak: f64,
    resolution: f64,
    sd_over_resolution: f64,
}

#[derive(Debug, Serialize)]
struct StatsJson {
    command: &'static str,
    duration_s: f64,
    samples: u64,
    rate_hz: f64,
    configured_rate_hz: u32,
    lost: u64,
    duplicates: u64,
    late: u64,
    loss_percent: f64,
    resolution: Resolution,
    axes: Vec<AxisJson>,
    interrupted: bool,
    notes: Vec<String>,
    exit_code: i32,
}

const AXES: [(&str, &str); 6] = [
    ("Fx", "N"),
    ("Fy", "N"),
    ("Fz", "N"),
    ("Tx", "N·m"),
    ("Ty", "N·m"),
    ("Tz", "N·m"),
];

async fn stats(args: &SensorArgs, duration: f64, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let duration = match seconds("--duration", duration) {
        Ok(d) => d,
        Err(code) => return code,
    };
    let mut bench = match open(&cell, "stats").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let part = bench::read_box_info(&cell.netft)
        .await
        .ok()
        .and_then(|i| i.calibration_part);
    let resolution = nano17_resolution(part.as_deref());
    bench.start();
    let spinner = Spinner::new(json);
    spinner.message(format!("measuring for {:.1} s", duration.as_secs_f64()));
    let mut notes = Vec::new();
    let mut axes = [Axis::default(); 6];
    let mut first: Option<Duration> = None;
    let mut last = Duration::ZERO;
    // The window starts at the first sample.
    let mut until = bench.now() + FIRST_SAMPLE_WITHIN + duration;
    let mut batches = Batches::new(&bench);
    let ended = loop {
        let ended = batches
            .next(&mut bench, until, &mut NullSink, &mut notes)
            .await;
        for (now, s) in batches.take() {
            if s.order != Order::InOrder {
                continue;
            }
            if first.is_none() {
                first = Some(now);
                until = now + duration;
            }
            last = now;
            for (a, v) in axes.iter_mut().zip(s.wrench) {
                a.add(v);
            }
        }
        if let Some(e) = ended {
            break e;
        }
    };
    spinner.finish();
    let counters = *bench.link().counters();
    let configured_rate_hz = bench.config().rdt_rate_hz;
    bench.close(&mut NullSink).await;
    if ended == Ended::NoData || first.is_none() {
        return no_data("stats", &cell);
    }
    let samples = axes[0].n;
    let span_s = first.map_or(0.0, |f| last.saturating_sub(f).as_secs_f64());
    let rate_hz = if span_s > 0.0 {
        (samples.saturating_sub(1)) as f64 / span_s
    } else {
        0.0
    };
    let loss_percent = if samples + counters.lost > 0 {
        100.0 * counters.lost as f64 / (samples + counters.lost) as f64
    } else {
        0.0
    };
    let code = if ended == Ended::Interrupted {
        exit::INTERRUPTED
    } else {
        exit::OK
    };
    let rows: Vec<AxisJson> = AXES
        .iter()
        .zip(axes)
        .enumerate()
        .map(|(i, ((axis, unit), a))| {
            let res = if i < 3 {
                resolution.force_n
            } else {
                resolution.torque_nm
            };
            AxisJson {
                axis,
                unit,
                mean: a.mean,
                sd: a.sd(),
                peak_to_peak: a.max - a.min,
                resolution: res,
                sd_over_resolution: a.sd() / res,
            }
        })
        .collect();
    if json {
        print_json(&StatsJson {
            command: "netft stats",
            duration_s: span_s,
            samples,
            rate_hz,
            configured_rate_hz,
            lost: counters.lost,
            duplicates: counters.duplicates,
            late: counters.late,
            loss_percent,
            resolution,
            axes: rows,
            interrupted: ended == Ended::Interrupted,
            notes,
            exit_code: code,
        });
    } else {
        println!(
            "{samples} samples in {span_s:.2} s: {rate_hz:.1} Hz (configured {configured_rate_hz} Hz); lost {} ({loss_percent:.2} %), duplicate {}, late {}",
            counters.lost, counters.duplicates, counters.late
        );
        println!(
            "resolution of the Nano17 {}{}: {:.5} N, {:.7} N·m",
            resolution.calibration,
            if resolution.assumed {
                " (assumed: the box did not name its calibration)"
            } else {
                ""
            },
            resolution.force_n,
            resolution.torque_nm
        );
        println!(
            "  {:<8} {:>12} {:>12} {:>12} {:>8}",
            "axis", "mean", "SD", "peak-peak", "SD/res"
        );
        for r in &rows {
            let (digits, unit) = if r.unit == "N" { (5, "N") } else { (7, "N·m") };
            println!(
                "  {:<8} {:>12.digits$} {:>12.digits$} {:>12.digits$} {:>8.2}{}",
                format!("{} {unit}", r.axis),
                r.mean,
                r.sd,
                r.peak_to_peak,
                r.sd_over_resolution,
                if r.sd_over_resolution > 3.0 {
                    "  noisy: SD over 3x the resolution"
                } else {
                    ""
                }
            );
        }
        for n in &notes {
            println!("note: {n}");
        }
        if code == exit::INTERRUPTED {
            eprintln!(
                "palpate netft stats: interrupted: the figures cover what was measured (exit 130)"
            );
        }
    }
    code
}

// ---------------------------------------------------------------------------------------------
// record
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Serialize)]
struct RecordJson<'a> {
    command: &'static str,
    mcap: &'a Path,
    csv: &'a Path,
    samples: u64,
    duration_s: f64,
    lost: u64,
    duplicates: u64,
    late: u64,
    malformed_datagrams: u64,
    interrupted: bool,
    notes: &'a [String],
    exit_code: i32,
}

async fn record(args: &SensorArgs, duration: f64, out: &Path, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let duration = match seconds("--duration", duration) {
        Ok(d) => d,
        Err(code) => return code,
    };
    let (Some(stem), true) = (
        out.file_stem().and_then(|s| s.to_str()),
        out.extension().is_some_and(|e| e == "mcap"),
    ) else {
        eprintln!(
            "palpate netft record: --out {}: expected a file name ending in .mcap",
            out.display()
        );
        return exit::USAGE;
    };
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    let mut bench = match open(&cell, "record").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let options = RecorderOptions {
        csv: CsvTable::Forces,
        ..RecorderOptions::real_time(bench.now(), None, cell.recording.raw_bytes)
    };
    let mut recorder = match Recorder::create(&dir, stem, options) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("palpate netft {e}");
            bench.close(&mut NullSink).await;
            return exit::ERROR;
        }
    };
    recorder.diagnostics(bench.now(), "netft_config", bench.config());
    // The normal force as a trial computes it from the wrench (the configured mounting and tool
    // orientation), without a trial's tare.
    let mounting = cell.session.mounting.oriented(cell.session.tool_wpr);
    bench.start();
    let spinner = Spinner::new(json);
    let mut notes = Vec::new();
    let mut samples = 0_u64;
    let mut first: Option<Duration> = None;
    let mut last = Duration::ZERO;
    let mut until = bench.now() + FIRST_SAMPLE_WITHIN + duration;
    let mut batches = Batches::new(&bench);
    let mut next_progress = Duration::ZERO;
    let ended = loop {
        let ended = batches
            .next(&mut bench, until, &mut recorder, &mut notes)
            .await;
        for (now, s) in batches.take() {
            if first.is_none() && s.order == Order::InOrder {
                first = Some(now);
                // The recording lasts `duration` from its first sample.
                until = now + duration;
            }
            last = now;
            samples += 1;
            let w = s.wrench;
            recorder.force(
                now,
                &ForceRecord {
                    fx_n: w[0],
                    fy_n: w[1],
                    fz_n: w[2],
                    tx_nm: w[3],
                    ty_nm: w[4],
                    tz_nm: w[5],
                    normal_force_n: mounting.normal_force_n([w[0], w[1], w[2]]),
                    rdt_sequence: s.rdt_sequence,
                    ft_sequence: s.ft_sequence,
                    status: s.status.0,
                },
            );
        }
        if last >= next_progress {
            next_progress = last + Duration::from_millis(200);
            spinner.message(format!(
                "recording {}: {samples} samples, {:.1} s",
                out.display(),
                first.map_or(0.0, |f| last.saturating_sub(f).as_secs_f64())
            ));
        }
        if let Some(e) = ended {
            break e;
        }
    };
    spinner.finish();
    let counters = *bench.link().counters();
    recorder.diagnostics(bench.now(), "netft_counters", &counters);
    bench.close(&mut recorder).await;
    let files = match recorder.finish() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("palpate netft {e}");
            return exit::ERROR;
        }
    };
    if ended == Ended::NoData || first.is_none() {
        return no_data("record", &cell);
    }
    let code = if ended == Ended::Interrupted {
        exit::INTERRUPTED
    } else {
        exit::OK
    };
    let duration_s = first.map_or(0.0, |f| last.saturating_sub(f).as_secs_f64());
    if json {
        print_json(&RecordJson {
            command: "netft record",
            mcap: &files.mcap,
            csv: &files.csv,
            samples,
            duration_s,
            lost: counters.lost,
            duplicates: counters.duplicates,
            late: counters.late,
            malformed_datagrams: counters.malformed_datagrams,
            interrupted: ended == Ended::Interrupted,
            notes: &notes,
            exit_code: code,
        });
    } else {
        println!(
            "{samples} samples in {duration_s:.2} s; lost {}, duplicate {}, late {}, malformed {}",
            counters.lost, counters.duplicates, counters.late, counters.malformed_datagrams
        );
        for n in &notes {
            println!("note: {n}");
        }
        println!("recording: {}", files.mcap.display());
        println!("           {}", files.csv.display());
        if code == exit::INTERRUPTED {
            eprintln!(
                "palpate netft record: interrupted: the files are closed and complete up to here (exit 130)"
            );
        }
    }
    code
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_statistics_match_a_direct_computation() {
        let values = [0.1, 0.3, -0.2, 0.4, 0.0];
        let mut a = Axis::default();
        for v in values {
            a.add(v);
        }
        let mean = values.iter().sum::<f64>() / 5.0;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 4.0;
        assert!((a.mean - mean).abs() < 1e-12);
        assert!((a.sd() - var.sqrt()).abs() < 1e-12);
        assert!((a.max - a.min - 0.6).abs() < 1e-12);
    }

    #[test]
    fn the_resolution_follows_the_calibration_and_says_when_it_is_assumed() {
        let r = nano17_resolution(Some("SI-25-0.25"));
        assert_eq!(r.calibration, "SI-25-0.25");
        assert!((r.force_n - 1.0 / 160.0).abs() < 1e-15);
        assert!(!r.assumed);
        let r = nano17_resolution(None);
        assert_eq!(r.calibration, "SI-12-0.12");
        assert!(r.assumed);
        assert!(nano17_resolution(Some("FT-unknown")).assumed);
    }

    #[test]
    fn a_table_row_has_fixed_width_columns() {
        let s = Sample {
            received_at: Duration::ZERO,
            rdt_sequence: 42,
            ft_sequence: 7,
            status: Status(0),
            counts: [0; 6],
            wrench: [
                0.119_368_999_999_999_99,
                -0.084_489,
                0.25,
                0.0015,
                -0.0009,
                0.0003,
            ],
            order: Order::InOrder,
        };
        let row = table_row(&s);
        assert_eq!(
            row.len(),
            table_row(&Sample {
                rdt_sequence: 43,
                ..s
            })
            .len()
        );
        assert!(row.contains("    0.1194"), "{row}");
        assert!(!row.contains("0.1193689"), "no float tails: {row}");
    }
}
