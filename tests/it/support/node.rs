//! A node in-process (its sensing thread at 1 kHz, its simulated armor and
//! arm) and a workstation session talking to it with the documented keys
//! and JSON payloads. Every wait is bounded.

use haptic_core::config::NodeConfig;
use haptic_node::runtime::{NodeOptions, run};
use haptic_proto::msg::{self, Reply, ResetRequest, RobotState, TouchRequest};
use haptic_proto::touch::VirtualTouch;
use haptic_proto::{SCHEMA_VERSION, keys};
use haptic_runtime::zenoh::ZenohArgs;
use std::time::Duration;
use tokio::sync::oneshot;
use tokio::time::timeout;
use zenoh::Session;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

pub const WAIT: Duration = Duration::from_secs(10);

/// A node under test and a workstation session connected to it.
pub struct Harness {
    pub robot: String,
    pub ws: Session,
    /// Where the node's session listens.
    pub locators: Vec<String>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Harness {
    pub async fn start(robot: &str, tweak: impl FnOnce(&mut NodeConfig)) -> Harness {
        Harness::launch(robot, tweak, None, Vec::new()).await
    }

    /// Starts the node, recording what it senses to `record` if given and
    /// connecting to `connect` (a gateway, a router) if not empty.
    pub async fn launch(
        robot: &str,
        tweak: impl FnOnce(&mut NodeConfig),
        record: Option<std::path::PathBuf>,
        connect: Vec<String>,
    ) -> Harness {
        let mut config = NodeConfig::default();
        config.node.robot_id = robot.to_owned();
        tweak(&mut config);
        // An untouched simulated armor tares in its first 0.3 s; the tests
        // start on a tared node (goals are refused before).
        // (A node waiting for a real arm's pose senses nothing before it.)
        // (A node that needs more quiet than that is not waited for.)
        let wait_tared = config.node.source == haptic_core::config::SourceKind::Sim
            && config.sim.startup_scenario.is_none()
            && config.tare.startup_s < 1.0
            && !(config.ros2.enabled && config.ros2.pose_topic.is_some());
        let zenoh = ZenohArgs {
            connect,
            ..ZenohArgs::default()
        }
        .to_config("tcp/127.0.0.1:0")
        .unwrap();
        let (ready_tx, ready_rx) = oneshot::channel();
        let (stop_tx, stop_rx) = oneshot::channel::<()>();
        let opts = NodeOptions {
            config,
            zenoh,
            record,
            record_mcap: None,
        };
        let task = tokio::spawn(async move {
            run(opts, Some(ready_tx), async {
                let _ = stop_rx.await;
            })
            .await
            .unwrap();
        });
        let running = timeout(WAIT, ready_rx).await.unwrap().unwrap();
        let ws = open_client(&running.locators).await;
        // The node declared everything before its liveliness token: once the
        // token is seen, its subscribers and queryables are reachable.
        let alive = ws
            .liveliness()
            .declare_subscriber(keys::robot_alive(robot))
            .history(true)
            .await
            .unwrap();
        timeout(WAIT, alive.recv_async())
            .await
            .expect("node liveliness")
            .unwrap();
        let h = Harness {
            robot: robot.to_owned(),
            ws,
            locators: running.locators.clone(),
            stop: Some(stop_tx),
            task: Some(task),
        };
        if wait_tared {
            h.tared().await;
        }
        h
    }

    pub async fn subscribe(&self, key: String) -> Subscriber<FifoChannelHandler<Sample>> {
        self.ws.declare_subscriber(key).await.unwrap()
    }

    /// Waits until the node's tare has learned the sensors' bias.
    pub async fn tared(&self) {
        let states = self.subscribe(keys::state(&self.robot)).await;
        state_until(&states, |s| s.tared).await;
    }

    /// Whom the test commands the node as: the gateway the node takes
    /// commands from, if any (a test's own touch or reset is the person at
    /// the robot, not a second gateway), else a gateway `harness` at epoch 1.
    pub async fn fence(&self) -> msg::Fence {
        self.state().await.commanded_by.unwrap_or(msg::Fence {
            source: "harness".into(),
            epoch: 1,
        })
    }

    pub async fn touch(&self, touch: VirtualTouch) {
        let req = TouchRequest {
            schema: SCHEMA_VERSION,
            fence: self.fence().await,
            touch,
        };
        self.ws
            .put(keys::touch(&self.robot), msg::encode(&req).unwrap())
            .await
            .unwrap();
    }

    pub async fn query<T: msg::Payload>(&self, key: String, payload: Option<Vec<u8>>) -> T {
        let mut get = self.ws.get(key).timeout(WAIT);
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get.await.unwrap();
        let reply = timeout(WAIT, replies.recv_async()).await.unwrap().unwrap();
        let sample = reply.result().expect("an ok reply");
        msg::decode(&sample.payload().to_bytes()).unwrap()
    }

    pub async fn state(&self) -> RobotState {
        self.query(keys::state(&self.robot), None).await
    }

    pub async fn reset(&self) -> Reply {
        let req = ResetRequest {
            schema: SCHEMA_VERSION,
            fence: self.fence().await,
            by: "test".into(),
            reason: "checking".into(),
            deadline: None,
        };
        self.query(keys::reset(&self.robot), Some(msg::encode(&req).unwrap()))
            .await
    }

    pub async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.task.take() {
            timeout(WAIT, t).await.unwrap().unwrap();
        }
        self.ws.close().await.unwrap();
    }
}

