//! The gateway with a live node on real Zenoh sessions over loopback.

use crate::support::gateway::{Cell, Gateway, event, url};
use crate::support::node::{Harness, next};
use crate::support::sse::{SseReader, wait_sse};
use haptic_proto::events::{EventDetail, EventKind, GoalPhase};
use haptic_proto::keys;
use haptic_proto::msg::{GoalState, GoalStatus};
use haptic_proto::touch::VirtualTouch;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stroke_becomes_a_goal_and_the_robot_moves_to_the_other_territory() {
    let dir = tempfile::tempdir().unwrap();
    let Cell {
        gw,
        mut events,
        robot: h,
        ..
    } = Cell::with_robot(dir.path(), "arm-a").await;
    let status = h.subscribe(keys::goal_status(&h.robot)).await;
    h.tared().await;
    // A workstation watching the HTTP event stream.
    let http = reqwest::Client::new();
    let mut sse = SseReader::new(
        http.get(url(&gw, "/api/v1/events/stream"))
            .send()
            .await
            .unwrap(),
    );
    assert_eq!(
        gw.running
            .book
            .lock()
            .unwrap()
            .robot("arm-a")
            .unwrap()
            .territory
            .as_deref(),
        Some("territory-1")
    );
    h.touch(crate::support::node::stroke_left()).await;
    let sent = event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Sent),
    )
    .await;
    let EventDetail::Goal(sent) = sent.event else {
        unreachable!()
    };
    assert_eq!(sent.territory.as_deref(), Some("territory-2"));
    // Nearer to territory 2 than to territory 1 half way there: the
    // gateway's place changes before the goal is reached.
    let place = event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Place(p) if p.territory == "territory-2"),
    )
    .await;
    assert!(matches!(&place.event, EventDetail::Place(p) if p.level == "home"));
    let reached: GoalStatus = next(&status, |g: &GoalStatus| g.state != GoalState::Active).await;
    assert_eq!(reached.state, GoalState::Reached, "{reached:?}");
    let seen = event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Reached),
    )
    .await;
    assert_eq!(seen.robot, "arm-a");
    assert_eq!(
        gw.running
            .book
            .lock()
            .unwrap()
            .robot("arm-a")
            .unwrap()
            .territory
            .as_deref(),
        Some("territory-2")
    );
    // The workstation's stream and REST show it too.
    wait_sse(&mut sse, |kind, d| {
        kind == "place" && d["detail"]["territory"] == "territory-2"
    })
    .await;
    let robot: serde_json::Value = http
        .get(url(&gw, "/api/v1/robots/arm-a"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(robot["territory"], "territory-2");
    assert_eq!(robot["level"], "home");
    // A node that goes away is offline at once.
    let stopped = std::time::Instant::now();
    h.stop().await;
    let off = event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Presence(p) if !p.online),
    )
    .await;
    assert_eq!(off.robot, "arm-a");
    assert!(
        stopped.elapsed() < Duration::from_secs(1),
        "{:?}",
        stopped.elapsed()
    );
    gw.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_node_process_is_offline_within_a_second_and_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let mut events = gw.running.events.subscribe();
    let mut child = std::process::Command::new(crate::support::bin("haptic-node"))
        .args(["run", "--robot-id", "doomed", "--listen", "tcp/127.0.0.1:0"])
        .args(
            gw.running
                .locators
                .iter()
                .flat_map(|l| ["--connect".to_owned(), l.clone()]),
        )
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    event(&mut events, |e| {
        e.robot == "doomed" && matches!(&e.event, EventDetail::Presence(p) if p.online)
    })
    .await;
    let killed = std::time::Instant::now();
    child.kill().unwrap(); // SIGKILL: no goodbye from the node
    let off = event(&mut events, |e| {
        e.kind() == EventKind::Presence && e.robot == "doomed"
    })
    .await;
    let took = killed.elapsed();
    let _ = child.wait();
    assert!(matches!(&off.event, EventDetail::Presence(p) if !p.online));
    assert!(took < Duration::from_secs(1), "offline after {took:?}");
    // The history has both presence changes.
    let page: serde_json::Value = reqwest::Client::new()
        .get(url(&gw, "/api/v1/events?robot=doomed&kind=presence"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(page["events"].as_array().unwrap().len(), 2, "{page}");
    eprintln!("killed node offline after {took:?}");
    gw.stop().await;
}

/// An L on the top face: 30 mm along +x then `second` m along +y, from
/// `(x, y)`.
fn ell_stroke(x: f64, y: f64, second: f64) -> VirtualTouch {
    VirtualTouch::Stroke(haptic_proto::touch::Stroke {
        from_m: [x, y, 0.107],
        to_m: [x + 0.03, y + second, 0.107],
        via_m: vec![[x + 0.03, y, 0.107]],
        force_n: 2.5,
        speed_mps: 0.12,
        dwell_s: 0.05,
        ramp_s: 0.04,
        wobble_m: 0.0,
        friction: 0.3,
        presliding_m: 0.001,
    })
}

/// Touches the robot with `touch` and records its contact events until
/// the touch ends, as the dashboard's teach mode does: a demonstration.
async fn demonstrate(h: &Harness, touch: VirtualTouch) -> serde_json::Value {
    use haptic_proto::ContactPhase;
    use haptic_proto::msg::ContactEvent;
    let contacts = h.subscribe(keys::contact(&h.robot)).await;
    h.touch(touch).await;
    let mut samples = Vec::new();
    let mut t0 = None;
    next(&contacts, |c: &ContactEvent| {
        if let (Some(p), Some(s)) = (c.contact.position_m, c.contact.sigma_m) {
            let t = c.header.stamp_s - *t0.get_or_insert(c.header.stamp_s);
            samples.push(serde_json::json!({"t_s": t, "position_m": p, "sigma_m": s}));
        }
        c.contact.phase == ContactPhase::End
    })
    .await;
    serde_json::json!({ "samples": samples })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gesture_taught_over_http_is_recognised_and_sends_its_goal() {
    use reqwest::StatusCode;
    let dir = tempfile::tempdir().unwrap();
    let Cell {
        gw,
        mut events,
        robot: h,
        api,
    } = Cell::with_tared_robot(dir.path(), "arm-a").await;
    let mut demos = Vec::new();
    for (i, second) in [0.027, 0.03, 0.033].into_iter().enumerate() {
        demos.push(demonstrate(&h, ell_stroke(-0.012 + 0.001 * i as f64, -0.01, second)).await);
    }
    let request = |name: &str, demonstrations: &[serde_json::Value]| {
        serde_json::json!({
            "name": name,
            "territory": "territory-2",
            "level": "near",
            "demonstrations": demonstrations,
        })
    };
    // An operator may not teach; only an admin.
    let refused = api
        .as_holder(&gw.alice)
        .teach(&request("ell", &demos))
        .await;
    assert_eq!(refused.unwrap_err().status, StatusCode::FORBIDDEN);
    let taught = api.teach(&request("ell", &demos)).await.expect("taught");
    eprintln!("taught: {taught:?}");
    assert_eq!(taught.gesture.name, "ell");
    assert!(taught.spread < 0.1, "{taught:?}");
    assert!(
        taught.nearest_distance.is_none_or(|d| d >= 0.15),
        "{taught:?}"
    );
    assert!(taught.written.acknowledged["arm-a"].accepted, "{taught:?}");
    // The same name again, and the same shape under another name.
    let again = api.teach(&request("ell", &demos)).await.unwrap_err();
    assert_eq!(again.status, StatusCode::CONFLICT);
    let twin = api.teach(&request("ell-twin", &demos)).await.unwrap_err();
    assert_eq!(twin.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        twin.problem.detail.contains("too close to `gesture:ell`"),
        "{twin:?}"
    );
    // A demonstration that leaves the gesture area's face.
    let mut off = demos.clone();
    off[1]["samples"][2]["position_m"][2] = serde_json::json!(0.09);
    let r = api.teach(&request("off", &off)).await.unwrap_err();
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(
        r.problem.field.as_deref(),
        Some("demonstrations[1].samples[2].position_m"),
        "{r:?}"
    );
    let listed = api.gestures().await;
    assert_eq!(listed.gestures[0].name, "ell");
    assert_eq!(listed.gestures[0].level.as_deref(), Some("near"));
    // A new L, a little larger and elsewhere: the taught gesture, and its goal.
    h.touch(ell_stroke(-0.008, -0.012, 0.035)).await;
    let cmd = event(&mut events, |e| e.kind() == EventKind::Command).await;
    match &cmd.event {
        EventDetail::Command(c) => {
            assert_eq!(c.command, haptic_proto::Command::Gesture);
            assert_eq!(c.gesture.as_deref(), Some("ell"));
        }
        other => panic!("{other:?}"),
    }
    let sent = event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Sent),
    )
    .await;
    let EventDetail::Goal(sent) = sent.event else {
        unreachable!()
    };
    assert_eq!(sent.territory.as_deref(), Some("territory-2"));
    assert_eq!(sent.level.as_deref(), Some("near"));
    // Forgotten: removed from the configuration, and from the node.
    let gone = api.forget("ell").await.expect("forgotten");
    assert!(gone.acknowledged["arm-a"].accepted, "{gone:?}");
    let twice = api.forget("ell").await.unwrap_err();
    assert_eq!(twice.status, StatusCode::NOT_FOUND);
    let config = api.config().await;
    assert!(config.workspace.gestures.is_empty(), "{config:?}");
    assert!(
        config.node.recognition.stroke.taught.is_empty(),
        "{config:?}"
    );
    h.stop().await;
    gw.stop().await;
}

