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

use crate::runtime::inbound::Inbound;
use crate::runtime::store::ConfigStore;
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

/// The shell is sent again this often (in refreshes): it goes out on the
/// same lossy queue as the telemetry, so a viewer that fell behind and lost
/// it gets it back.
const RESEND_EVERY: u32 = 5;

/// Messages queued per viewer, for all robots together, before the oldest
/// are dropped (a robot sends about 350 a second: about 3 s of one).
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

/// What the server, its listener and the refresh task share. The SDK is
/// never called with `robots` locked (it calls back into the listener
/// under its own locks); `armor` is held while a shell is sent, so that a
/// new one is never overtaken by an older one.
#[derive(Default)]
struct Shared {
    robots: Mutex<HashMap<String, Arc<RobotChannels>>>,
    /// The configuration version the shell was drawn from, and what it
    /// built (`None` when that version did not build one).
    armor: Mutex<Option<(u64, Option<Arc<NodeSetup>>)>>,
}

impl Shared {
    fn robot(&self, id: &str) -> Option<Arc<RobotChannels>> {
        self.robots.lock().ok()?.get(id).cloned()
    }

    fn all(&self) -> Vec<(String, Arc<RobotChannels>)> {
        self.robots.lock().map_or(Vec::new(), |r| {
            r.iter().map(|(k, v)| (k.clone(), v.clone())).collect()
        })
    }
}

/// Sends a robot's shell, to one viewer or to all its scene's viewers.
fn send_armor(robot: &str, ch: &RobotChannels, setup: &NodeSetup, to: Option<foxglove::SinkId>) {
    let t = haptic_runtime::wall_clock_s();
    ch.scene.log_with_meta_to_sink(
        &view::armor_scene(robot, setup, t),
        PartialMetadata::with_log_time(view::log_time_ns(t)),
        to,
    );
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
        let Some(ch) = self.0.robot(robot).filter(|c| c.scene.id() == channel.id()) else {
            return;
        };
        if let Ok(armor) = self.0.armor.lock()
            && let Some((_, Some(setup))) = armor.as_ref()
        {
            send_armor(robot, &ch, setup, client.sink_id());
        }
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

/// A running Foxglove server; dropping it stops it.
pub struct Foxglove {
    shared: Arc<Shared>,
    ctx: Arc<Context>,
    /// `None` once stopped.
    server: Option<WebSocketServerHandle>,
    port: u16,
    refresh: tokio::task::JoinHandle<()>,
}

impl std::fmt::Debug for Foxglove {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Foxglove")
            .field("port", &self.port)
            .finish_non_exhaustive()
    }
}

impl Drop for Foxglove {
    /// However the gateway ends (an error on the way too), the server and
    /// its refresh end with it (viewers are cut off at once; see
    /// [`Foxglove::stop`] for a graceful end).
    fn drop(&mut self) {
        self.refresh.abort();
        if let Some(s) = self.server.take() {
            drop(s.stop());
        }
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
            for tick in 0u32.. {
                every.tick().await;
                refresh_armor(&refreshing, &store, tick % RESEND_EVERY == 0);
            }
        });
        Ok(Foxglove {
            shared,
            ctx,
            port: server.port(),
            server: Some(server),
            refresh,
        })
    }

    /// Where it listens.
    pub fn addr(&self, ip: std::net::IpAddr) -> SocketAddr {
        SocketAddr::new(ip, self.port)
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
                if ch.scene.has_sinks() {
                    ch.scene
                        .log_with_meta(&view::contact_scene(c), at(c.header.stamp_s));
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

    /// A robot's channels appear with its liveliness and go with it (the
    /// map changes under the lock; the SDK is called outside it). Only the
    /// dispatch task calls this, so nothing races between the two steps.
    fn presence(&self, robot: &str, online: bool) {
        if !online {
            let gone = self
                .shared
                .robots
                .lock()
                .ok()
                .and_then(|mut r| r.remove(robot));
            if let Some(ch) = gone {
                ch.close();
            }
            return;
        }
        if self.shared.robot(robot).is_some() {
            return;
        }
        match RobotChannels::new(&self.ctx, robot) {
            Ok(ch) => {
                if let Ok(mut r) = self.shared.robots.lock() {
                    r.insert(robot.to_owned(), Arc::new(ch));
                }
            }
            Err(e) => tracing::error!(robot, "Foxglove channels: {e}"),
        }
    }

    /// Stops serving; viewers are disconnected.
    pub async fn stop(mut self) {
        self.refresh.abort();
        self.shared.all().iter().for_each(|(_, c)| c.close());
        if let Some(s) = self.server.take() {
            let _ = tokio::time::timeout(Duration::from_secs(2), s.stop().wait()).await;
        }
    }
}

/// Redraws the shell for every viewer when the stored configuration
/// changed, or when `resend`. The store's lock is only tried, never waited
/// for. The shell drawn is the stored configuration's: the one every robot
/// is pushed (a robot that refused it says so in its state and events).
fn refresh_armor(shared: &Shared, store: &Mutex<ConfigStore>, resend: bool) {
    let Ok(mut armor) = shared.armor.lock() else {
        return;
    };
    let known = armor.as_ref().map(|(v, _)| *v);
    let changed = match store.try_lock() {
        Ok(store) if known != Some(store.version()) => {
            Some((store.version(), store.config().node.clone()))
        }
        _ => None,
    };
    if let Some((version, sensing)) = changed {
        let setup = match haptic_core::config::validate_sensing(&sensing) {
            Ok(s) => Some(Arc::new(s)),
            Err(e) => {
                // The store only holds validated configurations; said once
                // per version.
                tracing::error!("configuration version {version} does not build a shell: {e}");
                None
            }
        };
        *armor = Some((version, setup));
    } else if !resend {
        return;
    }
    let Some((_, Some(setup))) = armor.as_ref() else {
        return;
    };
    for (robot, ch) in shared.all() {
        if ch.scene.has_sinks() {
            send_armor(&robot, &ch, setup, None);
        }
    }
}
