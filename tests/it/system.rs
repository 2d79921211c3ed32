//! The whole system as it is deployed, on loopback: a Zenoh router opened
//! from `config/zenoh/router.json5`, robot nodes and the gateway as child
//! processes of the built binaries (clients of the router, from
//! `config/zenoh/client.json5`), and two workstations — a
//! Zenoh client subscribed to the robots' events and an HTTP client on the
//! gateway's event stream — each in its own session.
//!
//! Every wait is bounded and waits on something the system says (a line a
//! process prints, liveliness, an event, a reply), never on a sleep.

use crate::http::tokio_stream_lite::SseReader;
use crate::procs::Proc;
use crate::support::root;
use haptic_proto::keys;
use haptic_proto::msg::{self, RobotState};
use reqwest::{Client, StatusCode};
use serde_json::{Value, json};
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tokio::time::timeout;
use zenoh::Session;

const WAIT: Duration = Duration::from_secs(15);
const TOKEN: &str = "system-token";

/// A Zenoh router session opened from the shipped configuration, listening
/// on a loopback port; it can be closed and reopened on the same port.
pub struct Router {
    session: Option<Session>,
    pub endpoint: String,
}

impl Router {
    pub async fn start() -> Router {
        Router::open("tcp/127.0.0.1:0").await
    }

