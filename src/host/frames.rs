//! Frames: turning the wrench measured in the sensor frame into the surface frame, so the controller
//! sees the normal force even when the tool is tilted.
//!
//! Conventions:
//! - Fanuc W, P, R (degrees) are rotations about the fixed X, Y and Z axes of the user frame, applied
//!   in that order: `R = Rz(r) · Ry(p) · Rx(w)`. The robot reports the tool frame's orientation in the
//!   user frame this way.
//! - The sensor's mounting is a fixed W, P, R of the sensor frame in the tool frame, plus the offset of
//!   the tool centre point (the indenter's centre) from the sensor origin, in the sensor frame.
//! - The Net F/T reports the wrench that the tool side applies to the sensor — with the mounting right,
//!   the tissue's reaction on the indenter. Its component along the surface's outward normal is the
//!   **compressive normal force**, positive when the probe presses into the tissue.

use adapters::fanuc::wire::Pose;
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// A W, P, R orientation in degrees (Fanuc convention, see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wpr {
    /// Rotation about X, degrees.
    pub w_deg: f64,
    /// Rotation about Y, degrees.
    pub p_deg: f64,
    /// Rotation about Z, degrees.
    pub r_deg: f64,
}

impl Wpr {
    /// The rotation matrix `Rz(r) · Ry(p) · Rx(w)`.
    pub fn rotation(self) -> Rotation3<f64> {
        // nalgebra's from_euler_angles(roll, pitch, yaw) is exactly Rz(yaw) · Ry(pitch) · Rx(roll).
        Rotation3::from_euler_angles(
            self.w_deg.to_radians(),
            self.p_deg.to_radians(),
            self.r_deg.to_radians(),
        )
    }
}

/// How the force sensor sits on the tool, and where the surface normal points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorMounting {
    /// Orientation of the sensor frame in the tool frame.
    pub sensor_in_tool: Wpr,
    /// Offset from the sensor origin to the indenter centre, in the sensor frame, millimetres.
    pub tcp_offset_mm: [f64; 3],
    /// The surface's outward unit normal in the user frame (default +z: a horizontal phantom).
    pub surface_normal: [f64; 3],
}

impl Default for SensorMounting {
    /// A sensor aligned with the tool flange, the indenter 30 mm out along the sensor's z, and the
    /// default tool pointing straight down at a horizontal surface (tool frame W = 180°).
    fn default() -> Self {
        Self {
            sensor_in_tool: Wpr::default(),
            tcp_offset_mm: [0.0, 0.0, 30.0],
            surface_normal: [0.0, 0.0, 1.0],
        }
    }
}

/// A force/torque pair (N, N·m) in some frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, newtons.
    pub force_n: [f64; 3],
    /// Torque, newton-metres.
    pub torque_nm: [f64; 3],
}

/// A wrench expressed in the surface (user) frame, with its normal component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceWrench {
    /// Force in the user frame, newtons.
    pub force_n: [f64; 3],
    /// Torque about the indenter centre in the user frame, newton-metres.
    pub torque_nm: [f64; 3],
    /// Compressive normal force, newtons: the force along the surface's outward normal.
    pub normal_force_n: f64,
    /// Magnitude of the tangential (shear) force, newtons.
    pub tangential_force_n: f64,
}

