//! The palpation state machine.

use core::time::Duration;
use std::collections::VecDeque;

use crate::ar::ArModel;
use crate::config::{ArFeedback, Config, ConfigError, DepthReference};
use crate::io::{
    Command, EndReason, Event, Input, IterationRecord, Mode, MoveKind, Outcome, Output, Phase,
    StepStats, Summary, Warning,
};
use crate::surface::{RestPoint, SurfaceEstimate, SurfaceFitFailure, SurfaceSource, fit_surface};
use crate::time::{Timestamp, ms_to_duration, secs_to_nanos};
use crate::timer::{Timer, TimerTable};

/// Events beyond this many undrained outputs are dropped (and counted); commands and the outcome never are.
pub const MAX_QUEUED_OUTPUTS: usize = 1024;

/// Histogram buckets of steps per iteration (the last collects the rest).
const STEP_HISTOGRAM_BUCKETS: usize = 16;

/// Rounding allowance of the static depth (mm): a target computed as `reference − depth` lands
/// within it of the depth, never measurably beyond.
const STATIC_DEPTH_EPS_MM: f64 = 1e-9;

/// Most rest points kept for the contact-point fit (the approach keeps its latest ones).
const REST_POINTS_MAX: usize = 128;

/// Bound on timer firings handled in one call (each firing does O(1) work; overdue iterations are skipped).
const MAX_TIMER_FIRINGS_PER_CALL: usize = 64;

#[derive(Debug, Clone, PartialEq)]
struct Motion {
    seq: u32,
    target_mm: [f64; 3],
    kind: MoveKind,
}

#[derive(Debug, Clone, PartialEq)]
struct Iteration {
    index: u32,
    target_force_n: f64,
    steps: u32,
    lateral_moves: u32,
    reached: bool,
    held: bool,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    MovingToStart,
    Approaching {
        steps: u32,
    },
    StaticIndenting,
    StaticSettling,
    StaticMeasuring {
        from: Timestamp,
        sum_n: f64,
        count: u32,
    },
    Seeding {
        index: u32,
    },
    Palpating(Iteration),
    Retracting {
        reason: EndReason,
    },
    Finished,
}

#[derive(Debug, Clone, PartialEq, Default)]
struct Stats {
    force_samples: u64,
    ignored_samples: u64,
    iterations: u32,
    steps_total: u64,
    steps_min: Option<u32>,
    steps_max: u32,
    histogram: Vec<u32>,
    tolerance_reached: u32,
    limited_steps: u32,
    window: Vec<f64>,
    max_depth_mm: f64,
    dropped_events: u64,
    static_kpa: Option<f64>,
}

/// The pure palpation controller. See the crate documentation for the run-loop contract.
#[derive(Debug, Clone)]
pub struct Controller {
    cfg: Config,
    mode: Mode,
    ar: ArModel,
    start: Timestamp,
    now: Timestamp,
    timers: TimerTable,
    out: VecDeque<Output>,
    state: State,
    next_seq: u32,
    motion: Option<Motion>,
    last_done_at: Option<Timestamp>,
    /// Last commanded target (the in-flight one if any).
    commanded_mm: [f64; 3],
    /// Target of the last completed move.
    confirmed_mm: [f64; 3],
    last_force: Option<(Timestamp, f64)>,
    contact_z_mm: Option<f64>,
    /// Rest points (position and force after a completed approach, static or seeding move) for the
    /// contact-point fit, oldest first, at most [`REST_POINTS_MAX`].
    rest_points: VecDeque<RestPoint>,
    /// The `MoveDone` time whose rest point was last taken (one point per completed move).
    rest_taken_for: Option<Timestamp>,
    /// The surface estimate, once made.
    surface: Option<SurfaceEstimate>,
    /// Depth in whole steps below contact: commanded and confirmed (seeding and palpation).
    depth_steps: i64,
    confirmed_depth_steps: i64,
    static_steps: u32,
    /// The static indentation's last step (the one onto the depth) has been commanded.
    static_landed: bool,
    loop_start: Timestamp,
    threshold_reached_at: Option<Timestamp>,
    stats: Stats,
    /// `cfg.limits.sensor_stale_ms` as a duration (every sample needs it).
    sensor_stale: Duration,
}

