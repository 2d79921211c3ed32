//! The gateway on Zenoh: watches every robot node, turns their gestures into
//! goals through the [`RobotBook`], and publishes what happened.
//!
//! Presence comes from the nodes' liveliness tokens (a node whose process
//! dies loses its token as soon as its link closes); the gateway declares its
//! own token, which the nodes watch as the deadman of the goals it sends.

use crate::config::GatewayConfig;
use crate::history::{History, StoredEvent};
use crate::http::{AppState, Outbound, record};
use crate::robots::{Action, RobotBook};
use haptic_proto::keys;
use haptic_proto::msg::{self, CommandEvent, EmergencyEvent, GoalStatus, RobotState};
use haptic_runtime::wall_clock_s;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;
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
    #[error(transparent)]
    History(#[from] crate::history::HistoryError),
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error("binding the HTTP API on {addr}: {source}")]
    Bind {
        addr: String,
        source: std::io::Error,
    },
}

fn zerr(e: impl std::fmt::Display) -> GatewayError {
    GatewayError::Zenoh(e.to_string())
}

/// What a running gateway shares with its callers (tests, the demo).
#[derive(Debug, Clone)]
pub struct Running {
    pub locators: Vec<String>,
    /// Where the HTTP API listens.
    pub http_addr: std::net::SocketAddr,
    pub book: Arc<Mutex<RobotBook>>,
    /// Every history event, as it is stored.
    pub events: broadcast::Sender<StoredEvent>,
    /// The same, serialized, as the event stream's clients receive them
    /// (its receiver count is the number of stream clients).
    pub sse: broadcast::Sender<crate::sse::Frame>,
}

#[derive(Debug)]
pub struct GatewayOptions {
    pub config: GatewayConfig,
    pub zenoh: zenoh::Config,
    /// The API token; `None` reads it from the variable named by
    /// `http.token_env` (without either, write requests are refused).
    pub token: Option<String>,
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
    let (events, _) = broadcast::channel::<StoredEvent>(4096);
    let (sse, _) = broadcast::channel::<crate::sse::Frame>(4096);
    // About 2 s of 10 robots' live views: a browser further behind skips.
    let (live, _) = broadcast::channel::<crate::sse::Frame>(1024);
    let history = History::open(std::path::Path::new(&opts.config.history.database))?;
    let pruned = history.prune(wall_clock_s() - opts.config.history.retention_days * 86_400.0)?;
    if pruned > 0 {
        tracing::info!(pruned, "old history events deleted");
    }
    let token = opts
        .token
        .or_else(|| opts.config.http.token.clone())
        .or_else(|| std::env::var(&opts.config.http.token_env).ok())
        .filter(|t| !t.is_empty());
    if token.is_none() {
        tracing::warn!(var = %opts.config.http.token_env, "no API token: write requests will be refused");
    }
    let (outbound_tx, mut outbound_rx) = tokio::sync::mpsc::channel::<Outbound>(256);
    let (closing_tx, closing_rx) = tokio::sync::watch::channel(false);
    let store = crate::store::ConfigStore::open(
        std::path::Path::new(&opts.config.config_store),
        crate::store::SharedConfig {
            workspace: opts.config.workspace.clone(),
            node: haptic_proto::config::SensingConfig::default(),
        },
    )?;
    // A stored configuration (edited through the API) wins over the file's.
    let workspace = crate::store::validate(store.config())?;
    if let Ok(mut b) = book.lock() {
        b.set_workspace(workspace);
    }
    let state = AppState {
        store: Arc::new(Mutex::new(store)),
        closing: closing_rx,
        book: book.clone(),
        history: Arc::new(Mutex::new(history)),
        events: events.clone(),
        outbound: outbound_tx,
        token: token.map(Into::into),
        live: live.clone(),
        sse: sse.clone(),
    };
    let bind_err = |source| GatewayError::Bind {
        addr: opts.config.http.listen.clone(),
        source,
    };
    let listener = tokio::net::TcpListener::bind(&opts.config.http.listen)
        .await
        .map_err(bind_err)?;
    let http_addr = listener.local_addr().map_err(bind_err)?;
    let router = crate::http::app(
        state.clone(),
        opts.config.http.max_body_bytes,
        Duration::from_secs_f64(opts.config.http.request_timeout_s),
    );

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
    let contacts = session
        .declare_subscriber(keys::all_robots("contact"))
        .await
        .map_err(zerr)?;
    let wrenches = session
        .declare_subscriber(keys::all_robots("wrench"))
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
    let liveliness = session
        .liveliness()
        .declare_token(keys::gateway_alive(&id))
        .await
        .map_err(zerr)?;

