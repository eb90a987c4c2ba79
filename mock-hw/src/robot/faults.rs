//! Fault knobs of the robot emulator: one seeded options struct, all off by default.

/// Raise an alarm halfway through one move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlarmMidMove {
    /// Index (0-based, in acceptance order) of the move to interrupt.
    pub move_index: u64,
    /// Alarm code raised (e.g. 11050 = SRVO-050).
    pub alarm_code: i32,
}

/// Every injectable fault. `FaultKnobs::default()` is a healthy robot. In TOML or JSON every field
/// may be left out (it takes its default); an unknown one is an error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultKnobs {
    /// Seed of the fault random stream (reply drops, segment sizes).
    pub seed: u64,
    /// Close both connections once, at this model time in ms.
    pub drop_connection_at_ms: Option<u64>,
    /// Hold every service reply this long, in ms.
    pub reply_delay_ms: u64,
    /// Probability in [0, 1] that a service reply is never sent.
    pub reply_drop_probability: f64,
    /// Answer CART_MOVE with SUCCESS on receipt, check afterwards and send a second FAILURE reply
    /// when the check fails (the stock relay's order).
    pub reply_before_execution: bool,
    /// Split every outgoing frame into random pieces of 1..=n bytes (each written separately).
    pub segment_max_bytes: Option<usize>,
    /// Stop publishing STATUS and CART_STATE from this model time in ms.
    pub state_stop_at_ms: Option<u64>,
    /// Raise an alarm halfway through a move.
    pub alarm_mid_move: Option<AlarmMidMove>,
}

impl Default for FaultKnobs {
    fn default() -> Self {
        Self {
            seed: 0,
            drop_connection_at_ms: None,
            reply_delay_ms: 0,
            reply_drop_probability: 0.0,
            reply_before_execution: false,
            segment_max_bytes: None,
            state_stop_at_ms: None,
            alarm_mid_move: None,
        }
    }
}

/// A fault knob outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}` = {value} is outside {allowed}")]
pub struct KnobError {
    /// The knob.
    pub field: &'static str,
    /// Its value, as text.
    pub value: String,
    /// What is allowed.
    pub allowed: &'static str,
}

/// `Ok` when `p` is a probability.
pub(crate) fn probability(field: &'static str, p: f64) -> Result<(), KnobError> {
    if p.is_finite() && (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(KnobError {
            field,
            value: p.to_string(),
            allowed: "[0, 1]",
        })
    }
}

impl FaultKnobs {
    /// Checks every knob; the error names the first bad one.
    pub fn validate(&self) -> Result<(), KnobError> {
        probability("reply_drop_probability", self.reply_drop_probability)?;
        if self.segment_max_bytes == Some(0) {
            return Err(KnobError {
                field: "segment_max_bytes",
                value: "0".into(),
                allowed: "1 or more",
            });
        }
        Ok(())
    }
}
