//! Two gateways of one cell sharing a PostgreSQL store (a private cluster
//! of the test's own): one active, holding the lease, the other a hot
//! standby that serves reads, refuses writes with 503 and the active one's
//! URL, and takes over when the active one is hung (SIGSTOP) or killed
//! (kill -9). The failover figures are printed, never asserted; what is
//! asserted is who commands: the node obeys only the lease's holder, and a
//! hung gateway's late command after it resumes is never obeyed. And what
//! they share: one history (every event once, the same ids on both
//! streams, a stream resumed on the other gateway without a gap or a
//! repeat) and one configuration whose versions only grow; a restarted
//! store, after which nothing is lost or doubled; a SQLite history
//! imported once; and a standby's dashboard (in chromium) that says so and
//! links to the active gateway.

use crate::support::api::Api;
use crate::support::postgres::Postgres;
use crate::support::sse::SseReader;
use crate::support::system::{GatewayProc, Router, TOKEN, WAIT, ZenohWs, node};
use haptic_proto::events::{EventDetail, GoalPhase, StoredEvent};
use haptic_proto::keys;
use haptic_proto::msg::{GoalState, GoalStatus};
use reqwest::StatusCode;
use std::time::Instant;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

/// A gateway `id` of the cell whose store is `pg`.
async fn gateway(dir: &std::path::Path, router: &str, pg: &Postgres, id: &str) -> GatewayProc {
    let dir = dir.join(id);
    std::fs::create_dir_all(&dir).unwrap();
    let extra = format!(
        "gateway_id = {id:?}\ngoal_speed_mps = 0.2\nstore = {{ postgres_url = {:?}, lease_s = 0.6, renew_s = 0.1 }}",
        pg.url
    );
    GatewayProc::start_with(&dir, router, &extra).await
}

/// Waits until `gw`'s `/readyz` says `role` and names `leader` as the
/// active gateway (asked again each time it answers otherwise, bounded):
/// its readiness as its lease has it.
async fn role_is(gw: &GatewayProc, role: &str, leader: Option<&str>) -> serde_json::Value {
    let deadline = Instant::now() + WAIT;
    loop {
        let ready: serde_json::Value = reqwest::get(gw.url("/readyz"))
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if ready["role"] == role && ready["active_gateway"].as_str() == leader {
            return ready;
        }
        assert!(
            Instant::now() < deadline,
            "not {role} led by {leader:?}: {ready}"
        );
        tokio::task::yield_now().await;
    }
}

/// Asks `api` for a goal until it is taken: a standby (503) or a robot
/// still being sent the configuration (409) is asked again (bounded). The
/// goal's id, and when it was taken.
async fn goal_taken(api: &Api, territory: &str) -> (String, Instant) {
    let deadline = Instant::now() + WAIT;
    loop {
        match api.goal("arm-a", territory, "home").await {
            Ok(g) => return (g.goal_id, Instant::now()),
            Err(r) => {
                assert!(
                    matches!(
                        r.status,
                        StatusCode::SERVICE_UNAVAILABLE | StatusCode::CONFLICT
                    ),
                    "{r:?}"
                );
                assert!(Instant::now() < deadline, "no goal taken: {r:?}");
                tokio::task::yield_now().await;
            }
        }
    }
}

/// The node's goal statuses, from now on (subscribed before a goal is sent,
/// so that its first status, which may come at once, is not missed).
async fn statuses(zws: &ZenohWs) -> Subscriber<FifoChannelHandler<Sample>> {
    zws.session
        .declare_subscriber(keys::goal_status("arm-a"))
        .await
        .unwrap()
}

/// The node's next status of goal `id` on `statuses`.
async fn status_of(statuses: &Subscriber<FifoChannelHandler<Sample>>, id: &str) -> GoalStatus {
    crate::support::node::next(statuses, |s: &GoalStatus| s.goal_id == id).await
}

/// The cell most tests start from: gw-a active, gw-b its standby, both on
/// one private store, and robot arm-a online and tared.
struct Pair {
    _dir: tempfile::TempDir,
    pg: Postgres,
    router: Router,
    a: GatewayProc,
    b: GatewayProc,
    zws: ZenohWs,
    robot: crate::support::procs::Proc,
}

