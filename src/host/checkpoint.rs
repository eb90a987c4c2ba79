//! The state a trial starts from, enough to run it again: the session's configuration, the mode, the
//! start time and both pure link state machines as the trial found them. A recording of the
//! real-time runner carries one at each trial's start (`/replay/checkpoint`, CBOR: exact floats, NaN
//! included), and [`crate::rt::replay`] rebuilds a [`crate::host::Host`] from it.

use std::time::Duration;

use adapters::fanuc::link::Link as FanucLink;
use adapters::netft::link::Link as NetftLink;
use controller::Mode;
use serde::{Deserialize, Serialize};

use crate::host::session::SessionConfig;

/// The checkpoint format this build writes and reads.
pub const CHECKPOINT_FORMAT: u32 = 1;

/// The state a trial starts from: enough to run it again.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// [`CHECKPOINT_FORMAT`] of the writer.
    pub format: u32,
    /// The driver's clock at the session's start.
    pub t0: Duration,
    /// The mode run.
    pub mode: Mode,
    /// The session's configuration.
    pub session: SessionConfig,
    /// The Fanuc link as the trial found it.
    pub fanuc: FanucLink,
    /// The Net F/T link as the trial found it.
    pub netft: NetftLink,
}

impl Checkpoint {
    /// A checkpoint of the links now, for a session starting at `t0`.
    pub fn new(
        t0: Duration,
        mode: Mode,
        session: &SessionConfig,
        fanuc: &FanucLink,
        netft: &NetftLink,
    ) -> Self {
        Self {
            format: CHECKPOINT_FORMAT,
            t0,
            mode,
            session: session.clone(),
            fanuc: fanuc.clone(),
            netft: netft.clone(),
        }
    }

    /// CBOR bytes.
    ///
    /// # Errors
    /// The CBOR writer failed (a derived serializer does not; the error is passed on).
    pub fn encode(&self) -> Result<Vec<u8>, ciborium::ser::Error<std::io::Error>> {
        let mut out = Vec::new();
        ciborium::into_writer(self, &mut out)?;
        Ok(out)
    }

    /// Reads CBOR bytes back.
    ///
    /// # Errors
    /// The bytes are not a checkpoint's CBOR (the reader's message).
    pub fn decode(bytes: &[u8]) -> Result<Self, String> {
        let value: Self = ciborium::from_reader(bytes).map_err(|e| e.to_string())?;
        Ok(value)
    }
}
