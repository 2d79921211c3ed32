//! The deployed topology on loopback, for the system tests: a Zenoh router opened
//! from `config/zenoh/router.json5`, robot nodes and the gateway as child
//! processes of the built binaries (clients of the router, from
//! `config/zenoh/client.json5`), and two workstations — a
//! Zenoh client subscribed to the robots' events and an HTTP client on the
//! gateway's event stream — each in its own session.
//!
//! Every wait is bounded and waits on something the system says (a line a
//! process prints, liveliness, an event, a reply), never on a sleep.

use super::api::Api;
use super::procs::Proc;
use super::root;
use super::sse::SseReader;
use haptic_proto::api::RobotView;
use haptic_proto::events::StoredEvent;
use haptic_proto::keys;
use haptic_proto::msg::{self, RobotState};
use reqwest::{Client, StatusCode};
use serde_json::{Value, json};
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tokio::time::timeout;
use zenoh::Session;

pub const WAIT: Duration = Duration::from_secs(15);
pub const TOKEN: &str = "system-token";

/// A Zenoh router session opened from the shipped configuration, listening
/// on a loopback port; it can be closed and reopened on the same port.
pub struct Router {
    session: Option<Session>,
    pub endpoint: String,
    /// Its configuration file (kept for a restart).
    file: std::path::PathBuf,
}

impl Router {
    pub async fn start() -> Router {
        Router::open(&root().join("config/zenoh/router.json5"), "tcp/127.0.0.1:0").await
    }

    /// A provisioned cell (`haptic-gateway provision`, its files written
    /// into `dir`) and its router, with authentication and access
    /// control, listening on a free loopback port.
    pub async fn provisioned(
        dir: &Path,
        cell: &haptic_runtime::acl::Cell,
    ) -> (Router, haptic_runtime::acl::Provisioned) {
        let p = haptic_runtime::acl::provision(
            dir,
            cell,
            &["tcp/127.0.0.1:0".into()],
            &["tcp/127.0.0.1:7447".into()],
        )
        .unwrap();
        (Router::open(&p.router, "tcp/127.0.0.1:0").await, p)
    }

    /// The router configured by `file` (a provisioned `router.json5`),
    /// listening on `listen` instead of the file's endpoints; a restart
    /// reads the file again.
    pub async fn open(file: &Path, listen: &str) -> Router {
        let mut c = zenoh::Config::from_file(file).unwrap();
        c.insert_json5("listen/endpoints", &json!([listen]).to_string())
            .unwrap();
        let session = zenoh::open(c).await.unwrap();
        let endpoint = session.info().locators().await[0].to_string();
        Router {
            session: Some(session),
            endpoint,
            file: file.to_path_buf(),
        }
    }

    pub async fn stop(&mut self) {
        if let Some(s) = self.session.take() {
            s.close().await.unwrap();
        }
    }

    /// Opens the router again on the same port.
    pub async fn restart(&mut self) {
        self.stop().await;
        let r = Router::open(&self.file.clone(), &self.endpoint.clone()).await;
        self.session = r.session;
    }
}

pub fn config_file(name: &str) -> String {
    root().join("config/zenoh").join(name).display().to_string()
}

/// A robot node process, a client of the router.
pub fn node(robot: &str, router: &str, extra: &[&str]) -> Proc {
    node_as(robot, router, &config_file("client.json5"), extra)
}

