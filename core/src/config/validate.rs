//! Validation: every value against its documented range (declared with the
//! schema), then what only the whole document can tell (hysteresis, the
//! gesture area on the shell, sensors not on one line, ...), each problem
//! named by its dotted path; and the objects the pipeline runs on, built
//! once.

use super::{ConfigError, NodeConfig, SensingConfig, SourceKind, SurfaceConfig};
use crate::math::{Vec3, rotation_from_rpy};
use crate::recognition::{DefiniteArea, RecognitionParams, StrokeTemplate};
use crate::sensors::{Mounting, SensorLayout, WrenchSolver};
use crate::shell::{Shell, Surface, SurfaceShape, box_surfaces};
use haptic_proto::config::{ContactConfig, TareConfig};
use haptic_proto::schema::{FieldProblem, check_doc};
use haptic_proto::{Command, CommandClass, keys};

/// A validated configuration, as the pipeline's parts.
#[derive(Debug, Clone)]
pub struct NodeSetup {
    pub shell: Shell,
    pub solver: WrenchSolver,
    pub mass: crate::compensation::ShellMass,
    pub tare: TareConfig,
    pub contact: ContactConfig,
    pub recognition: RecognitionParams,
}

/// Checks the live sensing sections (what a gateway pushes) and builds what
/// the pipeline runs on.
pub fn validate_sensing(c: &SensingConfig) -> Result<NodeSetup, ConfigError> {
    let mut v = Validator::default();
    check_doc(c, "", &mut v.problems);
    let setup = build(c, &mut v);
    v.finish(setup)
}

impl NodeConfig {
    /// Checks everything, the node's own sections too, and builds what the
    /// pipeline runs on.
    pub fn validate(&self) -> Result<NodeSetup, ConfigError> {
        let mut v = Validator::default();
        check_doc(self, "", &mut v.problems);
        let setup = build(&self.sensing(), &mut v);
        runtime_checks(self, &mut v);
        envelope_checks(self, &mut v);
        v.finish(setup)
    }
}

#[derive(Default)]
struct Validator {
    problems: Vec<FieldProblem>,
}

impl Validator {
    /// A problem, unless the field already has one (a value out of its
    /// range is said once, not again by every rule it then breaks).
    fn problem(&mut self, field: &str, message: String) {
        if self
            .problems
            .iter()
            .any(|p| p.field == field || field.starts_with(&format!("{}.", p.field)))
        {
            return;
        }
        self.problems.push(FieldProblem {
            field: field.to_owned(),
            message,
        });
    }

    fn finish(self, setup: Option<NodeSetup>) -> Result<NodeSetup, ConfigError> {
        match setup {
            Some(s) if self.problems.is_empty() => Ok(s),
            _ => Err(ConfigError::Invalid(self.problems)),
        }
    }

    /// A direction, normalised (its range, non-zero, is checked with the
    /// schema).
    fn direction(&mut self, field: &str, a: [f64; 3]) -> Option<Vec3> {
        let v = Vec3::from(a);
        let n = v.norm();
        if !(n.is_finite() && n > 1e-9) {
            self.problem(field, "must not be the zero vector".into());
            return None;
        }
        Some(v / n)
    }
}

fn build(c: &SensingConfig, v: &mut Validator) -> Option<NodeSetup> {
    let a = &c.armor;
    let com = Vec3::from(a.center_of_mass_m);
    let surfaces = surfaces(c, v);
    let shell = match surfaces {
        Some(s) => match Shell::new(s, com) {
            Ok(shell) => Some(shell),
            Err(e) => {
                v.problem(
                    "armor.surfaces",
                    format!("{e} (the centre of mass is used as the interior point)"),
                );
                None
            }
        },
        None => None,
    };
    let solver = sensors(c, v);
    let recognition = recognition(c, v, shell.as_ref());
    Some(NodeSetup {
        shell: shell?,
        solver: solver?,
        mass: crate::compensation::ShellMass {
            mass_kg: a.mass_kg,
            center_of_mass: com,
        },
        tare: c.tare.clone(),
        contact: c.contact.clone(),
        recognition: recognition?,
    })
}

