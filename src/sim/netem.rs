//! A seeded, pure network emulator for one direction of one link (after Linux netem and str0m's
//! `netem` crate).
//!
//! Two flavours share one queue:
//! - [`LinkKind::Datagram`] (UDP): each packet may be lost, duplicated, delayed with jitter, or held
//!   back past its successors (reorder);
//! - [`LinkKind::Stream`] (TCP, serial): bytes are never lost, duplicated or reordered — the transport
//!   would retransmit — but they are delayed with jitter, may be split into arbitrary segments, and
//!   stall. Delivery times never go backwards, so the byte order survives.
//!
//! A stall window holds every packet sent during it until the window ends (a "clog", as in
//! FoundationDB's swizzle-clogging). Time is a [`Duration`] since the world's epoch, passed in. The
//! emulator never reads a clock; every random choice comes from its own seeded generator.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Which kind of transport the emulated link stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkKind {
    /// UDP: loss, duplication and reordering apply.
    Datagram,
    /// TCP or serial: an ordered byte stream; only delay, jitter, splits and stalls apply.
    Stream,
}

/// A time window during which the link delivers nothing; what is sent meanwhile arrives when it ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StallWindow {
    /// Start of the stall, milliseconds since the world's epoch.
    pub start_ms: f64,
    /// Length of the stall in milliseconds.
    pub duration_ms: f64,
}

/// Impairments of one direction of one link. The default is a perfect link with no delay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetemConfig {
    /// Probability that a datagram is lost, 0..=1 (datagram links only).
    pub loss_probability: f64,
    /// Probability that a datagram is delivered twice, 0..=1 (datagram links only).
    pub duplicate_probability: f64,
    /// Probability that a datagram is held back by `reorder_delay_ms` extra (datagram links only).
    pub reorder_probability: f64,
    /// Extra delay of a reordered datagram, milliseconds.
    pub reorder_delay_ms: f64,
    /// Fixed one-way delay, milliseconds.
    pub delay_ms: f64,
    /// Uniform jitter added to the delay, 0..=`jitter_ms` milliseconds.
    pub jitter_ms: f64,
    /// Probability that a stream write is split into two segments delivered apart (stream links only).
    pub split_probability: f64,
    /// Stall windows.
    pub stalls: Vec<StallWindow>,
}

impl Default for NetemConfig {
    fn default() -> Self {
        Self {
            loss_probability: 0.0,
            duplicate_probability: 0.0,
            reorder_probability: 0.0,
            reorder_delay_ms: 2.0,
            delay_ms: 0.0,
            jitter_ms: 0.0,
            split_probability: 0.0,
            stalls: Vec::new(),
        }
    }
}

/// A field of [`NetemConfig`] outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("netem: `{field}` = {value} is outside the allowed range {allowed}")]
pub struct NetemConfigError {
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// The allowed range, in words.
    pub allowed: &'static str,
}

impl NetemConfig {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), NetemConfigError> {
        let probability = |field: &'static str, value: f64| {
            if (0.0..=1.0).contains(&value) {
                Ok(())
            } else {
                Err(NetemConfigError {
                    field,
                    value,
                    allowed: "0 to 1",
                })
            }
        };
        let non_negative = |field: &'static str, value: f64| {
            if (0.0..=3_600_000.0).contains(&value) {
                Ok(())
            } else {
                Err(NetemConfigError {
                    field,
                    value,
                    allowed: "0 to 3,600,000 ms",
                })
            }
        };
        probability("loss_probability", self.loss_probability)?;
        probability("duplicate_probability", self.duplicate_probability)?;
        probability("reorder_probability", self.reorder_probability)?;
        probability("split_probability", self.split_probability)?;
        non_negative("reorder_delay_ms", self.reorder_delay_ms)?;
        non_negative("delay_ms", self.delay_ms)?;
        non_negative("jitter_ms", self.jitter_ms)?;
        for stall in &self.stalls {
            non_negative("stalls.start_ms", stall.start_ms)?;
            non_negative("stalls.duration_ms", stall.duration_ms)?;
        }
        Ok(())
    }

    /// Whether this link is perfect (no impairment at all).
    pub fn is_perfect(&self) -> bool {
        self.is_delay_only() && self.delay_ms == 0.0 && self.split_probability == 0.0
    }

    /// Whether a datagram on this link meets nothing but the fixed delay: no loss, duplicate,
    /// reorder, jitter or stall (a split applies to stream links only).
    pub fn is_delay_only(&self) -> bool {
        self.loss_probability == 0.0
            && self.duplicate_probability == 0.0
            && self.reorder_probability == 0.0
            && self.jitter_ms == 0.0
            && self.stalls.is_empty()
    }
}