/// The same, with its own Zenoh client configuration (its credentials).
pub fn node_as(robot: &str, router: &str, zenoh: &str, extra: &[&str]) -> Proc {
    let mut args: Vec<String> = [
        "run",
        "--robot-id",
        robot,
        "--zenoh-config",
        zenoh,
        "--connect",
        router,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    Proc::spawn(robot, "haptic-node", &args)
}

/// `http://127.0.0.1:<port>` from the `HTTP API` line that `haptic-gateway`
/// and `haptic-demo` print once they are ready.
pub async fn http_base(proc: &mut Proc) -> String {
    let line = proc.wait_line(WAIT, |l| l.contains("HTTP API")).await;
    line.split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap()
        .trim_end_matches("/api/v1/robots")
        .to_owned()
}

/// A gateway process, a client of the router, its files in `dir`.
pub struct GatewayProc {
    pub proc: Proc,
    /// `http://127.0.0.1:<port>`
    pub base: String,
}

impl GatewayProc {
    pub async fn start(dir: &Path, router: &str, goal_speed_mps: f64) -> GatewayProc {
        GatewayProc::start_with(dir, router, &format!("goal_speed_mps = {goal_speed_mps}")).await
    }

    /// The same, with `extra` (top-level keys of gateway.toml) in its
    /// configuration.
    pub async fn start_with(dir: &Path, router: &str, extra: &str) -> GatewayProc {
        GatewayProc::start_as(dir, router, &config_file("client.json5"), extra).await
    }

    /// The same, with its own Zenoh client configuration (its credentials).
    pub async fn start_as(dir: &Path, router: &str, zenoh: &str, extra: &str) -> GatewayProc {
        let mut args = GatewayProc::args(dir, dir, router, extra);
        args[3] = zenoh.to_owned();
        let mut proc = Proc::spawn("gateway", "haptic-gateway", &args);
        let base = http_base(&mut proc).await;
        GatewayProc { proc, base }
    }

    /// Its command line: its configuration written in `dir`, its history
    /// and shared configuration in `data`.
    fn args(dir: &Path, data: &Path, router: &str, extra: &str) -> Vec<String> {
        let toml = format!(
            "{extra}\nconfig_store = {:?}\n\n[http]\nlisten = \"127.0.0.1:0\"\ntoken = {TOKEN:?}\n\n[history]\ndatabase = {:?}\n",
            data.join("config.json").display().to_string(),
            data.join("history.sqlite").display().to_string(),
        );
        let path = dir.join("gateway.toml");
        std::fs::write(&path, toml).unwrap();
        vec![
            "--config".into(),
            path.display().to_string(),
            "--zenoh-config".into(),
            config_file("client.json5"),
            "--connect".into(),
            router.into(),
        ]
    }

    /// A gateway whose history and shared configuration live on a volume
    /// of their own, a 2 MiB tmpfs mounted in a private mount namespace
    /// (`unshare`: no root needed where user namespaces are allowed). Its
    /// standard input takes `fill` (a ballast file takes every free byte)
    /// and `free` (the ballast is removed), answered `filled` and `freed`.
    pub async fn start_on_small_disk(dir: &Path, router: &str) -> GatewayProc {
        let disk = dir.join("disk");
        std::fs::create_dir_all(&disk).unwrap();
        let script = r#"set -e
disk=$1; shift
mount -t tmpfs -o size=2m tmpfs "$disk"
# A background job of a script reads /dev/null unless told otherwise.
exec 3<&0
( while read -r cmd <&3; do
    case "$cmd" in
      fill) dd if=/dev/zero of="$disk/ballast" bs=4k 2>/dev/null || true; echo filled ;;
      free) rm -f "$disk/ballast"; echo freed ;;
    esac
  done ) &
exec "$@" 3<&-"#;
        let mut cmd = std::process::Command::new("unshare");
        cmd.args([
            "--user",
            "--map-root-user",
            "--mount",
            "--propagation",
            "private",
        ])
        .args(["sh", "-c", script, "sh"])
        .arg(&disk)
        .arg(super::bin("haptic-gateway"))
        .args(GatewayProc::args(dir, &disk, router, ""));
        let mut proc = Proc::spawn_command("gateway", &mut cmd, true);
        let base = http_base(&mut proc).await;
        GatewayProc { proc, base }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }
}

/// One event as a workstation sees it, reduced to what both kinds of
/// workstation can compare: the robot, the kind, and what happened.
#[derive(Debug, Clone, PartialEq)]
pub struct Seen {
    pub robot: String,
    pub kind: &'static str,
    pub what: String,
    /// The node's sequence number on that key.
    pub seq: Option<u64>,
    /// The node's stamp.
    pub stamp_s: Option<f64>,
    pub at: Instant,
}

impl Seen {
    pub fn key(&self) -> (String, &'static str, String, Option<u64>) {
        (self.robot.clone(), self.kind, self.what.clone(), self.seq)
    }
}

/// What a workstation has seen so far, to wait on.
pub struct Log(watch::Sender<Vec<Seen>>);

impl Log {
    pub fn new() -> Log {
        Log(watch::channel(Vec::new()).0)
    }

    pub fn push(&self, s: Seen) {
        self.0.send_modify(|v| v.push(s));
    }

    /// Waits until an event `pick` accepts has been seen (at any time).
    pub async fn wait(&self, what: &str, pick: impl Fn(&Seen) -> bool) -> Seen {
        self.wait_since(0, what, pick).await
    }

    /// How many events have been seen so far (for [`Log::wait_since`]).
    pub fn mark(&self) -> usize {
        self.0.borrow().len()
    }