    async fn open(listen: &str) -> Router {
        let mut c = zenoh::Config::from_file(root().join("config/zenoh/router.json5")).unwrap();
        c.insert_json5("listen/endpoints", &json!([listen]).to_string())
            .unwrap();
        let session = zenoh::open(c).await.unwrap();
        let endpoint = session.info().locators().await[0].to_string();
        Router {
            session: Some(session),
            endpoint,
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
        let r = Router::open(&self.endpoint.clone()).await;
        self.session = r.session;
    }
}

fn config_file(name: &str) -> String {
    root().join("config/zenoh").join(name).display().to_string()
}

/// A robot node process, a client of the router.
pub fn node(robot: &str, router: &str, extra: &[&str]) -> Proc {
    let mut args: Vec<String> = [
        "run",
        "--robot-id",
        robot,
        "--zenoh-config",
        &config_file("client.json5"),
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
async fn http_base(proc: &mut Proc) -> String {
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
        let toml = format!(
            "goal_speed_mps = {goal_speed_mps}\nconfig_store = {:?}\n\n[http]\nlisten = \"127.0.0.1:0\"\ntoken = {TOKEN:?}\n\n[history]\ndatabase = {:?}\n",
            dir.join("config.json").display().to_string(),
            dir.join("history.sqlite").display().to_string(),
        );
        let path = dir.join("gateway.toml");
        std::fs::write(&path, toml).unwrap();
        let args: Vec<String> = vec![
            "--config".into(),
            path.display().to_string(),
            "--zenoh-config".into(),
            config_file("client.json5"),
            "--connect".into(),
            router.into(),
        ];
        let mut proc = Proc::spawn("gateway", "haptic-gateway", &args);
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
    fn key(&self) -> (String, &'static str, String, Option<u64>) {
        (self.robot.clone(), self.kind, self.what.clone(), self.seq)
    }
}

/// What a workstation has seen so far, to wait on.
pub struct Log(watch::Sender<Vec<Seen>>);

impl Log {
    fn new() -> Log {
        Log(watch::channel(Vec::new()).0)
    }

    fn push(&self, s: Seen) {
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
        let args = haptic_runtime::zenoh::ZenohArgs {
            config_file: Some(config_file("client.json5").into()),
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
        crate::node::next(&sub, |s: &RobotState| pick(s)).await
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
fn shared_story(log: &Log) -> Vec<(String, &'static str, String, Option<u64>)> {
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

async fn post(c: &Client, url: String, body: Value) -> (StatusCode, Value) {
    let r = c
        .post(url)
        .bearer_auth(TOKEN)
        .json(&body)
        .timeout(WAIT)
        .send()
        .await
        .unwrap();
    let status = r.status();
    (status, r.json().await.unwrap_or(Value::Null))
}

async fn get(c: &Client, url: String) -> Value {
    c.get(url)
        .timeout(WAIT)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

fn stroke(from_x: f64, to_x: f64) -> Value {
    json!({ "touch": { "kind": "stroke", "from_m": [from_x, 0.0, 0.107], "to_m": [to_x, 0.0, 0.107] } })
}

fn push_left(force_n: f64) -> Value {
    // On the right side, towards -x, ramped slowly (about 20 N/s: far below
    // the force-rate threshold).
    json!({ "touch": { "kind": "press", "point_m": [0.1, 0.0, 0.05], "direction": [-1.0, 0.0, 0.0],
                       "force_n": force_n, "ramp_s": 0.45, "hold_s": 0.4 } })
}

fn slap() -> Value {
    json!({ "touch": { "kind": "slap", "point_m": [0.1, 0.0, 0.05], "peak_n": 10.0 } })
}

/// Resets an emergency through REST; the node refuses while the shell is
/// still pressed, so this asks again after each refusal (bounded).
async fn reset(c: &Client, gw: &GatewayProc, robot: &str) {
    let deadline = Instant::now() + WAIT;
    loop {
        let (status, body) = post(
            c,
            gw.url(&format!("/api/v1/robots/{robot}/reset")),
            json!({ "by": "carol", "reason": "checked" }),
        )
        .await;
        if status == StatusCode::OK {
            return;
        }
        assert_eq!(status, StatusCode::CONFLICT, "{body}");
        assert!(Instant::now() < deadline, "reset refused: {body}");
        tokio::task::yield_now().await;
    }
}

/// Starts router, gateway and robots; returns once every robot is online
/// at the gateway and tared.
struct System {
    router: Router,
    gw: GatewayProc,
    nodes: Vec<Proc>,
    zws: ZenohWs,
    sse: SseWs,
    http: Client,
}

impl System {
    async fn start(dir: &Path, robots: &[&str], goal_speed_mps: f64) -> System {
        let router = Router::start().await;
        let zws = ZenohWs::open(&router.endpoint).await;
        let gw = GatewayProc::start(dir, &router.endpoint, goal_speed_mps).await;
        let sse = SseWs::open(&gw.url("/api/v1/events/stream")).await;
        let nodes = robots
            .iter()
            .map(|r| node(r, &router.endpoint, &[]))
            .collect();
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
    async fn ready(&self, robot: &str) {
        self.zws.alive(keys::robot_alive(robot)).await;
        self.zws.state_until(robot, |s| s.tared).await;
        self.rest_until(robot, |v| {
            v["online"] == true && v["state"]["tared"] == true
        })
        .await;
    }

    /// Waits until the gateway's view of `robot` satisfies `pick`: its copy
    /// of the state is refreshed as the node publishes it, so each miss
    /// waits for the next publication.
    async fn rest_until(&self, robot: &str, pick: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + WAIT;
        loop {
            let v = self.robot(robot).await;
            if pick(&v) {
                return v;
            }
            assert!(Instant::now() < deadline, "{robot} at the gateway: {v}");
            self.zws.state_until(robot, |_| true).await;
        }
    }

    async fn touch(&self, robot: &str, body: Value) {
        let (status, b) = post(
            &self.http,
            self.gw.url(&format!("/api/v1/robots/{robot}/touch")),
            body,
        )
        .await;
        assert_eq!(status, StatusCode::ACCEPTED, "{b}");
    }

    async fn robot(&self, robot: &str) -> Value {
        get(&self.http, self.gw.url(&format!("/api/v1/robots/{robot}"))).await
    }

    /// Both workstations have seen the event.
    async fn both(&self, what: &str, pick: impl Fn(&Seen) -> bool + Copy) -> (Seen, Seen) {
        self.both_since((0, 0), what, pick).await
    }

    /// Where both workstations' logs are now.
    fn mark(&self) -> (usize, usize) {
        (self.zws.log.mark(), self.sse.log.mark())
    }

    /// Both workstations have seen the event since `mark`.
    async fn both_since(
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_robots_two_workstations_one_story() {
    let dir = tempfile::tempdir().unwrap();
    let sys = System::start(dir.path(), &["arm-a", "arm-b"], 0.2).await;
    let b_before = sys.zws.state("arm-b").await;

    // A stroke on A: A goes to territory 2, B does not move.
    let t0 = Instant::now();
    sys.touch("arm-a", stroke(0.01, -0.04)).await;
    let (z, h) = sys
        .both("A's goal reached", |s| {
            s.robot == "arm-a" && s.kind == "goal" && s.what == "reached"
        })
        .await;
    eprintln!(
        "stroke on A -> goal reached: zenoh ws {:?}, http ws {:?}",
        z.at - t0,
        h.at - t0
    );
    let a = sys.robot("arm-a").await;
    assert_eq!(a["territory"], "territory-2", "{a}");
    let b = sys.robot("arm-b").await;
    assert_eq!(b["territory"], "territory-1", "{b}");
    let b_after = sys.zws.state("arm-b").await;
    assert_eq!(b_after.pose, b_before.pose);
    assert!(sys.zws.log.all().iter().all(|s| s.robot != "arm-b"));

    // A slap on B: both workstations get the emergency; REST reset clears it.
    let t0 = Instant::now();
    sys.touch("arm-b", slap()).await;
    let (z, h) = sys
        .both("B's emergency", |s| {
            s.robot == "arm-b" && s.kind == "emergency" && s.what == "raised"
        })
        .await;
    eprintln!(
        "slap on B -> emergency: zenoh ws {:?}, http ws {:?}",
        z.at - t0,
        h.at - t0
    );
    sys.rest_until("arm-b", |r| r["state"]["motion"] == "halted")
        .await;
    reset(&sys.http, &sys.gw, "arm-b").await;
    sys.both("B's emergency cleared", |s| {
        s.robot == "arm-b" && s.kind == "emergency" && s.what == "cleared"
    })
    .await;

    // Before the change, a steady 9 N push is followed.
    sys.touch("arm-a", push_left(9.0)).await;
    sys.both("A follows", |s| {
        s.robot == "arm-a" && s.kind == "command" && s.what == "follow_left"
    })
    .await;
    sys.zws.state_until("arm-a", |s| !s.touched).await;

    // A configuration change through REST reaches both nodes: the
    // emergency force threshold drops to 6 N, and the same push now stops
    // either robot.
    let r = sys
        .http
        .get(sys.gw.url("/api/v1/config"))
        .send()
        .await
        .unwrap();
    let etag = r.headers()["etag"].to_str().unwrap().to_owned();
    let r = sys
        .http
        .patch(sys.gw.url("/api/v1/config"))
        .bearer_auth(TOKEN)
        .header("If-Match", &etag)
        .json(&json!({ "node": { "recognition": { "emergency_force_n": 6.0 } } }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let done: Value = r.json().await.unwrap();
    for robot in ["arm-a", "arm-b"] {
        assert_eq!(done["acknowledged"][robot]["accepted"], true, "{done}");
    }
    for robot in ["arm-a", "arm-b"] {
        sys.zws.state_until(robot, |s| !s.touched).await;
        let mark = sys.mark();
        sys.touch(robot, push_left(9.0)).await;
        sys.both_since(mark, "an emergency on force after the change", |s| {
            s.robot == robot && s.kind == "emergency" && s.what == "raised"
        })
        .await;
        let st = sys.zws.state(robot).await;
        assert_eq!(
            st.emergency.as_ref().map(|e| e.cause),
            Some(haptic_proto::EmergencyCause::Force),
            "{st:?}"
        );
        reset(&sys.http, &sys.gw, robot).await;
    }
    sys.both("A's second emergency cleared", |s| {
        s.robot == "arm-a" && s.kind == "emergency" && s.what == "cleared" && s.seq == Some(2)
    })
    .await;
    sys.both("B's second emergency cleared", |s| {
        s.robot == "arm-b" && s.kind == "emergency" && s.what == "cleared" && s.seq == Some(4)
    })
    .await;

    // The Zenoh state queryable and the REST state agree (robots at rest).
    for robot in ["arm-a", "arm-b"] {
        let z = sys.zws.state_until(robot, |s| s.emergency.is_none()).await;
        let q = sys.zws.state(robot).await;
        let h = sys.robot(robot).await;
        let rest: RobotState = serde_json::from_value(h["state"].clone()).unwrap();
        for s in [&z, &rest] {
            assert_eq!(s.pose, q.pose, "{robot}");
            assert_eq!(s.emergency, q.emergency, "{robot}");
            assert_eq!(s.goal, q.goal, "{robot}");
            assert_eq!(s.tared, q.tared, "{robot}");
            assert_eq!(s.source, q.source, "{robot}");
        }
    }

    // Both workstations saw the same events, in the same order.
    let z = shared_story(&sys.zws.log);
    let h = shared_story(&sys.sse.log);
    assert_eq!(z, h);
    assert!(z.len() >= 10, "{z:#?}");
    eprintln!("both workstations saw the same {} events", z.len());
    drop(sys);
}

async fn send_goal(sys: &System, robot: &str, territory: &str) {
    let (status, body) = post(
        &sys.http,
        sys.gw.url(&format!("/api/v1/robots/{robot}/goal")),
        json!({ "territory": territory, "level": "home", "by": "dave" }),
    )
    .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{body}");
}

async fn history(sys: &System, query: &str) -> Vec<Value> {
    let page = get(&sys.http, sys.gw.url(&format!("/api/v1/events?{query}"))).await;
    page["events"].as_array().unwrap().clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_node_goes_offline_loses_its_goal_and_comes_back() {
    let dir = tempfile::tempdir().unwrap();
    // Slow goals, so the robot is still on its way when it dies.
    let mut sys = System::start(dir.path(), &["arm-a"], 0.05).await;
    send_goal(&sys, "arm-a", "territory-2").await;
    sys.both("the goal active", |s| {
        s.kind == "goal" && s.what == "active"
    })
    .await;

    let mark = sys.mark();
    let killed = Instant::now();
    sys.nodes[0].kill9();
    let off = sys
        .sse
        .log
        .wait_since(mark.1, "offline", |s| {
            s.kind == "presence" && s.what == "offline"
        })
        .await;
    let took = off.at - killed;
    eprintln!("killed node offline at the HTTP workstation after {took:?}");
    assert!(took < Duration::from_secs(1), "offline after {took:?}");
    sys.sse
        .log
        .wait_since(mark.1, "goal cancelled", |s| {
            s.kind == "goal" && s.what == "cancelled"
        })
        .await;
    let a = sys.robot("arm-a").await;
    assert_eq!(a["online"], false, "{a}");
    assert!(a["goal"].is_null(), "{a}");
    let events = history(&sys, "robot=arm-a").await;
    let has = |kind: &str, key: &str, value: Value| {
        events
            .iter()
            .any(|e| e["kind"] == kind && e["detail"][key] == value)
    };
    assert!(has("presence", "online", json!(false)), "{events:#?}");
    assert!(has("goal", "state", json!("cancelled")), "{events:#?}");
    assert!(has("goal", "state", json!("sent")), "{events:#?}");

    // Restarted, it comes back with its state.
    let restarted = Instant::now();
    sys.nodes[0] = node("arm-a", &sys.router.endpoint, &[]);
    sys.ready("arm-a").await;
    eprintln!(
        "restarted node online and tared at the gateway after {:?}",
        restarted.elapsed()
    );
    let a = sys.robot("arm-a").await;
    assert_eq!(a["online"], true, "{a}");
    assert_eq!(a["state"]["motion"], "idle", "{a}");
    assert!(a["territory"].is_string(), "{a}");
    let events = history(&sys, "robot=arm-a&kind=presence").await;
    assert_eq!(events.len(), 3, "online, offline, online: {events:#?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_gateway_stops_its_goal_by_deadman_and_the_reflex_needs_no_network() {
    let dir = tempfile::tempdir().unwrap();
    // A slap scripted on the simulated armor 6 s after the node starts: by
    // then the gateway is dead and the router is down.
    let scenario = dir.path().join("late-slap.toml");
    std::fs::write(
        &scenario,
        "lead_in_s = 6.0\n\n[[episode]]\nkind = \"slap\"\npoint_m = [0.1, 0.0, 0.05]\npeak_n = 10.0\n",
    )
    .unwrap();
    let router = Router::start().await;
    let zws = ZenohWs::open(&router.endpoint).await;
    let gw = GatewayProc::start(dir.path(), &router.endpoint, 0.05).await;
    let set = format!("sim.startup_scenario={:?}", scenario.display().to_string());
    let node_proc = node("arm-a", &router.endpoint, &["--set", &set]);
    let sse = SseWs::open(&gw.url("/api/v1/events/stream")).await;
    let mut sys = System {
        router,
        gw,
        nodes: vec![node_proc],
        zws,
        sse,
        http: Client::new(),
    };
    sys.ready("arm-a").await;

    // Something to keep: a configuration change.
    let r = sys
        .http
        .patch(sys.gw.url("/api/v1/config"))
        .bearer_auth(TOKEN)
        .header("If-Match", "\"1\"")
        .json(&json!({ "node": { "recognition": { "command_force_n": 0.9 } } }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let etag = r.headers()["etag"].to_str().unwrap().to_owned();

    send_goal(&sys, "arm-a", "territory-2").await;
    sys.zws
        .log
        .wait("the goal active", |s| {
            s.kind == "goal" && s.what == "active"
        })
        .await;
    let killed = Instant::now();
    sys.gw.proc.kill9();
    let aborted = sys
        .zws
        .log
        .wait("the goal aborted by the deadman", |s| {
            s.kind == "goal" && s.what == "aborted"
        })
        .await;
    eprintln!(
        "gateway killed -> goal aborted by the node's deadman after {:?}",
        aborted.at - killed
    );
    let st = sys.zws.state_until("arm-a", |s| s.goal.is_none()).await;
    assert_ne!(st.motion, haptic_proto::msg::MotionState::ToGoal);

    // No network at all now; the scripted slap still stops the arm.
    sys.router.stop().await;
    let down_s = haptic_runtime::wall_clock_s();
    let line = sys.nodes[0]
        .wait_line(Duration::from_secs(20), |l| l.contains("emergency stop"))
        .await;
    assert!(line.contains("ForceRate"), "{line}");
    sys.router.restart().await;
    let up_s = haptic_runtime::wall_clock_s();
    sys.zws.alive(keys::robot_alive("arm-a")).await;
    let st = sys.zws.state("arm-a").await;
    let latched = st.emergency.expect("the emergency is latched");
    assert_eq!(latched.cause, haptic_proto::EmergencyCause::ForceRate);
    assert!(
        latched.since_s > down_s && latched.since_s < up_s,
        "raised at {} while the router was down from {down_s} to {up_s}",
        latched.since_s
    );
    assert_eq!(st.motion, haptic_proto::msg::MotionState::Halted);
    eprintln!(
        "slap with no network: raised {:.2} s after the router went down",
        latched.since_s - down_s
    );

    // The restarted gateway has its configuration and its history.
    sys.gw = GatewayProc::start(dir.path(), &sys.router.endpoint, 0.05).await;
    let r = sys
        .http
        .get(sys.gw.url("/api/v1/config"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["etag"].to_str().unwrap(), etag);
    let doc: Value = r.json().await.unwrap();
    assert_eq!(doc["node"]["recognition"]["command_force_n"], 0.9);
    let events = history(&sys, "robot=arm-a&kind=goal").await;
    assert!(
        events.iter().any(|e| e["detail"]["state"] == "sent"),
        "{events:#?}"
    );
    // And it learns the robot's latched emergency from its state.
    sys.rest_until("arm-a", |a| {
        a["online"] == true && !a["state"]["emergency"].is_null()
    })
    .await;
}

/// `n` pushes on `robot`, each waited for as a command on both workstations.
async fn pushes(sys: &System, robot: &str, n: usize) {
    for _ in 0..n {
        let mark = sys.mark();
        sys.touch(robot, push_left(3.0)).await;
        sys.both_since(mark, "a follow command", |s| {
            s.robot == robot && s.kind == "command"
        })
        .await;
        sys.zws.state_until(robot, |s| !s.touched).await;
    }
}

/// Per robot, the sequence numbers of its commands as `log` saw them.
fn command_seqs(log: &Log, robot: &str) -> Vec<u64> {
    log.all()
        .iter()
        .filter(|s| s.robot == robot && s.kind == "command")
        .filter_map(|s| s.seq)
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_router_loses_and_duplicates_no_command() {
    let dir = tempfile::tempdir().unwrap();
    let mut sys = System::start(dir.path(), &["arm-a", "arm-b"], 0.2).await;
    pushes(&sys, "arm-a", 2).await;
    pushes(&sys, "arm-b", 2).await;

    let mark = sys.mark();
    let t0 = Instant::now();
    sys.router.restart().await;
    for r in ["arm-a", "arm-b"] {
        sys.zws.alive(keys::robot_alive(r)).await;
    }
    sys.zws.alive(keys::gateway_alive("gateway-1")).await;
    let back = t0.elapsed();
    for r in ["arm-a", "arm-b"] {
        sys.sse
            .log
            .wait_since(mark.1, "back online at the gateway", |s| {
                s.robot == r && s.kind == "presence" && s.what == "online"
            })
            .await;
        sys.ready(r).await;
    }
    eprintln!(
        "router restarted: every token back after {back:?}, robots online at the gateway after {:?}",
        t0.elapsed()
    );
    pushes(&sys, "arm-a", 2).await;
    pushes(&sys, "arm-b", 2).await;

    for robot in ["arm-a", "arm-b"] {
        let want: Vec<u64> = (1..=4).collect();
        assert_eq!(command_seqs(&sys.zws.log, robot), want, "zenoh workstation");
        assert_eq!(command_seqs(&sys.sse.log, robot), want, "http workstation");
        let stored: Vec<u64> = history(&sys, &format!("robot={robot}&kind=command"))
            .await
            .iter()
            .filter_map(|e| e["detail"]["seq"].as_u64())
            .collect();
        let mut sorted = stored.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, want, "the gateway's history");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_workstation_that_stops_reading_slows_nobody() {
    let dir = tempfile::tempdir().unwrap();
    let sys = System::start(dir.path(), &["arm-a"], 0.2).await;
    let before = sys.zws.state("arm-a").await.loop_stats;

    // A Zenoh workstation (its own process) whose callback never returns...
    let script = root().join("tests/python/stalled.py");
    let mut stalled = Proc::spawn_path(
        "stalled workstation",
        &crate::support::python(),
        &[script.display().to_string(), sys.router.endpoint.clone()],
    );
    stalled.wait_line(WAIT, |l| l == "subscribed").await;
    // ... and an HTTP workstation that opened the stream and reads nothing.
    let unread = sys
        .http
        .get(sys.gw.url("/api/v1/events/stream"))
        .send()
        .await
        .unwrap();
    assert_eq!(unread.status(), StatusCode::OK);
    // Fill the stalled workstation's link: 64 MB on a key only it
    // subscribes to, sent best-effort (dropped where it does not fit).
    let flood = sys
        .zws
        .session
        .declare_publisher("haptic/v1/test/flood")
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .await
        .unwrap();
    let t_flood = Instant::now();
    for _ in 0..2048 {
        flood.put(vec![0u8; 32 * 1024]).await.unwrap();
    }
    stalled.wait_line(WAIT, |l| l == "stalled").await;
    eprintln!("64 MB flood sent in {:?}", t_flood.elapsed());

    // The robot's traffic still reaches the others, in order and at once.
    let mut delays = Vec::new();
    for _ in 0..3 {
        let t0 = Instant::now();
        pushes(&sys, "arm-a", 1).await;
        delays.push(t0.elapsed());
    }
    let mark = sys.mark();
    let t0 = Instant::now();
    sys.touch("arm-a", slap()).await;
    let (z, h) = sys
        .both_since(mark, "the emergency", |s| {
            s.kind == "emergency" && s.what == "raised"
        })
        .await;
    eprintln!(
        "with a stalled workstation: push -> command at both {delays:?}; slap -> emergency zenoh {:?}, http {:?}",
        z.at - t0,
        h.at - t0
    );
    reset(&sys.http, &sys.gw, "arm-a").await;
    sys.both("cleared", |s| s.kind == "emergency" && s.what == "cleared")
        .await;
    let want: Vec<u64> = (1..=4).collect();
    assert_eq!(command_seqs(&sys.zws.log, "arm-a"), want);
    assert_eq!(command_seqs(&sys.sse.log, "arm-a"), want);
    let health = sys
        .http
        .get(sys.gw.url("/healthz"))
        .timeout(WAIT)
        .send()
        .await
        .unwrap();
    assert_eq!(health.status(), StatusCode::OK);
    // The node kept its pace (figures printed; timing is for benchmarks).
    let after = sys.zws.state("arm-a").await.loop_stats;
    assert!(after.ticks > before.ticks);
    assert!(after.work_p50_s > 0.0 && after.work_p50_s <= after.work_max_s);
    eprintln!(
        "node loop: {} ticks, {} more overruns, jitter p99 {:.2} ms, max {:.2} ms, work per tick p50 {:.1} us, max {:.1} us",
        after.ticks - before.ticks,
        after.overruns - before.overruns,
        after.jitter_p99_s * 1e3,
        after.jitter_max_s * 1e3,
        after.work_p50_s * 1e6,
        after.work_max_s * 1e6
    );
    drop(unread);
    stalled.kill9();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_official_python_client_talks_to_a_node() {
    let router = Router::start().await;
    let zws = ZenohWs::open(&router.endpoint).await;
    let _node = node("arm-py", &router.endpoint, &[]);
    zws.alive(keys::robot_alive("arm-py")).await;
    zws.state_until("arm-py", |s| s.tared).await;
    let script = root().join("tests/python/interop.py");
    let mut py = Proc::spawn_path(
        "python workstation",
        &crate::support::python(),
        &[
            script.display().to_string(),
            router.endpoint.clone(),
            "arm-py".into(),
        ],
    );
    let line = py
        .wait_line(Duration::from_secs(30), |l| l.starts_with('{'))
        .await;
    let v: Value = serde_json::from_str(&line).unwrap();
    eprintln!("python saw {v}");
    assert_eq!(v["state"]["schema"], haptic_proto::SCHEMA_VERSION);
    assert_eq!(v["state"]["robot"], "arm-py");
    assert_eq!(v["state"]["tared"], true);
    assert_eq!(v["state"]["source"], "sim");
    assert_eq!(v["command"]["command"], "follow_left");
    assert_eq!(v["command"]["robot"], "arm-py");
    assert_eq!(v["command"]["seq"], 1);
    assert!(v["contacts"].as_u64().unwrap() > 0, "{v}");
    for enc in ["command_encoding", "contact_encoding"] {
        assert!(
            v[enc].as_str().unwrap().starts_with("application/json"),
            "{enc}: {v}"
        );
    }
    // The Rust workstation saw the same command.
    let c = zws.log.wait("the command", |s| s.kind == "command").await;
    assert_eq!((c.what.as_str(), c.seq), ("follow_left", Some(1)));
}

/// The README's first command, as a user runs it (on free ports): the tour
/// plays through, the API answers, and Ctrl-C stops everything cleanly.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_demo_runs_its_tour_and_stops_on_ctrl_c() {
    let args: Vec<String> = [
        "--tour",
        "--http-listen",
        "127.0.0.1:0",
        "--zenoh-listen",
        "tcp/127.0.0.1:0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut demo = Proc::spawn("haptic-demo", "haptic-demo", &args);
    let base = http_base(&mut demo).await;
    let mut outcomes = Vec::new();
    loop {
        let l = demo
            .wait_line(Duration::from_secs(60), |l| {
                l.contains("->") || l.starts_with("tour done")
            })
            .await;
        if l.starts_with("tour done") {
            break;
        }
        outcomes.push(l.trim().to_owned());
    }
    eprintln!("{outcomes:#?}");
    let expect = [
        "goal to territory-2 / home: reached",
        "command follow_right",
        "emergency stop (force_rate)",
        "emergency cleared by demo tour",
        "goal to territory-1 / home: reached",
    ];
    assert_eq!(outcomes.len(), expect.len(), "{outcomes:#?}");
    for (o, e) in outcomes.iter().zip(expect) {
        assert!(o.contains(e), "{o} should say {e}");
    }
    // Still running after the tour: both robots are there.
    let robots = get(&Client::new(), format!("{base}/api/v1/robots")).await;
    assert_eq!(
        robots["robots"].as_array().map(Vec::len),
        Some(2),
        "{robots}"
    );
    let status = demo.interrupt(WAIT);
    assert!(status.success(), "{status:?}");
    demo.wait_line(WAIT, |l| l == "stopped").await;
}
