//! The node's configuration: typed, documented in `config/node.toml`,
//! validated once into the objects the pipeline runs on.
//!
//! Every field has the paper's armor as its default, so an empty file is a
//! valid configuration. Unknown keys are refused (a typo must not silently
//! fall back to a default). [`NodeConfig::validate`] checks the whole file and
//! names each bad field by its dotted path.

use crate::compensation::{ShellMass, TareParams};
use crate::contact::ContactParams;
use crate::math::{Vec3, rotation_from_rpy};
use crate::recognition::{
    DefiniteArea, FollowParams, RecognitionParams, StrokeParams, StrokeTemplate,
};
use crate::sensors::{Mounting, SensorLayout, WrenchSolver};
use crate::shell::{Shell, Surface, SurfaceShape, box_surfaces};
use haptic_proto::{Command, CommandClass};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// The whole node configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct NodeConfig {
    pub armor: ArmorConfig,
    pub sensors: SensorsConfig,
    pub tare: TareConfig,
    pub contact: ContactConfig,
    pub recognition: RecognitionConfig,
    /// The live node (`haptic-node run`); ignored by replay and simulate.
    pub node: RuntimeConfig,
    /// The arm; the simulated one uses all of it.
    pub arm: ArmConfig,
    /// The simulated armor's sensors (source `sim`).
    pub sim: SimConfig,
}

/// Where the live node's sensor readings come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// The simulated armor, touched over Zenoh.
    Sim,
    /// A recorded trace (`node.replay_file`), played in real time.
    Replay,
    /// Raw readings published by an external driver on `robot/<id>/sensors`.
    Zenoh,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeConfig {
    /// One key chunk: letters, digits, `_` and `-`.
    pub robot_id: String,
    /// Sensing loop rate, Hz.
    pub rate_hz: f64,
    pub source: SourceKind,
    /// For source `replay`.
    pub replay_file: Option<String>,
    /// Contact updates are published at most this often (start and end always), Hz.
    pub contact_rate_hz: f64,
    pub state_rate_hz: f64,
    pub wrench_rate_hz: f64,
    /// A network goal is abandoned when its source's liveliness is gone this long, s.
    pub deadman_timeout_s: f64,
    /// Follow along the full 3-D force instead of the recognized axis.
    pub follow_full_3d: bool,
    /// Sensor faults: saturation level (N), frozen time (s), silence (s).
    pub saturation_n: f64,
    pub stuck_s: f64,
    pub no_data_s: f64,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            robot_id: "robot-1".into(),
            rate_hz: 1000.0,
            source: SourceKind::Sim,
            replay_file: None,
            contact_rate_hz: 100.0,
            state_rate_hz: 50.0,
            wrench_rate_hz: 100.0,
            deadman_timeout_s: 0.5,
            follow_full_3d: false,
            saturation_n: 200.0,
            stuck_s: 0.1,
            no_data_s: 0.05,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmConfig {
    /// The armor frame's pose at start, workspace frame.
    pub home_position_m: [f64; 3],
    pub home_rpy_rad: [f64; 3],
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub max_angular_speed_rad_s: f64,
    pub bounds_min_m: [f64; 3],
    pub bounds_max_m: [f64; 3],
}

impl Default for ArmConfig {
    fn default() -> Self {
        ArmConfig {
            home_position_m: [0.3, 0.4, 0.3],
            home_rpy_rad: [0.0; 3],
            max_speed_mps: 0.25,
            max_accel_mps2: 1.0,
            max_angular_speed_rad_s: 1.0,
            bounds_min_m: [-0.6, 0.1, 0.05],
            bounds_max_m: [0.6, 0.8, 0.8],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    pub noise_n: f64,
    pub bias_n: f64,
    pub gain_error: f64,
    pub seed: u64,
    /// A scenario played once at start-up.
    pub startup_scenario: Option<String>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            noise_n: 0.02,
            bias_n: 0.3,
            gain_error: 0.0,
            seed: 1,
            startup_scenario: None,
        }
    }
}

/// The shell: its surfaces and mass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmorConfig {
    pub mass_kg: f64,
    /// Centre of mass, armor frame.
    pub center_of_mass_m: [f64; 3],
    /// The convex regions whose intersection is the shell.
    pub surfaces: Vec<SurfaceConfig>,
}

