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

use haptic_proto::keys::{PREFIX, check_id};
use serde_json::{Value, json};
use std::io::Write;
use std::path::{Path, PathBuf};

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

fn rule(id: &str, flow: &str, messages: &[&str], keys: Vec<String>) -> Value {
    json!({ "id": id, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": keys })
}

fn robot_keys(robot: &str, leaves: &[&str]) -> Vec<String> {
    leaves
        .iter()
        .map(|l| format!("{PREFIX}/robot/{robot}/{l}"))
        .collect()
}

fn any_robot(leaves: &[&str]) -> Vec<String> {
    robot_keys("*", leaves)
}

/// What a node publishes, queries it answers, what it receives.
const NODE_PUTS: &[&str] = &[
    "contact",
    "command",
    "emergency",
    "state",
    "wrench",
    "goal/status",
];
const NODE_QUERYABLES: &[&str] = &["state", "reset", "config"];
const NODE_RECEIVES: &[&str] = &["goal", "touch", "sensors"];

/// The `access_control` section for `cell`.
pub fn access_control(cell: &Cell) -> Result<Value, AclError> {
    cell.users()?;
    let all = format!("{PREFIX}/**");
    let gateway_alive = format!("{PREFIX}/gateway/*/alive");
    let gateway_heartbeats = format!("{PREFIX}/gateway/*/heartbeat");
    let mut rules = vec![
        // Gateways.
        rule(
            "gateway_in_subscribe",
            "ingress",
            &["declare_subscriber"],
            vec![format!("{PREFIX}/robot/*/**")],
        ),
        rule(
            "gateway_in_presence",
            "ingress",
            &["declare_liveliness_subscriber", "liveliness_query"],
            any_robot(&["alive"]),
        ),
        rule(
            "gateway_in_command",
            "ingress",
            &["put"],
            any_robot(&["goal", "touch"]),
        ),
        rule(
            "gateway_in_ask",
            "ingress",
            &["query"],
            any_robot(NODE_QUERYABLES),
        ),
        rule(
            "gateway_out_data",
            "egress",
            &["put"],
            vec![format!("{PREFIX}/robot/*/**")],
        ),
        rule(
            "gateway_out_answers",
            "egress",
            &["reply", "declare_queryable"],
            any_robot(NODE_QUERYABLES),
        ),
        rule(
            "gateway_out_presence",
            "egress",
            &["liveliness_token"],
            any_robot(&["alive"]),
        ),
        // Anyone who publishes with a declared publisher learns of the
        // subscribers it may send to (keys of haptic/v1 only).
        rule(
            "publisher_out_subscribers",
            "egress",
            &["declare_subscriber"],
            vec![all.clone()],
        ),
        // Robots, shared: the gateways' presence, and the queries the router
        // forwards to a robot's own queryables (a query keeps its sender's
        // key, `robot/*/state` say; a robot's queryables are pinned to its
        // own keys on ingress).
        rule(
            "robot_in_gateways",
            "ingress",
            &["declare_liveliness_subscriber", "liveliness_query"],
            vec![gateway_alive.clone()],
        ),
        rule(
            "robot_out_gateways",
            "egress",
            &["liveliness_token"],
            vec![gateway_alive],
        ),
        rule(
            "robot_in_heartbeats",
            "ingress",
            &["declare_subscriber"],
            vec![gateway_heartbeats.clone()],
        ),
        rule(
            "robot_out_heartbeats",
            "egress",
            &["put"],
            vec![gateway_heartbeats],
        ),
        rule(
            "robot_out_queries",
            "egress",
            &["query"],
            any_robot(NODE_QUERYABLES),
        ),
        // Workstations: read-only.
        rule(
            "workstation_in_read",
            "ingress",
            &[
                "declare_subscriber",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            vec![all.clone()],
        ),
        rule(
            "workstation_in_state",
            "ingress",
            &["query"],
            any_robot(&["state"]),
        ),
        rule(
            "workstation_out_read",
            "egress",
            &["put", "liveliness_token"],
            vec![all],
        ),
        rule(
            "workstation_out_state",
            "egress",
            &["reply", "declare_queryable"],
            any_robot(&["state"]),
        ),
    ];
    let mut subjects = vec![
        json!({ "id": "gateways", "usernames": cell.gateways }),
        json!({ "id": "robots", "usernames": cell.robots }),
    ];
    let mut policies = vec![
        json!({ "id": "gateways", "subjects": ["gateways"], "rules": [
            "gateway_in_subscribe", "gateway_in_presence", "gateway_in_command", "gateway_in_ask",
            "gateway_out_data", "gateway_out_answers", "gateway_out_presence",
            "publisher_out_subscribers"] }),
        json!({ "id": "robots", "subjects": ["robots"], "rules": [
            "robot_in_gateways", "robot_out_gateways", "robot_in_heartbeats", "robot_out_heartbeats",
            "robot_out_queries", "publisher_out_subscribers"] }),
    ];
    if !cell.workstations.is_empty() {
        subjects.push(json!({ "id": "workstations", "usernames": cell.workstations }));
        policies.push(json!({ "id": "workstations", "subjects": ["workstations"], "rules": [
            "workstation_in_read", "workstation_in_state", "workstation_out_read", "workstation_out_state"] }));
    }
    // Each gateway declares its token and its heartbeat under its own id.
    for g in &cell.gateways {
        let id = format!("gateway_{g}");
        rules.push(rule(
            &format!("{id}_in_token"),
            "ingress",
            &["liveliness_token"],
            vec![format!("{PREFIX}/gateway/{g}/alive")],
        ));
        rules.push(rule(
            &format!("{id}_in_heartbeat"),
            "ingress",
            &["put"],
            vec![format!("{PREFIX}/gateway/{g}/heartbeat")],
        ));
        subjects.push(json!({ "id": id, "usernames": [g] }));
        policies.push(json!({ "id": id, "subjects": [id], "rules": [
            format!("{id}_in_token"), format!("{id}_in_heartbeat")] }));
    }
    for r in &cell.robots {
        let own = |suffix: &str| format!("robot_{r}_{suffix}");
        rules.push(rule(
            &own("in_publish"),
            "ingress",
            &["put"],
            robot_keys(r, NODE_PUTS),
        ));
        rules.push(rule(
            &own("in_answer"),
            "ingress",
            &["declare_queryable", "reply"],
            robot_keys(r, NODE_QUERYABLES),
        ));
        rules.push(rule(
            &own("in_token"),
            "ingress",
            &["liveliness_token"],
            robot_keys(r, &["alive"]),
        ));
        rules.push(rule(
            &own("in_subscribe"),
            "ingress",
            &["declare_subscriber"],
            robot_keys(r, NODE_RECEIVES),
        ));
        rules.push(rule(
            &own("out_receive"),
            "egress",
            &["put"],
            robot_keys(r, NODE_RECEIVES),
        ));
        let subject = format!("robot_{r}");
        subjects.push(json!({ "id": subject, "usernames": [r] }));
        policies.push(json!({ "id": subject, "subjects": [subject], "rules": [
            own("in_publish"), own("in_answer"), own("in_token"), own("in_subscribe"), own("out_receive")] }));
    }
    for r in &cell.sensor_drivers {
        let id = format!("sensor_{r}");
        rules.push(rule(
            &format!("{id}_in_put"),
            "ingress",
            &["put"],
            robot_keys(r, &["sensors"]),
        ));
        subjects.push(json!({ "id": id, "usernames": [sensor_user(r)] }));
        policies.push(json!({ "id": id, "subjects": [id], "rules": [format!("{id}_in_put"), "publisher_out_subscribers"] }));
    }
    if let Some(ros) = &cell.ros2 {
        ros2_rules(cell, ros, &mut rules, &mut subjects, &mut policies);
    }
    Ok(json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }))
}

/// The ROS 2 rules (rmw_zenoh's keys: data under `<domain>/`, the graph's
/// tokens under `@ros2_lv/<domain>/`, a transient-local publisher's cache
/// and liveliness under `<data key>/@adv/`, a verbatim chunk no `**`
/// crosses).
///
/// Zenoh's ACL applies a rule, allow or deny, only to keys it *includes*:
/// a deny rule stops a concrete key under `/haptic`, but not a wildcard
/// put such as `0/**`, which an allow rule of `0/**` includes. So the ROS
/// users' writes are bounded by [`RosCell::user_topics`] when it is given
/// (nothing they put can then reach a key outside it); the deny rule keeps
/// haptic's names out of it.
fn ros2_rules(
    cell: &Cell,
    ros: &RosCell,
    rules: &mut Vec<Value>,
    subjects: &mut Vec<Value>,
    policies: &mut Vec<Value>,
) {
    use haptic_proto::ros2::{default_namespace, rmw::mangle};
    let d = ros.domain_id;
    let domain = format!("{d}/**");
    let adv = format!("{d}/**/@adv/**");
    let graph = format!("@ros2_lv/{d}/**");
    // A name's data keys, and its graph tokens (node, publishers,
    // subscriptions: the node's namespace in the 8th chunk, a topic in the
    // 10th).
    let data = |name: &str| format!("{d}/{}/**", name.trim_matches('/'));
    let tokens = |ns: &str| format!("@ros2_lv/{d}/*/*/*/*/*/{}/**", mangle(ns));
    let haptic = "/haptic";
    let under_haptic = mangle("/haptic/");
    // What the ROS users may write: their topics (and services) when
    // listed, else the whole domain.
    let mut user_writes: Vec<String> = match ros.user_topics.is_empty() {
        true => vec![domain.clone(), adv.clone()],
        false => ros
            .user_topics
            .iter()
            .flat_map(|t| [data(t), format!("{}/@adv/**", data(t))])
            .collect(),
    };
    user_writes.push(graph.clone());
    rules.extend([
        // Readers: workstations, ROS users; robots read their arm's pose.
        rule(
            "ros2_in_subscribe",
            "ingress",
            &["declare_subscriber"],
            vec![domain.clone(), adv.clone()],
        ),
        rule(
            "ros2_in_graph",
            "ingress",
            &["declare_liveliness_subscriber", "liveliness_query"],
            vec![graph.clone(), adv.clone()],
        ),
        rule("ros2_in_history", "ingress", &["query"], vec![adv.clone()]),
        rule(
            "ros2_out_read",
            "egress",
            &["put", "liveliness_token"],
            vec![domain.clone(), adv.clone(), graph.clone()],
        ),
        // (A cache's replies carry the samples' own keys.)
        rule(
            "ros2_out_history",
            "egress",
            &["reply", "declare_queryable"],
            vec![domain.clone(), adv.clone()],
        ),
        // Publishers learn of their subscribers.
        rule(
            "ros2_out_subscribers",
            "egress",
            &["declare_subscriber"],
            vec![domain.clone(), adv.clone()],
        ),
        // A cache hears the queries for its history.
        rule(
            "ros2_out_history_queries",
            "egress",
            &["query"],
            vec![adv.clone()],
        ),
        // The ROS stack's machines: their topics and services, their
        // nodes in the graph...
        rule(
            "ros2_user_in",
            "ingress",
            &[
                "put",
                "query",
                "reply",
                "declare_queryable",
                "liveliness_token",
            ],
            user_writes,
        ),
        rule(
            "ros2_user_out",
            "egress",
            &[
                "query",
                "reply",
                "declare_queryable",
                "declare_liveliness_subscriber",
            ],
            vec![domain.clone(), adv.clone(), graph.clone()],
        ),
        // ...but nothing under haptic's names: data, caches, nodes in its
        // namespace, publishers of its topics or servers of its services
        // (subscribing to them is reading).
        json!({ "id": "ros2_user_not_haptic", "permission": "deny", "flows": ["ingress"],
            "messages": ["put", "reply", "declare_queryable", "liveliness_token"],
            "key_exprs": [data(haptic), format!("{d}/haptic/**/@adv/pub/**"), tokens(haptic),
                format!("@ros2_lv/{d}/*/*/*/*/*/{under_haptic}$*/**"),
                format!("@ros2_lv/{d}/*/*/*/MP/*/*/*/{under_haptic}$*/**"),
                format!("@ros2_lv/{d}/*/*/*/SS/*/*/*/{under_haptic}$*/**")] }),
        // Gateways: goal poses, from their ROS node (namespace /haptic).
        rule(
            "ros2_gateway_in",
            "ingress",
            &["put"],
            vec![format!("{d}/haptic/*/goal_pose/**")],
        ),
        rule(
            "ros2_gateway_in_token",
            "ingress",
            &["liveliness_token"],
            vec![tokens(haptic)],
        ),
    ]);
    let readers = [
        "ros2_in_subscribe",
        "ros2_in_graph",
        "ros2_in_history",
        "ros2_out_read",
        "ros2_out_history",
    ];
    policies.push(
        json!({ "id": "ros2_gateways", "subjects": ["gateways"], "rules": [
        "ros2_gateway_in", "ros2_gateway_in_token", "ros2_out_subscribers"] }),
    );
    policies.push(
        json!({ "id": "ros2_robots", "subjects": ["robots"], "rules": [
        "ros2_in_subscribe", "ros2_out_read", "ros2_out_subscribers",
        "ros2_out_history_queries"] }),
    );
    if !cell.workstations.is_empty() {
        policies.push(
            json!({ "id": "ros2_workstations", "subjects": ["workstations"],
            "rules": readers }),
        );
    }
    if !ros.users.is_empty() {
        subjects.push(json!({ "id": "ros2_users", "usernames": ros.users }));
        policies.push(json!({ "id": "ros2_users", "subjects": ["ros2_users"],
            "rules": readers.iter().chain(&["ros2_out_subscribers", "ros2_out_history_queries",
                "ros2_user_in", "ros2_user_out", "ros2_user_not_haptic"]).collect::<Vec<_>>() }));
    }
    // Each robot: its namespace (but not its own goal pose, the gateway's),
    // the servo topic and ROS's shared `/diagnostics` (every robot's
    // statuses there are named by its id; ROS has no per-publisher topic
    // for them).
    for r in &cell.robots {
        let ns = default_namespace(r);
        let id = format!("ros2_robot_{r}");
        rules.push(rule(
            &format!("{id}_in_publish"),
            "ingress",
            &["put"],
            vec![data(&ns), data(&ros.servo_topic), data("/diagnostics")],
        ));
        rules.push(
            json!({ "id": format!("{id}_not_goal"), "permission": "deny",
            "flows": ["ingress"], "messages": ["put"],
            "key_exprs": [data(&format!("{ns}/goal_pose"))] }),
        );
        rules.push(rule(
            &format!("{id}_in_token"),
            "ingress",
            &["liveliness_token"],
            vec![tokens(&ns), format!("{}/@adv/pub/**", data(&ns))],
        ));
        rules.push(rule(
            &format!("{id}_in_cache"),
            "ingress",
            &["declare_queryable"],
            vec![format!("{}/@adv/**", data(&ns))],
        ));
        rules.push(rule(
            &format!("{id}_in_reply"),
            "ingress",
            &["reply"],
            vec![data(&ns), format!("{}/@adv/**", data(&ns))],
        ));
        policies.push(
            json!({ "id": id, "subjects": [format!("robot_{r}")], "rules": [
            format!("{id}_in_publish"), format!("{id}_not_goal"), format!("{id}_in_token"),
            format!("{id}_in_cache"), format!("{id}_in_reply")] }),
        );
    }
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
/// per line, read only by the router) and one `<user>.json5` per user (a
/// client of `connect` with its own credentials). Passwords are random (24
/// bytes, hex); the files holding them are mode 0600. Run again to rotate
/// every password.
pub fn provision(
    dir: &Path,
    cell: &Cell,
    listen: &[String],
    connect: &[String],
) -> Result<Provisioned, AclError> {
    let users = cell.users()?;
    let acl = access_control(cell)?;
    let werr = |path: &Path| {
        let path = path.to_path_buf();
        move |source| AclError::Write { path, source }
    };
    std::fs::create_dir_all(dir).map_err(werr(dir))?;
    let mut dictionary = String::new();
    let mut clients = Vec::new();
    for (user, kind) in &users {
        let mut raw = [0u8; 24];
        getrandom::fill(&mut raw).map_err(|e| AclError::Random(e.to_string()))?;
        let password: String = raw.iter().map(|b| format!("{b:02x}")).collect();
        dictionary.push_str(&format!("{user}:{password}\n"));
        let client = json!({
            "mode": "client",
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
        let path = dir.join(format!("{user}.json5"));
        let text = format!(
            "// The Zenoh client of {kind} `{user}` (haptic-gateway provision): keep it private.\n{}\n",
            serde_json::to_string_pretty(&client).unwrap_or_default()
        );
        write_private(&path, &text).map_err(werr(&path))?;
        clients.push((user.clone(), path));
    }
    let users_path = dir.join("users.txt");
    write_private(&users_path, &dictionary).map_err(werr(&users_path))?;
    let router = json!({
        "mode": "router",
        "listen": { "endpoints": listen },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "auth": { "usrpwd": { "dictionary_file": users_path.display().to_string() } },
            "link": { "tx": { "lease": 3000, "keep_alive": 4,
                "queue": { "congestion_control": { "block": { "wait_before_close": 250000 } } } } },
        },
        "access_control": acl,
    });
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

fn write_private(path: &Path, text: &str) -> std::io::Result<()> {
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut f = options.open(path)?;
    f.write_all(text.as_bytes())?;
    f.sync_all()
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
        let acl = access_control(&cell()).unwrap();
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
        let acl = access_control(&cell()).unwrap();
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
        assert_eq!(shipped["access_control"], access_control(&example).unwrap());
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
