//! Handler tests: the router called with `oneshot`, the robots reached
//! through an in-process [`RobotLink`] that records every request and
//! answers as it is told to. No Zenoh session and no node: what is tested
//! is what the API does with a request and with a robot's answer (the
//! end-to-end tests in `tests/it` run the same requests against real
//! nodes over Zenoh).

use super::AppState;
use crate::cell::{AskError, Cell, LinkFuture, RobotLink, SendError};
use crate::people::People;
use crate::robots::{Action, RobotBook};
use crate::runtime::history::History;
use crate::runtime::inbound::Inbound;
use crate::runtime::store::ConfigStore;
use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use haptic_proto::api::{ConfigWritten, GoalAccepted, Problem, RobotView, Role};
use haptic_proto::config::{SensingConfig, SharedConfig};
use haptic_proto::msg::{Fence, Goal, Pose, Reply};
use haptic_proto::touch::VirtualTouch;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tower::ServiceExt;

const OPERATOR: &str = "operator-token";
const VIEWER: &str = "viewer-token";
const ADMIN: &str = "admin-token";

/// How the in-process robots answer a reset.
#[derive(Debug, Clone, Default)]
enum Answer {
    #[default]
    Accept,
    Refuse(&'static str),
    Silent,
}

/// The robots, in process: every request in words, and the reset's answer.
#[derive(Debug, Default)]
struct InProcess {
    asked: Mutex<Vec<String>>,
    /// The fence of every request (a goal's is in the goal).
    fences: Mutex<Vec<Fence>>,
    reset: Mutex<Answer>,
}

impl InProcess {
    fn note(&self, what: String) {
        self.asked.lock().unwrap().push(what);
    }

    fn asked(&self) -> Vec<String> {
        self.asked.lock().unwrap().clone()
    }

    fn fenced(&self, fence: Fence) {
        self.fences.lock().unwrap().push(fence);
    }
}

impl RobotLink for InProcess {
    fn goal<'a>(&'a self, robot: &'a str, goal: &'a Goal) -> LinkFuture<'a, Result<(), SendError>> {
        self.note(format!("goal {robot} {}", goal.goal_id));
        self.fenced(goal.fence.clone());
        Box::pin(async { Ok(()) })
    }

    fn touch<'a>(
        &'a self,
        fence: Fence,
        robot: &'a str,
        touch: VirtualTouch,
    ) -> LinkFuture<'a, Result<(), SendError>> {
        self.note(format!("touch {robot} {}", touch.kind()));
        self.fenced(fence);
        Box::pin(async { Ok(()) })
    }

    fn reset<'a>(
        &'a self,
        fence: Fence,
        robot: &'a str,
        by: String,
        reason: String,
        wait: Duration,
    ) -> LinkFuture<'a, Result<Reply, AskError>> {
        self.note(format!("reset {robot} by {by}: {reason}"));
        self.fenced(fence);
        let answer = self.reset.lock().unwrap().clone();
        Box::pin(async move {
            match answer {
                Answer::Accept => Ok(Reply::accepted()),
                Answer::Refuse(why) => Ok(Reply::refused(why)),
                Answer::Silent => Err(AskError::Timeout {
                    robot: robot.to_owned(),
                    waited: wait,
                }),
            }
        })
    }

    fn push_config<'a>(
        &'a self,
        fence: Fence,
        robots: Vec<String>,
        _config: &'a SensingConfig,
        version: u64,
        by: &'a str,
        _wait: Duration,
    ) -> LinkFuture<'a, BTreeMap<String, Result<Reply, AskError>>> {
        self.fenced(fence);
        let answers = robots
            .into_iter()
            .map(|r| {
                self.note(format!("config {r} v{version} by {by}"));
                (r, Ok(Reply::accepted()))
            })
            .collect();
        Box::pin(async move { answers })
    }
}

/// A gateway's API with `online` robots, its robots in process.
struct Gateway {
    app: Router,
    link: Arc<InProcess>,
    book: Arc<Mutex<RobotBook>>,
    _dir: tempfile::TempDir,
}

