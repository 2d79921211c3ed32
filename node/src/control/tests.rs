//! The node's state machine, tick by tick: the stop in every state, goals
//! and their trust, the arm's pose, the sensor health's cadence.
use super::*;
use crate::arm::SimArm;
use haptic_core::rng::Rng;
use haptic_core::sim::scenario::Touch;
use haptic_core::sim::{SensorErrors, SimArmor};
use haptic_proto::msg::MotionState;
use haptic_proto::touch::VirtualTouch;

#[test]
fn a_real_arms_poses_give_the_gravity_and_the_acceleration_in_the_armor_frame() {
    let mut config = NodeConfig::default();
    config.ros2.enabled = true;
    config.ros2.pose_topic = Some("/arm/pose".into());
    let setup = config.validate().unwrap();
    let arm = SimArm::from_config(&config.arm);
    let mut c = Control::new(config, setup, Box::new(arm), "sim");
    // Turned 90 degrees about z, accelerating at 0.5 m/s^2 along the
    // base's x, poses at 100 Hz.
    let half = std::f64::consts::FRAC_1_SQRT_2;
    for k in 0..50 {
        let t = k as f64 * 0.01;
        let pose = PoseSample {
            stamp_s: 1000.0 + t,
            position_m: [0.3 + 0.25 * t * t, 0.4, 0.3],
            orientation: [0.0, 0.0, half, half],
        };
        c.arm_pose(t, pose).unwrap();
    }
    let m = c.armor_motion();
    // The base's x is the armor's -y.
    assert!(
        (m.acceleration - Vec3::new(0.0, -0.5, 0.0)).norm() < 1e-6,
        "{}",
        m.acceleration
    );
    assert!((m.gravity - Vec3::new(0.0, 0.0, -haptic_core::math::STANDARD_GRAVITY)).norm() < 1e-9);
    // Bad numbers are refused, naming them; the last good pose stays.
    let bad = PoseSample {
        stamp_s: f64::NAN,
        position_m: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    assert!(c.arm_pose(1.0, bad).unwrap_err().contains("NaN"));
    let bad = PoseSample {
        stamp_s: 1001.0,
        position_m: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 2.0],
    };
    assert!(
        c.arm_pose(1.0, bad)
            .unwrap_err()
            .contains("unit quaternion")
    );
    assert_eq!(c.armor_motion(), m);
}

struct Rig {
    control: Control,
    armor: SimArmor,
    shell: haptic_core::shell::Shell,
    playing: Vec<(f64, Touch)>,
    k: u64,
}

impl Rig {
    fn new() -> Rig {
        let config = NodeConfig::default();
        let setup = config.validate().unwrap();
        let arm = SimArm::from_config(&config.arm);
        let armor = SimArmor::new(
            setup.solver.layout().clone(),
            setup.mass,
            SensorErrors::default(),
            3,
        );
        let shell = setup.shell.clone();
        Rig {
            control: Control::new(config, setup, Box::new(arm), "sim"),
            armor,
            shell,
            playing: Vec::new(),
            k: 0,
        }
    }

    fn t(&self) -> f64 {
        self.k as f64 * 1e-3
    }

    fn play(&mut self, touch: VirtualTouch) {
        let t = Touch::resolve(&touch, &self.shell, &mut Rng::seed(1)).unwrap();
        self.playing.push((self.t(), t));
    }

    /// One tick; returns its events.
    fn tick(&mut self) -> Vec<Event> {
        let t = self.t();
        let mut contacts = Vec::new();
        for (t0, touch) in &self.playing {
            if t - t0 <= touch.duration() {
                touch.contacts(t - t0, &self.shell, &mut contacts);
            }
        }
        let mut r = vec![0.0; 9];
        let motion = self.control.arm().state().armor_motion();
        self.armor.readings(t, &contacts, &motion, &mut r);
        let mut out = Vec::new();
        self.control.tick(t, t, Some(&r), &mut out);
        self.k += 1;
        out
    }

    fn run(&mut self, ticks: usize) -> Vec<Event> {
        (0..ticks).flat_map(|_| self.tick()).collect()
    }

