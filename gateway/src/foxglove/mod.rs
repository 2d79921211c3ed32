//! The live Foxglove view: the Foxglove WebSocket protocol
//! (`foxglove.sdk.v1`, from the `foxglove` SDK) served by the gateway when
//! `foxglove.listen` (`--foxglove ADDR`) is set.
//!
//! Why the gateway and not each node: the gateway already hears every
//! robot's wrench, contacts, commands, emergencies and states, and holds the
//! shared configuration the robots run (the shell and the gesture area the
//! scene draws), so one address shows the whole cell; a node's sensing loop
//! gains no work and no socket, and a viewer is never on the safety path.
//!
//! The server is read-only: it advertises no capability (no client
//! publishing, no services, no parameters), so nothing a viewer sends
//! reaches a robot. It has no authentication of its own, so
//! [`FoxgloveConfig`](crate::config::FoxgloveConfig) refuses a non-loopback
//! address unless the HTTP API lets anyone read too (`anonymous_reads`).
//!
//! Channels (see [`view`]) appear when a robot's liveliness is seen and are
//! removed when it goes. Messages are encoded only for channels someone is
//! subscribed to; a slow viewer loses the oldest (the SDK's bounded
//! per-client queue), never the gateway's time.

pub mod view;

use crate::inbound::Inbound;
use crate::store::ConfigStore;
use foxglove::messages::{FrameTransform, Log, SceneUpdate};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use haptic_core::config::NodeSetup;
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How often the configuration is looked at for a new shell.
const REFRESH: Duration = Duration::from_secs(1);

/// Messages queued per viewer before the oldest are dropped (about 2 s of
/// one robot's telemetry).
const BACKLOG: usize = 1024;

/// A robot's channels.
struct RobotChannels {
    wrench: Arc<RawChannel>,
    contact: Arc<RawChannel>,
    command: Arc<RawChannel>,
    emergency: Arc<RawChannel>,
    log: Channel<Log>,
    scene: Channel<SceneUpdate>,
    transform: Channel<FrameTransform>,
}

impl RobotChannels {
    fn new(ctx: &Arc<Context>, robot: &str) -> Result<RobotChannels, foxglove::FoxgloveError> {
        let json = |leaf: &str, name: &str, schema: Vec<u8>| {
            ctx.channel_builder(format!("/{robot}/{leaf}"))
                .message_encoding("json")
                .schema(Schema::new(name, "jsonschema", schema))
                .build_raw()
        };
        Ok(RobotChannels {
            wrench: json(
                "wrench",
                "haptic.Wrench",
                view::json_schema::<view::WrenchView>(),
            )?,
            contact: json(
                "contact",
                "haptic.Contact",
                view::json_schema::<view::ContactView>(),
            )?,
            command: json(
                "command",
                "haptic.Command",
                view::json_schema::<view::CommandView>(),
            )?,
            emergency: json(
                "emergency",
                "haptic.Emergency",
                view::json_schema::<view::EmergencyView>(),
            )?,
            log: ctx.channel_builder(format!("/{robot}/log")).build(),
            scene: ctx.channel_builder(format!("/{robot}/scene")).build(),
            transform: ctx.channel_builder(format!("/{robot}/transform")).build(),
        })
    }

    fn close(&self) {
        for c in [&self.wrench, &self.contact, &self.command, &self.emergency] {
            c.close();
        }
        self.log.close();
        self.scene.close();
        self.transform.close();
    }
}

/// Logs `value` as JSON on `channel` when someone is subscribed.
fn log_json(channel: &RawChannel, value: &impl serde::Serialize, t_s: f64) {
    if !channel.has_sinks() {
        return;
    }
    match serde_json::to_vec(value) {
        Ok(bytes) => channel.log_with_meta(
            &bytes,
            PartialMetadata::with_log_time(view::log_time_ns(t_s)),
        ),
        Err(e) => tracing::error!(
            topic = channel.topic(),
            "formatting a Foxglove message: {e}"
        ),
    }
}