/// What the emulator did, counted exactly (fault-injection tests compare these with what the
/// receiving side observed).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetemStats {
    /// Packets or writes handed to the link.
    pub sent: u64,
    /// Datagrams dropped.
    pub lost: u64,
    /// Extra copies injected.
    pub duplicated: u64,
    /// Datagrams held back past their successors.
    pub reordered: u64,
    /// Stream writes split in two.
    pub split: u64,
    /// Packets or segments delivered.
    pub delivered: u64,
    /// Packets or segments whose delivery a stall postponed.
    pub stalled: u64,
}

#[derive(Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Pending {
    at: Duration,
    order: u64,
    payload: Vec<u8>,
}

/// One direction of one emulated link.
#[derive(Debug)]
pub struct Netem {
    kind: LinkKind,
    config: NetemConfig,
    rng: ChaCha8Rng,
    /// Packets in delivery order when they are queued in order (the common case: a constant delay).
    fifo: VecDeque<Pending>,
    /// Packets queued out of order (jitter, reorder, duplicates, stalls). Delivery merges both by
    /// `(at, order)`, so the result is exactly that of one priority queue.
    queue: BinaryHeap<Reverse<Pending>>,
    /// The fixed delay as a duration (computed once).
    fixed_delay: Duration,
    /// A datagram link whose only impairment is the fixed delay: nothing is drawn, so
    /// [`Netem::send`] takes its short path.
    delay_only: bool,
    order: u64,
    last_stream_at: Duration,
    stats: NetemStats,
}

/// Most packets one link may hold in flight; beyond this the oldest-first queue refuses (counted as lost).
pub const NETEM_QUEUE_CAPACITY: usize = 1 << 16;

impl Netem {
    /// A link of `kind` with impairments `config`, drawing from its own generator seeded by `seed`.
    pub fn new(kind: LinkKind, config: NetemConfig, seed: u64) -> Result<Self, NetemConfigError> {
        config.validate()?;
        Ok(Self {
            kind,
            fixed_delay: Duration::from_secs_f64(config.delay_ms / 1000.0),
            delay_only: kind == LinkKind::Datagram && config.is_delay_only(),
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            fifo: VecDeque::new(),
            queue: BinaryHeap::new(),
            order: 0,
            last_stream_at: Duration::ZERO,
            stats: NetemStats::default(),
        })
    }

    /// The counters so far.
    pub fn stats(&self) -> NetemStats {
        self.stats
    }

    /// Packets waiting for delivery.
    pub fn in_flight(&self) -> usize {
        self.fifo.len() + self.queue.len()
    }

    fn chance(&mut self, probability: f64) -> bool {
        probability > 0.0 && self.rng.random::<f64>() < probability
    }

    fn delay(&mut self) -> Duration {
        if self.config.jitter_ms > 0.0 {
            let jitter_ms = self.rng.random::<f64>() * self.config.jitter_ms;
            Duration::from_secs_f64((self.config.delay_ms + jitter_ms) / 1000.0)
        } else {
            self.fixed_delay
        }
    }

    /// The end of the stall covering `at`, if any.
    fn stall_end(&self, at: Duration) -> Option<Duration> {
        if self.config.stalls.is_empty() {
            return None;
        }
        let at_ms = at.as_secs_f64() * 1000.0;
        self.config
            .stalls
            .iter()
            .filter(|s| at_ms >= s.start_ms && at_ms < s.start_ms + s.duration_ms)
            .map(|s| Duration::from_secs_f64((s.start_ms + s.duration_ms) / 1000.0))
            .max()
    }