    /// Runs until the start-up tare is learned (bounded).
    fn tared(&mut self) {
        for _ in 0..2000 {
            if self.control.pipeline.tare().is_ready() {
                return;
            }
            self.tick();
        }
        panic!("not tared: {}", self.control.pipeline.tare().status());
    }
}

#[test]
fn the_sensor_health_rides_in_a_state_a_second_and_on_a_change() {
    let mut rig = Rig::new();
    let mut with = Vec::new();
    for k in 0..3000 {
        let events = rig.tick();
        if events
            .iter()
            .any(|e| matches!(e, Event::State(s) if s.health.is_some()))
        {
            with.push(k);
        }
    }
    // The first state, the change from `not tared yet` (warn) to ok at
    // the tare, then a second apart.
    assert_eq!(with[0], 0, "{with:?}");
    let tared = with[1];
    assert!((250..450).contains(&tared), "{with:?}");
    for w in with[1..].windows(2) {
        assert!((990..=1020).contains(&(w[1] - w[0])), "{with:?}");
    }
}

/// A hard slap on the top of the shell (20 N, 10 ms).
/// A command's sender: gateway `source` at `epoch`.
/// A goal from `source` in its tenure `epoch`, to a place within reach.
fn goal(source: &str, epoch: u64) -> Goal {
    Goal {
        schema: SCHEMA_VERSION,
        goal_id: format!("{source}-{epoch}"),
        fence: fence(source, epoch),
        pose: haptic_proto::msg::Pose {
            position_m: [0.2, 0.4, 0.3],
            rpy_rad: [0.0; 3],
        },
        max_speed_mps: None,
        deadline: None,
    }
}

fn fence(source: &str, epoch: u64) -> haptic_proto::msg::Fence {
    haptic_proto::msg::Fence {
        source: source.into(),
        epoch,
    }
}

/// A reset request from `fence`.
fn reset_from(fence: haptic_proto::msg::Fence) -> ResetRequest {
    ResetRequest {
        schema: SCHEMA_VERSION,
        fence,
        by: "t".into(),
        reason: "r".into(),
        deadline: None,
    }
}

fn hard_slap() -> VirtualTouch {
    VirtualTouch::Slap(haptic_proto::touch::Slap {
        point_m: [0.0, 0.0, 0.107],
        direction: None,
        peak_n: 20.0,
        duration_s: 0.010,
    })
}

