//! Shared test helpers: a tiny deterministic virtual-time world (tissue F = k·d^1.5, a robot that completes each
//! move after a delay, a sampled force sensor with injectable faults) and trace checks.

#![allow(
    dead_code,
    reason = "each test binary uses a different subset of the helpers"
)]
#![allow(unreachable_pub, reason = "test helper module, not a public API")]

use palpate_controller::{
    Command, Config, Controller, Event, Input, Mode, MoveKind, Output, Timestamp,
};

/// What happens to one force sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SampleFault {
    /// Delivered as measured.
    None,
    /// Replaced by NaN.
    Nan,
    /// Replaced by +inf.
    PosInf,
    /// Replaced by −inf.
    NegInf,
    /// Replaced by a huge value.
    Huge,
    /// Replaced by a negative value.
    Negative(f64),
    /// Not delivered.
    Drop,
    /// Delivered this many ms late.
    Late(u64),
    /// Added to the true force.
    Offset(f64),
}

/// The virtual world's parameters.
#[derive(Debug, Clone)]
pub struct World {
    /// Surface height (mm).
    pub surface_z_mm: f64,
    /// Tissue law F = k·d^1.5 (N, mm).
    pub k_n_per_mm15: f64,
    /// Delay from command to done, cycled per move (ms); empty means 10 ms.
    pub move_delays_ms: Vec<u64>,
    /// Send MoveAccepted right away.
    pub ack: bool,
    /// Sensor period (ms).
    pub sensor_period_ms: u64,
    /// Delivery latency of each sample (ms).
    pub sensor_latency_ms: u64,
    /// Per-sample faults, cycled; empty means none.
    pub faults: Vec<SampleFault>,
    /// Safety bound on simulation steps.
    pub max_steps: usize,
}

impl Default for World {
    fn default() -> Self {
        Self {
            surface_z_mm: 0.0,
            k_n_per_mm15: 0.1,
            move_delays_ms: vec![10],
            ack: true,
            sensor_period_ms: 1,
            sensor_latency_ms: 0,
            faults: Vec::new(),
            max_steps: 5_000_000,
        }
    }
}

/// Everything that happened, in order.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// `(now, output)` for every polled output.
    pub outputs: Vec<(Timestamp, Output)>,
    /// Contract violations seen by the world (e.g. a MoveTo while another is in flight).
    pub violations: Vec<String>,
    /// Whether `Finished` was seen.
    pub finished: bool,
}

impl Trace {
    /// All MoveTo commands with their time.
    pub fn moves(&self) -> Vec<(Timestamp, [f64; 3], MoveKind)> {
        self.outputs
            .iter()
            .filter_map(|(t, o)| match o {
                Output::Command(Command::MoveTo {
                    target_mm, kind, ..
                }) => Some((*t, *target_mm, *kind)),
                _ => None,
            })
            .collect()
    }

    /// All events.
    pub fn events(&self) -> Vec<(Timestamp, Event)> {
        self.outputs
            .iter()
            .filter_map(|(t, o)| match o {
                Output::Event(e) => Some((*t, e.clone())),
                _ => None,
            })
            .collect()
    }

    /// The outcome.
    pub fn outcome(&self) -> Option<palpate_controller::Outcome> {
        self.outputs.iter().find_map(|(_, o)| match o {
            Output::Finished(out) => Some(out.clone()),
            _ => None,
        })
    }
}

fn force_at(world: &World, z_mm: f64) -> f64 {
    let d = world.surface_z_mm - z_mm;
    if d > 0.0 {
        world.k_n_per_mm15 * d.powf(1.5)
    } else {
        0.0
    }
}

