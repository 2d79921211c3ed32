//! What a robot looks like in Foxglove, built from the messages the gateway
//! hears (pure: data in, Foxglove messages out; the server is in
//! [`super`]).
//!
//! Per robot `<id>`, in the frame `<id>/armor` (the armor frame, REP 103):
//!
//! | topic                | encoding | schema                 | from                          |
//! |----------------------|----------|------------------------|-------------------------------|
//! | `/<id>/wrench`       | json     | `haptic.Wrench`        | every wrench (100 Hz)         |
//! | `/<id>/contact`      | json     | `haptic.Contact`       | every contact event (100 Hz)  |
//! | `/<id>/command`      | json     | `haptic.Command`       | every recognized command      |
//! | `/<id>/emergency`    | json     | `haptic.Emergency`     | every emergency raised/cleared|
//! | `/<id>/log`          | protobuf | `foxglove.Log`         | commands and emergencies      |
//! | `/<id>/scene`        | protobuf | `foxglove.SceneUpdate` | the shell and gesture area (on subscribe, on a configuration change); the contact point with its 1-sigma and the force arrow (every contact) |
//! | `/<id>/transform`    | protobuf | `foxglove.FrameTransform` | the armor's pose in `workspace` (every state, 50 Hz) |
//!
//! The JSON messages carry a `timestamp` as Foxglove's `{sec, nsec}` and
//! vectors as `{x, y, z}`, so that the Plot panel reads paths such as
//! `/robot-1/wrench.force.z`; each channel advertises its JSON Schema,
//! generated from the type that serializes it.

use foxglove::messages::{
    self as fm, ArrowPrimitive, Color, FrameTransform, LinePrimitive, Log, Point3, Pose,
    Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive, Timestamp,
    TriangleListPrimitive, Vector3,
};
use haptic_core::config::NodeSetup;
use haptic_core::math::Vec3;
use haptic_proto::msg::{
    CommandEvent, ContactEvent, EmergencyEvent, EmergencyState, RobotState, WrenchEvent,
};
use haptic_proto::{Command, ContactFlag, ContactPhase, EmergencyCause};
use nalgebra::UnitQuaternion;
use serde::Serialize;

/// The frame every robot's messages are in.
pub fn armor_frame(robot: &str) -> String {
    format!("{robot}/armor")
}

/// The frame the robots' poses are given in.
pub const WORKSPACE_FRAME: &str = "workspace";

/// Grid cells per face of the shell's mesh (12 n^2 triangles).
pub const MESH_CELLS: usize = 12;

/// The force arrow's length per newton, m, and its bounds.
pub const ARROW_M_PER_N: f64 = 0.01;
const ARROW_MIN_M: f64 = 0.01;
const ARROW_MAX_M: f64 = 0.2;

/// The contact sphere is never drawn smaller than this, m.
const MIN_SPHERE_M: f64 = 0.003;

/// Foxglove's time, from Unix seconds (times before 1970 are 0).
pub fn timestamp(t_s: f64) -> Timestamp {
    let t = t_s.max(0.0);
    let sec = t.floor().min(f64::from(u32::MAX));
    let nsec = ((t - sec) * 1e9).clamp(0.0, 999_999_999.0);
    Timestamp::new(sec as u32, nsec as u32)
}