/// The fence over real Zenoh: the gateway's heartbeats carry its epoch, the
/// node takes commands from it, and a command from an earlier epoch (a
/// gateway that lost its lead and came back) is refused, naming both.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_node_takes_commands_only_from_the_gateway_of_the_highest_epoch() {
    use haptic_proto::msg::{self, Fence, Reply, ResetRequest};
    let dir = tempfile::tempdir().unwrap();
    let Cell {
        gw, robot: h, api, ..
    } = Cell::with_tared_robot(dir.path(), "arm-a").await;
    let fence = gw.running.book.lock().unwrap().fence();
    let states = h.subscribe(keys::state(&h.robot)).await;
    let seen = crate::support::node::state_until(&states, |s| s.commanded_by.is_some()).await;
    assert_eq!(
        seen.commanded_by,
        Some(fence.clone()),
        "from its heartbeats"
    );
    let stale = ResetRequest {
        schema: haptic_proto::SCHEMA_VERSION,
        fence: Fence {
            source: "gw-old".into(),
            epoch: fence.epoch - 1,
        },
        by: "test".into(),
        reason: "a stale gateway".into(),
        deadline: None,
    };
    let r: Reply = h
        .query(keys::reset(&h.robot), Some(msg::encode(&stale).unwrap()))
        .await;
    let why = r.reason.unwrap_or_default();
    assert!(
        !r.accepted
            && why.contains(&format!(
                "gateway `gw-old` sent epoch {}, below epoch {} of `{}`",
                fence.epoch - 1,
                fence.epoch,
                fence.source
            )),
        "{why}"
    );
    // The gateway's own goal is taken.
    let status = h.subscribe(keys::goal_status(&h.robot)).await;
    let goal_id = api
        .goal("arm-a", "territory-2", "home")
        .await
        .expect("the goal sent")
        .goal_id;
    let active: GoalStatus = next(&status, |g: &GoalStatus| g.goal_id == goal_id).await;
    assert_eq!(active.state, GoalState::Active, "{active:?}");
    h.stop().await;
    gw.stop().await;
}

