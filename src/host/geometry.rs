//! One description of the cell's geometry, from which every safety layer's limits are derived, so
//! the controller, the safety monitor, the adapter envelope and the robot program agree while each
//! still enforces its own copy.
//!
//! Frame: the robot user frame (UFRAME), millimetres, z up; the phantom's top surface is nominally
//! horizontal at `site_mm[2]`.

use adapters::fanuc::Envelope;
use serde::{Deserialize, Serialize};

use crate::host::session::SessionConfig;

/// The palpation site and the space around it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CellGeometry {
    /// The palpation site: x, y on the phantom, and the nominal surface z, millimetres.
    pub site_mm: [f64; 3],
    /// Start pose height above the nominal surface, millimetres.
    pub approach_height_mm: f64,
    /// Absolute floor below the nominal surface, millimetres (deeper than the 6 mm depth limit by
    /// the uncertainty of the surface's height).
    pub floor_below_surface_mm: f64,
    /// How far above the floor every commanded target must stay, millimetres. A robot ends a move
    /// within its repeatability of the target (±0.08 mm for the M-6iB, as the robot emulator
    /// models it), so a target exactly at the floor could leave the tool below it; with this
    /// margin no layer commands a target the tool could end up below the floor from.
    pub floor_margin_mm: f64,
    /// Half-width of the Cartesian box around the site in x and y, millimetres.
    pub box_half_width_mm: f64,
    /// Top of the Cartesian box above the nominal surface, millimetres.
    pub box_top_above_surface_mm: f64,
    /// Height above the nominal surface the safety monitor retracts to, millimetres.
    pub retract_above_surface_mm: f64,
    /// Longest single move any layer lets through, millimetres.
    pub step_max_mm: f64,
    /// Fastest move the adapter and the robot program let through, mm/s.
    pub speed_max_mm_s: f64,
}

impl Default for CellGeometry {
    /// The emulated cell: the site at (400, 0) with the phantom's surface at z = 40 mm (the robot
    /// emulator's and the KAREL server's defaults).
    fn default() -> Self {
        Self {
            site_mm: [400.0, 0.0, 40.0],
            approach_height_mm: 10.0,
            floor_below_surface_mm: 8.0,
            floor_margin_mm: 0.1,
            box_half_width_mm: 100.0,
            box_top_above_surface_mm: 110.0,
            retract_above_surface_mm: 20.0,
            step_max_mm: 25.0,
            speed_max_mm_s: 25.0,
        }
    }
}

impl CellGeometry {
    /// The absolute floor, user-frame z: the tool is never below it.
    pub fn floor_z_mm(&self) -> f64 {
        self.site_mm[2] - self.floor_below_surface_mm
    }

    /// The lowest target any layer commands or accepts: the floor plus
    /// [`CellGeometry::floor_margin_mm`] (the controller's, the safety monitor's, the adapter's and
    /// the robot's floor).
    pub fn command_floor_z_mm(&self) -> f64 {
        self.floor_z_mm() + self.floor_margin_mm
    }

    /// The start pose.
    pub fn start_mm(&self) -> [f64; 3] {
        [
            self.site_mm[0],
            self.site_mm[1],
            self.site_mm[2] + self.approach_height_mm,
        ]
    }

    /// The Cartesian box, lower and upper corners.
    pub fn box_mm(&self) -> ([f64; 3], [f64; 3]) {
        let [x, y, z] = self.site_mm;
        let h = self.box_half_width_mm;
        (
            [x - h, y - h, z - self.floor_below_surface_mm - 2.0],
            [x + h, y + h, z + self.box_top_above_surface_mm],
        )
    }

    /// Writes the geometry into the controller's and the safety monitor's configuration.
    pub fn apply_to_session(&self, session: &mut SessionConfig) {
        session.controller.geometry.start_mm = self.start_mm();
        session.controller.geometry.z_floor_mm = self.command_floor_z_mm();
        let (lo, hi) = self.box_mm();
        session.safety.box_min_mm = lo;
        session.safety.box_max_mm = hi;
        session.safety.z_floor_mm = self.command_floor_z_mm();
        session.safety.step_mm_max = self.step_max_mm;
        session.safety.retract_z_mm = self.site_mm[2] + self.retract_above_surface_mm;
    }

    /// The adapter's (and the robot program's) envelope.
    pub fn envelope(&self) -> Envelope {
        let (lo, hi) = self.box_mm();
        Envelope {
            x_min_mm: lo[0],
            x_max_mm: hi[0],
            y_min_mm: lo[1],
            y_max_mm: hi[1],
            z_min_box_mm: lo[2],
            z_max_mm: hi[2],
            z_floor_mm: self.command_floor_z_mm(),
            step_max_mm: self.step_max_mm,
            speed_max_mm_s: self.speed_max_mm_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::session::Session;
    use controller::Mode;

    #[test]
    fn every_layer_gets_the_same_floor_and_a_consistent_box() {
        let g = CellGeometry::default();
        let mut session = SessionConfig::default();
        g.apply_to_session(&mut session);
        let envelope = g.envelope();
        // The tool's floor is 8 mm below the surface; every layer's target floor is 0.1 mm above
        // it, more than the robot's repeatability.
        assert_eq!(g.floor_z_mm(), 32.0);
        assert_eq!(session.controller.geometry.z_floor_mm, 32.1);
        assert_eq!(session.safety.z_floor_mm, envelope.z_floor_mm);
        assert_eq!(envelope.z_floor_mm, g.command_floor_z_mm());
        assert!(g.floor_margin_mm > mock_hw::robot::RobotConfig::default().repeatability_mm);
        assert!(envelope.z_min_box_mm < envelope.z_floor_mm);
        let start = session.controller.geometry.start_mm;
        assert!(start[2] > g.site_mm[2] && start[2] < envelope.z_max_mm);
        assert!(
            session.safety.retract_z_mm > start[2]
                && session.safety.retract_z_mm <= envelope.z_max_mm
        );
        // The derived configuration is valid for every layer.
        assert!(Session::new(session, Mode::Static, std::time::Duration::ZERO).is_ok());
    }

    /// The KAREL server's `ENV_*` constants (the robot-side check) equal the envelope of the
    /// default geometry, so the three layers (PC link, KAREL, emulator) hold the same limits.
    #[test]
    fn karel_envelope_matches_the_default_geometry() {
        let text = include_str!("../../adapters/karel/palp_cfg.kl");
        let value = |name: &str| -> f64 {
            text.lines()
                .map(str::trim)
                .find_map(|l| {
                    let rest = l.strip_prefix(name)?.trim_start().strip_prefix('=')?;
                    rest.split("--").next()?.trim().parse().ok()
                })
                .unwrap_or_else(|| panic!("{name} not found in palp_cfg.kl"))
        };
        let e = CellGeometry::default().envelope();
        for (name, expected) in [
            ("ENV_X_MIN", e.x_min_mm),
            ("ENV_X_MAX", e.x_max_mm),
            ("ENV_Y_MIN", e.y_min_mm),
            ("ENV_Y_MAX", e.y_max_mm),
            ("ENV_Z_MIN", e.z_min_box_mm),
            ("ENV_Z_MAX", e.z_max_mm),
            ("ENV_Z_FLOOR", e.z_floor_mm),
            ("ENV_STEP_MAX", e.step_max_mm),
            ("ENV_SPD_MAX", e.speed_max_mm_s),
        ] {
            assert!(
                (value(name) - expected).abs() < 1e-9,
                "{name} = {} in palp_cfg.kl, the default geometry gives {expected}",
                value(name)
            );
        }
    }
}
