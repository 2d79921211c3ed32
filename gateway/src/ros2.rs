//! Goals as ROS 2 poses, for robots whose arm a ROS motion stack drives
//! (`[ros2] robots`): each goal the gateway sends one of them also goes out
//! as a `geometry_msgs/msg/PoseStamped` on `<namespace>/goal_pose`, the
//! namespace being the node's default (`/haptic/<robot id>`), from the
//! gateway's own ROS node `haptic_gateway` (rmw_zenoh's format).

use crate::config::GatewayRos2Config;
use haptic_proto::keys::Delivery;
use haptic_proto::msg::Goal;
use haptic_proto::ros2::{self, rmw::Qos};
use haptic_runtime::ros2::{RosNode, RosPublisher};
use std::collections::HashMap;

pub const TYPE: &str = "geometry_msgs/msg/PoseStamped";

/// The goal_pose topic of a robot.
pub fn goal_topic(robot: &str) -> String {
    format!("{}/goal_pose", ros2::default_namespace(robot))
}

/// A goal as the pose a motion stack reads.
pub fn goal_pose(goal: &Goal, frame_id: &str, stamp_s: f64) -> ros2::PoseStamped {
    ros2::PoseStamped {
        stamp_s,
        frame_id: frame_id.to_owned(),
        position_m: goal.pose.position_m,
        orientation: ros2::quaternion_from_rpy(goal.pose.rpy_rad),
    }
}

/// The gateway's ROS node and a goal_pose publisher per listed robot.
#[derive(Debug)]
pub struct GoalPoses {
    _node: RosNode,
    frame_id: String,
    publishers: HashMap<String, RosPublisher>,
}

impl GoalPoses {
    /// `None` when no robot is listed.
    pub async fn declare(
        session: &zenoh::Session,
        cfg: &GatewayRos2Config,
    ) -> zenoh::Result<Option<GoalPoses>> {
        if cfg.robots.is_empty() {
            return Ok(None);
        }
        let node = RosNode::declare(session, cfg.domain_id, "/haptic", "haptic_gateway").await?;
        let mut publishers = HashMap::new();
        for robot in &cfg.robots {
            let qos = Qos {
                reliable: true,
                transient_local: false,
                depth: 10,
            };
            let p = node
                .publisher(&goal_topic(robot), TYPE, qos, Delivery::Event)
                .await?;
            publishers.insert(robot.clone(), p);
        }
        Ok(Some(GoalPoses {
            _node: node,
            frame_id: cfg.frame_id.clone(),
            publishers,
        }))
    }

    /// Publishes `goal` when `robot` is one of the listed.
    pub async fn goal(&self, robot: &str, goal: &Goal) -> Result<(), String> {
        let Some(p) = self.publishers.get(robot) else {
            return Ok(());
        };
        let pose = goal_pose(goal, &self.frame_id, haptic_runtime::wall_clock_s());
        p.put(pose.encode())
            .await
            .map_err(|e| format!("ROS 2 {}: {e}", p.topic()))
    }
}
