//! The pure Net F/T box model: bytes and `now` in, datagrams, replies and a deadline out.
//!
//! Time is a [`Duration`] since an epoch the caller chooses; the box powers up at
//! [`NetFtOptions::power_on`]. ft_sequence counts at the internal rate (7000 Hz) from power-up;
//! rdt_sequence restarts at 1 on every start request; the stream goes to the address of the last
//! start request ("last requester wins"). Every byte goes through `adapters::netft::wire`.

use std::cell::Cell;
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::net::SocketAddr;
use std::time::Duration;

use adapters::netft::wire::{
    self, CalInfo, ForceUnit, RdtCommand, RdtRecord, RdtRequest, ReadFtReply, Scaling, Status,
    TcpCommand, TorqueUnit, WireError, WriteReply,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::faults::{FaultOptions, Injected};
use super::noise::NoiseRng;
use super::source::ForceSource;

/// A transducer calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// Serial number (`calsn`).
    pub serial: String,
    /// Part number (`calpn`), e.g. `SI-12-0.12`.
    pub part: String,
    /// Sensing range per axis: Fx Fy Fz in N, Tx Ty Tz in N·m.
    pub range_si: [f64; 6],
    /// Counts per force in the calibration's native unit (N).
    pub calcpf: u32,
    /// Counts per torque in the calibration's native unit (N-mm).
    pub calcpt: u32,
    /// 16-bit scale factors for TCP READFT (counts32 per count16).
    pub scale_factors: [u16; 6],
    /// Calibration date (`caldt`).
    pub date: String,
}

/// [`Calibration::nano17_si_12_0_12`]'s sensing ranges and scale factors, for a box without
/// calibrations (which [`NetFtBox`] reads as that calibration).
const NANO17_RANGE_SI: [f64; 6] = [12.0, 12.0, 17.0, 0.12, 0.12, 0.12];
const NANO17_SCALE_FACTORS: [u16; 6] = [15_260, 15_260, 15_260, 92, 92, 92];

impl Calibration {
    /// Nano17 SI-12-0.12: ±12 N (Fx, Fy), ±17 N (Fz), ±120 N·mm.
    #[must_use]
    pub fn nano17_si_12_0_12() -> Self {
        Self {
            serial: "FT24093".into(),
            part: "SI-12-0.12".into(),
            range_si: NANO17_RANGE_SI,
            calcpf: 1_000_000,
            calcpt: 1_000,
            scale_factors: NANO17_SCALE_FACTORS,
            date: "2026-01-15".into(),
        }
    }

    /// Nano17 SI-25-0.25: ±25 N (Fx, Fy), ±35 N (Fz), ±250 N·mm.
    #[must_use]
    pub fn nano17_si_25_0_25() -> Self {
        Self {
            serial: "FT24094".into(),
            part: "SI-25-0.25".into(),
            range_si: [25.0, 25.0, 35.0, 0.25, 0.25, 0.25],
            calcpf: 1_000_000,
            calcpt: 1_000,
            scale_factors: [15_260, 15_260, 15_260, 92, 92, 92],
            date: "2026-01-15".into(),
        }
    }
}

/// One configuration slot (`config.cgi?cfgid=`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConfigSlot {
    /// Name (`cfgnam`).
    pub name: String,
    /// Calibration used (`cfgcalsel`).
    pub calibration: u32,
    /// Units and counts per unit of the RDT output.
    pub scaling: Scaling,
    /// Tool transform dx dy dz rx ry rz (`cfgtfx`).
    pub transform: [f64; 6],
}

impl Default for ConfigSlot {
    fn default() -> Self {
        Self {
            name: "Nano17 N/Nm".into(),
            calibration: 0,
            scaling: Scaling::default(),
            transform: [0.0; 6],
        }
    }
}

/// Options of the box model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NetFtOptions {
    /// Model time of power-up.
    pub power_on: Duration,
    /// Internal sample rate (7000 Hz on a real box; raise only for ingest benchmarks).
    pub internal_rate_hz: u32,
    /// Initial `comrdtrate` (rounded as the box does).
    pub rdt_rate_hz: u32,
    /// Initial `comrdtbsiz` (1..=40).
    pub rdt_buffer_size: u32,
    /// Standard deviation of the force noise (N); 1/320 N is the SI-12-0.12 resolution.
    pub noise_force_n: f64,
    /// Standard deviation of the torque noise (N·m).
    pub noise_torque_nm: f64,
    /// Seed of the noise generator (separate from the fault seed).
    pub noise_seed: u64,
    /// Calibrations (`cfgcalsel` selects one); the first is the default.
    pub calibrations: Vec<Calibration>,
    /// Faults.
    pub faults: FaultOptions,
    /// Largest number of datagrams generated but not yet released.
    pub max_in_flight: usize,
}

impl Default for NetFtOptions {
    fn default() -> Self {
        Self {
            power_on: Duration::ZERO,
            internal_rate_hz: wire::INTERNAL_RATE_HZ,
            rdt_rate_hz: wire::INTERNAL_RATE_HZ,
            rdt_buffer_size: 1,
            noise_force_n: 1.0 / 320.0,
            noise_torque_nm: 1.0 / 64_000.0,
            noise_seed: 1,
            calibrations: vec![
                Calibration::nano17_si_12_0_12(),
                Calibration::nano17_si_25_0_25(),
            ],
            faults: FaultOptions::default(),
            max_in_flight: 1 << 16,
        }
    }
}

/// A monitor condition written with WRITETHRESHOLD.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Threshold {
    /// Axis 0..=5.
    pub axis: u8,
    /// +1 greater than, −1 less than.
    pub comparison: i8,
    /// Threshold in 16-bit counts.
    pub compare_value: i16,
    /// Output code.
    pub output_code: u8,
}

/// Number of monitor conditions on a Net F/T.
pub const MONITOR_CONDITIONS: usize = 16;
/// Number of configuration slots.
pub const CONFIG_SLOTS: usize = 16;

