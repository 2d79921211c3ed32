//! The ROS 2 side of the wire: the message definitions haptic speaks
//! (`ros2/haptic_msgs/msg/*.msg`, and the standard types it uses, copied
//! field for field in `ros2/standard/`), their RIHS01 type hashes computed
//! from those files, and each message's CDR encoding.
//!
//! | ROS type | from |
//! |---|---|
//! | `geometry_msgs/msg/WrenchStamped` | [`WrenchEvent`](crate::msg::WrenchEvent) |
//! | `geometry_msgs/msg/PointStamped` | a located [`ContactEvent`] |
//! | `geometry_msgs/msg/TwistStamped` | the following velocity (MoveIt Servo) |
//! | `geometry_msgs/msg/PoseStamped` | a pose (read from a real arm's driver, written for goals) |
//! | `std_msgs/msg/Bool` | the latched emergency state |
//! | `diagnostic_msgs/msg/DiagnosticArray` | the [sensor health](crate::health::SensorHealth) (`/diagnostics`) |
//! | `haptic_msgs/msg/Command` | [`CommandEvent`] |
//! | `haptic_msgs/msg/ContactEvent` | [`ContactEvent`] |
//! | `haptic_msgs/msg/Emergency` | [`EmergencyEvent`] |
//! | `haptic_msgs/msg/Readings` | one sample of raw sensor readings |
//!
//! Absent numbers are NaN and absent names empty in haptic_msgs (ROS
//! messages have no optional fields); the `.msg` files say so per field.

pub mod cdr;
pub mod idl;
pub mod rmw;

use crate::msg::{CommandEvent, ContactEvent, EmergencyEvent};
use cdr::{CdrError, CdrReader, CdrWriter};
use idl::Registry;
use std::sync::OnceLock;

