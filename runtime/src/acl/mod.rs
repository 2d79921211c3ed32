//! The Zenoh side's trust boundary: user/password authentication and a
//! default-deny access control list for a cell, generated from its list of
//! robots, gateways, workstations and sensor drivers (`haptic-gateway
//! provision`, and the demo, write these files). The router enforces:
//!
//! - only gateways may put `goal` and `touch` on a robot and query its
//!   `reset` and `config`;
//! - a robot publishes, declares its queryables and its liveliness token
//!   only under its own `haptic/v1/robot/<id>/`, and receives only its own
//!   goals, touches and sensor samples;
//! - a workstation subscribes to everything under `haptic/v1/**`, watches
//!   liveliness and queries `state`, and nothing else;
//! - a sensor driver for robot `<id>` puts only `robot/<id>/sensors`;
//! - with ROS 2 (`Cell::ros2`, rmw_zenoh's keys of one domain): a robot
//!   publishes only under its namespace (`/haptic/<robot>`, data and graph
//!   tokens), on the cell's servo topic and on `/diagnostics` (its sensor
//!   health, ROS's shared topic for it), and reads the domain (its arm's
//!   pose); a gateway publishes only `/haptic/*/goal_pose`; the cell's ROS
//!   users (the machines of the ROS stack: an arm's driver, MoveIt) read
//!   the domain and write their listed topics (or the whole domain),
//!   services included, but no name under `/haptic`; workstations read
//!   the domain.
//!
//! The rules are typed ([`Rule`], the shape of Zenoh's own
//! `AclConfigRule`); the haptic ones (`haptic.rs`) are derived from the key
//! table ([`haptic_proto::keys`]: who puts, serves, receives and queries
//! each key), the ROS 2 ones (`ros.rs`) from rmw_zenoh's key layout.
//!
//! Denied messages are dropped by the router, silently (the sender's put
//! still succeeds). Each allowed message must be allowed twice: on ingress
//! from its sender's link and on egress to its receiver's; declared
//! publishers and queriers also need the router's egress
//! `declare_subscriber`/`declare_queryable` announcements to them (without
//! those they never send). A session opened in the router's own process
//! (the gateway as the router) is not filtered on ingress, only on egress to
//! its receivers. The haptic rule set was checked message by message with
//! the official Python client (each rule removed breaks a check), and the
//! integration tests exercise it with the real processes; the ROS 2 rules
//! are exercised through a router by `tests/python/ros2_acl.py` (not every
//! one of them breaks a check when removed: the gateway's own ROS node,
//! services and robot-to-robot are not tried there).

use haptic_proto::keys::{Leaf, check_id};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::PathBuf;

/// A [`Policy`] of string-likes: `policy!(id, [subjects], [rules])`.
macro_rules! policy {
    ($id:expr, [$($subject:expr),* $(,)?], [$($rule:expr),* $(,)?]) => {
        $crate::acl::Policy {
            id: $id.to_string(),
            subjects: vec![$($subject.to_string()),*],
            rules: vec![$($rule.to_string()),*],
        }
    };
}

mod haptic;
mod provision;
mod ros;
pub mod tls;

pub use provision::{
    Amended, Change, Manifest, Provisioned, amend, provision, provision_with, renew_certificate,
};

/// The identities of a cell.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cell {
    /// Gateway ids; each logs in as its id.
    pub gateways: Vec<String>,
    /// Robot ids; each node logs in as its robot's id.
    pub robots: Vec<String>,
    /// Workstation names: read-only users.
    pub workstations: Vec<String>,
    /// Robots whose sensors an external driver publishes; each driver logs
    /// in as `sensor-<robot>`.
    pub sensor_drivers: Vec<String>,
    /// The ROS 2 side of the cell, if its robots speak ROS 2.
    pub ros2: Option<RosCell>,
}

/// A cell's ROS 2 domain: its robots publish with the default namespace
/// (`[ros2] namespace` unset) and on one servo topic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RosCell {
    /// ROS_DOMAIN_ID, 0 to 232.
    pub domain_id: u32,
    /// The robots' `ros2.servo_topic` (a ROS name).
    pub servo_topic: String,
    /// The ROS machines' users: each logs in with its own file (rmw_zenoh's
    /// session configuration takes the same `transport/auth/usrpwd`).
    pub users: Vec<String>,
    /// What the ROS users may publish and serve: these ROS names and
    /// everything under them (never under `/haptic`). Empty: the whole
    /// domain but `/haptic`'s concrete names (a wildcard put still reaches
    /// them: list the topics to close that).
    pub user_topics: Vec<String>,
}

