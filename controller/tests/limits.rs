//! Safety rules at their boundaries, each driven by hand on a small bench: the depth limit and the floor (as
//! commanded and as reported by the robot), the force limit, the contact threshold, which force samples count,
//! the robot-reply watchdog, and how a palpation iteration holds once it met its target or was refused a step.
//!
//! The bench is a tissue `F = k·d^1.5` below `surface_z_mm`, a robot that completes every move `move_ms` after it
//! is commanded (acknowledging it at once, or not at all), and a sensor that samples once per millisecond.
//! Unlike `common::run` it lets a test stop anywhere and inject one input of its choice.

use palpate_controller::{
    ArFeedback, Command, Config, Controller, DepthReference, EndReason, Event, Input,
    IterationRecord, Mode, MoveKind, Outcome, Output, Phase, Timestamp, Warning,
};

const EPS: f64 = 1e-9;

struct Bench {
    c: Controller,
    now_ms: u64,
    position: [f64; 3],
    /// `(seq, target, done at ms)` of the move in flight.
    in_flight: Option<(u32, [f64; 3], u64)>,
    move_ms: u64,
    /// Acknowledge every command at once.
    ack: bool,
    surface_z_mm: f64,
    k_n_per_mm15: f64,
    /// Stream a sample every millisecond.
    sensor_on: bool,
    outputs: Vec<(u64, Output)>,
    /// Force samples sent to the controller (with the robot and the bench's own clock).
    sent_samples: u64,
}

impl Bench {
    fn new(cfg: Config, mode: Mode) -> Self {
        Self::with_robot(cfg, mode, true, 10)
    }

    /// A bench whose robot acknowledges commands (or not) and takes `move_ms` for every move.
    fn with_robot(cfg: Config, mode: Mode, ack: bool, move_ms: u64) -> Self {
        let position = cfg.geometry.start_mm;
        let c = Controller::new(cfg, mode, Timestamp::ZERO)
            .unwrap_or_else(|e| panic!("config rejected: {e}"));
        let mut b = Self {
            c,
            now_ms: 0,
            position,
            in_flight: None,
            move_ms,
            ack,
            surface_z_mm: 0.0,
            k_n_per_mm15: 1.0,
            sensor_on: true,
            outputs: Vec::new(),
            sent_samples: 0,
        };
        b.drain();
        b
    }

    fn now(&self) -> Timestamp {
        Timestamp::from_ms(self.now_ms)
    }

    fn drain(&mut self) {
        while let Some(out) = self.c.poll() {
            match &out {
                Output::Command(Command::MoveTo { seq, target_mm, .. }) => {
                    self.in_flight = Some((*seq, *target_mm, self.now_ms + self.move_ms));
                    if self.ack {
                        let seq = *seq;
                        self.outputs.push((self.now_ms, out));
                        self.c.handle(self.now(), Input::MoveAccepted { seq });
                        continue;
                    }
                }
                Output::Command(Command::Stop) => self.in_flight = None,
                _ => {}
            }
            self.outputs.push((self.now_ms, out));
        }
    }

    fn handle(&mut self, input: Input) {
        self.c.handle(self.now(), input);
        self.drain();
    }

    fn tissue_force(&self) -> f64 {
        let d = self.surface_z_mm - self.position[2];
        if d > 0.0 {
            self.k_n_per_mm15 * d.powf(1.5)
        } else {
            0.0
        }
    }

    /// Send one force sample stamped `sample_ms`.
    fn sample_at(&mut self, sample_ms: u64, fz_n: f64) {
        self.sent_samples += 1;
        self.handle(Input::Force {
            sample_time: Timestamp::from_ms(sample_ms),
            fz_n,
        });
    }

    /// One millisecond: the robot finishes a due move, the sensor samples, deadlines are delivered.
    fn tick(&mut self) {
        self.now_ms += 1;
        if let Some((seq, target, at)) = self.in_flight
            && at <= self.now_ms
        {
            self.in_flight = None;
            self.position = target;
            self.handle(Input::MoveDone { seq });
        }
        if self.sensor_on && !self.c.is_finished() {
            let f = self.tissue_force();
            self.sample_at(self.now_ms, f);
        }
        self.c.handle_timeout(self.now());
        self.drain();
    }

    /// Tick until `done` holds or the trial finishes, at most `max_ms`.
    fn run_until(&mut self, max_ms: u64, done: impl Fn(&Self) -> bool) {
        for _ in 0..max_ms {
            if done(self) || self.c.is_finished() {
                return;
            }
            self.tick();
        }
    }

    fn run_to_end(&mut self, max_ms: u64) -> Outcome {
        self.run_until(max_ms, |_| false);
        self.outcome()
            .unwrap_or_else(|| panic!("not finished after {max_ms} ms"))
    }

    fn outcome(&self) -> Option<Outcome> {
        self.outputs.iter().find_map(|(_, o)| match o {
            Output::Finished(out) => Some(out.clone()),
            _ => None,
        })
    }

    fn ending(&self) -> Option<EndReason> {
        self.outputs.iter().find_map(|(_, o)| match o {
            Output::Event(Event::Ending { reason, .. }) => Some(reason.clone()),
            _ => None,
        })
    }

    fn events(&self) -> impl Iterator<Item = &Event> + '_ {
        self.outputs.iter().filter_map(|(_, o)| match o {
            Output::Event(e) => Some(e),
            _ => None,
        })
    }

    fn moves(&self) -> Vec<([f64; 3], MoveKind)> {
        self.outputs
            .iter()
            .filter_map(|(_, o)| match o {
                Output::Command(Command::MoveTo {
                    target_mm, kind, ..
                }) => Some((*target_mm, *kind)),
                _ => None,
            })
            .collect()
    }

    fn iterations(&self) -> Vec<IterationRecord> {
        self.events()
            .filter_map(|e| match e {
                Event::Iteration(r) => Some(r.clone()),
                _ => None,
            })
            .collect()
    }

    fn contact_z(&self) -> f64 {
        self.c
            .contact_z_mm()
            .unwrap_or_else(|| panic!("no contact yet"))
    }

    /// Run until the probe is in contact and nothing is in flight.
    fn run_to_contact(&mut self) -> f64 {
        self.run_until(5_000, |b| b.c.contact_z_mm().is_some());
        self.contact_z()
    }
}