macro_rules! sources {
    ($($name:literal => $path:literal),* $(,)?) => {
        [$(($name, include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../ros2/", $path)))),*]
    };
}

/// Every definition, by type name, as the files in `ros2/` say.
pub const SOURCES: [(&str, &str); 20] = sources![
    "builtin_interfaces/msg/Time" => "standard/builtin_interfaces/msg/Time.msg",
    "std_msgs/msg/Header" => "standard/std_msgs/msg/Header.msg",
    "std_msgs/msg/Bool" => "standard/std_msgs/msg/Bool.msg",
    "geometry_msgs/msg/Vector3" => "standard/geometry_msgs/msg/Vector3.msg",
    "geometry_msgs/msg/Point" => "standard/geometry_msgs/msg/Point.msg",
    "geometry_msgs/msg/Quaternion" => "standard/geometry_msgs/msg/Quaternion.msg",
    "geometry_msgs/msg/Pose" => "standard/geometry_msgs/msg/Pose.msg",
    "geometry_msgs/msg/PoseStamped" => "standard/geometry_msgs/msg/PoseStamped.msg",
    "geometry_msgs/msg/Wrench" => "standard/geometry_msgs/msg/Wrench.msg",
    "geometry_msgs/msg/WrenchStamped" => "standard/geometry_msgs/msg/WrenchStamped.msg",
    "geometry_msgs/msg/Twist" => "standard/geometry_msgs/msg/Twist.msg",
    "geometry_msgs/msg/TwistStamped" => "standard/geometry_msgs/msg/TwistStamped.msg",
    "geometry_msgs/msg/PointStamped" => "standard/geometry_msgs/msg/PointStamped.msg",
    "diagnostic_msgs/msg/KeyValue" => "standard/diagnostic_msgs/msg/KeyValue.msg",
    "diagnostic_msgs/msg/DiagnosticStatus" => "standard/diagnostic_msgs/msg/DiagnosticStatus.msg",
    "diagnostic_msgs/msg/DiagnosticArray" => "standard/diagnostic_msgs/msg/DiagnosticArray.msg",
    "haptic_msgs/msg/Command" => "haptic_msgs/msg/Command.msg",
    "haptic_msgs/msg/ContactEvent" => "haptic_msgs/msg/ContactEvent.msg",
    "haptic_msgs/msg/Emergency" => "haptic_msgs/msg/Emergency.msg",
    "haptic_msgs/msg/Readings" => "haptic_msgs/msg/Readings.msg",
];

/// The parsed definitions (once; they are compiled in, so a mistake in
/// them is a bug the tests catch, never an input error).
pub fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(|| Registry::new(SOURCES).unwrap_or_default())
}

/// A type's full definition as MCAP's `ros2msg` schema encoding (and
/// rosbag2) carries it: its `.msg` text, then every type it uses, each
/// after a line of 80 `=` and `MSG: pkg/Type`. `None` for a type not
/// defined in `ros2/`.
pub fn ros2msg_definition(type_name: &str) -> Option<String> {
    let text = |name: &str| SOURCES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t);
    let mut out = text(type_name)?.to_owned();
    let mut used = std::collections::BTreeSet::new();
    let mut todo = vec![type_name.to_owned()];
    while let Some(t) = todo.pop() {
        for f in &registry().get(&t)?.fields {
            if let idl::Base::Nested(n) = &f.base
                && used.insert(n.clone())
            {
                todo.push(n.clone());
            }
        }
    }
    for dep in used {
        out.push_str("\n================================================================================\nMSG: ");
        out.push_str(&dep.replace("/msg/", "/"));
        out.push('\n');
        out.push_str(text(&dep)?);
    }
    Some(out)
}

/// A type's RIHS01 hash (empty for a type not defined in `ros2/`).
pub fn type_hash(type_name: &str) -> String {
    registry().rihs01(type_name).unwrap_or_default()
}

/// The ROS namespace a robot gets by default, `/haptic/<id>`: ROS names
/// allow only `[A-Za-z0-9_/]`, so every other character of the id (ids
/// allow `-`) becomes `_`.
pub fn default_namespace(robot_id: &str) -> String {
    let id: String = robot_id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("/haptic/{id}")
}

/// Roll, pitch, yaw about the fixed x, y, z axes (REP 103) as a unit
/// quaternion, x, y, z, w.
pub fn quaternion_from_rpy([roll, pitch, yaw]: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

/// `builtin_interfaces/Time` from Unix seconds (times before 1970 are 0).
pub fn time(t_s: f64) -> (i32, u32) {
    let t = if t_s.is_finite() { t_s.max(0.0) } else { 0.0 };
    let sec = t.floor().min(f64::from(i32::MAX));
    let nanosec = ((t - sec) * 1e9).round().clamp(0.0, 999_999_999.0);
    (sec as i32, nanosec as u32)
}

fn header(w: &mut CdrWriter, stamp_s: f64, frame_id: &str) {
    let (sec, nanosec) = time(stamp_s);
    w.i32(sec).u32(nanosec).string(frame_id);
}

/// `geometry_msgs/msg/WrenchStamped`.
pub fn wrench_stamped(stamp_s: f64, frame_id: &str, force: [f64; 3], torque: [f64; 3]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp_s, frame_id);
    w.f64s(&force).f64s(&torque);
    w.finish()
}

/// `geometry_msgs/msg/PointStamped`.
pub fn point_stamped(stamp_s: f64, frame_id: &str, point: [f64; 3]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp_s, frame_id);
    w.f64s(&point);
    w.finish()
}

/// `geometry_msgs/msg/TwistStamped`.
pub fn twist_stamped(stamp_s: f64, frame_id: &str, linear: [f64; 3], angular: [f64; 3]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp_s, frame_id);
    w.f64s(&linear).f64s(&angular);
    w.finish()
}

/// `std_msgs/msg/Bool`.
pub fn bool_msg(data: bool) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.bool(data);
    w.finish()
}

/// A `geometry_msgs/msg/PoseStamped`, read or written.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStamped {
    pub stamp_s: f64,
    pub frame_id: String,
    pub position_m: [f64; 3],
    /// x, y, z, w.
    pub orientation: [f64; 4],
}

impl PoseStamped {
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        header(&mut w, self.stamp_s, &self.frame_id);
        w.f64s(&self.position_m).f64s(&self.orientation);
        w.finish()
    }

    pub fn decode(bytes: &[u8]) -> Result<PoseStamped, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let sec = r.i32()?;
        let nanosec = r.u32()?;
        let frame_id = r.string()?;
        let mut v = [0.0; 7];
        for x in &mut v {
            *x = r.f64()?;
        }
        Ok(PoseStamped {
            stamp_s: f64::from(sec) + f64::from(nanosec) / 1e9,
            frame_id,
            position_m: [v[0], v[1], v[2]],
            orientation: [v[3], v[4], v[5], v[6]],
        })
    }
}

