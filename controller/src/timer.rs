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

/// `[Option<Timestamp>; N]` indexed by [`Timer`], with the earliest deadline kept up to date (the
/// controller asks for it after every input, and a force sample re-arms a timer every millisecond).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct TimerTable {
    slots: [Option<Timestamp>; Timer::ALL.len()],
    earliest: Option<Timestamp>,
}

impl TimerTable {
    fn recompute(&mut self) {
        self.earliest = self.slots.iter().flatten().min().copied();
    }

    pub(crate) fn set(&mut self, timer: Timer, at: Timestamp) {
        let Some(slot) = self.slots.get_mut(timer.index()) else {
            return;
        };
        let old = slot.replace(at);
        match (self.earliest, old) {
            // The old deadline may have been the earliest: look again.
            (Some(e), Some(o)) if o == e && at > e => self.recompute(),
            (Some(e), _) if e <= at => {}
            _ => self.earliest = Some(at),
        }
        debug_assert_eq!(self.earliest, self.slots.iter().flatten().min().copied());
    }

    pub(crate) fn stop(&mut self, timer: Timer) {
        if let Some(slot) = self.slots.get_mut(timer.index())
            && let Some(old) = slot.take()
            && Some(old) == self.earliest
        {
            self.recompute();
        }
        debug_assert_eq!(self.earliest, self.slots.iter().flatten().min().copied());
    }

    pub(crate) fn get(&self, timer: Timer) -> Option<Timestamp> {
        self.slots.get(timer.index()).copied().flatten()
    }

    pub(crate) fn clear(&mut self) {
        self.slots = [None; Timer::ALL.len()];
        self.earliest = None;
    }

    /// The earliest deadline.
    #[inline]
    pub(crate) fn next_deadline(&self) -> Option<Timestamp> {
        self.earliest
    }

    /// The earliest timer expired at `now` (ties broken by [`Timer`] order), with its deadline.
    pub(crate) fn next_expired(&self, now: Timestamp) -> Option<(Timer, Timestamp)> {
        if self.earliest.is_none_or(|e| e > now) {
            return None;
        }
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

    #[test]
    fn the_earliest_follows_every_set_and_stop() {
        // Re-arming the earliest timer later, stopping it, and setting an earlier one: the cached
        // earliest always equals the minimum over the slots (checked against a scan).
        let mut t = TimerTable::default();
        let scan = |t: &TimerTable| Timer::ALL.iter().filter_map(|&k| t.get(k)).min();
        let ops: [(Timer, Option<u64>); 9] = [
            (Timer::SensorStale, Some(5)),
            (Timer::Iteration, Some(7)),
            (Timer::SensorStale, Some(9)),
            (Timer::MaxDuration, Some(3)),
            (Timer::MaxDuration, None),
            (Timer::Iteration, Some(7)),
            (Timer::Iteration, None),
            (Timer::SensorStale, Some(2)),
            (Timer::SensorStale, None),
        ];
        let want = [5, 5, 7, 3, 7, 7, 9, 2];
        for (i, (timer, at)) in ops.into_iter().enumerate() {
            match at {
                Some(ms) => t.set(timer, Timestamp::from_ms(ms)),
                None => t.stop(timer),
            }
            assert_eq!(t.next_deadline(), scan(&t), "after op {i}");
            if let Some(&ms) = want.get(i) {
                assert_eq!(
                    t.next_deadline(),
                    Some(Timestamp::from_ms(ms)),
                    "after op {i}"
                );
            }
        }
        assert_eq!(t.next_deadline(), None);
    }
}
