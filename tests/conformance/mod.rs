//! Shared part of the device conformance tests (`tests/conformance_netft.rs`,
//! `tests/conformance_fanuc.rs`): which device is under test, the safe motion envelope for a real
//! robot, and helpers over the adapters' real transports.
//!
//! By default every test spawns the in-process emulator on 127.0.0.1, port 0. Environment
//! variables name a real device instead (docs/real-cell.md, "Bench conformance before the first
//! palpation"):
//! - `PALPATE_NETFT_ADDR`: `IP` or `IP:PORT` of a Net F/T box. PORT is the RDT UDP port (default
//!   49152); the TCP command port is 49151 and HTTP 80 unless `PALPATE_NETFT_TCP_PORT` /
//!   `PALPATE_NETFT_HTTP_PORT` say otherwise.
//! - `PALPATE_FANUC_ADDR`: `IP` or `IP:PORT` of the KAREL motion server (default port 11000);
//!   `PALPATE_FANUC_STATE_ADDR`: the state server (default: the same host, port 11002).
//! - `PALPATE_CONFORMANCE_ARM=1`: the real robot may move, inside the envelope below. Without it
//!   the tests that could move it (or RESET it) print why they skip; connect and reconnect still run.
//!
//! A bad value makes the test panic with a message naming the variable and the value.
//!
//! Every test holds [`exclusive`] for its whole run: a real box streams to one client and each
//! KAREL server tag takes one client, so the tests of one binary never talk to a device at once.

#![allow(dead_code, reason = "each test binary uses a different subset")]

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::time::Duration;

use adapters::fanuc::client::{FanucClient, Snapshot};
use adapters::fanuc::envelope::Envelope;
use adapters::fanuc::link::{Event, LinkConfig, MoveError};
use adapters::fanuc::transport::TransportError;
use adapters::fanuc::wire::{CartState, Pose, Termination};
use adapters::netft::link::LinkConfig as NetFtLinkConfig;
use adapters::netft::transport::TransportConfig;
use mock_hw::netft::{ConstantWrench, MockNetFt, MockPorts, NetFtOptions};
use mock_hw::robot::{FaultKnobs, RobotConfig, RobotServer};
use tokio::time::{Instant, timeout};

/// Names of the environment variables.
pub(crate) const NETFT_ADDR_VAR: &str = "PALPATE_NETFT_ADDR";
/// TCP command port of the box (default 49151).
pub(crate) const NETFT_TCP_PORT_VAR: &str = "PALPATE_NETFT_TCP_PORT";
/// HTTP port of the box (default 80).
pub(crate) const NETFT_HTTP_PORT_VAR: &str = "PALPATE_NETFT_HTTP_PORT";
/// The KAREL motion server.
pub(crate) const FANUC_ADDR_VAR: &str = "PALPATE_FANUC_ADDR";
/// The KAREL state server.
pub(crate) const FANUC_STATE_ADDR_VAR: &str = "PALPATE_FANUC_STATE_ADDR";
/// Permission to move the real robot.
pub(crate) const ARM_VAR: &str = "PALPATE_CONFORMANCE_ARM";

/// Default ports of the real devices.
pub(crate) const NETFT_RDT_PORT: u16 = 49152;
/// Net F/T TCP command port.
pub(crate) const NETFT_TCP_PORT: u16 = 49151;
/// Net F/T web server.
pub(crate) const NETFT_HTTP_PORT: u16 = 80;
/// KAREL motion server (`S4:`).
pub(crate) const FANUC_MOTION_PORT: u16 = 11000;
/// KAREL state server (`S3:`).
pub(crate) const FANUC_STATE_PORT: u16 = 11002;

/// Upper bound of every conformance test (each is wrapped in a `timeout` of this length).
pub(crate) const TEST_LIMIT: Duration = Duration::from_secs(60);
/// Bound of one wait for a device answer (a reply, a state, an event).
pub(crate) const WAIT: Duration = Duration::from_secs(10);

// ---------------------------------------------------------------------------------------------
// The safe envelope for a real robot
// ---------------------------------------------------------------------------------------------