impl Controller {
    /// Validate `config`, build the AR model and command the move to the start pose.
    pub fn new(config: Config, mode: Mode, now: Timestamp) -> Result<Self, ConfigError> {
        config.validate()?;
        if let Mode::Autonomous { threshold_kpa, .. } = mode
            && !(threshold_kpa.is_finite() && threshold_kpa > 0.0)
        {
            return Err(ConfigError::OutOfRange {
                field: "mode.threshold_kpa",
                value: threshold_kpa,
                allowed: "(0, inf) kPa, finite",
            });
        }
        if let Mode::Autonomous {
            surface_z_mm: Some(z),
            ..
        } = mode
            && !(z.is_finite() && z.abs() <= 10_000.0)
        {
            return Err(ConfigError::OutOfRange {
                field: "mode.surface_z_mm",
                value: z,
                allowed: "[-10000, 10000] mm",
            });
        }
        let ar = config.ar_model()?;
        let start_mm = config.geometry.start_mm;
        let mut c = Self {
            ar,
            mode,
            start: now,
            now,
            timers: TimerTable::default(),
            out: VecDeque::new(),
            state: State::MovingToStart,
            next_seq: 1,
            motion: None,
            last_done_at: None,
            commanded_mm: start_mm,
            confirmed_mm: start_mm,
            last_force: None,
            contact_z_mm: None,
            rest_points: VecDeque::new(),
            rest_taken_for: None,
            surface: None,
            depth_steps: 0,
            confirmed_depth_steps: 0,
            static_steps: 0,
            static_landed: false,
            loop_start: now,
            threshold_reached_at: None,
            stats: Stats {
                histogram: vec![0; STEP_HISTOGRAM_BUCKETS],
                ..Stats::default()
            },
            sensor_stale: ms_to_duration(config.limits.sensor_stale_ms),
            cfg: config,
        };
        c.timers.set(
            Timer::MaxDuration,
            now.saturating_add(Duration::from_nanos(secs_to_nanos(
                c.cfg.limits.max_trial_s,
            ))),
        );
        c.timers.set(
            Timer::SensorStale,
            now.saturating_add(ms_to_duration(c.cfg.limits.sensor_stale_ms)),
        );
        c.event(Event::PhaseChanged {
            t: now,
            phase: Phase::MovingToStart,
        });
        let speed = c.cfg.speeds.travel_mm_s;
        c.command_move(start_mm, speed, MoveKind::ToStart);
        Ok(c)
    }

    /// Feed one input at `now`. Expired deadlines are handled first (so an early or repeated call is harmless).
    /// `now` earlier than a previous call is treated as the previous `now`.
    pub fn handle(&mut self, now: Timestamp, input: Input) {
        if matches!(self.state, State::Finished) {
            return;
        }
        let now = now.max(self.now);
        self.now = now;
        self.fire_timers(now);
        if matches!(self.state, State::Finished) {
            return;
        }
        match input {
            Input::Force { sample_time, fz_n } => self.on_force(now, sample_time, fz_n),
            Input::RobotState {
                position_mm,
                in_motion: _,
            } => self.on_robot_state(now, position_mm),
            Input::MoveAccepted { seq } => {
                if self.motion.as_ref().is_some_and(|m| m.seq == seq) {
                    self.timers.stop(Timer::RobotReply);
                }
            }
            Input::MoveRejected { seq, reason } => {
                if self.motion.as_ref().is_some_and(|m| m.seq == seq) {
                    self.motion = None;
                    self.timers.stop(Timer::RobotReply);
                    self.timers.stop(Timer::MoveTimeout);
                    if matches!(self.state, State::Retracting { .. }) {
                        self.finish(now, false);
                    } else {
                        self.end(now, EndReason::RobotRejected { seq, reason });
                    }
                }
            }
            Input::MoveDone { seq } => self.on_move_done(now, seq),
            Input::RobotFault { reason } => {
                if matches!(self.state, State::Retracting { .. }) {
                    self.finish(now, false);
                } else {
                    self.end(now, EndReason::RobotFault { reason });
                }
            }
            Input::SensorFault { reason } => self.end(now, EndReason::SensorFault { reason }),
            Input::Timeout => {}
        }
        self.advance(now);
    }

    /// Handle expired deadlines; a no-op before [`Self::poll_timeout`].
    pub fn handle_timeout(&mut self, now: Timestamp) {
        self.handle(now, Input::Timeout);
    }

    /// The next output, or `None` when drained.
    pub fn poll(&mut self) -> Option<Output> {
        self.out.pop_front()
    }

    /// The next deadline; `None` once finished.
    pub fn poll_timeout(&self) -> Option<Timestamp> {
        self.timers.next_deadline()
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        match &self.state {
            State::MovingToStart => Phase::MovingToStart,
            State::Approaching { .. } => Phase::Approaching,
            State::StaticIndenting => Phase::StaticIndenting,
            State::StaticSettling => Phase::StaticSettling,
            State::StaticMeasuring { .. } => Phase::StaticMeasuring,
            State::Seeding { .. } => Phase::Seeding,
            State::Palpating(_) => Phase::Palpating,
            State::Retracting { .. } => Phase::Retracting,
            State::Finished => Phase::Finished,
        }
    }

    /// Whether `Finished` has been emitted.
    pub fn is_finished(&self) -> bool {
        matches!(self.state, State::Finished)
    }

    /// Sequence number of the command in flight.
    pub fn in_flight(&self) -> Option<u32> {
        self.motion.as_ref().map(|m| m.seq)
    }

    /// The contact z, once found.
    pub fn contact_z_mm(&self) -> Option<f64> {
        self.contact_z_mm
    }

    /// The validated configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The AR model (its history is the forces fed back so far).
    pub fn ar(&self) -> &ArModel {
        &self.ar
    }