/// What the server, its listener and the refresh task share.
#[derive(Default)]
struct Shared {
    robots: Mutex<HashMap<String, Arc<RobotChannels>>>,
    /// The configuration version the shell was drawn from, and what it
    /// built.
    armor: Mutex<Option<(u64, Arc<NodeSetup>)>>,
}

impl Shared {
    fn robot(&self, id: &str) -> Option<Arc<RobotChannels>> {
        self.robots.lock().ok()?.get(id).cloned()
    }

    fn setup(&self) -> Option<Arc<NodeSetup>> {
        self.armor.lock().ok()?.as_ref().map(|(_, s)| s.clone())
    }
}

/// Sends a robot's shell to a viewer as it subscribes to its scene.
struct Listener(Arc<Shared>);

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView<'_>) {
        let Some(robot) = channel
            .topic()
            .strip_prefix('/')
            .and_then(|t| t.strip_suffix("/scene"))
        else {
            return;
        };
        let (Some(channels), Some(setup)) = (self.0.robot(robot), self.0.setup()) else {
            return;
        };
        let t = haptic_runtime::wall_clock_s();
        channels.scene.log_with_meta_to_sink(
            &view::armor_scene(robot, &setup, t),
            PartialMetadata::with_log_time(view::log_time_ns(t)),
            client.sink_id(),
        );
    }
}

/// Why the Foxglove server did not start.
#[derive(Debug, thiserror::Error)]
#[error("serving Foxglove on {addr}: {message}")]
pub struct FoxgloveError {
    addr: String,
    message: String,
}

impl FoxgloveError {
    /// An address that is not an IP address and port.
    pub fn address(addr: &str, message: String) -> FoxgloveError {
        FoxgloveError {
            addr: addr.to_owned(),
            message,
        }
    }
}

/// A running Foxglove server.
pub struct Foxglove {
    shared: Arc<Shared>,
    ctx: Arc<Context>,
    server: WebSocketServerHandle,
    refresh: tokio::task::JoinHandle<()>,
}

impl std::fmt::Debug for Foxglove {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Foxglove")
            .field("port", &self.server.port())
            .finish_non_exhaustive()
    }
}

impl Foxglove {
    /// Binds `addr` and serves; the shell is drawn from `store`'s current
    /// configuration (looked at every second, never waited for).
    pub async fn start(
        addr: SocketAddr,
        store: Arc<Mutex<ConfigStore>>,
    ) -> Result<Foxglove, FoxgloveError> {
        let shared = Arc::new(Shared::default());
        let ctx = Context::new();
        let server = ctx
            .websocket_server()
            .name("haptic gateway")
            .bind(addr.ip().to_string(), addr.port())
            .message_backlog_size(BACKLOG)
            .listener(Arc::new(Listener(shared.clone())))
            .start()
            .await
            .map_err(|e| FoxgloveError {
                addr: addr.to_string(),
                message: e.to_string(),
            })?;
        let refreshing = shared.clone();
        let refresh = tokio::spawn(async move {
            let mut every = tokio::time::interval(REFRESH);
            loop {
                every.tick().await;
                refresh_armor(&refreshing, &store);
            }
        });
        Ok(Foxglove {
            shared,
            ctx,
            server,
            refresh,
        })
    }

    /// Where it listens.
    pub fn addr(&self, ip: std::net::IpAddr) -> SocketAddr {
        SocketAddr::new(ip, self.server.port())
    }

