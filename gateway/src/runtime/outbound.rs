//! What the gateway asks of the robots, each request on its own: goals and
//! virtual touches are put at once, resets and configuration pushes are
//! queries with their own deadline. Nothing waits behind anything else:
//! there is no queue, so a reset is never held up by a slow robot's
//! configuration push, and a request is only sent by the caller that is
//! still waiting for it (a caller that gives up drops the request's future
//! and, with it, everything not yet sent).
//!
//! A query carries its deadline ([`Deadline`]) to the node, which refuses
//! to apply it once past: a request answered here with "no answer in time"
//! is never applied later. The deadline sent is shorter than the time the
//! gateway waits by [`REPLY_MARGIN`], the time allowed for the answer to
//! come back.

use crate::cell::{AskError, LinkFuture, RobotLink, SendError};
use haptic_proto::keys::Leaf;
use haptic_proto::msg::{
    self, ConfigUpdate, Deadline, Fence, Goal, Reply, ResetRequest, TouchRequest,
};
use haptic_proto::touch::VirtualTouch;
use haptic_proto::{SCHEMA_VERSION, config::SensingConfig};
use haptic_runtime::{wall_clock_s, zenoh::put};
use std::collections::BTreeMap;
use std::time::Duration;
use zenoh::Session;

/// Of a request's time, what is kept for its answer's way back.
pub const REPLY_MARGIN: Duration = Duration::from_millis(500);

/// Sends requests to the robots on the gateway's session.
#[derive(Debug, Clone)]
pub struct Outbound {
    session: Session,
}

impl Outbound {
    pub fn new(session: Session) -> Outbound {
        Outbound { session }
    }

    /// Puts `payload` on robot `robot`'s `leaf`.
    async fn put(
        &self,
        robot: &str,
        leaf: Leaf,
        payload: Result<Vec<u8>, msg::EncodeError>,
    ) -> Result<(), SendError> {
        let failed = |why: String| SendError {
            robot: robot.to_owned(),
            why,
        };
        let bytes = payload.map_err(|e| failed(e.to_string()))?;
        put(&self.session, leaf.of(robot), bytes, leaf.delivery())
            .await
            .map_err(|e| failed(e.to_string()))
    }

    /// Asks a robot to reset its emergency stop, waiting at most `wait`.
    async fn ask_reset(
        &self,
        fence: Fence,
        robot: &str,
        by: String,
        reason: String,
        wait: Duration,
    ) -> Result<Reply, AskError> {
        let req = ResetRequest {
            schema: SCHEMA_VERSION,
            fence,
            by,
            reason,
            deadline: Some(deadline(wait)),
        };
        self.ask(robot, Leaf::Reset, msg::encode(&req), wait).await
    }

    /// Pushes a live sensing configuration to every robot in `robots` at
    /// once; each answers (or not) within `wait`, on its own.
    async fn ask_config(
        &self,
        fence: Fence,
        robots: Vec<String>,
        config: &SensingConfig,
        version: u64,
        by: &str,
        wait: Duration,
    ) -> BTreeMap<String, Result<Reply, AskError>> {
        let update = ConfigUpdate {
            schema: SCHEMA_VERSION,
            fence,
            by: by.to_owned(),
            config: config.clone(),
            version: Some(version),
            deadline: Some(deadline(wait)),
        };
        let mut asks = tokio::task::JoinSet::new();
        for robot in robots {
            let me = self.clone();
            let bytes = msg::encode(&update);
            asks.spawn(async move {
                let r = me.ask(&robot, Leaf::Config, bytes, wait).await;
                (robot, r)
            });
        }
        let mut acks = BTreeMap::new();
        while let Some(done) = asks.join_next().await {
            if let Ok((robot, r)) = done {
                acks.insert(robot, r);
            }
        }
        acks
    }

    /// A query with a payload to one robot; its first reply answers.
    async fn ask(
        &self,
        robot: &str,
        leaf: Leaf,
        payload: Result<Vec<u8>, msg::EncodeError>,
        wait: Duration,
    ) -> Result<Reply, AskError> {
        let failed = |why: String| AskError::Failed {
            robot: robot.to_owned(),
            why,
        };
        let payload = payload.map_err(|e| failed(e.to_string()))?;
        let answer = async {
            let replies = self
                .session
                .get(leaf.of(robot))
                .payload(payload)
                .timeout(wait)
                .await
                .map_err(|e| failed(e.to_string()))?;
            match replies.recv_async().await {
                Ok(reply) => match reply.result() {
                    Ok(sample) => msg::decode::<Reply>(&sample.payload().to_bytes())
                        .map_err(|e| failed(format!("its answer: {e}"))),
                    // Zenoh answers a query that timed out on its way with
                    // an error reply saying so.
                    Err(e) if e.payload().try_to_string().is_ok_and(|t| t == "Timeout") => {
                        Err(AskError::Timeout {
                            robot: robot.to_owned(),
                            waited: wait,
                        })
                    }
                    Err(e) => Err(failed(format!(
                        "it answered an error: {}",
                        e.payload().try_to_string().unwrap_or_default()
                    ))),
                },
                // The query ended without a reply: nobody answered in time.
                Err(_) => Err(AskError::Timeout {
                    robot: robot.to_owned(),
                    waited: wait,
                }),
            }
        };
        tokio::time::timeout(wait, answer)
            .await
            .unwrap_or_else(|_| {
                Err(AskError::Timeout {
                    robot: robot.to_owned(),
                    waited: wait,
                })
            })
    }
}

impl RobotLink for Outbound {
    fn goal<'a>(&'a self, robot: &'a str, goal: &'a Goal) -> LinkFuture<'a, Result<(), SendError>> {
        Box::pin(self.put(robot, Leaf::Goal, msg::encode(goal)))
    }

    fn touch<'a>(
        &'a self,
        fence: Fence,
        robot: &'a str,
        touch: VirtualTouch,
    ) -> LinkFuture<'a, Result<(), SendError>> {
        let request = TouchRequest {
            schema: SCHEMA_VERSION,
            fence,
            touch,
        };
        Box::pin(self.put(robot, Leaf::Touch, msg::encode(&request)))
    }

    fn reset<'a>(
        &'a self,
        fence: Fence,
        robot: &'a str,
        by: String,
        reason: String,
        wait: Duration,
    ) -> LinkFuture<'a, Result<Reply, AskError>> {
        Box::pin(self.ask_reset(fence, robot, by, reason, wait))
    }

    fn push_config<'a>(
        &'a self,
        fence: Fence,
        robots: Vec<String>,
        config: &'a SensingConfig,
        version: u64,
        by: &'a str,
        wait: Duration,
    ) -> LinkFuture<'a, BTreeMap<String, Result<Reply, AskError>>> {
        Box::pin(self.ask_config(fence, robots, config, version, by, wait))
    }
}

/// The deadline of a request the gateway waits `wait` for: the node must
/// apply it early enough for its answer to make it back.
fn deadline(wait: Duration) -> Deadline {
    let budget = wait
        .saturating_sub(REPLY_MARGIN)
        .max(Duration::from_millis(100));
    Deadline {
        sent_s: wall_clock_s(),
        timeout_s: budget.as_secs_f64(),
    }
}
