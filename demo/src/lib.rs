//! The whole system in one process, for a first look: the gateway (its Zenoh
//! session in router mode, so any Zenoh client that connects to it sees
//! every robot) and simulated robot nodes connected to it over loopback,
//! each in its own Zenoh session exactly as separate processes would be.
//! Nothing here is a shortcut: the nodes run their 1 kHz sensing loops on
//! simulated armor and arms, and the tour pokes them through the public
//! HTTP API.
//!
//! [`tour`] plays a scripted sequence of virtual touches — a stroke that
//! sends robot 1 to the other territory, a push it follows, a slap that
//! stops it, a reset, a stroke back — and waits for each outcome on the
//! gateway's event stream.

use haptic_core::config::NodeConfig;
use haptic_gateway::config::GatewayConfig;
use haptic_gateway::robots::RobotBook;
use haptic_gateway::runtime::{self, GatewayError, GatewayOptions, where_to_look};
use haptic_node::runtime::{NodeError, NodeOptions};
use haptic_proto::events::{EventDetail, GoalPhase, StoredEvent};
use haptic_proto::touch::VirtualTouch;
use haptic_runtime::zenoh::ZenohArgs;
use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, oneshot, watch};
use tokio::task::JoinHandle;

/// Why the demo stopped.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(transparent)]
    Gateway(#[from] GatewayError),
    #[error("robot node {robot}")]
    Node { robot: String, source: NodeError },
    #[error("{0}")]
    Setup(String),
    #[error("tour step {step} ({what}): {why}")]
    Tour {
        step: usize,
        what: &'static str,
        why: String,
    },
}

/// What the demo runs.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// How many simulated robots (`robot-1`, `robot-2`, ...).
    pub robots: usize,
    /// The gateway's configuration; its history and shared configuration
    /// files are placed in `data_dir`.
    pub gateway: GatewayConfig,
    /// The robots' configuration; each gets its id and its own noise seed.
    pub node: NodeConfig,
    /// The gateway's Zenoh listening endpoint.
    pub zenoh_listen: String,
    /// Where the history and the shared configuration are kept.
    pub data_dir: PathBuf,
    /// The API token for write requests.
    pub token: String,
}

/// Where to look once the demo runs.
#[derive(Debug, Clone)]
pub struct DemoReady {
    pub http_addr: std::net::SocketAddr,
    /// The gateway's Zenoh locators (connect a Zenoh client here).
    pub zenoh: Vec<String>,
    /// Where the Foxglove view listens, when served.
    pub foxglove: Option<std::net::SocketAddr>,
    pub robots: Vec<String>,
    pub token: String,
    /// A read-only Zenoh workstation's client configuration (its
    /// credentials), for any Zenoh client to watch the robots with.
    pub workstation: PathBuf,
    /// With ROS 2 on: a ROS machine's client configuration (user `ros`).
    pub ros: Option<PathBuf>,
}

/// A running demo.
#[derive(Debug)]
pub struct Demo {
    pub ready: DemoReady,
    pub book: Arc<Mutex<RobotBook>>,
    pub events: broadcast::Sender<StoredEvent>,
    stop: watch::Sender<bool>,
    gateway: JoinHandle<Result<(), GatewayError>>,
    nodes: Vec<(String, JoinHandle<Result<(), NodeError>>)>,
}

const START_WAIT: Duration = Duration::from_secs(20);

fn stopped(rx: &watch::Receiver<bool>) -> impl Future<Output = ()> + Send + 'static {
    let mut rx = rx.clone();
    async move {
        let _ = rx.wait_for(|s| *s).await;
    }
}

