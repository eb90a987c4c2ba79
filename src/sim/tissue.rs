//! The force source of the emulated Net F/T box in the world: the tissue phantom under the probe,
//! seen through the sensor mounting.

use std::time::Duration;

use mock_hw::netft::ForceSource;
use mock_hw::phantom::{ContactWrench, Phantom, ProbePosition};

use adapters::fanuc::wire::Pose;

use crate::host::frames::{OrientedMounting, SensorMounting, Wpr, Wrench, position_of};

/// Where the probe is, as the world last saw it (the robot model's true tool pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbePose {
    /// Tip position, user frame, millimetres.
    pub tip_mm: [f64; 3],
    /// Tool orientation.
    pub wpr: Wpr,
}

impl From<&Pose> for ProbePose {
    /// The robot's TCP (the indenter's lowest point) and tool orientation.
    fn from(pose: &Pose) -> Self {
        let (tip_mm, wpr) = position_of(pose);
        Self { tip_mm, wpr }
    }
}

/// The phantom, placed in the user frame, plus the sensor's gauge offset and injected extra force.
#[derive(Debug)]
pub struct TissueSource {
    phantom: Phantom,
    /// The mounting at the probe's orientation (rotation cached; the tool turns rarely).
    frame: OrientedMounting,
    /// Phantom origin (the preset's nodule site) in the user frame, millimetres.
    origin_xy_mm: [f64; 2],
    /// The undeformed surface, user-frame z, millimetres.
    surface_z_mm: f64,
    probe: ProbePose,
    gauge_offset: Wrench,
    extra_force_from: Option<(Duration, [f64; 3])>,
    last_contact: ContactWrench,
    true_max_depth_mm: f64,
}

impl TissueSource {
    /// A source for `phantom` whose surface is at `surface_z_mm` and origin at `origin_xy_mm`.
    pub fn new(
        phantom: Phantom,
        mounting: SensorMounting,
        origin_xy_mm: [f64; 2],
        surface_z_mm: f64,
        probe: ProbePose,
        gauge_offset: Wrench,
    ) -> Self {
        Self {
            phantom,
            frame: mounting.oriented(probe.wpr),
            origin_xy_mm,
            surface_z_mm,
            probe,
            gauge_offset,
            extra_force_from: None,
            last_contact: ContactWrench {
                fx_n: 0.0,
                fy_n: 0.0,
                fz_n: 0.0,
            },
            true_max_depth_mm: 0.0,
        }
    }

    /// The probe moved (the world calls this after advancing the robot model).
    pub fn set_probe(&mut self, probe: ProbePose) {
        self.probe = probe;
        self.frame.set_tool(probe.wpr);
        self.true_max_depth_mm = self
            .true_max_depth_mm
            .max(self.surface_z_mm - probe.tip_mm[2]);
    }

    /// From `at` on, add `force_user_n` (user frame) to the tissue force: fault injection, e.g. a
    /// collision that saturates the sensor.
    pub fn inject_force(&mut self, at: Duration, force_user_n: [f64; 3]) {
        self.extra_force_from = Some((at, force_user_n));
    }

    /// The last contact force of the tissue on the probe (user frame).
    pub fn last_contact(&self) -> ContactWrench {
        self.last_contact
    }

    /// The deepest true penetration of the probe below the undeformed surface, millimetres.
    pub fn true_max_depth_mm(&self) -> f64 {
        self.true_max_depth_mm
    }

    /// The surface's z in the user frame.
    pub fn surface_z_mm(&self) -> f64 {
        self.surface_z_mm
    }
}

impl ForceSource for TissueSource {
    fn wrench_at(&mut self, t: Duration) -> [f64; 6] {
        let tip = self.probe.tip_mm;
        let position = ProbePosition {
            x_mm: tip[0] - self.origin_xy_mm[0],
            y_mm: tip[1] - self.origin_xy_mm[1],
            depth_mm: self.surface_z_mm - tip[2],
        };
        let contact = self.phantom.step(t.as_secs_f64(), position);
        self.last_contact = contact;
        let mut force = [contact.fx_n, contact.fy_n, contact.fz_n];
        if let Some((from, extra)) = self.extra_force_from
            && t >= from
        {
            for (f, e) in force.iter_mut().zip(extra) {
                *f += e;
            }
        }
        let w = self.frame.to_sensor(force);
        let g = self.gauge_offset;
        [
            w.force_n[0] + g.force_n[0],
            w.force_n[1] + g.force_n[1],
            w.force_n[2] + g.force_n[2],
            w.torque_nm[0] + g.torque_nm[0],
            w.torque_nm[1] + g.torque_nm[1],
            w.torque_nm[2] + g.torque_nm[2],
        ]
    }
}