impl Default for ArmorConfig {
    fn default() -> Self {
        ArmorConfig {
            mass_kg: 0.313,
            center_of_mass_m: [0.0, 0.0, 0.0535],
            surfaces: vec![SurfaceConfig::Box {
                min_m: [-0.100, -0.0505, 0.0],
                max_m: [0.100, 0.0505, 0.107],
                untouchable: Vec::new(),
            }],
        }
    }
}

/// One bounding region of the shell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SurfaceConfig {
    /// An axis-aligned box: faces `right` (+x), `left`, `back` (+y),
    /// `front`, `top` (+z), `bottom`.
    Box {
        min_m: [f64; 3],
        max_m: [f64; 3],
        /// Names of faces that cannot be touched.
        #[serde(default)]
        untouchable: Vec<String>,
    },
    /// The half-space `normal . P <= offset_m`, normal pointing out.
    Plane {
        name: String,
        normal: [f64; 3],
        offset_m: f64,
        #[serde(default = "yes")]
        touchable: bool,
    },
    Sphere {
        name: String,
        center_m: [f64; 3],
        radius_m: f64,
        #[serde(default = "yes")]
        touchable: bool,
    },
    /// An infinite cylinder; close it with planes.
    Cylinder {
        name: String,
        point_m: [f64; 3],
        axis: [f64; 3],
        radius_m: f64,
        #[serde(default = "yes")]
        touchable: bool,
    },
}

fn yes() -> bool {
    true
}

/// The sensors: three-axis ones, or one six-axis force/torque sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// 1-sigma noise per force axis, N.
    pub noise_n: f64,
    /// Three-axis sensors (at least three, not on one line).
    pub three_axis: Vec<ThreeAxisConfig>,
    /// A six-axis sensor instead.
    pub six_axis: Option<SixAxisConfig>,
}

