//! `palpate robot`: the robot alone, through its one driver ([`FanucDriver`], the runner's) and
//! the trial's Fanuc link and envelope:
//! `status`, `ping`, `jog`. `jog` moves only with `--arm`, and every layer's envelope applies: the
//! adapter's (the link refuses and latches), the safety monitor's (checked here before anything is
//! sent) and the robot program's (the KAREL server, or the emulator, rejects with a reason).

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::Duration;

use adapters::fanuc::link::{Event as FanucEvent, Fault as FanucFault, MoveError};
use adapters::fanuc::wire::{CartState, Pose, RobotStatus};
use clap::{Args, Subcommand};
use serde::Serialize;

use super::common::load_config;
use super::exit;
use crate::analysis::stats::percentile;
use crate::host::fixed_precision;
use crate::host::safety::{SafetyMonitor, Verdict};
use adapters::fanuc::driver::{FanucDriver, RobotPeer, Wake};
use adapters::fanuc::link::{Link as FanucLink, Port};
use adapters::fanuc::transport::TransportError;
use adapters::fanuc::wire::Termination;

use crate::host::geometry::CellGeometry;
use crate::rt::cellconfig::{CellConfig, FanucSection};
use crate::rt::inspect::{HeartbeatWatch, Heartbeats};
use crate::rt::sigint::Sigint;

/// A Fanuc link that also counts the robot's heartbeats on the motion port (`palpate robot`).
struct WatchedRobot<'a> {
    link: &'a mut FanucLink,
    heartbeats: &'a mut HeartbeatWatch,
}

impl RobotPeer for WatchedRobot<'_> {
    fn poll_timeout(&self) -> Option<Duration> {
        self.link.poll_timeout()
    }

    fn handle_bytes(&mut self, now: Duration, port: Port, bytes: &[u8]) {
        if port == Port::Motion {
            self.heartbeats.feed(now, bytes);
        }
        self.link.handle_bytes(now, port, bytes);
    }

    fn handle_closed(&mut self, now: Duration, port: Port) {
        self.link.handle_disconnect(now, port);
    }

    fn handle_timeout(&mut self, now: Duration) {
        self.link.handle_timeout(now);
    }

    fn poll_transmit(&mut self, _now: Duration) -> Option<Vec<u8>> {
        self.link.poll_transmit()
    }
}

/// The robot through its driver: the trial's link (disarmed until `arm`), the heartbeat count and
/// Ctrl-C as the driver's other wake.
struct Robot {
    driver: FanucDriver,
    link: FanucLink,
    heartbeats: HeartbeatWatch,
    sigint: Sigint,
}

impl Robot {
    async fn connect(
        fanuc: &FanucSection,
        geometry: &CellGeometry,
    ) -> Result<Self, TransportError> {
        let driver = FanucDriver::open(&fanuc.address(), tokio::time::Instant::now()).await?;
        let link = FanucLink::new(fanuc.link_config(geometry), driver.now());
        Ok(Self {
            driver,
            link,
            heartbeats: HeartbeatWatch::default(),
            sigint: Sigint::new(),
        })
    }

    fn now(&self) -> Duration {
        self.driver.now()
    }

    const fn link(&self) -> &FanucLink {
        &self.link
    }

    const fn heartbeats(&self) -> &Heartbeats {
        self.heartbeats.heartbeats()
    }

    const fn reconnects(&self) -> u32 {
        self.driver.reconnects()
    }

    fn connected(&self) -> bool {
        self.driver.connected()
    }

    /// Connects again; the link stays latched (re-arm to move).
    async fn reconnect(&mut self) -> Result<(), TransportError> {
        self.driver.reconnect().await?;
        let now = self.driver.now();
        self.link.handle_connect(now, Port::Motion);
        self.link.handle_connect(now, Port::State);
        self.heartbeats.reconnected();
        Ok(())
    }

    fn arm(&mut self) {
        // Already arming: the RESET in flight answers.
        let _ = self.link.arm(self.driver.now());
    }

    fn send_move(&mut self, target: Pose, speed_mm_s: f32) -> Result<i32, MoveError> {
        let now = self.driver.now();
        self.link
            .send_move(now, target, speed_mm_s, Termination::Fine)
    }

    fn stop(&mut self) {
        self.link.stop(self.driver.now());
    }

    fn ping(&mut self) {
        self.link.ping();
    }

    fn poll_event(&mut self) -> Option<FanucEvent> {
        self.link.poll_event()
    }

