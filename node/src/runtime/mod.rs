//! The live robot node: the sensing loop on its own thread, and the Zenoh
//! session around it. This is the only part of the crate that does I/O.
//!
//! ```text
//!  zenoh subscribers/queryables ─ inbound (decoded once) ─LoopInput─> sensing thread (Control::tick at 1 kHz)
//!                                                                     │ safety events (unbounded) ──> outbound: Safety/Event publishers
//!                                                                     │ telemetry (batched every 20 ms, bounded, dropped when full) ──> Telemetry publishers
//!                                                                     └ Shared { state, config } <── queryables
//! ```
//!
//! - this module: the wiring (what is declared, from the key table in
//!   `haptic_proto::keys`) and the node's lifetime;
//! - [`sources`]: the sensor sources; [`sensing`]: the loop thread;
//! - [`inbound`]: subscribers and queryables, each payload decoded once
//!   into a [`sensing::LoopInput`] or answered;
//! - [`outbound`]: the publishing tasks.
//!
//! The loop never waits on the network: it polls its inputs, and its
//! outputs go into channels it never blocks on. An emergency halts the arm
//! inside the tick, before its event is even queued.

pub mod inbound;
pub mod netft;
pub mod outbound;
pub mod recorder;
pub mod ros2;
pub mod sensing;
pub mod sources;
pub mod tare_file;

use crate::arm::SimArm;
use crate::control::{Control, Event};
use haptic_core::config::NodeConfig;
use haptic_core::sensors::SensorLayout;
use haptic_core::trace::TraceWriter;
use haptic_proto::keys::{self, Party};
use haptic_runtime::zenoh::{Doing, publisher};
use sensing::{LoopInput, LoopIo, Shared};
use std::future::Future;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc as std_mpsc};
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};

