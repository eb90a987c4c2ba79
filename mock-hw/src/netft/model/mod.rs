//! The pure Net F/T box model: bytes and `now` in, datagrams, replies and a deadline out.
//!
//! Time is a [`Duration`] since an epoch the caller chooses; the box powers up at
//! [`NetFtOptions::power_on`]. ft_sequence counts at the internal rate (7000 Hz) from power-up;
//! rdt_sequence restarts at 1 on every start request; the stream goes to the address of the last
//! start request ("last requester wins"). Every byte goes through `adapters::netft`'s codecs.
//!
//! This file holds the box itself (its state, its clock, what it measures); each interface adds its
//! part of the box's methods:
//! - `stream`: RDT requests and the generation of the stream's datagrams;
//! - `release`: the send schedule — the release queue, the fault knobs, [`NetFtBox::poll_datagram`]
//!   and [`NetFtBox::next_deadline`];
//! - `tcp`: the TCP 49151 commands;
//! - `http`: the web pages and the settings CGI ([`HttpReply`]).

mod http;
mod release;
mod stream;
mod tcp;

use std::cell::Cell;
use std::net::SocketAddr;
use std::time::Duration;

use adapters::netft::wire::{self, Scaling, Status};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub use http::HttpReply;
use release::ReleaseQueue;
use stream::Stream;

use super::faults::{FaultOptions, Injected};
use super::noise::NoiseRng;
use super::settings::{
    CONFIG_SLOTS, Calibration, ConfigSlot, MONITOR_CONDITIONS, NANO17_RANGE_SI,
    NANO17_SCALE_FACTORS, NetFtOptions, Settings, rounded_rate_hz,
};
use super::source::ForceSource;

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
}
