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
use serde::Serialize;
use serde_json::{Value, json};
use std::io::Write;
use std::path::{Path, PathBuf};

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
mod ros;
pub mod tls;

/// The identities of a cell.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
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
#[derive(Debug, Clone, PartialEq, Eq)]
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

/// What [`provision`] wrote.
#[derive(Debug, Clone)]
pub struct Provisioned {
    /// The router's configuration (ACL, and the dictionary of passwords).
    pub router: PathBuf,
    /// Each user's client configuration, by user name.
    pub clients: Vec<(String, PathBuf)>,
}

impl Provisioned {
    /// The client configuration of `user`.
    pub fn client(&self, user: &str) -> Option<&Path> {
        self.clients
            .iter()
            .find(|(u, _)| u == user)
            .map(|(_, p)| p.as_path())
    }
}

/// Writes a cell's Zenoh files into `dir`: `router.json5` (listening on
/// `listen`, authentication and the ACL), `users.txt` (one `user:password`
/// per line, read only by the router) and one `<user>.json5` per user with
/// its own credentials. Passwords are random (24 bytes, hex); the files
/// holding them are mode 0600. Run again to rotate every password.
///
/// With one `connect` endpoint every user is a client of that router. With
/// several, they are the cell's routers (each host its own, say, running
/// `router.json5`): gateways and workstations, who need every robot, dial
/// all of them (no router dials another: see `dials_every_router`); robots, sensor drivers and ROS
/// users stay clients of the first that answers (give a host's own with
/// `--connect`).
///
/// With `tls/` endpoints the cell speaks Zenoh over mutual TLS: `provision`
/// also writes a certificate authority of the cell's own (`ca.pem`, its key
/// `ca.key`), the router's certificate (`router.pem`, `router.key`, naming
/// every host of `listen` and `connect`) and one per user (`<user>.pem`,
/// `<user>.key`, its common name the user name), each valid `cert_days`
/// ([`tls::CERT_DAYS`]); keys are mode 0600. The ACL then asks for both the
/// password's user name and the certificate's common name
/// ([`Subject::cert_common_names`]), and the router closes a link when its
/// peer's certificate expires. [`renew_certificate`] renews one user's.
pub fn provision(
    dir: &Path,
    cell: &Cell,
    listen: &[String],
    connect: &[String],
) -> Result<Provisioned, AclError> {
    provision_with(dir, cell, listen, connect, tls::DEFAULT_CERT_DAYS)
}

/// The hosts the router's certificate names, one a line (for renewing it).
const ROUTER_HOSTS: &str = "router-hosts.txt";

/// Whether these endpoints ask for TLS: all `tls/`, or none.
fn speaks_tls(listen: &[String], connect: &[String]) -> Result<bool, AclError> {
    let all: Vec<&String> = listen.iter().chain(connect).collect();
    let tls = all.iter().any(|e| e.starts_with("tls/"));
    match all.iter().find(|e| e.starts_with("tls/") != tls) {
        Some(e) if tls => Err(AclError::MixedTransports((*e).clone())),
        _ => Ok(tls),
    }
}