/// The node in every state it can be in when a slap comes: the arm is
/// halted and the stop latched within 2 ticks of the slap's first
/// non-zero sample, whatever the node was doing. The arm's pose not
/// known yet, the tare not learned (a hand on the shell), a
/// configuration just pushed (the bias kept, or new sensors), following
/// a push, driving a goal, just reset, or a sensor fault (then the
/// fault has stopped it already, and it stays stopped).
#[test]
fn the_node_stops_within_2_ticks_in_every_state() {
    type Setup = fn(&mut Rig);
    let cases: [(&str, Setup); 9] = [
        ("untared, a hand on the shell", |rig| {
            rig.play(VirtualTouch::Press(haptic_proto::touch::Press {
                point_m: [0.06, 0.02, 0.107],
                direction: None,
                force_n: 5.0,
                ramp_s: 0.02,
                hold_s: 10.0,
                palm_radius_m: 0.0,
                palm_points: haptic_proto::schema::Count(5),
            }));
            rig.run(300);
            assert!(!rig.control.pipeline.tare().is_ready());
        }),
        ("the arm's pose not known yet", |rig| {
            let mut config = NodeConfig::default();
            config.ros2.enabled = true;
            config.ros2.pose_topic = Some("/arm/pose".into());
            config.ros2.pose_timeout_s = 10.0;
            let setup = config.validate().unwrap();
            let arm = SimArm::from_config(&config.arm);
            rig.control = Control::new(config, setup, Box::new(arm), "sim");
            rig.run(100);
        }),
        ("tared, idle", |rig| rig.tared()),
        ("following a push", |rig| {
            rig.tared();
            rig.play(push(3.0));
            rig.run(400);
            assert!(rig.control.following.is_some());
        }),
        ("driving a goal", |rig| {
            rig.tared();
            rig.control.gateway("gw", true);
            let mut out = Vec::new();
            let goal = Goal {
                schema: SCHEMA_VERSION,
                goal_id: "g".into(),
                fence: fence("gw", 1),
                pose: haptic_proto::msg::Pose {
                    position_m: [0.1, 0.4, 0.3],
                    rpy_rad: [0.0; 3],
                },
                max_speed_mps: None,
                deadline: None,
            };
            let stamp = rig.t();
            rig.control.goal(stamp, goal, None, &mut out);
            rig.run(100);
            assert!(rig.control.goals.active.is_some());
        }),
        ("a configuration just pushed, the bias kept", |rig| {
            rig.tared();
            let mut sensing = rig.control.config().sensing();
            sensing.recognition.contact_threshold_n = 0.6;
            let stamp = rig.t();
            assert!(
                rig.control
                    .configure(sensing, Some(2), stamp, None)
                    .accepted
            );
        }),
        ("new sensors just pushed", |rig| {
            rig.tared();
            rig.control.config.envelope.armor_and_sensors_from_network = true;
            let mut sensing = rig.control.config().sensing();
            sensing.sensors.noise_n = 0.03;
            let stamp = rig.t();
            assert!(
                rig.control
                    .configure(sensing, Some(2), stamp, None)
                    .accepted
            );
            assert!(!rig.control.pipeline.tare().is_ready());
        }),
        ("just reset", |rig| {
            rig.tared();
            rig.play(hard_slap());
            rig.run(100);
            let mut out = Vec::new();
            let req = reset_from(fence("t", 1));
            let stamp = rig.t();
            assert!(rig.control.reset(stamp, &req, None, &mut out).accepted);
        }),
        ("the sensor reports a fault", |rig| {
            rig.tared();
            rig.control.report_sensor(Some("0x80020000: error"));
            rig.run(5);
            assert!(rig.control.latched().is_some());
        }),
    ];
    for (name, setup) in cases {
        let mut rig = Rig::new();
        setup(&mut rig);
        rig.play(hard_slap());
        // The slap's first tick is its onset (zero force).
        rig.tick();
        let mut stopped_at = None;
        for k in 1..=2 {
            rig.tick();
            let latched = rig.control.latched().is_some();
            let s = rig.control.arm().state();
            if latched && s.motion == MotionState::Halted && s.velocity == Vec3::zeros() {
                stopped_at = Some(k);
                break;
            }
        }
        let k = stopped_at.unwrap_or_else(|| panic!("{name}: not stopped within 2 ticks"));
        eprintln!("{name}: stopped {k} tick(s) into the slap");
    }
}

fn push(hold_s: f64) -> VirtualTouch {
    VirtualTouch::Press(haptic_proto::touch::Press {
        point_m: [0.1, 0.0, 0.05],
        direction: Some([-1.0, 0.0, 0.0]),
        force_n: 6.0,
        ramp_s: 0.1,
        hold_s,
        palm_radius_m: 0.0,
        palm_points: haptic_proto::schema::Count(5),
    })
}

#[test]
fn an_emergency_halts_the_arm_in_the_tick_that_detects_it() {
    let mut rig = Rig::new();
    rig.tared();
    rig.play(push(2.0));
    rig.run(400);
    assert!(rig.control.arm().state().velocity.x < -0.05, "following");
    rig.play(VirtualTouch::Slap(haptic_proto::touch::Slap {
        point_m: [0.0, 0.0, 0.107],
        direction: None,
        peak_n: 8.0,
        duration_s: 0.012,
    }));
    let mut ticks = 0;
    loop {
        let events = rig.tick();
        ticks += 1;
        if events.iter().any(|e| matches!(e, Event::Emergency(_))) {
            let s = rig.control.arm().state();
            assert_eq!(s.motion, MotionState::Halted);
            assert_eq!(s.velocity, Vec3::zeros());
            break;
        }
        assert!(ticks < 10, "no emergency within 10 ticks");
    }
    // The slap's first tick is its onset (zero force): detected at most
    // 3 ms after it.
    assert!(
        ticks - 1 <= 3,
        "detected {} ms after the slap's onset",
        ticks - 1
    );
    // A goal is refused while latched.
    let mut out = Vec::new();
    rig.control.gateway("x", true);
    rig.control.goal(
        0.0,
        Goal {
            schema: SCHEMA_VERSION,
            goal_id: "g".into(),
            fence: fence("x", 1),
            pose: rig.control.arm().state().pose(),
            max_speed_mps: None,
            deadline: None,
        },
        None,
        &mut out,
    );
    assert!(matches!(&out[0], Event::GoalStatus(g) if g.state == GoalState::Refused));
}

