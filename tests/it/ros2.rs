//! haptic's ROS 2 messages against an independent implementation: Python's
//! `rosbags` computes the RIHS01 hash of every type from the repository's
//! `.msg` files (and, for the standard types, from its own copy of ROS 2
//! Jazzy's definitions) and decodes the CDR haptic writes for each.

use crate::support::procs::run_to_end;
use haptic_proto::msg::{
    CommandEvent, ContactEvent, ContactInfo, EmergencyEvent, EmergencyState, Header, Recognized,
};
use haptic_proto::ros2;
use haptic_proto::{Command, ContactFlag, ContactPhase, EmergencyCause};
use serde_json::{Value, json};
use std::time::Duration;

/// The diagnostics statuses of robot-1 on the default armor.
const STATUS_NAMES: [&str; 5] = [
    "haptic_node: robot-1 tare",
    "haptic_node: robot-1 sensing",
    "haptic_node: robot-1 sensor 1",
    "haptic_node: robot-1 sensor 2",
    "haptic_node: robot-1 sensor 3",
];

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rosbags_computes_the_same_hashes_and_reads_every_message() {
    let stroke = CommandEvent {
        header: Header::new("robot-1", 7, 1_797_000_000.25),
        recognized: Recognized {
            command: Command::MoveLeft,
            cause: None,
            force_norm_n: 2.5,
            force_rate_n_per_s: 12.0,
            direction: None,
            speed_mps: None,
            start_m: Some([0.01, 0.0, 0.107]),
            stroke_length_m: Some(0.05),
            gesture: None,
            area_margin_m: None,
            area_margin_sigma_m: None,
        },
    };
    let stop = CommandEvent {
        header: Header::new("robot-1", 8, 1_797_000_001.0),
        recognized: Recognized {
            command: Command::EmergencyStop,
            cause: Some(EmergencyCause::ForceRate),
            force_norm_n: 9.0,
            force_rate_n_per_s: 750.0,
            direction: Some([-1.0, 0.0, 0.0]),
            speed_mps: Some(0.1),
            start_m: None,
            stroke_length_m: None,
            gesture: None,
            area_margin_m: None,
            area_margin_sigma_m: None,
        },
    };
    let contact = ContactEvent {
        header: Header::new("robot-1", 3, 1_797_000_000.5),
        contact: ContactInfo {
            phase: ContactPhase::Update,
            position_m: Some([0.01, -0.02, 0.107]),
            sigma_m: Some([0.001, 0.002, 0.0]),
            force_n: [0.1, 0.0, -2.5],
            force_norm_n: 2.502,
            face: Some("top".into()),
            flags: vec![ContactFlag::OffShell, ContactFlag::Weak],
            follow_speed_mps: None,
        },
    };
    let emergency = EmergencyEvent {
        header: Header::new("robot-1", 1, 1_797_000_001.0),
        state: EmergencyState::Cleared,
        cause: EmergencyCause::SensorFault,
        detail: "sensor 2 silent".into(),
        reset_by: Some("alice".into()),
        reset_reason: Some("cable checked".into()),
    };
    let frame = "haptic_armor";
    let health = crate::support::simulated_health(Some(3));
    let diagnostics = ros2::diagnostics(&health, "haptic_node", "robot-1");
    let messages = [
        (
            "geometry_msgs/msg/WrenchStamped",
            ros2::wrench_stamped(1.5, frame, [1.0, 2.0, 3.0], [0.1, 0.2, 0.3]),
        ),
        (
            "geometry_msgs/msg/PointStamped",
            ros2::point_stamped(1.5, frame, [0.01, -0.02, 0.107]),
        ),
        (
            "geometry_msgs/msg/TwistStamped",
            ros2::twist_stamped(1.5, frame, [-0.1, 0.0, 0.0], [0.0; 3]),
        ),
        ("std_msgs/msg/Bool", ros2::bool_msg(true)),
        (
            "geometry_msgs/msg/PoseStamped",
            ros2::PoseStamped {
                stamp_s: 2.0,
                frame_id: "base_link".into(),
                position_m: [0.3, 0.4, 0.3],
                orientation: [
                    0.0,
                    0.0,
                    std::f64::consts::FRAC_1_SQRT_2,
                    std::f64::consts::FRAC_1_SQRT_2,
                ],
            }
            .encode(),
        ),
        ("haptic_msgs/msg/Command", ros2::command(&stroke, frame)),
        ("haptic_msgs/msg/Command", ros2::command(&stop, frame)),
        (
            "haptic_msgs/msg/ContactEvent",
            ros2::contact_event(&contact, frame),
        ),
        (
            "haptic_msgs/msg/Emergency",
            ros2::emergency(&emergency, frame),
        ),
        (
            "haptic_msgs/msg/Readings",
            ros2::readings(
                1.5,
                frame,
                false,
                &[0.1, 0.2, -1.0, 0.0, 0.0, -1.1, 0.3, 0.0, -0.9],
            ),
        ),
        (
            "diagnostic_msgs/msg/DiagnosticArray",
            ros2::diagnostic_array(1.5, "", &diagnostics),
        ),
    ];
    let hashes: serde_json::Map<String, Value> = ros2::SOURCES
        .iter()
        .map(|(t, _)| (t.to_string(), json!(ros2::type_hash(t))))
        .collect();
    let request = json!({
        "root": crate::support::root(),
        "hashes": hashes,
        "messages": messages.iter().map(|(t, b)| json!({"type": t, "hex": hex(b)})).collect::<Vec<_>>(),
    });
    let script = crate::support::root().join("tests/python/ros2_oracle.py");
    let python = crate::support::python();
    let run = tokio::task::spawn_blocking(move || {
        use std::io::Write;
        let mut child = std::process::Command::new(python)
            .arg(script)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(request.to_string().as_bytes())
            .unwrap();
        child.wait_with_output().unwrap()
    });
    let out = tokio::time::timeout(Duration::from_secs(60), run)
        .await
        .expect("the rosbags oracle did not finish")
        .unwrap();
    assert!(
        out.status.success(),
        "rosbags: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();

    // The hashes: rosbags from the same files, and from its own Jazzy
    // definitions for the standard types.
    assert_eq!(
        v["types"].as_array().unwrap().len(),
        ros2::SOURCES.len(),
        "rosbags read every .msg file: {}",
        v["types"]
    );
    for (t, h) in &hashes {
        assert_eq!(&v["hashes"][t]["files"], h, "{t}");
        let jazzy = &v["hashes"][t]["jazzy"];
        if t.starts_with("haptic_msgs/") {
            assert!(jazzy.is_null());
        } else {
            assert_eq!(
                jazzy, h,
                "{t}: the copy in ros2/standard/ differs from ROS 2's"
            );
        }
    }

    // Every message as rosbags reads it.
    let d = v["decoded"].as_array().unwrap();
    assert_eq!(d.len(), messages.len());
    assert_eq!(
        d[0]["header"]["stamp"],
        json!({"sec": 1, "nanosec": 500_000_000})
    );
    assert_eq!(d[0]["header"]["frame_id"], frame);
    assert_eq!(
        d[0]["wrench"]["force"],
        json!({"x": 1.0, "y": 2.0, "z": 3.0})
    );
    assert_eq!(d[0]["wrench"]["torque"]["z"], 0.3);
    assert_eq!(d[1]["point"], json!({"x": 0.01, "y": -0.02, "z": 0.107}));
    assert_eq!(d[2]["twist"]["linear"]["x"], -0.1);
    assert_eq!(d[3]["data"], true);
    assert_eq!(
        d[4]["pose"]["orientation"]["w"],
        std::f64::consts::FRAC_1_SQRT_2
    );
    assert_eq!(d[4]["header"]["frame_id"], "base_link");
    let c = &d[5];
    assert_eq!(c["seq"], 7);
    assert_eq!(
        c["header"]["stamp"],
        json!({"sec": 1_797_000_000, "nanosec": 250_000_000})
    );
    assert_eq!(
        (c["command"].as_str(), c["cause"].as_str()),
        (Some("move_left"), Some(""))
    );
    assert_eq!(
        (c["has_start"].as_bool(), c["start"]["z"].as_f64()),
        (Some(true), Some(0.107))
    );
    assert_eq!(
        (c["stroke_length_m"].as_f64(), &c["speed_mps"]),
        (Some(0.05), &json!("NaN"))
    );
    let s = &d[6];
    assert_eq!(
        (s["command"].as_str(), s["cause"].as_str()),
        (Some("emergency_stop"), Some("force_rate"))
    );
    assert_eq!(s["direction"], json!({"x": -1.0, "y": 0.0, "z": 0.0}));
    assert_eq!(
        (s["has_start"].as_bool(), &s["stroke_length_m"]),
        (Some(false), &json!("NaN"))
    );
    let k = &d[7];
    assert_eq!(
        (k["phase"].as_str(), k["located"].as_bool()),
        (Some("update"), Some(true))
    );
    assert_eq!(k["sigma"], json!({"x": 0.001, "y": 0.002, "z": 0.0}));
    assert_eq!(k["flags"], json!(["off_shell", "weak"]));
    assert_eq!(
        (k["face"].as_str(), &k["follow_speed_mps"]),
        (Some("top"), &json!("NaN"))
    );
    let e = &d[8];
    assert_eq!(
        [&e["state"], &e["cause"], &e["reset_by"], &e["reset_reason"]],
        [
            &json!("cleared"),
            &json!("sensor_fault"),
            &json!("alice"),
            &json!("cable checked")
        ]
    );
    let r = &d[9];
    assert_eq!(r["six_axis"], false);
    assert_eq!(
        r["values"],
        json!([0.1, 0.2, -1.0, 0.0, 0.0, -1.1, 0.3, 0.0, -0.9])
    );
    // The sensor health: the tare, the sensing, one status per sensor,
    // levels as ROS's bytes, figures as key-values.
    let status = d[10]["status"].as_array().unwrap();
    let names: Vec<&str> = status.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names, STATUS_NAMES);
    assert!(status.iter().all(|s| s["level"] == 0), "{status:?}");
    let value = |s: &Value, key: &str| {
        s["values"]
            .as_array()
            .unwrap()
            .iter()
            .find(|kv| kv["key"] == key)
            .map(|kv| kv["value"].as_str().unwrap().to_owned())
    };
    assert_eq!(value(&status[0], "tared").as_deref(), Some("true"));
    assert_eq!(value(&status[0], "records lost").as_deref(), Some("3"));
    let noise: f64 = value(&status[2], "fx noise (N)").unwrap().parse().unwrap();
    assert!(
        (noise / 0.02 - 1.0).abs() < 0.2,
        "the simulated 0.02 N: {noise}"
    );
    assert_eq!(status[3]["hardware_id"], "robot-1/sensor 2");
}