/// Stored (persistent) settings of the box.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// `comrdtrate` as stored (rounded to 7000/n).
    pub rdt_rate_hz: u32,
    /// `comrdtbsiz`.
    pub rdt_buffer_size: u32,
    /// `comrdte`.
    pub rdt_enabled: bool,
    /// `setuserfilter`.
    pub user_filter: u32,
    /// `setcfgsel` (0-based).
    pub active_config: u32,
    /// Configuration slots.
    pub configs: Vec<ConfigSlot>,
    /// `setbias0..5` in counts (the RDT bias 0x0042 writes it too).
    pub bias_counts: [i32; 6],
    /// `setmce` / READFT MCEnable: enabled monitor conditions.
    pub mc_enable: u16,
    /// Monitor conditions.
    pub thresholds: [Option<Threshold>; MONITOR_CONDITIONS],
    /// Last WRITETRANSFORM (units codes and values ×100).
    pub tcp_transform: Option<(u8, u8, [i16; 6])>,
}

#[derive(Debug, Clone)]
struct Stream {
    peer: SocketAddr,
    command: RdtCommand,
    id: u64,
    next_rdt: u32,
    next_tick: u64,
    decimation: u64,
    per_datagram: u32,
    remaining: Option<u32>,
    /// When the next datagram is generated: the model time of its last record's tick (kept by
    /// [`NetFtBox::refresh_generation`] whenever `next_tick` moves; a reboot drops the stream).
    gen_at: Duration,
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct InFlight {
    release: Duration,
    order: u64,
    peer: SocketAddr,
    bytes: Vec<u8>,
    stream_id: u64,
    first_rdt: u32,
    records: u32,
    valid: bool,
    duplicate: bool,
    saturated: u32,
    forced: u32,
}

/// A datagram just measured and encoded, before the fault knobs.
#[derive(Debug)]
struct Generated {
    peer: SocketAddr,
    stream_id: u64,
    first_rdt: u32,
    records: u32,
    bytes: Vec<u8>,
    saturated: u32,
    forced: u32,
}

impl Generated {
    /// The datagram, unchanged, to be released at `release` as the box's `order`-th.
    fn into_in_flight(self, release: Duration, order: u64) -> InFlight {
        InFlight {
            release,
            order,
            peer: self.peer,
            bytes: self.bytes,
            stream_id: self.stream_id,
            first_rdt: self.first_rdt,
            records: self.records,
            valid: true,
            duplicate: false,
            saturated: self.saturated,
            forced: self.forced,
        }
    }
}

/// Datagrams waiting for release, ordered by `(release, order)`: a FIFO for the ones queued in
/// order (every datagram of a box without delay faults) and a heap for the rest, merged on pop, so
/// the order is exactly that of one priority queue.
#[derive(Debug, Default)]
struct ReleaseQueue {
    fifo: VecDeque<InFlight>,
    heap: BinaryHeap<Reverse<InFlight>>,
}

impl ReleaseQueue {
    fn len(&self) -> usize {
        self.fifo.len() + self.heap.len()
    }

    fn push(&mut self, item: InFlight) {
        // `order` only grows, so an item released no earlier than the FIFO's last keeps it sorted.
        if self
            .fifo
            .back()
            .is_none_or(|last| last.release <= item.release)
        {
            self.fifo.push_back(item);
        } else {
            self.heap.push(Reverse(item));
        }
    }

    fn fifo_first(&self) -> Option<bool> {
        match (self.fifo.front(), self.heap.peek()) {
            (Some(f), Some(Reverse(h))) => Some((f.release, f.order) < (h.release, h.order)),
            (Some(_), None) => Some(true),
            (None, Some(_)) => Some(false),
            (None, None) => None,
        }
    }

    fn next_release(&self) -> Option<Duration> {
        let fifo = self.fifo.front().map(|i| i.release);
        let heap = self.heap.peek().map(|Reverse(i)| i.release);
        match (fifo, heap) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// The earliest item if it is released at or before `now`.
    fn pop_due(&mut self, now: Duration) -> Option<InFlight> {
        match self.fifo_first()? {
            true if self.fifo.front().is_some_and(|i| i.release <= now) => self.fifo.pop_front(),
            false if self.heap.peek().is_some_and(|Reverse(i)| i.release <= now) => {
                self.heap.pop().map(|Reverse(i)| i)
            }
            _ => None,
        }
    }
}

impl Ord for InFlight {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.release, self.order).cmp(&(other.release, other.order))
    }
}

impl PartialOrd for InFlight {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// An HTTP reply of the model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HttpReply {
    /// Status code (200, 302, 400, 404).
    pub status: u16,
    /// Content type.
    pub content_type: &'static str,
    /// `Location` header for 302.
    pub location: Option<String>,
    /// Body.
    pub body: String,
}

impl HttpReply {
    fn xml(body: String) -> Self {
        Self {
            status: 200,
            content_type: "text/xml",
            location: None,
            body,
        }
    }
    fn found(location: &str) -> Self {
        Self {
            status: 302,
            content_type: "text/html",
            location: Some(location.into()),
            body: String::new(),
        }
    }
    fn error(status: u16, msg: &str) -> Self {
        Self {
            status,
            content_type: "text/plain",
            location: None,
            body: msg.into(),
        }
    }
}

/// The emulated Net F/T box.
#[derive(Debug)]
pub struct NetFtBox<S> {
    opts: NetFtOptions,
    source: S,
    power_on: Duration,
    settings: Settings,
    stream: Option<Stream>,
    stream_ids: u64,
    latched: bool,
    in_flight: ReleaseQueue,
    order: u64,
    fault_rng: ChaCha8Rng,
    noise_rng: NoiseRng,
    injected: Injected,
    max_released: Option<(u64, u32)>,
    stall_entered: bool,
    reboot_done: bool,
    last_status: Status,
    /// Datagram buffers handed back with [`NetFtBox::recycle`].
    spare: Vec<Vec<u8>>,
    /// The last tick asked of `tick_time` and its model time (cleared by a reboot).
    tick_memo: Cell<Option<(u64, Duration)>>,
    /// The fault knobs draw nothing and change no datagram ([`faults_quiet`]), kept up to date by
    /// [`NetFtBox::new`] and [`NetFtBox::set_faults`].
    faults_quiet: bool,
    /// The last scaling `measure` converted with, and its newtons per force count and newton-metres
    /// per torque count (exactly [`Scaling::to_counts`]'s factors).
    per_count_memo: Option<(Scaling, [f64; 2])>,
}

