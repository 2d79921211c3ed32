//! The node's publishing tasks: safety events (emergencies, commands, goal
//! status) as they come, telemetry (contacts, wrenches, states) in the
//! loop's batches. Each event is encoded once, on its key's publisher; the
//! ROS 2 messages of a batch follow its messages on our keys.

use crate::control::Event;
use haptic_proto::keys::Leaf;
use haptic_proto::msg::{self, EmergencyState, GoalState};
use haptic_runtime::zenoh::{Doing, ZenohError};
use std::collections::HashMap;
use std::sync::Arc;
use tokio::sync::mpsc;
use zenoh::pubsub::Publisher;

/// The node's publishers, by key leaf, and its ROS 2 topics when on.
#[derive(Debug, Default)]
pub struct Publishers {
    json: HashMap<Leaf, Publisher<'static>>,
    ros2: Option<Arc<super::ros2::Ros2>>,
}

impl Publishers {
    pub fn insert(&mut self, leaf: Leaf, p: Publisher<'static>) {
        self.json.insert(leaf, p);
    }

    pub fn with_ros2(&mut self, r: Arc<super::ros2::Ros2>) {
        self.ros2 = Some(r);
    }

    /// Publishes what `e` makes on ROS 2, if on.
    async fn publish_ros(&self, e: &Event) -> Result<(), ZenohError> {
        match &self.ros2 {
            Some(r) => r.publish(e).await,
            None => Ok(()),
        }
    }

    /// Encodes and publishes one event on its key.
    async fn publish_json(&self, e: &Event) -> Result<(), PublishError> {
        let (leaf, bytes) = match e {
            Event::Emergency(m) => (Leaf::Emergency, msg::encode(m)),
            Event::Command(m) => (Leaf::Command, msg::encode(m)),
            Event::GoalStatus(m) => (Leaf::GoalStatus, msg::encode(m)),
            Event::Contact(m) => (Leaf::Contact, msg::encode(m)),
            Event::State(m) => (Leaf::State, msg::encode(m.as_ref())),
            Event::Wrench(m) => (Leaf::Wrench, msg::encode(m)),
        };
        let p = self.json.get(&leaf).ok_or(PublishError::Undeclared(leaf))?;
        Ok(p.put(bytes?)
            .await
            .doing_with(|| format!("putting on {}", p.key_expr()))?)
    }
}

/// Why one event did not go out.
#[derive(Debug, thiserror::Error)]
enum PublishError {
    #[error(transparent)]
    Encode(#[from] msg::EncodeError),
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    #[error("no publisher was declared for {}", .0.as_str())]
    Undeclared(Leaf),
}

/// Publishes the safety events, never dropping one: those waiting are
/// taken together, on our keys first, then on ROS 2 (an emergency queued
/// behind a command is never held up by the command's ROS message).
pub async fn safety(pubs: Arc<Publishers>, mut rx: mpsc::UnboundedReceiver<Event>) {
    let mut batch = Vec::new();
    // Out on our keys, waiting for their ROS copies.
    let mut ros = std::collections::VecDeque::new();
    while rx.recv_many(&mut batch, 64).await > 0 {
        loop {
            for e in batch.drain(..) {
                if let Err(err) = pubs.publish_json(&e).await {
                    tracing::warn!("publishing: {err}");
                }
                log_safety(&e);
                ros.push_back(e);
            }
            // One ROS copy at a time, and any event that came meanwhile
            // goes out on our keys first.
            let Some(e) = ros.pop_front() else { break };
            if let Err(err) = pubs.publish_ros(&e).await {
                tracing::warn!("publishing: {err}");
            }
            while let Ok(e) = rx.try_recv() {
                batch.push(e);
            }
        }
    }
}

/// Logged after the fact: the arm was halted in the tick that detected it,
/// before this event was even queued, and the event is already out.
fn log_safety(e: &Event) {
    match e {
        Event::Emergency(m) if m.state == EmergencyState::Raised => tracing::warn!(
            cause = ?m.cause,
            stamp_s = m.header.stamp_s,
            "emergency stop: arm halted"
        ),
        Event::Emergency(m) => tracing::info!(by = ?m.reset_by, "emergency cleared"),
        Event::GoalStatus(g) if g.state != GoalState::Active => {
            tracing::info!(goal = %g.goal_id, state = ?g.state, reason = ?g.reason, "goal finished")
        }
        _ => {}
    }
}

/// Publishes the telemetry batches.
pub async fn telemetry(pubs: Arc<Publishers>, mut rx: mpsc::Receiver<Vec<Event>>) {
    // A value out of its range (a non-finite number) is never put on the
    // wire: said once a second, with a count.
    let refused = haptic_runtime::Throttle::default();
    while let Some(batch) = rx.recv().await {
        // The batch on our keys, then on ROS 2, letting a safety event that
        // came meanwhile go first (the node's async side has one thread).
        for e in &batch {
            if let Err(err) = pubs.publish_json(e).await {
                haptic_runtime::warn_throttled!(refused, "telemetry not published: {err}");
            }
        }
        for e in &batch {
            tokio::task::yield_now().await;
            if let Err(err) = pubs.publish_ros(e).await {
                haptic_runtime::warn_throttled!(refused, "telemetry not published: {err}");
            }
        }
    }
}