    // ---- inputs -------------------------------------------------------------------------------------------

    fn on_force(&mut self, now: Timestamp, sample_time: Timestamp, fz_n: f64) {
        if matches!(self.state, State::Retracting { .. }) {
            return;
        }
        if !fz_n.is_finite() {
            self.end(
                now,
                EndReason::SensorFault {
                    reason: format!("non-finite force sample {fz_n}"),
                },
            );
            return;
        }
        // The force limit applies to every finite sample, however late.
        if fz_n > self.cfg.limits.force_limit_n {
            self.end(now, EndReason::ForceLimit { force_n: fz_n });
            return;
        }
        let stale = self.sensor_stale;
        let older_than_newest = self.last_force.is_some_and(|(t, _)| sample_time < t);
        if sample_time > now
            || older_than_newest
            || now.saturating_duration_since(sample_time) > stale
        {
            self.stats.ignored_samples += 1;
            return;
        }
        self.stats.force_samples += 1;
        self.last_force = Some((sample_time, fz_n));
        self.timers
            .set(Timer::SensorStale, sample_time.saturating_add(stale));
        if let State::StaticMeasuring { from, sum_n, count } = &mut self.state
            && sample_time >= *from
        {
            *sum_n += fz_n;
            *count += 1;
        }
    }

    fn on_robot_state(&mut self, now: Timestamp, p: [f64; 3]) {
        if matches!(self.state, State::Retracting { .. }) {
            return;
        }
        if p.iter().any(|v| !v.is_finite()) {
            self.end(
                now,
                EndReason::RobotFault {
                    reason: format!("non-finite robot position {p:?}"),
                },
            );
            return;
        }
        let tol = self.cfg.limits.position_tolerance_mm;
        let z = p[2];
        let too_deep = self
            .limit_reference_z()
            .is_some_and(|r| r - z > self.cfg.limits.depth_limit_mm + tol);
        if z < self.cfg.geometry.z_floor_mm - tol || too_deep {
            self.end(now, EndReason::DepthLimit { z_mm: z });
        }
    }

    fn on_move_done(&mut self, now: Timestamp, seq: u32) {
        let Some(m) = self.motion.take_if(|m| m.seq == seq) else {
            return;
        };
        self.timers.stop(Timer::RobotReply);
        self.timers.stop(Timer::MoveTimeout);
        self.last_done_at = Some(now);
        self.confirmed_mm = m.target_mm;
        if matches!(m.kind, MoveKind::Seed | MoveKind::Step | MoveKind::Lateral) {
            self.confirmed_depth_steps = self.depth_steps;
        }
        if matches!(self.state, State::Retracting { .. }) {
            self.finish(now, true);
        }
    }

    // ---- timers -------------------------------------------------------------------------------------------

    fn fire_timers(&mut self, now: Timestamp) {
        for _ in 0..MAX_TIMER_FIRINGS_PER_CALL {
            let Some((timer, at)) = self.timers.next_expired(now) else {
                return;
            };
            self.timers.stop(timer);
            self.on_timer(now, timer, at);
            if matches!(self.state, State::Finished) {
                return;
            }
            self.advance(now);
        }
    }

    fn on_timer(&mut self, now: Timestamp, timer: Timer, at: Timestamp) {
        match timer {
            Timer::MaxDuration => self.end(now, EndReason::MaxDuration),
            Timer::SensorStale => {
                let age_ms = self
                    .last_force
                    .map(|(t, _)| now.saturating_duration_since(t).as_secs_f64() * 1e3);
                self.end(now, EndReason::SensorStale { age_ms });
            }
            Timer::RobotReply | Timer::MoveTimeout => {
                let seq = self.motion.as_ref().map_or(0, |m| m.seq);
                if matches!(self.state, State::Retracting { .. }) {
                    self.finish(now, false);
                } else {
                    self.end(now, EndReason::RobotTimeout { seq });
                }
            }
            Timer::Window => self.end(now, EndReason::Completed),
            Timer::Settle => {
                if self.state == State::StaticSettling {
                    self.state = State::StaticMeasuring {
                        from: at,
                        sum_n: 0.0,
                        count: 0,
                    };
                    self.event(Event::PhaseChanged {
                        t: now,
                        phase: Phase::StaticMeasuring,
                    });
                    let measure = ms_to_duration(self.cfg.static_indentation.measure_ms);
                    self.timers.set(Timer::Measure, at.saturating_add(measure));
                }
            }
            Timer::Measure => self.finish_static(now),
            Timer::Iteration => self.end_iteration(now, at),
        }
    }

    // ---- phase logic ---------------------------------------------------------------------------------------

    /// A force sample newer than the last completed move, with nothing in flight.
    fn fresh_force(&self) -> Option<f64> {
        if self.motion.is_some() {
            return None;
        }
        let (t, f) = self.last_force?;
        match self.last_done_at {
            Some(done) if t <= done => None,
            _ => Some(f),
        }
    }