/// [`provision`], with certificates valid `cert_days` when the endpoints
/// are TLS.
pub fn provision_with(
    dir: &Path,
    cell: &Cell,
    listen: &[String],
    connect: &[String],
    cert_days: u32,
) -> Result<Provisioned, AclError> {
    let users = cell.users()?;
    let mut acl = access_control(cell)?;
    let werr = |path: &Path| {
        let path = path.to_path_buf();
        move |source| AclError::Write { path, source }
    };
    std::fs::create_dir_all(dir).map_err(werr(dir))?;
    let tls = speaks_tls(listen, connect)?;
    let authority = if tls {
        // Both names must match: the password's and the certificate's.
        for s in &mut acl.subjects {
            s.cert_common_names = s.usernames.clone();
        }
        let ca = tls::Authority::create(cert_days)?;
        let ca_path = dir.join("ca.pem");
        write_file(&ca_path, &ca.certificate_pem, false).map_err(werr(&ca_path))?;
        let key_path = dir.join("ca.key");
        write_file(&key_path, &ca.key_pem, true).map_err(werr(&key_path))?;
        let mut hosts: Vec<String> = listen
            .iter()
            .chain(connect)
            .filter_map(|e| tls::endpoint_host(e))
            .collect();
        hosts.sort();
        hosts.dedup();
        if hosts.is_empty() {
            hosts.push("localhost".into());
        }
        let router = ca.issue("router", &hosts, cert_days)?;
        write_issued(dir, "router", &router)?;
        let hosts_path = dir.join(ROUTER_HOSTS);
        write_file(&hosts_path, &(hosts.join("\n") + "\n"), false).map_err(werr(&hosts_path))?;
        Some(ca)
    } else {
        None
    };
    let mut dictionary = String::new();
    let mut clients = Vec::new();
    for (user, kind) in &users {
        let mut raw = [0u8; 24];
        getrandom::fill(&mut raw).map_err(|e| AclError::Random(e.to_string()))?;
        let password: String = raw.iter().map(|b| format!("{b:02x}")).collect();
        dictionary.push_str(&format!("{user}:{password}\n"));
        let dials = connect.len() > 1 && dials_every_router(kind);
        let mut client = json!({
            "mode": if dials { "router" } else { "client" },
            "connect": {
                "endpoints": connect,
                "timeout_ms": -1,
                "exit_on_failure": false,
                "retry": { "period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2.0 },
            },
            "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
            "transport": {
                "auth": { "usrpwd": { "user": user, "password": password } },
                "link": { "tx": { "lease": 3000, "keep_alive": 4 } },
            },
        });
        if let Some(ca) = &authority {
            let issued = ca.issue(user, &[], cert_days)?;
            write_issued(dir, user, &issued)?;
            client["transport"]["link"]["tls"] = json!({
                "root_ca_certificate": dir.join("ca.pem").display().to_string(),
                "connect_certificate": dir.join(format!("{user}.pem")).display().to_string(),
                "connect_private_key": dir.join(format!("{user}.key")).display().to_string(),
                // Without it the client sends no certificate.
                "enable_mtls": true,
                "verify_name_on_connect": true,
                "close_link_on_expiration": true,
            });
        }
        let how = if dials {
            // A router of its own that nobody can reach: it has no
            // dictionary and no access control, so it must not listen.
            client["listen"] = json!({ "endpoints": [] });
            "a router of its own that listens nowhere and logs in to every router of the cell"
        } else {
            "a client of the cell's router"
        };
        let path = dir.join(format!("{user}.json5"));
        let text = format!(
            "// The Zenoh session of {kind} `{user}` (haptic-gateway provision), {how}: keep it private.\n{}\n",
            serde_json::to_string_pretty(&client).unwrap_or_default()
        );
        write_private(&path, &text).map_err(werr(&path))?;
        clients.push((user.clone(), path));
    }
    let users_path = dir.join("users.txt");
    write_private(&users_path, &dictionary).map_err(werr(&users_path))?;
    let mut router = json!({
        "mode": "router",
        "listen": { "endpoints": listen },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "auth": { "usrpwd": { "dictionary_file": users_path.display().to_string() } },
            "link": { "tx": { "lease": 3000, "keep_alive": 4,
                "queue": { "congestion_control": { "block": { "wait_before_close": 250000 } } } } },
        },
        "access_control": acl.to_json(),
    });
    if tls {
        router["transport"]["link"]["tls"] = json!({
            "root_ca_certificate": dir.join("ca.pem").display().to_string(),
            "listen_certificate": dir.join("router.pem").display().to_string(),
            "listen_private_key": dir.join("router.key").display().to_string(),
            "enable_mtls": true,
            "close_link_on_expiration": true,
        });
    }
    let router_path = dir.join("router.json5");
    let text = format!(
        "// The cell's Zenoh router (haptic-gateway provision): authentication and a default-deny ACL.\n// zenohd -c {0}, or haptic-gateway --zenoh-config {0}\n{1}\n",
        router_path.display(),
        serde_json::to_string_pretty(&router).unwrap_or_default()
    );
    write_private(&router_path, &text).map_err(werr(&router_path))?;
    Ok(Provisioned {
        router: router_path,
        clients,
    })
}

/// Whether a user of this kind ([`Cell::users`]) reaches every robot of a
/// cell with several routers by dialing each of them: gateways and
/// workstations do. Authentication is one-way (the router that accepts a
/// link learns who opened it; the opener learns nothing), so a router can
/// enforce the ACL only on links it accepted: the cell's routers never dial
/// each other, and whoever needs all of them logs in to each, under its own
/// rules. Traffic between two routers through such a user's router is
/// checked under that user's rules too, so it carries only what that user
/// may send (a robot's data does not cross from one router to another).
fn dials_every_router(kind: &str) -> bool {
    matches!(kind, "gateway" | "workstation")
}