/// Highest target above the start position, mm (+Z is up, away from the tissue).
pub(crate) const UP_MAX_MM: f64 = 5.0;
/// Largest lateral (X or Y) offset of a target from the start position, mm.
pub(crate) const LATERAL_MAX_MM: f64 = 2.0;
/// Largest step between two targets the adapter lets out during the tests, mm.
pub(crate) const STEP_MAX_MM: f64 = 1.5;
/// Fastest commanded speed, mm/s.
pub(crate) const SPEED_MAX_MM_S: f64 = 5.0;
/// Length of each move of the move test, mm.
pub(crate) const MOVE_STEP_MM: f32 = 1.0;
/// Speed of the move test, mm/s.
pub(crate) const MOVE_SPEED_MM_S: f32 = 5.0;
/// Length of the move the stop test interrupts, mm (straight up).
pub(crate) const STOP_MOVE_MM: f32 = 1.5;
/// Speed of the move the stop test interrupts, mm/s (1.5 s long: plenty of time to stop it).
pub(crate) const STOP_SPEED_MM_S: f32 = 1.0;
/// Straight-up target a raw client sends past the adapter at a speed the robot must refuse
/// (0 mm/s and [`RAW_FAST_MM_S`]: outside (0, max] on any cell). Inside the envelope, were it
/// executed.
pub(crate) const RAW_UP_MM: f32 = 0.5;
/// The too-fast speed of that raw move, mm/s (KAREL `ENV_SPD_MAX` and the emulator: 25 mm/s).
pub(crate) const RAW_FAST_MM_S: f32 = 1000.0;
/// A target counts as reached within this distance, mm (M-6iB repeatability ±0.08 mm, the
/// emulator's 0.08 mm, plus float32 positions).
pub(crate) const POSITION_TOL_MM: f64 = 0.2;
/// A robot at rest moves less than this between two states, mm.
pub(crate) const AT_REST_MM: f64 = 0.05;

// Relations the tests rely on, checked at compile time.
const _: () = assert!(STEP_MAX_MM <= 2.0, "the cell's KAREL step limit is 2 mm");
const _: () = assert!(MOVE_STEP_MM as f64 <= STEP_MAX_MM);
const _: () = assert!(STOP_MOVE_MM as f64 <= STEP_MAX_MM);
const _: () = assert!(STOP_MOVE_MM as f64 <= UP_MAX_MM);
const _: () = assert!(RAW_UP_MM as f64 <= STEP_MAX_MM);
const _: () = assert!(MOVE_SPEED_MM_S as f64 <= SPEED_MAX_MM_S);
const _: () = assert!(2.0 * (MOVE_STEP_MM as f64) <= UP_MAX_MM);
const _: () = assert!(MOVE_STEP_MM as f64 <= LATERAL_MAX_MM);

/// The adapter envelope of the conformance tests: a box from the start position up to
/// [`UP_MAX_MM`] above it and [`LATERAL_MAX_MM`] to each side, the floor at the start height,
/// steps of at most [`STEP_MAX_MM`] at most [`SPEED_MAX_MM_S`]. The adapter refuses (and latches
/// on) anything else before it reaches the wire.
pub(crate) fn safe_envelope(start: &Pose) -> Envelope {
    let (x, y, z) = (
        f64::from(start.x_mm),
        f64::from(start.y_mm),
        f64::from(start.z_mm),
    );
    Envelope {
        x_min_mm: x - LATERAL_MAX_MM,
        x_max_mm: x + LATERAL_MAX_MM,
        y_min_mm: y - LATERAL_MAX_MM,
        y_max_mm: y + LATERAL_MAX_MM,
        z_min_box_mm: z,
        z_max_mm: z + UP_MAX_MM,
        z_floor_mm: z,
        step_max_mm: STEP_MAX_MM,
        speed_max_mm_s: SPEED_MAX_MM_S,
    }
}

/// `start` moved by `(dx, dy, dz)` mm, orientation kept.
pub(crate) fn offset(start: &Pose, dx_mm: f32, dy_mm: f32, dz_mm: f32) -> Pose {
    Pose {
        x_mm: start.x_mm + dx_mm,
        y_mm: start.y_mm + dy_mm,
        z_mm: start.z_mm + dz_mm,
        ..*start
    }
}