/// Unix nanoseconds, the log time of a message.
pub fn log_time_ns(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9) as u64
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    fn of(t_s: f64) -> Time {
        let t = timestamp(t_s);
        Time {
            sec: t.sec(),
            nsec: t.nsec(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Xyz {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<[f64; 3]> for Xyz {
    fn from([x, y, z]: [f64; 3]) -> Xyz {
        Xyz { x, y, z }
    }
}

/// `/<id>/wrench`: the external wrench at the standard point (after tare
/// and compensation), armor frame.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct WrenchView {
    #[schema(inline)]
    pub timestamp: Time,
    pub frame_id: String,
    /// N.
    #[schema(inline)]
    pub force: Xyz,
    /// N m.
    #[schema(inline)]
    pub torque: Xyz,
}

/// `/<id>/contact`: where the shell is touched, with the estimate's 1-sigma.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ContactView {
    #[schema(inline)]
    pub timestamp: Time,
    pub frame_id: String,
    #[schema(inline)]
    pub phase: ContactPhase,
    /// The contact point, m; absent until the touch could be located.
    #[schema(inline)]
    pub position: Option<Xyz>,
    /// 1-sigma of each coordinate of the point, m.
    #[schema(inline)]
    pub sigma: Option<Xyz>,
    /// N.
    #[schema(inline)]
    pub force: Xyz,
    pub force_norm_n: f64,
    pub face: Option<String>,
    #[schema(inline)]
    pub flags: Vec<ContactFlag>,
    /// While following: the speed commanded, m/s.
    pub follow_speed_mps: Option<f64>,
}

/// `/<id>/command`: a recognized command.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct CommandView {
    #[schema(inline)]
    pub timestamp: Time,
    /// The wire name (`move_left`, ...), `gesture:<name>` for a taught one.
    pub label: String,
    #[schema(inline)]
    pub command: Command,
    pub gesture: Option<String>,
    #[schema(inline)]
    pub cause: Option<EmergencyCause>,
    pub force_norm_n: f64,
    pub force_rate_n_per_s: f64,
    /// For following: the unit direction of motion, armor frame.
    #[schema(inline)]
    pub direction: Option<Xyz>,
    pub speed_mps: Option<f64>,
    /// Where the touch started, m.
    #[schema(inline)]
    pub start: Option<Xyz>,
    pub stroke_length_m: Option<f64>,
}

/// `/<id>/emergency`: an emergency stop raised, or cleared by a reset.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct EmergencyView {
    #[schema(inline)]
    pub timestamp: Time,
    #[schema(inline)]
    pub state: EmergencyState,
    #[schema(inline)]
    pub cause: EmergencyCause,
    pub detail: String,
    pub reset_by: Option<String>,
    pub reset_reason: Option<String>,
}

/// The JSON Schema a channel of `T` advertises.
pub fn json_schema<T: utoipa::PartialSchema>() -> Vec<u8> {
    serde_json::to_vec(&T::schema()).unwrap_or_default()
}

pub fn wrench(w: &WrenchEvent) -> WrenchView {
    WrenchView {
        timestamp: Time::of(w.header.stamp_s),
        frame_id: armor_frame(&w.header.robot),
        force: w.force_n.into(),
        torque: w.moment_nm.into(),
    }
}

pub fn contact(c: &ContactEvent) -> ContactView {
    let i = &c.contact;
    ContactView {
        timestamp: Time::of(c.header.stamp_s),
        frame_id: armor_frame(&c.header.robot),
        phase: i.phase,
        position: i.position_m.map(Xyz::from),
        sigma: i.sigma_m.map(Xyz::from),
        force: i.force_n.into(),
        force_norm_n: i.force_norm_n,
        face: i.face.clone(),
        flags: i.flags.clone(),
        follow_speed_mps: i.follow_speed_mps,
    }
}

pub fn command(c: &CommandEvent) -> CommandView {
    let r = &c.recognized;
    CommandView {
        timestamp: Time::of(c.header.stamp_s),
        label: r.label(),
        command: r.command,
        gesture: r.gesture.clone(),
        cause: r.cause,
        force_norm_n: r.force_norm_n,
        force_rate_n_per_s: r.force_rate_n_per_s,
        direction: r.direction.map(Xyz::from),
        speed_mps: r.speed_mps,
        start: r.start_m.map(Xyz::from),
        stroke_length_m: r.stroke_length_m,
    }
}

pub fn emergency(e: &EmergencyEvent) -> EmergencyView {
    EmergencyView {
        timestamp: Time::of(e.header.stamp_s),
        state: e.state,
        cause: e.cause,
        detail: e.detail.clone(),
        reset_by: e.reset_by.clone(),
        reset_reason: e.reset_reason.clone(),
    }
}

/// A command as a line of the Log panel.
pub fn command_log(c: &CommandEvent) -> Log {
    let r = &c.recognized;
    let mut message = format!(
        "{}: |F| {:.1} N, d|F|/dt {:.0} N/s",
        r.label(),
        r.force_norm_n,
        r.force_rate_n_per_s
    );
    if let Some(l) = r.stroke_length_m {
        message += &format!(", stroke {:.0} mm", l * 1e3);
    }
    if let Some(v) = r.speed_mps {
        message += &format!(", {v:.2} m/s");
    }
    let level = if r.command == Command::EmergencyStop {
        fm::log::Level::Error
    } else {
        fm::log::Level::Info
    };
    log(&c.header.robot, c.header.stamp_s, level, message)
}

