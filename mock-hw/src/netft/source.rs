//! Where the emulated box's forces come from.

use std::time::Duration;

/// A source of the wrench acting on the transducer.
///
/// `t` is the model's time (the same epoch as the `now` given to the box model). Calls come in
/// non-decreasing `t` for the RDT stream; a TCP READFT may ask for the current time in between.
pub trait ForceSource {
    /// `[Fx, Fy, Fz]` in N and `[Tx, Ty, Tz]` in N·m at time `t`, in the sensor frame.
    fn wrench_at(&mut self, t: Duration) -> [f64; 6];
}

impl<F: FnMut(Duration) -> [f64; 6]> ForceSource for F {
    fn wrench_at(&mut self, t: Duration) -> [f64; 6] {
        self(t)
    }
}

impl ForceSource for Box<dyn ForceSource + Send> {
    fn wrench_at(&mut self, t: Duration) -> [f64; 6] {
        (**self).wrench_at(t)
    }
}

/// A constant wrench.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConstantWrench(pub [f64; 6]);

impl ForceSource for ConstantWrench {
    fn wrench_at(&mut self, _t: Duration) -> [f64; 6] {
        self.0
    }
}

/// A scripted profile: keyframes `(time, wrench)` joined by straight lines, held before the first
/// and after the last.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScriptedProfile {
    keyframes: Vec<(Duration, [f64; 6])>,
}

impl ScriptedProfile {
    /// A profile from keyframes (sorted by time here).
    #[must_use]
    pub fn new(mut keyframes: Vec<(Duration, [f64; 6])>) -> Self {
        keyframes.sort_by_key(|(t, _)| *t);
        Self { keyframes }
    }

    /// A ramp of Fz from 0 at `start` to `fz_n` at `start + ramp`, then held.
    #[must_use]
    pub fn fz_ramp(start: Duration, ramp: Duration, fz_n: f64) -> Self {
        Self::new(vec![
            (start, [0.0; 6]),
            (start + ramp, [0.0, 0.0, fz_n, 0.0, 0.0, 0.0]),
        ])
    }

    /// The keyframes.
    #[must_use]
    pub fn keyframes(&self) -> &[(Duration, [f64; 6])] {
        &self.keyframes
    }
}

impl ForceSource for ScriptedProfile {
    fn wrench_at(&mut self, t: Duration) -> [f64; 6] {
        let i = self.keyframes.partition_point(|(kt, _)| *kt <= t);
        match (
            i.checked_sub(1).and_then(|j| self.keyframes.get(j)),
            self.keyframes.get(i),
        ) {
            (None, None) => [0.0; 6],
            (None, Some((_, w))) | (Some((_, w)), None) => *w,
            (Some((t0, w0)), Some((t1, w1))) => {
                let span = t1.saturating_sub(*t0).as_secs_f64();
                let a = if span > 0.0 {
                    t.saturating_sub(*t0).as_secs_f64() / span
                } else {
                    1.0
                };
                let mut out = [0.0; 6];
                for ((o, a0), a1) in out.iter_mut().zip(w0).zip(w1) {
                    *o = a0 + (a1 - a0) * a;
                }
                out
            }
        }
    }
}
