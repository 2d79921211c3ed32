//! The live robot node: the sensing loop on its own thread, and the Zenoh
//! session around it. This is the only part of the crate that does I/O.
//!
//! ```text
//!  zenoh subscribers/queryables ──LoopInput──> sensing thread (Control::tick at 1 kHz)
//!                                               │ safety events (unbounded) ──> RealTime publishers
//!                                               │ telemetry (batched every 20 ms, bounded, dropped when full) ──> Data publishers
//!                                               └ Shared { state, config } <── queryables
//! ```
//!
//! The loop never waits on the network: it polls its inputs, and its
//! outputs go into channels it never blocks on. An emergency halts the arm
//! inside the tick, before its event is even queued.

pub mod sensing;

use crate::arm::{ArmLimits, SimArm};
use crate::control::{Control, Event};
use haptic_core::config::{NodeConfig, SourceKind};
use haptic_core::math::Vec3;
use haptic_core::rng::Rng;
use haptic_core::sensors::SensorLayout;
use haptic_core::sim::scenario::{Scenario, Touch};
use haptic_core::sim::{SensorErrors, SimArmor};
use haptic_core::trace::{TraceReader, TraceWriter};
use haptic_proto::msg::{self, NodeConfigDoc, Pose, Reply};
use haptic_proto::{SCHEMA_VERSION, keys};
use sensing::{LoopInput, LoopIo, Shared, Source};
use std::future::Future;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc as std_mpsc};
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;

/// Why the node could not run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Config(#[from] haptic_core::config::ConfigError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("{what}: {source}")]
    Io {
        what: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Setup(String),
}

fn zerr(e: impl std::fmt::Display) -> NodeError {
    NodeError::Zenoh(e.to_string())
}

/// Everything `run` needs.
#[derive(Debug)]
pub struct NodeOptions {
    pub config: NodeConfig,
    pub zenoh: zenoh::Config,
    /// Record every tick's readings here, in the replay CSV format.
    pub record: Option<PathBuf>,
}

/// Handles the running node exposes (for tests and the demo).
#[derive(Debug, Clone)]
pub struct Running {
    /// Where the node's Zenoh session listens.
    pub locators: Vec<String>,
}

/// Builds the sensor source named in the configuration.
fn make_source(
    config: &NodeConfig,
    setup: &haptic_core::config::NodeSetup,
) -> Result<Source, NodeError> {
    Ok(match config.node.source {
        SourceKind::Sim => {
            let s = &config.sim;
            let errors = SensorErrors {
                noise_n: s.noise_n,
                bias_n: s.bias_n,
                gain_error: s.gain_error,
                ..SensorErrors::default()
            };
            let mut rng = Rng::seed(s.seed ^ 0x5EED);
            let mut playing = Vec::new();
            if let Some(path) = &s.startup_scenario {
                let text = std::fs::read_to_string(path).map_err(|source| NodeError::Io {
                    what: format!("reading the start-up scenario {path}"),
                    source,
                })?;
                let scenario = Scenario::from_toml(&text, path)
                    .map_err(|e| NodeError::Setup(e.to_string()))?;
                let mut t = scenario.lead_in_s;
                for (i, ep) in scenario.episodes.iter().enumerate() {
                    let touch = Touch::resolve(&ep.touch, &setup.shell, &mut rng)
                        .map_err(|e| NodeError::Setup(format!("{path}: episode[{i}]: {e}")))?;
                    let d = touch.duration();
                    playing.push((t, touch));
                    t += d + scenario.gap_s;
                }
            }
            Source::Sim {
                armor: SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, s.seed),
                shell: setup.shell.clone(),
                rng,
                playing,
            }
        }
        SourceKind::Replay => {
            let path = config.node.replay_file.clone().unwrap_or_default();
            let file = std::fs::File::open(&path).map_err(|source| NodeError::Io {
                what: format!("opening the replay trace {path}"),
                source,
            })?;
            let six = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
            let reader =
                TraceReader::new(std::io::BufReader::new(file), setup.solver.channels(), six)
                    .map_err(|e| NodeError::Setup(format!("{path}: {e}")))?;
            Source::Replay {
                reader,
                offset: None,
                pending: None,
                done: false,
            }
        }
        SourceKind::Zenoh => Source::Zenoh { latest: None },
    })
}