/// An emergency as a line of the Log panel.
pub fn emergency_log(e: &EmergencyEvent) -> Log {
    let (level, message) = match e.state {
        EmergencyState::Raised => (
            fm::log::Level::Error,
            format!("emergency stop ({}): {}", cause_name(e.cause), e.detail),
        ),
        EmergencyState::Cleared => (
            fm::log::Level::Warning,
            format!(
                "emergency cleared by {}: {}",
                e.reset_by.as_deref().unwrap_or("?"),
                e.reset_reason.as_deref().unwrap_or("")
            ),
        ),
    };
    log(&e.header.robot, e.header.stamp_s, level, message)
}

fn cause_name(c: EmergencyCause) -> &'static str {
    match c {
        EmergencyCause::Force => "force",
        EmergencyCause::ForceRate => "force rate",
        EmergencyCause::SensorFault => "sensor fault",
    }
}

fn log(robot: &str, t_s: f64, level: fm::log::Level, message: String) -> Log {
    Log {
        timestamp: Some(timestamp(t_s)),
        level: level as i32,
        message,
        name: robot.to_owned(),
        file: String::new(),
        line: 0,
    }
}

fn v3(v: &Vec3) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn p3(v: &Vec3) -> Point3 {
    Point3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

fn pose(position: &Vec3, orientation: Quaternion) -> Option<Pose> {
    Some(Pose {
        position: Some(v3(position)),
        orientation: Some(orientation),
    })
}

fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// The rotation taking +x onto the unit vector `d` (opposite: half a turn
/// about z).
fn x_onto(d: &Vec3) -> Quaternion {
    let q = UnitQuaternion::rotation_between(&Vec3::x(), d)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vec3::z_axis(), std::f64::consts::PI));
    quaternion(&q)
}

/// Roll, pitch, yaw about the fixed x, y, z axes (REP 103) as a
/// quaternion.
fn rpy_quaternion(rpy: [f64; 3]) -> Quaternion {
    let [x, y, z, w] = haptic_proto::ros2::quaternion_from_rpy(rpy);
    Quaternion { x, y, z, w }
}

/// The shell (translucent) and the gesture area (a blue circle with its u
/// axis), drawn from the configuration the robots run. The entities never
/// expire; a new configuration replaces them (same ids).
pub fn armor_scene(robot: &str, setup: &NodeSetup, t_s: f64) -> SceneUpdate {
    let frame_id = armor_frame(robot);
    let mesh = setup.shell.mesh(MESH_CELLS);
    let shell = SceneEntity {
        timestamp: Some(timestamp(t_s)),
        frame_id: frame_id.clone(),
        id: "armor".into(),
        frame_locked: true,
        triangles: vec![TriangleListPrimitive {
            pose: pose(&Vec3::zeros(), IDENTITY),
            points: mesh.vertices.iter().map(p3).collect(),
            color: color(0.7, 0.72, 0.75, 0.45),
            colors: Vec::new(),
            indices: mesh.triangles.iter().flatten().copied().collect(),
        }],
        ..SceneEntity::default()
    };
    let area = &setup.recognition.area;
    let (u, v) = (area.u_axis, area.v_axis());
    // Just above the face, so that the shell does not hide it.
    let centre = area.center + area.normal * 5e-4;
    let circle: Vec<Point3> = (0..64)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 64.0;
            p3(&(centre + (u * a.cos() + v * a.sin()) * area.radius_m))
        })
        .collect();
    let gesture_area = SceneEntity {
        timestamp: Some(timestamp(t_s)),
        frame_id,
        id: "gesture_area".into(),
        frame_locked: true,
        lines: vec![
            LinePrimitive {
                r#type: fm::line_primitive::Type::LineLoop as i32,
                pose: pose(&Vec3::zeros(), IDENTITY),
                thickness: 2.0,
                scale_invariant: true,
                points: circle,
                color: color(0.15, 0.45, 0.95, 1.0),
                ..LinePrimitive::default()
            },
            LinePrimitive {
                r#type: fm::line_primitive::Type::LineStrip as i32,
                pose: pose(&Vec3::zeros(), IDENTITY),
                thickness: 1.0,
                scale_invariant: true,
                points: vec![p3(&centre), p3(&(centre + u * area.radius_m))],
                color: color(0.15, 0.45, 0.95, 1.0),
                ..LinePrimitive::default()
            },
        ],
        ..SceneEntity::default()
    };
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![shell, gesture_area],
    }
}

