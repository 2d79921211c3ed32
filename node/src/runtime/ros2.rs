//! The node as a ROS 2 node on its own Zenoh session (`[ros2]`, rmw_zenoh's
//! wire format): a liveliness token for the node and one per publisher so
//! that the ROS graph (`ros2 node list`, `ros2 topic list`) sees them, a
//! publisher per topic on its data key, and the 33-byte attachment on every
//! sample. What is published for each event is [`crate::ros2`]'s.
//!
//! Each event goes out on haptic's own key first (outbound), then here: the
//! ROS path adds nothing before the emergency's own message.

use crate::control::Event;
use crate::ros2::{RosView, Topic};
use haptic_core::config::Ros2Config;
use haptic_proto::keys::Delivery;
use haptic_proto::ros2::{self, rmw};
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicI64, Ordering};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig};

/// A topic's publisher: the latched state's keeps its last sample for
/// late (transient-local) subscribers.
enum Put {
    Plain(Publisher<'static>),
    Latched(AdvancedPublisher<'static>),
}

struct RosPublisher {
    put: Put,
    gid: [u8; 16],
    seq: AtomicI64,
    /// The topic's full name, for the log.
    topic: String,
}

/// The ROS 2 side of a running node.
pub struct Ros2 {
    publishers: HashMap<Topic, RosPublisher>,
    view: Mutex<RosView>,
    _tokens: Vec<LivelinessToken>,
}

impl std::fmt::Debug for Ros2 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2")
            .field("topics", &self.publishers.len())
            .finish_non_exhaustive()
    }
}

/// A publisher's GID: any 16 bytes unique to it (rmw_zenoh hashes its
/// token too).
fn gid(token: &str) -> [u8; 16] {
    let d = Sha256::digest(token.as_bytes());
    let mut g = [0u8; 16];
    g.copy_from_slice(&d[..16]);
    g
}

impl Ros2 {
    /// The topic names: `<namespace>/<leaf>`, the servo topic as given.
    pub fn topic_name(cfg: &Ros2Config, robot: &str, t: Topic) -> String {
        match t {
            Topic::Servo => cfg.servo_topic.clone(),
            _ => format!("{}/{}", namespace(cfg, robot), t.leaf()),
        }
    }

    /// Declares the node's token, and each topic's publisher and token.
    pub async fn declare(
        session: &zenoh::Session,
        cfg: &Ros2Config,
        robot: &str,
    ) -> zenoh::Result<Ros2> {
        let ns = namespace(cfg, robot);
        let zid = session.zid().to_string();
        let domain = cfg.domain_id;
        let mut tokens = vec![
            session
                .liveliness()
                .declare_token(rmw::node_token(domain, &zid, 0, &ns, &cfg.node_name))
                .await?,
        ];
        let mut publishers = HashMap::new();
        for (i, t) in Topic::ALL.into_iter().enumerate() {
            let topic = Ros2::topic_name(cfg, robot, t);
            let hash = ros2::type_hash(t.type_name());
            let key = rmw::data_key(domain, &topic, t.type_name(), &hash);
            let delivery = match t {
                Topic::Emergency | Topic::EmergencyStop => Delivery::Safety,
                Topic::Command | Topic::ContactEvent => Delivery::Event,
                _ => Delivery::Telemetry,
            };
            let (priority, congestion, express) = haptic_runtime::zenoh::qos(delivery);
            let put = if t.qos().transient_local {
                Put::Latched(
                    session
                        .declare_publisher(key)
                        .priority(priority)
                        .congestion_control(congestion)
                        .express(express)
                        .cache(CacheConfig::default().max_samples(t.qos().depth as usize))
                        .publisher_detection()
                        .await?,
                )
            } else {
                Put::Plain(
                    session
                        .declare_publisher(key)
                        .priority(priority)
                        .congestion_control(congestion)
                        .express(express)
                        .await?,
                )
            };
            let token = rmw::endpoint_token(
                rmw::Endpoint::Publisher,
                domain,
                &zid,
                0,
                i as u32 + 1,
                &ns,
                &cfg.node_name,
                &topic,
                t.type_name(),
                &hash,
                t.qos(),
            );
            tokens.push(session.liveliness().declare_token(token.clone()).await?);
            publishers.insert(
                t,
                RosPublisher {
                    put,
                    gid: gid(&token),
                    seq: AtomicI64::new(0),
                    topic,
                },
            );
        }
        tracing::info!(namespace = %ns, domain, "ROS 2 topics declared");
        Ok(Ros2 {
            publishers,
            view: Mutex::new(RosView::new(&cfg.frame_id)),
            _tokens: tokens,
        })
    }