fn runtime_checks(c: &NodeConfig, v: &mut Validator) {
    let n = &c.node;
    if let Err(e) = keys::check_id(&n.robot_id) {
        v.problem("node.robot_id", e.to_string());
    }
    for (i, g) in n.gateways.iter().enumerate() {
        if let Err(e) = keys::check_id(g) {
            v.problem(&format!("node.gateways[{i}]"), e.to_string());
        }
    }
    if n.source == SourceKind::NetFt && c.sensors.six_axis.is_none() {
        v.problem(
            "sensors.six_axis",
            "source `netft` is a six-axis sensor: give its pose in sensors.six_axis".into(),
        );
    }
    let r = &c.ros2;
    let ns = r
        .namespace
        .clone()
        .unwrap_or_else(|| haptic_proto::ros2::default_namespace(&n.robot_id));
    if r.enabled
        && let Err(e) = haptic_proto::ros2::rmw::check_name(&ns, "namespace", false)
    {
        let why = if r.namespace.is_some() {
            e.to_string()
        } else {
            format!("{e} (from node.robot_id: set ros2.namespace)")
        };
        v.problem("ros2.namespace", why);
    }
    if let Err(e) = haptic_proto::ros2::rmw::check_name(&r.servo_topic, "topic", false) {
        v.problem("ros2.servo_topic", e.to_string());
    }
    if let Some(p) = &r.pose_topic
        && let Err(e) = haptic_proto::ros2::rmw::check_name(p, "topic", false)
    {
        v.problem("ros2.pose_topic", e.to_string());
    }
    if let Err(e) =
        haptic_proto::ros2::rmw::check_name(&format!("/{}", r.node_name), "node name", false)
            .and_then(|()| {
                if r.node_name.contains('/') {
                    Err(haptic_proto::ros2::rmw::NameError {
                        name: r.node_name.clone(),
                        what: "node name",
                        why: "a node name has no `/`",
                    })
                } else {
                    Ok(())
                }
            })
    {
        v.problem("ros2.node_name", e.to_string());
    }
    if !r
        .frame_id
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "_/-.".contains(c))
    {
        v.problem(
            "ros2.frame_id",
            format!(
                "`{}`: a frame id is letters, digits and `_ / - .`",
                r.frame_id
            ),
        );
    }
    if n.source == SourceKind::Replay && n.replay_file.is_none() {
        v.problem(
            "node.replay_file",
            "source `replay` needs a trace file".into(),
        );
    }
    let a = &c.arm;
    let (lo, hi, home) = (a.bounds_min_m, a.bounds_max_m, a.home_position_m);
    if (0..3).any(|i| lo[i] >= hi[i]) {
        v.problem(
            "arm.bounds_max_m",
            "must be larger than bounds_min_m on every axis".into(),
        );
    } else if (0..3).any(|i| home[i] < lo[i] || home[i] > hi[i]) {
        v.problem("arm.home_position_m", "is outside the bounds".into());
    }
}

/// The sensing sections within the node's safety envelope, and the
/// envelope's own bounds in order.
fn envelope_checks(c: &NodeConfig, v: &mut Validator) {
    let mut problems = Vec::new();
    c.envelope.disorder("envelope", &mut problems);
    if problems.is_empty() {
        c.envelope.breaches(&c.recognition, "", &mut problems);
    }
    for p in problems {
        v.problem(&p.field, p.message);
    }
}

