//! The node's configuration, `config/node.toml`: the live sensing sections
//! every robot shares ([`SensingConfig`], declared in `haptic-proto`
//! because it travels on the wire) and the sections that are each node's
//! own ([`RuntimeConfig`], [`ArmConfig`], [`SimConfig`]), declared here.
//!
//! Every key is declared once, with its default (the paper's armor, so an
//! empty file is a valid configuration), its documented range and its
//! meaning; unknown keys are refused (a typo must not silently fall back to
//! a default). The concerns are split:
//! - this module: the schema of the file, reading and writing it;
//! - [`validate`]: every value checked, each bad one named by its dotted
//!   path, and the objects the pipeline runs on built ([`NodeSetup`]);
//! - [`overrides`]: `--set key=value` on the command line.

pub mod overrides;
pub mod validate;

pub use haptic_proto::config::{
    ArmorConfig, BoxSurface, ContactConfig, CylinderSurface, DefiniteAreaConfig, EnvelopeConfig,
    FollowingConfig, PlaneSurface, RecognitionConfig, SensingConfig, SensorsConfig, SixAxisConfig,
    SphereSurface, StrokeConfig, SurfaceConfig, TareConfig, TemplateConfig, ThreeAxisConfig,
};
pub use haptic_proto::schema::FieldProblem;

use haptic_proto::ranges::{ANGLE_RAD, WORKSPACE_M};
pub use validate::{NodeSetup, validate_sensing};

use haptic_proto::schema::{above, any, chars, range};
use serde::{Deserialize, Serialize};
use std::path::Path;

haptic_proto::section! {
    /// The whole node configuration file.
    pub struct NodeConfig {
        pub armor: ArmorConfig = ArmorConfig::default(); any(),
        pub sensors: SensorsConfig = SensorsConfig::default(); any(),
        pub tare: TareConfig = TareConfig::default(); any(),
        pub contact: ContactConfig = ContactConfig::default(); any(),
        pub recognition: RecognitionConfig = RecognitionConfig::default(); any(),
        /// The live node (`haptic-node run`); ignored by replay and simulate.
        pub node: RuntimeConfig = RuntimeConfig::default(); any(),
        /// The arm; the simulated one uses all of it.
        pub arm: ArmConfig = ArmConfig::default(); any(),
        /// The simulated armor's sensors (source `sim`).
        pub sim: SimConfig = SimConfig::default(); any(),
        /// An ATI Net F/T sensor (source `netft`).
        pub netft: NetFtConfig = NetFtConfig::default(); any(),
        /// ROS 2 topics on the node's Zenoh session (rmw_zenoh's format).
        pub ros2: Ros2Config = Ros2Config::default(); any(),
        /// The safety envelope: bounds the live sensing configuration must
        /// stay within whoever sends it. Only this file sets it.
        pub envelope: EnvelopeConfig = EnvelopeConfig::default(); any(),
    }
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
    /// An ATI Net F/T six-axis sensor streaming over UDP (`[netft]`).
    #[serde(rename = "netft")]
    NetFt,
}

haptic_proto::any_value!(
    SourceKind = [
        SourceKind::Sim,
        SourceKind::Replay,
        SourceKind::Zenoh,
        SourceKind::NetFt
    ],
    "Where the sensor readings come from: the simulated armor, a recorded trace, an external driver on Zenoh, or an ATI Net F/T sensor."
);

