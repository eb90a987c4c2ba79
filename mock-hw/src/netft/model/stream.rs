//! The RDT stream: start and stop requests, the stream's sequence numbers and decimation, and the
//! generation of its datagrams up to `now` (reboots included).

use std::net::SocketAddr;
use std::time::Duration;

use adapters::netft::wire::{self, RdtCommand, RdtRecord, RdtRequest, Status, WireError};

use super::NetFtBox;
use super::release::Generated;
use crate::netft::settings::rounded_rate_hz;
use crate::netft::source::ForceSource;

/// The active RDT stream.
#[derive(Debug, Clone)]
pub(super) struct Stream {
    /// Where the datagrams go (the last requester).
    pub(super) peer: SocketAddr,
    command: RdtCommand,
    id: u64,
    next_rdt: u32,
    next_tick: u64,
    /// Internal samples per record.
    pub(super) decimation: u64,
    /// Records per datagram.
    pub(super) per_datagram: u32,
    remaining: Option<u32>,
    /// When the next datagram is generated: the model time of its last record's tick (kept by
    /// [`NetFtBox::refresh_generation`] whenever `next_tick` moves; a reboot drops the stream).
    gen_at: Duration,
}

impl<S: ForceSource> NetFtBox<S> {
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

    /// Next generation time of the active stream (tick of the datagram's last record).
    #[inline]
    pub(super) fn next_generation(&self) -> Option<Duration> {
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

    pub(super) fn pending_reboot(&self) -> Option<Duration> {
        if self.reboot_done {
            None
        } else {
            self.opts.faults.reboot_at
        }
    }

    /// Runs the device up to `now`: reboots and datagram generation.
    pub(super) fn advance(&mut self, now: Duration) {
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
    pub(super) fn measure_datagram(&mut self) -> Option<Generated> {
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
}