    /// Waits for an event `pick` accepts among those after the first `from`.
    pub async fn wait_since(&self, from: usize, what: &str, pick: impl Fn(&Seen) -> bool) -> Seen {
        let mut rx = self.0.subscribe();
        let found = |v: &Vec<Seen>| v.iter().skip(from).any(&pick);
        let r = timeout(WAIT, rx.wait_for(found)).await;
        match r {
            Ok(Ok(v)) => v.iter().skip(from).find(|s| pick(s)).unwrap().clone(),
            _ => panic!("not seen within {WAIT:?}: {what}; seen: {:#?}", self.all()),
        }
    }

    pub fn all(&self) -> Vec<Seen> {
        self.0.borrow().clone()
    }
}

/// A workstation on Zenoh: its own client session, subscribed to every
/// robot's commands, emergencies and goal statuses with the documented
/// keys, decoding the JSON payloads.
pub struct ZenohWs {
    pub session: Session,
    pub log: std::sync::Arc<Log>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl ZenohWs {
    pub async fn open(router: &str) -> ZenohWs {
        ZenohWs::open_as(router, &config_file("client.json5")).await
    }

    /// The same, with its own Zenoh client configuration (its credentials).
    pub async fn open_as(router: &str, zenoh: &str) -> ZenohWs {
        let args = haptic_runtime::zenoh::ZenohArgs {
            config_file: Some(zenoh.into()),
            connect: vec![router.to_owned()],
            ..Default::default()
        };
        let session = zenoh::open(args.to_config("tcp/127.0.0.1:0").unwrap())
            .await
            .unwrap();
        let log = std::sync::Arc::new(Log::new());
        let l = log.clone();
        let sub = session
            .declare_subscriber("haptic/v1/robot/**")
            .callback(move |s| {
                let key = s.key_expr().as_str();
                let Some(robot) = keys::robot_of(key) else {
                    return;
                };
                let robot = robot.to_owned();
                let v: Value = match serde_json::from_slice(&s.payload().to_bytes()) {
                    Ok(v) => v,
                    Err(_) => return,
                };
                let text = |k: &str| v[k].as_str().unwrap_or("?").to_owned();
                let seen = |kind, what| Seen {
                    robot: robot.clone(),
                    kind,
                    what,
                    seq: v["seq"].as_u64(),
                    stamp_s: v["stamp_s"].as_f64(),
                    at: Instant::now(),
                };
                if key.ends_with("/command") {
                    l.push(seen("command", text("command")));
                } else if key.ends_with("/emergency") {
                    l.push(seen("emergency", text("state")));
                } else if key.ends_with("/goal/status") {
                    l.push(seen("goal", text("state")));
                }
            })
            .await
            .unwrap();
        ZenohWs {
            session,
            log,
            _sub: sub,
        }
    }

    /// Waits until `robot`'s liveliness token is seen.
    pub async fn alive(&self, key: String) {
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(&key)
            .history(true)
            .await
            .unwrap();
        loop {
            let s = timeout(WAIT, sub.recv_async())
                .await
                .unwrap_or_else(|_| panic!("{key} not alive within {WAIT:?}"))
                .unwrap();
            if s.kind() == zenoh::sample::SampleKind::Put {
                return;
            }
        }
    }

    /// The robot's state from its queryable.
    pub async fn state(&self, robot: &str) -> RobotState {
        let replies = self
            .session
            .get(keys::state(robot))
            .timeout(WAIT)
            .await
            .unwrap();
        let reply = timeout(WAIT, replies.recv_async()).await.unwrap().unwrap();
        msg::decode(&reply.result().unwrap().payload().to_bytes()).unwrap()
    }

    /// Waits for a published state of `robot` that `pick` accepts.
    pub async fn state_until(&self, robot: &str, pick: impl Fn(&RobotState) -> bool) -> RobotState {
        let sub = self
            .session
            .declare_subscriber(keys::state(robot))
            .await
            .unwrap();
        super::node::next(&sub, |s: &RobotState| pick(s)).await
    }
}

/// A workstation on HTTP: the gateway's event stream, read in the
/// background into a log.
pub struct SseWs {
    pub log: std::sync::Arc<Log>,
    task: tokio::task::JoinHandle<()>,
}

impl SseWs {
    pub async fn open(url: &str) -> SseWs {
        let resp = Client::new().get(url).send().await.unwrap();
        assert_eq!(resp.status(), StatusCode::OK);
        let mut sse = SseReader::new(resp);
        let log = std::sync::Arc::new(Log::new());
        let l = log.clone();
        let task = tokio::spawn(async move {
            while let Some(e) = sse.next().await {
                let Ok(d) = serde_json::from_str::<Value>(&e.data) else {
                    continue;
                };
                let robot = d["robot"].as_str().unwrap_or("?").to_owned();
                let detail = &d["detail"];
                let text = |k: &str| detail[k].as_str().unwrap_or("?").to_owned();
                let seen = |kind, what| Seen {
                    robot: robot.clone(),
                    kind,
                    what,
                    seq: detail["seq"].as_u64(),
                    stamp_s: detail["stamp_s"].as_f64(),
                    at: Instant::now(),
                };
                let s = match e.event.as_deref().unwrap_or("") {
                    "command" => seen("command", text("command")),
                    "emergency" => seen("emergency", "raised".into()),
                    "reset" => seen("emergency", "cleared".into()),
                    "goal" if detail["state"] != "sent" => seen("goal", text("state")),
                    "presence" if detail["online"] == true => seen("presence", "online".into()),
                    "presence" => seen("presence", "offline".into()),
                    "place" => seen("place", text("territory")),
                    _ => continue,
                };
                l.push(s);
            }
        });
        SseWs { log, task }
    }
}

impl Drop for SseWs {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// The events both kinds of workstation carry (the gateway adds presence
/// and place, which a Zenoh workstation learns from liveliness and state),
/// in the order they happened on the nodes. The arrival order must be that
/// order too, except among events of one tick: an emergency and its
/// `emergency_stop` command are published on two keys at two priorities,
/// and no transport orders those two.
pub fn shared_story(log: &Log) -> Vec<(String, &'static str, String, Option<u64>)> {
    let mut seen: Vec<Seen> = log
        .all()
        .into_iter()
        .filter(|s| matches!(s.kind, "command" | "emergency" | "goal"))
        .collect();
    let stamps: Vec<f64> = seen.iter().map(|s| s.stamp_s.unwrap()).collect();
    assert!(
        stamps.windows(2).all(|w| w[0] <= w[1]),
        "arrived out of order: {seen:#?}"
    );
    // Same-tick events in a fixed order.
    seen.sort_by(|a, b| {
        a.stamp_s
            .partial_cmp(&b.stamp_s)
            .unwrap()
            .then_with(|| a.kind.cmp(b.kind))
    });
    seen.iter().map(Seen::key).collect()
}

pub fn stroke(from_x: f64, to_x: f64) -> Value {
    json!({ "touch": { "kind": "stroke", "from_m": [from_x, 0.0, 0.107], "to_m": [to_x, 0.0, 0.107] } })
}

pub fn push_left(force_n: f64) -> Value {
    // On the right side, towards -x, ramped slowly (about 20 N/s: far below
    // the force-rate threshold).
    json!({ "touch": { "kind": "press", "point_m": [0.1, 0.0, 0.05], "direction": [-1.0, 0.0, 0.0],
                       "force_n": force_n, "ramp_s": 0.45, "hold_s": 0.4 } })
}

pub fn slap() -> Value {
    json!({ "touch": { "kind": "slap", "point_m": [0.1, 0.0, 0.05], "peak_n": 10.0 } })
}

/// Resets `robot`'s emergency stop, asking again while the robot refuses
/// it (409: the shell is still pressed).
pub async fn reset(api: &Api, robot: &str) {
    let deadline = Instant::now() + WAIT;
    loop {
        let refused = match api.reset(robot).await {
            Ok(_) => return,
            Err(r) => r,
        };
        assert_eq!(refused.status, StatusCode::CONFLICT, "{refused:?}");
        assert!(Instant::now() < deadline, "reset refused: {refused:?}");
        tokio::task::yield_now().await;
    }
}

/// Starts router, gateway and robots; returns once every robot is online
/// at the gateway and tared.
pub struct System {
    pub router: Router,
    pub gw: GatewayProc,
    pub nodes: Vec<Proc>,
    pub zws: ZenohWs,
    pub sse: SseWs,
    pub http: Client,
}

impl System {
    pub async fn start(dir: &Path, robots: &[&str], goal_speed_mps: f64) -> System {
        System::start_with(dir, robots, &format!("goal_speed_mps = {goal_speed_mps}")).await
    }