/// A node with `[ros2]` on, seen by zenoh-ros2-sdk (an independent
/// rmw_zenoh implementation, with the definitions in `ros2/standard/`):
/// its wrench decodes, its sensor health comes on `/diagnostics`, the ROS
/// graph lists the node and its publishers, a push gives MoveIt Servo
/// twists along the push and a zero on release, and a late subscriber gets
/// the latched emergency state.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ros_workstation_sees_the_node_and_a_push_drives_moveit_servo() {
    use crate::support::node::{Harness, slap, state_until};
    use crate::support::procs::Proc;
    use haptic_proto::ros2::rmw;
    use haptic_proto::touch::VirtualTouch;
    let h = Harness::launch("robot-1", |c| c.ros2.enabled = true, None, Vec::new()).await;
    let endpoint = h.locators[0].clone();
    let root = crate::support::root();
    let script = root.join("tests/python/ros2_workstation.py");
    let mut live = Proc::spawn_path(
        "ROS 2 workstation",
        &crate::support::python(),
        &[
            script.display().to_string(),
            "live".into(),
            endpoint.clone(),
            "/haptic/robot_1".into(),
            "/servo_node/delta_twist_cmds".into(),
            root.join("ros2/standard").display().to_string(),
        ],
    );
    let ready = live
        .wait_line(Duration::from_secs(40), |l| l.starts_with("{\"ready\""))
        .await;
    let ready: Value = serde_json::from_str(&ready).unwrap();
    let r = &ready["ready"];
    eprintln!("ROS 2 workstation: {r}");
    assert_eq!(r["frame_id"], "haptic_armor");
    assert!(
        r["stamp_sec"].as_i64().unwrap() > 1_700_000_000,
        "wall-clock stamps"
    );
    let tokens: Vec<&str> = r["tokens"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    let wrench_hash = ros2::type_hash("geometry_msgs/msg/WrenchStamped");
    assert!(
        tokens
            .iter()
            .any(|t| t.contains("/NN/%/%haptic%robot_1/haptic_node")),
        "{tokens:?}"
    );
    for (topic, ty) in [
        (
            "%haptic%robot_1%wrench",
            "geometry_msgs::msg::dds_::WrenchStamped_",
        ),
        (
            "%haptic%robot_1%contact",
            "geometry_msgs::msg::dds_::PointStamped_",
        ),
        (
            "%haptic%robot_1%contact",
            "geometry_msgs::msg::dds_::PointStamped_",
        ),
        (
            "%haptic%robot_1%command",
            "haptic_msgs::msg::dds_::Command_",
        ),
        (
            "%haptic%robot_1%contact_event",
            "haptic_msgs::msg::dds_::ContactEvent_",
        ),
        (
            "%haptic%robot_1%emergency",
            "haptic_msgs::msg::dds_::Emergency_",
        ),
        (
            "%haptic%robot_1%contact_event",
            "haptic_msgs::msg::dds_::ContactEvent_",
        ),
        (
            "%haptic%robot_1%emergency",
            "haptic_msgs::msg::dds_::Emergency_",
        ),
        (
            "%haptic%robot_1%emergency_stop",
            "std_msgs::msg::dds_::Bool_",
        ),
        (
            "%servo_node%delta_twist_cmds",
            "geometry_msgs::msg::dds_::TwistStamped_",
        ),
        (
            "%diagnostics",
            "diagnostic_msgs::msg::dds_::DiagnosticArray_",
        ),
    ] {
        assert!(
            tokens
                .iter()
                .any(|t| t.contains("/MP/") && t.contains(&format!("/haptic_node/{topic}/{ty}/"))),
            "no publisher token for {topic}: {tokens:?}"
        );
    }
    assert!(tokens.iter().any(|t| t.contains(&wrench_hash)));
    // The sensor health, as ROS's diagnostics: the tare, the sensing, and
    // one status per sensor with its channels' measured noise.
    let d = r["diagnostics"].as_array().unwrap();
    let names: Vec<&str> = d.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names, STATUS_NAMES, "{d:?}");
    assert_eq!(d[0]["values"]["tared"], "true", "{d:?}");
    assert_eq!(d[0]["level"], 0, "{d:?}");
    let noise: f64 = d[2]["values"]["fz noise (N)"]
        .as_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        noise > 0.01 && noise < 0.03,
        "the simulated 0.02 N: {noise}"
    );

    // A push on the right face, leftwards: following, then released.
    h.touch(VirtualTouch::Press(haptic_proto::touch::Press {
        point_m: [0.1, 0.0, 0.05],
        direction: Some([-1.0, 0.0, 0.0]),
        force_n: 6.0,
        ramp_s: 0.1,
        hold_s: 0.6,
        palm_radius_m: 0.0,
        palm_points: haptic_proto::schema::Count(5),
    }))
    .await;
    let mut twists = Vec::new();
    loop {
        let l = live
            .wait_line(Duration::from_secs(20), |l| l.starts_with('{'))
            .await;
        let v: Value = serde_json::from_str(&l).unwrap();
        if let Some(n) = v.get("done") {
            assert!(n.as_u64().unwrap() >= 10, "{n} twists while following");
            break;
        }
        assert_eq!(v["frame_id"], "haptic_armor");
        twists.push(v["twist"].clone());
    }
    let (last, moving) = twists.split_last().unwrap();
    assert_eq!(last, &json!([0.0, 0.0, 0.0]), "a zero twist on release");
    for t in moving {
        let x = t[0].as_f64().unwrap();
        assert!(
            (-0.25..0.0).contains(&x),
            "along the push, at most 0.25 m/s: {t}"
        );
        assert_eq!(
            (t[1].as_f64(), t[2].as_f64()),
            (Some(0.0), Some(0.0)),
            "{t}"
        );
    }

    // A slap latches the emergency; a subscriber that comes later still
    // gets it (transient local).
    let states = h.subscribe(haptic_proto::keys::state("robot-1")).await;
    h.touch(slap()).await;
    state_until(&states, |s| s.emergency.is_some()).await;
    let key = rmw::data_key(
        0,
        "/haptic/robot_1/emergency_stop",
        "std_msgs/msg/Bool",
        &ros2::type_hash("std_msgs/msg/Bool"),
    );
    let mut late = Proc::spawn_path(
        "late ROS 2 subscriber",
        &crate::support::python(),
        &[
            script.display().to_string(),
            "latched".into(),
            endpoint,
            key,
        ],
    );
    let l = late
        .wait_line(Duration::from_secs(30), |l| l.starts_with("{\"latched\""))
        .await;
    let v: Value = serde_json::from_str(&l).unwrap();
    assert_eq!(v["latched"][0], hex(&ros2::bool_msg(true)), "{v}");
    h.stop().await;
}