/// True when `f` injects nothing into a datagram: every probability at zero and no jitter, so the
/// per-datagram draw would pick nothing and the fault generator serves nothing else.
fn faults_quiet(f: &FaultOptions) -> bool {
    f.jitter == Duration::ZERO
        && [
            f.drop_probability,
            f.truncate_probability,
            f.odd_length_probability,
            f.duplicate_probability,
            f.reorder_probability,
        ]
        .iter()
        .all(|p| p.max(0.0) == 0.0)
}

/// The earlier of two optional times (an absent one never wins).
#[inline]
fn earliest(a: Option<Duration>, b: Option<Duration>) -> Option<Duration> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Most recycled datagram buffers kept.
const SPARE_BUFFERS_MAX: usize = 8;

/// Rounds a requested RDT rate as the box does: the output is every n-th internal sample with
/// n = internal / requested (integer division), so the rate rounds up to internal / n.
#[must_use]
pub fn rounded_rate_hz(internal_rate_hz: u32, requested_hz: u32) -> (u32, u64) {
    let internal = internal_rate_hz.max(1);
    let req = requested_hz.clamp(1, internal);
    let n = (internal / req).max(1);
    let rate = (f64::from(internal) / f64::from(n)).round() as u32;
    (rate, u64::from(n))
}

impl<S: ForceSource> NetFtBox<S> {
    /// A box that powered up at `opts.power_on`.
    pub fn new(opts: NetFtOptions, source: S) -> Self {
        let (rate, _) = rounded_rate_hz(opts.internal_rate_hz, opts.rdt_rate_hz);
        let settings = Settings {
            rdt_rate_hz: rate,
            rdt_buffer_size: opts.rdt_buffer_size.clamp(1, wire::RDT_BUFFER_MAX as u32),
            rdt_enabled: true,
            user_filter: 0,
            active_config: 0,
            configs: vec![ConfigSlot::default(); CONFIG_SLOTS],
            bias_counts: [0; 6],
            mc_enable: 0,
            thresholds: [None; MONITOR_CONDITIONS],
            tcp_transform: None,
        };
        Self {
            faults_quiet: faults_quiet(&opts.faults),
            fault_rng: ChaCha8Rng::seed_from_u64(opts.faults.seed),
            noise_rng: NoiseRng::seed_from_u64(opts.noise_seed),
            power_on: opts.power_on,
            opts,
            source,
            settings,
            stream: None,
            stream_ids: 0,
            latched: false,
            in_flight: ReleaseQueue::default(),
            order: 0,
            injected: Injected::default(),
            max_released: None,
            stall_entered: false,
            reboot_done: false,
            last_status: Status::HEALTHY,
            spare: Vec::new(),
            tick_memo: Cell::new(None),
            per_count_memo: None,
        }
    }

    /// The options.
    #[must_use]
    pub const fn options(&self) -> &NetFtOptions {
        &self.opts
    }

    /// The stored settings.
    #[must_use]
    pub const fn settings(&self) -> &Settings {
        &self.settings
    }

    /// What has been injected so far.
    #[must_use]
    pub const fn injected(&self) -> &Injected {
        &self.injected
    }

    /// The force source.
    pub const fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// Replaces the fault knobs (the fault generator is reseeded with `faults.seed`).
    pub fn set_faults(&mut self, faults: FaultOptions) {
        self.fault_rng = ChaCha8Rng::seed_from_u64(faults.seed);
        self.stall_entered = false;
        self.reboot_done = false;
        self.faults_quiet = faults_quiet(&faults);
        self.opts.faults = faults;
    }

    /// The fault knobs.
    #[must_use]
    pub const fn faults(&self) -> &FaultOptions {
        &self.opts.faults
    }

    /// True while a stream is active.
    #[must_use]
    pub const fn is_streaming(&self) -> bool {
        self.stream.is_some()
    }

    /// Datagrams generated but not yet released (held back, delayed or not yet polled).
    #[must_use]
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// The current requester (stream destination).
    #[must_use]
    pub fn requester(&self) -> Option<SocketAddr> {
        self.stream.as_ref().map(|s| s.peer)
    }

    /// True while the latch (bit 16) is set.
    #[must_use]
    pub const fn is_latched(&self) -> bool {
        self.latched
    }

    /// Model time of the last power-up.
    #[must_use]
    pub const fn powered_on_at(&self) -> Duration {
        self.power_on
    }

    /// True when the UDP port is closed at `now` (fault knob).
    #[must_use]
    pub fn port_closed(&self, now: Duration) -> bool {
        self.opts
            .faults
            .port_closed
            .is_some_and(|w| w.contains(now))
    }

    fn stalled(&self, now: Duration) -> bool {
        self.opts.faults.stall.is_some_and(|w| w.contains(now))
    }

    fn internal_hz(&self) -> u64 {
        u64::from(self.opts.internal_rate_hz.max(1))
    }

    /// ft ticks since power-up at `now`.
    fn ticks_at(&self, now: Duration) -> u64 {
        let ns = now.saturating_sub(self.power_on).as_nanos();
        let hz = self.internal_hz();
        // 64-bit arithmetic when it cannot overflow (years of model time); 128-bit otherwise.
        if let Some(product) = u64::try_from(ns).ok().and_then(|ns| ns.checked_mul(hz)) {
            return product / 1_000_000_000;
        }
        u64::try_from(ns * u128::from(hz) / 1_000_000_000).unwrap_or(u64::MAX)
    }

    /// Model time of tick `k`.
    fn tick_time(&self, k: u64) -> Duration {
        // The same tick is asked for several times per datagram (the deadline, the generation
        // loop): remember the last answer (a reboot, which moves power-up, forgets it).
        if let Some((memo_k, at)) = self.tick_memo.get()
            && memo_k == k
        {
            return at;
        }
        let hz = self.internal_hz();
        let since_power_on = match k.checked_mul(1_000_000_000) {
            Some(product) => Duration::from_nanos(product.div_ceil(hz)),
            None => {
                let ns = (u128::from(k) * 1_000_000_000).div_ceil(u128::from(hz));
                Duration::from_nanos(u64::try_from(ns).unwrap_or(u64::MAX))
            }
        };
        let at = self.power_on + since_power_on;
        self.tick_memo.set(Some((k, at)));
        at
    }