    async fn flush(&mut self) {
        let peer = &mut WatchedRobot {
            link: &mut self.link,
            heartbeats: &mut self.heartbeats,
        };
        self.driver.flush(peer).await;
    }

    /// One turn of the driver's loop, until `until` at the latest.
    async fn wait(&mut self, until: Duration) -> Wake<()> {
        let peer = &mut WatchedRobot {
            link: &mut self.link,
            heartbeats: &mut self.heartbeats,
        };
        self.driver
            .wait(peer, Some(until), self.sigint.recv())
            .await
    }

    async fn close(mut self) {
        let peer = &mut WatchedRobot {
            link: &mut self.link,
            heartbeats: &mut self.heartbeats,
        };
        self.driver.close(peer).await;
    }
}

/// Where the robot is.
#[derive(Debug, Clone, Args)]
pub struct RobotArgs {
    /// The cell configuration: `[fanuc]` (addresses, link timing, UFRAME/UTOOL) and `[geometry]`
    /// (the envelope of every layer).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
}

/// `palpate robot` subcommands.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// Live drives, e-stop, mode, error code, motion and the tool pose in UFRAME/UTOOL, refreshed in
    /// place (with --json: JSON lines), until --duration or Ctrl-C.
    Status {
        /// The robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// Stop after S seconds (default: at Ctrl-C).
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Refreshes (or JSON lines) per second.
        #[arg(long, value_name = "HZ", default_value_t = 10.0)]
        rate: f64,
    },
    /// Link round-trip times over --count PINGs (p50, p99, max), the robot's heartbeat and any
    /// reconnection.
    Ping {
        /// The robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// PINGs to send, one at a time.
        #[arg(long, value_name = "N", default_value_t = 20)]
        count: u32,
        /// Pause between PINGs, milliseconds.
        #[arg(long, value_name = "MS", default_value_t = 50)]
        interval_ms: u64,
    },
    /// One small relative move, to check directions and frames. Without --arm it prints what it
    /// would do, checks it against every PC-side limit, and moves nothing.
    Jog {
        /// The robot.
        #[command(flatten)]
        robot: RobotArgs,
        /// X offset, mm (UFRAME).
        #[arg(
            long,
            value_name = "MM",
            default_value_t = 0.0,
            allow_negative_numbers = true
        )]
        dx: f64,
        /// Y offset, mm.
        #[arg(
            long,
            value_name = "MM",
            default_value_t = 0.0,
            allow_negative_numbers = true
        )]
        dy: f64,
        /// Z offset, mm (+Z is up, away from the tissue).
        #[arg(
            long,
            value_name = "MM",
            default_value_t = 0.0,
            allow_negative_numbers = true
        )]
        dz: f64,
        /// Linear speed, mm/s.
        #[arg(long, value_name = "MM_S", default_value_t = 5.0)]
        speed: f64,
        /// Actually move. Never implied.
        #[arg(long)]
        arm: bool,
    },
}

/// Runs one `palpate robot` subcommand.
pub(super) async fn robot(command: RobotCommand, json: bool) -> i32 {
    match command {
        RobotCommand::Status {
            robot,
            duration,
            rate,
        } => status(&robot, duration, rate, json).await,
        RobotCommand::Ping {
            robot,
            count,
            interval_ms,
        } => ping(&robot, count, interval_ms, json).await,
        RobotCommand::Jog {
            robot,
            dx,
            dy,
            dz,
            speed,
            arm,
        } => jog(&robot, [dx, dy, dz], speed, arm, json).await,
    }
}

fn print_json<T: Serialize>(value: &T) {
    super::common::print_json("palpate robot", value);
}

async fn connect(cell: &CellConfig, command: &str) -> Result<Robot, i32> {
    Robot::connect(&cell.fanuc, &cell.geometry)
        .await
        .map_err(|e| {
            eprintln!(
                "palpate robot {command}: {e} (is PALP_SRV / PALP_STA running, or `palpate mock`?)"
            );
            exit::DEVICE
        })
}

/// How long the robot may take to send its first STATUS and CART_STATE.
const FIRST_STATE_WITHIN: Duration = Duration::from_secs(3);