fn surfaces(c: &SensingConfig, v: &mut Validator) -> Option<Vec<Surface>> {
    let mut out = Vec::new();
    let mut ok = true;
    for (i, s) in c.armor.surfaces.iter().enumerate() {
        let field = |k: &str| format!("armor.surfaces[{i}].{k}");
        match s {
            SurfaceConfig::Box(b) => {
                let (lo, hi) = (Vec3::from(b.min_m), Vec3::from(b.max_m));
                if (0..3).any(|k| lo[k] >= hi[k]) {
                    v.problem(
                        &field("max_m"),
                        "must be larger than min_m on every axis".into(),
                    );
                    ok = false;
                    continue;
                }
                let mut faces = box_surfaces(lo, hi);
                for name in &b.untouchable {
                    match faces.iter_mut().find(|f| &f.name == name) {
                        Some(f) => f.touchable = false,
                        None => {
                            v.problem(
                                &field("untouchable"),
                                format!(
                                    "no face `{name}` (faces: right, left, back, front, top, bottom)"
                                ),
                            );
                            ok = false;
                        }
                    }
                }
                out.extend(faces);
            }
            SurfaceConfig::Plane(p) => match v.direction(&field("normal"), p.normal) {
                Some(normal) => out.push(Surface {
                    name: p.name.clone(),
                    shape: SurfaceShape::Plane {
                        normal,
                        offset: p.offset_m,
                    },
                    touchable: p.touchable,
                }),
                None => ok = false,
            },
            SurfaceConfig::Sphere(s) => out.push(Surface {
                name: s.name.clone(),
                shape: SurfaceShape::Sphere {
                    center: Vec3::from(s.center_m),
                    radius: s.radius_m,
                },
                touchable: s.touchable,
            }),
            SurfaceConfig::Cylinder(cy) => match v.direction(&field("axis"), cy.axis) {
                Some(axis) => out.push(Surface {
                    name: cy.name.clone(),
                    shape: SurfaceShape::Cylinder {
                        point: Vec3::from(cy.point_m),
                        axis,
                        radius: cy.radius_m,
                    },
                    touchable: cy.touchable,
                }),
                None => ok = false,
            },
        }
    }
    let mut names: Vec<&str> = out.iter().map(|s| s.name.as_str()).collect();
    names.sort_unstable();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        v.problem(
            "armor.surfaces",
            format!("two surfaces are named `{}`", w[0]),
        );
        ok = false;
    }
    (ok && !out.is_empty()).then_some(out)
}

fn sensors(c: &SensingConfig, v: &mut Validator) -> Option<WrenchSolver> {
    let s = &c.sensors;
    let layout = match (&s.six_axis, s.three_axis.is_empty()) {
        (Some(_), false) => {
            v.problem(
                "sensors",
                "give either three_axis sensors or one six_axis sensor, not both".into(),
            );
            return None;
        }
        (None, true) => {
            v.problem("sensors.three_axis", "no sensors configured".into());
            return None;
        }
        (Some(six), true) => SensorLayout::SixAxis {
            mounting: Mounting {
                position: Vec3::from(six.position_m),
                rotation: rotation_from_rpy(six.rotation_rpy_rad),
            },
            force_noise_n: s.noise_n,
            torque_noise_nm: six.torque_noise_nm,
        },
        (None, false) => {
            if s.three_axis.len() < 3 {
                v.problem(
                    "sensors.three_axis",
                    format!(
                        "{} sensors cannot resolve a moment: at least 3 are needed",
                        s.three_axis.len()
                    ),
                );
                return None;
            }
            let sensors: Vec<Mounting> = s
                .three_axis
                .iter()
                .map(|t| Mounting {
                    position: Vec3::from(t.position_m),
                    rotation: rotation_from_rpy(t.rotation_rpy_rad),
                })
                .collect();
            // Sensors on one line cannot tell a moment about that line.
            let base = sensors[0].position;
            let spread = sensors
                .iter()
                .flat_map(|a| {
                    sensors
                        .iter()
                        .map(move |b| (a.position - base).cross(&(b.position - base)).norm())
                })
                .fold(0.0, f64::max);
            if spread < 1e-6 {
                v.problem(
                    "sensors.three_axis",
                    "the sensors lie on one line: the moment about it is unobservable".into(),
                );
                return None;
            }
            SensorLayout::ThreeAxis {
                sensors,
                noise_n: s.noise_n,
            }
        }
    };
    Some(WrenchSolver::new(layout))
}