/// The contact point (an ellipsoid of its 1-sigma, at least 3 mm across)
/// and the force arrow ending on it, pushing in; removed when the touch
/// ends or cannot be located.
pub fn contact_scene(c: &ContactEvent) -> SceneUpdate {
    let stamp = Some(timestamp(c.header.stamp_s));
    let located = c
        .contact
        .position_m
        .filter(|_| c.contact.phase != ContactPhase::End);
    let Some(p) = located.map(Vec3::from) else {
        return SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: stamp,
                r#type: fm::scene_entity_deletion::Type::MatchingId as i32,
                id: "contact".into(),
            }],
            entities: Vec::new(),
        };
    };
    let sigma = c.contact.sigma_m.map_or(Vec3::zeros(), Vec3::from);
    let size = (sigma * 2.0).map(|s| s.max(MIN_SPHERE_M));
    let f = Vec3::from(c.contact.force_n);
    let mut arrows = Vec::new();
    if f.norm() > 0.0 {
        let length = (f.norm() * ARROW_M_PER_N).clamp(ARROW_MIN_M, ARROW_MAX_M);
        let d = f.normalize();
        let head = (0.3 * length).min(0.02);
        arrows.push(ArrowPrimitive {
            pose: pose(&(p - d * length), x_onto(&d)),
            shaft_length: length - head,
            shaft_diameter: 0.004,
            head_length: head,
            head_diameter: 0.01,
            color: color(0.95, 0.35, 0.1, 1.0),
        });
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: stamp,
            frame_id: armor_frame(&c.header.robot),
            id: "contact".into(),
            frame_locked: true,
            arrows,
            spheres: vec![SpherePrimitive {
                pose: pose(&p, IDENTITY),
                size: Some(v3(&size)),
                color: color(0.95, 0.75, 0.1, 0.9),
            }],
            ..SceneEntity::default()
        }],
    }
}