haptic_proto::section! {
    /// The live node (`haptic-node run`).
    pub struct RuntimeConfig {
        /// The robot's id, one key chunk.
        pub robot_id: String = "robot-1".into(); haptic_proto::ranges::ID,
        /// Sensing loop rate, Hz.
        pub rate_hz: f64 = 1000.0; range(10.0, 10_000.0),
        /// Where the readings come from: sim, replay, zenoh or netft.
        pub source: SourceKind = SourceKind::Sim; any(),
        /// The trace for source `replay`.
        pub replay_file: Option<String> = None; chars(1, 4096),
        /// Contact updates are published at most this often (start and end
        /// always), Hz.
        pub contact_rate_hz: f64 = 100.0; above(0.0, 1000.0),
        /// State publication rate, Hz.
        pub state_rate_hz: f64 = 50.0; above(0.0, 1000.0),
        /// Wrench publication rate, Hz.
        pub wrench_rate_hz: f64 = 100.0; above(0.0, 1000.0),
        /// A network goal stops when its gateway's liveliness is gone this
        /// long, or its heartbeats (every 50 ms) are silent this long, s.
        /// With the default 0.25 s, cruise speed (0.2 m/s) and braking
        /// (1 m/s^2), the arm is at rest within 0.5 s of losing its goal's
        /// gateway, dead or hung.
        pub deadman_timeout_s: f64 = 0.25; above(0.0, 60.0),
        /// The gateways whose commands (goals, resets, touches,
        /// configuration pushes) this node takes; empty: any. Among them,
        /// the node takes commands only from the one holding the highest
        /// epoch it has seen (the fence), and a goal only from a gateway
        /// whose liveliness it sees (the deadman watches it).
        pub gateways: Vec<String> = Vec::new(); chars(1, 64).items(0, 8),
        /// Follow along the full 3-D force instead of its main axis.
        pub follow_full_3d: bool = false; any(),
        /// The sensors' calibration, as `haptic-node calibrate` writes it
        /// (each sensor's gain and cross-talk); none: uncalibrated. This
        /// node's own: it never comes from the network.
        pub calibration_file: Option<String> = None; chars(1, 4096),
        /// The last bias the tare learned is kept here across restarts
        /// (JSON, this node's own; written once a touch has confirmed the
        /// tare): at start-up the stops' provisional bias starts from it,
        /// so that a hand on the shell then moves the untared force
        /// threshold by at most `tare.provisional_max_n` plus the drift
        /// since. Absent: it starts from zero (the threshold may then also
        /// move by the sensors' own bias).
        pub tare_file: Option<String> = None; chars(1, 4096),
        /// Sensor fault: saturated at this level, N.
        pub saturation_n: f64 = 200.0; above(0.0, 100_000.0),
        /// Sensor fault: values frozen this long, s.
        pub stuck_s: f64 = 0.1; above(0.0, 60.0),
        /// Sensor fault: silent this long, s.
        pub no_data_s: f64 = 0.05; above(0.0, 60.0),
    }
}

haptic_proto::section! {
    /// The arm, workspace frame. The simulated arm is kinematic with these
    /// limits.
    pub struct ArmConfig {
        /// The armor frame's position at start, workspace frame, m.
        pub home_position_m: [f64; 3] = [0.3, 0.4, 0.3]; WORKSPACE_M,
        /// The armor frame's orientation at start, roll-pitch-yaw, rad.
        pub home_rpy_rad: [f64; 3] = [0.0, 0.0, 0.0]; ANGLE_RAD,
        /// Speed limit, m/s.
        pub max_speed_mps: f64 = 0.25; above(0.0, 0.25)
            .because("0.25 m/s is the hand-guiding limit of ISO 10218-1"),
        /// Acceleration limit, m/s^2.
        pub max_accel_mps2: f64 = 1.0; above(0.0, 50.0),
        /// Angular speed limit, rad/s.
        pub max_angular_speed_rad_s: f64 = 1.0; above(0.0, 10.0),
        /// The workspace box the arm stays in, lowest corner, m.
        pub bounds_min_m: [f64; 3] = [-0.6, 0.1, 0.05]; WORKSPACE_M,
        /// The workspace box's highest corner, m.
        pub bounds_max_m: [f64; 3] = [0.6, 0.8, 0.8]; WORKSPACE_M,
    }
}