    /// The ft_sequence the box would report at `now`.
    #[must_use]
    pub fn ft_sequence_at(&self, now: Duration) -> u32 {
        self.ticks_at(now) as u32
    }

    fn scaling(&self) -> Scaling {
        let idx = usize::try_from(self.settings.active_config).unwrap_or(0);
        self.settings
            .configs
            .get(idx)
            .map(|c| c.scaling)
            .unwrap_or_default()
    }

    /// [`Scaling::force_n_per_count`] and [`Scaling::torque_nm_per_count`] of the active scaling,
    /// recomputed only when the scaling changed (this runs for every sample).
    fn per_count(&mut self) -> [f64; 2] {
        let scaling = self.scaling();
        match self.per_count_memo {
            Some((memo, factors)) if memo == scaling => factors,
            _ => {
                let factors = [scaling.force_n_per_count(), scaling.torque_nm_per_count()];
                self.per_count_memo = Some((scaling, factors));
                factors
            }
        }
    }

    fn calibration(&self) -> Calibration {
        self.calibration_ref()
            .cloned()
            .unwrap_or_else(Calibration::nano17_si_12_0_12)
    }

    /// The active calibration, borrowed (`None` only when the box has no calibrations at all).
    fn calibration_ref(&self) -> Option<&Calibration> {
        let idx = usize::try_from(self.settings.active_config).unwrap_or(0);
        let cal = self.settings.configs.get(idx).map_or(0, |c| c.calibration);
        self.opts
            .calibrations
            .get(usize::try_from(cal).unwrap_or(0))
            .or_else(|| self.opts.calibrations.first())
    }

    /// Raw counts (bias removed) and status for time `t`; `noise` adds sensor noise.
    fn measure(&mut self, t: Duration, noise: bool) -> ([i32; 6], Status, bool) {
        let mut w = self.source.wrench_at(t);
        if noise {
            super::noise::add_noise(
                &mut self.noise_rng,
                &mut w,
                self.opts.noise_force_n,
                self.opts.noise_torque_nm,
            );
        }
        let range_si = self
            .calibration_ref()
            .map_or(NANO17_RANGE_SI, |c| c.range_si);
        let mut saturated = false;
        for (x, r) in w.iter_mut().zip(range_si) {
            if !x.is_finite() {
                *x = 0.0;
                saturated = true;
            } else if x.abs() > r {
                *x = x.clamp(-r, r);
                saturated = true;
            }
        }
        let [per_force, per_torque] = self.per_count();
        let mut counts = wire::counts_from_si(&w, per_force, per_torque);
        for (c, b) in counts.iter_mut().zip(self.settings.bias_counts) {
            *c = c.wrapping_sub(b);
        }
        if self.settings.mc_enable != 0 {
            self.check_thresholds(&counts);
        }
        let mut status = 0u32;
        if saturated {
            status |= Status::ERROR_SUMMARY | Status::SATURATION;
        }
        if self.latched {
            status |= Status::ERROR_SUMMARY | Status::LATCHED;
        }
        (counts, Status(status), saturated)
    }

    fn check_thresholds(&mut self, counts: &[i32; 6]) {
        if self.settings.mc_enable == 0 {
            return;
        }
        let scale_factors = self
            .calibration_ref()
            .map_or(NANO17_SCALE_FACTORS, |c| c.scale_factors);
        for (i, th) in self.settings.thresholds.iter().enumerate() {
            let Some(th) = th else { continue };
            if self.settings.mc_enable & (1u16 << i) == 0 {
                continue;
            }
            let axis = usize::from(th.axis.min(5));
            let sf = i64::from(scale_factors.get(axis).copied().unwrap_or(1));
            let limit = i64::from(th.compare_value) * sf;
            let v = i64::from(counts.get(axis).copied().unwrap_or(0));
            let hit = if th.comparison >= 0 {
                v > limit
            } else {
                v < limit
            };
            if hit {
                self.latched = true;
            }
        }
    }

    fn forced_status(&self, t: Duration) -> u32 {
        let f = &self.opts.faults;
        if f.forced_status == 0 {
            return 0;
        }
        match f.forced_status_window {
            Some(w) if !w.contains(t) => 0,
            _ => f.forced_status,
        }
    }

    fn reboot(&mut self, at: Duration) {
        self.power_on = at;
        self.tick_memo.set(None);
        self.stream = None;
        self.latched = false;
        self.settings.bias_counts = [0; 6];
        self.injected.reboots += 1;
        self.reboot_done = true;
    }

    /// Next generation time of the active stream (tick of the datagram's last record).
    #[inline]
    fn next_generation(&self) -> Option<Duration> {
        let s = self.stream.as_ref()?;
        debug_assert_eq!(s.gen_at, self.generation_time(s), "stale generation time");
        Some(s.gen_at)
    }

    /// The model time of the tick of `s`'s next datagram's last record.
    fn generation_time(&self, s: &Stream) -> Duration {
        let last_tick = s.next_tick + s.decimation * u64::from(s.per_datagram.saturating_sub(1));
        self.tick_time(last_tick)
    }

    /// Recomputes the stream's generation time after its `next_tick` moved.
    fn refresh_generation(&mut self) {
        if let Some(s) = self.stream.as_ref() {
            let at = self.generation_time(s);
            if let Some(s) = self.stream.as_mut() {
                s.gen_at = at;
            }
        }
    }

    fn pending_reboot(&self) -> Option<Duration> {
        if self.reboot_done {
            None
        } else {
            self.opts.faults.reboot_at
        }
    }

    /// Runs the device up to `now`: reboots and datagram generation.
    fn advance(&mut self, now: Duration) {
        let mut guard = 0u32;
        loop {
            guard += 1;
            if guard > 1_000_000 || self.in_flight.len() >= self.opts.max_in_flight {
                break;
            }
            let gen_at = self.next_generation();
            let reboot = self.pending_reboot();
            match (gen_at, reboot) {
                (_, Some(r)) if r <= now && gen_at.is_none_or(|g| r <= g) => self.reboot(r),
                (Some(g), _) if g <= now => self.generate(g),
                _ => break,
            }
        }
    }