#[test]
fn goals_are_obeyed_only_from_a_trusted_online_gateway_not_fenced_off() {
    let mut rig = Rig::new();
    rig.tared();
    let answer = |rig: &mut Rig, source: &str, epoch: u64, expires_s: Option<f64>| {
        let mut out = Vec::new();
        rig.control
            .goal(100.0, goal(source, epoch), expires_s, &mut out);
        out.iter()
            .find_map(|e| match e {
                Event::GoalStatus(g) if g.source == source => {
                    Some((g.state, g.reason.clone().unwrap_or_default()))
                }
                _ => None,
            })
            .unwrap_or_else(|| panic!("{out:?}"))
    };
    // Any gateway, but only one whose liveliness is seen.
    let (state, why) = answer(&mut rig, "gw-a", 10, None);
    assert_eq!(state, GoalState::Refused);
    assert!(why.contains("not online"), "{why}");
    rig.control.gateway("gw-a", true);
    assert_eq!(answer(&mut rig, "gw-a", 10, None).0, GoalState::Active);
    // With a list: only those.
    rig.control.config.node.gateways = vec!["gw-a".into(), "gw-b".into()];
    rig.control.gateway("gw-b", true);
    let (state, why) = answer(&mut rig, "intruder", 99, None);
    assert_eq!(state, GoalState::Refused);
    assert!(why.contains("not one of this node's gateways"), "{why}");
    // The fence: gw-a holds epoch 10; gw-b cannot claim it, and takes over
    // with a higher one; gw-a's late goal is refused, naming both epochs.
    let (state, why) = answer(&mut rig, "gw-b", 10, None);
    assert_eq!(state, GoalState::Refused);
    assert!(why.contains("which `gw-a` holds"), "{why}");
    assert_eq!(answer(&mut rig, "gw-b", 20, None).0, GoalState::Active);
    let (state, why) = answer(&mut rig, "gw-a", 10, None);
    assert_eq!(state, GoalState::Refused);
    assert!(
        why.contains("gateway `gw-a` sent epoch 10, below epoch 20 of `gw-b`"),
        "{why}"
    );
    assert_eq!(
        rig.control.state(100.0).commanded_by,
        Some(fence("gw-b", 20))
    );
    // gw-b gone: what it held is forgotten, gw-a may lead again.
    rig.control.gateway("gw-b", false);
    assert_eq!(answer(&mut rig, "gw-a", 10, None).0, GoalState::Active);
    // A heartbeat raises the fence before any command: gw-b back with a
    // new tenure.
    rig.control.gateway("gw-b", true);
    rig.control.heartbeat("gw-b", Some(30), 100.0);
    let (state, why) = answer(&mut rig, "gw-a", 10, None);
    assert_eq!(state, GoalState::Refused);
    assert!(why.contains("below epoch 30 of `gw-b`"), "{why}");
    // A goal arriving past its deadline is refused, not started late.
    let (state, why) = answer(&mut rig, "gw-b", 30, Some(99.0));
    assert_eq!(state, GoalState::Refused);
    assert!(why.contains("expired"), "{why}");
}