    /// Shows one message from a robot to the viewers subscribed to it.
    pub fn feed(&self, msg: &Inbound) {
        let robot = match msg {
            Inbound::Presence { robot, online } => {
                self.presence(robot, *online);
                return;
            }
            Inbound::State(s) => &s.header.robot,
            Inbound::Contact(c) => &c.header.robot,
            Inbound::Wrench(w) => &w.header.robot,
            Inbound::Command(c) => &c.header.robot,
            Inbound::Emergency(e) => &e.header.robot,
            Inbound::GoalStatus(_) => return,
        };
        // Only robots whose liveliness was seen have channels.
        let Some(ch) = self.shared.robot(robot) else {
            return;
        };
        let at = |t_s: f64| PartialMetadata::with_log_time(view::log_time_ns(t_s));
        match msg {
            Inbound::Wrench(w) => log_json(&ch.wrench, &view::wrench(w), w.header.stamp_s),
            Inbound::Contact(c) => {
                log_json(&ch.contact, &view::contact(c), c.header.stamp_s);
                if ch.scene.has_sinks()
                    && let Some(scene) = view::contact_scene(c)
                {
                    ch.scene.log_with_meta(&scene, at(c.header.stamp_s));
                }
            }
            Inbound::Command(c) => {
                log_json(&ch.command, &view::command(c), c.header.stamp_s);
                if ch.log.has_sinks() {
                    ch.log
                        .log_with_meta(&view::command_log(c), at(c.header.stamp_s));
                }
            }
            Inbound::Emergency(e) => {
                log_json(&ch.emergency, &view::emergency(e), e.header.stamp_s);
                if ch.log.has_sinks() {
                    ch.log
                        .log_with_meta(&view::emergency_log(e), at(e.header.stamp_s));
                }
            }
            Inbound::State(s) => {
                if ch.transform.has_sinks() {
                    ch.transform
                        .log_with_meta(&view::transform(s), at(s.header.stamp_s));
                }
            }
            Inbound::Presence { .. } | Inbound::GoalStatus(_) => {}
        }
    }

    fn presence(&self, robot: &str, online: bool) {
        let Ok(mut robots) = self.shared.robots.lock() else {
            return;
        };
        if !online {
            if let Some(ch) = robots.remove(robot) {
                ch.close();
            }
            return;
        }
        if robots.contains_key(robot) {
            return;
        }
        match RobotChannels::new(&self.ctx, robot) {
            Ok(ch) => {
                robots.insert(robot.to_owned(), Arc::new(ch));
            }
            Err(e) => tracing::error!(robot, "Foxglove channels: {e}"),
        }
    }

    /// Stops serving; viewers are disconnected.
    pub async fn stop(self) {
        self.refresh.abort();
        if let Ok(robots) = self.shared.robots.lock() {
            robots.values().for_each(|c| c.close());
        }
        let _ = tokio::time::timeout(Duration::from_secs(2), self.server.stop().wait()).await;
    }
}

/// Redraws the shell for every viewer when the stored configuration
/// changed. The store's lock is only tried: a configuration write in
/// progress (it waits for the robots' answers) is looked at next time.
fn refresh_armor(shared: &Shared, store: &Mutex<ConfigStore>) {
    let Ok(store) = store.try_lock() else {
        return;
    };
    let version = store.version();
    if shared
        .armor
        .lock()
        .is_ok_and(|a| a.as_ref().is_some_and(|(v, _)| *v == version))
    {
        return;
    }
    let sensing = store.config().node.clone();
    drop(store);
    let setup = match haptic_core::config::validate_sensing(&sensing) {
        Ok(s) => Arc::new(s),
        Err(e) => {
            // The store only holds validated configurations.
            tracing::error!("the stored configuration does not build a shell: {e}");
            return;
        }
    };
    if let Ok(mut a) = shared.armor.lock() {
        *a = Some((version, setup.clone()));
    }
    let robots: Vec<(String, Arc<RobotChannels>)> = match shared.robots.lock() {
        Ok(r) => r.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
        Err(_) => return,
    };
    let t = haptic_runtime::wall_clock_s();
    for (robot, ch) in robots {
        if ch.scene.has_sinks() {
            ch.scene.log_with_meta(
                &view::armor_scene(&robot, &setup, t),
                PartialMetadata::with_log_time(view::log_time_ns(t)),
            );
        }
    }
}