// ---------------------------------------------------------------------------------------------
// Environment
// ---------------------------------------------------------------------------------------------

fn env(name: &str) -> Option<String> {
    match std::env::var(name) {
        Ok(v) if v.trim().is_empty() => None,
        Ok(v) => Some(v.trim().to_owned()),
        Err(std::env::VarError::NotPresent) => None,
        Err(std::env::VarError::NotUnicode(v)) => {
            panic!("{name}={v:?}: not valid UTF-8")
        }
    }
}

/// Parses `IP` or `IP:PORT` (`[v6]:PORT` for IPv6); a bare IP gets `default_port`.
///
/// # Errors
/// A message naming the variable and the value.
pub(crate) fn parse_host_port(
    var: &str,
    value: &str,
    default_port: u16,
) -> Result<SocketAddr, String> {
    if let Ok(addr) = value.parse::<SocketAddr>() {
        if addr.port() == 0 {
            return Err(format!("{var}={value:?}: port 0 is not a device port"));
        }
        return Ok(addr);
    }
    if let Ok(ip) = value.parse::<IpAddr>() {
        return Ok(SocketAddr::new(ip, default_port));
    }
    Err(format!(
        "{var}={value:?}: expected an IP address or IP:PORT (e.g. 192.168.1.1 or 192.168.1.1:{default_port})"
    ))
}

/// Parses a port number (1..=65535).
///
/// # Errors
/// A message naming the variable and the value.
pub(crate) fn parse_port(var: &str, value: &str) -> Result<u16, String> {
    match value.parse::<u16>() {
        Ok(0) | Err(_) => Err(format!("{var}={value:?}: expected a port number 1..=65535")),
        Ok(p) => Ok(p),
    }
}

/// Parses the motion permission: unset or `0` = no, `1` = yes.
///
/// # Errors
/// A message naming the variable and the value.
pub(crate) fn parse_arm(var: &str, value: Option<&str>) -> Result<bool, String> {
    match value {
        None | Some("0") => Ok(false),
        Some("1") => Ok(true),
        Some(other) => Err(format!(
            "{var}={other:?}: expected 1 (allow the real robot to move inside the conformance envelope) or 0"
        )),
    }
}

/// Where a real Net F/T box is, if the environment names one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NetFtAddrs {
    /// The box's IP.
    pub(crate) ip: IpAddr,
    /// RDT UDP port.
    pub(crate) rdt_port: u16,
    /// TCP command port.
    pub(crate) tcp_port: u16,
    /// HTTP port.
    pub(crate) http_port: u16,
}

/// Parses the Net F/T variables (values as read from the environment).
///
/// # Errors
/// A message naming the first bad variable and its value.
pub(crate) fn parse_netft_env(
    addr: Option<&str>,
    tcp_port: Option<&str>,
    http_port: Option<&str>,
) -> Result<Option<NetFtAddrs>, String> {
    let Some(addr) = addr else {
        return Ok(None);
    };
    let rdt = parse_host_port(NETFT_ADDR_VAR, addr, NETFT_RDT_PORT)?;
    let tcp_port = tcp_port.map_or(Ok(NETFT_TCP_PORT), |v| parse_port(NETFT_TCP_PORT_VAR, v))?;
    let http_port =
        http_port.map_or(Ok(NETFT_HTTP_PORT), |v| parse_port(NETFT_HTTP_PORT_VAR, v))?;
    Ok(Some(NetFtAddrs {
        ip: rdt.ip(),
        rdt_port: rdt.port(),
        tcp_port,
        http_port,
    }))
}

