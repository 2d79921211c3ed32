//! Goals as ROS 2 poses, for robots whose arm a ROS motion stack drives
//! (`[ros2] robots`): a goal the gateway sends one of them goes out as a
//! `geometry_msgs/msg/PoseStamped` on `<namespace>/goal_pose` once the
//! node has taken it (its status `active`: not latched, tared, untouched,
//! in time, from a gateway it trusts), never before; the namespace is the
//! node's default (`/haptic/<robot id>`); the publisher is the gateway's
//! own ROS node `haptic_gateway` (rmw_zenoh's format). The motion stack
//! must also stop on the robot's latched `emergency_stop`.

use crate::config::GatewayRos2Config;
use haptic_proto::msg::{Goal, GoalState, GoalStatus};
use haptic_proto::ros2::{self, rmw::Qos};
use haptic_runtime::ros2::{RosNode, RosPublisher};
use haptic_runtime::zenoh::{Doing, ZenohError};
use std::collections::HashMap;
use std::sync::Mutex;

/// Goals sent and not yet answered, at most (the oldest are forgotten).
const PENDING: usize = 64;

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
    /// Sent to a listed robot, waiting for its node to take them: by goal
    /// id, in the order sent.
    pending: Mutex<Vec<(String, String, Goal)>>,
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
            let p = node.publisher(&goal_topic(robot), TYPE, qos).await?;
            publishers.insert(robot.clone(), p);
        }
        Ok(Some(GoalPoses {
            _node: node,
            frame_id: cfg.frame_id.clone(),
            publishers,
            pending: Mutex::new(Vec::new()),
        }))
    }

    /// A goal sent to `robot`: kept until its node answers, when `robot`
    /// is one of the listed.
    pub fn sent(&self, robot: &str, goal: &Goal) {
        if !self.publishers.contains_key(robot) {
            return;
        }
        if let Ok(mut p) = self.pending.lock() {
            if p.len() >= PENDING {
                p.remove(0);
            }
            p.push((goal.goal_id.clone(), robot.to_owned(), goal.clone()));
        }
    }

    /// A node's goal status: an `active` goal of a listed robot is
    /// published on its goal_pose; any answer ends the wait.
    pub async fn status(&self, s: &GoalStatus) -> Result<(), ZenohError> {
        let taken = self.pending.lock().ok().and_then(|mut p| {
            p.iter()
                .position(|(id, robot, _)| *id == s.goal_id && *robot == s.header.robot)
                .map(|i| p.remove(i))
        });
        let Some((_, robot, goal)) = taken.filter(|_| s.state == GoalState::Active) else {
            return Ok(());
        };
        let Some(p) = self.publishers.get(&robot) else {
            return Ok(());
        };
        let pose = goal_pose(&goal, &self.frame_id, haptic_runtime::wall_clock_s());
        p.put(pose.encode())
            .await
            .doing_with(|| format!("publishing on the ROS 2 topic {}", p.topic()))
    }
}