    /// The fresh force at rest, as [`Self::fresh_force`]; the first one after each completed move is
    /// also kept as a rest point for the contact-point fit (if it is above the fit's noise floor).
    /// The flag says whether this call kept a new point.
    fn rest_force(&mut self) -> Option<(f64, bool)> {
        let f = self.fresh_force()?;
        let mut kept = false;
        if self.rest_taken_for != self.last_done_at {
            self.rest_taken_for = self.last_done_at;
            if f >= self.cfg.surface_fit.noise_floor_n {
                if self.rest_points.len() >= REST_POINTS_MAX {
                    self.rest_points.pop_front();
                }
                self.rest_points.push_back(RestPoint {
                    z_mm: self.confirmed_mm[2],
                    force_n: f,
                });
                kept = true;
            }
        }
        Some((f, kept))
    }

    /// The height the depth limit is measured from: the higher of the detected contact and the
    /// surface estimate. A fit can only make the limit shallower, never deeper.
    fn limit_reference_z(&self) -> Option<f64> {
        let contact_z = self.contact_z_mm?;
        Some(self.surface.map_or(contact_z, |s| s.z_mm.max(contact_z)))
    }

    /// The zero of the depth the stiffness inversion divides by (`stiffness.depth_reference`).
    fn depth_reference_z(&self) -> Option<f64> {
        let contact_z = self.contact_z_mm?;
        Some(match self.cfg.stiffness.depth_reference {
            DepthReference::Fitted => self.surface.map_or(contact_z, |s| s.z_mm),
            DepthReference::Detected => contact_z,
        })
    }

    /// Static indentation: refits the surface to the rest points so far, once there are enough. A
    /// failed fit keeps the previous estimate (the last one that was reported).
    fn refit_surface(&mut self, now: Timestamp) {
        let Some(detected_z_mm) = self.contact_z_mm else {
            return;
        };
        let sf = &self.cfg.surface_fit;
        if self.rest_points.len() < usize::try_from(sf.min_points).unwrap_or(usize::MAX) {
            return;
        }
        // A point below the fit band changes nothing.
        if self.surface.is_some()
            && self
                .rest_points
                .back()
                .is_some_and(|p| p.z_mm < detected_z_mm - sf.fit_depth_mm)
        {
            return;
        }
        if let Ok(estimate) = self.fit_rest_points(detected_z_mm) {
            self.adopt_surface(now, estimate);
        }
    }

    /// The contact-point fit of the rest points so far around `detected_z_mm`, searched from one
    /// approach step below it.
    fn fit_rest_points(
        &mut self,
        detected_z_mm: f64,
    ) -> Result<SurfaceEstimate, SurfaceFitFailure> {
        fit_surface(
            self.rest_points.make_contiguous(),
            detected_z_mm,
            self.cfg.contact.approach_step_mm,
            &self.cfg.surface_fit,
        )
    }

    /// Makes `estimate` the trial's surface and reports it.
    fn adopt_surface(&mut self, now: Timestamp, estimate: SurfaceEstimate) {
        self.surface = Some(estimate);
        self.event(Event::SurfaceEstimated { t: now, estimate });
    }

    /// Makes the trial's surface estimate from the carried one (if it agrees with this trial's
    /// detected contact) or from the rest points, and reports it.
    fn estimate_surface(&mut self, now: Timestamp) {
        let Some(detected_z_mm) = self.contact_z_mm else {
            return;
        };
        let sf = &self.cfg.surface_fit;
        let below_mm = self.cfg.contact.approach_step_mm;
        if let Mode::Autonomous {
            surface_z_mm: Some(z_mm),
            ..
        } = self.mode
        {
            if z_mm >= detected_z_mm - below_mm && z_mm <= detected_z_mm + sf.max_offset_mm {
                let estimate = SurfaceEstimate {
                    z_mm,
                    z_sd_mm: None,
                    detected_z_mm,
                    coefficient: None,
                    exponent: sf.exponent,
                    residual_n: None,
                    points: 0,
                    source: SurfaceSource::Carried,
                };
                self.adopt_surface(now, estimate);
                return;
            }
            self.event(Event::Warning {
                t: now,
                warning: Warning::CarriedSurfaceRejected {
                    surface_z_mm: z_mm,
                    detected_z_mm,
                },
            });
        }
        match self.fit_rest_points(detected_z_mm) {
            Ok(estimate) => self.adopt_surface(now, estimate),
            Err(failure) => self.event(Event::Warning {
                t: now,
                warning: Warning::SurfaceFitFailed { failure },
            }),
        }
    }

    fn advance(&mut self, now: Timestamp) {
        // Each arm either issues at most one command or changes state; a few rounds settle any chain.
        for _ in 0..4 {
            let before = (self.phase(), self.next_seq);
            self.advance_once(now);
            if before == (self.phase(), self.next_seq) {
                return;
            }
        }
    }

