//! One service pass of a trial, with no IO and no clock: the part of the real-time loop that
//! [`crate::replay`] runs again on a recording. Given `now`, it fires the links' timers, turns link
//! events into session inputs through the glue, runs the session's timeout, and hands the session's
//! robot requests to the [`FanucBridge`]. What the links want to send stays in their transmit queues
//! for the caller to write (the runner) or to compare (the replay).
//!
//! The runner logs, on the `/raw/wake` channel, every call it makes into the pure state that does not
//! come with received bytes (a pass, an interrupt, a stop, a write failure), so that the recording
//! holds every input of a trial.

use std::time::Duration;

use adapters::fanuc::link::{Fault as FanucFault, Link as FanucLink, Port};
use adapters::netft::link::{Link as NetftLink, LinkEvent as NetftEvent};
use controller::{Event, Mode};

use crate::glue::{FanucBridge, GlueNote, netft_event};
use crate::session::{RobotRequest, Session, SessionEvent, SessionOutcome, SessionOutput};
use crate::trace::{TraceItem, TraceSink};

use super::Progress;

/// Rounds of pump → outputs → requests per service pass (a request can produce events at once).
const SERVICE_ROUNDS_MAX: usize = 8;
/// Most fault texts kept per trial.
const FAULTS_MAX: usize = 256;

/// The reason the session is given on the first Ctrl-C.
pub const INTERRUPT_REASON: &str = "operator interrupt (SIGINT)";

/// Tags of the `/raw/wake` channel: inputs to the pure state that carry no received bytes.
pub mod wake {
    /// A service pass ([`super::service_pass`]) at the message's time.
    pub const SERVICE: &[u8] = b"service";
    /// The first Ctrl-C ([`super::interrupt`]).
    pub const INTERRUPT: &[u8] = b"interrupt";
    /// `FanucLink::stop` (a second Ctrl-C, or the runner gave up waiting for the retract).
    pub const STOP: &[u8] = b"stop";
    /// A write to the motion port failed: `FanucLink::handle_disconnect(Motion)`.
    pub const MOTION_WRITE_FAILED: &[u8] = b"motion write failed";
}

/// The state of one trial that a pass updates.
#[derive(Debug)]
pub(crate) struct TrialCore {
    pub(crate) session: Session,
    pub(crate) bridge: FanucBridge,
    pub(crate) outcome: Option<SessionOutcome>,
    pub(crate) samples: u64,
    pub(crate) faults: Vec<String>,
    pub(crate) last_request: Option<RobotRequest>,
}

/// What a pass did that the runner measures.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PassReport {
    /// A move was requested of the robot.
    pub(crate) moved: bool,
    /// Controller iterations that ended in this pass.
    pub(crate) iterations: usize,
}

impl TrialCore {
    /// A trial starting at `t0`: the bridge arms the Fanuc link.
    pub(crate) fn start(session: Session, t0: Duration, fanuc: &mut FanucLink) -> Self {
        let mut bridge = FanucBridge::new();
        bridge.start(t0, fanuc);
        Self {
            session,
            bridge,
            outcome: None,
            samples: 0,
            faults: Vec::new(),
            last_request: None,
        }
    }

    fn fault(&mut self, text: String) {
        if self.faults.len() < FAULTS_MAX {
            self.faults.push(text);
        }
    }
}

/// Fires the links' timers that are due at `now`.
pub(crate) fn link_timers(now: Duration, fanuc: &mut FanucLink, netft: &mut NetftLink) {
    if now >= fanuc.poll_timeout() {
        fanuc.handle_timeout(now);
    }
    if netft.poll_timeout().is_some_and(|t| t <= now) {
        netft.handle_timeout(now);
    }
}

/// The first Ctrl-C: the session is told the robot must stop; it ends the controller and retracts.
pub(crate) fn interrupt(now: Duration, trial: &mut TrialCore) {
    trial.session.on_robot_fault(now, INTERRUPT_REASON.into());
    trial.fault(INTERRUPT_REASON.into());
}

