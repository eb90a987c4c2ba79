//! What a run leaves behind, item by item: the one vocabulary the world, the runner and the recorder
//! share. A [`TraceSink`] receives every item with the run's clock.

use std::time::Duration;

use adapters::netft::link::Sample;
use serde::Serialize;

use crate::frames::Wpr;
use crate::glue::GlueNote;
use crate::recording::RawLink;
use crate::session::{RobotRequest, SessionEvent, SessionOutcome};

/// One item of a run's trace.
#[derive(Debug, Clone, Copy)]
pub enum TraceItem<'a> {
    /// A force sample as the Net F/T link delivered it, and the normal force the controller saw.
    Force {
        /// The sample (sensor frame, host tare of the link applied if any).
        sample: &'a Sample,
        /// Compressive normal force after the session's tare and frame transform (NaN while taring).
        normal_force_n: f64,
    },
    /// A robot state forwarded to the session.
    RobotState {
        /// Tool position, user frame, millimetres.
        position_mm: [f64; 3],
        /// Tool orientation.
        wpr: Wpr,
        /// Whether the robot reports motion.
        in_motion: bool,
    },
    /// A request the session made of the robot.
    Request(&'a RobotRequest),
    /// A session event (tare, controller event, safety violation).
    Event(&'a SessionEvent),
    /// A glue note (warnings, informational link events).
    Note(&'a GlueNote),
    /// Raw bytes on a link.
    Raw {
        /// Which link and direction.
        link: RawLink,
        /// The bytes.
        bytes: &'a [u8],
    },
    /// The end.
    Finished(&'a SessionOutcome),
}

/// Receives a run's trace.
pub trait TraceSink {
    /// One item at time `t` (the run's clock).
    fn record(&mut self, t: Duration, item: TraceItem<'_>);
}

/// A sink that keeps nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl TraceSink for NullSink {
    fn record(&mut self, _t: Duration, _item: TraceItem<'_>) {}
}

/// Forwards every item to two sinks.
pub struct Tee<'a> {
    /// First sink.
    pub a: &'a mut dyn TraceSink,
    /// Second sink.
    pub b: &'a mut dyn TraceSink,
}

impl TraceSink for Tee<'_> {
    fn record(&mut self, t: Duration, item: TraceItem<'_>) {
        self.a.record(t, item);
        self.b.record(t, item);
    }
}

/// A serialisable, owned summary line of a trace item (for snapshots, hashes and JSON logs). Raw
/// bytes and force samples are summarised, not copied.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TraceLine {
    /// A force sample.
    Force {
        /// RDT sequence.
        rdt_sequence: u32,
        /// Normal force, newtons.
        normal_force_n: f64,
    },
    /// A robot state.
    RobotState {
        /// Position, millimetres.
        position_mm: [f64; 3],
        /// Moving.
        in_motion: bool,
    },
    /// A request.
    Request(RobotRequest),
    /// A session event.
    Event(SessionEvent),
    /// A note.
    Note(GlueNote),
    /// Raw bytes.
    Raw {
        /// Topic of the link.
        link: &'static str,
        /// Byte count.
        len_bytes: usize,
    },
    /// The outcome.
    Finished(SessionOutcome),
}

impl TraceItem<'_> {
    /// The owned summary of this item.
    pub fn line(&self) -> TraceLine {
        match *self {
            Self::Force {
                sample,
                normal_force_n,
            } => TraceLine::Force {
                rdt_sequence: sample.rdt_sequence,
                normal_force_n,
            },
            Self::RobotState {
                position_mm,
                in_motion,
                ..
            } => TraceLine::RobotState {
                position_mm,
                in_motion,
            },
            Self::Request(r) => TraceLine::Request(r.clone()),
            Self::Event(e) => TraceLine::Event(e.clone()),
            Self::Note(n) => TraceLine::Note(n.clone()),
            Self::Raw { link, bytes } => TraceLine::Raw {
                link: link.topic(),
                len_bytes: bytes.len(),
            },
            Self::Finished(o) => TraceLine::Finished(o.clone()),
        }
    }
}