    fn advance_once(&mut self, now: Timestamp) {
        match self.state {
            State::MovingToStart => {
                if self.motion.is_none() && self.last_done_at.is_some() {
                    self.set_state(now, State::Approaching { steps: 0 });
                }
            }
            State::Approaching { steps } => self.approach(now, steps),
            State::StaticIndenting => self.static_step(now),
            State::Seeding { index } => self.seed(now, index),
            State::Palpating(_) => self.palpate(now),
            State::StaticSettling
            | State::StaticMeasuring { .. }
            | State::Retracting { .. }
            | State::Finished => {}
        }
    }

    fn approach(&mut self, now: Timestamp, steps: u32) {
        let Some((f, _)) = self.rest_force() else {
            return;
        };
        let c = &self.cfg.contact;
        let step = c.approach_step_mm;
        let start_z = self.cfg.geometry.start_mm[2];
        if f > c.threshold_n {
            let z = self.confirmed_mm[2];
            self.contact_z_mm = Some(z);
            self.event(Event::ContactFound {
                t: now,
                z_mm: z,
                force_n: f,
                travelled_mm: start_z - z,
            });
            match self.mode {
                Mode::Static => {
                    self.set_state(now, State::StaticIndenting);
                }
                Mode::Autonomous { .. } => {
                    self.set_state(now, State::Seeding { index: 0 });
                    self.seed_step(now, 1);
                }
            }
            return;
        }
        let next = steps.saturating_add(1);
        let travelled = f64::from(next) * step;
        if travelled > c.max_approach_mm {
            self.end(
                now,
                EndReason::ContactNotFound {
                    travelled_mm: f64::from(steps) * step,
                },
            );
            return;
        }
        let z = start_z - travelled;
        if z < self.cfg.geometry.z_floor_mm {
            self.end(now, EndReason::FloorReached { z_mm: z });
            return;
        }
        self.state = State::Approaching { steps: next };
        let mut target = self.cfg.geometry.start_mm;
        target[2] = z;
        let speed = self.cfg.speeds.approach_mm_s;
        self.command_move(target, speed, MoveKind::Approach);
    }

    fn static_step(&mut self, now: Timestamp) {
        // Each step waits for a force sample at rest: it is a point of the contact-point fit, which
        // is refitted with every new point, so that the depth limit is measured from the latest
        // estimate before the next step is commanded.
        let Some((_, kept)) = self.rest_force() else {
            return;
        };
        let Some(contact_z) = self.contact_z_mm else {
            return;
        };
        if kept {
            self.refit_surface(now);
        }
        let s = &self.cfg.static_indentation;
        // `depth_mm` is measured from the depth reference (the fitted surface, once there is an
        // estimate), like the stiffness: the target below the detected contact moves with it.
        let reference_z = self.depth_reference_z().unwrap_or(contact_z);
        let target_mm = s.depth_mm - (reference_z - contact_z);
        let reached = f64::from(self.static_steps) * s.step_mm;
        if self.static_landed || reached >= target_mm - STATIC_DEPTH_EPS_MM {
            if self.surface.is_none() {
                // No fit succeeded on the way down: report why, and measure from the contact.
                self.estimate_surface(now);
            }
            let s = &self.cfg.static_indentation;
            let settle = ms_to_duration(s.settle_ms);
            self.timers.set(Timer::Settle, now.saturating_add(settle));
            self.set_state(now, State::StaticSettling);
            return;
        }
        let next_mm = f64::from(self.static_steps + 1) * s.step_mm;
        let landing = next_mm >= target_mm;
        // The last step lands exactly on the depth below the reference.
        let (depth, z) = if landing {
            (target_mm, reference_z - s.depth_mm)
        } else {
            (next_mm, contact_z - next_mm)
        };
        let below_limit_reference = self.limit_reference_z().map_or(depth, |r| r - z);
        if z < self.cfg.geometry.z_floor_mm
            || below_limit_reference > self.cfg.limits.depth_limit_mm + STATIC_DEPTH_EPS_MM
        {
            self.end(now, EndReason::FloorReached { z_mm: z });
            return;
        }
        self.static_steps += 1;
        self.static_landed = landing;
        self.stats.max_depth_mm = self.stats.max_depth_mm.max(depth);
        let mut target = self.cfg.geometry.start_mm;
        target[2] = z;
        let speed = self.cfg.speeds.step_mm_s;
        self.command_move(target, speed, MoveKind::StaticStep);
    }

    fn finish_static(&mut self, now: Timestamp) {
        let State::StaticMeasuring { sum_n, count, .. } = self.state else {
            return;
        };
        if count == 0 {
            let age_ms = self
                .last_force
                .map(|(t, _)| now.saturating_duration_since(t).as_secs_f64() * 1e3);
            self.end(now, EndReason::SensorStale { age_ms });
            return;
        }
        let force_n = sum_n / f64::from(count);
        let depth_mm = self
            .depth_reference_z()
            .map_or(0.0, |r| r - self.confirmed_mm[2]);
        let stiffness_kpa = self.stiffness_kpa(force_n, depth_mm);
        self.stats.static_kpa = stiffness_kpa;
        self.event(Event::StaticResult {
            t: now,
            depth_mm,
            force_n,
            stiffness_kpa,
            samples: count,
        });
        self.end(now, EndReason::StaticComplete);
    }