/// Waits until the link has a STATUS and a CART_STATE (or the time is up, or Ctrl-C).
async fn first_state(bench: &mut Robot) -> Result<(RobotStatus, CartState), i32> {
    let until = bench.now() + FIRST_STATE_WITHIN;
    loop {
        let link = bench.link();
        if let (Some((_, s)), Some((_, c))) = (link.latest_status(), link.latest_state()) {
            return Ok((s, c));
        }
        if bench.now() >= until {
            eprintln!(
                "palpate robot: no STATUS and CART_STATE within {} s (is the state server PALP_STA running?)",
                FIRST_STATE_WITHIN.as_secs()
            );
            return Err(exit::DEVICE);
        }
        match bench.wait(until).await {
            Wake::Other(()) => return Err(exit::INTERRUPTED),
            Wake::Closed { .. } if !bench.connected() => {
                eprintln!("palpate robot: the robot closed the connection");
                return Err(exit::DEVICE);
            }
            _ => {}
        }
    }
}

fn position(p: &Pose) -> [f64; 3] {
    [f64::from(p.x_mm), f64::from(p.y_mm), f64::from(p.z_mm)]
}

fn pose6(p: &Pose) -> [f64; 6] {
    [p.x_mm, p.y_mm, p.z_mm, p.w_deg, p.p_deg, p.r_deg].map(f64::from)
}

// ---------------------------------------------------------------------------------------------
// status
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Serialize)]
struct StatusJson {
    t_s: f64,
    drives_powered: Option<bool>,
    e_stopped: Option<bool>,
    mode: &'static str,
    error_code: i32,
    in_error: Option<bool>,
    in_motion: Option<bool>,
    motion_possible: Option<bool>,
    allows_motion: bool,
    /// x, y, z (mm), w, p, r (deg) in UFRAME/UTOOL.
    pose: [f64; 6],
    uframe: i32,
    utool: i32,
    status_age_ms: f64,
    latched: Option<String>,
}

fn tri(t: adapters::fanuc::wire::TriState) -> Option<bool> {
    use adapters::fanuc::wire::TriState;
    match t {
        TriState::True => Some(true),
        TriState::False => Some(false),
        TriState::Unknown => None,
    }
}

fn mode_name(m: adapters::fanuc::wire::RobotMode) -> &'static str {
    use adapters::fanuc::wire::RobotMode;
    match m {
        RobotMode::Auto => "auto",
        RobotMode::Manual => "manual",
        RobotMode::Unknown => "unknown",
    }
}

fn status_header() -> String {
    format!(
        "  {:<7} {:<8} {:<9} {:>5}  {:<5}  {:<5} {:>9}  {:>9}  {:>9}  {:>8} {:>8} {:>8}",
        "drives",
        "e-stop",
        "mode",
        "error",
        "alarm",
        "moving",
        "x mm",
        "y mm",
        "z mm",
        "w deg",
        "p deg",
        "r deg"
    )
}

fn status_row(s: &RobotStatus, c: &CartState) -> String {
    let p = &c.pose;
    format!(
        "  {:<7} {:<8} {:<9} {:>5}  {:<5}  {:<5} {:>9.3}  {:>9.3}  {:>9.3}  {:>8.3} {:>8.3} {:>8.3}",
        s.drives_powered.on_off(),
        if s.e_stopped.is_true() {
            "PRESSED"
        } else {
            s.e_stopped.on_off()
        },
        mode_name(s.mode),
        s.error_code,
        s.in_error.yes_no(),
        if c.in_motion { "yes" } else { "no" },
        p.x_mm,
        p.y_mm,
        p.z_mm,
        p.w_deg,
        p.p_deg,
        p.r_deg
    )
}