fn write_private(path: &Path, text: &str) -> std::io::Result<()> {
    write_file(path, text, true)
}

/// Writes `text` to `path`, mode 0600 when `private` (also when the file
/// was there before with another mode), 0644 otherwise.
fn write_file(path: &Path, text: &str, private: bool) -> std::io::Result<()> {
    let mode = if private { 0o600 } else { 0o644 };
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(mode);
    }
    let mut f = options.open(path)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        f.set_permissions(std::fs::Permissions::from_mode(mode))?;
    }
    f.write_all(text.as_bytes())?;
    f.sync_all()
}

/// `<name>.pem` (its certificate) and `<name>.key` (mode 0600) in `dir`.
fn write_issued(dir: &Path, name: &str, issued: &tls::Issued) -> Result<(), AclError> {
    for (path, text, private) in [
        (
            dir.join(format!("{name}.pem")),
            &issued.certificate_pem,
            false,
        ),
        (dir.join(format!("{name}.key")), &issued.key_pem, true),
    ] {
        write_file(&path, text, private).map_err(|source| AclError::Write {
            path: path.clone(),
            source,
        })?;
    }
    Ok(())
}

/// Renews `user`'s certificate in a cell provisioned with TLS into `dir`,
/// valid `cert_days`, signed by the cell's authority (`ca.pem`, `ca.key`):
/// only `<user>.pem` and `<user>.key` change, every other file and every
/// password stay. The user's session picks the new files up when it next
/// opens its link (restart it).
pub fn renew_certificate(dir: &Path, user: &str, cert_days: u32) -> Result<PathBuf, AclError> {
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|source| AclError::Read { path, source })
    };
    if user != "router" && !dir.join(format!("{user}.json5")).is_file() {
        return Err(AclError::NoSuchUser(user.to_owned()));
    }
    let ca_pem = read("ca.pem")?;
    let ca_key = read("ca.key")?;
    let ca = tls::Authority::load(&ca_pem, &ca_key, &dir.join("ca.key").display().to_string())?;
    let hosts = if user == "router" {
        // The names it was provisioned with, one a line.
        read(ROUTER_HOSTS)?
            .lines()
            .map(str::to_owned)
            .filter(|l| !l.is_empty())
            .collect()
    } else {
        Vec::new()
    };
    let issued = ca.issue(user, &hosts, cert_days)?;
    write_issued(dir, user, &issued)?;
    Ok(dir.join(format!("{user}.pem")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell() -> Cell {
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

    #[test]
    fn with_tls_endpoints_every_user_gets_a_certificate_and_the_acl_asks_for_both_names() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let p = provision_with(
            d,
            &cell(),
            &["tls/0.0.0.0:7447".into()],
            &["tls/router.local:7447".into(), "tls/10.0.0.2:7447".into()],
            30,
        )
        .unwrap();
        let mode = |name: &str| {
            std::fs::metadata(d.join(name))
                .unwrap()
                .permissions()
                .mode()
                & 0o777
        };
        for key in ["ca.key", "router.key", "robot-1.key", "gateway-1.key"] {
            assert_eq!(mode(key), 0o600, "{key}");
        }
        assert_eq!(mode("ca.pem"), 0o644);
        assert_eq!(
            std::fs::read_to_string(d.join("router-hosts.txt")).unwrap(),
            "10.0.0.2\nrouter.local\n"
        );
        // Zenoh reads every file as configuration.
        let router = zenoh::Config::from_file(&p.router).unwrap();
        let get = |c: &zenoh::Config, key: &str| -> Value {
            serde_json::from_str(&c.get_json(key).unwrap()).unwrap()
        };
        assert_eq!(get(&router, "transport/link/tls/enable_mtls"), json!(true));
        assert_eq!(
            get(&router, "transport/link/tls/close_link_on_expiration"),
            json!(true)
        );
        let subjects = get(&router, "access_control/subjects");
        for s in subjects.as_array().unwrap() {
            assert_eq!(s["usernames"], s["cert_common_names"], "{s}");
        }
        let robot = zenoh::Config::from_file(p.client("robot-1").unwrap()).unwrap();
        assert_eq!(
            get(&robot, "transport/link/tls/connect_certificate"),
            json!(d.join("robot-1.pem").display().to_string())
        );
        for key in ["verify_name_on_connect", "enable_mtls"] {
            assert_eq!(
                get(&robot, &format!("transport/link/tls/{key}")),
                json!(true),
                "{key}"
            );
        }
        // One user renewed: only its files change.
        let before = |name: &str| std::fs::read(d.join(name)).unwrap();
        let (r1_pem, r2_pem, ca, dict) = (
            before("robot-1.pem"),
            before("robot-2.pem"),
            before("ca.pem"),
            before("users.txt"),
        );
        renew_certificate(d, "robot-1", 365).unwrap();
        assert_ne!(before("robot-1.pem"), r1_pem);
        assert_eq!(
            (before("robot-2.pem"), before("ca.pem"), before("users.txt")),
            (r2_pem, ca, dict)
        );
        renew_certificate(d, "router", 365).unwrap();
        let e = renew_certificate(d, "nobody", 365).unwrap_err().to_string();
        assert!(e.contains("`nobody` is not a user"), "{e}");
        let e = renew_certificate(d, "robot-1", 0).unwrap_err().to_string();
        assert!(e.contains("1 to 3650"), "{e}");
        // A cell is all TLS or all TCP.
        let e = provision(
            d,
            &cell(),
            &["tls/0.0.0.0:7447".into()],
            &["tcp/10.0.0.1:7447".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("tcp/10.0.0.1:7447"), "{e}");
        // Without TLS, no certificate and no common names.
        let plain = tempfile::tempdir().unwrap();
        let p = provision(
            plain.path(),
            &cell(),
            &["tcp/0.0.0.0:7447".into()],
            &["tcp/10.0.0.1:7447".into()],
        )
        .unwrap();
        assert!(!plain.path().join("ca.pem").exists());
        let router = std::fs::read_to_string(&p.router).unwrap();
        assert!(!router.contains("cert_common_names"));
    }

    #[test]
    fn with_several_routers_gateways_and_workstations_dial_every_one_and_listen_nowhere() {
        let dir = tempfile::tempdir().unwrap();
        let routers = [
            "tcp/10.0.0.1:7447".to_owned(),
            "tcp/10.0.0.2:7447".to_owned(),
        ];
        let p = provision(dir.path(), &cell(), &["tcp/0.0.0.0:7447".into()], &routers).unwrap();
        let session = |user: &str| {
            let c = zenoh::Config::from_file(p.client(user).unwrap()).unwrap();
            let get =
                |key: &str| -> Value { serde_json::from_str(&c.get_json(key).unwrap()).unwrap() };
            (
                get("mode"),
                get("listen/endpoints"),
                get("connect/endpoints"),
            )
        };
        for user in ["gateway-1", "ws-1"] {
            assert_eq!(
                session(user),
                (json!("router"), json!([]), json!(routers)),
                "{user}"
            );
        }
        for user in ["robot-1", "sensor-robot-2", "ros-pc"] {
            let (mode, _, connect) = session(user);
            assert_eq!((mode, connect), (json!("client"), json!(routers)), "{user}");
        }
        // With one router, everyone is its client.
        let one = provision(
            dir.path(),
            &cell(),
            &["tcp/0.0.0.0:7447".into()],
            &routers[..1],
        )
        .unwrap();
        let c = zenoh::Config::from_file(one.client("gateway-1").unwrap()).unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"client\"");
    }

    #[test]
    fn provisioned_files_hold_private_random_passwords_and_load_in_zenoh() {
        let dir = tempfile::tempdir().unwrap();
        let p = provision(
            dir.path(),
            &cell(),
            &["tcp/127.0.0.1:0".into()],
            &["tcp/127.0.0.1:7447".into()],
        )
        .unwrap();
        let users = std::fs::read_to_string(dir.path().join("users.txt")).unwrap();
        assert_eq!(users.lines().count(), 6);
        let mut passwords: Vec<&str> = users
            .lines()
            .map(|l| l.split(':').nth(1).unwrap())
            .collect();
        passwords.dedup();
        assert_eq!(passwords.len(), 6);
        for (_, path) in &p.clients {
            zenoh::Config::from_file(path).unwrap();
        }
        zenoh::Config::from_file(&p.router).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(dir.path().join("users.txt"))
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o077, 0, "{mode:o}");
        }
    }
}