fn recognition(
    c: &SensingConfig,
    v: &mut Validator,
    shell: Option<&Shell>,
) -> Option<RecognitionParams> {
    let r = &c.recognition;
    if r.release_threshold_n >= r.contact_threshold_n {
        v.problem(
            "recognition.release_threshold_n",
            format!(
                "must be below contact_threshold_n ({} N) for hysteresis",
                r.contact_threshold_n
            ),
        );
    }
    if r.emergency_force_n <= r.contact_threshold_n {
        v.problem(
            "recognition.emergency_force_n",
            format!(
                "must be above contact_threshold_n ({} N)",
                r.contact_threshold_n
            ),
        );
    }
    if r.command_force_n < r.contact_threshold_n {
        v.problem(
            "recognition.command_force_n",
            format!(
                "must be at least contact_threshold_n ({} N)",
                r.contact_threshold_n
            ),
        );
    }
    if r.onset_max_s < r.onset_s {
        v.problem(
            "recognition.onset_max_s",
            format!("must be at least onset_s ({} s)", r.onset_s),
        );
    }
    let a = &r.definite_area;
    let center = Vec3::from(a.center_m);
    let normal = v.direction("recognition.definite_area.normal", a.normal);
    let u = v.direction("recognition.definite_area.u_axis", a.u_axis);
    if let (Some(n), Some(u)) = (normal, u)
        && n.dot(&u).abs() > 1e-6
    {
        v.problem(
            "recognition.definite_area.u_axis",
            "must be perpendicular to the normal".into(),
        );
    }
    if let Some(shell) = shell {
        let (d, _) = shell.signed_distance(&center);
        if d.abs() > a.plane_tolerance_m {
            v.problem(
                "recognition.definite_area.center_m",
                format!("is {:.1} mm off the shell's surface", d * 1000.0),
            );
        }
    }
    let mut templates = Vec::new();
    for (i, t) in r.stroke.templates.iter().enumerate() {
        let field = format!("recognition.stroke.templates[{i}]");
        if t.command.class() != CommandClass::Gesture || t.command == Command::Gesture {
            v.problem(
                &format!("{field}.command"),
                format!(
                    "`{}` is not one of the paper's strokes (move_left, move_right, go_forward, go_backward; taught gestures go in recognition.stroke.taught)",
                    t.command
                ),
            );
            continue;
        }
        match StrokeTemplate::new(t.command, t.path.clone()) {
            Some(tpl) => templates.push(tpl),
            None => v.problem(
                &format!("{field}.path"),
                "needs at least two points with distinct ends".into(),
            ),
        }
    }
    for (i, t) in r.stroke.taught.iter().enumerate() {
        let field = format!("recognition.stroke.taught[{i}]");
        if r.stroke.taught[..i].iter().any(|o| o.name == t.name) {
            v.problem(
                &format!("{field}.name"),
                format!("a gesture named `{}` is taught already", t.name),
            );
            continue;
        }
        let Some(tpl) = StrokeTemplate::taught(&t.name, t.path.clone()) else {
            v.problem(
                &format!("{field}.path"),
                "needs at least two points and a length".into(),
            );
            continue;
        };
        if let Some((other, d)) = templates
            .iter()
            .map(|o: &StrokeTemplate| (o, tpl.shape().distance(o.shape())))
            .find(|(_, d)| *d < r.stroke.min_taught_separation)
        {
            v.problem(
                &format!("{field}.path"),
                format!(
                    "is {d:.2} from `{}` (mean distance in path lengths): taught templates must be at least {:.2} (min_taught_separation) from every other",
                    other.label(),
                    r.stroke.min_taught_separation
                ),
            );
            continue;
        }
        templates.push(tpl);
    }
    Some(RecognitionParams {
        config: r.clone(),
        area: DefiniteArea {
            center,
            normal: normal?,
            u_axis: u?,
            radius_m: a.radius_m,
            plane_tolerance_m: a.plane_tolerance_m,
        },
        templates,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{SixAxisConfig, SphereSurface};

    #[test]
    fn taught_templates_are_named_apart_and_built_in_ones_are_the_papers() {
        use haptic_proto::config::TaughtConfig;
        let mut c = NodeConfig::default();
        c.recognition.stroke.templates[0].command = Command::Gesture;
        let ell = vec![[0.0, 0.0], [0.03, 0.0], [0.03, 0.03]];
        for name in ["ell", "ell", "not ok"] {
            c.recognition.stroke.taught.push(TaughtConfig {
                name: name.into(),
                path: ell.clone(),
            });
        }
        // A straight line taught is a built-in one again.
        c.recognition.stroke.taught.push(TaughtConfig {
            name: "right".into(),
            path: vec![[0.0, 0.0], [0.04, 0.001]],
        });
        let err = c.validate().unwrap_err();
        let text: Vec<String> = err.problems().iter().map(ToString::to_string).collect();
        let has = |field: &str, what: &str| {
            text.iter()
                .any(|t| t.starts_with(field) && t.contains(what))
        };
        assert!(
            has("recognition.stroke.templates[0].command", "paper's strokes"),
            "{text:?}"
        );
        assert!(
            has("recognition.stroke.taught[1].name", "taught already"),
            "{text:?}"
        );
        assert!(
            has("recognition.stroke.taught[2].name", "not ' '"),
            "{text:?}"
        );
        assert!(
            has("recognition.stroke.taught[3].path", "from `move_right`"),
            "{text:?}"
        );
        assert!(
            !text
                .iter()
                .any(|t| t.starts_with("recognition.stroke.taught[0]")),
            "{text:?}"
        );
    }

    #[test]
    fn the_defaults_are_the_papers_armor_and_valid() {
        let setup = NodeConfig::default().validate().unwrap();
        assert_eq!(setup.shell.surfaces().len(), 6);
        assert_eq!(setup.solver.channels(), 9);
        assert_eq!(setup.recognition.emergency_force_n, 25.0);
        assert_eq!(setup.recognition.templates.len(), 4);
    }

    #[test]
    fn the_safety_envelope_bounds_what_may_be_pushed_and_the_file_itself() {
        let base = NodeConfig::default();
        let mut sensing = base.sensing();
        sensing.recognition.emergency_force_n = 100.0;
        sensing.recognition.following.gain_mps_per_n = 0.5;
        let err = base.with_sensing(sensing).validate().unwrap_err();
        let text: Vec<String> = err.problems().iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "recognition.emergency_force_n: 100 is above this node's safety envelope (envelope.max_emergency_force_n = 50)",
                "recognition.following.gain_mps_per_n: 0.5 is above this node's safety envelope (envelope.max_follow_gain_mps_per_n = 0.05)",
            ]
        );
        let mut sensing = base.sensing();
        sensing.recognition.contact_threshold_n = 0.05;
        sensing.recognition.release_threshold_n = 0.03;
        let err = base.with_sensing(sensing).validate().unwrap_err();
        assert!(
            err.to_string().contains(
                "recognition.contact_threshold_n: 0.05 is below this node's safety envelope (envelope.min_contact_threshold_n = 0.2)"
            ),
            "{err}"
        );
        // The envelope's own bounds must be in order.
        let mut c = NodeConfig::default();
        c.envelope.min_emergency_force_n = 60.0;
        let err = c.validate().unwrap_err();
        assert!(
            err.to_string()
                .contains("envelope.min_emergency_force_n: must not be above envelope.max_emergency_force_n (50)"),
            "{err}"
        );
    }

    #[test]
    fn every_problem_is_reported_with_its_field_once() {
        let mut cfg = NodeConfig::default();
        cfg.recognition.release_threshold_n = 0.9;
        cfg.recognition.following.max_speed_mps = 1.0;
        cfg.recognition.emergency_force_n = 1e308;
        cfg.sensors.three_axis.truncate(2);
        cfg.recognition.definite_area.center_m = [0.0, 0.0, 0.2];
        cfg.node.robot_id = "a/b".into();
        let err = cfg.validate().unwrap_err();
        let fields: Vec<&str> = err.problems().iter().map(|p| p.field.as_str()).collect();
        for want in [
            "recognition.release_threshold_n",
            "recognition.following.max_speed_mps",
            "recognition.emergency_force_n",
            "sensors.three_axis",
            "recognition.definite_area.center_m",
            "node.robot_id",
        ] {
            assert_eq!(
                fields.iter().filter(|f| **f == want).count(),
                1,
                "{want} in {fields:?}"
            );
        }
        let text = err.to_string();
        assert!(
            text.contains("recognition.emergency_force_n: must be in (0, 150], got 1e308"),
            "{text}"
        );
        assert!(text.contains("hand-guiding limit"), "{text}");
    }

    #[test]
    fn a_curved_shell_and_a_six_axis_sensor_validate() {
        let mut c = SensingConfig::default();
        c.armor.center_of_mass_m = [0.0, 0.0, 0.04];
        c.armor.surfaces = vec![SurfaceConfig::Sphere(SphereSurface {
            name: "dome".into(),
            center_m: [0.0, 0.0, 0.0],
            radius_m: 0.06,
            touchable: true,
        })];
        c.armor
            .surfaces
            .push(SurfaceConfig::Plane(crate::config::PlaneSurface {
                name: "bottom".into(),
                normal: [0.0, 0.0, -1.0],
                offset_m: 0.0,
                touchable: false,
            }));
        c.sensors.three_axis.clear();
        c.sensors.six_axis = Some(SixAxisConfig::default());
        c.recognition.definite_area.center_m = [0.0, 0.0, 0.06];
        let setup = validate_sensing(&c).unwrap();
        assert_eq!(setup.solver.channels(), 6);
        assert_eq!(setup.shell.surfaces().len(), 2);
    }
}