/// Starts the gateway, then the robots connected to it, and waits until
/// every robot is online at the gateway.
pub async fn start(opts: DemoOptions) -> Result<Demo, DemoError> {
    if opts.robots == 0 {
        return Err(DemoError::Setup("at least one robot is needed".into()));
    }
    std::fs::create_dir_all(&opts.data_dir)
        .map_err(|e| DemoError::Setup(format!("creating {}: {e}", opts.data_dir.display())))?;
    let (stop, stop_rx) = watch::channel(false);
    let mut gw = opts.gateway.clone();
    gw.history.database = opts.data_dir.join("history.sqlite").display().to_string();
    gw.config_store = opts.data_dir.join("config.json").display().to_string();
    // The cell's Zenoh credentials and access control, fresh for each run:
    // the gateway is the router and enforces them; each robot logs in as
    // itself; a read-only workstation's file is printed for the user.
    let robot_ids: Vec<String> = (1..=opts.robots).map(|i| format!("robot-{i}")).collect();
    let credentials = opts.data_dir.join("zenoh");
    let cell = haptic_runtime::acl::Cell {
        gateways: vec![gw.gateway_id.clone()],
        robots: robot_ids.clone(),
        workstations: vec!["workstation".into()],
        sensor_drivers: Vec::new(),
        // With ROS 2 on: the robots' topics cross the router, and a ROS
        // machine logs in as `ros`.
        ros2: opts
            .node
            .ros2
            .enabled
            .then(|| haptic_runtime::acl::RosCell {
                domain_id: opts.node.ros2.domain_id,
                servo_topic: opts.node.ros2.servo_topic.clone(),
                users: vec!["ros".into()],
                // A playground: the whole domain but /haptic.
                user_topics: Vec::new(),
            }),
    };
    let provisioned = haptic_runtime::acl::provision(
        &credentials,
        &cell,
        std::slice::from_ref(&opts.zenoh_listen),
        std::slice::from_ref(&opts.zenoh_listen),
    )
    .map_err(|e| DemoError::Setup(haptic_runtime::error_chain(&e)))?;
    let client_file = |user: &str| {
        provisioned
            .client(user)
            .map(PathBuf::from)
            .ok_or_else(|| DemoError::Setup(format!("no Zenoh credentials for {user}")))
    };
    let zenoh = ZenohArgs {
        mode: Some("router".into()),
        listen: vec![opts.zenoh_listen.clone()],
        config_file: Some(provisioned.router.clone()),
        ..ZenohArgs::default()
    }
    .to_config("tcp/127.0.0.1:0")
    .map_err(|e| DemoError::Setup(e.to_string()))?;
    let (ready_tx, ready_rx) = oneshot::channel();
    let gateway = tokio::spawn(runtime::run(
        GatewayOptions {
            config: gw,
            zenoh,
            token: Some(opts.token.clone()),
        },
        Some(ready_tx),
        stopped(&stop_rx),
    ));
    let running = match tokio::time::timeout(START_WAIT, ready_rx).await {
        Ok(Ok(r)) => r,
        _ => {
            let _ = stop.send(true);
            return Err(match gateway.await {
                Ok(Err(e)) => DemoError::Gateway(e),
                _ => DemoError::Setup("the gateway did not start".into()),
            });
        }
    };
    let mut events = running.events.subscribe();
    let mut nodes = Vec::new();
    let mut robots = Vec::new();
    for (i, robot) in robot_ids.into_iter().enumerate() {
        let mut config = opts.node.clone();
        config.node.robot_id = robot.clone();
        config.sim.seed = config.sim.seed.wrapping_add(i as u64 + 1);
        let zenoh = ZenohArgs {
            connect: running.locators.clone(),
            config_file: Some(client_file(&robot)?),
            ..ZenohArgs::default()
        }
        .to_config("tcp/127.0.0.1:0")
        .map_err(|e| DemoError::Setup(e.to_string()))?;
        let task = tokio::spawn(haptic_node::runtime::run(
            NodeOptions {
                config,
                zenoh,
                record: None,
                record_mcap: None,
            },
            None,
            stopped(&stop_rx),
        ));
        nodes.push((robot.clone(), task));
        robots.push(robot);
    }
    let mut demo = Demo {
        ready: DemoReady {
            http_addr: running.http_addr,
            zenoh: running.locators.clone(),
            foxglove: running.foxglove_addr,
            robots: robots.clone(),
            token: opts.token.clone(),
            workstation: client_file("workstation")?,
            ros: match opts.node.ros2.enabled {
                true => Some(client_file("ros")?),
                false => None,
            },
        },
        book: running.book.clone(),
        events: running.events.clone(),
        stop,
        gateway,
        nodes,
    };
    // Every robot online at the gateway (its liveliness seen).
    let mut waiting: Vec<String> = robots.into_iter().filter(|r| !demo.online(r)).collect();
    let deadline = tokio::time::Instant::now() + START_WAIT;
    while !waiting.is_empty() {
        match tokio::time::timeout_at(deadline, events.recv()).await {
            Ok(Ok(StoredEvent {
                robot,
                event: EventDetail::Presence(p),
                ..
            })) if p.online => {
                waiting.retain(|r| *r != robot);
            }
            Ok(Ok(_)) | Ok(Err(broadcast::error::RecvError::Lagged(_))) => {}
            _ => {
                let err = demo.first_failure().await;
                return Err(err.unwrap_or_else(|| {
                    DemoError::Setup(format!("robots {waiting:?} did not come online"))
                }));
            }
        }
        waiting.retain(|r| !demo.online(r));
    }
    Ok(demo)
}

