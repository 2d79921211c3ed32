//! The gateway's wiring and lifetime: the Zenoh side (presence and every
//! robot's messages in, goals and requests out), the history, the HTTP
//! server, and the task that dispatches each decoded message through the
//! pure [`RobotBook`].
//!
//! ```text
//! zenoh subscribers (inbound::subscribed()) + robots' liveliness
//!   -> inbound::decode (once, identity from the key)
//!   -> dispatch task: RobotBook::handle (pure) -> actions
//!        Record   -> History (writer thread: append, then announce in id order
//!                    -> typed broadcast + SSE frames)
//!        SendGoal -> Outbound (a put, at once)
//!      live::Decimator -> live frames (only while a browser watches)
//! HTTP handlers -> RobotBook / Outbound (each request on its own, with its
//!   deadline) / History (reads on the blocking pool)
//! ```
//!
//! Presence comes from the nodes' liveliness tokens (a node whose process
//! dies loses its token as soon as its link closes), or, for a robot whose
//! token does not reach this gateway while its states do, from its states
//! ([`crate::witness`]); the gateway declares its own token, which the
//! nodes watch as the deadman of the goals it sends.

pub mod history;
pub mod inbound;
pub mod lease;
pub mod outbound;
pub mod pg;
pub mod ros2;
pub mod sse;
pub mod store;
pub mod tokens;

use crate::cell::Cell;
use crate::config::GatewayConfig;
use crate::http::AppState;
use crate::people::People;
use crate::robots::RobotBook;
use haptic_proto::api::Role;
use haptic_proto::config::SharedConfig;
use haptic_proto::events::StoredEvent;
use haptic_proto::keys;
use haptic_runtime::wall_clock_s;
use haptic_runtime::zenoh::Doing;
use history::History;
use inbound::Inbound;
use outbound::Outbound;
use sse::Frame;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, oneshot};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};