impl Gateway {
    /// What `robot`'s node says: its state (tared, at rest at `pose`,
    /// touched or stopped if asked), as the dispatcher hands it over.
    fn robot_says(&self, robot: &str, pose: Pose, touched: bool, emergency: bool) {
        let state = crate::robots::tests::robot_state(robot, pose, touched, emergency);
        let actions = self
            .book
            .lock()
            .unwrap()
            .handle(Inbound::State(Box::new(state)), 2.0);
        assert!(
            actions
                .iter()
                .all(|a| !matches!(a, Action::SendGoal { .. }))
        );
    }

    /// `robot` accepts the push of the gateway's current configuration.
    fn robot_runs_the_configuration(&self, robot: &str) {
        let mut book = self.book.lock().unwrap();
        let current = book.robot(robot).unwrap().config.current;
        book.config_answer(robot, current, Some(&Reply::accepted()), 1.5);
    }

    /// The pose of `territory`'s `level` in the gateway's workspace.
    fn pose_of(&self, territory: &str, level: &str) -> Pose {
        let book = self.book.lock().unwrap();
        let place = book.place_named(territory, level).unwrap();
        book.workspace().pose(place).unwrap()
    }
}

fn gateway(online: &[&str]) -> Gateway {
    let dir = tempfile::tempdir().unwrap();
    let history = History::open(&dir.path().join("history.db"), Box::new(|_| {})).unwrap();
    let store =
        ConfigStore::open(&dir.path().join("config.json"), SharedConfig::default()).unwrap();
    let workspace = crate::runtime::store::validate(store.config()).unwrap();
    let mut book = RobotBook::new("gw", 1, workspace, 0.2);
    for robot in online {
        let robot = (*robot).to_owned();
        book.handle(
            Inbound::Presence {
                robot,
                online: true,
            },
            1.0,
        );
    }
    let link = Arc::new(InProcess::default());
    let book = Arc::new(Mutex::new(book));
    let cell = Cell {
        book: book.clone(),
        history: Arc::new(history),
        store: Arc::new(Mutex::new(store)),
        link: link.clone(),
        goal_poses: None,
        touch_rates: Arc::default(),
        robot_answer: Duration::from_millis(200),
        role: tokio::sync::watch::channel(crate::lease::Role::Active { epoch: 1 }).1,
        shared: None,
        config_writes: Arc::default(),
    };
    let people = People::none()
        .with_token(OPERATOR, "olga", Role::Operator)
        .with_token(VIEWER, "vic", Role::Viewer)
        .with_token(ADMIN, "ada", Role::Admin);
    let state = AppState {
        cell,
        events: tokio::sync::broadcast::channel(16).0,
        sse: tokio::sync::broadcast::channel(16).0,
        live: tokio::sync::broadcast::channel(16).0,
        people: tokio::sync::watch::channel(Arc::new(people)).1,
        anonymous_reads: true,
        sessions: Arc::default(),
        secure_cookies: false,
        streams: Arc::new(crate::http::serve::StreamBudget::new(64, 64)),
        closing: tokio::sync::watch::channel(false).1,
        lease_renewed: None,
        foxglove: None,
    };
    Gateway {
        app: super::app(state, 64 * 1024, Duration::from_secs(5)),
        link,
        book,
        _dir: dir,
    }
}

/// What the API answered: its status, headers and body.
struct Answered {
    status: StatusCode,
    etag: Option<String>,
    body: Vec<u8>,
}

impl Answered {
    fn json<T: serde::de::DeserializeOwned>(&self) -> T {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&self.body)))
    }
}

async fn call(
    g: &Gateway,
    method: &str,
    uri: &str,
    token: Option<&str>,
    body: Option<Value>,
) -> Answered {
    call_with(g, method, uri, token, &[], body).await
}