impl Default for SensorsConfig {
    fn default() -> Self {
        let at = |x, y| ThreeAxisConfig {
            position_m: [x, y, 0.0],
            rotation_rpy_rad: [0.0; 3],
        };
        SensorsConfig {
            noise_n: 0.02,
            three_axis: vec![at(0.080, 0.0), at(-0.080, 0.040), at(-0.080, -0.040)],
            six_axis: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThreeAxisConfig {
    pub position_m: [f64; 3],
    /// Sensor frame to armor frame, roll-pitch-yaw.
    #[serde(default)]
    pub rotation_rpy_rad: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SixAxisConfig {
    pub position_m: [f64; 3],
    #[serde(default)]
    pub rotation_rpy_rad: [f64; 3],
    /// 1-sigma torque noise per axis, N m.
    pub torque_noise_nm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TareConfig {
    pub window_s: f64,
    pub stillness_std_n: f64,
    pub stillness_std_nm: f64,
    pub drift_time_constant_s: f64,
}

impl Default for TareConfig {
    fn default() -> Self {
        TareConfig {
            window_s: 0.1,
            stillness_std_n: 0.15,
            stillness_std_nm: 0.015,
            drift_time_constant_s: 5.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    pub min_locate_force_n: f64,
    pub max_miss_m: f64,
    pub multi_contact_sigmas: f64,
    pub multi_contact_floor_nm: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            min_locate_force_n: 0.3,
            max_miss_m: 0.02,
            multi_contact_sigmas: 5.0,
            multi_contact_floor_nm: 0.002,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecognitionConfig {
    pub contact_threshold_n: f64,
    pub release_threshold_n: f64,
    pub contact_debounce_s: f64,
    pub release_hold_s: f64,
    pub force_filter_s: f64,
    pub emergency_force_n: f64,
    pub emergency_force_rate_n_per_s: f64,
    pub force_rate_window_s: f64,
    pub command_force_n: f64,
    pub onset_s: f64,
    pub onset_max_s: f64,
    pub onset_sigma_m: f64,
    pub definite_area: DefiniteAreaConfig,
    pub following: FollowingConfig,
    pub stroke: StrokeConfig,
}

impl Default for RecognitionConfig {
    fn default() -> Self {
        RecognitionConfig {
            contact_threshold_n: 0.5,
            release_threshold_n: 0.3,
            contact_debounce_s: 0.002,
            release_hold_s: 0.015,
            force_filter_s: 0.004,
            emergency_force_n: 25.0,
            emergency_force_rate_n_per_s: 400.0,
            force_rate_window_s: 0.003,
            command_force_n: 0.8,
            onset_s: 0.03,
            onset_max_s: 0.08,
            onset_sigma_m: 0.003,
            definite_area: DefiniteAreaConfig::default(),
            following: FollowingConfig::default(),
            stroke: StrokeConfig::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DefiniteAreaConfig {
    pub center_m: [f64; 3],
    pub normal: [f64; 3],
    pub u_axis: [f64; 3],
    pub radius_m: f64,
    pub plane_tolerance_m: f64,
}

impl Default for DefiniteAreaConfig {
    fn default() -> Self {
        DefiniteAreaConfig {
            center_m: [0.0, 0.0, 0.107],
            normal: [0.0, 0.0, 1.0],
            u_axis: [1.0, 0.0, 0.0],
            radius_m: 0.035,
            plane_tolerance_m: 0.01,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowingConfig {
    pub gain_mps_per_n: f64,
    pub max_speed_mps: f64,
    pub min_dominance: f64,
}

impl Default for FollowingConfig {
    fn default() -> Self {
        FollowingConfig {
            gain_mps_per_n: 0.02,
            max_speed_mps: 0.25,
            min_dominance: 0.6,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrokeConfig {
    pub smoothing_s: f64,
    pub min_length_m: f64,
    pub max_lateral_ratio: f64,
    pub max_template_distance: f64,
    pub min_template_margin: f64,
    pub templates: Vec<TemplateConfig>,
}

impl Default for StrokeConfig {
    fn default() -> Self {
        let tpl = |command, end| TemplateConfig {
            command,
            path: vec![[0.0, 0.0], end],
        };
        StrokeConfig {
            smoothing_s: 0.02,
            min_length_m: 0.02,
            max_lateral_ratio: 0.2,
            max_template_distance: 0.3,
            min_template_margin: 0.05,
            templates: vec![
                tpl(Command::MoveLeft, [-1.0, 0.0]),
                tpl(Command::MoveRight, [1.0, 0.0]),
                tpl(Command::GoForward, [0.0, -1.0]),
                tpl(Command::GoBackward, [0.0, 1.0]),
            ],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateConfig {
    pub command: Command,
    /// Polyline in definite-area coordinates (u, v); only its shape matters.
    pub path: Vec<[f64; 2]>,
}

/// One thing wrong with a configuration, with the dotted path of the field.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub field: String,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The cause follows in the error's source chain.
    #[error("cannot read {path}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("bad override `{item}`: {message}")]
    Override { item: String, message: String },
    #[error("invalid configuration:\n{}", .0.iter().map(|p| format!("  - {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid(Vec<Problem>),
}

impl ConfigError {
    /// The individual problems, for an invalid configuration.
    pub fn problems(&self) -> &[Problem] {
        match self {
            ConfigError::Invalid(p) => p,
            _ => &[],
        }
    }
}

impl NodeConfig {
    /// Parses TOML text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<NodeConfig, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })
    }

    /// Reads a TOML file, applying `key=value` overrides (dotted keys, TOML
    /// values; a bare word counts as a string) before typing it.
    pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<NodeConfig, ConfigError> {
        let (text, origin) = match path {
            Some(p) => (
                std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
                    path: p.display().to_string(),
                    source,
                })?,
                p.display().to_string(),
            ),
            None => (String::new(), "defaults".to_owned()),
        };
        let mut value: toml::Table = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            origin: origin.clone(),
            message: e.to_string(),
        })?;
        for item in overrides {
            apply_override(&mut value, item)?;
        }
        NodeConfig::deserialize(toml::Value::Table(value)).map_err(|e| ConfigError::Parse {
            origin: if overrides.is_empty() {
                origin
            } else {
                format!("{origin} with overrides")
            },
            message: e.to_string(),
        })
    }

    /// The configuration as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks everything and builds what the pipeline runs on.
    pub fn validate(&self) -> Result<NodeSetup, ConfigError> {
        let mut v = Validator::default();
        let setup = self.build(&mut v);
        match (setup, v.problems.is_empty()) {
            (Some(s), true) => Ok(s),
            _ => Err(ConfigError::Invalid(v.problems)),
        }
    }

    fn build(&self, v: &mut Validator) -> Option<NodeSetup> {
        let a = &self.armor;
        v.positive("armor.mass_kg", a.mass_kg, true);
        let com = v.vec3("armor.center_of_mass_m", a.center_of_mass_m);
        let surfaces = self.surfaces(v);
        let shell = match (surfaces, com) {
            (Some(s), Some(c)) => match Shell::new(s, c) {
                Ok(shell) => Some(shell),
                Err(e) => {
                    v.problem(
                        "armor.surfaces",
                        format!("{e} (the centre of mass is used as the interior point)"),
                    );
                    None
                }
            },
            _ => None,
        };
        let solver = self.sensors(v);
        let t = &self.tare;
        v.positive("tare.window_s", t.window_s, false);
        v.positive("tare.stillness_std_n", t.stillness_std_n, false);
        v.positive("tare.stillness_std_nm", t.stillness_std_nm, false);
        v.positive("tare.drift_time_constant_s", t.drift_time_constant_s, false);
        if let Some(s) = &solver {
            // A stillness band inside the noise would never tare.
            let c = s.noise_covariance();
            let sd_f = (0..3).map(|i| c[(i, i)].sqrt()).fold(0.0, f64::max);
            if t.stillness_std_n < 1.5 * sd_f {
                v.problem(
                    "tare.stillness_std_n",
                    format!("{} N is inside the sensor noise of the summed force ({sd_f:.3} N): raise it or lower sensors.noise_n", t.stillness_std_n),
                );
            }
        }
        let c = &self.contact;
        v.positive("contact.min_locate_force_n", c.min_locate_force_n, false);
        v.positive("contact.max_miss_m", c.max_miss_m, true);
        v.positive(
            "contact.multi_contact_sigmas",
            c.multi_contact_sigmas,
            false,
        );
        v.positive(
            "contact.multi_contact_floor_nm",
            c.multi_contact_floor_nm,
            true,
        );
        let recognition = self.recognition(v, shell.as_ref());
        self.runtime_checks(v);
        let shell = shell?;
        let solver = solver?;
        let recognition = recognition?;
        Some(NodeSetup {
            contact: ContactParams {
                min_locate_force_n: c.min_locate_force_n,
                max_miss_m: c.max_miss_m,
                multi_contact_sigmas: c.multi_contact_sigmas,
                multi_contact_floor_nm: c.multi_contact_floor_nm,
            },
            tare: TareParams {
                window_s: t.window_s,
                stillness_std_n: t.stillness_std_n,
                stillness_std_nm: t.stillness_std_nm,
                drift_time_constant_s: t.drift_time_constant_s,
            },
            mass: ShellMass {
                mass_kg: a.mass_kg,
                center_of_mass: com?,
            },
            shell,
            solver,
            recognition,
        })
    }

    fn runtime_checks(&self, v: &mut Validator) {
        let n = &self.node;
        if let Err(e) = haptic_proto::keys::check_id(&n.robot_id) {
            v.problem("node.robot_id", e.to_string());
        }
        if !(n.rate_hz.is_finite() && (10.0..=10_000.0).contains(&n.rate_hz)) {
            v.problem(
                "node.rate_hz",
                format!("must be within 10..10000 Hz, got {}", n.rate_hz),
            );
        }
        for (f, x) in [
            ("node.contact_rate_hz", n.contact_rate_hz),
            ("node.state_rate_hz", n.state_rate_hz),
            ("node.wrench_rate_hz", n.wrench_rate_hz),
            ("node.deadman_timeout_s", n.deadman_timeout_s),
            ("node.saturation_n", n.saturation_n),
            ("node.stuck_s", n.stuck_s),
            ("node.no_data_s", n.no_data_s),
        ] {
            v.positive(f, x, false);
        }
        if n.source == SourceKind::Replay && n.replay_file.is_none() {
            v.problem(
                "node.replay_file",
                "source `replay` needs a trace file".into(),
            );
        }
        let a = &self.arm;
        v.positive("arm.max_speed_mps", a.max_speed_mps, false);
        if a.max_speed_mps > 0.25 {
            v.problem(
                "arm.max_speed_mps",
                "above 0.25 m/s, the hand-guiding limit of ISO 10218-1".into(),
            );
        }
        v.positive("arm.max_accel_mps2", a.max_accel_mps2, false);
        v.positive(
            "arm.max_angular_speed_rad_s",
            a.max_angular_speed_rad_s,
            false,
        );
        let (lo, hi, home) = (
            v.vec3("arm.bounds_min_m", a.bounds_min_m),
            v.vec3("arm.bounds_max_m", a.bounds_max_m),
            v.vec3("arm.home_position_m", a.home_position_m),
        );
        v.vec3("arm.home_rpy_rad", a.home_rpy_rad);
        if let (Some(lo), Some(hi), Some(home)) = (lo, hi, home) {
            if (0..3).any(|i| lo[i] >= hi[i]) {
                v.problem(
                    "arm.bounds_max_m",
                    "must be larger than bounds_min_m on every axis".into(),
                );
            } else if (0..3).any(|i| home[i] < lo[i] || home[i] > hi[i]) {
                v.problem("arm.home_position_m", "is outside the bounds".into());
            }
        }
        let s = &self.sim;
        v.positive("sim.noise_n", s.noise_n, true);
        v.positive("sim.bias_n", s.bias_n, true);
        v.positive("sim.gain_error", s.gain_error, true);
    }

    fn surfaces(&self, v: &mut Validator) -> Option<Vec<Surface>> {
        let mut out = Vec::new();
        let mut ok = true;
        if self.armor.surfaces.is_empty() {
            v.problem("armor.surfaces", "at least one surface is needed".into());
            return None;
        }
        for (i, s) in self.armor.surfaces.iter().enumerate() {
            let field = |k: &str| format!("armor.surfaces[{i}].{k}");
            match s {
                SurfaceConfig::Box {
                    min_m,
                    max_m,
                    untouchable,
                } => {
                    let (Some(lo), Some(hi)) = (
                        v.vec3(&field("min_m"), *min_m),
                        v.vec3(&field("max_m"), *max_m),
                    ) else {
                        ok = false;
                        continue;
                    };
                    if (0..3).any(|k| lo[k] >= hi[k]) {
                        v.problem(
                            &field("max_m"),
                            "must be larger than min_m on every axis".into(),
                        );
                        ok = false;
                        continue;
                    }
                    let mut faces = box_surfaces(lo, hi);
                    for name in untouchable {
                        match faces.iter_mut().find(|f| &f.name == name) {
                            Some(f) => f.touchable = false,
                            None => {
                                v.problem(&field("untouchable"), format!("no face `{name}` (faces: right, left, back, front, top, bottom)"));
                                ok = false;
                            }
                        }
                    }
                    out.extend(faces);
                }
                SurfaceConfig::Plane {
                    name,
                    normal,
                    offset_m,
                    touchable,
                } => {
                    let n = v.direction(&field("normal"), *normal);
                    if !offset_m.is_finite() {
                        v.problem(&field("offset_m"), "must be finite".into());
                    }
                    match n {
                        Some(normal) if offset_m.is_finite() => out.push(Surface {
                            name: name.clone(),
                            shape: SurfaceShape::Plane {
                                normal,
                                offset: *offset_m,
                            },
                            touchable: *touchable,
                        }),
                        _ => ok = false,
                    }
                }
                SurfaceConfig::Sphere {
                    name,
                    center_m,
                    radius_m,
                    touchable,
                } => {
                    let c = v.vec3(&field("center_m"), *center_m);
                    let r = v.positive(&field("radius_m"), *radius_m, false);
                    match (c, r) {
                        (Some(center), true) => out.push(Surface {
                            name: name.clone(),
                            shape: SurfaceShape::Sphere {
                                center,
                                radius: *radius_m,
                            },
                            touchable: *touchable,
                        }),
                        _ => ok = false,
                    }
                }
                SurfaceConfig::Cylinder {
                    name,
                    point_m,
                    axis,
                    radius_m,
                    touchable,
                } => {
                    let p = v.vec3(&field("point_m"), *point_m);
                    let a = v.direction(&field("axis"), *axis);
                    let r = v.positive(&field("radius_m"), *radius_m, false);
                    match (p, a, r) {
                        (Some(point), Some(axis), true) => out.push(Surface {
                            name: name.clone(),
                            shape: SurfaceShape::Cylinder {
                                point,
                                axis,
                                radius: *radius_m,
                            },
                            touchable: *touchable,
                        }),
                        _ => ok = false,
                    }
                }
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
        ok.then_some(out)
    }

    fn sensors(&self, v: &mut Validator) -> Option<WrenchSolver> {
        let s = &self.sensors;
        v.positive("sensors.noise_n", s.noise_n, false);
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
            (Some(six), true) => {
                let p = v.vec3("sensors.six_axis.position_m", six.position_m);
                let r = v.vec3("sensors.six_axis.rotation_rpy_rad", six.rotation_rpy_rad);
                v.positive(
                    "sensors.six_axis.torque_noise_nm",
                    six.torque_noise_nm,
                    false,
                );
                SensorLayout::SixAxis {
                    mounting: Mounting {
                        position: p?,
                        rotation: rotation_from_rpy(r?.into()),
                    },
                    force_noise_n: s.noise_n,
                    torque_noise_nm: six.torque_noise_nm,
                }
            }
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
                let mut sensors = Vec::new();
                for (i, t) in s.three_axis.iter().enumerate() {
                    let p = v.vec3(&format!("sensors.three_axis[{i}].position_m"), t.position_m);
                    let r = v.vec3(
                        &format!("sensors.three_axis[{i}].rotation_rpy_rad"),
                        t.rotation_rpy_rad,
                    );
                    sensors.push(Mounting {
                        position: p?,
                        rotation: rotation_from_rpy(r?.into()),
                    });
                }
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

    fn recognition(&self, v: &mut Validator, shell: Option<&Shell>) -> Option<RecognitionParams> {
        let r = &self.recognition;
        let ok_contact = v.positive(
            "recognition.contact_threshold_n",
            r.contact_threshold_n,
            false,
        );
        let ok_release = v.positive(
            "recognition.release_threshold_n",
            r.release_threshold_n,
            false,
        );
        if ok_contact && ok_release && r.release_threshold_n >= r.contact_threshold_n {
            v.problem(
                "recognition.release_threshold_n",
                format!(
                    "must be below contact_threshold_n ({} N) for hysteresis",
                    r.contact_threshold_n
                ),
            );
        }
        if r.emergency_force_n <= r.contact_threshold_n || !r.emergency_force_n.is_finite() {
            v.problem(
                "recognition.emergency_force_n",
                format!(
                    "must be finite and above contact_threshold_n ({} N)",
                    r.contact_threshold_n
                ),
            );
        }
        v.positive(
            "recognition.emergency_force_rate_n_per_s",
            r.emergency_force_rate_n_per_s,
            false,
        );
        v.positive("recognition.contact_debounce_s", r.contact_debounce_s, true);
        v.positive("recognition.release_hold_s", r.release_hold_s, true);
        v.positive("recognition.force_filter_s", r.force_filter_s, false);
        v.positive(
            "recognition.force_rate_window_s",
            r.force_rate_window_s,
            false,
        );
        if r.force_rate_window_s > 0.05 {
            v.problem(
                "recognition.force_rate_window_s",
                "longer than 50 ms would blur the slap an emergency must catch".into(),
            );
        }
        if !(r.command_force_n.is_finite() && r.command_force_n >= r.contact_threshold_n) {
            v.problem(
                "recognition.command_force_n",
                format!(
                    "must be at least contact_threshold_n ({} N)",
                    r.contact_threshold_n
                ),
            );
        }
        v.positive("recognition.onset_s", r.onset_s, false);
        v.positive("recognition.onset_sigma_m", r.onset_sigma_m, false);
        if !(r.onset_max_s.is_finite() && r.onset_max_s >= r.onset_s) {
            v.problem(
                "recognition.onset_max_s",
                format!("must be at least onset_s ({} s)", r.onset_s),
            );
        }
        let a = &r.definite_area;
        let center = v.vec3("recognition.definite_area.center_m", a.center_m);
        let normal = v.direction("recognition.definite_area.normal", a.normal);
        let u = v.direction("recognition.definite_area.u_axis", a.u_axis);
        v.positive("recognition.definite_area.radius_m", a.radius_m, false);
        v.positive(
            "recognition.definite_area.plane_tolerance_m",
            a.plane_tolerance_m,
            false,
        );
        if let (Some(n), Some(u)) = (normal, u) {
            if n.dot(&u).abs() > 1e-6 {
                v.problem(
                    "recognition.definite_area.u_axis",
                    "must be perpendicular to the normal".into(),
                );
            }
        }
        if let (Some(c), Some(shell)) = (center, shell) {
            let (d, _) = shell.signed_distance(&c);
            if d.abs() > a.plane_tolerance_m {
                v.problem(
                    "recognition.definite_area.center_m",
                    format!("is {:.1} mm off the shell's surface", d * 1000.0),
                );
            }
        }
        let f = &r.following;
        v.positive(
            "recognition.following.gain_mps_per_n",
            f.gain_mps_per_n,
            true,
        );
        v.positive(
            "recognition.following.max_speed_mps",
            f.max_speed_mps,
            false,
        );
        if f.max_speed_mps > 0.25 {
            v.problem(
                "recognition.following.max_speed_mps",
                "above 0.25 m/s, the hand-guiding limit of ISO 10218-1".into(),
            );
        }
        if !(f.min_dominance > 0.0 && f.min_dominance <= 1.0) {
            v.problem(
                "recognition.following.min_dominance",
                "must be in (0, 1]".into(),
            );
        }
        let s = &r.stroke;
        v.positive("recognition.stroke.smoothing_s", s.smoothing_s, false);
        v.positive("recognition.stroke.min_length_m", s.min_length_m, false);
        v.positive(
            "recognition.stroke.max_lateral_ratio",
            s.max_lateral_ratio,
            false,
        );
        v.positive(
            "recognition.stroke.max_template_distance",
            s.max_template_distance,
            false,
        );
        v.positive(
            "recognition.stroke.min_template_margin",
            s.min_template_margin,
            true,
        );
        let mut templates = Vec::new();
        for (i, t) in s.templates.iter().enumerate() {
            let field = format!("recognition.stroke.templates[{i}]");
            if t.command.class() != CommandClass::Gesture {
                v.problem(
                    &format!("{field}.command"),
                    format!("`{}` is not a gesture command", t.command),
                );
                continue;
            }
            if t.path.iter().flatten().any(|c| !c.is_finite()) {
                v.problem(
                    &format!("{field}.path"),
                    "has a non-finite coordinate".into(),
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
        Some(RecognitionParams {
            contact_threshold_n: r.contact_threshold_n,
            release_threshold_n: r.release_threshold_n,
            contact_debounce_s: r.contact_debounce_s,
            release_hold_s: r.release_hold_s,
            force_filter_s: r.force_filter_s,
            emergency_force_n: r.emergency_force_n,
            emergency_force_rate_n_per_s: r.emergency_force_rate_n_per_s,
            force_rate_window_s: r.force_rate_window_s,
            command_force_n: r.command_force_n,
            onset_s: r.onset_s,
            onset_max_s: r.onset_max_s,
            onset_sigma_m: r.onset_sigma_m,
            definite_area: DefiniteArea {
                center: center?,
                normal: normal?,
                u_axis: u?,
                radius_m: a.radius_m,
                plane_tolerance_m: a.plane_tolerance_m,
            },
            following: FollowParams {
                gain_mps_per_n: f.gain_mps_per_n,
                max_speed_mps: f.max_speed_mps,
                min_dominance: f.min_dominance,
            },
            stroke: StrokeParams {
                smoothing_s: s.smoothing_s,
                min_length_m: s.min_length_m,
                max_lateral_ratio: s.max_lateral_ratio,
                max_template_distance: s.max_template_distance,
                min_template_margin: s.min_template_margin,
                templates,
            },
        })
    }
}

/// A validated configuration, as the pipeline's parts.
#[derive(Debug, Clone)]
pub struct NodeSetup {
    pub shell: Shell,
    pub solver: WrenchSolver,
    pub mass: ShellMass,
    pub tare: TareParams,
    pub contact: ContactParams,
    pub recognition: RecognitionParams,
}

#[derive(Default)]
struct Validator {
    problems: Vec<Problem>,
}

impl Validator {
    fn problem(&mut self, field: &str, message: String) {
        self.problems.push(Problem {
            field: field.to_owned(),
            message,
        });
    }

    /// Checks `x > 0` (or `>= 0` with `allow_zero`) and finite.
    fn positive(&mut self, field: &str, x: f64, allow_zero: bool) -> bool {
        let ok = x.is_finite() && (x > 0.0 || (allow_zero && x == 0.0));
        if !ok {
            let want = if allow_zero {
                "zero or positive"
            } else {
                "positive"
            };
            self.problem(field, format!("must be finite and {want}, got {x}"));
        }
        ok
    }

    fn vec3(&mut self, field: &str, a: [f64; 3]) -> Option<Vec3> {
        if a.iter().all(|c| c.is_finite()) {
            Some(Vec3::from(a))
        } else {
            self.problem(field, format!("has a non-finite component: {a:?}"));
            None
        }
    }

    /// A direction: finite and non-zero, returned normalised.
    fn direction(&mut self, field: &str, a: [f64; 3]) -> Option<Vec3> {
        let v = self.vec3(field, a)?;
        let n = v.norm();
        if n < 1e-9 {
            self.problem(field, "must not be the zero vector".into());
            return None;
        }
        Some(v / n)
    }
}

/// Applies `a.b.c=value` to a TOML table.
fn apply_override(root: &mut toml::Table, item: &str) -> Result<(), ConfigError> {
    let bad = |message: &str| ConfigError::Override {
        item: item.to_owned(),
        message: message.to_owned(),
    };
    let (key, raw) = item
        .split_once('=')
        .ok_or_else(|| bad("expected key=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(bad("the key is empty or has an empty part"));
    }
    // Parse the value as TOML; a bare word is taken as a string.
    let value = toml::from_str::<toml::Table>(&format!("v = {}", raw.trim()))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_owned()));
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().ok_or_else(|| bad("empty key"))?;
    let mut table = root;
    for part in parts {
        let entry = table
            .entry(part.to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| bad(&format!("`{part}` is not a table")))?;
    }
    table.insert(last.to_owned(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_papers_armor_and_valid() {
        let setup = NodeConfig::default().validate().unwrap();
        assert_eq!(setup.shell.surfaces().len(), 6);
        assert_eq!(setup.solver.channels(), 9);
        assert_eq!(setup.recognition.emergency_force_n, 25.0);
        assert_eq!(setup.recognition.stroke.templates.len(), 4);
    }

    #[test]
    fn the_shipped_config_file_equals_the_defaults() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/node.toml");
        let cfg = NodeConfig::load(Some(Path::new(path)), &[]).unwrap();
        assert_eq!(cfg, NodeConfig::default());
    }

    #[test]
    fn unknown_keys_are_refused_with_their_name() {
        let err = NodeConfig::from_toml("[recognition]\nemergency_force = 3.0\n", "test.toml")
            .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("emergency_force") && msg.contains("test.toml"),
            "{msg}"
        );
        let err = NodeConfig::from_toml(
            "[[armor.surfaces]]\nkind = \"sphere\"\nname = \"d\"\ncenter_m = [0,0,0]\nradius_m = 1.0\ncolour = 1\n",
            "t",
        )
        .unwrap_err();
        assert!(err.to_string().contains("colour"), "{err}");
    }

    #[test]
    fn every_problem_is_reported_with_its_field() {
        let mut cfg = NodeConfig::default();
        cfg.recognition.release_threshold_n = 0.9;
        cfg.recognition.following.max_speed_mps = 1.0;
        cfg.sensors.three_axis.truncate(2);
        cfg.recognition.definite_area.center_m = [0.0, 0.0, 0.2];
        let err = cfg.validate().unwrap_err();
        let fields: Vec<&str> = err.problems().iter().map(|p| p.field.as_str()).collect();
        for want in [
            "recognition.release_threshold_n",
            "recognition.following.max_speed_mps",
            "sensors.three_axis",
            "recognition.definite_area.center_m",
        ] {
            assert!(fields.contains(&want), "{want} missing from {fields:?}");
        }
    }

    #[test]
    fn overrides_change_one_key_and_bad_ones_are_named() {
        let cfg = NodeConfig::load(
            None,
            &[
                "recognition.emergency_force_n=30".into(),
                "sensors.noise_n = 0.05".into(),
            ],
        )
        .unwrap();
        assert_eq!(cfg.recognition.emergency_force_n, 30.0);
        assert_eq!(cfg.sensors.noise_n, 0.05);
        let err = NodeConfig::load(None, &["recognition.emergency_force_n".into()]).unwrap_err();
        assert!(err.to_string().contains("key=value"), "{err}");
        let err =
            NodeConfig::load(None, &["recognition.emergency_force_n=lots".into()]).unwrap_err();
        assert!(err.to_string().contains("emergency_force_n"), "{err}");
    }

    #[test]
    fn a_curved_shell_and_a_six_axis_sensor_validate() {
        let text = r#"
            [armor]
            center_of_mass_m = [0.0, 0.0, 0.04]
            [[armor.surfaces]]
            kind = "cylinder"
            name = "barrel"
            point_m = [0.0, 0.0, 0.0]
            axis = [1.0, 0.0, 0.0]
            radius_m = 0.06
            [[armor.surfaces]]
            kind = "plane"
            name = "right"
            normal = [1.0, 0.0, 0.0]
            offset_m = 0.1
            [[armor.surfaces]]
            kind = "plane"
            name = "left"
            normal = [-1.0, 0.0, 0.0]
            offset_m = 0.1
            [[armor.surfaces]]
            kind = "plane"
            name = "bottom"
            normal = [0.0, 0.0, -1.0]
            offset_m = 0.0
            touchable = false
            [sensors]
            three_axis = []
            [sensors.six_axis]
            position_m = [0.0, 0.0, -0.02]
            torque_noise_nm = 0.002
            [recognition.definite_area]
            center_m = [0.0, 0.0, 0.06]
        "#;
        let setup = NodeConfig::from_toml(text, "t")
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!(setup.solver.channels(), 6);
        assert_eq!(setup.shell.surfaces().len(), 4);
    }
}