    /// Queues `payload` for `at` (or the end of a stall covering it); returns the delivery time.
    fn enqueue(&mut self, at: Duration, payload: Vec<u8>) -> Duration {
        if self.in_flight() >= NETEM_QUEUE_CAPACITY {
            self.stats.lost += 1;
            return at;
        }
        let at = match self.stall_end(at) {
            Some(end) => {
                self.stats.stalled += 1;
                end
            }
            None => at,
        };
        self.order += 1;
        let pending = Pending {
            at,
            order: self.order,
            payload,
        };
        // `order` only grows, so a packet due no earlier than the FIFO's last one keeps the FIFO
        // sorted by `(at, order)`; the rest go to the heap, and delivery merges the two.
        if self.fifo.back().is_none_or(|last| last.at <= at) {
            self.fifo.push_back(pending);
        } else {
            self.queue.push(Reverse(pending));
        }
        at
    }

    /// Whether the earliest packet is the FIFO's front (rather than the heap's top).
    #[inline]
    fn fifo_first(&self) -> Option<bool> {
        match (self.fifo.front(), self.queue.peek()) {
            (Some(f), Some(Reverse(h))) => Some((f.at, f.order) < (h.at, h.order)),
            (Some(_), None) => Some(true),
            (None, Some(_)) => Some(false),
            (None, None) => None,
        }
    }

    /// Hands `payload` to the link at time `now`.
    pub fn send(&mut self, now: Duration, payload: Vec<u8>) {
        self.stats.sent += 1;
        if self.delay_only {
            // What the datagram path below does when every probability is zero, with no jitter and
            // no stall: nothing is drawn, and the packet waits the fixed delay.
            let at = now + self.fixed_delay;
            self.enqueue(at, payload);
            return;
        }
        match self.kind {
            LinkKind::Datagram => {
                if self.chance(self.config.loss_probability) {
                    self.stats.lost += 1;
                    return;
                }
                let mut at = now + self.delay();
                if self.chance(self.config.reorder_probability) {
                    self.stats.reordered += 1;
                    at += Duration::from_secs_f64(self.config.reorder_delay_ms / 1000.0);
                }
                if self.chance(self.config.duplicate_probability) {
                    self.stats.duplicated += 1;
                    let copy_at = now + self.delay();
                    self.enqueue(copy_at, payload.clone());
                }
                self.enqueue(at, payload);
            }
            LinkKind::Stream => {
                if payload.is_empty() {
                    return;
                }
                let at = (now + self.delay()).max(self.last_stream_at);
                if payload.len() > 1 && self.chance(self.config.split_probability) {
                    self.stats.split += 1;
                    let cut = self.rng.random_range(1..payload.len());
                    let mut first = payload;
                    let second = first.split_off(cut);
                    // The second segment trails the first by a short gap (100–600 µs), not by a
                    // whole extra delay: otherwise every split would push the stream further behind
                    // real time, which TCP does not do.
                    let gap_us = 100 + self.rng.random_range(0..=500_u64);
                    let second_at = at + Duration::from_micros(gap_us);
                    let first_at = self.enqueue(at, first);
                    // A stall may have postponed the first half: the second never overtakes it.
                    let second_at = self.enqueue(second_at.max(first_at), second);
                    self.last_stream_at = second_at;
                } else {
                    self.last_stream_at = self.enqueue(at, payload);
                }
            }
        }
    }

    /// The sender closes a stream link at `now`. The end of the stream travels like the bytes: it
    /// arrives, as an empty payload, after everything sent before it (a FIN follows the data), one
    /// fixed delay after `now` and never before the last byte. Nothing is drawn from the
    /// generator, so a close moves no other delivery.
    pub fn close(&mut self, now: Duration) {
        debug_assert_eq!(self.kind, LinkKind::Stream, "only a stream closes");
        self.stats.sent += 1;
        let at = (now + self.fixed_delay).max(self.last_stream_at);
        self.last_stream_at = self.enqueue(at, Vec::new());
    }