/// Parses the Fanuc variables: `(motion, state)` of a real robot, if named.
///
/// # Errors
/// A message naming the first bad variable and its value.
pub(crate) fn parse_fanuc_env(
    motion: Option<&str>,
    state: Option<&str>,
) -> Result<Option<(SocketAddr, SocketAddr)>, String> {
    match (motion, state) {
        (None, None) => Ok(None),
        (None, Some(s)) => Err(format!(
            "{FANUC_STATE_ADDR_VAR}={s:?} is set but {FANUC_ADDR_VAR} is not: name the motion server too"
        )),
        (Some(m), state) => {
            let motion = parse_host_port(FANUC_ADDR_VAR, m, FANUC_MOTION_PORT)?;
            let state = match state {
                Some(s) => parse_host_port(FANUC_STATE_ADDR_VAR, s, FANUC_STATE_PORT)?,
                None => SocketAddr::new(motion.ip(), FANUC_STATE_PORT),
            };
            Ok(Some((motion, state)))
        }
    }
}

fn or_panic<T>(r: Result<T, String>) -> T {
    r.unwrap_or_else(|message| panic!("{message}"))
}

/// The real Net F/T box named by the environment, if any (panics on a bad value).
pub(crate) fn netft_from_env() -> Option<NetFtAddrs> {
    or_panic(parse_netft_env(
        env(NETFT_ADDR_VAR).as_deref(),
        env(NETFT_TCP_PORT_VAR).as_deref(),
        env(NETFT_HTTP_PORT_VAR).as_deref(),
    ))
}

/// The real robot named by the environment, if any (panics on a bad value).
pub(crate) fn fanuc_from_env() -> Option<(SocketAddr, SocketAddr)> {
    or_panic(parse_fanuc_env(
        env(FANUC_ADDR_VAR).as_deref(),
        env(FANUC_STATE_ADDR_VAR).as_deref(),
    ))
}

/// `PALPATE_CONFORMANCE_ARM` (panics on a bad value).
pub(crate) fn arm_from_env() -> bool {
    or_panic(parse_arm(ARM_VAR, env(ARM_VAR).as_deref()))
}

static DEVICE: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// One test at a time per binary talks to a device.
pub(crate) async fn exclusive() -> tokio::sync::MutexGuard<'static, ()> {
    DEVICE.lock().await
}