#[test]
fn a_goal_stops_when_its_gateway_steps_down_or_another_leads() {
    for (by, epoch, why) in [
        (
            "gw-a",
            None,
            "its gateway `gw-a` stepped down (a standby now)",
        ),
        (
            "gw-a",
            Some(11),
            "gateway `gw-a` leads with epoch 11, above the goal's 10",
        ),
        (
            "gw-b",
            Some(20),
            "gateway `gw-b` leads with epoch 20, above the goal's 10",
        ),
    ] {
        let mut rig = Rig::new();
        rig.tared();
        rig.control.gateway("gw-a", true);
        rig.control.gateway("gw-b", true);
        let mut out = Vec::new();
        rig.control.goal(rig.t(), goal("gw-a", 10), None, &mut out);
        assert!(rig.control.goals.active.is_some(), "{out:?}");
        // Its gateway still holding its epoch: it goes on.
        rig.control.heartbeat("gw-a", Some(10), rig.t());
        rig.control.heartbeat("gw-b", None, rig.t());
        rig.run(5);
        assert!(rig.control.goals.active.is_some());
        if epoch.is_none() {
            // A standby's heartbeat right after the goal (sent before
            // it, still on its way): not counted.
            rig.control.heartbeat(by, epoch, rig.t());
            rig.run(2);
            assert!(
                rig.control.goals.active.is_some(),
                "{by} said {epoch:?} too early"
            );
            rig.run(60);
            rig.control.heartbeat("gw-a", Some(10), rig.t());
        }
        rig.control.heartbeat(by, epoch, rig.t());
        let out = rig.run(2);
        let stopped = out.iter().find_map(|e| match e {
            Event::GoalStatus(g) if g.state == GoalState::Aborted => g.reason.clone(),
            _ => None,
        });
        assert!(
            stopped.as_deref().is_some_and(|r| r.contains(why)),
            "{by} said {epoch:?}: {stopped:?}"
        );
        let motion = rig.control.arm().state().motion;
        assert_ne!(
            motion,
            haptic_proto::msg::MotionState::ToGoal,
            "{by} said {epoch:?}"
        );
    }
}

#[test]
fn resets_touches_and_configurations_are_fenced_too() {
    let mut rig = Rig::new();
    rig.tared();
    rig.control.heartbeat("gw-b", Some(20), 100.0);
    let why = rig.control.admit(&fence("gw-a", 10), 100.0).unwrap_err();
    assert!(why.contains("below epoch 20 of `gw-b`"), "{why}");
    let mut out = Vec::new();
    let req = reset_from(fence("gw-a", 10));
    let r = rig.control.reset(100.0, &req, None, &mut out);
    assert!(!r.accepted && r.reason.unwrap().contains("fenced"));
    assert!(rig.control.admit(&fence("gw-b", 20), 100.0).is_ok());
}

#[test]
fn the_armor_and_sensors_are_the_files_own_unless_the_envelope_says_otherwise() {
    let mut rig = Rig::new();
    rig.run(50);
    let mut sensing = rig.control.config().sensing();
    sensing.sensors.three_axis[0].rotation_rpy_rad = [0.0, 0.0, std::f64::consts::PI];
    let r = rig.control.configure(sensing.clone(), None, 0.0, None);
    let why = r.reason.unwrap_or_default();
    assert!(
        !r.accepted && why.contains("armor_and_sensors_from_network"),
        "{why}"
    );
    rig.control.config.envelope.armor_and_sensors_from_network = true;
    let r = rig.control.configure(sensing, None, 0.0, None);
    assert!(r.accepted, "{r:?}");
}

#[test]
fn a_pushed_configuration_keeps_the_nodes_calibration_and_its_tare_keys() {
    let mut rig = Rig::new();
    let gains = vec![haptic_core::math::Mat3::identity() * 1.1; 3];
    rig.control.calibration = Some(Calibration { gains });
    rig.tared();
    let readings = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0];
    let mut sensing = rig.control.config().sensing();
    sensing.recognition.emergency_force_n = 30.0;
    sensing.tare.rezero_max_n = 0.05;
    let r = rig.control.configure(sensing, None, 0.0, None);
    assert!(r.accepted, "{r:?}");
    // Calibrated: three loads of 1 N read as 3.3 N.
    let f = rig.control.pipeline().solver().wrench(&readings).force.z;
    assert!((f + 3.3).abs() < 1e-9, "{f}");
    // The bias carried over, the new tare keys with it.
    assert!(rig.control.pipeline().tare().is_ready());
    assert_eq!(rig.control.pipeline().tare().params().rezero_max_n, 0.05);
}