/// A client-side session connected to `locators`, no scouting, no listener.
/// A slap on the top of the shell: 10 N for 12 ms, an emergency stop.
pub fn slap() -> VirtualTouch {
    VirtualTouch::Slap(haptic_proto::touch::Slap {
        point_m: [0.0, 0.0, 0.107],
        direction: None,
        peak_n: 10.0,
        duration_s: 0.012,
    })
}

pub async fn open_client(locators: &[String]) -> Session {
    let args = ZenohArgs {
        mode: Some("peer".into()),
        connect: locators.to_vec(),
        listen: vec!["tcp/127.0.0.1:0".into()],
        ..ZenohArgs::default()
    };
    zenoh::open(args.to_config("tcp/127.0.0.1:0").unwrap())
        .await
        .unwrap()
}

/// Waits for the first message on `sub` that `pick` accepts.
pub async fn next<T: msg::Payload>(
    sub: &Subscriber<FifoChannelHandler<Sample>>,
    mut pick: impl FnMut(&T) -> bool,
) -> T {
    timeout(WAIT, async {
        loop {
            let s = sub.recv_async().await.unwrap();
            let m: T = msg::decode(&s.payload().to_bytes()).unwrap();
            if pick(&m) {
                return m;
            }
        }
    })
    .await
    .expect("the awaited message did not come")
}

/// Waits until the state satisfies `pick`, from the 50 Hz state stream.
pub async fn state_until(
    states: &Subscriber<FifoChannelHandler<Sample>>,
    pick: impl FnMut(&RobotState) -> bool,
) -> RobotState {
    next(states, pick).await
}

/// Puts `goal` until the node has seen its gateway (a goal from a gateway
/// whose liveliness the node does not see yet is refused at once, and a
/// token just declared takes a moment to reach it): the first status of
/// it that is not that refusal (bounded).
pub async fn send_goal(
    h: &Harness,
    status: &Subscriber<FifoChannelHandler<Sample>>,
    goal: &msg::Goal,
) -> msg::GoalStatus {
    for _ in 0..100 {
        h.ws.put(
            haptic_proto::keys::goal(&h.robot),
            msg::encode(goal).unwrap(),
        )
        .await
        .unwrap();
        let s: msg::GoalStatus =
            next(status, |g: &msg::GoalStatus| g.goal_id == goal.goal_id).await;
        let unseen = s.state == msg::GoalState::Refused
            && s.reason
                .as_deref()
                .is_some_and(|r| r.contains("not online"));
        if !unseen {
            return s;
        }
    }
    panic!("the node never saw gateway {}", goal.fence.source);
}

/// A stroke to the left across the gesture area, as a person draws it
/// (`move_left`).
pub fn stroke_left() -> haptic_proto::touch::VirtualTouch {
    haptic_proto::touch::VirtualTouch::Stroke(haptic_proto::touch::Stroke {
        from_m: [0.01, 0.0, 0.107],
        to_m: [-0.04, 0.0, 0.107],
        via_m: Vec::new(),
        force_n: 2.5,
        speed_mps: 0.12,
        dwell_s: 0.05,
        ramp_s: 0.04,
        wobble_m: 0.0,
        friction: 0.3,
        presliding_m: 0.001,
    })
}

/// A person's push on the shell's +x face towards -x, `hold_s` long (6 N:
/// the arm follows it; the paper's force following moves along x and z
/// only).
pub fn push_left(hold_s: f64) -> haptic_proto::touch::VirtualTouch {
    haptic_proto::touch::VirtualTouch::Press(haptic_proto::touch::Press {
        point_m: [0.1, 0.0, 0.05],
        direction: Some([-1.0, 0.0, 0.0]),
        force_n: 6.0,
        ramp_s: 0.1,
        hold_s,
        palm_radius_m: 0.0,
        palm_points: haptic_proto::schema::Count(5),
    })
}