/// Start 1 mm above a surface at z = 0, 0.25 mm approach steps. On the bench's stiff default tissue
/// (k = 1 N/mm^1.5) the first approach target inside the tissue, z = −0.25 mm, is the contact.
fn cfg() -> Config {
    let mut c = Config::default();
    c.geometry.start_mm = [0.0, 0.0, 1.0];
    c.contact.approach_step_mm = 0.25;
    c.limits.max_trial_s = 10.0;
    c.autonomous.post_threshold_window_s = 2.0;
    c
}

const CONTACT_Z: f64 = -0.25;
const AUTO: Mode = Mode::Autonomous {
    threshold_kpa: 1e6,
    surface_z_mm: None,
};

fn assert_contact_z(b: &Bench) {
    assert!(
        (b.contact_z() - CONTACT_Z).abs() < EPS,
        "contact at {} mm, the test assumes {CONTACT_Z}",
        b.contact_z()
    );
}

/// Every commanded non-retract target respects the floor and the depth limit below contact.
fn assert_nothing_commanded_beyond(b: &Bench, floor_mm: f64, depth_limit_mm: f64) {
    let cz = b.c.contact_z_mm();
    for (target, kind) in b.moves() {
        if kind == MoveKind::Retract {
            continue;
        }
        assert!(
            target[2] >= floor_mm - EPS,
            "{kind:?} to z = {} below the floor {floor_mm}",
            target[2]
        );
        if let Some(cz) = cz {
            assert!(
                cz - target[2] <= depth_limit_mm + EPS,
                "{kind:?} to depth {} beyond {depth_limit_mm}",
                cz - target[2]
            );
        }
    }
}

// ---- positions reported by the robot ---------------------------------------------------------------------

fn report(b: &mut Bench, z_mm: f64) {
    b.handle(Input::RobotState {
        position_mm: [0.0, 0.0, z_mm],
        in_motion: false,
    });
}

/// The robot's own position report is the second depth check: a robot that reports 6.6 mm below contact
/// (depth limit 6 mm, tolerance 0.5 mm), far above the floor, ends the trial with a depth-limit ending.
#[test]
fn a_robot_reporting_beyond_the_depth_limit_below_contact_ends_the_trial() {
    let mut b = Bench::new(cfg(), AUTO);
    let cz = b.run_to_contact();
    assert_contact_z(&b);
    let z = cz - 6.6;
    assert!(z > b.c.config().geometry.z_floor_mm + 1.0);
    report(&mut b, z);
    assert_eq!(b.ending(), Some(EndReason::DepthLimit { z_mm: z }));
    assert_eq!(b.c.phase(), Phase::Retracting);
}

/// Reported positions within the depth limit plus the tolerance (6.5 mm below contact here), or above contact,
/// are normal: the trial goes on.
#[test]
fn a_robot_reporting_within_the_depth_limit_and_its_tolerance_goes_on() {
    let mut b = Bench::new(cfg(), AUTO);
    let cz = b.run_to_contact();
    for depth in [0.0, -1.0, 1.0, 3.0, 6.0, 6.2, 6.4, 6.5] {
        report(&mut b, cz - depth);
        assert_eq!(b.ending(), None, "report {depth} mm below contact");
    }
    assert_ne!(b.c.phase(), Phase::Retracting);
}

/// Below the floor the same tolerance applies: 0.5 mm below the floor is within it, 0.6 mm is not (before
/// contact, so only the floor can end it).
#[test]
fn a_robot_reporting_below_the_floor_ends_the_trial_only_beyond_the_tolerance() {
    let mut b = Bench::new(cfg(), AUTO);
    let floor = b.c.config().geometry.z_floor_mm;
    assert_eq!(b.c.contact_z_mm(), None);
    for below in [0.0, 0.4, 0.5] {
        report(&mut b, floor - below);
        assert_eq!(b.ending(), None, "report {below} mm below the floor");
    }
    report(&mut b, floor - 0.6);
    assert_eq!(
        b.ending(),
        Some(EndReason::DepthLimit { z_mm: floor - 0.6 })
    );
}

// ---- force samples ---------------------------------------------------------------------------------------

/// A force sample at exactly the force limit is allowed; one above it ends the trial at once.
#[test]
fn the_force_limit_ends_the_trial_only_above_the_limit() {
    let mut b = Bench::new(cfg(), AUTO);
    let limit = b.c.config().limits.force_limit_n;
    b.run_until(30, |_| false);
    b.sample_at(b.now_ms, limit);
    assert_eq!(b.ending(), None);
    b.sample_at(b.now_ms, limit + 1e-6);
    assert_eq!(
        b.ending(),
        Some(EndReason::ForceLimit {
            force_n: limit + 1e-6
        })
    );
}

/// Waiting for contact at the first approach step: the bench stops the sensor, so only the samples the test
/// sends count.
fn at_first_approach_step() -> Bench {
    let mut b = Bench::new(cfg(), AUTO);
    b.run_until(1_000, |b| {
        b.moves().len() == 2 && b.in_flight.is_none() && b.c.phase() == Phase::Approaching
    });
    assert_eq!(b.moves()[1].1, MoveKind::Approach);
    b.sensor_on = false;
    b
}

fn contact_found(b: &Bench) -> bool {
    b.events().any(|e| matches!(e, Event::ContactFound { .. }))
}

/// End the trial with a sensor fault (sensor off) and return the summary's (accepted, ignored) sample counts.
fn sample_counts(mut b: Bench) -> (u64, u64) {
    b.sensor_on = false;
    b.handle(Input::SensorFault {
        reason: "end".into(),
    });
    let o = b.run_to_end(1_000);
    (o.summary.force_samples, o.summary.ignored_samples)
}