/// Run one trial in virtual time from t = 0.
pub fn run(config: Config, mode: Mode, world: &World) -> Trace {
    let mut trace = Trace::default();
    let mut c = match Controller::new(config.clone(), mode, Timestamp::ZERO) {
        Ok(c) => c,
        Err(e) => {
            trace.violations.push(format!("config rejected: {e}"));
            return trace;
        }
    };
    let ms = |v: u64| Timestamp::from_ms(v);
    let mut now = Timestamp::ZERO;
    let mut position = config.geometry.start_mm;
    // (done_at, seq, target)
    let mut pending: Option<(Timestamp, u32, [f64; 3])> = None;
    let mut acks: Vec<u32> = Vec::new();
    let mut move_count = 0usize;
    let mut sample_index: u64 = 0;
    // Samples taken but not yet delivered: (deliver_at, sample_time, value).
    let mut in_transit: Vec<(Timestamp, Timestamp, f64)> = Vec::new();
    let period = world.sensor_period_ms.max(1);

    let drain = |c: &mut Controller,
                 now: Timestamp,
                 trace: &mut Trace,
                 pending: &mut Option<(Timestamp, u32, [f64; 3])>,
                 acks: &mut Vec<u32>,
                 move_count: &mut usize| {
        let mut stopped = false;
        while let Some(out) = c.poll() {
            match &out {
                Output::Command(Command::MoveTo { seq, target_mm, .. }) => {
                    if pending.is_some() && !stopped {
                        trace.violations.push(format!(
                            "MoveTo {seq} at {now:?} while another move is in flight"
                        ));
                    }
                    let delays = &world.move_delays_ms;
                    let d = if delays.is_empty() {
                        10
                    } else {
                        delays[*move_count % delays.len()]
                    };
                    *move_count += 1;
                    *pending = Some((
                        now.saturating_add(core::time::Duration::from_millis(d)),
                        *seq,
                        *target_mm,
                    ));
                    if world.ack {
                        acks.push(*seq);
                    }
                }
                Output::Command(Command::Stop) => {
                    *pending = None;
                    stopped = true;
                }
                Output::Finished(_) => trace.finished = true,
                _ => {}
            }
            if trace.finished && !matches!(out, Output::Finished(_)) {
                trace
                    .violations
                    .push(format!("output after Finished: {out:?}"));
            }
            trace.outputs.push((now, out));
        }
    };

    drain(
        &mut c,
        now,
        &mut trace,
        &mut pending,
        &mut acks,
        &mut move_count,
    );
    for _ in 0..world.max_steps {
        if trace.finished {
            break;
        }
        // Acks are delivered at once.
        for seq in std::mem::take(&mut acks) {
            c.handle(now, Input::MoveAccepted { seq });
            drain(
                &mut c,
                now,
                &mut trace,
                &mut pending,
                &mut acks,
                &mut move_count,
            );
        }
        let next_sample = ms(sample_index * period);
        let next_delivery = in_transit.iter().map(|s| s.0).min();
        let mut next = next_sample;
        for t in [next_delivery, pending.map(|p| p.0), c.poll_timeout()]
            .into_iter()
            .flatten()
        {
            next = next.min(t);
        }
        now = next.max(now);
        // Robot completes.
        if let Some((at, seq, target)) = pending
            && at <= now
        {
            position = target;
            pending = None;
            c.handle(now, Input::MoveDone { seq });
            drain(
                &mut c,
                now,
                &mut trace,
                &mut pending,
                &mut acks,
                &mut move_count,
            );
            continue;
        }
        // Sensor takes a sample.
        if next_sample <= now {
            let fault = if world.faults.is_empty() {
                SampleFault::None
            } else {
                world.faults[usize::try_from(sample_index).unwrap_or(0) % world.faults.len()]
            };
            let f = force_at(world, position[2]);
            let lat = world.sensor_latency_ms;
            let (value, extra) = match fault {
                SampleFault::None => (Some(f), 0),
                SampleFault::Nan => (Some(f64::NAN), 0),
                SampleFault::PosInf => (Some(f64::INFINITY), 0),
                SampleFault::NegInf => (Some(f64::NEG_INFINITY), 0),
                SampleFault::Huge => (Some(1e30), 0),
                SampleFault::Negative(v) => (Some(-v.abs()), 0),
                SampleFault::Drop => (None, 0),
                SampleFault::Late(l) => (Some(f), l),
                SampleFault::Offset(o) => (Some(f + o), 0),
            };
            if let Some(v) = value {
                in_transit.push((ms(sample_index * period + lat + extra), next_sample, v));
            }
            sample_index += 1;
        }
        // Deliver due samples in delivery order.
        in_transit.sort_by_key(|s| (s.0, s.1));
        while let Some(&(deliver_at, sample_time, v)) = in_transit.first() {
            if deliver_at > now {
                break;
            }
            in_transit.remove(0);
            c.handle(
                now,
                Input::Force {
                    sample_time,
                    fz_n: v,
                },
            );
            drain(
                &mut c,
                now,
                &mut trace,
                &mut pending,
                &mut acks,
                &mut move_count,
            );
        }
        if c.poll_timeout().is_some_and(|t| t <= now) {
            c.handle_timeout(now);
            drain(
                &mut c,
                now,
                &mut trace,
                &mut pending,
                &mut acks,
                &mut move_count,
            );
        }
    }
    if !trace.finished {
        trace
            .violations
            .push("trial did not finish within max_steps".to_string());
    }
    trace
}

