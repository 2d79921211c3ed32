//! The node as a ROS 2 node on its own Zenoh session (`[ros2]`,
//! rmw_zenoh's wire format through `haptic_runtime::ros2`): a publisher per
//! topic of [`crate::ros2`], and the subscription to a real arm's pose.
//!
//! Each event goes out on haptic's own key first (outbound), then here: the
//! ROS path adds nothing before the emergency's own message.

use crate::control::{Event, PoseSample};
use crate::ros2::{RosView, Topic};
use haptic_core::config::Ros2Config;
use haptic_proto::ros2::{self, rmw};
use haptic_runtime::ros2::{RosNode, RosPublisher};
use haptic_runtime::zenoh::{Doing, ZenohError};
use std::collections::HashMap;
use std::sync::Mutex;
use zenoh::liveliness::LivelinessToken;

/// The ROS 2 side of a running node.
#[derive(Debug)]
pub struct Ros2 {
    node: RosNode,
    publishers: HashMap<Topic, RosPublisher>,
    view: Mutex<RosView>,
}

/// The topics' namespace: the configured one, or `/haptic/<robot>`.
pub fn namespace(cfg: &Ros2Config, robot: &str) -> String {
    cfg.namespace
        .clone()
        .unwrap_or_else(|| ros2::default_namespace(robot))
}

impl Ros2 {
    /// The topic names: `<namespace>/<leaf>`, the servo topic as given.
    pub fn topic_name(cfg: &Ros2Config, robot: &str, t: Topic) -> String {
        match t {
            Topic::Servo => cfg.servo_topic.clone(),
            Topic::Diagnostics => "/diagnostics".into(),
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
        let node = RosNode::declare(session, cfg.domain_id, &ns, &cfg.node_name).await?;
        let mut publishers = HashMap::new();
        for t in Topic::ALL {
            let topic = Ros2::topic_name(cfg, robot, t);
            let p = node.publisher(&topic, t.type_name(), t.qos()).await?;
            publishers.insert(t, p);
        }
        tracing::info!(namespace = %ns, domain = cfg.domain_id, "ROS 2 topics declared");
        Ok(Ros2 {
            node,
            publishers,
            view: Mutex::new(RosView::new(&cfg.frame_id, &cfg.node_name, robot)),
        })
    }

    /// Publishes what `e` makes on ROS 2.
    pub async fn publish(&self, e: &Event) -> Result<(), ZenohError> {
        let mut out = Vec::new();
        if let Ok(mut v) = self.view.lock() {
            v.map(e, &mut out);
        }
        for (t, bytes) in out {
            if let Some(p) = self.publishers.get(&t) {
                p.put(bytes)
                    .await
                    .doing_with(|| format!("publishing on the ROS 2 topic {}", p.topic()))?;
            }
        }
        Ok(())
    }

    /// Subscribes to a real arm's pose on `topic`: the latest one waits in
    /// `latest` for the loop (which reads it once a tick: a flood of poses
    /// never crowds the loop's input queue).
    pub async fn pose_input(
        &self,
        session: &zenoh::Session,
        topic: &str,
        latest: LatestPose,
    ) -> zenoh::Result<PoseInput> {
        const TYPE: &str = "geometry_msgs/msg/PoseStamped";
        let refused = haptic_runtime::Throttle::default();
        let subscriber = session
            .declare_subscriber(self.node.data_key(topic, TYPE))
            .callback(
                move |s| match ros2::PoseStamped::decode(&s.payload().to_bytes()) {
                    // Checked by the loop (`Control::arm_pose`).
                    Ok(p) => latest.put(PoseSample {
                        stamp_s: p.stamp_s,
                        position_m: p.position_m,
                        orientation: p.orientation,
                    }),
                    Err(e) => haptic_runtime::warn_throttled!(refused, "arm pose ignored: {e}"),
                },
            )
            .await?;
        let token = self
            .node
            .subscription_token(
                topic,
                TYPE,
                rmw::Qos {
                    reliable: true,
                    transient_local: false,
                    depth: 10,
                },
            )
            .await?;
        Ok(PoseInput {
            _subscriber: subscriber,
            _token: token,
        })
    }
}

/// The latest pose a real arm's driver sent, until the loop takes it.
#[derive(Debug, Clone, Default)]
pub struct LatestPose(std::sync::Arc<Mutex<Option<PoseSample>>>);

impl LatestPose {
    fn put(&self, pose: PoseSample) {
        if let Ok(mut p) = self.0.lock() {
            *p = Some(pose);
        }
    }

    /// The pose that came since the last take, if any.
    pub fn take(&self) -> Option<PoseSample> {
        self.0.lock().ok()?.take()
    }
}

/// The subscription to a real arm's pose, with its liveliness token.
pub struct PoseInput {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _token: LivelinessToken,
}

impl std::fmt::Debug for PoseInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseInput").finish_non_exhaustive()
    }
}