    fn generate(&mut self, at: Duration) {
        if let Some(w) = self.opts.faults.stall
            && w.contains(at)
        {
            if !self.stall_entered {
                self.stall_entered = true;
                self.injected.stalls += 1;
            }
            let resume_tick = self.ticks_at(w.end()) + 1;
            if let Some(s) = self.stream.as_mut() {
                s.next_tick = s.next_tick.max(resume_tick);
            }
            self.refresh_generation();
            return;
        }
        if let Some(d) = self.measure_datagram() {
            self.emit(at, d);
        }
    }

    /// Measures and encodes the active stream's next datagram (each record at its own tick) and
    /// advances the stream (`None` without a stream).
    fn measure_datagram(&mut self) -> Option<Generated> {
        // The stream stays in place; its counters are advanced in locals (nothing the records
        // are measured with reads the stream) and written back after the loop.
        let s = self.stream.as_ref()?;
        let (peer, id, per_datagram, decimation) = (s.peer, s.id, s.per_datagram, s.decimation);
        let (mut next_rdt, mut next_tick) = (s.next_rdt, s.next_tick);
        // Records are encoded straight into a recycled buffer (see [`NetFtBox::recycle`]).
        let mut bytes = self.spare.pop().unwrap_or_default();
        bytes.clear();
        bytes.reserve(per_datagram as usize * wire::RDT_RECORD_LEN);
        let first_rdt = next_rdt;
        let mut n = 0u32;
        let mut saturated = 0u32;
        let mut forced = 0u32;
        for _ in 0..per_datagram {
            let t = self.tick_time(next_tick);
            let (counts, mut status, sat) = self.measure(t, true);
            if sat {
                saturated += 1;
            }
            let f = self.forced_status(t);
            if f != 0 {
                status = Status(status.0 | f);
                forced += 1;
            }
            self.last_status = status;
            RdtRecord {
                rdt_sequence: next_rdt,
                ft_sequence: next_tick as u32,
                status,
                counts,
            }
            .append_to(&mut bytes);
            n += 1;
            next_rdt = next_rdt.wrapping_add(1);
            next_tick += decimation;
        }
        let first_rdt = if n == 0 { 0 } else { first_rdt };
        self.injected.records_generated += u64::from(n);
        self.injected.datagrams_generated += 1;
        let finished = match self.stream.as_mut() {
            Some(s) => {
                s.next_rdt = next_rdt;
                s.next_tick = next_tick;
                let buffered = s.command == RdtCommand::Buffered;
                match s.remaining.as_mut() {
                    Some(r) => {
                        let used = if buffered { 1 } else { n };
                        *r = r.saturating_sub(used);
                        *r == 0
                    }
                    None => false,
                }
            }
            None => false,
        };
        if finished {
            self.stream = None;
        } else {
            self.refresh_generation();
        }
        Some(Generated {
            peer,
            stream_id: id,
            first_rdt,
            records: n,
            bytes,
            saturated,
            forced,
        })
    }

    /// Queues a generated datagram for release, through the fault knobs.
    fn emit(&mut self, at: Duration, mut generated: Generated) {
        if self.faults_quiet {
            // With every probability at zero and no jitter the draw picks nothing and the fault
            // generator serves nothing else: the datagram goes out unchanged after the fixed delay
            // (a quiet box is the common case, at up to 7 kHz).
            self.order += 1;
            let item = generated.into_in_flight(at + self.opts.faults.delay, self.order);
            self.in_flight.push(item);
            return;
        }
        let records = generated.records;
        let f = self.opts.faults.clone();
        let draw: f64 = self.fault_rng.random::<f64>();
        let mut release = at + f.delay;
        if f.jitter > Duration::ZERO {
            let j = self
                .fault_rng
                .random_range(0..=u64::try_from(f.jitter.as_nanos()).unwrap_or(u64::MAX));
            release += Duration::from_nanos(j);
        }
        let mut valid = true;
        let mut duplicate = false;
        let mut edge = 0.0;
        let mut pick = |p: f64| {
            let lo = edge;
            edge += p.max(0.0);
            draw >= lo && draw < edge
        };
        if pick(f.drop_probability) {
            self.injected.datagrams_dropped += 1;
            self.injected.records_lost += u64::from(records);
            return;
        } else if pick(f.truncate_probability) {
            let k = self.fault_rng.random_range(1..=35usize);
            let bytes = &mut generated.bytes;
            bytes.truncate(bytes.len().saturating_sub(k).max(1));
            self.injected.datagrams_truncated += 1;
            self.injected.records_lost += u64::from(records);
            valid = false;
        } else if pick(f.odd_length_probability) {
            let k = self.fault_rng.random_range(1..=35usize);
            generated.bytes.extend(std::iter::repeat_n(0xA5, k));
            self.injected.datagrams_odd_length += 1;
            self.injected.records_lost += u64::from(records);
            valid = false;
        } else if pick(f.duplicate_probability) {
            duplicate = true;
        } else if pick(f.reorder_probability) {
            let k = self.fault_rng.random_range(1..=f.reorder_window.max(1));
            // Held back behind k later datagrams of this stream.
            let period = self.datagram_period();
            release += period * k + Duration::from_nanos(1);
        }
        self.order += 1;
        let mut item = generated.into_in_flight(release, self.order);
        item.valid = valid;
        if duplicate {
            self.injected.records_duplicated += u64::from(records);
            let mut copy = item.clone();
            self.order += 1;
            copy.order = self.order;
            copy.duplicate = true;
            self.in_flight.push(item);
            self.in_flight.push(copy);
        } else {
            self.in_flight.push(item);
        }
    }

    fn datagram_period(&self) -> Duration {
        let (dec, per) = self
            .stream
            .as_ref()
            .map_or((1, 1), |s| (s.decimation, u64::from(s.per_datagram)));
        let ns = (dec * per * 1_000_000_000).div_ceil(self.internal_hz());
        Duration::from_nanos(ns)
    }

    /// Hands back a datagram buffer returned by [`NetFtBox::poll_datagram`] once the caller is done
    /// with it, so that the next datagrams are encoded without allocating. Optional; at most a few
    /// buffers are kept.
    pub fn recycle(&mut self, mut buffer: Vec<u8>) {
        if self.spare.len() < SPARE_BUFFERS_MAX {
            buffer.clear();
            self.spare.push(buffer);
        }
    }