/// A sample stamped later than `now` is ignored: its force neither finds contact nor counts as accepted; the
/// same force stamped `now` does.
#[test]
fn a_force_sample_from_the_future_is_ignored() {
    let mut b = at_first_approach_step();
    let before = b.sent_samples;
    b.now_ms += 1;
    b.sample_at(b.now_ms + 1, 1.0);
    assert!(!contact_found(&b));
    b.sample_at(b.now_ms, 1.0);
    assert!(contact_found(&b));
    let (accepted, ignored) = sample_counts(b);
    assert_eq!((accepted, ignored), (before + 1, 1));
}

/// A sample older than the newest accepted one is ignored, whatever its force; a second sample with the same
/// stamp as the newest is not out of order and counts.
#[test]
fn a_force_sample_older_than_the_newest_is_ignored() {
    let mut b = at_first_approach_step();
    let before = b.sent_samples;
    b.now_ms += 2;
    let newest = b.now_ms;
    b.sample_at(newest, 0.0);
    b.sample_at(newest - 1, 1.0);
    b.sample_at(newest, 0.0);
    assert!(!contact_found(&b));
    let (accepted, ignored) = sample_counts(b);
    assert_eq!((accepted, ignored), (before + 2, 1));
}

/// Before any sample was accepted, a buffered sample taken more than `sensor_stale_ms` (100 ms) before `now` is
/// stale and ignored; one taken exactly 100 ms before is accepted, and being that old it ends the trial as
/// stale at the next deadline check, with its age.
#[test]
fn a_force_sample_older_than_the_staleness_bound_is_ignored() {
    let mut cfg = cfg();
    cfg.limits.sensor_stale_ms = 100.0;
    let start = Timestamp::from_ms(1_000);
    let mut c = Controller::new(cfg, AUTO, start).unwrap_or_else(|e| panic!("{e}"));
    let mut outputs: Vec<Output> = core::iter::from_fn(|| c.poll()).collect();
    let Some(Output::Command(Command::MoveTo { seq, .. })) = outputs.pop() else {
        panic!("no first move")
    };
    let now = Timestamp::from_ms(1_050);
    c.handle(now, Input::MoveDone { seq });
    for sample_ms in [949, 950] {
        c.handle(
            now,
            Input::Force {
                sample_time: Timestamp::from_ms(sample_ms),
                fz_n: 0.0,
            },
        );
    }
    c.handle_timeout(now);
    let outputs: Vec<Output> = core::iter::from_fn(|| c.poll()).collect();
    let ending = outputs.iter().find_map(|o| match o {
        Output::Event(Event::Ending { reason, .. }) => Some(reason.clone()),
        _ => None,
    });
    assert_eq!(
        ending,
        Some(EndReason::SensorStale {
            age_ms: Some(100.0)
        })
    );
    let Some(Output::Command(Command::MoveTo { seq, .. })) = outputs.last() else {
        panic!("no retract: {outputs:?}")
    };
    c.handle(Timestamp::from_ms(1_060), Input::MoveDone { seq: *seq });
    let summary = core::iter::from_fn(|| c.poll())
        .find_map(|o| match o {
            Output::Finished(o) => Some(o.summary),
            _ => None,
        })
        .unwrap_or_else(|| panic!("not finished"));
    assert_eq!((summary.force_samples, summary.ignored_samples), (1, 1));
}

/// The summary counts every accepted and every ignored sample: a streaming sensor (one sample per ms) plus a
/// known number of future-stamped samples.
#[test]
fn the_summary_counts_every_accepted_and_every_ignored_sample() {
    let mut b = Bench::new(cfg(), AUTO);
    b.run_until(200, |_| false);
    for _ in 0..7 {
        b.sample_at(b.now_ms + 10, 0.0);
    }
    b.run_until(50, |_| false);
    let sent = b.sent_samples;
    let (accepted, ignored) = sample_counts(b);
    assert_eq!(ignored, 7);
    assert_eq!(accepted, sent - 7);
    assert!(accepted >= 250);
}

// ---- contact ---------------------------------------------------------------------------------------------

/// Contact needs a fresh force *above* `contact.threshold_n`: exactly the threshold takes another approach
/// step; a little more is contact, at the confirmed approach target, reported with the descent to it.
#[test]
fn contact_needs_a_force_above_the_threshold() {
    let mut b = at_first_approach_step();
    let threshold = b.c.config().contact.threshold_n;
    b.now_ms += 1;
    b.sample_at(b.now_ms, threshold);
    assert!(!contact_found(&b));
    assert_eq!(b.moves().len(), 3, "one more approach step");
    assert_eq!(b.moves()[2].1, MoveKind::Approach);
    let (seq, target, _) = b.in_flight.unwrap_or_else(|| panic!("no step in flight"));
    b.now_ms += 10;
    b.position = target;
    b.in_flight = None;
    b.handle(Input::MoveDone { seq });
    b.now_ms += 1;
    b.sample_at(b.now_ms, threshold + 1e-6);
    assert!(contact_found(&b));
    assert!((b.contact_z() - target[2]).abs() < EPS);
    // The contact event reports the descent from the start pose to that target.
    let start_z = b.c.config().geometry.start_mm[2];
    let travelled = b.events().find_map(|e| match e {
        Event::ContactFound { travelled_mm, .. } => Some(*travelled_mm),
        _ => None,
    });
    assert!(
        travelled.is_some_and(|d| (d - (start_z - target[2])).abs() < EPS),
        "{travelled:?}"
    );
}

// ---- the robot-reply watchdog ----------------------------------------------------------------------------