async fn status(args: &RobotArgs, duration: Option<f64>, rate: f64, json: bool) -> i32 {
    let cell = match load_config(&args.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if let Some(d) = duration
        && !(d.is_finite() && d > 0.0 && d <= 86_400.0)
    {
        eprintln!("palpate robot status: --duration {d}: expected seconds in (0, 86400]");
        return exit::USAGE;
    }
    if !(rate.is_finite() && rate > 0.0 && rate <= 100.0) {
        eprintln!("palpate robot status: --rate {rate}: expected Hz in (0, 100]");
        return exit::USAGE;
    }
    let mut bench = match connect(&cell, "status").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    if let Err(code) = first_state(&mut bench).await {
        bench.close().await;
        return if code == exit::INTERRUPTED {
            exit::OK
        } else {
            code
        };
    }
    let tty = std::io::stdout().is_terminal();
    let period = Duration::from_secs_f64(1.0 / rate);
    let until =
        bench.now() + duration.map_or(Duration::from_secs(86_400 * 365), Duration::from_secs_f64);
    let mut out = std::io::BufWriter::new(std::io::stdout());
    if !json {
        let _ = writeln!(
            out,
            "robot {} (UFRAME {} / UTOOL {}; Ctrl-C to stop)",
            cell.fanuc.motion, cell.fanuc.uframe, cell.fanuc.utool
        );
        let _ = writeln!(out, "{}", status_header());
    }
    let mut next_show = bench.now();
    let mut rows = 0_u64;
    let mut last_latch: Option<FanucFault> = None;
    let mut interrupted = false;
    let mut lost = false;
    loop {
        let now = bench.now();
        if now >= next_show {
            next_show = now + period;
            let link = bench.link();
            if let (Some((at, s)), Some((_, c))) = (link.latest_status(), link.latest_state()) {
                let latched = link.latched().cloned();
                let result = if json {
                    serde_json::to_string(&StatusJson {
                        t_s: now.as_secs_f64(),
                        drives_powered: tri(s.drives_powered),
                        e_stopped: tri(s.e_stopped),
                        mode: mode_name(s.mode),
                        error_code: s.error_code,
                        in_error: tri(s.in_error),
                        in_motion: Some(c.in_motion),
                        motion_possible: tri(s.motion_possible),
                        allows_motion: s.allows_motion(),
                        pose: pose6(&c.pose),
                        uframe: cell.fanuc.uframe,
                        utool: cell.fanuc.utool,
                        status_age_ms: now.saturating_sub(at).as_secs_f64() * 1000.0,
                        latched: latched.as_ref().map(ToString::to_string),
                    })
                    .map_err(std::io::Error::other)
                    .and_then(|line| writeln!(out, "{line}"))
                } else if tty {
                    write!(out, "\r\x1b[2K{}", status_row(&s, &c))
                } else {
                    writeln!(out, "{}", status_row(&s, &c))
                };
                if !json
                    && latched != last_latch
                    && let Some(f) = &latched
                {
                    let _ = writeln!(out, "{}link latched: {}", if tty { "\n" } else { "" }, f);
                }
                last_latch = latched;
                rows += 1;
                if result.and_then(|()| out.flush()).is_err() {
                    break;
                }
            }
        }
        if now >= until {
            break;
        }
        match bench.wait(next_show.min(until)).await {
            Wake::Other(()) => {
                interrupted = true;
                break;
            }
            Wake::Closed { .. } if !bench.connected() => {
                lost = true;
                break;
            }
            _ => {}
        }
    }
    bench.close().await;
    if !json {
        if tty {
            let _ = writeln!(out);
        }
        let _ = writeln!(
            out,
            "{rows} refreshes{}",
            if interrupted {
                " (ended by Ctrl-C)"
            } else {
                ""
            }
        );
    }
    let _ = out.flush();
    if lost {
        eprintln!("palpate robot status: the robot closed the connection (exit 4)");
        return exit::DEVICE;
    }
    exit::OK
}

// ---------------------------------------------------------------------------------------------
// ping
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Serialize)]
struct PingJson {
    command: &'static str,
    sent: u32,
    answered: u32,
    rtt_p50_ms: Option<f64>,
    rtt_p99_ms: Option<f64>,
    rtt_max_ms: Option<f64>,
    heartbeats: Heartbeats,
    heartbeat_rate_hz: Option<f64>,
    pc_heartbeat_period_ms: u64,
    reconnects: u32,
    latched: Option<String>,
    interrupted: bool,
    exit_code: i32,
}