    /// The same, with `extra` in the gateway's configuration.
    pub async fn start_with(dir: &Path, robots: &[&str], extra: &str) -> System {
        let router = Router::start().await;
        let zws = ZenohWs::open(&router.endpoint).await;
        let gw = GatewayProc::start_with(dir, &router.endpoint, extra).await;
        let sse = SseWs::open(&gw.url("/api/v1/events/stream")).await;
        let nodes = robots
            .iter()
            .map(|r| node(r, &router.endpoint, &[]))
            .collect();
        System::ready_all(router, gw, nodes, zws, sse, robots).await
    }

    /// The deployed topology of a provisioned cell (`haptic-gateway
    /// provision`, files in `dir/zenoh`): the router with authentication
    /// and access control, gateway `gateway-1`, each robot and the
    /// workstation `ws` logged in as themselves.
    pub async fn start_secured(dir: &Path, robots: &[&str]) -> System {
        let zdir = dir.join("zenoh");
        let cell = haptic_runtime::acl::Cell {
            gateways: vec!["gateway-1".into()],
            robots: robots.iter().map(|r| r.to_string()).collect(),
            workstations: vec!["ws".into()],
            sensor_drivers: Vec::new(),
            ros2: None,
        };
        let (router, p) = Router::provisioned(&zdir, &cell).await;
        let file = |user: &str| p.client(user).unwrap().display().to_string();
        let zws = ZenohWs::open_as(&router.endpoint, &file("ws")).await;
        let gw = GatewayProc::start_as(
            dir,
            &router.endpoint,
            &file("gateway-1"),
            "goal_speed_mps = 0.2",
        )
        .await;
        let sse = SseWs::open(&gw.url("/api/v1/events/stream")).await;
        let nodes = robots
            .iter()
            .map(|r| node_as(r, &router.endpoint, &file(r), &[]))
            .collect();
        System::ready_all(router, gw, nodes, zws, sse, robots).await
    }