    /// The next datagram due at or before `now`, with its destination.
    pub fn poll_datagram(&mut self, now: Duration) -> Option<(SocketAddr, Vec<u8>)> {
        if self.direct() {
            return self.poll_direct(now);
        }
        self.advance(now);
        let item = self.in_flight.pop_due(now)?;
        Some(self.release(item))
    }

    /// Whether a generated datagram goes out at once, unchanged: quiet fault knobs with no fixed
    /// delay, no stall, no reboot to come, room in flight and nothing queued. Then the release queue
    /// would only ever hold the datagram being polled, so [`NetFtBox::poll_datagram`] skips it.
    #[inline]
    fn direct(&self) -> bool {
        self.faults_quiet
            && self.opts.faults.delay == Duration::ZERO
            && self.opts.faults.stall.is_none()
            && self.pending_reboot().is_none()
            && self.opts.max_in_flight > 0
            && self.in_flight.len() == 0
    }

    /// [`NetFtBox::poll_datagram`] when [`NetFtBox::direct`]: exactly what advancing, queueing and
    /// popping would do — the same records, draws and counters — one datagram per call.
    fn poll_direct(&mut self, now: Duration) -> Option<(SocketAddr, Vec<u8>)> {
        let at = self.next_generation().filter(|&g| g <= now)?;
        let generated = self.measure_datagram()?;
        self.order += 1;
        let item = generated.into_in_flight(at, self.order);
        Some(self.release(item))
    }

    /// Counts a datagram out of the box and hands it over.
    fn release(&mut self, item: InFlight) -> (SocketAddr, Vec<u8>) {
        self.injected.datagrams_sent += 1;
        if item.valid {
            self.injected.records_sent += u64::from(item.records);
            if !item.duplicate {
                self.injected.records_saturated += u64::from(item.saturated);
                self.injected.records_forced_status += u64::from(item.forced);
                let last_rdt = item.first_rdt.wrapping_add(item.records.saturating_sub(1));
                match self.max_released {
                    Some((sid, max)) if sid == item.stream_id => {
                        if wire::seq_delta(max, item.first_rdt) < 0 {
                            self.injected.records_reordered += u64::from(item.records);
                        } else {
                            self.max_released = Some((sid, last_rdt));
                        }
                    }
                    Some((sid, _)) if sid > item.stream_id => {}
                    _ => self.max_released = Some((item.stream_id, last_rdt)),
                }
            }
        }
        (item.peer, item.bytes)
    }

    /// The earliest time at which [`NetFtBox::poll_datagram`] returns something (or state changes).
    #[must_use]
    pub fn next_deadline(&self) -> Option<Duration> {
        let released = self.in_flight.next_release();
        let stall_end = self.opts.faults.stall.map(|w| w.end());
        let gen_at = self
            .next_generation()
            .map(|g| match self.opts.faults.stall {
                Some(w) if w.contains(g) => stall_end.unwrap_or(g),
                _ => g,
            });
        earliest(earliest(released, gen_at), self.pending_reboot())
    }

    /// Handles an RDT request from `peer`. Bad bytes are ignored by the box (counted) and the
    /// error is returned for the caller's information.
    pub fn handle_rdt_request(
        &mut self,
        now: Duration,
        peer: SocketAddr,
        bytes: &[u8],
    ) -> Result<(), WireError> {
        self.advance(now);
        if self.port_closed(now) || self.stalled(now) {
            self.injected.requests_ignored += 1;
            return Ok(());
        }
        let req = match RdtRequest::decode(bytes) {
            Ok(r) => r,
            Err(e) => {
                self.injected.requests_ignored += 1;
                return Err(e);
            }
        };
        match req.command {
            RdtCommand::Stop => self.stream = None,
            RdtCommand::ResetLatch => self.latched = false,
            RdtCommand::SetBias => {
                self.settings.bias_counts = [0; 6];
                let (raw, _, _) = self.measure(now, false);
                self.settings.bias_counts = raw;
            }
            cmd if cmd.starts_stream() => {
                if !self.settings.rdt_enabled {
                    self.injected.requests_ignored += 1;
                    return Ok(());
                }
                self.injected.starts += 1;
                self.stream_ids += 1;
                let (_, decimation) =
                    rounded_rate_hz(self.opts.internal_rate_hz, self.settings.rdt_rate_hz);
                let per_datagram = if cmd == RdtCommand::Buffered {
                    self.settings.rdt_buffer_size.max(1)
                } else {
                    1
                };
                self.stream = Some(Stream {
                    peer,
                    command: cmd,
                    id: self.stream_ids,
                    next_rdt: 1,
                    next_tick: self.ticks_at(now) + 1,
                    decimation,
                    per_datagram,
                    remaining: (req.sample_count != 0).then_some(req.sample_count),
                    gen_at: Duration::ZERO,
                });
                self.refresh_generation();
            }
            _ => {}
        }
        Ok(())
    }

    /// Handles one 20-byte TCP command and returns the reply bytes.
    pub fn handle_tcp_command(
        &mut self,
        now: Duration,
        bytes: &[u8],
    ) -> Result<Vec<u8>, WireError> {
        self.advance(now);
        let cmd = TcpCommand::decode(bytes)?;
        let cal = self.calibration();
        Ok(match cmd {
            TcpCommand::ReadFt {
                mc_enable,
                sys_commands,
            } => {
                self.settings.mc_enable = mc_enable;
                if sys_commands & wire::SYS_CLEAR_LATCH != 0 {
                    self.latched = false;
                }
                if sys_commands & wire::SYS_BIAS != 0 {
                    self.settings.bias_counts = [0; 6];
                    let (raw, _, _) = self.measure(now, false);
                    self.settings.bias_counts = raw;
                }
                let (counts, status, _) = self.measure(now, true);
                let mut counts16 = [0i16; 6];
                for ((o, c), sf) in counts16.iter_mut().zip(counts).zip(cal.scale_factors) {
                    let v = i64::from(c) / i64::from(sf.max(1));
                    *o = v.clamp(i64::from(i16::MIN), i64::from(i16::MAX)) as i16;
                }
                let status = Status(status.0 | self.forced_status(now));
                ReadFtReply {
                    status_hi: (status.0 >> 16) as u16,
                    counts16,
                }
                .encode()
                .to_vec()
            }
            TcpCommand::ReadCalInfo => {
                let s = self.scaling();
                CalInfo {
                    force_unit: s.force_unit,
                    torque_unit: s.torque_unit,
                    counts_per_force: s.counts_per_force,
                    counts_per_torque: s.counts_per_torque,
                    scale_factors: cal.scale_factors,
                }
                .encode()
                .to_vec()
            }
            TcpCommand::WriteTransform {
                dist_units,
                angle_units,
                transform_x100,
            } => {
                self.settings.tcp_transform =
                    Some((dist_units.code(), angle_units.code(), transform_x100));
                WriteReply {
                    command: 2,
                    status: 0,
                }
                .encode()
                .to_vec()
            }
            TcpCommand::WriteThreshold {
                index,
                axis,
                output_code,
                comparison,
                compare_value,
            } => {
                let ok = match self.settings.thresholds.get_mut(usize::from(index)) {
                    Some(slot) => {
                        *slot = Some(Threshold {
                            axis,
                            comparison,
                            compare_value,
                            output_code,
                        });
                        true
                    }
                    None => false,
                };
                WriteReply {
                    command: 3,
                    status: u8::from(!ok),
                }
                .encode()
                .to_vec()
            }
        })
    }