impl Demo {
    fn online(&self, robot: &str) -> bool {
        self.book
            .lock()
            .map(|b| b.robot(robot).is_some_and(|r| r.online))
            .unwrap_or(false)
    }

    /// Stops everything and reports the first task that failed.
    async fn first_failure(&mut self) -> Option<DemoError> {
        let _ = self.stop.send(true);
        let mut first = None;
        for (robot, task) in self.nodes.drain(..) {
            if let Ok(Err(source)) = task.await {
                first.get_or_insert(DemoError::Node { robot, source });
            }
        }
        if let Ok(Err(e)) = (&mut self.gateway).await {
            first.get_or_insert(DemoError::Gateway(e));
        }
        first
    }

    /// Stops the robots and the gateway and waits for them.
    pub async fn stop(mut self) -> Result<(), DemoError> {
        match self.first_failure().await {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// Runs the demo until `shutdown`, telling `say` where to look and, with
/// `tour`, what the tour does.
pub async fn run(
    opts: DemoOptions,
    tour_on: bool,
    mut say: impl FnMut(String) + Send,
    shutdown: impl Future<Output = ()>,
) -> Result<(), DemoError> {
    let demo = start(opts).await?;
    for line in banner(&demo.ready) {
        say(line);
    }
    tokio::pin!(shutdown);
    if tour_on {
        let robot = demo.ready.robots[0].clone();
        tokio::select! {
            r = tour(&demo, &robot, &mut say) => {
                if let Err(e) = r {
                    let _ = demo.stop().await;
                    return Err(e);
                }
                say("tour done; the system keeps running — press Ctrl-C to stop".into());
            }
            _ = &mut shutdown => return demo.stop().await,
        }
    }
    shutdown.await;
    demo.stop().await
}

/// The lines that tell a new user where to look.
pub fn banner(r: &DemoReady) -> Vec<String> {
    let http = format!("http://{}", r.http_addr);
    let first = &r.robots[0];
    let mut lines = vec![format!(
        "haptic demo: {} simulated robot(s) ({}) and the gateway, over Zenoh on loopback",
        r.robots.len(),
        r.robots.join(", ")
    )];
    lines.extend(where_to_look(&http, &r.zenoh, r.foxglove));
    lines.extend([
        format!(
            "  token      {}   (for the dashboard's write actions and the API's POST/PUT/PATCH)",
            r.token
        ),
        format!(
            "  touch      curl -H 'Authorization: Bearer {}' -H 'Content-Type: application/json' \\",
            r.token
        ),
        format!(
            "               -d '{{\"touch\":{{\"kind\":\"slap\",\"point_m\":[0.1,0,0.05]}}}}' {http}/api/v1/robots/{first}/touch"
        ),
        format!("  history    curl {http}/api/v1/events   (every event so far, after the tour too)"),
        format!(
            "  workstation  {}   (a read-only Zenoh client's configuration: the router admits only the cell's users)",
            r.workstation.display()
        ),
    ]);
    if let Some(ros) = &r.ros {
        lines.push(format!(
            "  ros        {}   (a ROS machine's credentials: the ROS 2 topics, not /haptic's to write)",
            ros.display()
        ));
    }
    lines.extend(["  stop       Ctrl-C".into()]);
    lines
}

/// One step of the tour: a touch (or a reset) and the outcome that shows
/// it worked.
struct Step {
    what: &'static str,
    action: Action,
    expect: Expect,
}

enum Action {
    Touch(VirtualTouch),
    Reset,
}

/// The gateway events that end a step.
#[derive(Clone, Copy)]
enum Expect {
    /// A goal is sent and the node finishes it (reached, aborted...).
    Goal,
    Command,
    Emergency,
    Cleared,
}

impl Expect {
    /// Feeds one of the robot's events; the outcome once the step is over.
    fn see(self, e: &StoredEvent, sent_to: &mut Option<String>) -> Option<String> {
        match (self, &e.event) {
            (Expect::Goal, EventDetail::Goal(g)) if g.state == GoalPhase::Sent => {
                *sent_to = Some(format!(
                    "{} / {}",
                    g.territory.as_deref().unwrap_or("?"),
                    g.level.as_deref().unwrap_or("?")
                ));
                None
            }
            (Expect::Goal, EventDetail::Goal(g)) if g.state == GoalPhase::Active => None,
            (Expect::Goal, EventDetail::Goal(g)) => Some(format!(
                "goal to {}: {}",
                sent_to.as_deref().unwrap_or("?"),
                wire_name(g.state)
            )),
            (Expect::Goal, EventDetail::Refusal(r)) => Some(format!("refused: {}", r.reason)),
            (Expect::Command, EventDetail::Command(c)) => Some(format!("command {}", c.command)),
            (Expect::Emergency, EventDetail::Emergency(m)) => {
                Some(format!("emergency stop ({})", wire_name(m.cause)))
            }
            (Expect::Cleared, EventDetail::Reset(r)) => Some(format!(
                "emergency cleared by {}",
                r.by.as_deref().unwrap_or("?")
            )),
            _ => None,
        }
    }
}

/// A value's name on the wire (`reached`, `force_rate`).
fn wire_name(v: impl serde::Serialize) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

const TOP_Z_M: f64 = 0.107;

fn stroke(from_x: f64, to_x: f64) -> VirtualTouch {
    VirtualTouch::stroke([from_x, 0.0, TOP_Z_M], [to_x, 0.0, TOP_Z_M], 2.5)
}

fn steps() -> Vec<Step> {
    vec![
        Step {
            what: "stroke towards -x across the gesture area (move_left)",
            action: Action::Touch(stroke(0.01, -0.04)),
            expect: Expect::Goal,
        },
        Step {
            what: "push on the left side towards +x for 1.2 s (follow_right)",
            action: Action::Touch(VirtualTouch::Press(haptic_proto::touch::Press {
                point_m: [-0.1, 0.0, 0.05],
                direction: Some([1.0, 0.0, 0.0]),
                force_n: 4.0,
                ramp_s: 0.1,
                hold_s: 1.2,
                palm_radius_m: 0.0,
                palm_points: haptic_proto::schema::Count(5),
            })),
            expect: Expect::Command,
        },
        Step {
            what: "slap the right side (emergency stop)",
            action: Action::Touch(VirtualTouch::Slap(haptic_proto::touch::Slap {
                point_m: [0.1, 0.0, 0.05],
                direction: None,
                peak_n: 10.0,
                duration_s: 0.012,
            })),
            expect: Expect::Emergency,
        },
        Step {
            what: "reset the emergency through the HTTP API",
            action: Action::Reset,
            expect: Expect::Cleared,
        },
        Step {
            what: "stroke towards +x (move_right, back to territory 1)",
            action: Action::Touch(stroke(-0.01, 0.04)),
            expect: Expect::Goal,
        },
    ]
}

/// What one tour step observed.
#[derive(Debug, Clone)]
pub struct StepReport {
    pub what: &'static str,
    pub outcome: String,
    pub took: Duration,
}

const STEP_WAIT: Duration = Duration::from_secs(15);

/// Plays the tour on `robot` through the HTTP API and waits for each
/// outcome on the gateway's events.
pub async fn tour(
    demo: &Demo,
    robot: &str,
    say: &mut (impl FnMut(String) + Send),
) -> Result<Vec<StepReport>, DemoError> {
    let http = reqwest::Client::new();
    let base = format!("http://{}/api/v1/robots/{robot}", demo.ready.http_addr);
    let mut events = demo.events.subscribe();
    let all = steps();
    let n = all.len();
    wait_until_still(demo, robot, all[0].what).await?;
    let mut reports = Vec::new();
    for (i, step) in all.into_iter().enumerate() {
        let fail = |why: String| DemoError::Tour {
            step: i + 1,
            what: step.what,
            why,
        };
        say(format!("tour {}/{n}: {}", i + 1, step.what));
        let started = Instant::now();
        let (path, body) = match &step.action {
            Action::Touch(t) => ("touch", serde_json::json!({ "touch": t })),
            Action::Reset => (
                "reset",
                serde_json::json!({ "by": "demo tour", "reason": "the slap was a test" }),
            ),
        };
        // A reset is refused while the shell still feels the slap; ask
        // again, as a person would, for a while.
        let deadline = Instant::now() + STEP_WAIT;
        loop {
            let resp = http
                .post(format!("{base}/{path}"))
                .bearer_auth(&demo.ready.token)
                .json(&body)
                .timeout(STEP_WAIT)
                .send()
                .await
                .map_err(|e| fail(e.to_string()))?;
            let status = resp.status();
            if status.is_success() {
                break;
            }
            let text = resp.text().await.unwrap_or_default();
            if status != reqwest::StatusCode::CONFLICT || Instant::now() > deadline {
                return Err(fail(format!("the API answered {status}: {text}")));
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let outcome = wait_outcome(&mut events, robot, step.expect)
            .await
            .ok_or_else(|| fail(format!("nothing seen within {STEP_WAIT:?}")))?;
        let took = started.elapsed();
        say(format!(
            "        -> {outcome} after {:.2} s",
            took.as_secs_f64()
        ));
        reports.push(StepReport {
            what: step.what,
            outcome,
            took,
        });
        wait_until_still(demo, robot, step.what).await?;
    }
    Ok(reports)
}

async fn wait_outcome(
    events: &mut broadcast::Receiver<StoredEvent>,
    robot: &str,
    expect: Expect,
) -> Option<String> {
    let deadline = tokio::time::Instant::now() + STEP_WAIT;
    let mut sent_to = None;
    loop {
        match tokio::time::timeout_at(deadline, events.recv()).await {
            Ok(Ok(e)) if e.robot == robot => {
                if let Some(outcome) = expect.see(&e, &mut sent_to) {
                    return Some(outcome);
                }
            }
            Ok(Ok(_)) | Ok(Err(broadcast::error::RecvError::Lagged(_))) => {}
            _ => return None,
        }
    }
}

/// Waits until the robot is tared, untouched and not moving, so the next
/// touch is recognized on its own. The node reports its state at 10 Hz;
/// this checks the gateway's copy at that pace.
async fn wait_until_still(demo: &Demo, robot: &str, what: &'static str) -> Result<(), DemoError> {
    let deadline = Instant::now() + STEP_WAIT;
    loop {
        let still = demo
            .book
            .lock()
            .ok()
            .and_then(|b| b.robot(robot).and_then(|r| r.state.clone()))
            .is_some_and(|s| {
                s.tared && !s.touched && s.velocity_mps.iter().all(|v| v.abs() < 1e-6)
            });
        if still {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(DemoError::Tour {
                step: 0,
                what,
                why: format!("{robot} did not come to rest"),
            });
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