/// Why the gateway could not run.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error(transparent)]
    Config(#[from] crate::config::GatewayConfigError),
    #[error(transparent)]
    Zenoh(#[from] haptic_runtime::zenoh::ZenohError),
    #[error(transparent)]
    History(#[from] crate::runtime::history::HistoryError),
    #[error(transparent)]
    Store(#[from] crate::runtime::store::StoreError),
    #[error(transparent)]
    People(#[from] crate::people::PeopleError),
    #[error(transparent)]
    Tls(#[from] crate::http::serve::TlsError),
    #[error(transparent)]
    Foxglove(#[from] crate::foxglove::FoxgloveError),
    #[error(transparent)]
    Lease(#[from] crate::runtime::lease::LeaseError),
    #[error("starting the heartbeat thread")]
    Heartbeat(#[source] std::io::Error),
    #[error("binding the HTTP API on {addr}")]
    Bind {
        addr: String,
        source: std::io::Error,
    },
}

/// What a running gateway shares with its callers (tests, the demo).
#[derive(Debug, Clone)]
pub struct Running {
    pub locators: Vec<String>,
    /// Where the HTTP API listens.
    pub http_addr: std::net::SocketAddr,
    /// `http://<addr>`, or `https://<addr>` when it serves TLS.
    pub http_base: String,
    pub book: Arc<Mutex<RobotBook>>,
    /// Every history event, as it is stored (or streamed unstored).
    pub events: broadcast::Sender<StoredEvent>,
    /// The same, serialized, as the event stream's clients receive them
    /// (its receiver count is the number of stream clients).
    pub sse: broadcast::Sender<Frame>,
    /// Where the Foxglove view listens, when served.
    pub foxglove_addr: Option<std::net::SocketAddr>,
}

#[derive(Debug)]
pub struct GatewayOptions {
    pub config: GatewayConfig,
    pub zenoh: zenoh::Config,
    /// The API token; `None` reads it from the variable named by
    /// `http.token_env` (without either, write requests are refused).
    pub token: Option<String>,
}

/// How often old events are deleted.
const PRUNE_EVERY: Duration = Duration::from_secs(3600);

/// A robot counts as reached (for the lease: the better connected gateway
/// leads) while its states come within this (they come at 50 Hz).
const REACHED_WITHIN_S: f64 = 1.0;

/// How often a gateway with a shared store reads its configuration.
const CONFIG_REFRESH: Duration = Duration::from_millis(500);

/// What the history announces: the typed event to in-process listeners,
/// its frame to the stream clients, a line to the log.
fn announcer(
    events: broadcast::Sender<StoredEvent>,
    sse: broadcast::Sender<Frame>,
) -> crate::runtime::history::Announce {
    Box::new(move |e: &StoredEvent| {
        tracing::info!(robot = %e.robot, kind = e.kind().as_str(), id = ?e.id, "event");
        match crate::http::sse_frame(e) {
            Ok(f) => {
                let _ = sse.send(f);
            }
            Err(err) => tracing::error!("formatting event {:?}: {err}", e.id),
        }
        let _ = events.send(e.clone());
    })
}

/// Runs the gateway until `shutdown` resolves: [`Gateway::start`], then
/// [`Gateway::serve`].
pub async fn run(
    opts: GatewayOptions,
    ready: Option<oneshot::Sender<Running>>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), GatewayError> {
    Gateway::start(opts).await?.serve(ready, shutdown).await
}

/// A gateway whose every fallible part has started: its files read and
/// checked, its listeners bound, its Zenoh session open with its
/// subscriptions, its token and its heartbeat. Dropped, it stops them;
/// [`Gateway::serve`] runs it.
pub struct Gateway {
    id: String,
    state: AppState,
    router: axum::Router,
    listener: tokio::net::TcpListener,
    http_addr: std::net::SocketAddr,
    http_base: String,
    limits: crate::http::serve::Limits,
    foxglove: Option<Arc<crate::foxglove::Foxglove>>,
    foxglove_addr: Option<std::net::SocketAddr>,
    session: zenoh::Session,
    subscribers: Vec<Subscriber<()>>,
    robots_alive: Subscriber<FifoChannelHandler<Sample>>,
    liveliness: zenoh::liveliness::LivelinessToken,
    heartbeat: Beating,
    urgent_rx: mpsc::UnboundedReceiver<Inbound>,
    telemetry_rx: mpsc::Receiver<Inbound>,
    closing_tx: tokio::sync::watch::Sender<bool>,
    /// The tokens file to watch, when there is one.
    tokens: Option<Tokens>,
    retention_s: f64,
    /// The lease in the shared store, when there is one.
    claiming: Option<crate::runtime::lease::Claiming>,
    /// Without a shared store: the sender of the fixed role (active).
    _fixed_role: Option<tokio::sync::watch::Sender<crate::lease::Role>>,
    /// The Zenoh certificates, looked at again while it runs.
    _certificates: haptic_runtime::zenoh::CertificateWatch,
}

/// What the tokens file's watcher needs.
struct Tokens {
    file: std::path::PathBuf,
    /// The holder of the single `HAPTIC_TOKEN`, admin whatever the file says.
    admin: People,
    tx: tokio::sync::watch::Sender<Arc<People>>,
}

impl std::fmt::Debug for Gateway {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gateway")
            .field("id", &self.id)
            .field("http_addr", &self.http_addr)
            .field("foxglove_addr", &self.foxglove_addr)
            .finish_non_exhaustive()
    }
}

impl Gateway {
    /// Everything that can fail, in the order that stops soonest: the
    /// configuration, the history, the tokens, the stored configuration,
    /// the HTTP and Foxglove listeners, then the Zenoh session and what it
    /// declares. Nothing runs yet.
    pub async fn start(opts: GatewayOptions) -> Result<Gateway, GatewayError> {
        // The gateway's own configuration, checked whole (its workspace is the
        // store's starting point below).
        opts.config.validate()?;
        let id = opts.config.gateway_id.clone();
        let (events, _) = broadcast::channel::<StoredEvent>(4096);
        let (sse, _) = broadcast::channel::<Frame>(4096);
        // About 2 s of 10 robots' live views: a browser further behind skips.
        let (live, _) = broadcast::channel::<Frame>(1024);
        let announce = announcer(events.clone(), sse.clone());
        let history = Arc::new(match &opts.config.store.postgres_url {
            Some(url) => History::Postgres(
                crate::runtime::history::postgres::Postgres::open(
                    url,
                    &opts.config.store.cell,
                    &id,
                    announce,
                )
                .await?,
            ),
            None => History::open(
                std::path::Path::new(&opts.config.history.database),
                announce,
            )?,
        });
        let retention_s = opts.config.history.retention_days * 86_400.0;
        history.prune(wall_clock_s() - retention_s);
        let token = opts
            .token
            .or_else(|| opts.config.http.token.clone())
            .or_else(|| std::env::var(&opts.config.http.token_env).ok())
            .filter(|t| !t.is_empty());
        let tokens_file = opts
            .config
            .http
            .tokens_file
            .as_ref()
            .map(std::path::PathBuf::from);
        let admin = match &token {
            Some(t) => People::none().with_token(t, crate::people::ADMIN, Role::Admin),
            None => People::none(),
        };
        let people = tokens::people(tokens_file.as_deref(), &admin)?;
        if people.is_empty() {
            tracing::warn!(var = %opts.config.http.token_env, "no API token and no tokens file: write requests will be refused");
        } else {
            tracing::info!(people = people.len(), "API tokens loaded");
        }
        let mut store = crate::runtime::store::ConfigStore::open(
            std::path::Path::new(&opts.config.config_store),
            SharedConfig {
                workspace: opts.config.workspace.clone(),
                ..SharedConfig::default()
            },
        )?;
        // With a shared store, its configuration is the cell's (the file's
        // only seeds a cell the store does not know yet).
        let shared = match &opts.config.store.postgres_url {
            Some(url) => {
                let (shared, version, config) =
                    crate::runtime::store::Shared::open(url, &opts.config.store.cell, &store, &id)
                        .await?;
                if store.version() > version {
                    tracing::warn!(
                        file = store.version(),
                        shared = version,
                        "the configuration file's version is newer than the shared store's: the store's is the cell's"
                    );
                }
                store.follow(version, config);
                Some(Arc::new(shared))
            }
            None => None,
        };
        // A stored configuration (edited through the API) wins over the file's
        // (without one, the store starts from the file's workspace).
        let workspace = crate::runtime::store::validate(store.config())?;
        // The epoch this gateway commands with: its start, ms since 1970 (a
        // single gateway leads its cell from its start; a restarted one
        // never reuses a goal id a node may still hold from its earlier
        // run, and the nodes' fence takes it over the old one).
        let epoch = (wall_clock_s() * 1e3) as u64;
        let mut book = RobotBook::new(&id, epoch, workspace, opts.config.goal_speed_mps);
        if shared.is_some() {
            // A standby until the lease is won.
            book.set_role(None);
        }
        book.set_config_version(store.version());
        let book = Arc::new(Mutex::new(book));
        let bind_err = |source| GatewayError::Bind {
            addr: opts.config.http.listen.clone(),
            source,
        };
        let listener = tokio::net::TcpListener::bind(&opts.config.http.listen)
            .await
            .map_err(bind_err)?;
        let http_addr = listener.local_addr().map_err(bind_err)?;

        // Everything that can be wrong with the files first, before any
        // session or thread is started.
        let tls = match (
            &opts.config.http.tls_certificate,
            &opts.config.http.tls_private_key,
        ) {
            (Some(c), Some(k)) => Some(crate::http::serve::tls_config(c, k)?),
            _ => None,
        };
        let store = Arc::new(Mutex::new(store));
        // Bound before the session opens, as the HTTP listener is: a port in
        // use stops the gateway before anything else has started.
        let foxglove = match &opts.config.foxglove.listen {
            Some(a) => {
                let addr = crate::config::check_listen(a).map_err(|m| {
                    GatewayError::Foxglove(crate::foxglove::FoxgloveError::address(a, m))
                })?;
                let f = crate::foxglove::Foxglove::start(addr, store.clone()).await?;
                Some((Arc::new(f), addr))
            }
            None => None,
        };
        let foxglove_addr = foxglove.as_ref().map(|(f, a)| f.addr(a.ip()));
        let foxglove = foxglove.map(|(f, _)| f);
        let http_base = format!(
            "{}://{http_addr}",
            if tls.is_some() { "https" } else { "http" }
        );
        // The role: from the lease in the shared store, or always active.
        let claiming = match &opts.config.store.postgres_url {
            Some(url) => Some(
                crate::runtime::lease::start(crate::runtime::lease::Claimant {
                    url: url.clone(),
                    cell: opts.config.store.cell.clone(),
                    gateway: id.clone(),
                    http_base: http_base.clone(),
                    params: crate::lease::LeaseParams {
                        lease_s: opts.config.store.lease_s,
                        renew_s: opts.config.store.renew_s,
                    },
                    robots_reached: {
                        let book = book.clone();
                        Arc::new(move || {
                            book.lock()
                                .map_or(0, |b| b.reached(wall_clock_s(), REACHED_WITHIN_S))
                        })
                    },
                })
                .await?,
            ),
            None => None,
        };
        let (fixed_role, role) = match &claiming {
            Some(c) => (None, c.role.clone()),
            None => {
                let (tx, rx) = tokio::sync::watch::channel(crate::lease::Role::Active { epoch });
                (Some(tx), rx)
            }
        };
        let certificates = haptic_runtime::zenoh::watch_certificates(&opts.zenoh);
        let session = zenoh::open(opts.zenoh).await.doing("opening the session")?;
        let (closing_tx, closing_rx) = tokio::sync::watch::channel(false);
        let (people_tx, people_rx) = tokio::sync::watch::channel(Arc::new(people));
        // The tokens file, read again while the gateway runs.
        let tokens = tokens_file.map(|file| Tokens {
            file,
            admin,
            tx: people_tx,
        });
        let cell = Cell {
            store,
            book: book.clone(),
            history: history.clone(),
            link: Arc::new(Outbound::new(session.clone())),
            goal_poses: crate::runtime::ros2::GoalPoses::declare(&session, &opts.config.ros2)
                .await
                .doing("declaring the ROS 2 goal topics")?
                .map(Arc::new),
            touch_rates: Arc::default(),
            robot_answer: Duration::from_secs_f64(opts.config.robot_answer_s),
            role: role.clone(),
            shared,
            config_writes: Arc::default(),
        };
        let state = AppState {
            cell,
            closing: closing_rx,
            events: events.clone(),
            people: people_rx,
            anonymous_reads: opts.config.http.anonymous_reads,
            sessions: Arc::default(),
            secure_cookies: opts.config.http.tls_certificate.is_some(),
            streams: Arc::new(crate::http::serve::StreamBudget::new(
                opts.config.http.max_streams,
                opts.config.http.max_streams_per_client,
            )),
            live: live.clone(),
            sse: sse.clone(),
            lease_renewed: claiming.as_ref().map(|c| c.renewed.clone()),
            foxglove: foxglove_addr.map(|mut a| {
                if a.ip().is_unspecified() {
                    a.set_ip(if a.is_ipv4() {
                        std::net::Ipv4Addr::LOCALHOST.into()
                    } else {
                        std::net::Ipv6Addr::LOCALHOST.into()
                    });
                }
                a
            }),
        };
        let router = crate::http::app(
            state.clone(),
            opts.config.http.max_body_bytes,
            Duration::from_secs_f64(opts.config.http.request_timeout_s),
        );

        // Everything heard from the robots goes into two queues: events that
        // must not be lost (unbounded) and telemetry (bounded; dropped, and
        // counted, when the dispatcher falls behind).
        let (urgent_tx, urgent_rx) = mpsc::unbounded_channel::<Inbound>();
        let (telemetry_tx, telemetry_rx) = mpsc::channel::<Inbound>(4096);
        let mut subscribers: Vec<Subscriber<()>> = Vec::new();
        for leaf in inbound::subscribed() {
            let (urgent, telemetry) = (urgent_tx.clone(), telemetry_tx.clone());
            // A peer sending bad samples at 1 kHz gets one line a second.
            let refused = haptic_runtime::Throttle::default();
            let sub = session
                .declare_subscriber(leaf.of_all())
                .callback(move |s: Sample| {
                    match inbound::decode(s.key_expr().as_str(), &s.payload().to_bytes()) {
                        Ok(m) if m.is_telemetry() => {
                            let _ = telemetry.try_send(m);
                        }
                        Ok(m) => {
                            let _ = urgent.send(m);
                        }
                        Err(e) => haptic_runtime::warn_throttled!(refused, "ignored: {e}"),
                    }
                })
                .await
                .doing_with(|| format!("subscribing to {}", leaf.of_all()))?;
            subscribers.push(sub);
        }
        let robots_alive: Subscriber<FifoChannelHandler<Sample>> = session
            .liveliness()
            .declare_subscriber(keys::Leaf::Alive.of_all())
            .history(true)
            .await
            .doing("subscribing to the robots' liveliness")?;
        let liveliness = session
            .liveliness()
            .declare_token(keys::gateway_alive(&id))
            .await
            .doing_with(|| format!("declaring the token {}", keys::gateway_alive(&id)))?;
        let heartbeat = heartbeat(&session, &id, role.clone()).await?;

        let limits = crate::http::serve::Limits {
            header_read_timeout: Duration::from_secs_f64(opts.config.http.header_read_timeout_s),
            max_connections: opts.config.http.max_connections,
            tls,
        };
        Ok(Gateway {
            id,
            state,
            router,
            listener,
            http_addr,
            http_base,
            limits,
            foxglove,
            foxglove_addr,
            session,
            subscribers,
            robots_alive,
            liveliness,
            heartbeat,
            urgent_rx,
            telemetry_rx,
            closing_tx,
            tokens,
            retention_s,
            claiming,
            _fixed_role: fixed_role,
            _certificates: certificates,
        })
    }

    /// Runs the started gateway until `shutdown` resolves (its tasks: the
    /// HTTP server, the dispatch, the stream keep-alive, the history's
    /// pruning), then stops it in one place: streams, HTTP, dispatch,
    /// Foxglove, the Zenoh side, and the history written out last.
    pub async fn serve(
        self,
        ready: Option<oneshot::Sender<Running>>,
        shutdown: impl Future<Output = ()>,
    ) -> Result<(), GatewayError> {
        let Gateway {
            id,
            state,
            router,
            listener,
            http_addr,
            http_base,
            limits,
            foxglove,
            foxglove_addr,
            session,
            subscribers,
            robots_alive,
            liveliness,
            heartbeat,
            urgent_rx,
            telemetry_rx,
            closing_tx,
            tokens,
            retention_s,
            claiming,
            _fixed_role,
            _certificates,
        } = self;
        let tokens_task = tokens
            .map(|t| tokio::spawn(tokens::watch(t.file, t.admin, t.tx, closing_tx.subscribe())));
        let (http_stop_tx, http_stop_rx) = oneshot::channel::<()>();
        let http_task = tokio::spawn(crate::http::serve::serve(listener, router, limits, async {
            let _ = http_stop_rx.await;
        }));
        let keep_alive_task = tokio::spawn(crate::runtime::sse::keep_alive(vec![
            state.sse.clone(),
            state.live.clone(),
        ]));
        let history = state.history.clone();
        let prune_history = history.clone();
        let prune_task = tokio::spawn(async move {
            let mut every = tokio::time::interval(PRUNE_EVERY);
            every.tick().await;
            loop {
                every.tick().await;
                prune_history.prune(wall_clock_s() - retention_s);
            }
        });
        // The book follows the role: a standby sends nothing. A gateway
        // taking the lease first reads the shared configuration, so that it
        // never brings a robot back to an older version.
        let mut role_rx = state.role.clone();
        let role_cell = state.cell.clone();
        let role_task = tokio::spawn(async move {
            let mut every = tokio::time::interval(CONFIG_REFRESH);
            every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            let failing = haptic_runtime::Throttle::default();
            let refresh = async || {
                if let Err(e) = role_cell.refresh_config().await {
                    haptic_runtime::warn_throttled!(
                        failing,
                        "reading the shared configuration: {}",
                        haptic_runtime::error_chain(&e)
                    );
                }
            };
            loop {
                let epoch = role_rx.borrow_and_update().epoch();
                if epoch.is_some() {
                    refresh().await;
                }
                if let Ok(mut b) = role_cell.book.lock() {
                    b.set_role(epoch);
                }
                // Meanwhile, what another gateway stored is read every
                // CONFIG_REFRESH (a standby serves it; an active one
                // learns of a write from before its tenure).
                loop {
                    tokio::select! {
                        changed = role_rx.changed() => {
                            if changed.is_err() {
                                return;
                            }
                            break;
                        }
                        _ = every.tick(), if role_cell.shared.is_some() => refresh().await,
                    }
                }
            }
        });
        let dispatch_task = tokio::spawn(dispatch(
            state.clone(),
            robots_alive,
            urgent_rx,
            telemetry_rx,
            foxglove.clone(),
        ));

        let locators: Vec<String> = session
            .info()
            .locators()
            .await
            .iter()
            .map(|l| l.to_string())
            .collect();
        tracing::info!(gateway = %id, ?locators, http = %http_addr, foxglove = ?foxglove_addr, "gateway running");
        if let Some(ready) = ready {
            let _ = ready.send(Running {
                locators,
                http_addr,
                http_base,
                book: state.book.clone(),
                events: state.events.clone(),
                sse: state.sse.clone(),
                foxglove_addr,
            });
        }

        shutdown.await;
        let _ = closing_tx.send(true);
        let _ = http_stop_tx.send(());
        let _ = tokio::time::timeout(Duration::from_secs(5), http_task).await;
        dispatch_task.abort();
        let _ = dispatch_task.await;
        if let Some(f) = foxglove.and_then(Arc::into_inner) {
            f.stop().await;
        }
        prune_task.abort();
        keep_alive_task.abort();
        if let Some(t) = tokens_task {
            // It ends on `closing`.
            let _ = tokio::time::timeout(Duration::from_secs(1), t).await;
        }
        if let Some(c) = claiming {
            c.stop().await;
        }
        role_task.abort();
        drop(subscribers);
        drop(heartbeat);
        let _ = liveliness.undeclare().await;
        session.close().await.doing("closing the session")?;
        // Everything recorded is written before the gateway says it stopped.
        let closing_history = history.clone();
        let _ = tokio::task::spawn_blocking(move || closing_history.close()).await;
        tracing::info!(gateway = %id, "gateway stopped");
        Ok(())
    }
}

/// The gateway's heartbeat: a thread of its own (not a task of the async
/// runtime, which a busy API could hold up) puts one every
/// [`keys::HEARTBEAT_S`]. It is the process's pulse: a hung process (frozen,
/// stopped, swapped out) stops it, and nodes then stop its goals at their
/// deadman time, long before its liveliness times out. (A deadlock inside
/// a running gateway is not what it detects.)
struct Beating {
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// However the gateway ends (an error on the way out too), its heartbeat
/// stops with it.
impl Drop for Beating {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

async fn heartbeat(
    session: &zenoh::Session,
    id: &str,
    role: tokio::sync::watch::Receiver<crate::lease::Role>,
) -> Result<Beating, GatewayError> {
    use zenoh::Wait;
    let publisher = haptic_runtime::zenoh::publisher(
        session,
        keys::gateway_heartbeat(id),
        keys::GATEWAY_HEARTBEAT.delivery,
    )
    .await
    .doing_with(|| format!("declaring the publisher on {}", keys::gateway_heartbeat(id)))?;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stopping = stop.clone();
    let every = Duration::from_secs_f64(keys::HEARTBEAT_S);
    let thread = std::thread::Builder::new()
        .name("heartbeat".into())
        .spawn(move || {
            let mut seq = 0;
            while !stopping.load(std::sync::atomic::Ordering::Relaxed) {
                seq += 1;
                let beat = haptic_proto::msg::Heartbeat {
                    schema: haptic_proto::SCHEMA_VERSION,
                    seq,
                    epoch: role.borrow().epoch(),
                };
                if let Ok(bytes) = haptic_proto::msg::encode(&beat) {
                    let _ = publisher.put(bytes).wait();
                }
                std::thread::sleep(every);
            }
        })
        .map_err(GatewayError::Heartbeat)?;
    Ok(Beating {
        stop,
        thread: Some(thread),
    })
}

/// The one task that touches the book for the network's messages (and the
/// live view's decimator): events before telemetry. Robots whose token
/// does not reach this gateway are given their presence by their states
/// ([`crate::witness`]).
async fn dispatch(
    state: AppState,
    alive: Subscriber<FifoChannelHandler<Sample>>,
    mut urgent: mpsc::UnboundedReceiver<Inbound>,
    mut telemetry: mpsc::Receiver<Inbound>,
    foxglove: Option<Arc<crate::foxglove::Foxglove>>,
) {
    let mut decimator = crate::live::Decimator::new();
    let mut witness = crate::witness::Witness::new();
    let mut every = tokio::time::interval(Duration::from_millis(500));
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let msg = tokio::select! {
            biased;
            Ok(s) = alive.recv_async() => {
                match inbound::presence(s.key_expr().as_str(), s.kind() == SampleKind::Put) {
                    Ok(m) => m,
                    Err(e) => {
                        tracing::warn!("ignored: {e}");
                        continue;
                    }
                }
            }
            Some(m) = urgent.recv() => m,
            Some(m) = telemetry.recv() => m,
            _ = every.tick() => {
                for gone in witness.tick(wall_clock_s()) {
                    if let Inbound::Presence { robot, .. } = &gone {
                        tracing::warn!(%robot, "offline: its states stopped (its liveliness token never reached this gateway)");
                    }
                    if !handle(&state, &mut decimator, foxglove.as_deref(), gone).await {
                        return;
                    }
                }
                continue;
            }
            else => break,
        };
        if let Some(given) = witness.feed(&msg, wall_clock_s()) {
            if let Inbound::Presence { robot, .. } = &given {
                tracing::warn!(
                    %robot,
                    "online by its states: they arrive but its liveliness token has not reached this gateway (Zenoh did not push it after a restart; see the witness module)"
                );
            }
            if !handle(&state, &mut decimator, foxglove.as_deref(), given).await {
                break;
            }
        }
        if !handle(&state, &mut decimator, foxglove.as_deref(), msg).await {
            break;
        }
    }
}

/// One message through the live view, Foxglove, the goal poses and the
/// book, and the book's actions carried out. False once the book is gone.
async fn handle(
    state: &AppState,
    decimator: &mut crate::live::Decimator,
    foxglove: Option<&crate::foxglove::Foxglove>,
    msg: Inbound,
) -> bool {
    if let Inbound::Presence {
        robot,
        online: false,
    } = &msg
    {
        decimator.forget(robot);
    }
    // The live view, formatted only when a browser is watching.
    let watched = state.live.receiver_count() > 0;
    if let Some(m) = decimator.feed(&msg).filter(|_| watched) {
        match serde_json::to_string(&m) {
            Ok(json) => {
                let _ = state
                    .live
                    .send(Frame::new(None, Some(m.robot()), m.kind(), &json));
            }
            Err(e) => tracing::error!("formatting a live message: {e}"),
        }
    }
    if let Some(f) = foxglove {
        f.feed(&msg);
    }
    if let (Some(g), Inbound::GoalStatus(s)) = (&state.goal_poses, &msg)
        && let Err(e) = g.status(s).await
    {
        tracing::warn!("{e}");
    }
    let actions = match state.book.lock() {
        Ok(mut b) => b.handle(msg, wall_clock_s()),
        Err(_) => return false,
    };
    if let Err(e) = state.carry_out(actions).await {
        tracing::warn!("sending a goal: {e}");
    }
    true
}

/// Where the gateway's API and Zenoh session are, and how to watch them:
/// what `haptic-gateway` (and the demo) print once ready.
pub fn where_to_look(
    http: &str,
    zenoh: &[String],
    foxglove: Option<std::net::SocketAddr>,
) -> Vec<String> {
    let mut lines = vec![
        format!("  dashboard  {http}/"),
        format!("  HTTP API   {http}/api/v1/robots   (OpenAPI: {http}/api/v1/openapi.json)"),
        format!(
            "  events     curl -N {http}/api/v1/events/stream   (history: {http}/api/v1/events)"
        ),
        if zenoh.is_empty() {
            "  zenoh      listening nowhere: it dials the cell's routers (key expressions haptic/v1/**)"
                .to_owned()
        } else {
            format!(
                "  zenoh      {}   (key expressions haptic/v1/**)",
                zenoh.join(" ")
            )
        },
    ];
    if let Some(a) = foxglove {
        lines.push(format!(
            "  foxglove   ws://{a}   (Foxglove: Open connection > Foxglove WebSocket)"
        ));
    }
    lines
}