/// The wire name of a serde unit enum value (`force_rate`).
fn wire_name<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// `haptic_msgs/msg/Command`.
pub fn command(c: &CommandEvent, frame_id: &str) -> Vec<u8> {
    let r = &c.recognized;
    let mut w = CdrWriter::new();
    header(&mut w, c.header.stamp_s, frame_id);
    w.u64(c.header.seq)
        .string(r.command.as_str())
        .string(r.gesture.as_deref().unwrap_or(""))
        .string(&r.cause.as_ref().map(wire_name).unwrap_or_default())
        .f64(r.force_norm_n)
        .f64(r.force_rate_n_per_s)
        .f64s(&r.direction.unwrap_or([0.0; 3]))
        .f64(r.speed_mps.unwrap_or(f64::NAN))
        .bool(r.start_m.is_some())
        .f64s(&r.start_m.unwrap_or([0.0; 3]))
        .f64(r.stroke_length_m.unwrap_or(f64::NAN));
    w.finish()
}

/// `haptic_msgs/msg/ContactEvent`.
pub fn contact_event(c: &ContactEvent, frame_id: &str) -> Vec<u8> {
    let i = &c.contact;
    let mut w = CdrWriter::new();
    header(&mut w, c.header.stamp_s, frame_id);
    w.u64(c.header.seq)
        .string(&wire_name(&i.phase))
        .bool(i.position_m.is_some())
        .f64s(&i.position_m.unwrap_or([0.0; 3]))
        .f64s(&i.sigma_m.unwrap_or([0.0; 3]))
        .f64s(&i.force_n)
        .f64(i.force_norm_n)
        .string(i.face.as_deref().unwrap_or(""))
        .count(i.flags.len());
    for f in &i.flags {
        w.string(&wire_name(f));
    }
    w.f64(i.follow_speed_mps.unwrap_or(f64::NAN));
    w.finish()
}

/// `haptic_msgs/msg/Emergency`.
pub fn emergency(e: &EmergencyEvent, frame_id: &str) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, e.header.stamp_s, frame_id);
    w.u64(e.header.seq)
        .string(&wire_name(&e.state))
        .string(&wire_name(&e.cause))
        .string(&e.detail)
        .string(e.reset_by.as_deref().unwrap_or(""))
        .string(e.reset_reason.as_deref().unwrap_or(""));
    w.finish()
}

/// One `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiagnosticStatus {
    /// OK 0, WARN 1, ERROR 2, STALE 3.
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<(String, String)>,
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
pub fn diagnostic_array(stamp_s: f64, frame_id: &str, status: &[DiagnosticStatus]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp_s, frame_id);
    w.count(status.len());
    for s in status {
        w.byte(s.level)
            .string(&s.name)
            .string(&s.message)
            .string(&s.hardware_id)
            .count(s.values.len());
        for (k, v) in &s.values {
            w.string(k).string(v);
        }
    }
    w.finish()
}

/// A robot's sensor health as ROS diagnostics, one status per concern as
/// `diagnostic_updater` names them (`<node>: <task>`): the tare, the
/// sensing as a whole (its level and why, the reflex's figures), and each
/// sensor with its channels' figures as key-values (the
/// numbers in SI, the unit in the key). `hardware_id` is the robot's id
/// (a sensor's: `<id>/<sensor>`).
pub fn diagnostics(
    h: &crate::health::SensorHealth,
    node: &str,
    robot: &str,
) -> Vec<DiagnosticStatus> {
    let n = |x: f64| format!("{x}");
    let opt = |x: Option<f64>| x.map_or_else(|| "unknown".to_owned(), |x| format!("{x}"));
    let message = |level: crate::health::HealthLevel, m: &str| {
        if m.is_empty() {
            level.as_str().to_owned()
        } else {
            m.to_owned()
        }
    };
    let t = &h.tare;
    let r = &h.reflex;
    let mut out = vec![
        DiagnosticStatus {
            level: t.level.ros_level(),
            name: format!("{node}: {robot} tare"),
            message: match (&t.alarm, t.tared) {
                (Some(a), _) => a.clone(),
                (None, true) => "tared".into(),
                (None, false) => "not tared yet: the stops run on a provisional bias".into(),
            },
            hardware_id: robot.to_owned(),
            values: vec![
                ("tared".into(), t.tared.to_string()),
                ("since last learned (s)".into(), opt(t.since_s)),
                ("bias force x (N)".into(), n(t.bias_force_n[0])),
                ("bias force y (N)".into(), n(t.bias_force_n[1])),
                ("bias force z (N)".into(), n(t.bias_force_n[2])),
                ("bias drift (N/s)".into(), opt(t.drift_n_per_s)),
                ("sample rate (Hz)".into(), n(h.rate_hz)),
                (
                    "records lost".into(),
                    h.records_lost
                        .map_or_else(|| "unknown".to_owned(), |x| x.to_string()),
                ),
            ],
        },
        DiagnosticStatus {
            level: h.level.ros_level(),
            name: format!("{node}: {robot} sensing"),
            message: message(h.level, &h.message),
            hardware_id: robot.to_owned(),
            values: vec![
                ("force threshold (N)".into(), n(r.force_threshold_n)),
                ("rate threshold (N/s)".into(), n(r.rate_threshold_n_per_s)),
                ("rate window (s)".into(), n(r.rate_window_s)),
                ("force noise (N)".into(), n(r.force_noise_n)),
                ("rate noise (N/s)".into(), n(r.rate_noise_n_per_s)),
                ("contact threshold (N)".into(), n(r.contact_threshold_n)),
                ("release threshold (N)".into(), n(r.release_threshold_n)),
            ],
        },
    ];
    for s in &h.sensors {
        let mut values = Vec::new();
        for c in &s.channels {
            let u = &c.unit;
            values.push((format!("{} noise ({u})", c.name), n(c.noise)));
            values.push((format!("{} noise floor ({u})", c.name), n(c.noise_floor)));
            values.push((format!("{} at rest ({u})", c.name), opt(c.level_reading)));
            values.push((format!("{} drift ({u}/s)", c.name), opt(c.drift_per_s)));
            values.push((
                format!("{} saturation margin ({u})", c.name),
                n(c.saturation_margin),
            ));
        }
        out.push(DiagnosticStatus {
            level: s.level.ros_level(),
            name: format!("{node}: {robot} {}", s.name),
            message: message(s.level, &s.message),
            hardware_id: format!("{robot}/{}", s.name),
            values,
        });
    }
    out
}