async fn ping(args: &RobotArgs, count: u32, interval_ms: u64, json: bool) -> i32 {
    let cell = match load_config(&args.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if !(1..=100_000).contains(&count) {
        eprintln!("palpate robot ping: --count {count}: expected 1 to 100000");
        return exit::USAGE;
    }
    if interval_ms > 60_000 {
        eprintln!("palpate robot ping: --interval-ms {interval_ms}: expected 0 to 60000");
        return exit::USAGE;
    }
    let mut bench = match connect(&cell, "ping").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let reply_timeout = Duration::from_millis(cell.fanuc.reply_timeout_ms);
    let interval = Duration::from_millis(interval_ms);
    let mut rtts = Vec::new();
    let mut sent = 0;
    let mut interrupted = false;
    let mut gave_up = false;
    'pings: while sent < count {
        if !bench.connected() && (bench.reconnects() >= 3 || bench.reconnect().await.is_err()) {
            gave_up = true;
            break;
        }
        // Events of earlier exchanges are done with.
        while bench.poll_event().is_some() {}
        bench.ping();
        sent += 1;
        let sent_at = bench.now();
        bench.flush().await;
        let deadline = sent_at + reply_timeout;
        'reply: loop {
            let wake = bench.wait(deadline).await;
            while let Some(e) = bench.poll_event() {
                if e == FanucEvent::Pong {
                    rtts.push(bench.now().saturating_sub(sent_at).as_secs_f64() * 1000.0);
                    break 'reply;
                }
            }
            match wake {
                Wake::Other(()) => {
                    interrupted = true;
                    break 'pings;
                }
                Wake::Closed { .. } if !bench.connected() => break 'reply,
                _ if bench.now() >= deadline => break 'reply,
                _ => {}
            }
        }
        let pause_until = bench.now() + interval;
        while sent < count && bench.now() < pause_until && bench.connected() {
            if bench.wait(pause_until).await == Wake::Other(()) {
                interrupted = true;
                break 'pings;
            }
        }
    }
    let heartbeats = *bench.heartbeats();
    let reconnects = bench.reconnects();
    let latched = bench.link().latched().map(ToString::to_string);
    bench.close().await;
    let answered = u32::try_from(rtts.len()).unwrap_or(u32::MAX);
    let mut sorted = rtts.clone();
    sorted.sort_by(f64::total_cmp);
    let code = if interrupted {
        exit::INTERRUPTED
    } else if answered < sent || gave_up {
        exit::DEVICE
    } else {
        exit::OK
    };
    let (p50, p99, max) = (
        percentile(&sorted, 50.0),
        percentile(&sorted, 99.0),
        sorted.last().copied(),
    );
    if json {
        print_json(&PingJson {
            command: "robot ping",
            sent,
            answered,
            rtt_p50_ms: p50,
            rtt_p99_ms: p99,
            rtt_max_ms: max,
            heartbeats,
            heartbeat_rate_hz: heartbeats.rate_hz(),
            pc_heartbeat_period_ms: cell.fanuc.heartbeat_period_ms,
            reconnects,
            latched,
            interrupted,
            exit_code: code,
        });
    } else {
        let ms = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.2} ms"));
        println!(
            "robot {}: {answered} of {sent} PINGs answered",
            cell.fanuc.motion
        );
        println!(
            "  round trip: p50 {}, p99 {}, max {}",
            ms(p50),
            ms(p99),
            ms(max)
        );
        println!(
            "  robot heartbeat: {} received{}, {} sequence gaps, longest gap {}",
            heartbeats.received,
            heartbeats
                .rate_hz()
                .map_or_else(String::new, |r| format!(" ({r:.1} Hz)")),
            heartbeats.seq_gaps,
            ms(heartbeats.longest_gap_ms)
        );
        println!(
            "  PC heartbeat: every {} ms; reconnects: {reconnects}",
            cell.fanuc.heartbeat_period_ms
        );
        if let Some(l) = &latched {
            println!("  link latched: {l}");
        }
        match code {
            exit::INTERRUPTED => eprintln!("palpate robot ping: interrupted (exit 130)"),
            exit::DEVICE => eprintln!(
                "palpate robot ping: {} PING(s) unanswered within {} ms (exit 4)",
                sent - answered,
                cell.fanuc.reply_timeout_ms
            ),
            _ => {}
        }
    }
    code
}

// ---------------------------------------------------------------------------------------------
// jog
// ---------------------------------------------------------------------------------------------

/// One layer's answer to the jog.
#[derive(Debug, Clone, Serialize)]
struct LayerCheck {
    layer: &'static str,
    ok: bool,
    /// Why it refused, with the limit and the config key that sets it.
    refused: Option<String>,
}

#[derive(Debug, Serialize)]
struct JogJson {
    command: &'static str,
    armed: bool,
    moved: bool,
    from: [f64; 6],
    target: [f64; 6],
    reached: Option<[f64; 6]>,
    displacement_mm: Option<[f64; 3]>,
    speed_mm_s: f64,
    uframe: i32,
    utool: i32,
    checks: Vec<LayerCheck>,
    error: Option<String>,
    exit_code: i32,
}

/// The config key a limit comes from.
fn key_of_envelope(e: &adapters::fanuc::envelope::EnvelopeError) -> &'static str {
    use adapters::fanuc::envelope::EnvelopeError;
    match e {
        EnvelopeError::OutsideBox { axis: "z", .. } => {
            "geometry.site_mm, geometry.floor_below_surface_mm, geometry.box_top_above_surface_mm"
        }
        EnvelopeError::OutsideBox { .. } => "geometry.site_mm, geometry.box_half_width_mm",
        EnvelopeError::BelowFloor { .. } => {
            "geometry.floor_below_surface_mm, geometry.floor_margin_mm"
        }
        EnvelopeError::StepTooLong { .. } => "geometry.step_max_mm",
        EnvelopeError::Speed { .. } => "geometry.speed_max_mm_s",
        _ => "the target",
    }
}