#[test]
fn a_silent_sensor_whose_samples_were_refused_says_why_it_stops() {
    let mut rig = Rig::new();
    rig.run(200);
    let t = rig.t();
    rig.control
        .sample_refused(t, "a sample of 3 readings, the layout has 9".into());
    let mut out = Vec::new();
    for k in 0..100 {
        rig.control.tick(t + k as f64 * 1e-3, 0.0, None, &mut out);
    }
    let detail = out
        .iter()
        .find_map(|e| match e {
            Event::Emergency(e) => Some(e.detail.clone()),
            _ => None,
        })
        .expect("a stop");
    assert!(
        detail.contains("no sensor data") && detail.contains("were refused (a sample of 3"),
        "{detail}"
    );
}

#[test]
fn a_sensor_fault_is_an_emergency_with_its_cause() {
    let mut rig = Rig::new();
    rig.run(200);
    let mut out = Vec::new();
    let bad = [0.0, 0.0, -1.0, 0.0, f64::NAN, -1.0, 0.0, 0.0, -1.0];
    rig.control.tick(rig.t(), 0.0, Some(&bad), &mut out);
    let e = out
        .iter()
        .find_map(|e| match e {
            Event::Emergency(e) => Some(e.clone()),
            _ => None,
        })
        .expect("an emergency");
    assert_eq!(e.cause, EmergencyCause::SensorFault);
    assert!(e.detail.contains("channel 5"), "{}", e.detail);
    assert_eq!(rig.control.arm().state().motion, MotionState::Halted);
    // Silence is a fault too, and blocks the reset while it lasts.
    let mut out = Vec::new();
    for k in 0..100 {
        rig.control
            .tick(rig.t() + k as f64 * 1e-3, 0.0, None, &mut out);
    }
    let req = reset_from(fence("t", 1));
    let r = rig.control.reset(0.0, &req, None, &mut out);
    let why = r.reason.unwrap();
    assert!(
        !r.accepted && why.contains("fault persists: no sensor data"),
        "{why}"
    );
    // So is a frozen sensor, whose samples keep coming.
    let t0 = rig.t() + 0.2;
    let mut frozen = vec![0.0; 9];
    let motion = rig.control.arm().state().armor_motion();
    rig.armor.readings(t0, &[], &motion, &mut frozen);
    for k in 0..300 {
        rig.control
            .tick(t0 + k as f64 * 1e-3, 0.0, Some(&frozen), &mut out);
    }
    let r = rig.control.reset(0.0, &req, None, &mut out);
    let why = r.reason.unwrap();
    assert!(!r.accepted && why.contains("frozen"), "{why}");
}

#[test]
fn a_reset_past_its_deadline_is_refused_and_the_stop_stays_latched() {
    let mut rig = Rig::new();
    rig.tared();
    rig.play(VirtualTouch::Slap(haptic_proto::touch::Slap {
        point_m: [0.0, 0.0, 0.107],
        direction: None,
        peak_n: 10.0,
        duration_s: 0.012,
    }));
    rig.run(200);
    assert!(rig.control.latched().is_some());
    let req = reset_from(fence("t", 1));
    let mut out = Vec::new();
    // The tick's wall clock is past the request's expiry: refused.
    let r = rig.control.reset(100.5, &req, Some(100.0), &mut out);
    assert!(!r.accepted);
    assert!(r.reason.unwrap().contains("expired"), "refused as expired");
    assert!(rig.control.latched().is_some() && out.is_empty());
    // In time, it clears.
    let r = rig.control.reset(99.5, &req, Some(100.0), &mut out);
    assert!(r.accepted, "{r:?}");
    assert!(rig.control.latched().is_none());
    // A configuration past its deadline changes nothing either.
    let mut sensing = rig.control.config().sensing();
    sensing.recognition.emergency_force_n = 30.0;
    let r = rig.control.configure(sensing, None, 100.5, Some(100.0));
    assert!(!r.accepted);
    assert_eq!(rig.control.config().recognition.emergency_force_n, 25.0);
}

