//! The whole system as it is deployed, on loopback: a Zenoh router opened
//! from `config/zenoh/router.json5`, robot nodes and the gateway as child
//! processes of the built binaries, a Zenoh and an HTTP workstation (see
//! `support::system`). Every wait is bounded and waits on something the
//! system says, never on a sleep.

use crate::support::api::Api;
use crate::support::procs::Proc;
use crate::support::root;
use crate::support::system::*;
use haptic_proto::api::ConfigWritten;
use haptic_proto::events::{EventDetail, EventKind, GoalPhase};
use haptic_proto::keys;
use haptic_proto::msg::MotionState;
use reqwest::{Client, StatusCode};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio::time::timeout;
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
    assert_eq!(a.territory.as_deref(), Some("territory-2"), "{a:?}");
    let b = sys.robot("arm-b").await;
    assert_eq!(b.territory.as_deref(), Some("territory-1"), "{b:?}");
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
    // On both paths the stop's emergency comes before the emergency_stop
    // command of the same tick.
    sys.both("B's emergency_stop command", |s| {
        s.robot == "arm-b" && s.kind == "command" && s.what == "emergency_stop"
    })
    .await;
    for log in [sys.zws.log.all(), sys.sse.log.all()] {
        let at = |kind: &str, what: &str| {
            log.iter()
                .position(|s| s.robot == "arm-b" && s.kind == kind && s.what == what)
                .unwrap()
        };
        assert!(
            at("emergency", "raised") < at("command", "emergency_stop"),
            "{log:#?}"
        );
    }
    sys.rest_until("arm-b", |r| {
        r.state.as_ref().map(|s| s.motion) == Some(MotionState::Halted)
    })
    .await;
    reset(&sys.api(), "arm-b").await;
    sys.both("B's emergency cleared", |s| {
        s.robot == "arm-b" && s.kind == "emergency" && s.what == "cleared"
    })
    .await;

    // Before the change, a steady 15 N push is followed.
    sys.touch("arm-a", push_left(15.0)).await;
    sys.both("A follows", |s| {
        s.robot == "arm-a" && s.kind == "command" && s.what == "follow_left"
    })
    .await;
    sys.zws.state_until("arm-a", |s| !s.touched).await;

    // A configuration change through REST reaches both nodes: the
    // emergency force threshold drops to 12 N, and the same push now stops
    // either robot.
    let r = sys
        .http
        .get(sys.gw.url("/api/v1/config"))
        .send()
        .await
        .unwrap();
    let etag = r.headers()["etag"].to_str().unwrap().to_owned();
    let patch = json!({ "node": { "recognition": { "emergency_force_n": 12.0 } } });
    let done = sys
        .api()
        .patch_config(&patch, &etag)
        .await
        .expect("the change");
    for robot in ["arm-a", "arm-b"] {
        assert!(done.acknowledged[robot].accepted, "{done:?}");
    }
    for robot in ["arm-a", "arm-b"] {
        sys.zws.state_until(robot, |s| !s.touched).await;
        let mark = sys.mark();
        sys.touch(robot, push_left(15.0)).await;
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
        reset(&sys.api(), robot).await;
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
        let rest = sys.robot(robot).await.state.expect("its state");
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
    let api = sys.api();
    let sent = api.goal(robot, territory, "home").await;
    sent.expect("the goal accepted");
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
    assert!(!a.online, "{a:?}");
    assert!(a.goal.is_none(), "{a:?}");
    let events = sys.history("robot=arm-a").await;
    let goal = |phase: GoalPhase| {
        events
            .iter()
            .any(|e| matches!(&e.event, EventDetail::Goal(g) if g.state == phase))
    };
    assert!(
        events
            .iter()
            .any(|e| matches!(&e.event, EventDetail::Presence(p) if !p.online)),
        "{events:#?}"
    );
    assert!(goal(GoalPhase::Cancelled), "{events:#?}");
    assert!(goal(GoalPhase::Sent), "{events:#?}");

    // Restarted, it comes back with its state.
    let restarted = Instant::now();
    sys.nodes[0] = node("arm-a", &sys.router.endpoint, &[]);
    sys.ready("arm-a").await;
    eprintln!(
        "restarted node online and tared at the gateway after {:?}",
        restarted.elapsed()
    );
    let a = sys.robot("arm-a").await;
    assert!(a.online, "{a:?}");
    assert_eq!(
        a.state.as_ref().map(|s| s.motion),
        Some(MotionState::Idle),
        "{a:?}"
    );
    assert!(a.territory.is_some(), "{a:?}");
    let events = sys.history("robot=arm-a&kind=presence").await;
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
    let patch = json!({ "node": { "recognition": { "command_force_n": 0.9 } } });
    let written = sys
        .api()
        .patch_config(&patch, "\"1\"")
        .await
        .expect("the change");
    let etag = written.etag;

    send_goal(&sys, "arm-a", "territory-2").await;
    // Seen on the event stream too: announced once stored, so the goal's
    // `sent` (before it, in id order) is on disk before the kill.
    sys.both("the goal active", |s| {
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
    let events = sys.history("robot=arm-a&kind=goal").await;
    assert!(
        events
            .iter()
            .any(|e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Sent)),
        "{events:#?}"
    );
    // And it learns the robot's latched emergency from its state.
    sys.rest_until("arm-a", |a| {
        a.online && a.state.as_ref().is_some_and(|s| s.emergency.is_some())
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
        let stored: Vec<u64> = sys
            .history(&format!("robot={robot}&kind=command"))
            .await
            .iter()
            .filter_map(|e| match &e.event {
                EventDetail::Command(c) => Some(c.node.seq),
                _ => None,
            })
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
    reset(&sys.api(), "arm-a").await;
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
        // The default transport (TLS), on a free port.
        "--zenoh-listen",
        "tls/127.0.0.1:0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut demo = Proc::spawn("haptic-demo", "haptic-demo", &args);
    let base = http_base(&mut demo).await;
    // A workstation logs in over TLS with the file the banner names.
    let word = |l: String, n: usize| l.split_whitespace().nth(n).unwrap().to_owned();
    let endpoint = word(
        demo.wait_line(WAIT, |l| l.trim_start().starts_with("zenoh "))
            .await,
        1,
    );
    assert!(endpoint.starts_with("tls/"), "{endpoint}");
    let file = word(
        demo.wait_line(WAIT, |l| l.trim_start().starts_with("workstation "))
            .await,
        1,
    );
    let ws = ZenohWs::open_as(&endpoint, &file).await;
    ws.state_until("robot-1", |s| s.tared).await;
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
        "emergency cleared by admin",
        "goal to territory-1 / home: reached",
    ];
    assert_eq!(outcomes.len(), expect.len(), "{outcomes:#?}");
    for (o, e) in outcomes.iter().zip(expect) {
        assert!(o.contains(e), "{o} should say {e}");
    }
    // Still running after the tour: both robots are there.
    let robots = Api::new(base).robots().await;
    assert_eq!(robots.robots.len(), 2, "{robots:?}");
    let status = demo.interrupt(WAIT);
    assert!(status.success(), "{status:?}");
    demo.wait_line(WAIT, |l| l == "stopped").await;
}

/// A robot that does not answer in time: `arm-b`'s node process is
/// stopped (SIGSTOP: what a robot computer stalled by its OS, swapping or
/// overheating does). A configuration push to both robots waits for it on
/// its own: `arm-a`'s reset, asked while the push still waits, is answered
/// before the push is. A reset of the stalled robot is answered 504, and
/// when its node runs again the request, past its deadline, is refused:
/// the emergency stop stays latched, and the late configuration is not
/// applied either (the gateway then sends the current one afresh). (The defect this guards against: a reset queued behind a
/// slow push timed out at the HTTP layer and was sent afterwards, clearing
/// a stop after the operator was told there was no answer.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_timed_out_reset_is_never_applied_and_a_slow_robot_delays_no_other() {
    let dir = tempfile::tempdir().unwrap();
    let mut sys = System::start_with(dir.path(), &["arm-a", "arm-b"], "robot_answer_s = 1.0").await;
    for robot in ["arm-a", "arm-b"] {
        sys.touch(robot, slap()).await;
        sys.both(&format!("{robot}'s stop"), |s| {
            s.robot == robot && s.kind == "emergency" && s.what == "raised"
        })
        .await;
    }
    // The shells are released before anything is reset.
    for robot in ["arm-a", "arm-b"] {
        sys.rest_until(robot, |v| v.state.as_ref().is_some_and(|s| !s.touched))
            .await;
    }
    let before = sys.api().config().await;
    assert_eq!(before.node.recognition.command_force_n, 0.8);

    // arm-b stalls.
    sys.nodes[1].signal("STOP");
    let http = sys.http.clone();
    let patch_url = sys.gw.url("/api/v1/config");
    let patch = tokio::spawn(async move {
        let r = http
            .patch(patch_url)
            .bearer_auth(TOKEN)
            .header("If-Match", "*")
            .json(&json!({ "node": { "recognition": { "command_force_n": 0.9 } } }))
            .timeout(WAIT)
            .send()
            .await
            .unwrap();
        let status = r.status();
        let body: ConfigWritten = r.json().await.unwrap();
        (status, body, Instant::now())
    });
    // arm-a has taken the push; the push still waits for arm-b.
    sys.nodes[0]
        .wait_line(WAIT, |l| l.contains("configuration update"))
        .await;
    let cleared = sys.api().reset("arm-a").await;
    let reset_answered = Instant::now();
    cleared.expect("arm-a's reset");
    let (status, body, patch_answered) = timeout(WAIT, patch).await.unwrap().unwrap();
    assert_eq!(status, StatusCode::OK, "{body:?}");
    assert!(
        reset_answered < patch_answered,
        "arm-a's reset waited for the push to the stalled arm-b"
    );
    let (a, b) = (&body.acknowledged["arm-a"], &body.acknowledged["arm-b"]);
    assert!(a.accepted, "{body:?}");
    assert!(!b.accepted, "{body:?}");
    assert!(
        b.reason
            .as_deref()
            .is_some_and(|r| r.contains("did not answer")),
        "{body:?}"
    );
    sys.both("arm-a cleared", |s| {
        s.robot == "arm-a" && s.kind == "emergency" && s.what == "cleared"
    })
    .await;

    // The stalled robot's reset: no answer in time.
    let late = sys.api().reset("arm-b").await.unwrap_err();
    assert_eq!(late.status, StatusCode::GATEWAY_TIMEOUT, "{late:?}");
    assert!(
        late.problem.detail.contains("expired unapplied"),
        "{late:?}"
    );
    // It runs again: both late requests arrive, past their deadlines.
    sys.nodes[1].signal("CONT");
    let (mut reset_line, mut config_line) = (None, None);
    while reset_line.is_none() || config_line.is_none() {
        // (The late push is the admin's; the gateway's own push that brings
        // the robot up to date once it runs again comes after.)
        let l = sys.nodes[1]
            .wait_line(WAIT, |l| {
                l.contains("reset request")
                    || (l.contains("configuration update") && l.contains("by=admin"))
            })
            .await;
        if l.contains("reset request") {
            reset_line = Some(l);
        } else {
            config_line = Some(l);
        }
    }
    for l in [reset_line, config_line].into_iter().flatten() {
        assert!(
            l.contains("accepted=false") && l.contains("expired"),
            "applied late: {l}"
        );
    }
    // Its stop is still latched and the history has no reset of it. The
    // late push was refused; the gateway sees the robot run an old
    // version and sends it the current one afresh, so it does not stay
    // stale either.
    let state = sys.zws.state("arm-b").await;
    assert!(state.emergency.is_some(), "{state:?}");
    let view = sys
        .rest_until("arm-b", |v| {
            !v.config.pending && v.config.version == Some(v.config.current)
        })
        .await;
    assert_eq!(view.config.current, 2, "{view:?}");
    let doc: Value = {
        let replies = sys
            .zws
            .session
            .get(keys::config("arm-b"))
            .timeout(WAIT)
            .await
            .unwrap();
        let reply = timeout(WAIT, replies.recv_async()).await.unwrap().unwrap();
        serde_json::from_slice(&reply.result().unwrap().payload().to_bytes()).unwrap()
    };
    assert_eq!(
        doc["config"]["recognition"]["command_force_n"], 0.9,
        "{doc}"
    );
    let resets = sys.history("robot=arm-b&kind=reset").await;
    assert!(resets.is_empty(), "{resets:?}");
    // The operator resets it for real now.
    reset(&sys.api(), "arm-b").await;
    sys.both("arm-b cleared", |s| {
        s.robot == "arm-b" && s.kind == "emergency" && s.what == "cleared"
    })
    .await;
    sys.router.stop().await;
}

/// The disk under the gateway's history fills up (a 2 MiB volume of its
/// own): the gateway keeps serving, says it is not ready and why, answers a
/// configuration write 507 (nothing changed), and still streams the
/// emergency and its reset to the workstations, marked as not stored (no
/// id). Once space returns, the next event is stored after a `gap` event
/// that counts what was missed, and the gateway is ready again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_loses_no_safety_event_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let mut router = Router::start().await;
    let mut gw = GatewayProc::start_on_small_disk(dir.path(), &router.endpoint).await;
    let mut node = node("arm-a", &router.endpoint, &[]);
    let zws = ZenohWs::open(&router.endpoint).await;
    let http = Client::new();
    let api = Api::new(gw.url("")).as_holder(TOKEN);
    let mut sse = crate::support::sse::SseReader::new(
        http.get(gw.url("/api/v1/events/stream"))
            .send()
            .await
            .unwrap(),
    );
    // Online at the gateway, and tared.
    loop {
        let e = timeout(WAIT, sse.next()).await.unwrap().unwrap();
        if e.event.as_deref() == Some("place") {
            break;
        }
    }
    zws.state_until("arm-a", |s| s.tared).await;
    let ready = http.get(gw.url("/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), StatusCode::OK);

    gw.proc.send_line("fill");
    gw.proc.wait_line(WAIT, |l| l == "filled").await;
    // A slap: the emergency is streamed though it cannot be stored.
    api.touch("arm-a", &slap()).await.expect("the slap sent");
    let emergency = loop {
        let e = timeout(WAIT, sse.next()).await.unwrap().unwrap();
        if e.event.as_deref() == Some("emergency") {
            break e;
        }
    };
    let v: Value = serde_json::from_str(&emergency.data).unwrap();
    assert_eq!(v["id"], Value::Null, "stored on a full disk? {v}");
    assert_eq!(emergency.id, None, "an unstored event has no SSE id");
    assert_eq!(v["detail"]["cause"], "force_rate", "{v}");
    let not_ready = http.get(gw.url("/readyz")).send().await.unwrap();
    assert_eq!(not_ready.status(), StatusCode::SERVICE_UNAVAILABLE);
    let why: Value = not_ready.json().await.unwrap();
    assert!(why["detail"].as_str().unwrap().contains("full"), "{why}");
    // A configuration write: 507, and nothing changed.
    let r = http
        .patch(gw.url("/api/v1/config"))
        .bearer_auth(TOKEN)
        .header("If-Match", "*")
        .json(&json!({ "node": { "recognition": { "command_force_n": 0.9 } } }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::INSUFFICIENT_STORAGE);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let config = api.config().await;
    assert_eq!(config.node.recognition.command_force_n, 0.8);

    // Space returns: the reset is stored after the gap.
    gw.proc.send_line("free");
    gw.proc.wait_line(WAIT, |l| l == "freed").await;
    reset(&api, "arm-a").await;
    let mut gap = None;
    let reset_event = loop {
        let e = timeout(WAIT, sse.next()).await.unwrap().unwrap();
        match e.event.as_deref() {
            Some("gap") => gap = Some(e),
            Some("reset") => break e,
            _ => {}
        }
    };
    let gap = gap.expect("a gap event before the reset");
    let g: Value = serde_json::from_str(&gap.data).unwrap();
    assert!(g["detail"]["missed"].as_u64().unwrap() >= 1, "{g}");
    assert!(gap.id.is_some() && reset_event.id.is_some());
    let ready = http.get(gw.url("/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), StatusCode::OK);
    let page = api.events("kind=gap").await;
    assert_eq!(page.events.len(), 1, "{page:?}");
    node.kill9();
    router.stop().await;
}

/// The deployed topology with authentication and access control (a cell
/// provisioned by `haptic-gateway provision`): an independent client, the
/// official Python one, tries what a workstation or another robot must not
/// be able to do, and the robots show none of it took effect, while the
/// gateway's own commands still work.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_router_lets_only_the_gateway_command_and_each_robot_speak_for_itself() {
    let dir = tempfile::tempdir().unwrap();
    let sys = System::start_secured(dir.path(), &["acl-a", "acl-b"]).await;
    // Robot b's emergency is latched: nobody but the gateway may clear it.
    let mark = sys.mark();
    sys.touch("acl-b", slap()).await;
    sys.both_since(mark, "b's emergency", |s| {
        s.robot == "acl-b" && s.kind == "emergency" && s.what == "raised"
    })
    .await;
    sys.zws.state_until("acl-b", |s| !s.touched).await;

    let script = root().join("tests/python/acl_attack.py");
    let mut py = Proc::spawn_path(
        "python attacker",
        &crate::support::python(),
        &[
            script.display().to_string(),
            sys.router.endpoint.clone(),
            dir.path().join("zenoh").display().to_string(),
            "acl-a".into(),
            "acl-b".into(),
        ],
    );
    py.checks(Duration::from_secs(60), 7).await;

    // The gateway still commands: a goal for robot a is accepted and
    // started. Everything the attacker sent reached the router before it,
    // so had the forged goal or slap got through, the node would have
    // answered them first (the slap would even have latched a stop and
    // refused this goal).
    let goal_id = sys
        .api()
        .goal("acl-a", "territory-2", "home")
        .await
        .expect("a's goal accepted")
        .goal_id;
    sys.both("a's goal active", |s| {
        s.robot == "acl-a" && s.kind == "goal" && s.what == "active"
    })
    .await;
    let events = sys.history("robot=acl-a&limit=1000").await;
    assert!(
        events.iter().all(|e| e.kind() != EventKind::Emergency),
        "a forged emergency or slap reached robot a: {events:#?}"
    );
    let goals: Vec<&str> = events
        .iter()
        .filter_map(|e| match &e.event {
            EventDetail::Goal(g) => Some(g.goal_id.as_str()),
            _ => None,
        })
        .collect();
    assert!(goals.iter().all(|g| *g == goal_id), "{goals:?}");
    // No robot was made up from a forged liveliness token.
    let robots = sys.api().robots().await;
    let ids: Vec<&str> = robots.robots.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids, ["acl-a", "acl-b"], "{robots:?}");
    // Robot b's stop stayed latched through the forged resets; the
    // gateway's reset clears it.
    let b = sys.robot("acl-b").await;
    assert!(
        b.state.as_ref().is_some_and(|s| s.emergency.is_some()),
        "{b:?}"
    );
    reset(&sys.api(), "acl-b").await;
}

/// A hung gateway (SIGSTOP: its process frozen, its links open, so its
/// liveliness stays until the lease ends, seconds later): its heartbeats
/// stop, and the node stops the gateway's goal at its deadman time and
/// brings the arm to rest, while the gateway's liveliness is still there.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hung_gateway_stops_its_goal_by_its_silent_heartbeat() {
    let dir = tempfile::tempdir().unwrap();
    let mut sys = System::start(dir.path(), &["arm-h"], 0.2).await;
    send_goal(&sys, "arm-h", "territory-2").await;
    sys.zws
        .log
        .wait("the goal active", |s| {
            s.kind == "goal" && s.what == "active"
        })
        .await;
    sys.zws
        .state_until("arm-h", |s| {
            s.motion == haptic_proto::msg::MotionState::ToGoal
        })
        .await;
    let hung = Instant::now();
    sys.gw.proc.signal("STOP");
    let aborted = sys
        .zws
        .log
        .wait("the goal aborted", |s| {
            s.kind == "goal" && s.what == "aborted"
        })
        .await;
    // Its liveliness is still there: the heartbeat, not the lease, told.
    let alive = sys
        .zws
        .session
        .liveliness()
        .get(keys::gateway_alive("gateway-1"))
        .timeout(WAIT)
        .await
        .unwrap();
    let token = timeout(WAIT, alive.recv_async()).await.unwrap();
    assert!(
        token.is_ok_and(|r| r.result().is_ok()),
        "the hung gateway's liveliness was already gone: its lease, not its heartbeat, stopped the goal"
    );
    let rest = sys
        .zws
        .state_until("arm-h", |s| {
            s.goal.is_none() && s.velocity_mps.iter().all(|v| v.abs() < 1e-9)
        })
        .await;
    assert_ne!(rest.motion, haptic_proto::msg::MotionState::ToGoal);
    let why = sys.nodes[0]
        .wait_line(WAIT, |l| l.contains("goal finished"))
        .await;
    assert!(why.contains("no heartbeat"), "{why}");
    eprintln!(
        "gateway hung -> goal aborted after {:?}, arm at rest by {:?} (the state that showed it)",
        aborted.at - hung,
        hung.elapsed()
    );
    sys.gw.proc.signal("CONT");
}