/// Once the robot accepts the move in flight, only the move timeout bounds it: a move that takes 800 ms (reply
/// timeout 500 ms, move timeout 10 s) completes normally.
#[test]
fn an_accepted_move_may_take_longer_than_the_reply_timeout() {
    let mut b = Bench::with_robot(cfg(), AUTO, true, 800);
    b.run_until(2_000, |b| b.moves().len() >= 3);
    assert_eq!(b.ending(), None);
    assert_eq!(b.c.phase(), Phase::Approaching);
}

/// An acknowledgement that quotes another command does not count for the move in flight: without its own
/// acknowledgement the reply timeout ends the trial.
#[test]
fn an_acknowledgement_of_another_command_does_not_stop_the_reply_watchdog() {
    let mut b = Bench::with_robot(cfg(), AUTO, false, 800);
    let seq =
        b.c.in_flight()
            .unwrap_or_else(|| panic!("nothing in flight"));
    b.handle(Input::MoveAccepted { seq: seq + 1 });
    b.run_until(700, |b| b.ending().is_some());
    assert_eq!(b.ending(), Some(EndReason::RobotTimeout { seq }));
    assert_eq!(b.now_ms, 500);
}

// ---- seeding and the command checks ----------------------------------------------------------------------

/// A floor 0.3 mm below contact leaves room for one 0.25 mm seeding step only: the second is refused, never
/// commanded, and the trial ends with a floor ending naming the refused target.
#[test]
fn seeding_that_would_pass_the_floor_ends_the_trial_without_commanding_it() {
    let mut c = cfg();
    c.geometry.z_floor_mm = CONTACT_Z - 0.3;
    let floor = c.geometry.z_floor_mm;
    let mut b = Bench::new(c, AUTO);
    b.run_to_end(5_000);
    assert_contact_z(&b);
    assert_eq!(
        b.ending(),
        Some(EndReason::FloorReached {
            z_mm: CONTACT_Z - 0.5
        })
    );
    let seeds = b.moves().iter().filter(|m| m.1 == MoveKind::Seed).count();
    assert_eq!(seeds, 1);
    assert_nothing_commanded_beyond(&b, floor, 6.0);
}

/// The floor and the depth limit are inclusive: a floor exactly at the seeded depth (2 × 0.25 mm below
/// contact) lets the loop start and the probe work there, never deeper.
#[test]
fn the_probe_may_work_exactly_at_the_floor() {
    let mut c = cfg();
    c.geometry.z_floor_mm = CONTACT_Z - 0.5;
    c.ar.c = 0.1;
    let floor = c.geometry.z_floor_mm;
    let mut b = Bench::new(c, AUTO);
    let o = b.run_to_end(20_000);
    assert_contact_z(&b);
    assert_eq!(o.reason, EndReason::MaxDuration);
    assert!(o.summary.iterations > 10);
    assert!((o.summary.max_depth_mm - 0.5).abs() < EPS);
    assert!(b.moves().iter().any(|m| m.1 == MoveKind::Lateral));
    assert_nothing_commanded_beyond(&b, floor, 6.0);
}

/// A depth limit equal to the seeded depth (0.5 mm) is reachable: seeding ends exactly at the limit, and the
/// lateral moves while holding there are commanded.
#[test]
fn the_probe_may_work_exactly_at_the_depth_limit() {
    let mut c = cfg();
    c.limits.depth_limit_mm = 0.5;
    c.static_indentation.depth_mm = 0.5;
    c.ar.c = 0.1;
    let floor = c.geometry.z_floor_mm;
    let mut b = Bench::new(c, AUTO);
    let o = b.run_to_end(20_000);
    assert_eq!(o.reason, EndReason::MaxDuration);
    assert!((o.summary.max_depth_mm - 0.5).abs() < EPS);
    assert!(o.summary.limited_steps > 0);
    let lateral_at_limit = b
        .moves()
        .iter()
        .any(|(t, k)| *k == MoveKind::Lateral && (b.contact_z() - t[2] - 0.5).abs() < EPS);
    assert!(lateral_at_limit);
    assert_nothing_commanded_beyond(&b, floor, 0.5);
}

// ---- palpation steps -------------------------------------------------------------------------------------

/// The warnings of a run, without the contact-point fit's (an autonomous trial without a carried
/// surface has too few rest points here to fit one, and says so).
fn warnings(b: &Bench) -> Vec<Warning> {
    b.events()
        .filter_map(|e| match e {
            Event::Warning { warning, .. } => Some(warning.clone()),
            _ => None,
        })
        .filter(|w| !matches!(w, Warning::SurfaceFitFailed { .. }))
        .collect()
}

/// While palpating, a step that would pass the floor (1 mm below contact here, above the 6 mm depth limit) is
/// refused and reported as a depth-limit hold naming the refused depth; the probe stays at the floor.
#[test]
fn a_palpation_step_below_the_floor_is_refused_and_reported() {
    let mut c = cfg();
    c.geometry.z_floor_mm = CONTACT_Z - 1.0;
    // A target force (≈ 66.7 · c) the tissue never gives above the floor.
    c.ar.c = 0.1;
    let floor = c.geometry.z_floor_mm;
    let mut b = Bench::new(c, AUTO);
    let o = b.run_to_end(20_000);
    assert_contact_z(&b);
    assert_nothing_commanded_beyond(&b, floor, 6.0);
    assert!((o.summary.max_depth_mm - 1.0).abs() < EPS);
    let w = warnings(&b);
    assert!(!w.is_empty());
    for warning in &w {
        assert!(
            matches!(warning, Warning::DepthLimitHeld { requested_depth_mm, .. }
                if (requested_depth_mm - 1.25).abs() < EPS),
            "{warning:?}"
        );
    }
}