impl Default for RosCell {
    fn default() -> RosCell {
        RosCell {
            domain_id: 0,
            servo_topic: "/servo_node/delta_twist_cmds".into(),
            users: Vec::new(),
            user_topics: Vec::new(),
        }
    }
}

/// A cell that cannot be provisioned.
#[derive(Debug, thiserror::Error)]
pub enum AclError {
    #[error("{what} `{name}`: {why}")]
    Name {
        what: &'static str,
        name: String,
        why: String,
    },
    #[error("{0} appears twice: every user name must be unique")]
    Duplicate(String),
    #[error("a cell needs at least one gateway and one robot")]
    Empty,
    #[error("writing {path}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("no randomness for the passwords: {0}")]
    Random(String),
    #[error("ROS 2: {0}")]
    Ros2(String),
    #[error("endpoint {0}: a cell is all TLS (`tls/...`) or all TCP (`tcp/...`)")]
    MixedTransports(String),
    #[error("TLS: {0}")]
    Tls(#[from] tls::TlsError),
    #[error("reading {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("`{0}` is not a user of this cell (no {0}.json5 in its directory)")]
    NoSuchUser(String),
    #[error(
        "{}: no such file: the cell was provisioned by an older haptic-gateway; provision it once more (every password is then new)", .0.display()
    )]
    NoManifest(PathBuf),
    #[error("{}: {why}", path.display())]
    BadManifest { path: PathBuf, why: String },
}

/// The user name of robot `robot`'s sensor driver.
pub fn sensor_user(robot: &str) -> String {
    format!("sensor-{robot}")
}

impl Cell {
    /// Every user with its kind, checked: ids are key chunks, names unique.
    pub fn users(&self) -> Result<Vec<(String, &'static str)>, AclError> {
        if self.gateways.is_empty() || self.robots.is_empty() {
            return Err(AclError::Empty);
        }
        let mut users = Vec::new();
        let no_ros = Vec::new();
        let ros_users = self.ros2.as_ref().map_or(&no_ros, |r| &r.users);
        for (what, names) in [
            ("gateway", &self.gateways),
            ("robot", &self.robots),
            ("workstation", &self.workstations),
            ("ROS 2 user", ros_users),
        ] {
            for n in names {
                check_id(n).map_err(|e| AclError::Name {
                    what,
                    name: n.clone(),
                    why: e.to_string(),
                })?;
                users.push((n.clone(), what));
            }
        }
        for r in &self.sensor_drivers {
            if !self.robots.contains(r) {
                return Err(AclError::Name {
                    what: "sensor driver",
                    name: r.clone(),
                    why: "is not one of the cell's robots".into(),
                });
            }
            users.push((sensor_user(r), "sensor driver"));
        }
        if let Some(r) = &self.ros2 {
            if r.domain_id > 232 {
                return Err(AclError::Ros2(format!(
                    "domain {} is out of 0 to 232",
                    r.domain_id
                )));
            }
            let name = |n: &str, what| {
                haptic_proto::ros2::rmw::check_name(n, what, false)
                    .map_err(|e| AclError::Ros2(e.to_string()))
            };
            name(&r.servo_topic, "topic")?;
            for t in &r.user_topics {
                name(t, "topic")?;
                if t == "/haptic" || t.starts_with("/haptic/") {
                    return Err(AclError::Ros2(format!(
                        "the ROS users' topic {t} is under /haptic, the robots' own"
                    )));
                }
            }
            // Each robot's namespace is its own: `robot-1` and `robot_1`
            // would share one.
            let mut spaces = std::collections::BTreeMap::new();
            for robot in &self.robots {
                let ns = haptic_proto::ros2::default_namespace(robot);
                name(&ns, "namespace")?;
                if let Some(other) = spaces.insert(ns.clone(), robot) {
                    return Err(AclError::Ros2(format!(
                        "robots {other} and {robot} would share the namespace {ns}"
                    )));
                }
            }
        }
        let mut seen = std::collections::BTreeSet::new();
        for (u, _) in &users {
            if !seen.insert(u.clone()) {
                return Err(AclError::Duplicate(u.clone()));
            }
        }
        Ok(users)
    }
}