haptic_proto::section! {
    /// ROS 2 on the node's own Zenoh session, in rmw_zenoh's wire format
    /// (no ROS installation, no bridge): the wrench, the contact point, the
    /// commands, contact events and emergencies (haptic_msgs), the latched
    /// emergency state and, while following, MoveIt Servo twists. A ROS
    /// machine sees them once its router (rmw_zenohd) and this node's
    /// session are connected. Off by default.
    pub struct Ros2Config {
        /// Publish the ROS 2 topics (and read `pose_topic`).
        pub enabled: bool = false; any(),
        /// ROS_DOMAIN_ID, 0 to 232.
        pub domain_id: u32 = 0; range(0.0, 232.0),
        /// The topics' namespace (a ROS name: `/`, letters, digits, `_`);
        /// absent: `/haptic/<robot id with every other character as _>`.
        pub namespace: Option<String> = None; chars(2, 255),
        /// The ROS node's name, as `ros2 node list` shows it.
        pub node_name: String = "haptic_node".into(); chars(1, 255),
        /// The frame of every message (a frame of the arm's URDF for MoveIt
        /// Servo): the armor frame.
        pub frame_id: String = "haptic_armor".into(); chars(1, 255),
        /// MoveIt Servo's twist command topic (a ROS name).
        pub servo_topic: String = "/servo_node/delta_twist_cmds".into(); chars(2, 255),
        /// A real arm's driver publishes the armor's pose here
        /// (geometry_msgs/msg/PoseStamped, in the robot's base frame, z up):
        /// its orientation then gives the gravity compensation, and the
        /// second difference of its positions the inertia compensation,
        /// instead of the simulated arm's. Absent: the simulated arm's pose.
        pub pose_topic: Option<String> = None; chars(2, 255),
        /// A pose older than this (by when it arrived) is a sensor fault,
        /// as a silent sensor is, s.
        pub pose_timeout_s: f64 = 0.1; range(0.005, 10.0),
    }
}

haptic_proto::section! {
    /// An ATI Net F/T sensor streaming its Raw Data Transfer records over
    /// UDP (source `netft`): the six-axis sensor of `sensors.six_axis`.
    /// The node tares it itself; the sensor's own bias is never set.
    pub struct NetFtConfig {
        /// The sensor's address: an IP address or a host name (1 to 253
        /// characters).
        pub address: String = "192.168.1.1".into(); chars(1, 253),
        /// Its RDT port (1 to 65535).
        pub port: u32 = 49152; range(1.0, 65535.0),
        /// Counts per newton: the sensor's `cfgcpf` (its netftapi2.xml).
        pub counts_per_force: f64 = 1_000_000.0; above(0.0, 1e9),
        /// Counts per newton metre: the sensor's `cfgcpt`.
        pub counts_per_torque: f64 = 1_000_000.0; above(0.0, 1e9),
        /// Read both counts from the sensor at start instead
        /// (`http://<address>:<http_port>/netftapi2.xml`), checking it
        /// reports N and N m.
        pub counts_from_sensor: bool = false; any(),
        /// The sensor's web server port (1 to 65535).
        pub http_port: u32 = 80; range(1.0, 65535.0),
        /// Silent this long, the stream is requested again (a restarted
        /// sensor streams only when asked), s. The fault is `node.no_data_s`.
        pub rerequest_s: f64 = 0.1; above(0.0, 10.0),
    }
}