/// A refused step holds the probe for the rest of its iteration: it is reported once per iteration (and
/// counted once), not retried on every new force sample.
#[test]
fn a_refused_step_is_reported_once_and_held_for_the_rest_of_the_iteration() {
    let mut c = cfg();
    c.geometry.z_floor_mm = CONTACT_Z - 1.0;
    c.ar.c = 0.1;
    let mut b = Bench::new(c, AUTO);
    let o = b.run_to_end(20_000);
    let limited: Vec<u32> = b
        .iterations()
        .iter()
        .filter(|r| r.limited)
        .map(|r| r.iteration)
        .collect();
    assert!(limited.len() > 10, "{limited:?}");
    let mut held: Vec<u32> = warnings(&b)
        .iter()
        .filter_map(|w| match w {
            Warning::DepthLimitHeld { iteration, .. } => Some(*iteration),
            _ => None,
        })
        .collect();
    // The last iteration may have been cut short by the ending before its record.
    let all_refusals = held.len();
    held.retain(|i| limited.contains(i));
    assert_eq!(held, limited);
    // Every refusal is counted once in the summary, including one in a last, unrecorded iteration.
    assert_eq!(
        usize::try_from(o.summary.limited_steps).unwrap_or(usize::MAX),
        all_refusals
    );
}

/// The AR target falls to 0 N (predicted-force feedback, c = 0), so the probe climbs: it may step up to
/// exactly `autonomous.min_depth_mm` (0.25 mm) and no shallower; the refused step is reported.
#[test]
fn the_probe_climbs_back_to_the_minimum_depth_and_no_shallower() {
    let mut c = cfg();
    c.autonomous.min_depth_mm = 0.25;
    c.autonomous.ar_feedback = ArFeedback::Predicted;
    c.limits.max_trial_s = 20.0;
    let mut b = Bench::new(c, AUTO);
    // Soft tissue (≈ 20 kPa): the seeding forces are small, and the free-running target decays.
    b.k_n_per_mm15 = 0.071;
    b.move_ms = 30;
    let o = b.run_to_end(30_000);
    assert_eq!(o.reason, EndReason::MaxDuration);
    let cz = b.contact_z();
    let deepest_step = b
        .moves()
        .iter()
        .filter(|m| m.1 == MoveKind::Step)
        .map(|m| cz - m.0[2])
        .fold(0.0, f64::max);
    assert!(deepest_step > 0.5, "the probe went deeper first");
    for (target, kind) in b.moves() {
        if kind == MoveKind::Step {
            assert!(
                cz - target[2] >= 0.25 - EPS,
                "step to depth {}",
                cz - target[2]
            );
        }
    }
    let last = b
        .iterations()
        .pop()
        .unwrap_or_else(|| panic!("no iterations"));
    assert!((last.depth_mm - 0.25).abs() < EPS, "{last:?}");
    assert!(warnings(&b).iter().any(|w| matches!(
        w,
        Warning::MinDepthHeld { requested_depth_mm, .. } if requested_depth_mm.abs() < EPS
    )));
}

/// Once the force is within tolerance of the iteration's target, the probe holds its depth until the
/// iteration ends, even if the force then leaves the tolerance band (no lateral moves here, so any further
/// command would be a normal step).
#[test]
fn after_meeting_the_target_the_probe_holds_its_depth_until_the_iteration_ends() {
    let mut c = cfg();
    c.autonomous.lateral_while_holding = false;
    c.autonomous.lateral_range_mm = 0.0;
    c.ar.c = 0.01;
    let mut b = Bench::new(c, AUTO);
    b.run_until(5_000, |b| {
        b.c.phase() == Phase::Palpating && b.in_flight.is_none()
    });
    assert_eq!(b.c.phase(), Phase::Palpating);
    b.sensor_on = false;
    // The noise-free target of the running iteration is the model's prediction from its history.
    let target = b.c.ar().predict_mean();
    let iterations = b.iterations().len();
    let commands = b.moves().len();
    b.now_ms += 1;
    b.sample_at(b.now_ms, target);
    assert_eq!(b.moves().len(), commands, "within tolerance: no step");
    for (i, f) in [target + 0.5, target - 0.5, target + 1.0]
        .into_iter()
        .enumerate()
    {
        b.now_ms += 1;
        b.sample_at(b.now_ms, f);
        assert_eq!(b.moves().len(), commands, "sample {i}: the probe holds");
    }
    assert_eq!(b.iterations().len(), iterations, "still the same iteration");
}

/// Below the target force the probe steps one step deeper; above it, one step shallower.
#[test]
fn the_probe_steps_toward_the_target_force() {
    let mut c = cfg();
    c.autonomous.lateral_while_holding = false;
    c.autonomous.lateral_range_mm = 0.0;
    c.ar.c = 0.01;
    for (offset, want_dz) in [(-0.5, -0.25), (0.5, 0.25)] {
        let mut b = Bench::new(c.clone(), AUTO);
        b.run_until(5_000, |b| {
            b.c.phase() == Phase::Palpating && b.in_flight.is_none()
        });
        b.sensor_on = false;
        let target = b.c.ar().predict_mean();
        let z_before = b.position[2];
        b.now_ms += 1;
        b.sample_at(b.now_ms, (target + offset).max(0.0));
        let (t, kind) = *b.moves().last().unwrap_or_else(|| panic!("no moves"));
        assert_eq!(kind, MoveKind::Step, "offset {offset}");
        assert!(
            (t[2] - z_before - want_dz).abs() < EPS,
            "offset {offset}: {t:?}"
        );
    }
}

// ---- static indentation ----------------------------------------------------------------------------------