/// Whether a rule allows or denies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Permission {
    Allow,
    Deny,
}

/// Which way a message crosses the router: in from its sender's link, or
/// out to its receiver's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Flow {
    Ingress,
    Egress,
}

/// The messages Zenoh's access control filters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Message {
    Put,
    Query,
    Reply,
    DeclareSubscriber,
    DeclareQueryable,
    LivelinessToken,
    DeclareLivelinessSubscriber,
    LivelinessQuery,
}

/// One rule, as Zenoh's `AclConfigRule`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Rule {
    pub id: String,
    pub permission: Permission,
    pub flows: Vec<Flow>,
    pub messages: Vec<Message>,
    pub key_exprs: Vec<String>,
}

/// Who a policy is for: user names, and over TLS the same names as the
/// common names of their certificates (Zenoh ANDs a subject's fields: both
/// must match).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Subject {
    pub id: String,
    pub usernames: Vec<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cert_common_names: Vec<String>,
}

impl Subject {
    fn new(id: &str, usernames: &[String]) -> Subject {
        Subject {
            id: id.to_owned(),
            usernames: usernames.to_vec(),
            cert_common_names: Vec::new(),
        }
    }
}

/// Which rules apply to which subjects.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Policy {
    pub id: String,
    pub subjects: Vec<String>,
    pub rules: Vec<String>,
}

/// The router's `access_control` section.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct AccessControl {
    pub enabled: bool,
    pub default_permission: Permission,
    pub rules: Vec<Rule>,
    pub subjects: Vec<Subject>,
    pub policies: Vec<Policy>,
}

impl AccessControl {
    /// As JSON, the router configuration's `access_control`.
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }
}

fn rule(id: &str, flow: Flow, messages: &[Message], keys: Vec<String>) -> Rule {
    Rule {
        id: id.to_owned(),
        permission: Permission::Allow,
        flows: vec![flow],
        messages: messages.to_vec(),
        key_exprs: keys,
    }
}

fn deny(id: &str, flow: Flow, messages: &[Message], keys: Vec<String>) -> Rule {
    Rule {
        permission: Permission::Deny,
        ..rule(id, flow, messages, keys)
    }
}

/// The keys of these leaves of `robot`.
fn robot_keys(robot: &str, leaves: &[Leaf]) -> Vec<String> {
    leaves.iter().map(|l| l.of(robot)).collect()
}

/// These leaves of every robot.
fn any_robot(leaves: &[Leaf]) -> Vec<String> {
    robot_keys("*", leaves)
}