fn vector(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

fn array(v: Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl SensorMounting {
    fn unit_normal(&self) -> Vector3<f64> {
        let n = vector(self.surface_normal);
        let norm = n.norm();
        if norm.is_finite() && norm > 0.0 {
            n / norm
        } else {
            Vector3::z()
        }
    }

    /// This mounting with the tool at `tool_in_user`: the sensor → user rotation computed once, for
    /// converting many samples at the same orientation (see [`OrientedMounting`]).
    pub fn oriented(&self, tool_in_user: Wpr) -> OrientedMounting {
        OrientedMounting {
            mounting: *self,
            tool_in_user,
            rotation: tool_in_user.rotation() * self.sensor_in_tool.rotation(),
            normal: self.unit_normal(),
            r_m: vector(self.tcp_offset_mm) / 1000.0,
        }
    }

    /// The wrench measured in the sensor frame, expressed in the user frame at the indenter centre.
    pub fn to_surface(&self, measured: Wrench, tool_in_user: Wpr) -> SurfaceWrench {
        self.oriented(tool_in_user).to_surface(measured)
    }

    /// The inverse: a force acting on the indenter centre, given in the user frame, as the sensor
    /// would measure it (the emulated Net F/T box needs this to turn tissue forces into counts).
    pub fn to_sensor(&self, force_user_n: [f64; 3], tool_in_user: Wpr) -> Wrench {
        self.oriented(tool_in_user).to_sensor(force_user_n)
    }
}

/// A [`SensorMounting`] at one tool orientation, with the sensor → user rotation, the unit normal and
/// the lever arm computed once. The tool orientation changes rarely (it is commanded per move), while
/// samples arrive at up to 7 kHz: converting through this gives exactly the results of
/// [`SensorMounting::to_surface`] and [`SensorMounting::to_sensor`] without recomputing the rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedMounting {
    mounting: SensorMounting,
    tool_in_user: Wpr,
    rotation: Rotation3<f64>,
    normal: Vector3<f64>,
    r_m: Vector3<f64>,
}

impl OrientedMounting {
    /// The mounting.
    pub fn mounting(&self) -> SensorMounting {
        self.mounting
    }

    /// The tool orientation this was computed for.
    pub fn tool_in_user(&self) -> Wpr {
        self.tool_in_user
    }

    /// Re-orients to `tool_in_user`, recomputing the rotation only if the orientation changed.
    pub fn set_tool(&mut self, tool_in_user: Wpr) {
        if tool_in_user != self.tool_in_user {
            *self = self.mounting.oriented(tool_in_user);
        }
    }

    /// See [`SensorMounting::to_surface`].
    pub fn to_surface(&self, measured: Wrench) -> SurfaceWrench {
        let f_sensor = vector(measured.force_n);
        // Moving the torque's reference point from the sensor origin to the indenter centre r:
        // τ_c = τ_o − r × f.
        let tau_centre_sensor = vector(measured.torque_nm) - self.r_m.cross(&f_sensor);
        let f_user = self.rotation * f_sensor;
        let normal_force_n = f_user.dot(&self.normal);
        let tangential_force_n = (f_user - self.normal * normal_force_n).norm();
        SurfaceWrench {
            force_n: array(f_user),
            torque_nm: array(self.rotation * tau_centre_sensor),
            normal_force_n,
            tangential_force_n,
        }
    }

    /// The compressive normal force of a wrench measured in the sensor frame: exactly
    /// [`OrientedMounting::to_surface`]`(measured).normal_force_n`, without the rest.
    pub fn normal_force_n(&self, measured_force_n: [f64; 3]) -> f64 {
        (self.rotation * vector(measured_force_n)).dot(&self.normal)
    }

    /// See [`SensorMounting::to_sensor`].
    pub fn to_sensor(&self, force_user_n: [f64; 3]) -> Wrench {
        let f_sensor = self.rotation.inverse() * vector(force_user_n);
        Wrench {
            force_n: array(f_sensor),
            torque_nm: array(self.r_m.cross(&f_sensor)),
        }
    }
}

/// A wire pose (single precision, as simple_message carries it) as a position in millimetres and a
/// tool orientation, in double precision: the one conversion every reader of a robot pose uses.
pub fn position_of(pose: &Pose) -> ([f64; 3], Wpr) {
    (
        [
            f64::from(pose.x_mm),
            f64::from(pose.y_mm),
            f64::from(pose.z_mm),
        ],
        Wpr {
            w_deg: f64::from(pose.w_deg),
            p_deg: f64::from(pose.p_deg),
            r_deg: f64::from(pose.r_deg),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const DOWN: Wpr = Wpr {
        w_deg: 180.0,
        p_deg: 0.0,
        r_deg: 0.0,
    };

    #[test]
    fn a_tool_pointing_down_reads_compression_as_positive_normal_force() {
        let mounting = SensorMounting::default();
        // Tool z points down (W = 180°); the tissue pushes the indenter up, i.e. along −z_sensor.
        let measured = Wrench {
            force_n: [0.0, 0.0, -2.0],
            torque_nm: [0.0; 3],
        };
        let s = mounting.to_surface(measured, DOWN);
        assert!((s.normal_force_n - 2.0).abs() < 1e-12, "{s:?}");
        assert!(s.tangential_force_n < 1e-12);
    }

    #[test]
    fn a_tilted_tool_still_sees_the_true_normal_force() {
        let mounting = SensorMounting::default();
        let tilted = Wpr {
            w_deg: 180.0,
            p_deg: 20.0,
            r_deg: 35.0,
        };
        // A pure normal force: the sensor's own axis, tilted 20°, sees only cos(20°) of it.
        let measured = mounting.to_sensor([0.0, 0.0, 1.5], tilted);
        let axial = measured.force_n[2].abs();
        assert!(
            (axial - 1.5 * 20.0_f64.to_radians().cos()).abs() < 1e-9,
            "{measured:?}"
        );
        let s = mounting.to_surface(measured, tilted);
        assert!((s.normal_force_n - 1.5).abs() < 1e-9, "{s:?}");
        // With shear as well, the normal and tangential parts separate exactly.
        let s = mounting.to_surface(mounting.to_sensor([0.3, -0.1, 1.5], tilted), tilted);
        assert!((s.normal_force_n - 1.5).abs() < 1e-9, "{s:?}");
        assert!((s.tangential_force_n - 0.3_f64.hypot(0.1)).abs() < 1e-9);
    }

    #[test]
    fn the_normal_force_is_along_the_configured_normal_and_a_degenerate_normal_means_plus_z() {
        // With the tool and sensor frames aligned to the user frame, the normal force is the
        // measured force along the configured normal, whatever the normal's length.
        let w = Wrench {
            force_n: [0.3, 1.5, -0.7],
            torque_nm: [0.0; 3],
        };
        let along = |normal: [f64; 3]| {
            SensorMounting {
                surface_normal: normal,
                ..SensorMounting::default()
            }
            .to_surface(w, Wpr::default())
            .normal_force_n
        };
        assert!((along([0.0, 2.0, 0.0]) - 1.5).abs() < 1e-12);
        assert!((along([-0.5, 0.0, 0.0]) + 0.3).abs() < 1e-12);
        // A zero or non-finite normal cannot be normalised: the default +z is used.
        for bad in [[0.0; 3], [f64::NAN, 0.0, 1.0], [f64::INFINITY, 0.0, 0.0]] {
            assert!((along(bad) + 0.7).abs() < 1e-12, "{bad:?}");
        }
    }

    #[test]
    fn fanuc_wpr_is_fixed_axis_x_then_y_then_z() {
        let r = Wpr {
            w_deg: 90.0,
            p_deg: 0.0,
            r_deg: 90.0,
        }
        .rotation();
        // Rx(90) takes y to z; then Rz(90) leaves z alone: y ↦ z.
        let y = r * Vector3::y();
        assert!((y - Vector3::z()).norm() < 1e-12, "{y}");
        // x: Rx leaves it, Rz(90) takes it to y.
        assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn the_torque_moves_to_the_indenter_centre() {
        let mounting = SensorMounting::default();
        // A pure lateral force at the tip 30 mm out makes a torque at the sensor origin; about the
        // tip it is zero.
        let f = [1.0, 0.0, 0.0];
        let measured = mounting.to_sensor(f, Wpr::default());
        assert!((measured.torque_nm[1] - 0.03).abs() < 1e-12, "{measured:?}");
        let s = mounting.to_surface(measured, Wpr::default());
        assert!(s.torque_nm.iter().all(|t| t.abs() < 1e-12), "{s:?}");
    }

    #[test]
    fn a_sensor_turned_a_quarter_about_the_tool_axis_reads_its_x_along_the_tool_y() {
        // The sensor frame turned +90° about the tool's z (R = 90): sensor x is tool y and sensor y
        // is tool −x. With the tool pointing down (W = 180°, tool y = user −y), a force the sensor
        // reads along its +x acts along the user's −y, and one along its +y along the user's −x.
        let mounting = SensorMounting {
            sensor_in_tool: Wpr {
                w_deg: 0.0,
                p_deg: 0.0,
                r_deg: 90.0,
            },
            ..SensorMounting::default()
        };
        let frame = mounting.oriented(DOWN);
        assert_eq!(frame.mounting(), mounting);
        let user = |force_n: [f64; 3]| {
            frame
                .to_surface(Wrench {
                    force_n,
                    torque_nm: [0.0; 3],
                })
                .force_n
        };
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(
            close(user([1.0, 0.0, 0.0]), [0.0, -1.0, 0.0]),
            "{:?}",
            user([1.0, 0.0, 0.0])
        );
        assert!(
            close(user([0.0, 1.0, 0.0]), [-1.0, 0.0, 0.0]),
            "{:?}",
            user([0.0, 1.0, 0.0])
        );
        // The sensor's own axis still points along the tool's, down: compression reads as −z_sensor.
        assert!(close(user([0.0, 0.0, -2.0]), [0.0, 0.0, 2.0]));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]
        #[test]
        fn a_cached_orientation_converts_exactly_like_the_direct_calls(
            w in -180.0..180.0_f64, p in -89.0..89.0_f64, r in -180.0..180.0_f64,
            w2 in -180.0..180.0_f64, p2 in -89.0..89.0_f64,
            mw in -180.0..180.0_f64, mp in -89.0..89.0_f64,
            f in prop::array::uniform3(-20.0..20.0_f64),
            t in prop::array::uniform3(-0.2..0.2_f64),
        ) {
            let mounting = SensorMounting {
                sensor_in_tool: Wpr { w_deg: mw, p_deg: mp, r_deg: 0.0 },
                ..SensorMounting::default()
            };
            let first = Wpr { w_deg: w, p_deg: p, r_deg: r };
            let second = Wpr { w_deg: w2, p_deg: p2, r_deg: r };
            let mut frame = mounting.oriented(first);
            let measured = Wrench { force_n: f, torque_nm: t };
            for tool in [first, second, second, first] {
                frame.set_tool(tool);
                prop_assert_eq!(frame.tool_in_user(), tool);
                prop_assert_eq!(frame.to_surface(measured), mounting.to_surface(measured, tool));
                prop_assert_eq!(frame.to_sensor(f), mounting.to_sensor(f, tool));
                prop_assert_eq!(
                    frame.normal_force_n(f).to_bits(),
                    mounting.to_surface(measured, tool).normal_force_n.to_bits()
                );
            }
        }

        #[test]
        fn sensor_and_surface_frames_round_trip(
            w in -180.0..180.0_f64, p in -89.0..89.0_f64, r in -180.0..180.0_f64,
            mw in -180.0..180.0_f64, mp in -89.0..89.0_f64, mr in -180.0..180.0_f64,
            fx in -20.0..20.0_f64, fy in -20.0..20.0_f64, fz in -20.0..20.0_f64,
        ) {
            let mounting = SensorMounting {
                sensor_in_tool: Wpr { w_deg: mw, p_deg: mp, r_deg: mr },
                ..SensorMounting::default()
            };
            let tool = Wpr { w_deg: w, p_deg: p, r_deg: r };
            let s = mounting.to_surface(mounting.to_sensor([fx, fy, fz], tool), tool);
            prop_assert!((s.force_n[0] - fx).abs() < 1e-9);
            prop_assert!((s.force_n[1] - fy).abs() < 1e-9);
            prop_assert!((s.normal_force_n - fz).abs() < 1e-9);
            prop_assert!(s.torque_nm.iter().all(|t| t.abs() < 1e-9));
        }
    }
}