    let (http_stop_tx, http_stop_rx) = oneshot::channel::<()>();
    let http_task = tokio::spawn(async move {
        let served = axum::serve(listener, router)
            .with_graceful_shutdown(async {
                let _ = http_stop_rx.await;
            })
            .await;
        if let Err(e) = served {
            tracing::error!("HTTP server: {e}");
        }
    });

    let keep_alive_task = tokio::spawn(crate::sse::keep_alive(vec![sse.clone(), live.clone()]));

    // Retention: old events go every hour, not only at start-up.
    let retention_s = opts.config.history.retention_days * 86_400.0;
    let prune_history = state.history.clone();
    let prune_task = tokio::spawn(async move {
        let mut every = tokio::time::interval(Duration::from_secs(3600));
        every.tick().await;
        loop {
            every.tick().await;
            let pruned = prune_history
                .lock()
                .map_err(|e| e.to_string())
                .and_then(|h| {
                    h.prune(wall_clock_s() - retention_s)
                        .map_err(|e| e.to_string())
                });
            match pruned {
                Ok(0) => {}
                Ok(n) => tracing::info!(pruned = n, "old history events deleted"),
                Err(e) => tracing::error!("pruning the history: {e}"),
            }
        }
    });

    // Requests from the HTTP side, carried out on Zenoh.
    let outbound_session = session.clone();
    let outbound_task = tokio::spawn(async move {
        while let Some(o) = outbound_rx.recv().await {
            match o {
                Outbound::Goal { robot, goal } => put_goal(&outbound_session, &robot, &goal).await,
                Outbound::Touch { robot, touch } => {
                    let req = msg::TouchRequest {
                        schema: haptic_proto::SCHEMA_VERSION,
                        touch,
                    };
                    if let Err(e) = outbound_session
                        .put(keys::touch(&robot), msg::encode(&req))
                        .await
                    {
                        tracing::warn!(robot, "sending a touch: {e}");
                    }
                }
                Outbound::Reset {
                    robot,
                    by,
                    reason,
                    reply,
                } => {
                    let req = msg::ResetRequest {
                        schema: haptic_proto::SCHEMA_VERSION,
                        by,
                        reason,
                    };
                    let _ = reply.send(ask_reset(&outbound_session, &robot, &req).await);
                }
                Outbound::Config {
                    update,
                    robots,
                    reply,
                } => {
                    let mut acks = std::collections::BTreeMap::new();
                    for robot in robots {
                        let r = ask(
                            &outbound_session,
                            &keys::config(&robot),
                            msg::encode(&update),
                        )
                        .await;
                        acks.insert(robot, r);
                    }
                    let _ = reply.send(acks);
                }
            }
        }
    });

    let locators: Vec<String> = session
        .info()
        .locators()
        .await
        .iter()
        .map(|l| l.to_string())
        .collect();
    tracing::info!(gateway = %id, ?locators, http = %http_addr, "gateway running");
    if let Some(ready) = ready {
        let _ = ready.send(Running {
            locators,
            http_addr,
            book: book.clone(),
            events: events.clone(),
            sse: sse.clone(),
        });
    }

    let act = |actions: Vec<Action>| {
        let session = session.clone();
        let state = state.clone();
        async move {
            for a in actions {
                match a {
                    Action::SendGoal { robot, goal } => put_goal(&session, &robot, &goal).await,
                    Action::Record(e) => {
                        tracing::info!(robot = %e.robot, kind = e.kind.as_str(), detail = %e.detail, "event");
                        record(&state, &e);
                    }
                }
            }
        }
    };
    let with_book = |f: &dyn Fn(&mut RobotBook) -> Vec<Action>| {
        book.lock().map(|mut b| f(&mut b)).unwrap_or_default()
    };