/// A real arm's driver publishes the armor's pose (`ros2.pose_topic`):
/// until it does, and whenever it stops, the node is at fault (an
/// emergency, and no reset); its orientation replaces the simulated arm's
/// in the gravity compensation (tilting the pose by 90 degrees under a
/// level armor shows the shell's weight moving: m g sqrt(2)).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_real_arms_pose_drives_the_compensation_and_its_silence_is_a_fault() {
    use crate::support::node::{Harness, next, state_until};
    use haptic_proto::msg::WrenchEvent;
    use haptic_proto::ros2::rmw;
    const TOPIC: &str = "/arm/armor_pose";
    let h = Harness::launch(
        "arm-p",
        |c| {
            c.ros2.enabled = true;
            c.ros2.pose_topic = Some(TOPIC.into());
            c.ros2.pose_timeout_s = 0.1;
        },
        None,
        Vec::new(),
    )
    .await;
    let states = h.subscribe(haptic_proto::keys::state("arm-p")).await;
    // No pose yet: a fault, and nothing sensed (no tare).
    let s = state_until(&states, |s| s.emergency.is_some()).await;
    assert!(!s.tared);
    let detail = &s.emergency.unwrap().detail;
    assert!(
        detail.starts_with("no arm pose on /arm/armor_pose for"),
        "{detail}"
    );

    // The arm's driver: PoseStamped at 100 Hz, the orientation of the
    // moment, or silence.
    let (pose_tx, mut pose_rx) = tokio::sync::watch::channel(Some([0.0, 0.0, 0.0, 1.0]));
    let key = rmw::data_key(
        0,
        TOPIC,
        "geometry_msgs/msg/PoseStamped",
        &ros2::type_hash("geometry_msgs/msg/PoseStamped"),
    );
    let publisher = h.ws.declare_publisher(key).await.unwrap();
    let driver = tokio::spawn(async move {
        let mut every = tokio::time::interval(Duration::from_millis(10));
        loop {
            every.tick().await;
            let q = *pose_rx.borrow_and_update();
            if let Some(orientation) = q {
                let p = ros2::PoseStamped {
                    stamp_s: haptic_runtime::wall_clock_s(),
                    frame_id: "base_link".into(),
                    position_m: [0.3, 0.4, 0.3],
                    orientation,
                };
                publisher.put(p.encode()).await.unwrap();
            }
        }
    });
    let reset_until_accepted = || async {
        for _ in 0..100 {
            let r = h.reset().await;
            if r.accepted {
                return;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        panic!("the reset was never accepted");
    };
    reset_until_accepted().await;

    // The driver stops: a fault within the timeout, and no reset.
    pose_tx.send(None).unwrap();
    // (States queued before the reset still say the first fault.)
    let s = state_until(&states, |s| {
        s.emergency
            .as_ref()
            .is_some_and(|e| !e.detail.starts_with("no arm pose"))
    })
    .await;
    let detail = s.emergency.unwrap().detail;
    assert!(
        detail.starts_with("the arm's pose on /arm/armor_pose is"),
        "{detail}"
    );
    let r = h.reset().await;
    assert!(!r.accepted);
    assert!(
        r.reason.as_deref().unwrap_or("").contains("arm's pose"),
        "{r:?}"
    );
    pose_tx.send(Some([0.0, 0.0, 0.0, 1.0])).unwrap();
    reset_until_accepted().await;
    // Nothing was sensed before the first pose: the tare learns now.
    h.tared().await;

    // Level: the external force is about zero. Tilted 90 degrees about x
    // (by the pose only: the simulated shell stays level), the compensation
    // expects the weight along the armor's y: the shell's weight shows
    // up twice over, as m g sqrt(2).
    let wrenches = h.subscribe(haptic_proto::keys::wrench("arm-p")).await;
    let mean = |n: usize| {
        let wrenches = &wrenches;
        async move {
            let mut sum = [0.0; 3];
            for _ in 0..n {
                let w: WrenchEvent = next(wrenches, |_| true).await;
                (0..3).for_each(|i| sum[i] += w.force_n[i] / n as f64);
            }
            sum
        }
    };
    let level = mean(10).await;
    let half = std::f64::consts::FRAC_1_SQRT_2;
    pose_tx.send(Some([half, 0.0, 0.0, half])).unwrap();
    // The first samples may still be level.
    let _ = mean(5).await;
    let tilted = mean(10).await;
    let change = ((0..3).map(|i| (tilted[i] - level[i]).powi(2)).sum::<f64>()).sqrt();
    let setup = haptic_core::config::NodeConfig::default();
    let expected = setup.armor.mass_kg * haptic_core::math::STANDARD_GRAVITY * 2f64.sqrt();
    eprintln!("level {level:?} tilted {tilted:?}: |change| {change:.3} N, expected {expected:.3}");
    assert!(
        (change - expected).abs() < 0.1 * expected,
        "the compensation follows the pose: {change} vs {expected}"
    );
    driver.abort();
    h.stop().await;
}

/// A robot a ROS motion stack drives (`[ros2] robots` of the gateway): the
/// goal its stroke earns also goes out as a PoseStamped on its
/// `goal_pose`, with rmw_zenoh's attachment, from the gateway's ROS node.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goal_for_a_ros_driven_arm_goes_out_as_a_pose() {
    use crate::support::gateway::{Gateway, event};
    use crate::support::node::{Harness, open_client, slap};
    use haptic_proto::events::EventKind;
    use haptic_proto::ros2::rmw;
    use haptic_proto::touch::VirtualTouch;
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start_with(dir.path(), |c| c.ros2.robots = vec!["arm-a".into()]).await;
    let mut events = gw.running.events.subscribe();
    let h = Harness::launch("arm-a", |_| {}, None, gw.running.locators.clone()).await;
    event(&mut events, |e| {
        e.kind() == EventKind::Presence && e.robot == "arm-a"
    })
    .await;
    let ws = open_client(&gw.running.locators).await;
    let key = rmw::data_key(
        0,
        "/haptic/arm_a/goal_pose",
        "geometry_msgs/msg/PoseStamped",
        &ros2::type_hash("geometry_msgs/msg/PoseStamped"),
    );
    let poses = ws.declare_subscriber(key).await.unwrap();
    let graph = ws
        .liveliness()
        .get("@ros2_lv/0/**")
        .timeout(Duration::from_secs(5))
        .await
        .unwrap();
    let mut tokens = Vec::new();
    while let Ok(r) = graph.recv_async().await {
        if let Ok(s) = r.result() {
            tokens.push(s.key_expr().to_string());
        }
    }
    assert!(
        tokens
            .iter()
            .any(|t| t.contains("/NN/%/%haptic/haptic_gateway")),
        "{tokens:?}"
    );
    assert!(
        tokens.iter().any(|t| t.contains("/MP/")
            && t.contains(
                "/haptic_gateway/%haptic%arm_a%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/"
            )),
        "{tokens:?}"
    );
    h.tared().await;
    h.touch(VirtualTouch::stroke(
        [0.01, 0.0, 0.107],
        [-0.04, 0.0, 0.107],
        2.5,
    ))
    .await;
    let s = tokio::time::timeout(Duration::from_secs(10), poses.recv_async())
        .await
        .expect("a goal pose")
        .unwrap();
    let pose = ros2::PoseStamped::decode(&s.payload().to_bytes()).unwrap();
    assert_eq!(pose.frame_id, "world");
    assert_eq!(
        pose.position_m,
        [-0.3, 0.4, 0.3],
        "territory-2, its entry level"
    );
    assert_eq!(pose.orientation, [0.0, 0.0, 0.0, 1.0]);
    let attachment = s.attachment().unwrap().to_bytes();
    assert_eq!(attachment.len(), 33);
    assert_eq!(attachment[..8], 1i64.to_le_bytes(), "the first goal");

    // A goal the node does not take (its emergency latched by a slap) never
    // reaches the motion stack.
    use haptic_proto::events::{EventDetail, GoalPhase};
    event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Reached),
    )
    .await;
    h.touch(slap()).await;
    event(&mut events, |e| e.kind() == EventKind::Emergency).await;
    let r = reqwest::Client::new()
        .post(crate::support::gateway::url(
            &gw,
            "/api/v1/robots/arm-a/goal",
        ))
        .bearer_auth(crate::support::gateway::TOKEN)
        .json(&json!({"territory": "territory-1", "level": "home", "by": "test"}))
        .send()
        .await
        .unwrap();
    eprintln!("goal while latched: {}", r.status());
    if r.status().is_success() {
        event(
            &mut events,
            |e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Refused),
        )
        .await;
    }
    assert!(
        poses.try_recv().unwrap().is_none(),
        "a goal the node refused was published"
    );
    h.stop().await;
    gw.stop().await;
}