/// Runs a test body under [`TEST_LIMIT`], so that a dead device fails the test instead of hanging it.
pub(crate) async fn bounded<F: Future<Output = ()>>(name: &str, body: F) {
    let _device = exclusive().await;
    if timeout(TEST_LIMIT, body).await.is_err() {
        panic!("{name}: not finished within {TEST_LIMIT:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// Net F/T under test
// ---------------------------------------------------------------------------------------------

/// The wrench the emulated box measures (N, N·m): non-zero on every axis, so a tare is visible.
pub(crate) const EMULATED_WRENCH: [f64; 6] = [0.1, -0.2, 1.5, 0.001, 0.0, -0.002];
/// RDT rate the emulated box is configured with (the rate `palpate mock` uses).
pub(crate) const EMULATED_RATE_HZ: u32 = 1000;

/// A Net F/T box: the emulator (default) or the real one named by the environment.
#[derive(Debug)]
pub(crate) struct NetFtUnderTest {
    /// Where it is.
    pub(crate) addrs: NetFtAddrs,
    /// The emulator, when no real box is named.
    pub(crate) mock: Option<MockNetFt>,
}

impl NetFtUnderTest {
    /// Spawns the emulator on 127.0.0.1 port 0, or points at the real box.
    pub(crate) async fn open() -> Self {
        if let Some(addrs) = netft_from_env() {
            println!("Net F/T under test: the box named by {NETFT_ADDR_VAR}: {addrs:?}");
            return Self { addrs, mock: None };
        }
        let mock = MockNetFt::spawn(
            NetFtOptions {
                rdt_rate_hz: EMULATED_RATE_HZ,
                ..NetFtOptions::default()
            },
            Box::new(ConstantWrench(EMULATED_WRENCH)),
            MockPorts::default(),
        )
        .await
        .expect("the Net F/T emulator binds 127.0.0.1 port 0");
        let addrs = NetFtAddrs {
            ip: IpAddr::V4(Ipv4Addr::LOCALHOST),
            rdt_port: mock.udp_addr().port(),
            tcp_port: mock.tcp_addr().port(),
            http_port: mock.http_addr().port(),
        };
        Self {
            addrs,
            mock: Some(mock),
        }
    }

    /// True for the emulator.
    pub(crate) const fn is_emulator(&self) -> bool {
        self.mock.is_some()
    }

    /// RDT (UDP) address.
    pub(crate) const fn rdt_addr(&self) -> SocketAddr {
        SocketAddr::new(self.addrs.ip, self.addrs.rdt_port)
    }

    /// TCP command address.
    pub(crate) const fn tcp_addr(&self) -> SocketAddr {
        SocketAddr::new(self.addrs.ip, self.addrs.tcp_port)
    }

    /// HTTP address.
    pub(crate) const fn http_addr(&self) -> SocketAddr {
        SocketAddr::new(self.addrs.ip, self.addrs.http_port)
    }

    /// Transport settings for this box: its ports, and a stale bound long enough that a loaded
    /// machine's scheduling never restarts the stream mid-test (a restart renumbers it).
    pub(crate) fn transport(&self) -> TransportConfig {
        TransportConfig {
            rdt_port: self.addrs.rdt_port,
            tcp_port: self.addrs.tcp_port,
            http_port: self.addrs.http_port,
            link: NetFtLinkConfig {
                stale_after: Some(Duration::from_secs(2)),
                ..NetFtLinkConfig::default()
            },
            ..TransportConfig::new(self.addrs.ip)
        }
    }

    /// Stops the emulator.
    pub(crate) async fn close(self) {
        if let Some(m) = self.mock {
            m.shutdown().await;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Fanuc under test
// ---------------------------------------------------------------------------------------------

/// A robot: the emulator (default) or the real one named by the environment.
#[derive(Debug)]
pub(crate) struct FanucUnderTest {
    /// Motion server.
    pub(crate) motion: SocketAddr,
    /// State server.
    pub(crate) state: SocketAddr,
    /// The emulator, when no real robot is named.
    pub(crate) server: Option<RobotServer>,
}

impl FanucUnderTest {
    /// Spawns the emulator (with `config`) on 127.0.0.1 port 0, or points at the real robot.
    pub(crate) async fn open(config: RobotConfig) -> Self {
        if let Some((motion, state)) = fanuc_from_env() {
            println!(
                "robot under test: the robot named by {FANUC_ADDR_VAR}: motion {motion}, state {state}"
            );
            return Self {
                motion,
                state,
                server: None,
            };
        }
        let any = SocketAddr::from((Ipv4Addr::LOCALHOST, 0));
        let (server, addrs) = mock_hw::robot::spawn_tcp(config, FaultKnobs::default(), any, any)
            .await
            .expect("the robot emulator binds 127.0.0.1 port 0");
        Self {
            motion: addrs.motion,
            state: addrs.state,
            server: Some(server),
        }
    }

    /// True for the emulator.
    pub(crate) const fn is_emulator(&self) -> bool {
        self.server.is_some()
    }

    /// True when this test may move (or RESET) the robot: always on the emulator; on the real
    /// robot only with `PALPATE_CONFORMANCE_ARM=1`. Prints why not.
    pub(crate) fn may_move(&self, test: &str) -> bool {
        if self.is_emulator() || arm_from_env() {
            return true;
        }
        println!(
            "{test}: SKIPPED on the robot named by {FANUC_ADDR_VAR}: set {ARM_VAR}=1 to allow moves of at most {UP_MAX_MM} mm up and {LATERAL_MAX_MM} mm sideways at {SPEED_MAX_MM_S} mm/s (docs/real-cell.md)"
        );
        false
    }

    /// Connects a client (retrying for a few seconds: a KAREL tag re-accepts ~100 ms after the
    /// previous client left).
    pub(crate) async fn client(&self, config: LinkConfig) -> FanucClient {
        let deadline = Instant::now() + WAIT;
        loop {
            match FanucClient::connect_tcp(config, self.motion, self.state).await {
                Ok(c) => return c,
                Err(e) if Instant::now() < deadline => {
                    println!("connect to {} / {}: {e}; retrying", self.motion, self.state);
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
                Err(e) => panic!(
                    "cannot connect to the robot (motion {}, state {}): {e}",
                    self.motion, self.state
                ),
            }
        }
    }

    /// The current pose, read by a short-lived client that moves nothing.
    pub(crate) async fn current_pose(&self) -> Pose {
        let mut c = self.client(LinkConfig::new(Envelope::default())).await;
        let state = wait_state(&mut c, |_| true).await;
        c.shutdown().await;
        assert!(state.pose.is_finite(), "robot pose {:?}", state.pose);
        state.pose
    }

    /// Stops the emulator.
    pub(crate) async fn close(self) {
        if let Some(s) = self.server {
            s.shutdown().await;
        }
    }
}

/// A link config whose envelope is [`safe_envelope`] around `start`.
pub(crate) fn safe_link(start: &Pose) -> LinkConfig {
    LinkConfig::new(safe_envelope(start))
}

/// Waits (bounded) for a snapshot satisfying `pred`.
pub(crate) async fn wait_snapshot(
    client: &mut FanucClient,
    what: &str,
    pred: impl Fn(&Snapshot) -> bool,
) -> Snapshot {
    match timeout(WAIT, client.wait_for(pred)).await {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => panic!("waiting for {what}: {e}"),
        Err(_) => panic!(
            "waiting for {what}: not within {WAIT:?}; last snapshot {:?}",
            client.snapshot()
        ),
    }
}

/// Waits (bounded) for a CART_STATE satisfying `pred`.
pub(crate) async fn wait_state(
    client: &mut FanucClient,
    pred: impl Fn(&CartState) -> bool,
) -> CartState {
    let snap = wait_snapshot(client, "a CART_STATE", |s| {
        s.state.is_some_and(|st| pred(&st))
    })
    .await;
    snap.state
        .unwrap_or_else(|| panic!("snapshot without state: {snap:?}"))
}

/// Waits until `n` more CART_STATEs have arrived and returns the newest.
pub(crate) async fn states_later(client: &mut FanucClient, n: i32) -> CartState {
    let now = wait_state(client, |_| true).await;
    let seq = now.seq;
    wait_state(client, move |st| st.seq.wrapping_sub(seq) >= n).await
}

/// Waits (bounded) for an event satisfying `pred`; returns it and every event seen before it.
pub(crate) async fn next_event(
    client: &mut FanucClient,
    what: &str,
    pred: impl Fn(&Event) -> bool,
) -> (Event, Vec<Event>) {
    let mut before = Vec::new();
    let found = timeout(WAIT, async {
        loop {
            match client.next_event().await {
                Some(e) if pred(&e) => return e,
                Some(e) => before.push(e),
                None => panic!("client ended while waiting for {what}"),
            }
        }
    })
    .await;
    match found {
        Ok(e) => (e, before),
        Err(_) => panic!("no {what} within {WAIT:?}; events so far {before:?}"),
    }
}

/// Arms (RESET) and waits for a STATUS that allows motion and a CART_STATE.
pub(crate) async fn arm(client: &mut FanucClient) -> Snapshot {
    client.arm().await.expect("arm starts");
    let (event, _) = next_event(client, "Armed", |e| {
        matches!(e, Event::Armed | Event::ArmRefused { .. })
    })
    .await;
    assert_eq!(event, Event::Armed, "the robot refused RESET");
    wait_snapshot(
        client,
        "a STATUS allowing motion (drives on, no alarm, program running, deadman held in T1)",
        |s| s.state.is_some() && s.status.is_some_and(|st| st.allows_motion()),
    )
    .await
}

/// Sends a FINE move, retrying for a moment while the STATUS is a few ms too old for the link.
pub(crate) async fn send_move(client: &FanucClient, target: Pose, speed_mm_s: f32) -> i32 {
    let deadline = Instant::now() + WAIT;
    loop {
        match client
            .send_move(target, speed_mm_s, Termination::Fine)
            .await
        {
            Ok(seq) => return seq,
            Err(TransportError::Move(MoveError::StatusStale { .. }))
                if Instant::now() < deadline =>
            {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            Err(e) => panic!("send_move to {target:?} at {speed_mm_s} mm/s: {e}"),
        }
    }
}