fn key_of_violation(v: &crate::host::safety::Violation) -> &'static str {
    use crate::host::safety::Violation;
    match v {
        Violation::BelowFloor { .. } => "geometry.floor_below_surface_mm, geometry.floor_margin_mm",
        Violation::OutsideEnvelope { .. } => {
            "geometry.site_mm, geometry.box_half_width_mm, geometry.box_top_above_surface_mm"
        }
        Violation::StepTooLong { .. } => "geometry.step_max_mm",
        _ => "the safety monitor's limits",
    }
}

/// The PC-side checks of a jog, in order: the step and speed limits of `[geometry]`, the safety
/// monitor, the adapter's envelope. Nothing is sent.
fn pc_checks(cell: &CellConfig, from: &Pose, target: &Pose, speed_mm_s: f64) -> Vec<LayerCheck> {
    let mut checks = Vec::new();
    let g = &cell.geometry;
    let step_mm = from.distance_mm(target);
    let mut limits = None;
    if step_mm > g.step_max_mm {
        limits = Some(format!(
            "the jog is {} mm long, over the step limit {} mm (geometry.step_max_mm)",
            fixed_precision::num(step_mm),
            fixed_precision::num(g.step_max_mm)
        ));
    } else if !(speed_mm_s > 0.0 && speed_mm_s <= g.speed_max_mm_s) {
        limits = Some(format!(
            "speed {} mm/s is not in (0, {}] mm/s (geometry.speed_max_mm_s)",
            fixed_precision::num(speed_mm_s),
            fixed_precision::num(g.speed_max_mm_s)
        ));
    }
    checks.push(LayerCheck {
        layer: "cell geometry (step and speed)",
        ok: limits.is_none(),
        refused: limits,
    });
    let monitor = match SafetyMonitor::new(cell.session.safety.clone()) {
        Ok(mut m) => {
            m.observe_robot(Duration::ZERO, position(from));
            match m.check_move(Duration::ZERO, position(target)) {
                Verdict::Allow => None,
                Verdict::Block { violation, .. } => {
                    Some(format!("{} ({})", violation, key_of_violation(&violation)))
                }
            }
        }
        Err(e) => Some(format!("the safety monitor refused its limits: {e}")),
    };
    checks.push(LayerCheck {
        layer: "safety monitor",
        ok: monitor.is_none(),
        refused: monitor,
    });
    let envelope = cell
        .geometry
        .envelope()
        .check(from, target, speed_mm_s as f32)
        .err()
        .map(|e| format!("{} ({})", e, key_of_envelope(&e)));
    checks.push(LayerCheck {
        layer: "adapter envelope",
        ok: envelope.is_none(),
        refused: envelope,
    });
    checks
}

/// How an armed jog went.
enum Moved {
    Done { reached: Pose },
    Refused(String),
    Failed(String),
    Interrupted,
}

/// Arms the link, sends the move, waits for it to finish and for the robot's pose after it.
async fn armed_move(bench: &mut Robot, target: Pose, speed_mm_s: f32) -> Moved {
    let arm_by = bench.now() + Duration::from_secs(3);
    bench.arm();
    // Armed, then a STATUS after arming (the link sends a move only on one).
    let seq = loop {
        let result = if bench.link().is_armed() {
            Some(bench.send_move(target, speed_mm_s))
        } else {
            None
        };
        match result {
            Some(Ok(seq)) => break seq,
            Some(Err(MoveError::StatusStale { .. })) | None => {}
            Some(Err(MoveError::Envelope(e))) => {
                return Moved::Refused(format!(
                    "adapter envelope: {} ({})",
                    e,
                    key_of_envelope(&e)
                ));
            }
            Some(Err(e)) => return Moved::Failed(e.to_string()),
        }
        if bench.now() >= arm_by {
            return Moved::Failed("the robot did not arm within 3 s".into());
        }
        let wake = bench.wait(arm_by).await;
        while let Some(e) = bench.poll_event() {
            match e {
                FanucEvent::ArmRefused { alarm_code } => {
                    return Moved::Failed(format!(
                        "the robot refused to arm (alarm {alarm_code}): is the e-stop released and the alarm reset?"
                    ));
                }
                FanucEvent::Latched(f) => return Moved::Failed(f.to_string()),
                _ => {}
            }
        }
        if wake == Wake::Other(()) {
            return Moved::Interrupted;
        }
    };
    let distance_mm = bench
        .link()
        .latest_state()
        .map_or(0.0, |(_, s)| s.pose.distance_mm(&target));
    let done_by = bench.now()
        + Duration::from_secs_f64(2.0 * distance_mm / f64::from(speed_mm_s).max(0.1) + 5.0);
    let mut done_at = None;
    loop {
        let wake = bench.wait(done_by).await;
        while let Some(e) = bench.poll_event() {
            match e {
                FanucEvent::MoveDone { seq: s, .. } if s == seq => done_at = Some(bench.now()),
                FanucEvent::Latched(FanucFault::MoveRejected {
                    reason, alarm_code, ..
                }) => {
                    let text = format!(
                        "the robot rejected the move: {} (alarm {alarm_code})",
                        reason
                    );
                    return if reason.is_envelope() {
                        Moved::Refused(format!(
                            "{text}; the robot program's envelope (ENV_* in palp_cfg.kl)"
                        ))
                    } else {
                        Moved::Failed(text)
                    };
                }
                FanucEvent::Latched(f) => return Moved::Failed(f.to_string()),
                _ => {}
            }
        }
        if wake == Wake::Other(()) {
            bench.stop();
            bench.flush().await;
            return Moved::Interrupted;
        }
        // Done, and a CART_STATE since then that no longer moves: the pose it ended at.
        if let (Some(at), Some((state_at, state))) = (done_at, bench.link().latest_state())
            && state_at > at
            && !state.in_motion
        {
            return Moved::Done {
                reached: state.pose,
            };
        }
        if bench.now() >= done_by {
            return Moved::Failed(format!(
                "move {seq} not done within {:.1} s",
                done_by.as_secs_f64()
            ));
        }
    }
}