    async fn ready_all(
        router: Router,
        gw: GatewayProc,
        nodes: Vec<Proc>,
        zws: ZenohWs,
        sse: SseWs,
        robots: &[&str],
    ) -> System {
        let sys = System {
            router,
            gw,
            nodes,
            zws,
            sse,
            http: Client::new(),
        };
        for r in robots {
            sys.ready(r).await;
        }
        sys
    }

    /// Waits until `robot` is online at the gateway and tared.
    pub async fn ready(&self, robot: &str) {
        self.zws.alive(keys::robot_alive(robot)).await;
        self.zws.state_until(robot, |s| s.tared).await;
        self.rest_until(robot, |v| {
            v.online && v.state.as_ref().is_some_and(|s| s.tared)
        })
        .await;
    }

    /// Waits until the gateway's view of `robot` satisfies `pick`: its copy
    /// of the state is refreshed as the node publishes it, so each miss
    /// waits for the next publication.
    pub async fn rest_until(&self, robot: &str, pick: impl Fn(&RobotView) -> bool) -> RobotView {
        let deadline = Instant::now() + WAIT;
        loop {
            let v = self.robot(robot).await;
            if pick(&v) {
                return v;
            }
            assert!(Instant::now() < deadline, "{robot} at the gateway: {v:?}");
            self.zws.state_until(robot, |_| true).await;
        }
    }

    /// The gateway's HTTP API, as the holder of its own token.
    pub fn api(&self) -> Api {
        Api::new(self.gw.url("")).as_holder(TOKEN)
    }

    pub async fn touch(&self, robot: &str, body: Value) {
        self.api()
            .touch(robot, &body)
            .await
            .expect("a virtual touch");
    }

    pub async fn robot(&self, robot: &str) -> RobotView {
        self.api()
            .robot(robot)
            .await
            .expect("a robot the gateway knows")
    }

    /// The history's events `query` picks (`robot=arm-a&kind=presence`).
    pub async fn history(&self, query: &str) -> Vec<StoredEvent> {
        self.api().events(query).await.events
    }

    /// Both workstations have seen the event.
    pub async fn both(&self, what: &str, pick: impl Fn(&Seen) -> bool + Copy) -> (Seen, Seen) {
        self.both_since((0, 0), what, pick).await
    }

    /// Where both workstations' logs are now.
    pub fn mark(&self) -> (usize, usize) {
        (self.zws.log.mark(), self.sse.log.mark())
    }

    /// Both workstations have seen the event since `mark`.
    pub async fn both_since(
        &self,
        mark: (usize, usize),
        what: &str,
        pick: impl Fn(&Seen) -> bool + Copy,
    ) -> (Seen, Seen) {
        let z = self.zws.log.wait_since(mark.0, what, pick).await;
        let h = self.sse.log.wait_since(mark.1, what, pick).await;
        (z, h)
    }
}