    fn seed(&mut self, now: Timestamp, index: u32) {
        let Some((f, _)) = self.rest_force() else {
            return;
        };
        #[allow(
            clippy::cast_precision_loss,
            reason = "depth steps are bounded by 6 mm / step"
        )]
        let depth_mm = self.confirmed_depth_steps as f64 * self.cfg.autonomous.step_mm;
        self.event(Event::Seed {
            t: now,
            index,
            depth_mm,
            force_n: f,
        });
        // `f` is finite (non-finite samples end the trial before they are stored).
        let _ = self.ar.push(f);
        let next = index + 1;
        if usize::try_from(next).unwrap_or(usize::MAX) >= self.ar.order() {
            self.estimate_surface(now);
            self.loop_start = now;
            self.start_iteration(0, now);
            self.event(Event::PhaseChanged {
                t: now,
                phase: Phase::Palpating,
            });
        } else {
            self.state = State::Seeding { index: next };
            self.seed_step(now, self.depth_steps + 1);
        }
    }

    fn seed_step(&mut self, now: Timestamp, depth_steps: i64) {
        if !self.command_depth(now, depth_steps, MoveKind::Seed, 0.0) {
            #[allow(
                clippy::cast_precision_loss,
                reason = "depth steps are bounded by 6 mm / step"
            )]
            let depth = depth_steps as f64 * self.cfg.autonomous.step_mm;
            let z_mm = self.contact_z_mm.unwrap_or(self.cfg.geometry.start_mm[2]) - depth;
            self.end(now, EndReason::FloorReached { z_mm });
        }
    }

    fn start_iteration(&mut self, index: u32, start: Timestamp) {
        let period = ms_to_duration(self.cfg.autonomous.iteration_ms);
        let deadline = start.saturating_add(period);
        let target_force_n = self.ar.predict();
        self.timers.set(Timer::Iteration, deadline);
        self.state = State::Palpating(Iteration {
            index,
            target_force_n,
            steps: 0,
            lateral_moves: 0,
            reached: false,
            held: false,
        });
    }

    fn lateral_mm(&self, now: Timestamp) -> f64 {
        let a = &self.cfg.autonomous;
        let t = now.saturating_duration_since(self.loop_start).as_secs_f64();
        a.lateral_amplitude_mm() * (core::f64::consts::TAU * a.lateral_frequency_hz * t).sin()
    }

    fn palpate(&mut self, now: Timestamp) {
        let State::Palpating(it) = &self.state else {
            return;
        };
        let (index, target, reached, held) = (it.index, it.target_force_n, it.reached, it.held);
        let Some(f) = self.fresh_force() else {
            return;
        };
        let a = &self.cfg.autonomous;
        let step = a.step_mm;
        let hold = |c: &mut Self| {
            let a = &c.cfg.autonomous;
            if a.lateral_while_holding
                && a.lateral_amplitude_mm() > 0.0
                && a.lateral_frequency_hz > 0.0
            {
                let lateral = c.lateral_mm(now);
                if c.command_depth(now, c.depth_steps, MoveKind::Lateral, lateral)
                    && let State::Palpating(it) = &mut c.state
                {
                    it.lateral_moves += 1;
                }
            }
        };
        if reached || held {
            hold(self);
            return;
        }
        if (f - target).abs() <= a.tolerance_n {
            if let State::Palpating(it) = &mut self.state {
                it.reached = true;
            }
            hold(self);
            return;
        }
        let next = if f < target {
            self.depth_steps + 1
        } else {
            self.depth_steps - 1
        };
        #[allow(
            clippy::cast_precision_loss,
            reason = "depth steps are bounded by 6 mm / step"
        )]
        let depth = next as f64 * step;
        let contact_z = self.contact_z_mm.unwrap_or(self.cfg.geometry.start_mm[2]);
        let below_limit_reference = self
            .limit_reference_z()
            .map_or(depth, |r| r - (contact_z - depth));
        let warning = if below_limit_reference > self.cfg.limits.depth_limit_mm
            || contact_z - depth < self.cfg.geometry.z_floor_mm
        {
            Some(Warning::DepthLimitHeld {
                iteration: index,
                requested_depth_mm: depth,
            })
        } else if depth < a.min_depth_mm {
            Some(Warning::MinDepthHeld {
                iteration: index,
                requested_depth_mm: depth,
            })
        } else {
            None
        };
        if let Some(warning) = warning {
            self.stats.limited_steps += 1;
            if let State::Palpating(it) = &mut self.state {
                it.held = true;
            }
            self.event(Event::Warning { t: now, warning });
            hold(self);
            return;
        }
        let lateral = self.lateral_mm(now);
        if self.command_depth(now, next, MoveKind::Step, lateral)
            && let State::Palpating(it) = &mut self.state
        {
            it.steps += 1;
        }
    }

    fn end_iteration(&mut self, now: Timestamp, at: Timestamp) {
        let State::Palpating(it) = self.state.clone() else {
            return;
        };
        let force_n = self.last_force.map_or(0.0, |(_, f)| f);
        #[allow(
            clippy::cast_precision_loss,
            reason = "depth steps are bounded by 6 mm / step"
        )]
        let depth_mm = self.confirmed_depth_steps as f64 * self.cfg.autonomous.step_mm;
        let axis = self.cfg.geometry.lateral_axis.index();
        let lateral_mm = self.confirmed_mm.get(axis).copied().unwrap_or(0.0)
            - self.cfg.geometry.start_mm.get(axis).copied().unwrap_or(0.0);
        let indentation_mm = match (self.depth_reference_z(), self.contact_z_mm) {
            (Some(r), Some(contact_z)) => r - (contact_z - depth_mm),
            _ => depth_mm,
        };
        let stiffness_kpa = self.stiffness_kpa(force_n, indentation_mm);
        let fed = match self.cfg.autonomous.ar_feedback {
            ArFeedback::Measured => force_n,
            ArFeedback::Predicted => it.target_force_n,
        };
        let _ = self.ar.push(fed);
        self.record_steps(it.steps, it.reached);
        self.event(Event::Iteration(IterationRecord {
            iteration: it.index,
            t: at,
            depth_mm,
            indentation_mm,
            lateral_mm,
            force_n,
            predicted_force_n: it.target_force_n,
            stiffness_kpa,
            steps_in_iteration: it.steps,
            lateral_moves: it.lateral_moves,
            reached_tolerance: it.reached,
            limited: it.held,
        }));
        if let Mode::Autonomous { threshold_kpa, .. } = self.mode
            && self.threshold_reached_at.is_none()
            && let Some(e) = stiffness_kpa
            && e >= threshold_kpa
        {
            self.threshold_reached_at = Some(at);
            let window =
                Duration::from_nanos(secs_to_nanos(self.cfg.autonomous.post_threshold_window_s));
            self.timers.set(Timer::Window, at.saturating_add(window));
            self.event(Event::ThresholdReached {
                t: at,
                iteration: it.index,
                stiffness_kpa: e,
                threshold_kpa,
            });
        }
        if self.threshold_reached_at.is_some()
            && let Some(e) = stiffness_kpa
        {
            self.stats.window.push(e);
        }
        // Next iteration on the fixed grid; skip whole periods the caller missed.
        let period = ms_to_duration(self.cfg.autonomous.iteration_ms);
        let mut start = at;
        let behind = now.saturating_duration_since(at);
        if behind >= period {
            let skipped =
                u64::try_from(behind.as_nanos() / period.as_nanos().max(1)).unwrap_or(u64::MAX);
            start = at
                .saturating_add(period.saturating_mul(u32::try_from(skipped).unwrap_or(u32::MAX)));
            self.event(Event::Warning {
                t: now,
                warning: Warning::IterationsSkipped { count: skipped },
            });
        }
        let next_index = it.index.saturating_add(1);
        self.start_iteration(next_index, start);
    }

    fn record_steps(&mut self, steps: u32, reached: bool) {
        let s = &mut self.stats;
        s.iterations += 1;
        s.steps_total += u64::from(steps);
        s.steps_min = Some(s.steps_min.map_or(steps, |m| m.min(steps)));
        s.steps_max = s.steps_max.max(steps);
        let bucket = usize::try_from(steps)
            .unwrap_or(usize::MAX)
            .min(STEP_HISTOGRAM_BUCKETS - 1);
        if let Some(b) = s.histogram.get_mut(bucket) {
            *b += 1;
        }
        if reached {
            s.tolerance_reached += 1;
        }
    }

    fn stiffness_kpa(&self, force_n: f64, depth_mm: f64) -> Option<f64> {
        let st = &self.cfg.stiffness;
        if !(depth_mm >= st.min_contact_depth_mm && depth_mm > 0.0 && force_n > 0.0) {
            return None;
        }
        st.formula
            .modulus_kpa(force_n, depth_mm, st.indenter_radius_mm, st.poisson)
    }

    // ---- commands, endings ---------------------------------------------------------------------------------

    /// Command a seeding/normal/lateral move to `depth_steps` below contact at lateral offset `lateral_mm`.
    /// Returns false (and commands nothing) if the target would break the depth limit or the floor.
    fn command_depth(
        &mut self,
        _now: Timestamp,
        depth_steps: i64,
        kind: MoveKind,
        lateral_mm: f64,
    ) -> bool {
        let Some(contact_z) = self.contact_z_mm else {
            return false;
        };
        #[allow(
            clippy::cast_precision_loss,
            reason = "depth steps are bounded by 6 mm / step"
        )]
        let depth = depth_steps as f64 * self.cfg.autonomous.step_mm;
        // Pair assertion with the callers' checks: nothing beyond the limits is ever commanded.
        let z = contact_z - depth;
        let below_limit_reference = self.limit_reference_z().map_or(depth, |r| r - z);
        if below_limit_reference > self.cfg.limits.depth_limit_mm
            || z < self.cfg.geometry.z_floor_mm
        {
            return false;
        }
        let mut target = self.cfg.geometry.start_mm;
        let axis = self.cfg.geometry.lateral_axis.index();
        if let Some(v) = target.get_mut(axis) {
            *v += lateral_mm;
        }
        target[2] = z;
        self.depth_steps = depth_steps;
        self.stats.max_depth_mm = self.stats.max_depth_mm.max(depth);
        let speed = self.cfg.speeds.step_mm_s;
        self.command_move(target, speed, kind);
        true
    }

    fn command_move(&mut self, target_mm: [f64; 3], speed_mm_s: f64, kind: MoveKind) {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1).max(1);
        self.motion = Some(Motion {
            seq,
            target_mm,
            kind,
        });
        self.commanded_mm = target_mm;
        let now = self.now;
        self.timers.set(
            Timer::RobotReply,
            now.saturating_add(ms_to_duration(self.cfg.limits.robot_reply_timeout_ms)),
        );
        self.timers.set(
            Timer::MoveTimeout,
            now.saturating_add(ms_to_duration(self.cfg.limits.move_timeout_ms)),
        );
        self.out.push_back(Output::Command(Command::MoveTo {
            seq,
            target_mm,
            speed_mm_s,
            kind,
        }));
    }

    /// Begin an ending: stop the move in flight (if any), command the retract, wait for it.
    fn end(&mut self, now: Timestamp, reason: EndReason) {
        if matches!(self.state, State::Retracting { .. } | State::Finished) {
            return;
        }
        self.timers.clear();
        self.event(Event::Ending {
            t: now,
            reason: reason.clone(),
        });
        if self.motion.take().is_some() {
            self.out.push_back(Output::Command(Command::Stop));
        }
        self.state = State::Retracting { reason };
        self.event(Event::PhaseChanged {
            t: now,
            phase: Phase::Retracting,
        });
        let from = self.commanded_mm;
        let z = (from[2] + self.cfg.geometry.retract_height_mm).max(self.cfg.geometry.start_mm[2]);
        let speed = self.cfg.speeds.retract_mm_s;
        self.command_move([from[0], from[1], z], speed, MoveKind::Retract);
    }

    fn finish(&mut self, now: Timestamp, retract_confirmed: bool) {
        let State::Retracting { reason } = core::mem::replace(&mut self.state, State::Finished)
        else {
            return;
        };
        self.timers.clear();
        self.motion = None;
        self.event(Event::PhaseChanged {
            t: now,
            phase: Phase::Finished,
        });
        let summary = self.summary(now, retract_confirmed);
        self.out
            .push_back(Output::Finished(Outcome { reason, summary }));
    }

    fn summary(&self, now: Timestamp, retract_confirmed: bool) -> Summary {
        let s = &self.stats;
        let w = &s.window;
        #[allow(
            clippy::cast_precision_loss,
            reason = "window sample counts are far below 2^53"
        )]
        let n = w.len() as f64;
        let mean = (!w.is_empty()).then(|| w.iter().sum::<f64>() / n);
        let variance = mean
            .filter(|_| w.len() >= 2)
            .map(|m| w.iter().map(|e| (e - m) * (e - m)).sum::<f64>() / (n - 1.0));
        #[allow(clippy::cast_precision_loss, reason = "step counts are far below 2^53")]
        let mean_steps = if s.iterations > 0 {
            s.steps_total as f64 / f64::from(s.iterations)
        } else {
            0.0
        };
        Summary {
            threshold_kpa: match self.mode {
                Mode::Autonomous { threshold_kpa, .. } => Some(threshold_kpa),
                Mode::Static => s.static_kpa,
            },
            threshold_reached_at: self.threshold_reached_at,
            stiffness_mean_kpa: mean,
            stiffness_variance_kpa2: variance,
            window_samples: u32::try_from(w.len()).unwrap_or(u32::MAX),
            duration_s: now.saturating_duration_since(self.start).as_secs_f64(),
            max_depth_mm: s.max_depth_mm,
            contact_z_mm: self.contact_z_mm,
            surface: self.surface.map(Box::new),
            force_samples: s.force_samples,
            ignored_samples: s.ignored_samples,
            iterations: s.iterations,
            steps_per_iteration: StepStats {
                min: s.steps_min.unwrap_or(0),
                max: s.steps_max,
                mean: mean_steps,
                histogram: s.histogram.clone(),
            },
            tolerance_reached_iterations: s.tolerance_reached,
            limited_steps: s.limited_steps,
            retract_confirmed,
            dropped_events: s.dropped_events,
        }
    }

    fn set_state(&mut self, now: Timestamp, state: State) {
        self.state = state;
        let phase = self.phase();
        self.event(Event::PhaseChanged { t: now, phase });
    }

    fn event(&mut self, e: Event) {
        if self.out.len() >= MAX_QUEUED_OUTPUTS {
            self.stats.dropped_events += 1;
            return;
        }
        self.out.push_back(Output::Event(e));
    }
}