#[allow(
    clippy::too_many_lines,
    reason = "one flow: connect, check, print, move, report"
)]
async fn jog(args: &RobotArgs, delta_mm: [f64; 3], speed_mm_s: f64, arm: bool, json: bool) -> i32 {
    let cell = match load_config(&args.config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if delta_mm.iter().chain([&speed_mm_s]).any(|v| !v.is_finite()) {
        eprintln!("palpate robot jog: --dx, --dy, --dz and --speed must be finite numbers");
        return exit::USAGE;
    }
    if delta_mm.iter().all(|v| *v == 0.0) {
        eprintln!("palpate robot jog: give the move: --dx, --dy and/or --dz in mm");
        return exit::USAGE;
    }
    let mut bench = match connect(&cell, "jog").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let (status, state) = match first_state(&mut bench).await {
        Ok(s) => s,
        Err(code) => {
            bench.close().await;
            return code;
        }
    };
    let from = state.pose;
    let target = Pose::new(
        (f64::from(from.x_mm) + delta_mm[0]) as f32,
        (f64::from(from.y_mm) + delta_mm[1]) as f32,
        (f64::from(from.z_mm) + delta_mm[2]) as f32,
        from.w_deg,
        from.p_deg,
        from.r_deg,
    );
    let checks = pc_checks(&cell, &from, &target, speed_mm_s);
    let refused: Vec<String> = checks
        .iter()
        .filter_map(|c| c.refused.as_ref().map(|r| format!("{}: {r}", c.layer)))
        .collect();
    let ready = status.allows_motion();
    if !json {
        println!(
            "jog in UFRAME {} / UTOOL {}: ({:+.3}, {:+.3}, {:+.3}) mm at {} mm/s",
            cell.fanuc.uframe,
            cell.fanuc.utool,
            delta_mm[0],
            delta_mm[1],
            delta_mm[2],
            fixed_precision::num(speed_mm_s)
        );
        println!("  from   {}", from);
        println!("  to     {}", target);
        for c in &checks {
            match &c.refused {
                None => println!("  {:<31} ok", c.layer),
                Some(r) => println!("  {:<31} REFUSED: {r}", c.layer),
            }
        }
        if !arm || !refused.is_empty() {
            println!(
                "  {:<31} {}",
                "robot program (KAREL server)",
                if refused.is_empty() {
                    "checks the move when it is sent (--arm)"
                } else {
                    "not asked: nothing is sent"
                }
            );
        }
        println!(
            "  robot status: {}{}",
            status,
            if ready {
                String::new()
            } else {
                format!(" (does not allow motion: {})", status.not_ready_because())
            }
        );
    }
    let mut result = JogJson {
        command: "robot jog",
        armed: arm,
        moved: false,
        from: pose6(&from),
        target: pose6(&target),
        reached: None,
        displacement_mm: None,
        speed_mm_s,
        uframe: cell.fanuc.uframe,
        utool: cell.fanuc.utool,
        checks,
        error: None,
        exit_code: exit::OK,
    };
    let code = if !refused.is_empty() {
        result.error = Some(format!("refused: {}", refused.join("; ")));
        exit::SAFETY
    } else if !ready {
        result.error = Some(format!(
            "the robot does not allow motion: {}",
            status.not_ready_because()
        ));
        exit::DEVICE
    } else if !arm {
        exit::OK
    } else {
        match armed_move(&mut bench, target, speed_mm_s as f32).await {
            Moved::Done { reached } => {
                result.moved = true;
                result.reached = Some(pose6(&reached));
                result.displacement_mm = Some([
                    f64::from(reached.x_mm) - f64::from(from.x_mm),
                    f64::from(reached.y_mm) - f64::from(from.y_mm),
                    f64::from(reached.z_mm) - f64::from(from.z_mm),
                ]);
                exit::OK
            }
            Moved::Refused(why) => {
                result.error = Some(format!("refused: {why}"));
                exit::SAFETY
            }
            Moved::Failed(why) => {
                result.error = Some(why);
                exit::DEVICE
            }
            Moved::Interrupted => {
                result.error = Some("interrupted: a stop was sent".into());
                exit::INTERRUPTED
            }
        }
    };
    bench.close().await;
    result.exit_code = code;
    if json {
        print_json(&result);
    } else {
        if arm && refused.is_empty() && ready {
            println!(
                "  {:<31} {}",
                "robot program (KAREL server)",
                match (&result.error, result.moved) {
                    (_, true) => "accepted".to_owned(),
                    (Some(e), false) if code == exit::SAFETY => {
                        format!("REFUSED: {}", e.trim_start_matches("refused: "))
                    }
                    (Some(e), false) => format!("failed: {e}"),
                    (None, false) => "not done".to_owned(),
                }
            );
        }
        if let (Some(reached), Some(d)) = (result.reached, result.displacement_mm) {
            println!(
                "  reached x {:.3} y {:.3} z {:.3} mm: moved ({:+.3}, {:+.3}, {:+.3}) mm, {:.3} mm from the target",
                reached[0],
                reached[1],
                reached[2],
                d[0],
                d[1],
                d[2],
                ((reached[0] - result.target[0]).powi(2)
                    + (reached[1] - result.target[1]).powi(2)
                    + (reached[2] - result.target[2]).powi(2))
                .sqrt()
            );
        }
        if code == exit::OK && !arm {
            println!("not armed: nothing was moved (pass --arm to move)");
        }
        if let Some(e) = &result.error {
            eprintln!("palpate robot jog: {e} (exit {code})");
        }
    }
    code
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jog_over_the_step_limit_is_refused_naming_the_key() {
        let cell = CellConfig::default();
        let [x, y, z] = cell.geometry.start_mm();
        let from = Pose::new(x as f32, y as f32, z as f32, 180.0, 0.0, 0.0);
        let target = Pose::new(x as f32, y as f32, (z + 30.0) as f32, 180.0, 0.0, 0.0);
        let checks = pc_checks(&cell, &from, &target, 5.0);
        let geometry = &checks[0];
        assert!(!geometry.ok);
        let why = geometry.refused.as_deref().unwrap_or_default();
        assert!(why.contains("geometry.step_max_mm"), "{why}");
        assert!(why.contains("30 mm"), "{why}");
        // A 1 mm jog up passes every PC-side layer.
        let up = Pose::new(x as f32, y as f32, (z + 1.0) as f32, 180.0, 0.0, 0.0);
        assert!(pc_checks(&cell, &from, &up, 5.0).iter().all(|c| c.ok));
    }

    #[test]
    fn a_jog_below_the_floor_is_refused_by_the_monitor_and_the_adapter() {
        let cell = CellConfig::default();
        let [x, y, z] = cell.geometry.start_mm();
        let from = Pose::new(x as f32, y as f32, z as f32, 180.0, 0.0, 0.0);
        // The start is 10 mm above the surface and the floor 8 mm below it: 20 mm down is below.
        let down = Pose::new(x as f32, y as f32, (z - 20.0) as f32, 180.0, 0.0, 0.0);
        let checks = pc_checks(&cell, &from, &down, 5.0);
        assert!(checks[0].ok, "20 mm is within the step limit");
        for c in &checks[1..] {
            let why = c.refused.as_deref().unwrap_or_default();
            assert!(why.contains("floor"), "{}: {why}", c.layer);
            assert!(why.contains("geometry.floor_below_surface_mm"), "{why}");
        }
    }
}