haptic_proto::section! {
    /// The simulated armor's sensors (source `sim`).
    pub struct SimConfig {
        /// 1-sigma noise per channel, N.
        pub noise_n: f64 = 0.02; range(0.0, 10.0),
        /// Per-channel bias, up to this, N.
        pub bias_n: f64 = 0.3; range(0.0, 100.0),
        /// 1-sigma gain error per channel (0.03 is 3 %).
        pub gain_error: f64 = 0.0; range(0.0, 1.0),
        /// Seed of the noise.
        pub seed: u64 = 1; any(),
        /// A scenario played once at start-up.
        pub startup_scenario: Option<String> = None; chars(1, 4096),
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
    #[error("--set `{item}`: {message}")]
    Override { item: String, message: String },
    #[error("invalid configuration:\n{}", .0.iter().map(|p| format!("  - {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid(Vec<FieldProblem>),
    #[error("writing the configuration as TOML: {0}")]
    Write(String),
}

impl ConfigError {
    /// The individual problems, for an invalid configuration.
    pub fn problems(&self) -> &[FieldProblem] {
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

    /// Reads a TOML file (the defaults without one), then applies
    /// `key=value` overrides one by one, each named in its own error.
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
        let parse = |e: toml::de::Error| ConfigError::Parse {
            origin: origin.clone(),
            message: e.to_string().trim_end().to_owned(),
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(parse)?;
        let mut config =
            NodeConfig::deserialize(toml::Value::Table(table.clone())).map_err(parse)?;
        for item in overrides {
            overrides::apply(&mut table, item)?;
            config = NodeConfig::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
                ConfigError::Override {
                    item: item.clone(),
                    message: e.to_string().trim_end().replace('\n', " "),
                }
            })?;
        }
        Ok(config)
    }

    /// The configuration as TOML text.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string_pretty(self).map_err(|e| ConfigError::Write(e.to_string()))
    }

    /// The live sensing sections, as shared over the network.
    pub fn sensing(&self) -> SensingConfig {
        SensingConfig {
            armor: self.armor.clone(),
            sensors: self.sensors.clone(),
            tare: self.tare.clone(),
            contact: self.contact.clone(),
            recognition: self.recognition.clone(),
        }
    }

    /// This node's configuration with `sensing` instead of its own live
    /// sections (`node`, `arm` and `sim` stay this node's).
    pub fn with_sensing(&self, sensing: SensingConfig) -> NodeConfig {
        NodeConfig {
            armor: sensing.armor,
            sensors: sensing.sensors,
            tare: sensing.tare,
            contact: sensing.contact,
            recognition: sensing.recognition,
            ..self.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_files_load_and_the_default_one_equals_the_defaults() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../config");
        let path = Path::new(dir).join("node.toml");
        let cfg = NodeConfig::load(Some(&path), &[]).unwrap();
        assert_eq!(cfg, NodeConfig::default());
        // Every node configuration shipped in config/ is valid as it is.
        let mut checked = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            // (The gateway's, and the calibration plan: `calibration` tests it.)
            let other = ["gateway.toml", "calibration-plan.toml"].contains(&name.as_str());
            if path.extension().is_some_and(|e| e == "toml") && !other {
                let cfg =
                    NodeConfig::load(Some(&path), &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
                cfg.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
                checked += 1;
            }
        }
        assert!(checked >= 3, "node.toml, curved-shell.toml, six-axis.toml");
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
    fn overrides_change_one_key_and_a_bad_one_is_named_on_one_line() {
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
        assert_eq!(
            err.to_string(),
            "--set `recognition.emergency_force_n`: expected key=value"
        );
        let err =
            NodeConfig::load(None, &["recognition.emergency_force_n=lots".into()]).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.starts_with("--set `recognition.emergency_force_n=lots`: ")
                && !msg.contains("defaults"),
            "{msg}"
        );
    }

    #[test]
    fn the_sensing_sections_come_and_go_as_one_document() {
        let mut cfg = NodeConfig::default();
        cfg.node.robot_id = "arm-7".into();
        let mut sensing = cfg.sensing();
        sensing.recognition.emergency_force_n = 30.0;
        let new = cfg.with_sensing(sensing.clone());
        assert_eq!(new.recognition.emergency_force_n, 30.0);
        assert_eq!(new.node.robot_id, "arm-7");
        assert_eq!(new.sensing(), sensing);
    }
}