    /// Handles `GET <target>` (path and query) on the box's web server.
    pub fn handle_http_get(&mut self, now: Duration, target: &str) -> HttpReply {
        self.advance(now);
        let (path, query) = target.split_once('?').unwrap_or((target, ""));
        let params = parse_query(query);
        let index = |params: &[(String, String)]| -> Option<Result<u32, ()>> {
            params
                .iter()
                .find(|(k, _)| k == "index")
                .map(|(_, v)| v.parse::<u32>().map_err(|_| ()))
        };
        match path {
            "/netftapi2.xml" => {
                let idx = match index(&params) {
                    None => self.settings.active_config,
                    Some(Ok(i)) if (i as usize) < CONFIG_SLOTS => i,
                    Some(_) => return HttpReply::error(400, "bad index"),
                };
                HttpReply::xml(self.netftapi2_xml(now, idx))
            }
            "/netftcalapi.xml" => {
                let idx = match index(&params) {
                    None => {
                        let a = usize::try_from(self.settings.active_config).unwrap_or(0);
                        self.settings.configs.get(a).map_or(0, |c| c.calibration)
                    }
                    Some(Ok(i)) if (i as usize) < self.opts.calibrations.len() => i,
                    Some(_) => return HttpReply::error(400, "bad index"),
                };
                HttpReply::xml(self.netftcalapi_xml(idx))
            }
            "/comm.cgi" => self.cgi_comm(&params),
            "/setting.cgi" => self.cgi_setting(&params),
            "/config.cgi" => self.cgi_config(&params),
            "/moncon.cgi" => self.cgi_moncon(&params),
            _ => HttpReply::error(404, "not found"),
        }
    }

    fn cgi_comm(&mut self, params: &[(String, String)]) -> HttpReply {
        let mut s = self.settings.clone();
        for (k, v) in params {
            let n: Option<u32> = v.trim().parse().ok();
            match (k.as_str(), n) {
                ("comrdtrate", Some(r)) if (1..=self.opts.internal_rate_hz).contains(&r) => {
                    s.rdt_rate_hz = rounded_rate_hz(self.opts.internal_rate_hz, r).0;
                }
                ("comrdtbsiz", Some(b)) if (1..=wire::RDT_BUFFER_MAX as u32).contains(&b) => {
                    s.rdt_buffer_size = b
                }
                ("comrdte", Some(e)) if e <= 1 => s.rdt_enabled = e == 1,
                ("comrdtmsyn" | "comeipe", Some(_)) => {}
                _ => return HttpReply::error(400, "bad comm parameter"),
            }
        }
        self.settings = s;
        if !self.settings.rdt_enabled {
            // RDT switched off: the stream ends and start requests are ignored.
            self.stream = None;
        }
        HttpReply::found("/comm.htm")
    }

    fn cgi_setting(&mut self, params: &[(String, String)]) -> HttpReply {
        let mut s = self.settings.clone();
        for (k, v) in params {
            let v = v.trim();
            match k.as_str() {
                "setuserfilter" => match v.parse::<u32>() {
                    Ok(f) if f <= 12 => s.user_filter = f,
                    _ => return HttpReply::error(400, "bad setuserfilter"),
                },
                "setcfgsel" => match v.parse::<u32>() {
                    Ok(c) if (c as usize) < CONFIG_SLOTS => s.active_config = c,
                    _ => return HttpReply::error(400, "bad setcfgsel"),
                },
                "setpke" => {}
                k if k.starts_with("setbias") => {
                    let axis = k.trim_start_matches("setbias").parse::<usize>().ok();
                    match (
                        axis.and_then(|a| s.bias_counts.get_mut(a)),
                        v.parse::<i32>(),
                    ) {
                        (Some(slot), Ok(b)) => *slot = b,
                        _ => return HttpReply::error(400, "bad setbias"),
                    }
                }
                _ => return HttpReply::error(400, "bad setting parameter"),
            }
        }
        self.settings = s;
        HttpReply::found("/setting.htm")
    }

    fn cgi_config(&mut self, params: &[(String, String)]) -> HttpReply {
        let slot = params
            .iter()
            .find(|(k, _)| k == "cfgid")
            .and_then(|(_, v)| v.trim().parse::<usize>().ok());
        let Some(slot) = slot.filter(|s| *s < CONFIG_SLOTS) else {
            return HttpReply::error(400, "missing or bad cfgid");
        };
        let mut s = self.settings.clone();
        let Some(cfg) = s.configs.get_mut(slot) else {
            return HttpReply::error(400, "bad cfgid");
        };
        let ncal = self.opts.calibrations.len();
        for (k, v) in params {
            let v = v.trim();
            let code = v.parse::<u8>().ok();
            match k.as_str() {
                "cfgid" | "cfgtdu" | "cfgtau" => {}
                "cfgnam" => cfg.name = v.chars().take(32).collect(),
                "cfgcalsel" => match v.parse::<u32>() {
                    Ok(c) if (c as usize) < ncal => cfg.calibration = c,
                    _ => return HttpReply::error(400, "bad cfgcalsel"),
                },
                "cfgfu" => match code.map(ForceUnit::from_code) {
                    Some(Ok(u)) => cfg.scaling.force_unit = u,
                    _ => return HttpReply::error(400, "bad cfgfu"),
                },
                "cfgtu" => match code.map(TorqueUnit::from_code) {
                    Some(Ok(u)) => cfg.scaling.torque_unit = u,
                    _ => return HttpReply::error(400, "bad cfgtu"),
                },
                k if k.starts_with("cfgtfx") => {
                    let axis = k.trim_start_matches("cfgtfx").parse::<usize>().ok();
                    match (
                        axis.and_then(|a| cfg.transform.get_mut(a)),
                        v.parse::<f64>(),
                    ) {
                        (Some(slot), Ok(x)) if x.is_finite() => *slot = x,
                        _ => return HttpReply::error(400, "bad cfgtfx"),
                    }
                }
                _ => return HttpReply::error(400, "bad config parameter"),
            }
        }
        self.settings = s;
        HttpReply::found("/config.htm")
    }