/// `haptic_msgs/msg/Readings`: one sample's raw readings.
pub fn readings(stamp_s: f64, frame_id: &str, six_axis: bool, values: &[f64]) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp_s, frame_id);
    w.bool(six_axis).count(values.len()).f64s(values);
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_hashes_are_rosidls() {
        // Published values (rmw_zenoh's design document, `ros2 topic info
        // -v` outputs, public code), here computed from ros2/standard/.
        for (t, h) in [
            (
                "geometry_msgs/msg/WrenchStamped",
                "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
            ),
            (
                "geometry_msgs/msg/TwistStamped",
                "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
            ),
            (
                "geometry_msgs/msg/PointStamped",
                "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
            ),
            (
                "std_msgs/msg/Bool",
                "RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9",
            ),
        ] {
            assert_eq!(type_hash(t), h, "{t}");
        }
        // Every file parses, every type hashes.
        assert_eq!(registry().names().count(), SOURCES.len());
        for (name, _) in SOURCES {
            assert!(type_hash(name).starts_with("RIHS01_"), "{name}");
        }
    }

    #[test]
    fn a_wrench_is_the_76_bytes_rosbags_writes() {
        // rosbags' serializer and a hand-written CDR agree on these bytes
        // (../shared/notes): stamp 1 s 2 ns, frame `armor`, force 1 2 3,
        // torque 4 5 6.
        let b = wrench_stamped(1.000_000_002, "armor", [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]);
        assert_eq!(b.len(), 76);
        let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
        assert!(
            hex.starts_with(
                "0001000001000000020000000600000061726d6f7200000000000000000000000000f03f"
            ),
            "{hex}"
        );
        assert!(hex.ends_with("1840"), "{hex}");
    }

    #[test]
    fn poses_round_trip_and_bad_bytes_are_refused() {
        let p = PoseStamped {
            stamp_s: 12.5,
            frame_id: "base_link".into(),
            position_m: [0.3, 0.4, 0.3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        assert_eq!(PoseStamped::decode(&p.encode()), Ok(p.clone()));
        let b = p.encode();
        assert!(PoseStamped::decode(&b[..b.len() - 1]).is_err());
        assert!(PoseStamped::decode(&[0, 0, 0, 0]).is_err());
    }

    #[test]
    fn a_quarter_yaw_is_the_quaternion_about_z() {
        let [x, y, z, w] = quaternion_from_rpy([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((x.abs() + y.abs()) < 1e-15 && (z - h).abs() < 1e-15 && (w - h).abs() < 1e-15);
        assert_eq!(quaternion_from_rpy([0.0; 3]), [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn names_and_times_follow_ros_rules() {
        assert_eq!(default_namespace("robot-1"), "/haptic/robot_1");
        assert_eq!(time(1.5), (1, 500_000_000));
        assert_eq!(time(-1.0), (0, 0));
        assert_eq!(time(f64::NAN), (0, 0));
    }
}