type States = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Guides the robot with `push`: it follows, then stands where the push
/// left it (its pose).
async fn guide(h: &Harness, states: &States, push: VirtualTouch) -> haptic_proto::msg::Pose {
    use crate::support::node::state_until;
    use haptic_proto::msg::MotionState;
    h.touch(push).await;
    state_until(states, |s| s.motion == MotionState::Following).await;
    state_until(states, |s| s.motion == MotionState::Idle)
        .await
        .pose
}

/// The pose the gateway took is where the robot stood once the push left
/// it, give or take the last millimetre of the push (a place taught while
/// the gateway still saw the arm following takes the pose of that state).
fn taken_where_left(taken: &haptic_proto::msg::Pose, left: &haptic_proto::msg::Pose) {
    let d = (0..3)
        .map(|i| (taken.position_m[i] - left.position_m[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    eprintln!("taught {:.2} mm from where the push left the arm", d * 1e3);
    assert!(d < 0.005, "{taken:?} vs {left:?}");
}

/// Teaches `place` once the gateway, too, has seen the robot stand still
/// (asked again at each of the robot's states while it answers "still
/// stopping", bounded by the states' wait).
async fn teach_here(
    api: &crate::support::api::Api,
    states: &States,
    place: &serde_json::Value,
) -> haptic_proto::api::PlaceTaught {
    for _ in 0..100 {
        match api.teach_place(place).await {
            Ok(t) => return t,
            Err(r) if r.problem.detail.contains("still stopping") => {
                crate::support::node::state_until(states, |_| true).await;
            }
            Err(r) => panic!("{place}: {r:?}"),
        }
    }
    panic!("{place}: the gateway never saw the robot stand still");
}

/// Setting up a cell by touch, over Zenoh with the simulated robot: a
/// person pushes the arm somewhere and an admin saves it as a new
/// territory, then its levels one by one, one taught again; a workspace
/// write outside the robot's reach and a request that cannot apply are
/// refused naming the field; the place is tried at a reduced speed (never
/// faster) and any touch stops the try; and a stroke sends the robot to
/// the taught place.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_place_taught_by_guiding_the_robot_is_stored_tried_and_reached_by_a_stroke() {
    use crate::support::node::state_until;
    use haptic_proto::msg::MotionState;
    use reqwest::StatusCode;
    let dir = tempfile::tempdir().unwrap();
    let Cell {
        gw,
        mut events,
        robot: h,
        api,
    } = Cell::with_tared_robot(dir.path(), "arm-a").await;
    let states = h.subscribe(keys::state("arm-a")).await;
    let status = h.subscribe(keys::goal_status("arm-a")).await;
    let place = |territory: &str, level: &str| serde_json::json!({ "robot": "arm-a", "territory": territory, "level": level });
    // Nobody guided it yet; an operator may not teach; no such robot.
    let r = api.teach_place(&place("bench", "home")).await.unwrap_err();
    assert_eq!(r.status, StatusCode::CONFLICT, "{r:?}");
    assert!(r.problem.detail.contains("not following: push it"), "{r:?}");
    let r = api
        .as_holder(&gw.alice)
        .teach_place(&place("bench", "home"))
        .await
        .unwrap_err();
    assert_eq!(r.status, StatusCode::FORBIDDEN, "{r:?}");
    let r = api
        .teach_place(&serde_json::json!({ "robot": "ghost", "territory": "t", "level": "l" }))
        .await
        .unwrap_err();
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{r:?}");

    // Pushed towards -x, left there: a new territory, its entry level.
    let start = state_until(&states, |_| true).await.pose;
    let home = guide(&h, &states, crate::support::node::push_left(1.2)).await;
    eprintln!(
        "guided from {:?} to {:?}",
        start.position_m, home.position_m
    );
    assert!(home.position_m[0] < start.position_m[0] - 0.1, "{home:?}");
    let taught = teach_here(&api, &states, &place("bench", "home")).await;
    assert!(taught.new_territory && taught.new_level, "{taught:?}");
    taken_where_left(&taught.pose, &home);
    let me = api.whoami().await.unwrap().name;
    assert_eq!(
        (taught.taught.by.as_str(), taught.taught.robot.as_str()),
        (me.as_str(), "arm-a")
    );
    assert!(taught.written.acknowledged["arm-a"].accepted, "{taught:?}");
    // Nearer the people: following moves the arm along x and z only, so
    // the robot goes to territory 1's near level first and is guided
    // along from there; its next level. Then home taught again, further.
    let to = |territory: &'static str, level: &'static str| {
        let (api, status) = (&api, &status);
        async move {
            let g = api.goal("arm-a", territory, level).await.unwrap();
            let done: GoalStatus = next(status, |s: &GoalStatus| {
                s.goal_id == g.goal_id && s.state != GoalState::Active
            })
            .await;
            assert_eq!(done.state, GoalState::Reached, "{done:?}");
        }
    };
    to("territory-1", "near").await;
    let near = guide(&h, &states, crate::support::node::push_left(1.2)).await;
    eprintln!("guided to {:?}", near.position_m);
    let t = teach_here(&api, &states, &place("bench", "near")).await;
    taken_where_left(&t.pose, &near);
    let near = t.pose;
    assert!(!t.new_territory && t.new_level, "{t:?}");
    to("territory-1", "home").await;
    let home = guide(&h, &states, crate::support::node::push_left(1.4)).await;
    let again = teach_here(&api, &states, &place("bench", "home")).await;
    taken_where_left(&again.pose, &home);
    let home = again.pose;
    assert!(!again.new_territory && !again.new_level, "{again:?}");
    let (ws, etag) = api.workspace().await;
    let bench = ws.territories.iter().find(|t| t.name == "bench").unwrap();
    let levels: Vec<(&str, [f64; 3])> = bench
        .levels
        .iter()
        .map(|l| (l.name.as_str(), l.position_m))
        .collect();
    assert_eq!(
        levels,
        [("home", home.position_m), ("near", near.position_m)]
    );
    assert_eq!(bench.entry_level, "home");
    assert!(
        bench
            .levels
            .iter()
            .all(|l| l.taught.as_ref().is_some_and(|t| t.by == me))
    );
    assert!(bench.levels[0].taught.as_ref().unwrap().at_s > taught.taught.at_s);
    // In the history, each write by the person who taught.
    let configs = api.events("kind=config&limit=100").await.events;
    let mut taught_by = Vec::new();
    for e in &configs {
        if let EventDetail::Config(c) = &e.event
            && c.change
                .as_deref()
                .is_some_and(|w| w.starts_with("place bench/"))
        {
            taught_by.push((c.by.as_deref(), c.change.as_deref()));
        }
    }
    assert_eq!(taught_by.len(), 3, "{configs:#?}");
    assert!(
        taught_by.iter().all(|(by, change)| *by == Some(me.as_str())
            && change.is_some_and(|c| c.contains("taught from arm-a at x"))),
        "{taught_by:?}"
    );

    // Refused, naming what: a new level farther than one that is not
    // there; a workspace moving a place out of the robot's reach.
    let mut bad = place("bench", "far");
    bad["farther_than"] = "nowhere".into();
    let r = api.teach_place(&bad).await.unwrap_err();
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{r:?}");
    assert_eq!(r.problem.field.as_deref(), Some("farther_than"), "{r:?}");
    let mut far_out = serde_json::to_value(&ws).unwrap();
    let i = ws
        .territories
        .iter()
        .position(|t| t.name == "bench")
        .unwrap();
    far_out["territories"][i]["levels"][1]["position_m"] = serde_json::json!([0.1, 0.95, 0.3]);
    let r = api.put_workspace(&far_out, &etag).await.unwrap_err();
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{r:?}");
    assert_eq!(
        r.problem.field.as_deref(),
        Some(format!("workspace.territories[{i}].levels[1].position_m").as_str()),
        "{r:?}"
    );
    assert!(
        r.problem.detail.contains("outside robot `arm-a`'s reach"),
        "{r:?}"
    );
    assert_eq!(api.workspace().await.0, ws, "nothing stored");

    // Tried at 0.05 m/s: never faster on the way, and reached.
    let g = api.goal_at("arm-a", "bench", "near", 0.05).await.unwrap();
    let mut fastest: f64 = 0.0;
    let mut track = |s: &haptic_proto::msg::RobotState| {
        let v = s.velocity_mps;
        fastest = fastest.max((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
    };
    state_until(&states, |s| {
        track(s);
        s.motion == MotionState::ToGoal
    })
    .await;
    state_until(&states, |s| {
        track(s);
        s.motion == MotionState::Idle
    })
    .await;
    let done: GoalStatus = next(&status, |g2: &GoalStatus| {
        g2.goal_id == g.goal_id && g2.state != GoalState::Active
    })
    .await;
    assert_eq!(done.state, GoalState::Reached, "{done:?}");
    eprintln!("the try at 0.05 m/s moved at most {fastest:.4} m/s");
    assert!(fastest <= 0.05 + 1e-9 && fastest > 0.0, "{fastest}");
    // A try is stopped by any touch, as any goal: a person outranks it.
    let g = api.goal_at("arm-a", "bench", "home", 0.05).await.unwrap();
    state_until(&states, |s| s.motion == MotionState::ToGoal).await;
    h.touch(crate::support::node::push_left(0.2)).await;
    let stopped: GoalStatus = next(&status, |g2: &GoalStatus| {
        g2.goal_id == g.goal_id && g2.state != GoalState::Active
    })
    .await;
    assert_eq!(stopped.state, GoalState::Aborted, "{stopped:?}");
    eprintln!("the try stopped by a touch: {:?}", stopped.reason);
    state_until(&states, |s| s.motion == MotionState::Idle && !s.touched).await;

    // A stroke to it: from territory 1, the next territory on the left is
    // the bench (its x between the paper's two), at its entry level.
    // (Asked again at each state while the gateway still sees the touch.)
    let mut g = None;
    for _ in 0..100 {
        match api.goal("arm-a", "territory-1", "home").await {
            Ok(a) => {
                g = Some(a);
                break;
            }
            Err(r) if r.problem.detail.contains("touching") => {
                state_until(&states, |_| true).await;
            }
            Err(r) => panic!("{r:?}"),
        }
    }
    let g = g.expect("the gateway saw the touch end");
    let done: GoalStatus = next(&status, |g2: &GoalStatus| {
        g2.goal_id == g.goal_id && g2.state != GoalState::Active
    })
    .await;
    assert_eq!(done.state, GoalState::Reached, "{done:?}");
    h.touch(crate::support::node::stroke_left()).await;
    let sent = event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Sent && g.by.as_deref() == Some("gesture move_left")),
    )
    .await;
    let EventDetail::Goal(sent) = sent.event else {
        unreachable!()
    };
    assert_eq!(
        (sent.territory.as_deref(), sent.level.as_deref()),
        (Some("bench"), Some("home"))
    );
    let reached: GoalStatus = next(&status, |g2: &GoalStatus| {
        g2.goal_id == sent.goal_id && g2.state != GoalState::Active
    })
    .await;
    assert_eq!(reached.state, GoalState::Reached, "{reached:?}");
    // The node's state after it said so.
    let at = state_until(&states, |s| {
        s.header.stamp_s >= reached.header.stamp_s && s.motion == MotionState::Idle
    })
    .await
    .pose;
    for i in 0..3 {
        assert!(
            (at.position_m[i] - home.position_m[i]).abs() < 1e-3,
            "{at:?} vs {home:?}"
        );
    }
    h.stop().await;
    gw.stop().await;
}