    fn cgi_moncon(&mut self, params: &[(String, String)]) -> HttpReply {
        for (k, v) in params {
            match (k.as_str(), v.trim().parse::<u16>()) {
                ("setmce", Ok(m)) => self.settings.mc_enable = m,
                _ => return HttpReply::error(400, "bad moncon parameter"),
            }
        }
        HttpReply::found("/moncon.htm")
    }

    fn netftapi2_xml(&mut self, now: Duration, idx: u32) -> String {
        use std::fmt::Write as _;
        let (counts, status, _) = self.measure(now, false);
        let status = Status(status.0 | self.forced_status(now));
        let slot = self
            .settings
            .configs
            .get(idx as usize)
            .cloned()
            .unwrap_or_default();
        let cal = self
            .opts
            .calibrations
            .get(slot.calibration as usize)
            .cloned()
            .unwrap_or_else(Calibration::nano17_si_12_0_12);
        let join_i = |v: &[i32]| {
            v.iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(";")
        };
        let join_f = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(";")
        };
        let s = &self.settings;
        let sc = slot.scaling;
        let mut max_rating = [0.0; 6];
        for (i, (m, r)) in max_rating.iter_mut().zip(cal.range_si).enumerate() {
            *m = if i < 3 {
                r / sc.force_unit.to_newton()
            } else {
                r / sc.torque_unit.to_newton_metre()
            };
        }
        let mut x = String::with_capacity(2048);
        x.push_str("<?xml version=\"1.0\" encoding=\"ISO-8859-1\"?>\r\n<netft>\r\n");
        let mut el = |name: &str, value: &str| {
            let _ = write!(x, "<{name}>{}</{name}>\r\n", xml_escape(value));
        };
        el("runstat", &format!("0x{:08X}", status.0));
        el("runrate", &self.opts.internal_rate_hz.to_string());
        el("runft", &join_i(&counts));
        el("setcfgsel", &s.active_config.to_string());
        el("setuserfilter", &s.user_filter.to_string());
        el("setbias", &join_i(&s.bias_counts));
        el("setmce", &s.mc_enable.to_string());
        el("cfgnam", &slot.name);
        el("cfgcalsel", &slot.calibration.to_string());
        el("cfgcalsn", &cal.serial);
        el("cfgfu", &sc.force_unit.code().to_string());
        el("cfgtu", &sc.torque_unit.code().to_string());
        el("scfgfu", sc.force_unit.name());
        el("scfgtu", sc.torque_unit.name());
        el("cfgtfx", &join_f(&slot.transform));
        el("cfgtdu", "3");
        el("cfgtau", "1");
        el("scfgtdu", "mm");
        el("scfgtau", "degrees");
        el("cfgcpf", &sc.counts_per_force.to_string());
        el("cfgcpt", &sc.counts_per_torque.to_string());
        el("cfgmr", &join_f(&max_rating));
        el("comrdte", if s.rdt_enabled { "1" } else { "0" });
        el("comrdtrate", &s.rdt_rate_hz.to_string());
        el("comrdtbsiz", &s.rdt_buffer_size.to_string());
        el("netip", "127.0.0.1");
        el("nethwaddr", "00:16:BD:00:00:17");
        el("mfgdigsn", "3240");
        el("mfgdigver", "palpate-mock");
        el("prodname", "Net F/T (palpate mock)");
        x.push_str("</netft>\r\n");
        x
    }

    fn netftcalapi_xml(&self, idx: u32) -> String {
        use std::fmt::Write as _;
        let cal = self
            .opts
            .calibrations
            .get(idx as usize)
            .cloned()
            .unwrap_or_else(Calibration::nano17_si_12_0_12);
        let mut x = String::with_capacity(1024);
        x.push_str("<?xml version=\"1.0\" encoding=\"ISO-8859-1\"?>\r\n<netftCalibration>\r\n");
        let mut el = |name: &str, value: &str| {
            let _ = write!(x, "<{name}>{}</{name}>\r\n", xml_escape(value));
        };
        el("calsn", &cal.serial);
        el("calpn", &cal.part);
        el("calcpf", &cal.calcpf.to_string());
        el("calcpt", &cal.calcpt.to_string());
        el("scalfu", "N");
        el("scaltu", "Nmm");
        el("calfu", "2");
        el("caltu", "4");
        el("caldt", &cal.date);
        let mr: Vec<String> = cal
            .range_si
            .iter()
            .enumerate()
            .map(|(i, r)| {
                if i < 3 {
                    format!("{r}")
                } else {
                    format!("{}", r * 1000.0)
                }
            })
            .collect();
        el("calmr", &mr.join(";"));
        x.push_str("</netftCalibration>\r\n");
        x
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while let Some(&c) = b.get(i) {
        match c {
            b'+' => out.push(b' '),
            b'%' => {
                let hex = b
                    .get(i + 1..i + 3)
                    .and_then(|h| std::str::from_utf8(h).ok());
                match hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                    Some(v) => {
                        out.push(v);
                        i += 2;
                    }
                    None => out.push(b'%'),
                }
            }
            _ => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Splits `a=1&b=2` into pairs (at most 64).
#[must_use]
pub fn parse_query(query: &str) -> Vec<(String, String)> {
    query
        .split('&')
        .filter(|p| !p.is_empty())
        .take(64)
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            (percent_decode(k), percent_decode(v))
        })
        .collect()
}