#[test]
fn following_stops_promptly_on_release() {
    let mut rig = Rig::new();
    rig.tared();
    rig.play(push(0.5));
    let events = rig.run(2000);
    // The arm follows, then the touch ends; within 0.3 s of the end
    // (deceleration at 1 m/s^2 from at most 0.1 m/s) it is still.
    let ended = events
        .iter()
        .rposition(|e| matches!(e, Event::Contact(c) if c.contact.phase == ContactPhase::End))
        .expect("the touch ended");
    let followed = events[..ended]
        .iter()
        .any(|e| matches!(e, Event::State(s) if s.motion == MotionState::Following));
    assert!(followed);
    let idle_after = events[ended..]
        .iter()
        .filter_map(|e| match e {
            Event::State(s) => Some(s),
            _ => None,
        })
        .take(15)
        .any(|s| s.motion == MotionState::Idle);
    assert!(
        idle_after,
        "not stopped within 15 state periods of the release"
    );
    assert_eq!(rig.control.arm().state().motion, MotionState::Idle);
    assert_eq!(rig.control.arm().state().velocity, Vec3::zeros());
}

/// No jump after guiding: a goal sent when a person's push ends starts
/// from where the arm is and how fast it moves (still braking, or standing
/// still), never from a stale target. Tick by tick, across following,
/// the stop and the goal, the arm's position moves at most its speed limit
/// and its velocity changes at most its acceleration limit; a goal sent
/// once the arm stands starts at zero velocity.
#[test]
fn the_commanded_position_is_continuous_from_following_to_a_goal() {
    for goal_when_idle in [false, true] {
        let mut rig = Rig::new();
        rig.tared();
        rig.control.gateway("gw", true);
        let limits = NodeConfig::default().arm;
        let dt = 1e-3;
        rig.play(push(0.4));
        let mut path = vec![rig.control.arm().state()];
        let (mut followed, mut sent, mut goal_start) = (false, false, None);
        for _ in 0..4000 {
            let events = rig.tick();
            let arm = rig.control.arm().state();
            followed |= arm.motion == MotionState::Following;
            let released = events
                .iter()
                .any(|e| matches!(e, Event::Contact(c) if c.contact.phase == ContactPhase::End));
            let ready = if goal_when_idle {
                followed && arm.motion == MotionState::Idle
            } else {
                released
            };
            if ready && !sent {
                let mut out = Vec::new();
                rig.control.goal(rig.t(), goal("gw", 1), None, &mut out);
                assert!(
                    out.iter()
                        .any(|e| matches!(e, Event::GoalStatus(g) if g.state == GoalState::Active)),
                    "{out:?}"
                );
                sent = true;
                goal_start = Some((path.len(), arm.velocity));
            }
            path.push(arm);
        }
        assert!(followed && sent, "the push was followed and the goal sent");
        let (at, v0) = goal_start.unwrap();
        if goal_when_idle {
            assert_eq!(v0, Vec3::zeros(), "a goal after the stop starts from rest");
        } else {
            assert!(v0.norm() > 0.0, "the goal came while the arm still braked");
        }
        for (k, w) in path.windows(2).enumerate() {
            let step = (w[1].position - w[0].position).norm();
            let dv = (w[1].velocity - w[0].velocity).norm();
            assert!(
                step <= limits.max_speed_mps * dt + 1e-9,
                "tick {k}: the arm jumped {step} m (goal sent at tick {at})"
            );
            assert!(
                dv <= limits.max_accel_mps2 * dt * 3f64.sqrt() + 1e-9,
                "tick {k}: the velocity jumped {dv} m/s (goal sent at tick {at})"
            );
        }
        let moving_to_goal = path[at..].iter().any(|a| a.motion == MotionState::ToGoal);
        assert!(moving_to_goal, "the goal moved the arm");
    }
}