/// Feeds `disconnect` of the motion port after a failed write.
pub(crate) fn motion_write_failed(now: Duration, fanuc: &mut FanucLink) {
    fanuc.handle_disconnect(now, Port::Motion);
}

/// One pass at `now`. See the module docs.
#[allow(
    clippy::too_many_arguments,
    reason = "the pure state of a trial, passed apart so the runner keeps its sockets beside it"
)]
pub(crate) fn service_pass(
    now: Duration,
    fanuc: &mut FanucLink,
    netft: &mut NetftLink,
    trial: &mut TrialCore,
    sink: &mut dyn TraceSink,
    mode: Mode,
    t0: Duration,
    progress: &mut dyn Progress,
) -> PassReport {
    let mut report = PassReport::default();
    link_timers(now, fanuc, netft);
    netft.drain_events(|event| {
        let (normal_force_n, note) = netft_event(now, &mut trial.session, event);
        if let (Some(normal_force_n), NetftEvent::Sample(sample)) = (normal_force_n, event) {
            trial.samples += 1;
            sink.record(
                now,
                TraceItem::Force {
                    sample,
                    normal_force_n,
                },
            );
        }
        if let Some(note) = note {
            if let GlueNote::SensorWarning { what } = &note
                && !what.starts_with("Streaming")
                && !what.starts_with("Cleared")
                && !what.starts_with("TareDone")
            {
                trial.fault(format!("net f/t: {what}"));
            }
            sink.record(now, TraceItem::Note(&note));
        }
    });
    for _ in 0..SERVICE_ROUNDS_MAX {
        trial.bridge.pump(now, fanuc, &mut trial.session);
        while let Some(note) = trial.bridge.poll_note() {
            match &note {
                GlueNote::RobotState {
                    position_mm,
                    wpr,
                    in_motion,
                } => sink.record(
                    now,
                    TraceItem::RobotState {
                        position_mm: *position_mm,
                        wpr: *wpr,
                        in_motion: *in_motion,
                    },
                ),
                other => sink.record(now, TraceItem::Note(other)),
            }
        }
        if let Some(fault) = fanuc.latched()
            && !matches!(fault, FanucFault::StopRequested)
        {
            let text = format!("fanuc link: {fault}");
            if trial.faults.last() != Some(&text) {
                trial.fault(text);
            }
        }
        if trial.session.poll_timeout().is_some_and(|t| t <= now) {
            trial.session.on_timeout(now);
        }
        let mut requested = false;
        while let Some(output) = trial.session.poll() {
            match output {
                SessionOutput::Robot(request) => {
                    sink.record(now, TraceItem::Request(&request));
                    if matches!(request, RobotRequest::Move { .. }) {
                        report.moved = true;
                    }
                    trial.last_request = Some(request.clone());
                    trial
                        .bridge
                        .request(now, fanuc, &mut trial.session, request);
                    requested = true;
                }
                SessionOutput::Event(event) => {
                    match &event {
                        SessionEvent::Controller(Event::PhaseChanged { phase, .. }) => {
                            tracing::info!(mode = super::mode_name(mode), ?phase, "phase");
                            progress.phase(mode, *phase, now.saturating_sub(t0));
                        }
                        SessionEvent::Controller(Event::Iteration(_)) => report.iterations += 1,
                        SessionEvent::SafetyViolation { violation, .. } => {
                            tracing::warn!(%violation, "safety monitor latched");
                        }
                        _ => {}
                    }
                    sink.record(now, TraceItem::Event(&event));
                }
                SessionOutput::Finished(outcome) => {
                    sink.record(now, TraceItem::Finished(&outcome));
                    trial.outcome = Some(outcome);
                }
            }
        }
        if !requested {
            break;
        }
    }
    report
}