fn make_arm(config: &NodeConfig) -> SimArm {
    let a = &config.arm;
    SimArm::new(
        ArmLimits {
            max_speed_mps: a.max_speed_mps,
            max_accel_mps2: a.max_accel_mps2,
            max_angular_speed_rad_s: a.max_angular_speed_rad_s,
            bounds_min_m: Vec3::from(a.bounds_min_m),
            bounds_max_m: Vec3::from(a.bounds_max_m),
        },
        Pose {
            position_m: a.home_position_m,
            rpy_rad: a.home_rpy_rad,
        },
    )
}

/// Runs the node until `shutdown` resolves. `ready` receives the session's
/// locators once everything is declared.
pub async fn run(
    opts: NodeOptions,
    ready: Option<oneshot::Sender<Running>>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), NodeError> {
    let config = opts.config;
    let setup = config.validate()?;
    let robot = config.node.robot_id.clone();
    let source = make_source(&config, &setup)?;
    let record = match &opts.record {
        Some(path) => {
            let file = std::fs::File::create(path).map_err(|source| NodeError::Io {
                what: format!("creating {}", path.display()),
                source,
            })?;
            let six = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
            Some(
                TraceWriter::new(std::io::BufWriter::new(file), setup.solver.channels(), six)
                    .map_err(|source| NodeError::Io {
                        what: format!("writing {}", path.display()),
                        source,
                    })?,
            )
        }
        None => None,
    };
    let mut control = Control::new(
        config.clone(),
        setup,
        Box::new(make_arm(&config)),
        source.name(),
    );
    let initial_state = control.state(0.0);

    let session = zenoh::open(opts.zenoh).await.map_err(zerr)?;
    let json = || Encoding::APPLICATION_JSON;
    let emergency_pub = session
        .declare_publisher(keys::emergency(&robot))
        .encoding(json())
        .priority(Priority::RealTime)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .await
        .map_err(zerr)?;
    let command_pub = session
        .declare_publisher(keys::command(&robot))
        .encoding(json())
        .priority(Priority::InteractiveHigh)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .await
        .map_err(zerr)?;
    let goal_status_pub = session
        .declare_publisher(keys::goal_status(&robot))
        .encoding(json())
        .priority(Priority::InteractiveHigh)
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(zerr)?;
    let telemetry = |key: String| {
        session
            .declare_publisher(key)
            .encoding(json())
            .priority(Priority::Data)
            .congestion_control(CongestionControl::Drop)
    };
    let contact_pub = telemetry(keys::contact(&robot)).await.map_err(zerr)?;
    let state_pub = telemetry(keys::state(&robot)).await.map_err(zerr)?;
    let wrench_pub = telemetry(keys::wrench(&robot)).await.map_err(zerr)?;

    let (input_tx, input_rx) = std_mpsc::channel::<LoopInput>();
    let (safety_tx, mut safety_rx) = mpsc::unbounded_channel::<Event>();
    let (telemetry_tx, mut telemetry_rx) = mpsc::channel::<Vec<Event>>(64);
    let shared = Arc::new(Mutex::new(Shared {
        state: initial_state,
        config: config.clone(),
    }));
    let stop = Arc::new(AtomicBool::new(false));

    // Inputs from the network, into the loop.
    let forward = |tx: std_mpsc::Sender<LoopInput>, what: &'static str| {
        move |bytes: &[u8], f: &dyn Fn(&[u8]) -> Result<LoopInput, msg::DecodeError>| match f(bytes)
        {
            Ok(input) => {
                let _ = tx.send(input);
            }
            Err(e) => tracing::warn!("{what} ignored: {e}"),
        }
    };
    let goal_sub = session
        .declare_subscriber(keys::goal(&robot))
        .await
        .map_err(zerr)?;
    let touch_sub = session
        .declare_subscriber(keys::touch(&robot))
        .await
        .map_err(zerr)?;
    let sensors_sub = session
        .declare_subscriber(keys::sensors(&robot))
        .await
        .map_err(zerr)?;
    let gateways = session
        .liveliness()
        .declare_subscriber(keys::all_gateways_alive())
        .history(true)
        .await
        .map_err(zerr)?;
    let state_q = session
        .declare_queryable(keys::state(&robot))
        .await
        .map_err(zerr)?;
    let config_q = session
        .declare_queryable(keys::config(&robot))
        .await
        .map_err(zerr)?;
    let reset_q = session
        .declare_queryable(keys::reset(&robot))
        .await
        .map_err(zerr)?;
    let token = session
        .liveliness()
        .declare_token(keys::robot_alive(&robot))
        .await
        .map_err(zerr)?;

    let loop_handle = {
        let io = LoopIo {
            inputs: input_rx,
            safety: safety_tx,
            telemetry: telemetry_tx,
            shared: shared.clone(),
            stop: stop.clone(),
            record,
        };
        std::thread::Builder::new()
            .name(format!("sensing-{robot}"))
            .spawn(move || sensing::run_loop(control, source, io))
            .map_err(|source| NodeError::Io {
                what: "starting the sensing thread".into(),
                source,
            })?
    };

    let locators: Vec<String> = session
        .info()
        .locators()
        .await
        .iter()
        .map(|l| l.to_string())
        .collect();
    tracing::info!(robot = %robot, ?locators, "node running");
    if let Some(ready) = ready {
        let _ = ready.send(Running { locators });
    }

    // Three independent tasks: a publisher stalled by a slow subscriber
    // (blocking congestion control) must delay neither the telemetry nor
    // the answers to resets and queries, and none of them touches the loop.
    let safety_task = tokio::spawn(async move {
        while let Some(e) = safety_rx.recv().await {
            // Logged after the fact: the arm was halted in the tick that
            // detected it, before this event was even queued.
            match &e {
                Event::Emergency(m) if m.state == msg::EmergencyState::Raised => tracing::warn!(
                    cause = ?m.cause,
                    stamp_s = m.header.stamp_s,
                    "emergency stop: arm halted"
                ),
                Event::Emergency(m) => tracing::info!(by = ?m.reset_by, "emergency cleared"),
                Event::GoalStatus(g) if g.state != msg::GoalState::Active => {
                    tracing::info!(goal = %g.goal_id, state = ?g.state, reason = ?g.reason, "goal finished")
                }
                _ => {}
            }
            let r = match &e {
                Event::Emergency(m) => emergency_pub.put(msg::encode(m)).await,
                Event::Command(m) => command_pub.put(msg::encode(m)).await,
                Event::GoalStatus(m) => goal_status_pub.put(msg::encode(m)).await,
                _ => Ok(()),
            };
            if let Err(e) = r {
                tracing::warn!("publishing: {e}");
            }
        }
    });
    let telemetry_task = tokio::spawn(async move {
        while let Some(batch) = telemetry_rx.recv().await {
            for e in batch {
                let r = match &e {
                    Event::Contact(m) => contact_pub.put(msg::encode(m)).await,
                    Event::State(m) => state_pub.put(msg::encode(m)).await,
                    Event::Wrench(m) => wrench_pub.put(msg::encode(m)).await,
                    _ => Ok(()),
                };
                if let Err(e) = r {
                    tracing::debug!("telemetry: {e}");
                }
            }
        }
    });

    let robot_q = robot.clone();
    let inputs_task = tokio::spawn(async move {
        let robot = robot_q;
        let goal_in = forward(input_tx.clone(), "goal");
        let touch_in = forward(input_tx.clone(), "virtual touch");
        let sensors_in = forward(input_tx.clone(), "sensor sample");
        loop {
            tokio::select! {
                Ok(s) = goal_sub.recv_async() => goal_in(&s.payload().to_bytes(), &|b| msg::decode::<msg::Goal>(b).map(LoopInput::Goal)),
                Ok(s) = touch_sub.recv_async() => touch_in(&s.payload().to_bytes(), &|b| msg::decode::<msg::TouchRequest>(b).map(|t| LoopInput::Touch(t.touch))),
                Ok(s) = sensors_sub.recv_async() => sensors_in(&s.payload().to_bytes(), &|b| msg::decode::<msg::SensorSample>(b).map(|t| LoopInput::Sensors(t.readings))),
                Ok(s) = gateways.recv_async() => {
                    if let Some(id) = keys::gateway_of(s.key_expr().as_str()) {
                        let alive = s.kind() == SampleKind::Put;
                        tracing::info!(gateway = id, alive, "gateway presence");
                        let _ = input_tx.send(LoopInput::Gateway { id: id.to_owned(), alive });
                    }
                }
                Ok(q) = state_q.recv_async() => {
                    let state = shared.lock().map(|s| s.state.clone()).ok();
                    if let Some(state) = state {
                        let _ = q.reply(q.key_expr().clone(), msg::encode(&state)).encoding(json()).await;
                    }
                }
                Ok(q) = config_q.recv_async() => {
                    let reply = match q.payload() {
                        None => {
                            let cfg = shared.lock().map(|s| s.config.clone()).ok();
                            cfg.map(|c| msg::encode(&NodeConfigDoc {
                                header: msg::Header::new(&robot, 0, haptic_runtime::wall_clock_s()),
                                config: c.sensing(),
                            }))
                        }
                        Some(p) => Some(msg::encode(&apply_config(&p.to_bytes(), &input_tx).await)),
                    };
                    if let Some(bytes) = reply {
                        let _ = q.reply(q.key_expr().clone(), bytes).encoding(json()).await;
                    }
                }
                Ok(q) = reset_q.recv_async() => {
                    let r = match q.payload().map(|p| msg::decode::<msg::ResetRequest>(&p.to_bytes())) {
                        None => Reply::refused("a reset needs a ResetRequest payload"),
                        Some(Err(e)) => Reply::refused(e.to_string()),
                        Some(Ok(req)) => {
                            let (tx, rx) = oneshot::channel();
                            let _ = input_tx.send(LoopInput::Reset(req, tx));
                            match tokio::time::timeout(Duration::from_secs(1), rx).await {
                                Ok(Ok(r)) => r,
                                _ => Reply::refused("the sensing loop did not answer"),
                            }
                        }
                    };
                    let _ = q.reply(q.key_expr().clone(), msg::encode(&r)).encoding(json()).await;
                }
                else => break,
            }
        }
    });

    shutdown.await;
    stop.store(true, Ordering::Relaxed);
    let _ = tokio::task::spawn_blocking(move || loop_handle.join()).await;
    // The loop has dropped its senders: the publishers drain and end.
    inputs_task.abort();
    let _ = tokio::time::timeout(Duration::from_secs(2), safety_task).await;
    let _ = tokio::time::timeout(Duration::from_secs(2), telemetry_task).await;
    let _ = token.undeclare().await;
    session.close().await.map_err(zerr)?;
    tracing::info!(robot = %robot, "node stopped");
    Ok(())
}

/// Decodes a configuration update and has the loop apply it.
async fn apply_config(bytes: &[u8], input_tx: &std_mpsc::Sender<LoopInput>) -> Reply {
    let update = match msg::decode::<msg::ConfigUpdate>(bytes) {
        Ok(u) => u,
        Err(e) => return Reply::refused(e.to_string()),
    };
    let (tx, rx) = oneshot::channel();
    let _ = input_tx.send(LoopInput::Config(Box::new(update.config), tx));
    match tokio::time::timeout(Duration::from_secs(1), rx).await {
        Ok(Ok(r)) => {
            tracing::info!(by = %update.by, accepted = r.accepted, reason = ?r.reason, "configuration update");
            r
        }
        _ => Reply {
            schema: SCHEMA_VERSION,
            accepted: false,
            reason: Some("the sensing loop did not answer".into()),
        },
    }
}