/// The `access_control` section for `cell`: default deny, the haptic rules,
/// and the ROS 2 ones when the cell speaks ROS 2.
pub fn access_control(cell: &Cell) -> Result<AccessControl, AclError> {
    cell.users()?;
    let mut acl = AccessControl {
        enabled: true,
        default_permission: Permission::Deny,
        rules: Vec::new(),
        subjects: Vec::new(),
        policies: Vec::new(),
    };
    haptic::rules(cell, &mut acl);
    if let Some(ros) = &cell.ros2 {
        ros::rules(cell, ros, &mut acl);
    }
    Ok(acl)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use serde_json::json;

    pub(crate) fn cell() -> Cell {
        Cell {
            gateways: vec!["gateway-1".into()],
            robots: vec!["robot-1".into(), "robot-2".into()],
            workstations: vec!["ws-1".into()],
            sensor_drivers: vec!["robot-2".into()],
            ros2: Some(RosCell {
                users: vec!["ros-pc".into()],
                ..RosCell::default()
            }),
        }
    }

    fn rule<'a>(acl: &'a Value, id: &str) -> &'a Value {
        acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == id)
            .unwrap_or_else(|| panic!("no rule {id}"))
    }

    #[test]
    fn on_ros_2_each_robot_keeps_to_its_namespace_and_nobody_else_writes_there() {
        let acl = access_control(&cell()).unwrap().to_json();
        assert_eq!(
            rule(&acl, "ros2_robot_robot-1_in_publish")["key_exprs"],
            json!([
                "0/haptic/robot_1/**",
                "0/servo_node/delta_twist_cmds/**",
                "0/diagnostics/**"
            ])
        );
        assert_eq!(
            rule(&acl, "ros2_robot_robot-2_in_token")["key_exprs"],
            json!([
                "@ros2_lv/0/*/*/*/*/*/%haptic%robot_2/**",
                "0/haptic/robot_2/**/@adv/pub/**"
            ])
        );
        let deny = rule(&acl, "ros2_user_not_haptic");
        assert_eq!(deny["permission"], "deny");
        for k in ["0/haptic/**", "0/haptic/**/@adv/pub/**"] {
            assert!(
                deny["key_exprs"].as_array().unwrap().contains(&json!(k)),
                "{k}"
            );
        }
        // Every key expression is one Zenoh accepts.
        for r in acl["rules"].as_array().unwrap() {
            for k in r["key_exprs"].as_array().unwrap() {
                zenoh::key_expr::KeyExpr::try_from(k.as_str().unwrap().to_owned())
                    .unwrap_or_else(|e| panic!("{k}: {e}"));
            }
        }
        let mut bad = cell();
        bad.robots.push("robot_1".into());
        assert!(
            access_control(&bad)
                .unwrap_err()
                .to_string()
                .contains("robot-1 and robot_1 would share the namespace /haptic/robot_1")
        );
        let mut bad = cell();
        bad.ros2.as_mut().unwrap().user_topics = vec!["/haptic/x".into()];
        assert!(
            access_control(&bad)
                .unwrap_err()
                .to_string()
                .contains("/haptic/x")
        );
        let mut bad = cell();
        bad.ros2.as_mut().unwrap().servo_topic = "servo".into();
        assert!(
            access_control(&bad)
                .unwrap_err()
                .to_string()
                .contains("servo")
        );
        bad.ros2.as_mut().unwrap().domain_id = 300;
        assert!(
            access_control(&bad)
                .unwrap_err()
                .to_string()
                .contains("300")
        );
    }

    #[test]
    fn each_robot_is_pinned_to_its_own_keys() {
        let acl = access_control(&cell()).unwrap().to_json();
        let rule = |id: &str| rule(&acl, id);
        let publish = rule("robot_robot-1_in_publish");
        assert!(
            publish["key_exprs"]
                .as_array()
                .unwrap()
                .iter()
                .all(|k| k.as_str().unwrap().starts_with("haptic/v1/robot/robot-1/"))
        );
        assert_eq!(
            rule("robot_robot-2_in_token")["key_exprs"],
            json!(["haptic/v1/robot/robot-2/alive"])
        );
        assert_eq!(
            rule("sensor_robot-2_in_put")["key_exprs"],
            json!(["haptic/v1/robot/robot-2/sensors"])
        );
        // Commands only from the gateways' policy.
        let commanders: Vec<&Value> = acl["policies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| {
                p["rules"]
                    .as_array()
                    .unwrap()
                    .contains(&json!("gateway_in_command"))
            })
            .collect();
        assert_eq!(commanders.len(), 1);
        assert_eq!(commanders[0]["subjects"], json!(["gateways"]));
        assert_eq!(acl["default_permission"], "deny");
    }

    #[test]
    fn the_shipped_example_is_what_the_generator_writes() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/zenoh/router-acl.json5"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let json: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let shipped: Value = serde_json::from_str(&json).unwrap();
        let example = Cell {
            gateways: vec!["gateway-1".into()],
            robots: vec!["robot-1".into(), "robot-2".into()],
            workstations: vec!["workstation".into()],
            sensor_drivers: vec!["robot-2".into()],
            ros2: None,
        };
        assert_eq!(
            shipped["access_control"],
            access_control(&example).unwrap().to_json()
        );
        zenoh::Config::from_file(path).unwrap();
    }

    #[test]
    fn a_bad_cell_is_refused_naming_the_user() {
        let mut c = cell();
        c.robots.push("a/b".into());
        assert!(access_control(&c).unwrap_err().to_string().contains("a/b"));
        let mut c = cell();
        c.workstations.push("robot-1".into());
        assert!(matches!(access_control(&c), Err(AclError::Duplicate(_))));
        let mut c = cell();
        c.sensor_drivers = vec!["robot-9".into()];
        assert!(
            access_control(&c)
                .unwrap_err()
                .to_string()
                .contains("robot-9")
        );
    }
}