async fn pair() -> Pair {
    let dir = tempfile::tempdir().unwrap();
    let pg = Postgres::start();
    let router = Router::start().await;
    let a = gateway(dir.path(), &router.endpoint, &pg, "gw-a").await;
    role_is(&a, "active", None).await;
    let b = gateway(dir.path(), &router.endpoint, &pg, "gw-b").await;
    let zws = ZenohWs::open(&router.endpoint).await;
    let robot = node("arm-a", &router.endpoint, &[]);
    zws.alive(keys::robot_alive("arm-a")).await;
    zws.state_until("arm-a", |s| s.tared).await;
    Pair {
        _dir: dir,
        pg,
        router,
        a,
        b,
        zws,
        robot,
    }
}

impl Pair {
    /// Everything stopped (whatever is still running).
    async fn stop(mut self) {
        self.robot.kill9();
        self.a.proc.kill9();
        self.b.proc.kill9();
        self.router.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_standby_takes_over_a_hung_or_killed_gateway_and_the_fence_keeps_one_master() {
    let mut cell = pair().await;
    let (a, b, zws) = (&mut cell.a, &mut cell.b, &cell.zws);
    let (api_a, api_b) = (
        Api::new(&a.base).as_holder(TOKEN),
        Api::new(&b.base).as_holder(TOKEN),
    );

    let st = statuses(zws).await;

    // The standby reads, and sends writes to the active gateway.
    let ready = role_is(b, "standby", Some("gw-a")).await;
    assert_eq!(ready["active_url"], a.base.as_str(), "{ready}");
    assert!(api_b.robots().await.robots.iter().any(|r| r.id == "arm-a"));
    let write = reqwest::Client::new()
        .post(b.url("/api/v1/robots/arm-a/goal"))
        .bearer_auth(TOKEN)
        .json(&serde_json::json!({ "territory": "territory-2", "level": "home", "by": "t" }))
        .send()
        .await
        .unwrap();
    assert_eq!(write.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(write.headers()["retry-after"], "1");
    assert_eq!(write.headers()["haptic-active-gateway"], a.base.as_str());
    // The `haptic` client follows it there.
    let mut cmd = std::process::Command::new(crate::support::bin("haptic"));
    cmd.args(["--url", &b.base, "goal", "arm-a", "territory-2", "home"])
        .env("HAPTIC_TOKEN", TOKEN);
    let o = tokio::time::timeout(
        WAIT,
        tokio::task::spawn_blocking(move || cmd.output().unwrap()),
    )
    .await
    .unwrap()
    .unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    // (409 while the robot is still being sent the configuration is a
    // refusal like any other: what is checked is where the write went.)
    assert!(
        err.contains(&format!(
            "{} is a standby: sending to the cell's active gateway, {}",
            b.base, a.base
        )),
        "{out}{err}"
    );
    assert!(!err.contains("standby (503)"), "{out}{err}");

    // The active gateway's goal is obeyed.
    let (goal, _) = goal_taken(&api_a, "territory-2").await;
    assert!(goal.starts_with("gw-a-"), "{goal}");
    let s = status_of(&st, &goal).await;
    assert_eq!(s.state, GoalState::Active, "{s:?}");

    // gw-a hangs: the standby takes over.
    a.proc.signal("STOP");
    let hung = Instant::now();
    let (goal_b, taken) = goal_taken(&api_b, "territory-1").await;
    eprintln!(
        "gw-a hung (SIGSTOP) -> gw-b took a goal after {:?} (lease 0.6 s, renewed every 0.1 s)",
        taken - hung
    );
    let s = status_of(&st, &goal_b).await;
    assert_eq!(s.state, GoalState::Active, "{s:?}");
    // A write to the hung gateway waits in its socket; when it resumes,
    // it is refused by gw-a (it has stepped down) or sent with gw-a's old
    // epoch and refused by the node's fence: never obeyed.
    let late = tokio::spawn({
        let api_a = api_a.clone();
        async move { api_a.goal("arm-a", "territory-2", "home").await }
    });
    tokio::task::yield_now().await;
    a.proc.signal("CONT");
    let late = tokio::time::timeout(WAIT, late).await.unwrap().unwrap();
    match late {
        Err(r) => {
            assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{r:?}");
            eprintln!(
                "gw-a's late goal: refused by gw-a itself ({})",
                r.problem.detail
            );
        }
        Ok(g) => {
            let s = status_of(&st, &g.goal_id).await;
            assert_eq!(s.state, GoalState::Refused, "{s:?}");
            let why = s.reason.unwrap_or_default();
            assert!(why.contains("fenced: gateway `gw-a`"), "{why}");
            eprintln!("gw-a's late goal: refused by the node: {why}");
        }
    }
    // A gateway whose lease lapsed is a standby at once; it names the
    // active gateway once its next claim has read the lease's holder.
    role_is(a, "standby", Some("gw-b")).await;
    let state = zws.state("arm-a").await;
    assert_eq!(
        state.commanded_by.as_ref().map(|f| f.source.as_str()),
        Some("gw-b"),
        "{state:?}"
    );

    // gw-b killed: gw-a takes the lease back, with a higher epoch.
    let epoch_b = state.commanded_by.unwrap().epoch;
    b.proc.kill9();
    let killed = Instant::now();
    let (goal_a, taken) = goal_taken(&api_a, "territory-2").await;
    eprintln!(
        "gw-b killed (kill -9) -> gw-a took a goal after {:?}",
        taken - killed
    );
    let s = status_of(&st, &goal_a).await;
    assert_eq!(s.state, GoalState::Active, "{s:?}");
    // Its goal carries its new epoch (above gw-b's), and the node says so.
    let epoch_a = u64::from_str_radix(goal_a.rsplit('-').nth(1).unwrap(), 16).unwrap();
    assert!(
        epoch_a > epoch_b,
        "{goal_a}: epoch {epoch_a}, gw-b's {epoch_b}"
    );
    zws.state_until("arm-a", |s| {
        s.commanded_by
            .as_ref()
            .is_some_and(|f| f.source == "gw-a" && f.epoch == epoch_a)
    })
    .await;
    cell.stop().await;
}

/// The event stream of `gw`, resumed after `last` if given.
async fn stream(gw: &GatewayProc, last: Option<i64>) -> SseReader {
    let mut r = reqwest::Client::new().get(gw.url("/api/v1/events/stream"));
    if let Some(id) = last {
        r = r.header("Last-Event-ID", id.to_string());
    }
    let resp = r.send().await.unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    SseReader::new(resp)
}

/// The ids `sse` streams up to and including `until` (every event there
/// has one: the store answers).
async fn ids_until(sse: &mut SseReader, until: i64) -> Vec<i64> {
    tokio::time::timeout(WAIT, async {
        let mut ids = Vec::new();
        loop {
            let e = sse.next().await.expect("the stream ended");
            let id: i64 =
                e.id.as_deref()
                    .unwrap_or_else(|| panic!("an event without an id: {e:?}"))
                    .parse()
                    .unwrap();
            ids.push(id);
            if id >= until {
                return ids;
            }
        }
    })
    .await
    .expect("the stream reached the history's last event")
}

/// The whole history as `api` reads it.
async fn history(api: &Api) -> Vec<StoredEvent> {
    api.events("limit=1000").await.events
}

/// The ids of `events`.
fn ids(events: &[StoredEvent]) -> Vec<i64> {
    events
        .iter()
        .map(|e| e.id.expect("a stored event"))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_cells_gateways_share_one_history_and_one_configuration_across_a_failover() {
    let mut cell = pair().await;
    role_is(&cell.b, "standby", Some("gw-a")).await;
    let (a, b, zws) = (&mut cell.a, &cell.b, &cell.zws);
    let (api_a, api_b) = (
        Api::new(&a.base).as_holder(TOKEN),
        Api::new(&b.base).as_holder(TOKEN),
    );
    let mut sse_a = stream(a, None).await;
    let mut sse_b = stream(b, None).await;

    // A goal on gw-a: its `sent` is gw-a's, its reports are the node's,
    // heard by both gateways and stored once.
    let (goal, _) = goal_taken(&api_a, "territory-1").await;
    zws.state_until("arm-a", |s| s.goal.is_none()).await;
    let deadline = Instant::now() + WAIT;
    let events = loop {
        let (ea, eb) = (history(&api_a).await, history(&api_b).await);
        let ended = ea.iter().any(|e| {
            matches!(&e.event, EventDetail::Goal(g)
                if g.goal_id == goal && g.state != GoalPhase::Active && g.seq.is_some())
        });
        if ended && ea == eb {
            break ea;
        }
        assert!(Instant::now() < deadline, "gw-a: {ea:#?}\ngw-b: {eb:#?}");
        tokio::task::yield_now().await;
    };
    crate::support::each_node_report_once(&events);
    // Both streams carried the same events under the same ids, those of
    // the history: no gap, no repeat.
    let last = *ids(&events).last().unwrap();
    let (from_a, from_b) = (
        ids_until(&mut sse_a, last).await,
        ids_until(&mut sse_b, last).await,
    );
    let first = from_a[0];
    let stored: Vec<i64> = ids(&events).into_iter().filter(|i| *i >= first).collect();
    assert_eq!(from_a, stored, "gw-a's stream against the history");
    assert_eq!(from_b, from_a, "gw-b's stream against gw-a's");

    // One configuration: written on gw-a, served by gw-b.
    let before = api_b.config_version().await;
    let written = api_a
        .patch_config(
            &serde_json::json!({ "node": { "recognition": { "emergency_force_n": 40.0 } } }),
            &format!("\"{before}\""),
        )
        .await
        .expect("the change on the active gateway");
    assert_eq!(written.version, before + 1, "{written:?}");
    assert!(written.acknowledged["arm-a"].accepted, "{written:?}");
    let deadline = Instant::now() + WAIT;
    while api_b.config_version().await != written.version {
        assert!(
            Instant::now() < deadline,
            "gw-b never read version {}",
            written.version
        );
        tokio::task::yield_now().await;
    }
    assert_eq!(
        api_b.config().await.node.recognition.emergency_force_n,
        40.0
    );

    // gw-a killed: gw-b serves, and the history and configuration go on.
    drop(sse_a);
    a.proc.kill9();
    let killed = Instant::now();
    let (goal_b, taken) = goal_taken(&api_b, "territory-2").await;
    eprintln!(
        "gw-a killed (kill -9) -> gw-b took a goal after {:?}",
        taken - killed
    );
    // A stream client of gw-a resumes on gw-b where it was.
    let mut resumed = stream(b, Some(last)).await;
    zws.state_until("arm-a", |s| s.goal.is_none()).await;
    let deadline = Instant::now() + WAIT;
    let events = loop {
        let eb = history(&api_b).await;
        if eb.iter().any(|e| {
            matches!(&e.event, EventDetail::Goal(g)
                if g.goal_id == goal_b && g.state != GoalPhase::Active && g.seq.is_some())
        }) {
            break eb;
        }
        assert!(Instant::now() < deadline, "{eb:#?}");
        tokio::task::yield_now().await;
    };
    crate::support::each_node_report_once(&events);
    let after: Vec<i64> = ids(&events).into_iter().filter(|i| *i > last).collect();
    let got = ids_until(&mut resumed, *after.last().unwrap()).await;
    assert_eq!(got, after, "the stream resumed on gw-b");
    // Versions only grow: gw-b writes the one after gw-a's; gw-a's stale
    // version is refused.
    let stale = api_b
        .patch_config(
            &serde_json::json!({ "node": { "recognition": { "emergency_force_n": 30.0 } } }),
            &format!("\"{before}\""),
        )
        .await
        .unwrap_err();
    assert_eq!(stale.status, StatusCode::PRECONDITION_FAILED, "{stale:?}");
    let next = api_b
        .patch_config(
            &serde_json::json!({ "node": { "recognition": { "emergency_force_n": 35.0 } } }),
            &written.etag,
        )
        .await
        .expect("the change on the new active gateway");
    assert_eq!(next.version, written.version + 1, "{next:?}");
    assert!(next.acknowledged["arm-a"].accepted, "{next:?}");
    cell.stop().await;
}

/// Whichever of `gws` says it is active, once one does (asked again until
/// then, bounded).
async fn active_of<'g>(gws: &[&'g GatewayProc]) -> &'g GatewayProc {
    let deadline = Instant::now() + WAIT;
    loop {
        for gw in gws {
            let ready = reqwest::get(gw.url("/readyz")).await.unwrap();
            let ready: serde_json::Value = ready.json().await.unwrap_or_default();
            if ready["role"] == "active" {
                return gw;
            }
        }
        assert!(Instant::now() < deadline, "no gateway became active");
        tokio::task::yield_now().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_store_loses_and_doubles_no_event_and_the_robots_stop_meanwhile() {
    let cell = pair().await;
    role_is(&cell.b, "standby", Some("gw-a")).await;
    let (a, b, zws, pg) = (&cell.a, &cell.b, &cell.zws, &cell.pg);
    let api_a = Api::new(&a.base).as_holder(TOKEN);
    let (goal, _) = goal_taken(&api_a, "territory-2").await;
    zws.state_until("arm-a", |s| {
        s.goal.as_ref().is_some_and(|g| g.goal_id == goal)
    })
    .await;

    // The store goes away: no gateway can hold the lease, so none is
    // active, and the robot's goal stops by itself. What the node said
    // meanwhile waits in both gateways.
    pg.stop();
    let stopped = Instant::now();
    zws.state_until("arm-a", |s| s.goal.is_none()).await;
    eprintln!(
        "store stopped -> the robot's goal stopped after {:?}",
        stopped.elapsed()
    );
    let ready: serde_json::Value = reqwest::get(a.url("/readyz"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    eprintln!("gw-a's readiness without its store: {ready}");

    pg.start_again();
    let restarted = Instant::now();
    let active = active_of(&[a, b]).await;
    let api = Api::new(&active.base).as_holder(TOKEN);
    let (_, taken) = goal_taken(&api, "territory-1").await;
    eprintln!(
        "store restarted -> {} took a goal after {:?}",
        active.base,
        taken - restarted
    );
    // The goal's end, which the node published while the store was away,
    // is in the history once, and both gateways read the same history.
    let api_b = Api::new(&b.base).as_holder(TOKEN);
    let deadline = Instant::now() + WAIT;
    let events = loop {
        let (ea, eb) = (history(&api_a).await, history(&api_b).await);
        let ended = ea.iter().any(|e| {
            matches!(&e.event, EventDetail::Goal(g)
                if g.goal_id == goal && g.state == GoalPhase::Aborted && g.seq.is_some())
        });
        if ended && ea == eb {
            break ea;
        }
        assert!(Instant::now() < deadline, "gw-a: {ea:#?}\ngw-b: {eb:#?}");
        tokio::task::yield_now().await;
    };
    crate::support::each_node_report_once(&events);
    cell.stop().await;
}

/// `haptic-gateway --config <config> import-history <file>`: its exit
/// status and its output.
fn import_history(config: &std::path::Path, file: &std::path::Path) -> (bool, String) {
    let out = std::process::Command::new(crate::support::bin("haptic-gateway"))
        .arg("--config")
        .arg(config)
        .arg("import-history")
        .arg(file)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_single_gateways_history_is_imported_into_the_shared_store_once() {
    let dir = tempfile::tempdir().unwrap();
    let pg = Postgres::start();
    let mut router = Router::start().await;
    // A gateway alone, with its SQLite history, and a goal to remember.
    let solo_dir = dir.path().join("solo");
    std::fs::create_dir_all(&solo_dir).unwrap();
    let mut solo =
        GatewayProc::start_with(&solo_dir, &router.endpoint, "goal_speed_mps = 0.2").await;
    let zws = ZenohWs::open(&router.endpoint).await;
    let mut robot = node("arm-a", &router.endpoint, &[]);
    zws.alive(keys::robot_alive("arm-a")).await;
    zws.state_until("arm-a", |s| s.tared).await;
    let solo_api = Api::new(&solo.base).as_holder(TOKEN);
    goal_taken(&solo_api, "territory-1").await;
    zws.state_until("arm-a", |s| s.goal.is_none()).await;
    solo.proc.signal("INT");
    solo.proc
        .wait_line(WAIT, |l| l.contains("gateway stopped"))
        .await;
    robot.kill9();
    let file = solo_dir.join("history.sqlite");

    // Without a shared store there is nothing to import into: said.
    let (ok, said) = import_history(&solo_dir.join("gateway.toml"), &file);
    assert!(!ok && said.contains("no `store.postgres_url`"), "{said}");
    // Into the cell's store: every event once, however often.
    let shared_toml = dir.path().join("shared.toml");
    std::fs::write(
        &shared_toml,
        format!(
            "gateway_id = \"gw-a\"\nstore = {{ postgres_url = {:?} }}\n",
            pg.url
        ),
    )
    .unwrap();
    let (ok, said) = import_history(&shared_toml, &file);
    assert!(ok, "{said}");
    let n: usize = said
        .split(" events read")
        .next()
        .and_then(|w| w.rsplit(char::is_whitespace).next())
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no count: {said}"));
    assert!(n > 0 && said.contains(&format!(", {n} new")), "{said}");
    let (ok, said) = import_history(&shared_toml, &file);
    assert!(ok && said.contains(", 0 new"), "{said}");
    let (ok, said) = import_history(&shared_toml, &dir.path().join("nothing.sqlite"));
    assert!(
        !ok && said.contains("nothing.sqlite: no such file"),
        "{said}"
    );

    // A gateway of the cell serves them, in their order, under new ids.
    let a = gateway(dir.path(), &router.endpoint, &pg, "gw-a").await;
    let imported = history(&Api::new(&a.base)).await;
    let strip = |events: &[StoredEvent]| -> Vec<(String, u64, EventDetail)> {
        events
            .iter()
            .map(|e| (e.robot.clone(), e.t_s.to_bits(), e.event.clone()))
            .collect()
    };
    // What the file holds, as the gateway that wrote it reads it back.
    let mut solo = GatewayProc::start_with(&solo_dir, &router.endpoint, "").await;
    let kept = history(&Api::new(&solo.base)).await;
    solo.proc.kill9();
    assert!(
        kept.len() >= n && imported.len() >= n,
        "{kept:#?}\n{imported:#?}"
    );
    assert_eq!(strip(&imported[..n]), strip(&kept[..n]));
    assert!(
        kept.iter()
            .any(|e| matches!(&e.event, EventDetail::Goal(_))),
        "{kept:#?}"
    );
    let mut a = a;
    a.proc.kill9();
    router.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_standbys_dashboard_says_so_links_to_the_active_gateway_and_clears_once_it_leads() {
    let dir = tempfile::tempdir().unwrap();
    let pg = Postgres::start();
    let mut router = Router::start().await;
    let mut a = gateway(dir.path(), &router.endpoint, &pg, "gw-a").await;
    role_is(&a, "active", None).await;
    let mut b = gateway(dir.path(), &router.endpoint, &pg, "gw-b").await;
    role_is(&b, "standby", Some("gw-a")).await;
    let driver = crate::support::webdriver::Driver::start().await;
    let s = driver.session(1200, 900).await;
    // The active gateway's dashboard says nothing of it.
    s.goto(&a.url("/")).await;
    s.until("the dashboard", "document.body.dataset.ready === 'true'")
        .await;
    s.until("the role read", "document.getElementById('standby').hidden")
        .await;
    // The standby's says so, and links to the active one's.
    s.goto(&b.url("/")).await;
    let href = s
        .until(
            "the standby banner with the active gateway's link",
            "!document.getElementById('standby').hidden && document.getElementById('standby-link').href",
        )
        .await;
    assert_eq!(href, format!("{}/", a.base));
    let text = s
        .js("return document.getElementById('standby-link').textContent")
        .await;
    assert!(text.as_str().is_some_and(|t| t.contains("gw-a")), "{text}");
    // gw-a killed: gw-b leads, and its dashboard's banner goes.
    a.proc.kill9();
    s.until(
        "the banner gone once gw-b leads",
        "document.getElementById('standby').hidden",
    )
    .await;
    role_is(&b, "active", None).await;
    s.quit().await;
    b.proc.kill9();
    router.stop().await;
}
