//! Enum-indexed deadline table (quinn-proto style): one optional deadline per [`Timer`]; the next wake-up is the
//! minimum.

use crate::time::Timestamp;

/// Every deadline the controller keeps. The order is the tie-break order when several expire at the same instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) enum Timer {
    /// End of the current autonomous iteration.
    Iteration,
    /// End of the static settle hold.
    Settle,
    /// End of the static measuring window.
    Measure,
    /// End of the post-threshold window.
    Window,
    /// Maximum trial duration.
    MaxDuration,
    /// No fresh force sample for too long.
    SensorStale,
    /// The robot has not acknowledged the command in flight.
    RobotReply,
    /// The robot has not completed the command in flight.
    MoveTimeout,
}

impl Timer {
    pub(crate) const ALL: [Self; 8] = [
        Self::Iteration,
        Self::Settle,
        Self::Measure,
        Self::Window,
        Self::MaxDuration,
        Self::SensorStale,
        Self::RobotReply,
        Self::MoveTimeout,
    ];

    const fn index(self) -> usize {
        self as usize
    }
}

/// `[Option<Timestamp>; N]` indexed by [`Timer`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct TimerTable {
    slots: [Option<Timestamp>; Timer::ALL.len()],
}

impl TimerTable {
    pub(crate) fn set(&mut self, timer: Timer, at: Timestamp) {
        if let Some(slot) = self.slots.get_mut(timer.index()) {
            *slot = Some(at);
        }
    }

    pub(crate) fn stop(&mut self, timer: Timer) {
        if let Some(slot) = self.slots.get_mut(timer.index()) {
            *slot = None;
        }
    }

    pub(crate) fn get(&self, timer: Timer) -> Option<Timestamp> {
        self.slots.get(timer.index()).copied().flatten()
    }

    pub(crate) fn clear(&mut self) {
        self.slots = [None; Timer::ALL.len()];
    }

    /// The earliest deadline.
    pub(crate) fn next_deadline(&self) -> Option<Timestamp> {
        self.slots.iter().flatten().min().copied()
    }

    /// The earliest timer expired at `now` (ties broken by [`Timer`] order), with its deadline.
    pub(crate) fn next_expired(&self, now: Timestamp) -> Option<(Timer, Timestamp)> {
        Timer::ALL
            .iter()
            .filter_map(|&t| self.get(t).filter(|&at| at <= now).map(|at| (t, at)))
            .min_by_key(|&(t, at)| (at, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn earliest_wins_and_ties_follow_enum_order() {
        let mut t = TimerTable::default();
        assert_eq!(t.next_deadline(), None);
        t.set(Timer::MaxDuration, Timestamp::from_ms(10));
        t.set(Timer::Iteration, Timestamp::from_ms(10));
        t.set(Timer::SensorStale, Timestamp::from_ms(5));
        assert_eq!(t.next_deadline(), Some(Timestamp::from_ms(5)));
        assert_eq!(t.next_expired(Timestamp::from_ms(4)), None);
        assert_eq!(
            t.next_expired(Timestamp::from_ms(20)),
            Some((Timer::SensorStale, Timestamp::from_ms(5)))
        );
        t.stop(Timer::SensorStale);
        assert_eq!(
            t.next_expired(Timestamp::from_ms(20)),
            Some((Timer::Iteration, Timestamp::from_ms(10)))
        );
        t.clear();
        assert_eq!(t.next_deadline(), None);
    }
}