/// `(t, command)` of a replay's JSON lines.
fn commands(jsonl: &[u8]) -> Vec<(f64, String)> {
    String::from_utf8_lossy(jsonl)
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["type"] == "command")
        .map(|v| {
            (
                v["t"].as_f64().unwrap(),
                v["command"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

/// `replay --mcap`: the Python `mcap` reader opens the recording, rosbags
/// decodes every message from its own schemas, the counts are the replay's
/// own; replaying the recording gives the same commands as the CSV did; a
/// recording cut short reads up to its last complete chunk.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_recorded_as_mcap_opens_in_python_and_replays_to_the_same_commands() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).display().to_string();
    let node = crate::support::bin("haptic-node");
    let tour = crate::support::root().join("scenarios/tour.toml");
    run_to_end(
        node.clone(),
        vec![
            "simulate".into(),
            tour.display().to_string(),
            "-o".into(),
            p("tour.csv"),
        ],
    )
    .await;
    let from_csv = run_to_end(
        node.clone(),
        vec![
            "replay".into(),
            p("tour.csv"),
            "--mcap".into(),
            p("tour.mcap"),
        ],
    )
    .await;
    let from_mcap = run_to_end(node.clone(), vec!["replay".into(), p("tour.mcap")]).await;
    let (a, b) = (commands(&from_csv.stdout), commands(&from_mcap.stdout));
    assert_eq!(a.len(), 10, "the tour's ten commands: {a:?}");
    assert_eq!(a.len(), b.len());
    for ((ta, ca), (tb, cb)) in a.iter().zip(&b) {
        assert_eq!(ca, cb);
        assert!((ta - tb).abs() < 1e-6, "{ta} vs {tb}");
    }
    let samples = std::fs::read_to_string(p("tour.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let contacts = String::from_utf8_lossy(&from_csv.stdout)
        .lines()
        .filter(|l| l.starts_with("{\"type\":\"contact\""))
        .count();

    let check = |file: String| {
        let script = crate::support::root().join("tests/python/mcap_check.py");
        run_to_end(
            crate::support::python(),
            vec![script.display().to_string(), file],
        )
    };
    let v: Value = serde_json::from_slice(&check(p("tour.mcap")).await.stdout).unwrap();
    eprintln!("python mcap: {v}");
    assert_eq!(v["profile"], "ros2");
    assert_eq!(v["truncated"], false);
    let counts = &v["counts"];
    assert_eq!(counts["/haptic/readings"], samples);
    assert_eq!(counts["/haptic/wrench"], samples);
    assert_eq!(counts["/haptic/contact_event"], contacts);
    assert_eq!(counts["/haptic/command"], a.len());
    let names: Vec<&str> = a.iter().map(|(_, c)| c.as_str()).collect();
    assert_eq!(v["commands"], json!(names));

    // Cut at 60 %: what the complete chunks hold, on both sides.
    let bytes = std::fs::read(p("tour.mcap")).unwrap();
    std::fs::write(p("cut.mcap"), &bytes[..bytes.len() * 6 / 10]).unwrap();
    let v: Value = serde_json::from_slice(&check(p("cut.mcap")).await.stdout).unwrap();
    assert_eq!(v["truncated"], true);
    let kept = v["counts"]["/haptic/readings"].as_u64().unwrap() as usize;
    assert!(kept > samples / 3 && kept < samples, "{kept} of {samples}");
    let from_cut = run_to_end(node, vec!["replay".into(), p("cut.mcap")]).await;
    let c = commands(&from_cut.stdout);
    assert!(!c.is_empty() && c.len() < a.len());
    for ((_, x), (_, y)) in c.iter().zip(&a) {
        assert_eq!(x, y, "a prefix of the commands");
    }
}

/// `run --record-mcap`: a live node slapped, then killed with SIGKILL
/// while recording; the file reads up to its last complete chunk (the
/// Python reader and rosbags), with the emergency on its topics, and its
/// raw readings replay to the same emergency stop.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_recording_cut_by_kill_9_reads_and_replays_its_slap() {
    use crate::support::procs::Proc;
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).display().to_string();
    std::fs::write(
        p("slap.toml"),
        "lead_in_s = 1.0\n\n[[episode]]\nkind = \"slap\"\npoint_m = [0.1, 0.0, 0.05]\npeak_n = 10.0\n",
    )
    .unwrap();
    let file = p("live.mcap");
    let mut node = Proc::spawn(
        "recording node",
        "haptic-node",
        &[
            "run".into(),
            "--robot-id".into(),
            "arm-k".into(),
            "--listen".into(),
            "tcp/127.0.0.1:0".into(),
            "--set".into(),
            format!("sim.startup_scenario={:?}", p("slap.toml")),
            "--record-mcap".into(),
            file.clone(),
        ],
    );
    node.wait_line(Duration::from_secs(20), |l| l.contains("emergency stop"))
        .await;
    // Two more chunks (256 KiB each) after the slap, then SIGKILL.
    let size = |f: &str| std::fs::metadata(f).map_or(0, |m| m.len());
    let at_slap = size(&file);
    for _ in 0..400 {
        if size(&file) >= at_slap + 600 * 1024 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(size(&file) >= at_slap + 600 * 1024, "the recording grows");
    node.kill9();

    let script = crate::support::root().join("tests/python/mcap_check.py");
    let out = run_to_end(
        crate::support::python(),
        vec![script.display().to_string(), file.clone()],
    )
    .await;
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("python mcap: {v}");
    assert_eq!(v["truncated"], true, "no footer after SIGKILL");
    let counts = &v["counts"];
    assert!(
        counts["/haptic/arm_k/readings"].as_u64().unwrap() > 1000,
        "{counts}"
    );
    assert!(
        counts["/haptic/arm_k/wrench"].as_u64().unwrap() > 100,
        "{counts}"
    );
    assert_eq!(counts["/haptic/arm_k/emergency"], 1, "{counts}");
    assert_eq!(v["commands"], json!(["emergency_stop"]));
    let replayed = run_to_end(
        crate::support::bin("haptic-node"),
        vec!["replay".into(), file],
    )
    .await;
    let c = commands(&replayed.stdout);
    assert_eq!(c.len(), 1, "{c:?}");
    assert_eq!(c[0].1, "emergency_stop");
}

/// ROS 2 through a provisioned cell's router (`haptic-gateway provision
/// --ros2-user`), checked with the official Zenoh client: the ROS machine
/// and a workstation see the node, its wrench and its latched state; the
/// arm's poses from the ROS machine reach the node (its wrench flows only
/// after the first); a gateway's goal pose reaches the ROS machine; nobody
/// but the robot writes under its namespace, and neither a workstation, a
/// gateway nor a robot publishes the arm's pose.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_provisioned_cell_carries_ros_2_and_keeps_haptics_names_to_the_robot() {
    use crate::support::procs::Proc;
    use crate::support::system::{Router, node_as};
    use haptic_proto::ros2::rmw;
    const ROBOT: &str = "ros-a";
    const POSE: &str = "/arm/armor_pose";
    let dir = tempfile::tempdir().unwrap();
    let cell = haptic_runtime::acl::Cell {
        gateways: vec!["gateway-1".into()],
        robots: vec![ROBOT.into()],
        workstations: vec!["ws".into()],
        sensor_drivers: Vec::new(),
        ros2: Some(haptic_runtime::acl::RosCell {
            users: vec!["ros-pc".into()],
            user_topics: vec!["/arm".into()],
            ..Default::default()
        }),
    };
    let creds = dir.path().join("zenoh");
    let (router, p) = Router::provisioned(&creds, &cell).await;
    let node_file = p.client(ROBOT).unwrap().display().to_string();
    let _node = node_as(
        ROBOT,
        &router.endpoint,
        &node_file,
        &[
            "--set",
            "ros2.enabled=true",
            "--set",
            &format!("ros2.pose_topic={POSE}"),
        ],
    );
    let ns = ros2::default_namespace(ROBOT);
    let key = |topic: &str, ty: &str| rmw::data_key(0, topic, ty, &ros2::type_hash(ty));
    let script = crate::support::root().join("tests/python/ros2_acl.py");
    let mut py = Proc::spawn_path(
        "ROS 2 through the ACL",
        &crate::support::python(),
        &[
            script.display().to_string(),
            router.endpoint.clone(),
            creds.display().to_string(),
            ROBOT.into(),
            ns.clone(),
            key(&format!("{ns}/wrench"), "geometry_msgs/msg/WrenchStamped"),
            key(POSE, "geometry_msgs/msg/PoseStamped"),
            key(&format!("{ns}/emergency_stop"), "std_msgs/msg/Bool"),
            key(
                &haptic_gateway::runtime::ros2::goal_topic(ROBOT),
                haptic_gateway::runtime::ros2::TYPE,
            ),
        ],
    );
    py.checks(Duration::from_secs(90), 13).await;
}