fn static_result(b: &Bench) -> (f64, f64, Option<f64>, u32) {
    b.events()
        .find_map(|e| match e {
            Event::StaticResult {
                depth_mm,
                force_n,
                stiffness_kpa,
                samples,
                ..
            } => Some((*depth_mm, *force_n, *stiffness_kpa, *samples)),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no static result"))
}

/// Static indentation to exactly the depth limit (6 mm) is allowed and completes at that depth. Without
/// a surface estimate (the fit is switched off here by demanding more points than a trial has) the
/// limit is measured from the detected contact.
#[test]
fn static_indentation_may_reach_exactly_the_depth_limit() {
    let mut c = cfg();
    c.static_indentation.depth_mm = 6.0;
    c.limits.depth_limit_mm = 6.0;
    c.surface_fit.min_points = 10_000;
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.05;
    let o = b.run_to_end(20_000);
    assert_eq!(o.reason, EndReason::StaticComplete);
    assert!((o.summary.max_depth_mm - 6.0).abs() < EPS);
    let (depth, ..) = static_result(&b);
    assert!((depth - 6.0).abs() < EPS);
}

/// A static indentation whose next step would pass the floor ends with a floor ending before commanding it.
#[test]
fn static_indentation_that_would_pass_the_floor_ends_without_commanding_it() {
    let mut c = cfg();
    c.geometry.z_floor_mm = CONTACT_Z - 2.1;
    let floor = c.geometry.z_floor_mm;
    let mut b = Bench::new(c, Mode::Static);
    b.run_to_end(20_000);
    assert_contact_z(&b);
    assert_eq!(
        b.ending(),
        Some(EndReason::FloorReached {
            z_mm: CONTACT_Z - 2.25
        })
    );
    assert_nothing_commanded_beyond(&b, floor, 6.0);
}

/// The floor is inclusive for static indentation too: a floor exactly at the static depth lets it complete.
#[test]
fn static_indentation_may_reach_exactly_the_floor() {
    let mut c = cfg();
    c.geometry.z_floor_mm = CONTACT_Z - 5.0;
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.4;
    let o = b.run_to_end(20_000);
    assert_contact_z(&b);
    assert_eq!(o.reason, EndReason::StaticComplete);
}

/// The static result is the mean force over the measuring window at the static depth below contact, and its
/// stiffness is the configured formula applied to that force and depth.
#[test]
fn the_static_result_averages_the_measuring_window_at_the_static_depth() {
    let mut c = cfg();
    c.static_indentation.measure_ms = 200.0;
    c.static_indentation.settle_ms = 300.0;
    let st = c.stiffness.clone();
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.4;
    let o = b.run_to_end(20_000);
    assert_contact_z(&b);
    assert_eq!(o.reason, EndReason::StaticComplete);
    let (depth, force, kpa, samples) = static_result(&b);
    // Contact was detected 0.25 mm into the tissue; the depth is measured from the fitted surface,
    // which on this noise-free Hertzian tissue is the true one: the probe rests 5 mm in.
    assert!((depth - 5.0).abs() < 1e-6, "{depth}");
    // F = 0.4 · 5^1.5.
    let want = 0.4 * 5.0f64.powf(1.5);
    assert!((force - want).abs() < 1e-6, "{force} vs {want}");
    assert!((199..=201).contains(&samples), "{samples}");
    let want_kpa = st
        .formula
        .modulus_kpa(want, 5.0, st.indenter_radius_mm, st.poisson);
    assert!(
        kpa.zip(want_kpa).is_some_and(|(a, w)| (a - w).abs() < 1e-3),
        "{kpa:?} vs {want_kpa:?}"
    );
    assert_eq!(o.summary.threshold_kpa, kpa);
}

/// The literal reading, `stiffness.depth_reference = "detected"`, measures the static depth from
/// the detected contact: 5 mm, and the stiffness of the same force reads higher.
#[test]
fn the_detected_depth_reference_measures_from_the_detected_contact() {
    let mut c = cfg();
    c.stiffness.depth_reference = DepthReference::Detected;
    let st = c.stiffness.clone();
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.4;
    let o = b.run_to_end(20_000);
    assert_eq!(o.reason, EndReason::StaticComplete);
    let (depth, force, kpa, _) = static_result(&b);
    assert!((depth - 5.0).abs() < EPS, "{depth}");
    let want_kpa = st
        .formula
        .modulus_kpa(force, 5.0, st.indenter_radius_mm, st.poisson);
    assert_eq!(kpa, want_kpa);
    // The estimate is still made and reported (the depth limit uses it either way).
    assert!(
        o.summary
            .surface
            .is_some_and(|s| (s.z_mm - 0.0).abs() < 1e-6)
    );
}

/// A fitted surface above the detected contact makes the depth limit shallower. With the literal
/// depth reference, a 6 mm static indentation (from the detected contact, here 0.75 mm into the soft
/// tissue) stops at the last step within 6 mm of the estimated surface, and nothing is commanded
/// deeper than that.
#[test]
fn a_surface_estimate_above_the_contact_makes_the_depth_limit_shallower() {
    let mut c = cfg();
    c.static_indentation.depth_mm = 6.0;
    c.limits.depth_limit_mm = 6.0;
    c.stiffness.depth_reference = DepthReference::Detected;
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.05;
    let o = b.run_to_end(20_000);
    let surface = *o.summary.surface.expect("an estimate");
    assert!((surface.z_mm - 0.0).abs() < 1e-6, "{surface:?}");
    let contact_z = o.summary.contact_z_mm.expect("contact");
    assert!((contact_z - -0.75).abs() < EPS, "{contact_z}");
    // 0.75 + 5.25 = 6 mm below the surface: the step to 5.5 mm below the contact is refused.
    assert!(
        (o.summary.max_depth_mm - 5.25).abs() < EPS,
        "{}",
        o.summary.max_depth_mm
    );
    assert_eq!(
        o.reason,
        EndReason::FloorReached {
            z_mm: contact_z - 5.5
        }
    );
    assert_nothing_commanded_beyond(&b, surface.z_mm - 6.0 - EPS, 6.0);
}

/// With the default depth reference the same 6 mm static indentation is 6 mm below the fitted
/// surface: it lands exactly on the limit and completes.
#[test]
fn a_static_indentation_to_the_limit_below_the_fitted_surface_completes() {
    let mut c = cfg();
    c.static_indentation.depth_mm = 6.0;
    c.limits.depth_limit_mm = 6.0;
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.05;
    let o = b.run_to_end(20_000);
    assert_eq!(o.reason, EndReason::StaticComplete);
    let surface = *o.summary.surface.expect("an estimate");
    let (depth, ..) = static_result(&b);
    assert!((depth - 6.0).abs() < 1e-6, "{depth}");
    assert!((o.summary.max_depth_mm - 5.25).abs() < 1e-6);
    assert_nothing_commanded_beyond(&b, surface.z_mm - 6.0 - 1e-6, 6.0);
}

/// Holding commands only real lateral moves: with `lateral_while_holding` off, or no lateral range, or no
/// lateral frequency, a probe that met its target commands nothing until the iteration ends.
#[test]
fn holding_without_lateral_motion_commands_nothing() {
    for (while_holding, range_mm, frequency_hz) in [
        (false, 2.0, 1.8),
        (false, 0.0, 1.8),
        (true, 0.0, 1.8),
        (true, 2.0, 0.0),
    ] {
        let mut c = cfg();
        c.autonomous.lateral_while_holding = while_holding;
        c.autonomous.lateral_range_mm = range_mm;
        c.autonomous.lateral_frequency_hz = frequency_hz;
        c.ar.c = 0.01;
        let mut b = Bench::new(c, AUTO);
        b.run_until(5_000, |b| {
            b.c.phase() == Phase::Palpating && b.in_flight.is_none()
        });
        b.sensor_on = false;
        let target = b.c.ar().predict_mean();
        let commands = b.moves().len();
        b.now_ms += 1;
        b.sample_at(b.now_ms, target);
        assert_eq!(
            b.moves().len(),
            commands,
            "holding {while_holding}, range {range_mm}, frequency {frequency_hz}"
        );
    }
}

/// The normal and lateral positions follow the configured sinusoid: every step and lateral move goes to the
/// start pose plus `amplitude · sin(2π f t)` along the lateral axis, t from the start of the loop.
#[test]
fn lateral_moves_follow_the_sinusoid_from_the_start_of_the_loop() {
    let c = cfg();
    let amp = c.autonomous.lateral_amplitude_mm();
    let f_hz = c.autonomous.lateral_frequency_hz;
    let start_x = c.geometry.start_mm[0];
    let mut b = Bench::new(c, AUTO);
    b.k_n_per_mm15 = 0.071;
    b.move_ms = 30;
    b.run_to_end(20_000);
    let loop_start_ms = b
        .outputs
        .iter()
        .find_map(|(t, o)| {
            matches!(
                o,
                Output::Event(Event::PhaseChanged {
                    phase: Phase::Palpating,
                    ..
                })
            )
            .then_some(*t)
        })
        .unwrap_or_else(|| panic!("the loop never started"));
    let mut checked = 0;
    for (t_ms, o) in &b.outputs {
        if let Output::Command(Command::MoveTo {
            target_mm,
            kind: MoveKind::Step | MoveKind::Lateral,
            ..
        }) = o
        {
            #[allow(clippy::cast_precision_loss, reason = "small millisecond counts")]
            let t_s = (t_ms - loop_start_ms) as f64 / 1e3;
            let want = start_x + amp * (core::f64::consts::TAU * f_hz * t_s).sin();
            assert!(
                (target_mm[0] - want).abs() < 1e-9,
                "at {t_ms} ms: {target_mm:?}, want x = {want}"
            );
            checked += 1;
        }
    }
    assert!(checked > 50, "{checked}");
}

/// Each iteration record counts the normal steps and the lateral moves commanded during that iteration.
#[test]
fn iteration_records_count_the_moves_of_their_iteration() {
    let mut b = Bench::new(cfg(), AUTO);
    b.k_n_per_mm15 = 0.071;
    b.move_ms = 30;
    b.run_to_end(20_000);
    let mut counts = Vec::new();
    let (mut steps, mut lateral, mut in_loop) = (0u32, 0u32, false);
    for (_, o) in &b.outputs {
        match o {
            Output::Event(Event::PhaseChanged {
                phase: Phase::Palpating,
                ..
            }) => in_loop = true,
            Output::Event(Event::Iteration(r)) => {
                counts.push((r.steps_in_iteration, r.lateral_moves));
                assert_eq!(
                    (r.steps_in_iteration, r.lateral_moves),
                    (steps, lateral),
                    "iteration {}",
                    r.iteration
                );
                (steps, lateral) = (0, 0);
            }
            Output::Command(Command::MoveTo { kind, .. }) if in_loop => match kind {
                MoveKind::Step => steps += 1,
                MoveKind::Lateral => lateral += 1,
                _ => {}
            },
            _ => {}
        }
    }
    assert!(counts.len() > 10);
    assert!(
        counts.iter().any(|c| c.0 > 0) && counts.iter().any(|c| c.1 > 0),
        "{counts:?}"
    );
}

/// A measuring window without a single sample gives no measurement: the trial ends as stale, with the age of
/// the newest sample (here the sensor goes quiet just before measuring starts, and the window, 50 ms, is
/// shorter than the staleness bound, 100 ms).
#[test]
fn a_measuring_window_without_samples_ends_the_trial_as_stale() {
    let mut c = cfg();
    c.static_indentation.measure_ms = 50.0;
    c.limits.sensor_stale_ms = 100.0;
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.4;
    b.run_until(20_000, |b| b.c.phase() == Phase::StaticSettling);
    assert_eq!(b.c.phase(), Phase::StaticSettling);
    // The last sample is taken 1 ms before the settle hold (1000 ms) ends and measuring starts.
    let settle_end_ms = b.now_ms + 1_000;
    b.run_until(2_000, |b| b.now_ms + 1 == settle_end_ms);
    b.sensor_on = false;
    let last_sample_ms = b.now_ms;
    b.run_until(10, |b| b.c.phase() == Phase::StaticMeasuring);
    assert_eq!(b.c.phase(), Phase::StaticMeasuring);
    b.run_until(200, |b| b.ending().is_some());
    let Some(EndReason::SensorStale { age_ms: Some(age) }) = b.ending() else {
        panic!("{:?}", b.ending())
    };
    #[allow(clippy::cast_precision_loss, reason = "small millisecond counts")]
    let want = (b.now_ms - last_sample_ms) as f64;
    assert!((age - want).abs() < 1e-9, "age {age}, want {want}");
    assert!(age < 100.0);
    assert!(!b.events().any(|e| matches!(e, Event::StaticResult { .. })));
}

/// Every ending retracts straight up from the last commanded position by `geometry.retract_height_mm`, and at
/// least to the start height (1 mm here): `max(start z, last z + height)`.
#[test]
fn the_retract_goes_straight_up_by_the_retract_height_and_at_least_to_the_start() {
    for (retract_height_mm, above_start) in [(10.0, true), (0.5, false)] {
        let mut c = cfg();
        c.geometry.retract_height_mm = retract_height_mm;
        let start_z = c.geometry.start_mm[2];
        let mut b = Bench::new(c, AUTO);
        b.run_until(5_000, |b| b.c.phase() == Phase::Palpating);
        let (last, _) = *b.moves().last().unwrap_or_else(|| panic!("no moves"));
        assert!(last[2] < CONTACT_Z + EPS, "in the tissue: {last:?}");
        b.handle(Input::SensorFault {
            reason: "end".into(),
        });
        let (target, kind) = *b.moves().last().unwrap_or_else(|| panic!("no moves"));
        assert_eq!(kind, MoveKind::Retract);
        assert_eq!((target[0], target[1]), (last[0], last[1]), "straight up");
        let want_z = if above_start {
            last[2] + retract_height_mm
        } else {
            start_z
        };
        assert_eq!(last[2] + retract_height_mm > start_z, above_start);
        assert!(
            (target[2] - want_z).abs() < EPS,
            "height {retract_height_mm}: {target:?}, want z = {want_z}"
        );
    }
}

/// Each seeding step is recorded with the depth it completed below contact (one step more each) and the
/// force measured there, which the AR history then starts from.
#[test]
fn seed_events_report_the_depth_and_force_of_each_seeding_step() {
    let c = cfg();
    let step = c.autonomous.step_mm;
    let mut b = Bench::new(c, AUTO);
    let k = b.k_n_per_mm15;
    b.run_until(5_000, |b| b.c.phase() == Phase::Palpating);
    assert_contact_z(&b);
    let seeds: Vec<(u32, f64, f64)> = b
        .events()
        .filter_map(|e| match e {
            Event::Seed {
                index,
                depth_mm,
                force_n,
                ..
            } => Some((*index, *depth_mm, *force_n)),
            _ => None,
        })
        .collect();
    assert_eq!(seeds.len(), 2, "{seeds:?}");
    for (i, (index, depth_mm, force_n)) in seeds.iter().enumerate() {
        let want_depth = step * f64::from(*index + 1);
        assert_eq!(usize::try_from(*index).unwrap_or(usize::MAX), i);
        assert!((depth_mm - want_depth).abs() < EPS, "{seeds:?}");
        // The tissue surface is 0.25 mm above the contact point.
        let want_force = k * (want_depth - CONTACT_Z).powf(1.5);
        assert!((force_n - want_force).abs() < 1e-9, "{seeds:?}");
    }
    let history: Vec<f64> = b.c.ar().history().collect();
    assert!((history[0] - seeds[1].2).abs() < 1e-12 && (history[1] - seeds[0].2).abs() < 1e-12);
}

/// The controller acts on an input at once, through as many phases as that input completes: the sample that
/// finds contact in a static trial also commands the first static step, before any further input.
#[test]
fn the_sample_that_finds_contact_also_commands_the_first_static_step() {
    let mut b = Bench::new(cfg(), Mode::Static);
    b.run_until(1_000, |b| {
        b.moves().len() == 2 && b.in_flight.is_none() && b.c.phase() == Phase::Approaching
    });
    b.sensor_on = false;
    b.now_ms += 1;
    b.sample_at(b.now_ms, 1.0);
    assert!(contact_found(&b));
    assert_eq!(b.c.phase(), Phase::StaticIndenting);
    let (target, kind) = *b.moves().last().unwrap_or_else(|| panic!("no moves"));
    assert_eq!(kind, MoveKind::StaticStep);
    let step = b.c.config().static_indentation.step_mm;
    assert!((b.contact_z() - target[2] - step).abs() < EPS, "{target:?}");
}

/// Static indentation descends in steps of `static_indentation.step_mm` below contact; the last step is
/// shortened to land exactly on the static depth (0.3 mm steps to 5 mm: 16 × 0.3 mm, then 0.2 mm).
#[test]
fn static_indentation_steps_by_the_static_step_and_lands_on_the_depth() {
    let mut c = cfg();
    c.static_indentation.step_mm = 0.3;
    let mut b = Bench::new(c, Mode::Static);
    b.k_n_per_mm15 = 0.4;
    let o = b.run_to_end(20_000);
    assert_eq!(o.reason, EndReason::StaticComplete);
    let cz = b.contact_z();
    let surface_z = o.summary.surface.as_ref().expect("an estimate").z_mm;
    // The depth is measured from the fitted surface, here 0.25 mm above the detected contact.
    let target = 5.0 - (surface_z - cz);
    assert!((target - 4.75).abs() < 1e-6, "{target}");
    let depths: Vec<f64> = b
        .moves()
        .iter()
        .filter(|m| m.1 == MoveKind::StaticStep)
        .map(|m| cz - m.0[2])
        .collect();
    assert_eq!(depths.len(), 16, "{depths:?}");
    for (i, d) in depths.iter().enumerate().take(15) {
        #[allow(clippy::cast_precision_loss, reason = "small index")]
        let want = 0.3 * (i + 1) as f64;
        assert!((d - want).abs() < 1e-9, "step {i}: {depths:?}");
    }
    assert!((depths[15] - target).abs() < EPS, "{depths:?}");
}
