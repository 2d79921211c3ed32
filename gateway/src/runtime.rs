//! The gateway on Zenoh: watches every robot node, turns their gestures into
//! goals through the [`RobotBook`], and publishes what happened.
//!
//! Presence comes from the nodes' liveliness tokens (a node whose process
//! dies loses its token as soon as its link closes); the gateway declares its
//! own token, which the nodes watch as the deadman of the goals it sends.

use crate::config::GatewayConfig;
use crate::robots::{Action, HistoryEvent, RobotBook};
use haptic_proto::keys;
use haptic_proto::msg::{self, CommandEvent, EmergencyEvent, GoalStatus, RobotState};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};
use tokio::sync::{broadcast, oneshot};
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;

/// Why the gateway could not run.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error(transparent)]
    Config(#[from] crate::config::GatewayConfigError),
    #[error("zenoh: {0}")]
    Zenoh(String),
}

fn zerr(e: impl std::fmt::Display) -> GatewayError {
    GatewayError::Zenoh(e.to_string())
}

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// What a running gateway shares with its callers (the HTTP layer, tests).
#[derive(Debug, Clone)]
pub struct Running {
    pub locators: Vec<String>,
    pub book: Arc<Mutex<RobotBook>>,
    /// Every history event, as it happens.
    pub events: broadcast::Sender<HistoryEvent>,
}

#[derive(Debug)]
pub struct GatewayOptions {
    pub config: GatewayConfig,
    pub zenoh: zenoh::Config,
}

/// Runs the gateway until `shutdown` resolves.
pub async fn run(
    opts: GatewayOptions,
    ready: Option<oneshot::Sender<Running>>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), GatewayError> {
    let workspace = opts.config.validate()?;
    let id = opts.config.gateway_id.clone();
    let book = Arc::new(Mutex::new(RobotBook::new(
        &id,
        workspace,
        opts.config.goal_speed_mps,
    )));
    let (events, _) = broadcast::channel::<HistoryEvent>(4096);

    let session = zenoh::open(opts.zenoh).await.map_err(zerr)?;
    let robots_alive = session
        .liveliness()
        .declare_subscriber(keys::all_robots("alive"))
        .history(true)
        .await
        .map_err(zerr)?;
    let commands = session
        .declare_subscriber(keys::all_robots("command"))
        .await
        .map_err(zerr)?;
    let states = session
        .declare_subscriber(keys::all_robots("state"))
        .await
        .map_err(zerr)?;
    let emergencies = session
        .declare_subscriber(keys::all_robots("emergency"))
        .await
        .map_err(zerr)?;
    let statuses = session
        .declare_subscriber(keys::all_robots("goal/status"))
        .await
        .map_err(zerr)?;
    let token = session
        .liveliness()
        .declare_token(keys::gateway_alive(&id))
        .await
        .map_err(zerr)?;

    let locators: Vec<String> = session
        .info()
        .locators()
        .await
        .iter()
        .map(|l| l.to_string())
        .collect();
    tracing::info!(gateway = %id, ?locators, "gateway running");
    if let Some(ready) = ready {
        let _ = ready.send(Running {
            locators,
            book: book.clone(),
            events: events.clone(),
        });
    }

    let act = |actions: Vec<Action>| {
        let session = session.clone();
        let events = events.clone();
        async move {
            for a in actions {
                match a {
                    Action::SendGoal { robot, goal } => {
                        let put = session
                            .put(keys::goal(&robot), msg::encode(&goal))
                            .encoding(Encoding::APPLICATION_JSON)
                            .priority(Priority::InteractiveHigh)
                            .congestion_control(CongestionControl::Block);
                        if let Err(e) = put.await {
                            tracing::warn!(robot, "sending a goal: {e}");
                        }
                    }
                    Action::Record(e) => {
                        tracing::info!(robot = %e.robot, kind = e.kind.as_str(), detail = %e.detail, "event");
                        let _ = events.send(e);
                    }
                }
            }
        }
    };
    let with_book = |f: &dyn Fn(&mut RobotBook) -> Vec<Action>| {
        book.lock().map(|mut b| f(&mut b)).unwrap_or_default()
    };

    let work = async {
        loop {
            tokio::select! {
                Ok(s) = robots_alive.recv_async() => {
                    if let Some(robot) = keys::robot_of(s.key_expr().as_str()) {
                        let online = s.kind() == SampleKind::Put;
                        act(with_book(&|b| b.presence(robot, online, now_s()))).await;
                    }
                }
                Ok(s) = states.recv_async() => {
                    match msg::decode::<RobotState>(&s.payload().to_bytes()) {
                        Ok(st) => act(with_book(&|b| b.state(st.clone(), now_s()))).await,
                        Err(e) => tracing::warn!(key = %s.key_expr(), "state ignored: {e}"),
                    }
                }
                Ok(s) = commands.recv_async() => {
                    match msg::decode::<CommandEvent>(&s.payload().to_bytes()) {
                        Ok(c) => act(with_book(&|b| b.command(&c, now_s()))).await,
                        Err(e) => tracing::warn!(key = %s.key_expr(), "command ignored: {e}"),
                    }
                }
                Ok(s) = emergencies.recv_async() => {
                    match msg::decode::<EmergencyEvent>(&s.payload().to_bytes()) {
                        Ok(e) => act(with_book(&|b| b.emergency(&e, now_s()))).await,
                        Err(e) => tracing::warn!(key = %s.key_expr(), "emergency ignored: {e}"),
                    }
                }
                Ok(s) = statuses.recv_async() => {
                    match msg::decode::<GoalStatus>(&s.payload().to_bytes()) {
                        Ok(g) => act(with_book(&|b| b.goal_status(&g, now_s()))).await,
                        Err(e) => tracing::warn!(key = %s.key_expr(), "goal status ignored: {e}"),
                    }
                }
                else => break,
            }
        }
    };
    tokio::select! {
        _ = shutdown => {}
        _ = work => {}
    }
    let _ = token.undeclare().await;
    session.close().await.map_err(zerr)?;
    tracing::info!(gateway = %id, "gateway stopped");
    Ok(())
}