    // Only this task touches the decimator; a send without any live client
    // is not an error.
    let mut decimator = crate::live::Decimator::new();
    // Formatted only when a browser is watching.
    let forward = |m: Option<crate::live::LiveMsg>| {
        if let Some(m) = m.filter(|_| live.receiver_count() > 0) {
            let json = serde_json::to_string(&m).unwrap_or_default();
            let _ = live.send(crate::sse::Frame::new(
                None,
                Some(m.robot()),
                m.kind(),
                &json,
            ));
        }
    };
    let work = async {
        loop {
            tokio::select! {
                Ok(s) = robots_alive.recv_async() => {
                    if let Some(robot) = keys::robot_of(s.key_expr().as_str()) {
                        let online = s.kind() == SampleKind::Put;
                        if !online {
                            decimator.forget(robot);
                        }
                        act(with_book(&|b| b.presence(robot, online, wall_clock_s()))).await;
                    }
                }
                Ok(s) = states.recv_async() => {
                    match msg::decode::<RobotState>(&s.payload().to_bytes()) {
                        Ok(st) => {
                            forward(decimator.state(&st));
                            act(with_book(&|b| b.state(st.clone(), wall_clock_s()))).await;
                        }
                        Err(e) => tracing::warn!(key = %s.key_expr(), "state ignored: {e}"),
                    }
                }
                Ok(s) = contacts.recv_async() => {
                    match msg::decode::<msg::ContactEvent>(&s.payload().to_bytes()) {
                        Ok(c) => {
                            forward(decimator.contact(&c));
                            let _ = with_book(&|b| { b.contact(c.clone(), wall_clock_s()); Vec::new() });
                        }
                        Err(e) => tracing::warn!(key = %s.key_expr(), "contact ignored: {e}"),
                    }
                }
                Ok(s) = wrenches.recv_async() => {
                    match msg::decode::<msg::WrenchEvent>(&s.payload().to_bytes()) {
                        Ok(w) => forward(decimator.wrench(&w)),
                        Err(e) => tracing::warn!(key = %s.key_expr(), "wrench ignored: {e}"),
                    }
                }
                Ok(s) = commands.recv_async() => {
                    match msg::decode::<CommandEvent>(&s.payload().to_bytes()) {
                        Ok(c) => {
                            forward(Some(crate::live::Decimator::command(&c)));
                            act(with_book(&|b| b.command(&c, wall_clock_s()))).await;
                        }
                        Err(e) => tracing::warn!(key = %s.key_expr(), "command ignored: {e}"),
                    }
                }
                Ok(s) = emergencies.recv_async() => {
                    match msg::decode::<EmergencyEvent>(&s.payload().to_bytes()) {
                        Ok(e) => act(with_book(&|b| b.emergency(&e, wall_clock_s()))).await,
                        Err(e) => tracing::warn!(key = %s.key_expr(), "emergency ignored: {e}"),
                    }
                }
                Ok(s) = statuses.recv_async() => {
                    match msg::decode::<GoalStatus>(&s.payload().to_bytes()) {
                        Ok(g) => act(with_book(&|b| b.goal_status(&g, wall_clock_s()))).await,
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
    let _ = closing_tx.send(true);
    let _ = http_stop_tx.send(());
    let _ = tokio::time::timeout(Duration::from_secs(5), http_task).await;
    outbound_task.abort();
    prune_task.abort();
    keep_alive_task.abort();
    let _ = liveliness.undeclare().await;
    session.close().await.map_err(zerr)?;
    tracing::info!(gateway = %id, "gateway stopped");
    Ok(())
}

async fn put_goal(session: &zenoh::Session, robot: &str, goal: &msg::Goal) {
    let put = session
        .put(keys::goal(robot), msg::encode(goal))
        .encoding(Encoding::APPLICATION_JSON)
        .priority(Priority::InteractiveHigh)
        .congestion_control(CongestionControl::Block);
    if let Err(e) = put.await {
        tracing::warn!(robot, "sending a goal: {e}");
    }
}

/// Asks a node to reset its emergency stop.
async fn ask_reset(session: &zenoh::Session, robot: &str, req: &msg::ResetRequest) -> msg::Reply {
    ask(session, &keys::reset(robot), msg::encode(req)).await
}

/// A query with a payload to a node; its first reply answers.
async fn ask(session: &zenoh::Session, key: &str, payload: Vec<u8>) -> msg::Reply {
    let get = session
        .get(key)
        .payload(payload)
        .timeout(Duration::from_secs(2));
    let replies = match get.await {
        Ok(r) => r,
        Err(e) => return msg::Reply::refused(format!("asking the robot: {e}")),
    };
    match replies.recv_async().await {
        Ok(reply) => match reply.result() {
            Ok(sample) => msg::decode::<msg::Reply>(&sample.payload().to_bytes())
                .unwrap_or_else(|e| msg::Reply::refused(format!("the robot's answer: {e}"))),
            Err(e) => msg::Reply::refused(format!(
                "the robot answered an error: {:?}",
                e.payload().try_to_string()
            )),
        },
        Err(_) => msg::Reply::refused("the robot did not answer"),
    }
}

/// Where the gateway's API and Zenoh session are, and how to watch them:
/// what `haptic-gateway` (and the demo) print once ready.
pub fn where_to_look(http_addr: std::net::SocketAddr, zenoh: &[String]) -> Vec<String> {
    let http = format!("http://{http_addr}");
    vec![
        format!("  dashboard  {http}/"),
        format!("  HTTP API   {http}/api/v1/robots   (OpenAPI: {http}/api/v1/openapi.json)"),
        format!(
            "  events     curl -N {http}/api/v1/events/stream   (history: {http}/api/v1/events)"
        ),
        format!(
            "  zenoh      {}   (key expressions haptic/v1/**)",
            zenoh.join(" ")
        ),
    ]
}