    /// Publishes what `e` makes on ROS 2.
    pub async fn publish(&self, e: &Event) -> Result<(), String> {
        let mut out = Vec::new();
        if let Ok(mut v) = self.view.lock() {
            v.map(e, &mut out);
        }
        for (t, bytes) in out {
            let Some(p) = self.publishers.get(&t) else {
                continue;
            };
            let seq = p.seq.fetch_add(1, Ordering::Relaxed) + 1;
            let now_ns = (haptic_runtime::wall_clock_s() * 1e9) as i64;
            let attachment = rmw::attachment(seq, now_ns, &p.gid).to_vec();
            let sent = match &p.put {
                Put::Plain(pb) => pb.put(bytes).attachment(attachment).await,
                Put::Latched(pb) => pb.put(bytes).attachment(attachment).await,
            };
            sent.map_err(|err| format!("ROS 2 {}: {err}", p.topic))?;
        }
        Ok(())
    }
}

/// The subscription to a real arm's pose (`ros2.pose_topic`), with its
/// liveliness token: each pose goes into the loop (dropped when the loop's
/// input queue is full: the next comes within milliseconds, and a pose
/// that stops coming is a fault).
pub struct PoseInput {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _token: LivelinessToken,
}

impl std::fmt::Debug for PoseInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseInput").finish_non_exhaustive()
    }
}

impl PoseInput {
    pub async fn declare(
        session: &zenoh::Session,
        cfg: &Ros2Config,
        robot: &str,
        topic: &str,
        loop_tx: std::sync::mpsc::SyncSender<super::sensing::LoopInput>,
    ) -> zenoh::Result<PoseInput> {
        const TYPE: &str = "geometry_msgs/msg/PoseStamped";
        let hash = ros2::type_hash(TYPE);
        let refused = haptic_runtime::Throttle::default();
        let subscriber = session
            .declare_subscriber(rmw::data_key(cfg.domain_id, topic, TYPE, &hash))
            .callback(
                move |s| match ros2::PoseStamped::decode(&s.payload().to_bytes()) {
                    Ok(p) if p.orientation.iter().all(|x| x.is_finite()) => {
                        let _ = loop_tx.try_send(super::sensing::LoopInput::ArmPose(p.orientation));
                    }
                    Ok(_) => {
                        haptic_runtime::warn_throttled!(refused, "arm pose ignored: not finite")
                    }
                    Err(e) => haptic_runtime::warn_throttled!(refused, "arm pose ignored: {e}"),
                },
            )
            .await?;
        let token = session
            .liveliness()
            .declare_token(rmw::endpoint_token(
                rmw::Endpoint::Subscription,
                cfg.domain_id,
                &session.zid().to_string(),
                0,
                Topic::ALL.len() as u32 + 1,
                &namespace(cfg, robot),
                &cfg.node_name,
                topic,
                TYPE,
                &hash,
                rmw::Qos {
                    reliable: true,
                    transient_local: false,
                    depth: 10,
                },
            ))
            .await?;
        Ok(PoseInput {
            _subscriber: subscriber,
            _token: token,
        })
    }
}

fn namespace(cfg: &Ros2Config, robot: &str) -> String {
    cfg.namespace
        .clone()
        .unwrap_or_else(|| ros2::default_namespace(robot))
}