/// The armor frame in the workspace frame, from a robot's state.
pub fn transform(s: &RobotState) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(s.header.stamp_s)),
        parent_frame_id: WORKSPACE_FRAME.into(),
        child_frame_id: armor_frame(&s.header.robot),
        translation: Some(v3(&Vec3::from(s.pose.position_m))),
        rotation: Some(rpy_quaternion(s.pose.rpy_rad)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haptic_proto::msg::{ContactInfo, Header, Recognized};

    fn rotate(q: &Quaternion, v: &Vec3) -> Vec3 {
        let u = Vec3::new(q.x, q.y, q.z);
        v + (u.cross(&(u.cross(v) + v * q.w))) * 2.0
    }

    #[test]
    fn arrows_point_along_the_force_and_end_on_the_contact() {
        let mut rng = haptic_core::rng::Rng::seed(3);
        for _ in 0..200 {
            let f = Vec3::new(
                rng.uniform(-5.0, 5.0),
                rng.uniform(-5.0, 5.0),
                rng.uniform(-5.0, 5.0),
            );
            let p = [0.01, -0.02, 0.107];
            let c = ContactEvent {
                header: Header::new("arm", 1, 10.5),
                contact: ContactInfo {
                    phase: ContactPhase::Update,
                    position_m: Some(p),
                    sigma_m: Some([0.002, 0.0001, 0.004]),
                    force_n: f.into(),
                    force_norm_n: f.norm(),
                    face: Some("top".into()),
                    flags: Vec::new(),
                    follow_speed_mps: None,
                },
            };
            let scene = contact_scene(&c);
            let e = &scene.entities[0];
            assert_eq!(e.frame_id, "arm/armor");
            let a = &e.arrows[0];
            let pose = a.pose.as_ref().unwrap();
            let q = pose.orientation.as_ref().unwrap();
            let dir = rotate(q, &Vec3::x());
            assert!((dir - f.normalize()).norm() < 1e-9, "{dir:?} vs {f:?}");
            let start = pose.position.as_ref().unwrap();
            let tip = Vec3::new(start.x, start.y, start.z) + dir * (a.shaft_length + a.head_length);
            assert!((tip - Vec3::from(p)).norm() < 1e-12);
            let size = e.spheres[0].size.as_ref().unwrap();
            assert_eq!((size.x, size.y, size.z), (0.004, MIN_SPHERE_M, 0.008));
        }
        // Opposite to +x is a half turn.
        let q = x_onto(&-Vec3::x());
        assert!((rotate(&q, &Vec3::x()) + Vec3::x()).norm() < 1e-12);
    }

    #[test]
    fn a_touch_that_ends_or_is_lost_is_removed() {
        let mut c = ContactEvent {
            header: Header::new("arm", 1, 1.0),
            contact: ContactInfo {
                phase: ContactPhase::Start,
                position_m: None,
                sigma_m: None,
                force_n: [0.0, 0.0, -1.0],
                force_norm_n: 1.0,
                face: None,
                flags: Vec::new(),
                follow_speed_mps: None,
            },
        };
        for phase in [ContactPhase::Start, ContactPhase::Update, ContactPhase::End] {
            c.contact.phase = phase;
            let s = contact_scene(&c);
            assert_eq!(s.deletions[0].id, "contact");
            assert!(s.entities.is_empty());
        }
        c.contact.position_m = Some([0.0, 0.0, 0.107]);
        c.contact.phase = ContactPhase::Update;
        assert!(contact_scene(&c).deletions.is_empty());
        c.contact.phase = ContactPhase::End;
        assert_eq!(contact_scene(&c).deletions.len(), 1);
    }

    #[test]
    fn the_armor_scene_is_the_shell_and_the_gesture_area() {
        let setup = haptic_core::config::NodeConfig::default()
            .validate()
            .unwrap();
        let s = armor_scene("arm", &setup, 2.0);
        let shell = &s.entities[0].triangles[0];
        assert_eq!(shell.indices.len(), 3 * 12 * MESH_CELLS * MESH_CELLS);
        assert!(
            shell
                .indices
                .iter()
                .all(|&i| (i as usize) < shell.points.len())
        );
        let loop_ = &s.entities[1].lines[0];
        let area = &setup.recognition.area;
        for p in &loop_.points {
            let r = Vec3::new(p.x, p.y, p.z) - area.center;
            assert!((r.dot(&area.normal) - 5e-4).abs() < 1e-12);
            let radial = r - area.normal * r.dot(&area.normal);
            assert!((radial.norm() - area.radius_m).abs() < 1e-12);
        }
    }

    #[test]
    fn poses_turn_as_rep_103_says() {
        // Yaw a quarter turn: x goes to y.
        let q = rpy_quaternion([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!((rotate(&q, &Vec3::x()) - Vec3::y()).norm() < 1e-12);
        // Roll then pitch (fixed axes): z -> -y (roll +90 about x) -> -y.
        let q = rpy_quaternion([
            std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_2,
            0.0,
        ]);
        assert!((rotate(&q, &Vec3::z()) + Vec3::y()).norm() < 1e-12);
        assert_eq!(timestamp(12.25), Timestamp::new(12, 250_000_000));
        assert_eq!(timestamp(-3.0), Timestamp::new(0, 0));
    }

    #[test]
    fn the_json_messages_have_what_their_schemas_require() {
        let cmd = CommandEvent {
            header: Header::new("arm", 4, 7.5),
            recognized: Recognized {
                command: Command::Gesture,
                cause: None,
                force_norm_n: 3.0,
                force_rate_n_per_s: 12.0,
                direction: None,
                speed_mps: None,
                start_m: Some([0.0, 0.0, 0.107]),
                stroke_length_m: Some(0.05),
                gesture: Some("ell".into()),
                area_margin_m: None,
                area_margin_sigma_m: None,
            },
        };
        let v = serde_json::to_value(command(&cmd)).unwrap();
        assert_eq!(v["label"], "gesture:ell");
        assert_eq!(
            v["timestamp"],
            serde_json::json!({"sec": 7, "nsec": 500_000_000})
        );
        for (value, schema) in [
            (v, json_schema::<CommandView>()),
            (
                serde_json::to_value(wrench(&WrenchEvent {
                    header: Header::new("arm", 1, 1.0),
                    force_n: [1.0, 2.0, 3.0],
                    moment_nm: [0.0; 3],
                }))
                .unwrap(),
                json_schema::<WrenchView>(),
            ),
        ] {
            let schema: serde_json::Value = serde_json::from_slice(&schema).unwrap();
            assert_eq!(schema["type"], "object", "{schema}");
            let props = schema["properties"].as_object().unwrap();
            let obj = value.as_object().unwrap();
            for key in obj.keys() {
                assert!(props.contains_key(key), "{key} not in {schema}");
            }
            for req in schema["required"].as_array().unwrap() {
                assert!(obj.contains_key(req.as_str().unwrap()), "{req} missing");
            }
            // Nested types are inline: a viewer needs no $ref resolution.
            assert!(!schema.to_string().contains("$ref"), "{schema}");
        }
    }
}
