//! The live node on real Zenoh sessions over loopback. Every wait is
//! bounded; synchronisation is on liveliness and on events, never on sleeps.

use crate::support::node::{Harness, next, send_goal, slap, state_until};
use haptic_core::config::{NodeConfig, SensingConfig};
use haptic_proto::msg::{
    self, CommandEvent, ConfigUpdate, EmergencyEvent, EmergencyState, Goal, GoalState, GoalStatus,
    MotionState, Pose, Reply, RobotState,
};
use haptic_proto::touch::VirtualTouch;
use haptic_proto::{Command, EmergencyCause, SCHEMA_VERSION, keys};
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
fn push(force_n: f64, hold_s: f64) -> VirtualTouch {
    VirtualTouch::Press(haptic_proto::touch::Press {
        point_m: [0.1, 0.0, 0.05],
        direction: Some([-1.0, 0.0, 0.0]),
        force_n,
        ramp_s: 0.1,
        hold_s,
        palm_radius_m: 0.0,
        palm_points: haptic_proto::schema::Count(5),
    })
}

async fn tared(states: &Subscriber<FifoChannelHandler<Sample>>) {
    state_until(states, |s| s.tared).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slap_stops_the_arm_and_the_reset_waits_for_release() {
    let h = Harness::start("slap", |_| {}).await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let emergencies = h.subscribe(keys::emergency(&h.robot)).await;
    tared(&states).await;
    // Start moving (a push), then slap while it moves.
    h.touch(push(6.0, 3.0)).await;
    state_until(&states, |s| {
        s.motion == MotionState::Following && s.velocity_mps[0] < -0.02
    })
    .await;
    h.touch(slap()).await;
    let e: EmergencyEvent = next(&emergencies, |_| true).await;
    assert_eq!(e.state, EmergencyState::Raised);
    assert_eq!(e.cause, EmergencyCause::ForceRate);
    let s = h.state().await;
    assert_eq!(s.motion, MotionState::Halted);
    assert_eq!(s.velocity_mps, [0.0; 3]);
    assert!(s.emergency.is_some());
    // Still pressed (the push holds for 3 s): the reset is refused.
    let r = h.reset().await;
    assert!(
        !r.accepted && r.reason.as_deref().unwrap_or("").contains("pressed"),
        "{r:?}"
    );
    // Once released it clears, with an event saying who did it.
    state_until(&states, |s| !s.touched).await;
    let r = h.reset().await;
    assert!(r.accepted, "{r:?}");
    let cleared: EmergencyEvent = next(&emergencies, |e: &EmergencyEvent| {
        e.state == EmergencyState::Cleared
    })
    .await;
    assert_eq!(cleared.reset_by.as_deref(), Some("test"));
    assert!(h.state().await.emergency.is_none());
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_push_is_followed_faster_when_harder_and_stops_on_release() {
    let h = Harness::start("push", |_| {}).await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let commands = h.subscribe(keys::command(&h.robot)).await;
    tared(&states).await;
    let mut peaks = Vec::new();
    for force in [3.0, 8.0] {
        h.touch(push(force, 0.8)).await;
        let c: CommandEvent = next(&commands, |_| true).await;
        assert_eq!(c.recognized.command, Command::FollowLeft);
        let mut peak: f64 = 0.0;
        let x0 = h.state().await.pose.position_m[0];
        let end = state_until(&states, |s| {
            peak = peak.max(-s.velocity_mps[0]);
            assert!(s.velocity_mps[1].abs() < 1e-9 && s.velocity_mps[2].abs() < 1e-9);
            peak > 0.01 && !s.touched && s.motion == MotionState::Idle
        })
        .await;
        assert!(
            end.pose.position_m[0] < x0 - 0.01,
            "moved left: {x0} -> {:?}",
            end.pose.position_m
        );
        assert_eq!(end.velocity_mps, [0.0; 3]);
        peaks.push(peak);
    }
    assert!(peaks[1] > peaks[0] * 1.5, "harder is faster: {peaks:?}");
    assert!(peaks[1] <= 0.25 + 1e-9);
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tilting_arm_makes_no_phantom_contact() {
    let h = Harness::start("tilt", |_| {}).await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let contacts = h.subscribe(keys::contact(&h.robot)).await;
    let status = h.subscribe(keys::goal_status(&h.robot)).await;
    tared(&states).await;
    let _token =
        h.ws.liveliness()
            .declare_token(keys::gateway_alive("gw-tilt"))
            .await
            .unwrap();
    let goal = Goal {
        schema: SCHEMA_VERSION,
        goal_id: "tilt-1".into(),
        fence: haptic_proto::msg::Fence {
            source: "gw-tilt".into(),
            epoch: 1,
        },
        pose: Pose {
            position_m: [0.0, 0.5, 0.4],
            rpy_rad: [0.6, -0.5, 0.3],
        },
        max_speed_mps: None,
        deadline: None,
    };
    let first = send_goal(&h, &status, &goal).await;
    assert_eq!(first.state, GoalState::Active, "{first:?}");
    let done: GoalStatus = next(&status, |g: &GoalStatus| g.state != GoalState::Active).await;
    assert_eq!(done.state, GoalState::Reached, "{done:?}");
    let s = h.state().await;
    assert!((s.pose.rpy_rad[0] - 0.6).abs() < 1e-6);
    assert!(
        contacts.try_recv().unwrap().is_none(),
        "a contact was reported while tilting"
    );
    assert!(!s.touched);
    h.stop().await;
}

/// Pushes `cfg` to the node as a gateway would; its answer.
async fn push_config(h: &Harness, cfg: &SensingConfig) -> Reply {
    let update = ConfigUpdate {
        version: None,
        fence: haptic_proto::msg::Fence {
            source: "gw-1".into(),
            epoch: 1,
        },
        schema: SCHEMA_VERSION,
        by: "test".into(),
        config: cfg.clone(),
        deadline: None,
    };
    h.query(keys::config(&h.robot), Some(msg::encode(&update).unwrap()))
        .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_invalid_configuration_is_refused_and_the_old_one_stays() {
    let h = Harness::start("config", |_| {}).await;
    let mut cfg = SensingConfig::default();
    cfg.recognition.release_threshold_n = 5.0; // above the contact threshold
    let r = push_config(&h, &cfg).await;
    assert!(!r.accepted);
    assert!(
        r.reason
            .unwrap()
            .contains("recognition.release_threshold_n")
    );
    let doc: msg::NodeConfigDoc = h.query(keys::config(&h.robot), None).await;
    assert_eq!(doc.config.recognition.release_threshold_n, 0.3);
    // A valid one applies, without restart.
    cfg.recognition.release_threshold_n = 0.2;
    cfg.recognition.emergency_force_n = 30.0;
    let r = push_config(&h, &cfg).await;
    assert!(r.accepted, "{r:?}");
    let doc: msg::NodeConfigDoc = h.query(keys::config(&h.robot), None).await;
    assert_eq!(doc.config.recognition.emergency_force_n, 30.0);
    // The node's safety envelope: an overload stop set beyond it (or out of
    // any range: 1e308, sent as raw JSON) is refused with the bound, and
    // the stop stays armed where it was.
    cfg.recognition.emergency_force_n = 100.0;
    let r = push_config(&h, &cfg).await;
    let why = r.reason.unwrap_or_default();
    assert!(
        !r.accepted && why.contains("envelope.max_emergency_force_n = 50"),
        "{why}"
    );
    let raw = br#"{"schema":3,"source":"gw-1","epoch":1,"by":"test","config":{"recognition":{"emergency_force_n":1e308}}}"#;
    let r: Reply = h.query(keys::config(&h.robot), Some(raw.to_vec())).await;
    let why = r.reason.unwrap_or_default();
    assert!(
        !r.accepted && why.contains("config.recognition.emergency_force_n: must be in (0, 150]"),
        "{why}"
    );
    let doc: msg::NodeConfigDoc = h.query(keys::config(&h.robot), None).await;
    assert_eq!(doc.config.recognition.emergency_force_n, 30.0);
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn losing_the_goal_source_stops_a_network_goal() {
    let h = Harness::start("deadman", |_| {}).await;
    let status = h.subscribe(keys::goal_status(&h.robot)).await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let token =
        h.ws.liveliness()
            .declare_token(keys::gateway_alive("gw-1"))
            .await
            .unwrap();
    let goal = Goal {
        schema: SCHEMA_VERSION,
        goal_id: "far".into(),
        fence: haptic_proto::msg::Fence {
            source: "gw-1".into(),
            epoch: 1,
        },
        pose: Pose {
            position_m: [-0.5, 0.4, 0.3],
            rpy_rad: [0.0; 3],
        },
        max_speed_mps: Some(0.1),
        deadline: None,
    };
    let active = send_goal(&h, &status, &goal).await;
    assert_eq!(active.state, GoalState::Active, "{active:?}");
    state_until(&states, |s| {
        s.motion == MotionState::ToGoal && s.velocity_mps[0] < -0.05
    })
    .await;
    let lost_at = std::time::Instant::now();
    token.undeclare().await.unwrap();
    let aborted: GoalStatus = next(&status, |g: &GoalStatus| g.state != GoalState::Active).await;
    let waited = lost_at.elapsed();
    assert_eq!(aborted.state, GoalState::Aborted);
    assert!(aborted.reason.unwrap().contains("source"));
    // Not before the deadman time (0.25 s): a glitch shorter than it is
    // ridden out.
    assert!(waited >= Duration::from_millis(200), "{waited:?}");
    let s = state_until(&states, |s| s.motion == MotionState::Idle).await;
    assert!(
        s.pose.position_m[0] > -0.5 + 0.05,
        "stopped short of the goal"
    );
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_session_replays_offline_to_the_same_commands() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.csv");
    let h = Harness::launch("rec", |_| {}, Some(path.clone()), Vec::new()).await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let commands = h.subscribe(keys::command(&h.robot)).await;
    tared(&states).await;
    let stroke = crate::support::node::stroke_left();
    h.touch(stroke).await;
    let live: CommandEvent = next(&commands, |_| true).await;
    assert_eq!(live.recognized.command, Command::MoveLeft);
    // Let the shell settle after the stroke, then stop (the file is flushed).
    next::<RobotState>(&states, |s| !s.touched).await;
    h.stop().await;
    // Offline: the same recognizer on the recorded file.
    let setup = NodeConfig::default().validate().unwrap();
    let file = std::io::BufReader::new(std::fs::File::open(&path).unwrap());
    let mut out = Vec::new();
    let stats = haptic_node::replay::replay(setup, file, &mut out).unwrap();
    assert!(stats.samples > 500, "{stats:?}");
    let text = String::from_utf8(out).unwrap();
    let offline: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("\"type\":\"command\""))
        .collect();
    assert_eq!(offline.len(), 1, "{offline:?}");
    assert!(offline[0].contains("\"move_left\""));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replayed_trace_plays_in_real_time_and_its_slap_stops_the_arm() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("slap.csv");
    // A trace made by the simulator: 1.5 s untouched (time for this test to
    // subscribe, even on a loaded machine), then a slap.
    let setup = NodeConfig::default().validate().unwrap();
    let scenario = haptic_core::sim::scenario::Scenario::from_toml(
        "lead_in_s = 1.5\n[[episode]]\nkind = \"slap\"\npoint_m = [0.0, 0.0, 0.107]\npeak_n = 10.0\n",
        "test",
    )
    .unwrap();
    let sim = scenario.plan(&setup).unwrap();
    let mut w =
        haptic_core::trace::TraceWriter::new(std::fs::File::create(&trace).unwrap(), 9, false)
            .unwrap();
    sim.run(|t, r| w.row(t, r).unwrap());
    w.finish().unwrap();
    let started = std::time::Instant::now();
    let h = Harness::start("replayed", |c| {
        c.node.source = haptic_core::config::SourceKind::Replay;
        c.node.replay_file = Some(trace.display().to_string());
    })
    .await;
    let emergencies = h.subscribe(keys::emergency(&h.robot)).await;
    let e: EmergencyEvent = next(&emergencies, |_| true).await;
    assert_eq!(e.cause, EmergencyCause::ForceRate, "{e:?}");
    // Played in real time: the slap at 1.5 s cannot arrive much earlier.
    assert!(
        started.elapsed() >= Duration::from_millis(1450),
        "{:?}",
        started.elapsed()
    );
    let s = h.state().await;
    assert_eq!(s.source, "replay");
    assert_eq!(
        s.emergency.map(|e| e.cause),
        Some(EmergencyCause::ForceRate)
    );
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_external_driver_feeds_the_node_over_zenoh() {
    // Silence is allowed 0.5 s here: the driver below is a test task that
    // may lag behind 1 kHz when the machine is loaded.
    let h = Harness::start("driven", |c| {
        c.node.source = haptic_core::config::SourceKind::Zenoh;
        c.node.no_data_s = 0.5;
    })
    .await;
    let commands = h.subscribe(keys::command(&h.robot)).await;
    let emergencies = h.subscribe(keys::emergency(&h.robot)).await;
    // The driver: the simulated armor's loads, published at 1 kHz, with a
    // push on the left face towards +x after 0.4 s, ramped at 4 N/s. The
    // node keeps only the latest sample, so a driver that stalls for a
    // while hands it a step; ramped at 20 N/s, a 40 ms stall of this test
    // task was a step of 0.8 N in one tick -- a force rate over 400 N/s,
    // a rightful emergency stop (seen once in CI).
    let setup = NodeConfig::default().validate().unwrap();
    let mut armor = haptic_core::sim::SimArmor::new(
        setup.solver.layout().clone(),
        setup.mass,
        haptic_core::sim::SensorErrors::default(),
        9,
    );
    let publisher =
        h.ws.declare_publisher(keys::sensors(&h.robot))
            .await
            .unwrap();
    let mut tick = tokio::time::interval(Duration::from_millis(1));
    let mut readings = vec![0.0; 9];
    let mut got = None;
    for k in 0..3000u32 {
        tick.tick().await;
        let t = f64::from(k) * 1e-3;
        let force = if t > 0.4 {
            (t - 0.4).min(1.0) * 4.0
        } else {
            0.0
        };
        let contacts = [haptic_core::sim::PointForce {
            point: haptic_core::math::Vec3::new(-0.1, 0.0, 0.05),
            force: haptic_core::math::Vec3::new(force, 0.0, 0.0),
        }];
        armor.readings(
            t,
            &contacts,
            &haptic_core::pipeline::Motion::at_rest(),
            &mut readings,
        );
        let sample = msg::SensorSample {
            schema: SCHEMA_VERSION,
            readings: readings.clone(),
            stamp_s: None,
        };
        publisher.put(msg::encode(&sample).unwrap()).await.unwrap();
        if let Ok(Some(s)) = commands.try_recv() {
            got = Some(msg::decode::<CommandEvent>(&s.payload().to_bytes()).unwrap());
            break;
        }
    }
    let c = got.expect("a command from the driven node");
    assert_eq!(c.recognized.command, Command::FollowRight);
    assert!(
        emergencies.try_recv().unwrap().is_none(),
        "no sensor fault while the driver runs"
    );
    // The driver stops: silence is a sensor fault.
    let e: EmergencyEvent = next(&emergencies, |_| true).await;
    assert_eq!(e.cause, EmergencyCause::SensorFault);
    assert!(e.detail.contains("no sensor data"), "{}", e.detail);
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_start_up_scenario_is_played_on_the_simulated_armor() {
    let tour = crate::support::root().join("scenarios/tour.toml");
    let h = Harness::start("tour", |c| {
        c.sim.startup_scenario = Some(tour.display().to_string())
    })
    .await;
    let commands = h.subscribe(keys::command(&h.robot)).await;
    // The tour's fifth touch, 5.5 s in, is a stroke to the left.
    let c: CommandEvent = next(&commands, |c: &CommandEvent| {
        c.recognized.command.class() == haptic_proto::CommandClass::Gesture
    })
    .await;
    assert_eq!(c.recognized.command, Command::MoveLeft);
    h.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_node_started_under_a_press_tares_once_it_is_released() {
    // Someone leans on the shell while the node starts: 3 N on its right
    // face from the first sample, released at 2.0 s (node time), then a
    // slap at 2.6 s.
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("lean.toml");
    std::fs::write(
        &scenario,
        "lead_in_s = 0.0\ngap_s = 0.6\n\
         [[episode]]\nkind = \"press\"\npoint_m = [0.1, 0.0, 0.05]\nforce_n = 3.0\nramp_s = 0.05\nhold_s = 1.9\n\
         [[episode]]\nkind = \"slap\"\npoint_m = [0.0, 0.0, 0.107]\npeak_n = 10.0\nduration_s = 0.012\n",
    )
    .unwrap();
    let h = Harness::start("leaned", |c| {
        c.sim.startup_scenario = Some(scenario.display().to_string())
    })
    .await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let status = h.subscribe(keys::goal_status(&h.robot)).await;
    let wrenches = h.subscribe(keys::wrench(&h.robot)).await;
    let emergencies = h.subscribe(keys::emergency(&h.robot)).await;
    let _gateway =
        h.ws.liveliness()
            .declare_token(keys::gateway_alive("gw-1"))
            .await
            .unwrap();
    let node_time = |s: &RobotState| s.loop_stats.ticks as f64 / 1000.0;
    // While it is pressed: not tared, and the state says why.
    let s = state_until(&states, |s| {
        s.tare_note
            .as_deref()
            .is_some_and(|n| n.contains("shell touched during tare"))
    })
    .await;
    assert!(!s.tared && node_time(&s) < 2.0, "{s:?}");
    let goal = |id: &str| Goal {
        schema: SCHEMA_VERSION,
        goal_id: id.into(),
        fence: haptic_proto::msg::Fence {
            source: "gw-1".into(),
            epoch: 1,
        },
        pose: Pose {
            position_m: [0.1, 0.4, 0.3],
            rpy_rad: [0.0; 3],
        },
        max_speed_mps: Some(0.1),
        deadline: None,
    };
    let early = send_goal(&h, &status, &goal("early")).await;
    assert_eq!(early.state, GoalState::Refused, "{early:?}");
    assert!(early.reason.unwrap().contains("not tared"));
    // Released at 2.0 s: tared within 1 s of it.
    let s = state_until(&states, |s| s.tared).await;
    assert!(
        (2.0..=3.0).contains(&node_time(&s)),
        "tared at {} s of node time",
        node_time(&s)
    );
    // Nothing of the press is left in the bias: the untouched shell reads
    // no force (the emergency thresholds are where they were).
    let w: msg::WrenchEvent = next(&wrenches, |_| true).await;
    let f = w.force_n.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(f < 0.3, "{f} N on the untouched shell");
    // The slap is stopped; once it is over the reset is accepted, and
    // then a goal.
    let e: EmergencyEvent = next(&emergencies, |e: &EmergencyEvent| {
        e.state == EmergencyState::Raised
    })
    .await;
    assert_eq!(e.cause, EmergencyCause::ForceRate, "{e:?}");
    let s = state_until(&states, |s| s.emergency.is_some() && !s.touched).await;
    assert!(node_time(&s) <= 3.0, "{}", node_time(&s));
    let r = h.reset().await;
    assert!(r.accepted, "{r:?}");
    let active = send_goal(&h, &status, &goal("late")).await;
    assert_eq!(active.state, GoalState::Active, "{active:?}");
    h.stop().await;
}

/// `node.tare_file`: the bias is kept once a touch confirmed the tare (not
/// before: a provisional one may hold a load), and the next start-up runs
/// on it. Sensors whose own bias is over 25 N (here: 40 N a channel)
/// stop at their first start-up (the untared backstop measures against
/// zero), and not at the next one (against the bias kept); the sensor
/// health shows the bias the stops run on before the tare.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_confirmed_bias_is_kept_across_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tare.json");
    let path = file.display().to_string();
    let setup = |c: &mut NodeConfig| {
        c.node.tare_file = Some(path.clone());
        c.sim.bias_n = 40.0;
    };
    let h = Harness::start("arm-kept", setup).await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let first = h.state().await;
    let latched = first.emergency.expect("stopped at the first start-up");
    assert!(latched.detail.contains("|F| reached"), "{}", latched.detail);
    assert!(!file.exists(), "written before a touch confirmed the tare");
    // (Reset once the tare has ended the touch the offset made.)
    tokio::time::timeout(crate::support::node::WAIT, async {
        while !h.reset().await.accepted {
            let _: RobotState = next(&states, |_| true).await;
        }
    })
    .await
    .expect("the reset is accepted once tared");
    h.touch(push(3.0, 0.2)).await;
    state_until(&states, |s| s.tared && s.tare_note.is_none()).await;
    let stopped = h.state().await;
    h.stop().await;
    let kept: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).expect("the tare file")).unwrap();
    let saved: Vec<f64> = kept["bias_force_n"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let reported = stopped.health.as_ref().unwrap().tare.bias_force_n;
    assert!(
        saved.iter().map(|x| x * x).sum::<f64>().sqrt() > 25.0,
        "{saved:?}"
    );
    for i in 0..3 {
        assert!(
            (saved[i] - reported[i]).abs() < 0.05,
            "{saved:?} vs {reported:?}"
        );
    }
    // Restarted (and held untared long enough to look): no stop, and the
    // bias the stops run on is the one kept.
    let h = Harness::launch(
        "arm-kept",
        |c| {
            setup(c);
            c.tare.startup_s = 5.0;
        },
        None,
        Vec::new(),
    )
    .await;
    let states = h.subscribe(keys::state(&h.robot)).await;
    let early = state_until(&states, |s| s.health.is_some()).await;
    assert!(!early.tared);
    assert!(early.emergency.is_none(), "{:?}", early.emergency);
    let provisional = early.health.unwrap().tare.bias_force_n;
    for i in 0..3 {
        assert!(
            (provisional[i] - saved[i]).abs() < 0.1,
            "{provisional:?} vs the kept {saved:?}"
        );
    }
    h.stop().await;
}