/// A request with these extra headers (`If-Match`, say).
async fn call_with(
    g: &Gateway,
    method: &str,
    uri: &str,
    token: Option<&str>,
    headers: &[(header::HeaderName, &str)],
    body: Option<Value>,
) -> Answered {
    let mut req = Request::builder().method(method).uri(uri);
    if let Some(t) = token {
        req = req.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    for (name, value) in headers {
        req = req.header(name, *value);
    }
    let req = match body {
        Some(b) => req
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(b.to_string())),
        None => req.body(Body::empty()),
    }
    .unwrap();
    let answer = tokio::time::timeout(Duration::from_secs(10), g.app.clone().oneshot(req))
        .await
        .expect("the API answers within 10 s")
        .unwrap();
    let status = answer.status();
    let etag = answer
        .headers()
        .get(header::ETAG)
        .map(|v| v.to_str().unwrap().to_owned());
    let body = axum::body::to_bytes(answer.into_body(), usize::MAX)
        .await
        .unwrap()
        .to_vec();
    Answered { status, etag, body }
}

fn reset_body() -> Option<Value> {
    Some(json!({ "by": "a comment", "reason": "checked the cell" }))
}

#[tokio::test]
async fn a_reset_is_asked_for_the_tokens_holder_and_the_robots_answer_is_told() {
    let g = gateway(&["robot-1"]);
    let uri = "/api/v1/robots/robot-1/reset";
    let a = call(&g, "POST", uri, Some(OPERATOR), reset_body()).await;
    assert_eq!(a.status, StatusCode::OK);
    assert!(a.json::<Reply>().accepted);
    // Who asked is the token's holder, never the body's `by`.
    assert_eq!(g.link.asked(), ["reset robot-1 by olga: checked the cell"]);

    *g.link.reset.lock().unwrap() = Answer::Refuse("no emergency stop is latched");
    let a = call(&g, "POST", uri, Some(OPERATOR), reset_body()).await;
    assert_eq!(a.status, StatusCode::CONFLICT);
    assert_eq!(a.json::<Problem>().detail, "no emergency stop is latched");

    *g.link.reset.lock().unwrap() = Answer::Silent;
    let a = call(&g, "POST", uri, Some(OPERATOR), reset_body()).await;
    assert_eq!(a.status, StatusCode::GATEWAY_TIMEOUT);
    assert!(a.json::<Problem>().detail.contains("expired unapplied"));
    assert_eq!(g.link.asked().len(), 3);

    // Refused before anything is asked: an unknown robot, no token, a
    // viewer's token, a body out of its ranges.
    for (uri, token, body, status) in [
        (
            "/api/v1/robots/robot-9/reset",
            Some(OPERATOR),
            reset_body(),
            StatusCode::NOT_FOUND,
        ),
        (uri, None, reset_body(), StatusCode::UNAUTHORIZED),
        (uri, Some(VIEWER), reset_body(), StatusCode::FORBIDDEN),
        (
            uri,
            Some(OPERATOR),
            Some(json!({ "by": "a", "reason": "" })),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
    ] {
        let a = call(&g, "POST", uri, token, body).await;
        assert_eq!(
            a.status,
            status,
            "{uri} {token:?}: {}",
            String::from_utf8_lossy(&a.body)
        );
    }
    assert_eq!(g.link.asked().len(), 3, "nothing more was asked");
}

fn goal_body(territory: &str, level: &str) -> Option<Value> {
    Some(json!({ "territory": territory, "level": level, "by": "a comment" }))
}

/// An operator asks robot-1 to go to `territory`'s home.
async fn operator_goal(g: &Gateway, territory: &str) -> Answered {
    let uri = "/api/v1/robots/robot-1/goal";
    call(g, "POST", uri, Some(OPERATOR), goal_body(territory, "home")).await
}

#[tokio::test]
async fn a_goal_waits_for_the_configuration_and_is_refused_in_the_papers_order() {
    let g = gateway(&["robot-1"]);
    let uri = "/api/v1/robots/robot-1/goal";
    let home_1 = g.pose_of("territory-1", "home");
    g.robot_says("robot-1", home_1, false, false);
    // The shared configuration changes (version 2) and is being pushed: no
    // goal until the robot runs it.
    g.book.lock().unwrap().set_config_version(2);
    let a = operator_goal(&g, "territory-2").await;
    assert_eq!(a.status, StatusCode::CONFLICT);
    assert!(
        a.json::<Problem>()
            .detail
            .contains("current shared configuration"),
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    assert!(g.link.asked().is_empty());

    g.robot_runs_the_configuration("robot-1");
    let a = operator_goal(&g, "territory-2").await;
    assert_eq!(a.status, StatusCode::ACCEPTED);
    let goal_id = a.json::<GoalAccepted>().goal_id;
    assert_eq!(g.link.asked(), [format!("goal robot-1 {goal_id}")]);
    // The robot's view has it, asked by the token's holder.
    let view = call(&g, "GET", "/api/v1/robots/robot-1", None, None).await;
    let pending = view.json::<RobotView>().goal.expect("the goal pending");
    assert_eq!(
        (
            pending.goal_id.as_str(),
            pending.territory.as_str(),
            pending.requested_by.as_str()
        ),
        (goal_id.as_str(), "territory-2", "olga")
    );

    // A person touching the robot, then a latched emergency: refused, the
    // emergency named over the touch.
    g.robot_says("robot-1", home_1, true, false);
    let a = operator_goal(&g, "territory-1").await;
    assert_eq!(a.status, StatusCode::CONFLICT);
    assert_eq!(a.json::<Problem>().detail, "a person is touching the robot");
    g.robot_says("robot-1", home_1, true, true);
    let a = operator_goal(&g, "territory-1").await;
    assert_eq!(a.status, StatusCode::CONFLICT);
    assert!(
        a.json::<Problem>()
            .detail
            .contains("emergency stop is latched")
    );
    g.robot_says("robot-1", home_1, false, false);

    // Refused before anything is sent: an unknown place, an unknown robot,
    // no token, a viewer, a body out of its ranges.
    for (uri, token, body, status, says) in [
        (
            uri,
            Some(OPERATOR),
            goal_body("territory-9", "home"),
            StatusCode::CONFLICT,
            "territory-9/home",
        ),
        (
            "/api/v1/robots/robot-9/goal",
            Some(OPERATOR),
            goal_body("territory-2", "home"),
            StatusCode::NOT_FOUND,
            "robot-9",
        ),
        (
            uri,
            None,
            goal_body("territory-2", "home"),
            StatusCode::UNAUTHORIZED,
            "",
        ),
        (
            uri,
            Some(VIEWER),
            goal_body("territory-2", "home"),
            StatusCode::FORBIDDEN,
            "viewer",
        ),
        (
            uri,
            Some(OPERATOR),
            goal_body("", "home"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "territory",
        ),
        (
            uri,
            Some(OPERATOR),
            Some(json!({ "territory": "territory-2", "level": "home", "by": "x".repeat(65) })),
            StatusCode::UNPROCESSABLE_ENTITY,
            "by",
        ),
    ] {
        let a = call(&g, "POST", uri, token, body).await;
        let text = String::from_utf8_lossy(&a.body);
        assert_eq!(a.status, status, "{uri} {token:?}: {text}");
        assert!(text.contains(says), "{uri}: {text} should name {says}");
    }
    assert_eq!(g.link.asked().len(), 1, "nothing more was sent");
    // Sent with the gateway's id and epoch.
    let fence = g.book.lock().unwrap().fence();
    assert_eq!(*g.link.fences.lock().unwrap(), [fence]);
}

#[tokio::test]
async fn touches_reach_the_robot_and_a_flood_is_cut_at_twenty_a_second() {
    let g = gateway(&["robot-1"]);
    let touch = Some(json!({ "touch": { "kind": "slap", "point_m": [0.0, 0.0, 0.107] } }));
    let mut statuses = Vec::new();
    for _ in 0..haptic_proto::touch::MAX_TOUCHES_PER_S + 1 {
        let a = call(
            &g,
            "POST",
            "/api/v1/robots/robot-1/touch",
            Some(OPERATOR),
            touch.clone(),
        )
        .await;
        statuses.push(a.status);
    }
    let accepted = statuses
        .iter()
        .filter(|s| **s == StatusCode::ACCEPTED)
        .count();
    assert_eq!(accepted, haptic_proto::touch::MAX_TOUCHES_PER_S);
    assert_eq!(statuses.last(), Some(&StatusCode::TOO_MANY_REQUESTS));
    assert_eq!(g.link.asked().len(), haptic_proto::touch::MAX_TOUCHES_PER_S);
    assert!(g.link.asked().iter().all(|a| a == "touch robot-1 slap"));
    // A touch out of its ranges is refused naming the field.
    let bad = Some(json!({ "touch": { "kind": "slap", "point_m": [0.0, 0.0, 9.0] } }));
    let a = call(
        &g,
        "POST",
        "/api/v1/robots/robot-2/touch",
        Some(OPERATOR),
        bad,
    )
    .await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.json::<Problem>().field.as_deref(), Some("touch.point_m"));
}

#[tokio::test]
async fn a_configuration_write_is_pushed_to_every_online_robot_with_each_answer() {
    let g = gateway(&["robot-1", "robot-2"]);
    let got = call(&g, "GET", "/api/v1/config", None, None).await;
    assert_eq!(got.status, StatusCode::OK);
    let mut doc: Value = got.json();
    doc["node"]["recognition"]["emergency_force_n"] = json!(20.0);
    let etag = got.etag.clone().expect("an ETag");
    let if_match = [(header::IF_MATCH, etag.as_str())];
    let put = |token| {
        call_with(
            &g,
            "PUT",
            "/api/v1/config",
            Some(token),
            &if_match,
            Some(doc.clone()),
        )
    };
    assert_eq!(
        put(OPERATOR).await.status,
        StatusCode::FORBIDDEN,
        "an operator may not"
    );
    let a = put(ADMIN).await;
    assert_eq!(
        a.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    let written: ConfigWritten = a.json();
    assert_eq!(written.version, 2);
    assert_eq!(
        written.acknowledged.keys().collect::<Vec<_>>(),
        ["robot-1", "robot-2"]
    );
    assert!(written.acknowledged.values().all(|r| r.accepted));
    let mut asked = g.link.asked();
    asked.sort();
    assert_eq!(
        asked,
        ["config robot-1 v2 by ada", "config robot-2 v2 by ada"]
    );
}

#[tokio::test]
async fn a_configuration_outside_a_robots_envelope_is_refused_before_it_is_stored() {
    let g = gateway(&["robot-1", "robot-2"]);
    // robot-2 publishes its envelope (its file's: the overload stop at
    // most 30 N); robot-1 has not said one yet.
    let mut state = crate::robots::tests::robot_state(
        "robot-2",
        g.pose_of("territory-1", "home"),
        false,
        false,
    );
    state.envelope = Some(haptic_proto::config::EnvelopeConfig {
        max_emergency_force_n: 30.0,
        ..Default::default()
    });
    g.book
        .lock()
        .unwrap()
        .handle(Inbound::State(Box::new(state)), 2.0);
    let got = call(&g, "GET", "/api/v1/config", None, None).await;
    let etag = got.etag.clone().expect("an ETag");
    let mut doc: Value = got.json();
    doc["node"]["recognition"]["emergency_force_n"] = json!(40.0);
    let if_match = [(header::IF_MATCH, etag.as_str())];
    let put = call_with(
        &g,
        "PUT",
        "/api/v1/config",
        Some(ADMIN),
        &if_match,
        Some(doc.clone()),
    )
    .await;
    assert_eq!(put.status, StatusCode::UNPROCESSABLE_ENTITY);
    let problem: Value = put.json();
    assert_eq!(
        problem["field"], "node.recognition.emergency_force_n",
        "{problem}"
    );
    let message = problem["detail"].as_str().unwrap_or_default();
    assert!(
        message.contains("robot `robot-2`")
            && message.contains(
                "40 is above this node's safety envelope (envelope.max_emergency_force_n = 30)"
            ),
        "{problem}"
    );
    // Nothing stored, nothing pushed.
    let after = call(&g, "GET", "/api/v1/config", None, None).await;
    assert_eq!(after.etag, got.etag);
    assert!(g.link.asked().is_empty(), "{:?}", g.link.asked());
    // Inside it: stored and pushed.
    doc["node"]["recognition"]["emergency_force_n"] = json!(25.0);
    let put = call_with(
        &g,
        "PUT",
        "/api/v1/config",
        Some(ADMIN),
        &if_match,
        Some(doc),
    )
    .await;
    assert_eq!(
        put.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&put.body)
    );
}
