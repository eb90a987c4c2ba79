//! `palpate netft`: the Net F/T sensor alone, through its one driver ([`NetftDriver`], the
//! runner's): `info`, `stream`, `bias`, `stats`, `record`. No robot is needed.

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
use crate::host::fixed_precision;
use crate::host::trace::NullSink;
use adapters::netft::driver::{NetftDriver, RdtPeer, Wake};
use adapters::netft::link::Link as NetftLink;
use adapters::netft::nano17;
use adapters::netft::transport::TransportError;
use adapters::netft::wire::RDT_REQUEST_LEN;

use crate::host::trace::{RawLink, TraceItem, TraceSink};
use crate::rt::cellconfig::{CellConfig, NetftSection};
use crate::rt::inspect::{self, BoxInfo};
use crate::rt::recording::{CsvTable, ForceRecord, Recorder, RecorderOptions};
use crate::rt::sigint::Sigint;

mod bias;
mod info;
mod record;
mod stats;
mod stream;

use bias::bias;
use info::info;
use record::record;
use stats::stats;
use stream::stream;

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

/// A Net F/T link whose datagrams and requests also go to `sink` as raw bytes (`palpate netft
/// record`).
struct TracedSensor<'a, S: ?Sized> {
    link: &'a mut NetftLink,
    sink: &'a mut S,
}

impl<S: TraceSink + ?Sized> RdtPeer for TracedSensor<'_, S> {
    fn poll_timeout(&self) -> Option<Duration> {
        self.link.poll_timeout()
    }

    fn handle_datagram(&mut self, now: Duration, bytes: &[u8]) {
        self.sink.record(
            now,
            TraceItem::Raw {
                link: RawLink::NetftFromBox,
                bytes,
            },
        );
        RdtPeer::handle_datagram(self.link, now, bytes);
    }

    fn handle_timeout(&mut self, now: Duration) {
        self.link.handle_timeout(now);
    }

    fn poll_transmit(&mut self, now: Duration) -> Option<[u8; RDT_REQUEST_LEN]> {
        let request = self.link.poll_transmit()?;
        self.sink.record(
            now,
            TraceItem::Raw {
                link: RawLink::NetftToBox,
                bytes: &request,
            },
        );
        Some(request)
    }
}

/// The box through its driver: its link, and Ctrl-C as the driver's other wake.
struct Sensor {
    driver: NetftDriver,
    link: NetftLink,
    sigint: Sigint,
}

impl Sensor {
    async fn open(netft: &NetftSection) -> Result<Self, TransportError> {
        let driver =
            NetftDriver::open(&netft.transport_config(), tokio::time::Instant::now()).await?;
        let link = driver.link(netft.link_config());
        Ok(Self {
            driver,
            link,
            sigint: Sigint::new(),
        })
    }

    fn now(&self) -> Duration {
        self.driver.now()
    }

    fn config(&self) -> &adapters::netft::config::DeviceConfig {
        self.driver.config()
    }

    fn link(&self) -> &NetftLink {
        &self.link
    }

    fn start(&mut self) {
        self.link.start(self.driver.now());
    }

    fn tare(&mut self, window: Duration) {
        self.link.tare(self.driver.now(), window);
    }

    /// One turn of the driver's loop, until `until` at the latest; raw bytes go to `sink`.
    async fn wait(&mut self, until: Duration, sink: &mut dyn TraceSink) -> Wake<()> {
        let peer = &mut TracedSensor {
            link: &mut self.link,
            sink,
        };
        self.driver
            .wait(peer, Some(until), self.sigint.recv())
            .await
    }

    /// Stops the stream (the stop request is sent).
    async fn close(mut self, sink: &mut dyn TraceSink) {
        self.link.stop(self.driver.now());
        let peer = &mut TracedSensor {
            link: &mut self.link,
            sink,
        };
        self.driver.flush(peer).await;
    }
}

async fn open(cell: &CellConfig, command: &str) -> Result<Sensor, i32> {
    Sensor::open(&cell.netft).await.map_err(|e| {
        eprintln!(
            "palpate netft {command}: {e} (box {}, HTTP {}, TCP {})",
            cell.netft.box_ip, cell.netft.http_port, cell.netft.tcp_port
        );
        exit::DEVICE
    })
}

fn print_json<T: Serialize>(value: &T) {
    super::common::print_json("palpate netft", value);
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
    fn new(bench: &Sensor) -> Self {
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
        bench: &mut Sensor,
        until: Duration,
        sink: &mut dyn TraceSink,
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
        while let Some(event) = bench.link.poll_event() {
            match event {
                LinkEvent::Sample(s) => {
                    self.any = true;
                    self.buf.push((now, s));
                }
                LinkEvent::Streaming => {}
                other => {
                    if notes.len() < 64 {
                        notes.push(other.to_string());
                    }
                }
            }
        }
        (wake == Wake::Other(())).then_some(Ended::Interrupted)
    }

    /// The samples collected since the last call.
    fn take(&mut self) -> std::vec::Drain<'_, (Duration, Sample)> {
        self.buf.drain(..)
    }
}

/// Streams until `until` (or Ctrl-C), handing every sample to `each`. Returns how it ended.
async fn pump(
    bench: &mut Sensor,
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

/// Streams one window of `window` from the first in-order sample (which must arrive within
/// [`FIRST_SAMPLE_WITHIN`]), handing every sample to `each`; raw bytes go to `sink`. Returns how it
/// ended and when the window's first sample arrived.
async fn first_sample_window<S: TraceSink>(
    bench: &mut Sensor,
    window: Duration,
    sink: &mut S,
    notes: &mut Vec<String>,
    mut each: impl FnMut(&mut S, &Sample, Duration),
) -> (Ended, Option<Duration>) {
    let mut first: Option<Duration> = None;
    let mut until = bench.now() + FIRST_SAMPLE_WITHIN + window;
    let mut batches = Batches::new(bench);
    loop {
        let ended = batches.next(bench, until, sink, notes).await;
        for (now, s) in batches.take() {
            if first.is_none() && s.order == Order::InOrder {
                first = Some(now);
                until = now + window;
            }
            each(sink, &s, now);
        }
        if let Some(e) = ended {
            return (ended_or_no_data(e, first), first);
        }
    }
}

/// A window that ended without an in-order sample had no data.
fn ended_or_no_data(ended: Ended, first: Option<Duration>) -> Ended {
    match (ended, first) {
        (Ended::Duration, None) => Ended::NoData,
        (e, _) => e,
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