/// Why the node could not run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Config(#[from] haptic_core::config::ConfigError),
    #[error(transparent)]
    Zenoh(#[from] haptic_runtime::zenoh::ZenohError),
    #[error("{what}")]
    Io {
        what: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Setup(String),
}

/// Everything `run` needs.
#[derive(Debug)]
pub struct NodeOptions {
    pub config: NodeConfig,
    pub zenoh: zenoh::Config,
    /// Record every tick's readings here, in the replay CSV format.
    pub record: Option<PathBuf>,
    /// Record the node as MCAP here (ROS 2 profile).
    pub record_mcap: Option<PathBuf>,
}

/// Handles the running node exposes (for tests and the demo).
#[derive(Debug, Clone)]
pub struct Running {
    /// Where the node's Zenoh session listens.
    pub locators: Vec<String>,
}

/// The recording of what the node senses, if asked for.
fn recorder(
    path: Option<&PathBuf>,
    layout: &SensorLayout,
    channels: usize,
) -> Result<Option<TraceWriter<std::io::BufWriter<std::fs::File>>>, NodeError> {
    let Some(path) = path else {
        return Ok(None);
    };
    let io = |what: &str, source| NodeError::Io {
        what: format!("{what} {}", path.display()),
        source,
    };
    let file = std::fs::File::create(path).map_err(|e| io("creating", e))?;
    let six = matches!(layout, SensorLayout::SixAxis { .. });
    TraceWriter::new(std::io::BufWriter::new(file), channels, six)
        .map(Some)
        .map_err(|e| io("writing", e))
}

/// Runs the node until `shutdown` resolves. `ready` receives the session's
/// locators once everything is declared.
pub async fn run(
    opts: NodeOptions,
    ready: Option<oneshot::Sender<Running>>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), NodeError> {
    let config = opts.config;
    let (setup, calibration) = crate::load_setup(&config)?;
    let robot = config.node.robot_id.clone();
    let source = sources::make_source(&config, &setup)?;
    let record = recorder(
        opts.record.as_ref(),
        setup.solver.layout(),
        setup.solver.channels(),
    )?;
    let control = Control::new(
        config.clone(),
        setup,
        Box::new(SimArm::from_config(&config.arm)),
        source.name(),
    )
    .with_boot((haptic_runtime::wall_clock_s() * 1e3) as u64)
    .with_calibration(calibration);
    let tare_path = config.node.tare_file.as_ref().map(PathBuf::from);
    let mut control = control.with_prior_bias(
        tare_path
            .as_deref()
            .and_then(|p| tare_file::load(p, &config)),
    );
    let tare_saver = match &tare_path {
        Some(p) => Some(
            tare_file::Saver::start(p.clone()).map_err(|source| NodeError::Io {
                what: "starting the tare file's thread".into(),
                source,
            })?,
        ),
        None => None,
    };
    let initial_state = control.state(0.0);

    let mut zconfig = opts.zenoh;
    if config.ros2.enabled {
        // The latched emergency state's advanced publisher stamps its
        // samples (as rmw_zenoh's sessions do).
        haptic_runtime::ros2::enable_timestamping(&mut zconfig)
            .doing("turning on the timestamps")?;
    }
    let _certificates = haptic_runtime::zenoh::watch_certificates(&zconfig);
    let session = zenoh::open(zconfig).await.doing("opening the session")?;
    // What the key table says a node puts, each with its key's delivery
    // class.
    let mut pubs = outbound::Publishers::default();
    for leaf in Party::Node.puts() {
        let key = leaf.of(&robot);
        let p = publisher(&session, key.clone(), leaf.delivery())
            .await
            .doing_with(|| format!("declaring the publisher on {key}"))?;
        pubs.insert(leaf, p);
    }
    let ros = match config.ros2.enabled {
        true => Some(Arc::new(
            ros2::Ros2::declare(&session, &config.ros2, &robot)
                .await
                .doing("declaring the ROS 2 topics")?,
        )),
        false => None,
    };
    if let Some(r) = &ros {
        pubs.with_ros2(r.clone());
    }
    let inputs = inbound::Inputs::declare(&session, &robot)
        .await
        .doing("declaring the node's subscribers and queryables")?;
    let token = session
        .liveliness()
        .declare_token(keys::robot_alive(&robot))
        .await
        .doing_with(|| format!("declaring the token {}", keys::robot_alive(&robot)))?;

    let (input_tx, input_rx) = std_mpsc::sync_channel::<LoopInput>(inbound::INPUT_QUEUE);
    let (safety_tx, safety_rx) = mpsc::unbounded_channel::<Event>();
    let (telemetry_tx, telemetry_rx) = mpsc::channel::<Vec<Event>>(64);
    let shared = Arc::new(Mutex::new(Shared {
        state: initial_state,
        config: config.clone(),
    }));
    let latest_pose = ros2::LatestPose::default();
    let _pose_input = match (&ros, &config.ros2.pose_topic) {
        (Some(r), Some(topic)) => Some(
            r.pose_input(&session, topic, latest_pose.clone())
                .await
                .doing_with(|| format!("subscribing to the arm's pose on {topic}"))?,
        ),
        _ => None,
    };
    let six_axis = matches!(
        control.pipeline().solver().layout(),
        SensorLayout::SixAxis { .. }
    );
    let (recorder, mcap) = match &opts.record_mcap {
        Some(path) => {
            let (r, tx) = recorder::Recorder::start(path, &config, six_axis)
                .map_err(|e| NodeError::Setup(e.to_string()))?;
            (Some(r), Some(tx))
        }
        None => (None, None),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let loop_handle = {
        let io = LoopIo {
            inputs: input_rx,
            safety: safety_tx,
            telemetry: telemetry_tx,
            shared: shared.clone(),
            stop: stop.clone(),
            record,
            mcap,
            arm_pose: _pose_input.as_ref().map(|_| latest_pose.clone()),
            tare_file: tare_saver.as_ref().map(|s| s.sender()),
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

    // Independent tasks: a publisher stalled by a slow subscriber (blocking
    // congestion control) must delay neither the telemetry nor the answers
    // to resets and queries, and none of them touches the loop.
    let pubs = Arc::new(pubs);
    let safety_task = tokio::spawn(outbound::safety(pubs.clone(), safety_rx));
    let telemetry_task = tokio::spawn(outbound::telemetry(pubs, telemetry_rx));
    let inputs_task = tokio::spawn(inputs.serve(robot.clone(), input_tx, shared));

    shutdown.await;
    stop.store(true, Ordering::Relaxed);
    let _ = tokio::task::spawn_blocking(move || loop_handle.join()).await;
    // The loop's queue is gone: the recording ends, the last bias is
    // written.
    if let Some(r) = recorder {
        let _ = tokio::task::spawn_blocking(move || r.finish()).await;
    }
    if let Some(s) = tare_saver {
        let _ = tokio::task::spawn_blocking(move || s.finish()).await;
    }
    // The loop has dropped its senders: the publishers drain and end.
    inputs_task.abort();
    let _ = tokio::time::timeout(Duration::from_secs(2), safety_task).await;
    let _ = tokio::time::timeout(Duration::from_secs(2), telemetry_task).await;
    let _ = token.undeclare().await;
    session.close().await.doing("closing the session")?;
    tracing::info!(robot = %robot, "node stopped");
    Ok(())
}