    /// The next packet due at or before `now`, if any (on a stream link, an empty payload is the
    /// end of the stream: [`Netem::close`]).
    #[inline]
    pub fn poll_deliver(&mut self, now: Duration) -> Option<Vec<u8>> {
        let pending = match self.fifo_first()? {
            true if self.fifo.front().is_some_and(|p| p.at <= now) => self.fifo.pop_front()?,
            false if self.queue.peek().is_some_and(|Reverse(p)| p.at <= now) => self.queue.pop()?.0,
            _ => return None,
        };
        self.stats.delivered += 1;
        Some(pending.payload)
    }

    /// When the next packet becomes due.
    #[inline]
    pub fn next_deadline(&self) -> Option<Duration> {
        let fifo = self.fifo.front().map(|p| p.at);
        let heap = self.queue.peek().map(|Reverse(p)| p.at);
        match (fifo, heap) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn drain(link: &mut Netem, until: Duration) -> Vec<(Duration, Vec<u8>)> {
        let mut out = Vec::new();
        while let Some(at) = link.next_deadline() {
            if at > until {
                break;
            }
            while let Some(p) = link.poll_deliver(at) {
                out.push((at, p));
            }
        }
        out
    }

    #[test]
    fn perfect_link_delivers_everything_in_order_at_once() {
        let mut link = Netem::new(LinkKind::Datagram, NetemConfig::default(), 1).unwrap();
        for i in 0..100u8 {
            link.send(ms(u64::from(i)), vec![i]);
        }
        let got = drain(&mut link, ms(1000));
        assert_eq!(got.len(), 100);
        for (i, (at, p)) in got.iter().enumerate() {
            assert_eq!(p, &vec![i as u8]);
            assert_eq!(*at, ms(i as u64));
        }
        assert_eq!(link.stats().delivered, 100);
    }

    #[test]
    fn datagram_counters_match_what_arrives() {
        let config = NetemConfig {
            loss_probability: 0.2,
            duplicate_probability: 0.1,
            reorder_probability: 0.1,
            delay_ms: 1.0,
            jitter_ms: 0.5,
            ..NetemConfig::default()
        };
        let mut link = Netem::new(LinkKind::Datagram, config, 7).unwrap();
        for i in 0..10_000u32 {
            link.send(
                Duration::from_micros(u64::from(i) * 143),
                i.to_be_bytes().to_vec(),
            );
        }
        let got = drain(&mut link, Duration::from_secs(10));
        let s = link.stats();
        assert_eq!(s.sent, 10_000);
        assert_eq!(got.len() as u64, s.sent - s.lost + s.duplicated);
        assert!(s.lost > 1_500 && s.lost < 2_500, "lost {}", s.lost);
        assert!(s.duplicated > 500 && s.reordered > 500);
        let inversions = got
            .windows(2)
            .filter(|w| {
                u32::from_be_bytes(w[0].1[..4].try_into().unwrap())
                    > u32::from_be_bytes(w[1].1[..4].try_into().unwrap())
            })
            .count();
        assert!(inversions > 0, "reordering must be observable");
    }

    #[test]
    fn same_seed_same_fate_other_seed_other_fate() {
        let config = NetemConfig {
            loss_probability: 0.5,
            jitter_ms: 3.0,
            ..NetemConfig::default()
        };
        let run = |seed| {
            let mut link = Netem::new(LinkKind::Datagram, config.clone(), seed).unwrap();
            for i in 0..1000u32 {
                link.send(ms(u64::from(i)), i.to_be_bytes().to_vec());
            }
            drain(&mut link, Duration::from_secs(5))
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }

    #[test]
    fn stream_keeps_every_byte_in_order_despite_jitter_splits_and_stalls() {
        let config = NetemConfig {
            delay_ms: 2.0,
            jitter_ms: 5.0,
            split_probability: 0.5,
            loss_probability: 0.9, // ignored on streams
            stalls: vec![StallWindow {
                start_ms: 100.0,
                duration_ms: 50.0,
            }],
            ..NetemConfig::default()
        };
        let mut link = Netem::new(LinkKind::Stream, config, 11).unwrap();
        let mut sent = Vec::new();
        for i in 0..500u32 {
            let chunk = i.to_be_bytes().to_vec();
            sent.extend_from_slice(&chunk);
            link.send(ms(u64::from(i)), chunk);
        }
        let got = drain(&mut link, Duration::from_secs(10));
        let bytes: Vec<u8> = got.iter().flat_map(|(_, p)| p.clone()).collect();
        assert_eq!(bytes, sent);
        assert!(got.windows(2).all(|w| w[0].0 <= w[1].0));
        assert!(link.stats().split > 100);
        assert!(link.stats().stalled > 0);
        assert_eq!(link.stats().lost, 0);
    }

    #[test]
    fn a_close_arrives_after_every_byte_sent_before_it() {
        let config = NetemConfig {
            delay_ms: 2.0,
            jitter_ms: 5.0,
            split_probability: 0.5,
            ..NetemConfig::default()
        };
        let mut link = Netem::new(LinkKind::Stream, config, 5).unwrap();
        for i in 0..50u32 {
            link.send(ms(u64::from(i)), i.to_be_bytes().to_vec());
        }
        // Closed 1 ms after the last write, while its jittered bytes are still in flight.
        link.close(ms(50));
        let got = drain(&mut link, Duration::from_secs(10));
        let (end_at, end) = got.last().cloned().expect("deliveries");
        assert!(end.is_empty(), "the end of the stream comes last: {got:?}");
        assert_eq!(got.iter().filter(|(_, p)| p.is_empty()).count(), 1);
        let last_byte_at = got[got.len() - 2].0;
        assert!(end_at >= last_byte_at, "{end_at:?} before {last_byte_at:?}");
        assert!(
            end_at >= ms(52),
            "one fixed delay after the close at least: {end_at:?}"
        );
    }

    #[test]
    fn splitting_does_not_push_a_stream_behind_real_time() {
        let config = NetemConfig {
            delay_ms: 4.0,
            jitter_ms: 4.0,
            split_probability: 1.0,
            ..NetemConfig::default()
        };
        let mut link = Netem::new(LinkKind::Stream, config, 5).unwrap();
        let mut last_at = Duration::ZERO;
        for i in 0..10_000_u64 {
            let now = ms(i);
            link.send(now, vec![1, 2, 3, 4]);
            while let Some(at) = link.next_deadline() {
                if at > now {
                    break;
                }
                let _ = link.poll_deliver(at);
                last_at = at;
            }
        }
        assert_eq!(link.stats().split, 10_000);
        // Every write is due within delay + jitter + the split gap (≤ 8.6 ms): at most ~9 writes,
        // two segments each, can be in flight. A stream falling behind real time holds thousands.
        assert!(
            link.in_flight() <= 20,
            "{} segments still in flight after 10 s of splits",
            link.in_flight()
        );
        assert!(last_at >= ms(9_980));
    }

    #[test]
    fn a_stall_holds_traffic_until_it_ends() {
        let config = NetemConfig {
            stalls: vec![StallWindow {
                start_ms: 10.0,
                duration_ms: 20.0,
            }],
            ..NetemConfig::default()
        };
        let mut link = Netem::new(LinkKind::Datagram, config, 0).unwrap();
        link.send(ms(5), vec![1]);
        link.send(ms(15), vec![2]);
        link.send(ms(31), vec![3]);
        let got = drain(&mut link, ms(100));
        assert_eq!(
            got,
            vec![(ms(5), vec![1]), (ms(30), vec![2]), (ms(31), vec![3])]
        );
    }

    #[test]
    fn validation_names_the_bad_field() {
        let config = NetemConfig {
            duplicate_probability: 1.5,
            ..NetemConfig::default()
        };
        let err = Netem::new(LinkKind::Datagram, config, 0).unwrap_err();
        assert_eq!(err.field, "duplicate_probability");
        let config = NetemConfig {
            jitter_ms: f64::NAN,
            ..NetemConfig::default()
        };
        assert_eq!(config.validate().unwrap_err().field, "jitter_ms");
    }
}