/// Check the controller's safety and protocol properties (docs/controller.md §8) on one trace. Returns the
/// first violation.
pub fn check_trace(cfg: &Config, mode: Mode, trace: &Trace) -> Result<(), String> {
    const EPS: f64 = 1e-9;
    if let Some(v) = trace.violations.first() {
        return Err(v.clone());
    }
    if !trace.finished {
        return Err("not finished".into());
    }
    let axis = cfg.geometry.lateral_axis.index();
    let other = 1 - axis;
    let start = cfg.geometry.start_mm;
    let amp = cfg.autonomous.lateral_amplitude_mm();
    let mut contact_z: Option<f64> = None;
    let mut surface_z: Option<f64> = None;
    let mut prev_z: Option<f64> = None;
    let mut seeds_cmd = 0usize;
    let mut seeds_evt = 0usize;
    let mut loop_started = false;
    let mut ending_at: Option<Timestamp> = None;
    let mut threshold_at: Option<Timestamp> = None;
    let mut last_command: Option<Command> = None;
    let order = cfg.ar.a.len() - 1;
    for (t, out) in &trace.outputs {
        match out {
            Output::Event(Event::ContactFound { z_mm, .. }) => contact_z = Some(*z_mm),
            Output::Event(Event::SurfaceEstimated { estimate, .. }) => {
                if contact_z != Some(estimate.detected_z_mm) {
                    return Err(format!(
                        "surface estimate for detected contact {} but contact was {contact_z:?}",
                        estimate.detected_z_mm
                    ));
                }
                surface_z = Some(estimate.z_mm);
            }
            Output::Event(Event::Seed { .. }) => {
                if loop_started {
                    return Err("seed after the loop started".into());
                }
                seeds_evt += 1;
            }
            Output::Event(Event::Iteration(_)) => {
                if seeds_evt != order || seeds_cmd != order {
                    return Err(format!(
                        "loop after {seeds_evt} seed events / {seeds_cmd} seed moves, want {order}"
                    ));
                }
                loop_started = true;
            }
            Output::Event(Event::ThresholdReached { t, .. }) => {
                threshold_at.get_or_insert(*t);
            }
            Output::Event(Event::Ending { t, .. }) => {
                if ending_at.is_some() {
                    return Err("two endings".into());
                }
                ending_at = Some(*t);
            }
            Output::Command(cmd) => {
                if let Command::MoveTo {
                    target_mm, kind, ..
                } = cmd
                {
                    let z = target_mm[2];
                    if target_mm.iter().any(|v| !v.is_finite()) {
                        return Err(format!("non-finite target {target_mm:?}"));
                    }
                    if *kind != MoveKind::Retract {
                        if z < cfg.geometry.z_floor_mm - EPS {
                            return Err(format!(
                                "{kind:?} to z = {z} below the floor {}",
                                cfg.geometry.z_floor_mm
                            ));
                        }
                        // The limit is measured from the higher of the detected contact and the
                        // surface estimate: a fit never lets the probe deeper.
                        if let Some(cz) = contact_z {
                            let reference = surface_z.map_or(cz, |s| s.max(cz));
                            if reference - z > cfg.limits.depth_limit_mm + EPS {
                                return Err(format!(
                                    "{kind:?} to {} below the limit reference {reference} (contact {cz}, surface {surface_z:?}): beyond the limit",
                                    reference - z
                                ));
                            }
                        }
                    } else if ending_at.is_none() {
                        return Err("retract without an ending".into());
                    }
                    match kind {
                        MoveKind::Seed | MoveKind::Step | MoveKind::Lateral => {
                            if matches!(kind, MoveKind::Seed) {
                                seeds_cmd += 1;
                                if seeds_cmd > order || loop_started {
                                    return Err("extra seed move".into());
                                }
                            } else if seeds_cmd != order {
                                return Err(format!("{kind:?} after {seeds_cmd} seeds"));
                            }
                            let dz = prev_z.map_or(f64::NAN, |p| z - p);
                            let want = if *kind == MoveKind::Lateral {
                                0.0
                            } else {
                                cfg.autonomous.step_mm
                            };
                            if (dz.abs() - want).abs() > EPS {
                                return Err(format!("{kind:?} normal step {dz}, want ±{want}"));
                            }
                            if *kind == MoveKind::Seed && dz > 0.0 {
                                return Err("seed step upward".into());
                            }
                            let lat = target_mm[axis] - start[axis];
                            if lat.abs() > amp + EPS || (*kind == MoveKind::Seed && lat != 0.0) {
                                return Err(format!("lateral offset {lat} outside ±{amp}"));
                            }
                            if (target_mm[other] - start[other]).abs() > EPS {
                                return Err("off-axis lateral motion".into());
                            }
                        }
                        _ => {}
                    }
                    prev_z = Some(z);
                }
                last_command = Some(cmd.clone());
            }
            Output::Finished(_) => {
                if !matches!(
                    last_command,
                    Some(Command::MoveTo {
                        kind: MoveKind::Retract,
                        ..
                    })
                ) {
                    return Err(format!(
                        "finish not preceded by a retract: {last_command:?}"
                    ));
                }
                let Some(end) = ending_at else {
                    return Err("finish without an ending".into());
                };
                let max = Timestamp::from_secs_f64(cfg.limits.max_trial_s);
                if end > max {
                    return Err(format!("ended at {end:?} after the max duration {max:?}"));
                }
                if let (Some(th), Mode::Autonomous { .. }) = (threshold_at, mode) {
                    let bound = th
                        .saturating_add(core::time::Duration::from_secs_f64(
                            cfg.autonomous.post_threshold_window_s,
                        ))
                        .saturating_add(core::time::Duration::from_secs_f64(
                            cfg.autonomous.iteration_ms / 1e3,
                        ))
                        .saturating_add(core::time::Duration::from_nanos(2));
                    if end > bound {
                        return Err(format!(
                            "ended at {end:?}, later than threshold {th:?} + window + one iteration"
                        ));
                    }
                }
                let _ = t;
            }
            _ => {}
        }
    }
    Ok(())
}

/// Proptest case count: at least 1000, more if `PROPTEST_CASES` says so.
pub fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
        .max(1000)
}
