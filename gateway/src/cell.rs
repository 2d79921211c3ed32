//! The cell's service core: what a goal, a reset, a virtual touch and a
//! configuration push do to the cell (the robot book, the history, the
//! shared configuration), apart from how a request arrives (the HTTP API,
//! the dispatch of what the robots say) and how it reaches a robot (a
//! [`RobotLink`]: over Zenoh in a gateway, [`crate::runtime::outbound::Outbound`];
//! in process in the handler tests).

use crate::robots::Record;
use crate::robots::{Action, RobotBook};
use crate::runtime::history::History;
use crate::runtime::store::{ConfigStore, StoreError};
use haptic_proto::config::SensingConfig;
use haptic_proto::events::{ConfigRecord, EventDetail};
use haptic_proto::msg::{Fence, Goal, Reply};
use haptic_proto::touch::{TouchRate, VirtualTouch};
use std::collections::{BTreeMap, HashMap};
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What a [`RobotLink`] call returns.
pub type LinkFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// How the cell reaches its robots: goals and touches are sent, resets and
/// configuration pushes asked (each answered, or not, within `wait`).
pub trait RobotLink: std::fmt::Debug + Send + Sync + 'static {
    /// Puts a goal (the node answers on its goal status).
    fn goal<'a>(&'a self, robot: &'a str, goal: &'a Goal) -> LinkFuture<'a, Result<(), SendError>>;
    /// Puts a virtual touch for a simulated robot.
    fn touch<'a>(
        &'a self,
        fence: Fence,
        robot: &'a str,
        touch: VirtualTouch,
    ) -> LinkFuture<'a, Result<(), SendError>>;
    /// Asks a robot to reset its emergency stop.
    fn reset<'a>(
        &'a self,
        fence: Fence,
        robot: &'a str,
        by: String,
        reason: String,
        wait: Duration,
    ) -> LinkFuture<'a, Result<Reply, AskError>>;
    /// Pushes a live sensing configuration to every robot of `robots` at
    /// once; each answers on its own.
    fn push_config<'a>(
        &'a self,
        fence: Fence,
        robots: Vec<String>,
        config: &'a SensingConfig,
        version: u64,
        by: &'a str,
        wait: Duration,
    ) -> LinkFuture<'a, BTreeMap<String, Result<Reply, AskError>>>;
}

/// A request that could not be sent.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("sending to robot `{robot}`: {why}")]
pub struct SendError {
    pub robot: String,
    pub why: String,
}

/// Why a request got no answer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AskError {
    #[error("robot `{robot}` did not answer within {waited:?}; the request expired unapplied")]
    Timeout { robot: String, waited: Duration },
    #[error("asking robot `{robot}`: {why}")]
    Failed { robot: String, why: String },
}

/// Why a virtual touch was not sent.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TouchError {
    #[error(
        "robot `{0}` takes at most {max} virtual touches a second",
        max = haptic_proto::touch::MAX_TOUCHES_PER_S
    )]
    TooMany(String),
    #[error(transparent)]
    Send(#[from] SendError),
}

/// The cell as the gateway keeps it.
#[derive(Debug, Clone)]
pub struct Cell {
    pub book: Arc<Mutex<RobotBook>>,
    pub history: Arc<History>,
    pub store: Arc<Mutex<ConfigStore>>,
    pub link: Arc<dyn RobotLink>,
    /// Goals as ROS 2 poses, for the robots a ROS motion stack drives.
    pub goal_poses: Option<Arc<crate::runtime::ros2::GoalPoses>>,
    /// Virtual touches of the last second, per robot.
    pub touch_rates: Arc<Mutex<HashMap<String, TouchRate>>>,
    /// How long a request to a robot waits for its answer.
    pub robot_answer: Duration,
    /// This gateway's role in the cell (active, or a standby), as its lease
    /// says; always active without a shared store.
    pub role: tokio::sync::watch::Receiver<crate::lease::Role>,
    /// The configuration in the shared store, when there is one (`store`
    /// then keeps its latest version read or written).
    pub shared: Option<Arc<crate::runtime::store::Shared>>,
    /// One configuration write at a time on this gateway.
    pub config_writes: Arc<tokio::sync::Mutex<()>>,
}

/// Who the gateway's own configuration pushes are by, in the history.
pub const GATEWAY_PUSH: &str = "gateway";

/// Why the configuration is pushed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Push {
    /// A person wrote it through the API: always recorded, with who (the
    /// `by` of the push) and what the write did, when said.
    Write { change: Option<String> },
    /// The gateway brings a robot up to date by itself: recorded only when
    /// taken.
    Own,
}

impl Cell {
    /// Takes the shared store's configuration when it is newer than this
    /// gateway's (another gateway wrote it): the workspace and the version
    /// the robots are brought to follow. Whether it changed.
    pub async fn refresh_config(&self) -> Result<bool, StoreError> {
        let Some(shared) = &self.shared else {
            return Ok(false);
        };
        let poisoned = |e: String| StoreError::Shared(format!("the gateway's state: {e}"));
        let known = self
            .store
            .lock()
            .map_err(|e| poisoned(e.to_string()))?
            .version();
        let Some((version, config, workspace)) = shared.newer_than(known).await? else {
            return Ok(false);
        };
        let mut store = self.store.lock().map_err(|e| poisoned(e.to_string()))?;
        if !store.adopt(version, config) {
            return Ok(false);
        }
        let mut book = self.book.lock().map_err(|e| poisoned(e.to_string()))?;
        book.set_workspace(workspace);
        book.set_config_version(version);
        tracing::info!(version, "shared configuration changed by another gateway");
        Ok(true)
    }

    /// Carries out the book's actions: events are recorded first, then
    /// goals sent, so that a goal's `sent` precedes its node's answer in the
    /// history.
    pub async fn carry_out(&self, actions: Vec<Action>) -> Result<(), SendError> {
        let mut goals = Vec::new();
        for a in actions {
            match a {
                Action::Record(r) => self.history.record(r),
                Action::SendGoal { robot, goal } => goals.push((robot, goal)),
                Action::PushConfig { robot } => {
                    // Not awaited: the dispatcher goes on while the robot
                    // answers (goals for it wait for that answer).
                    let me = self.clone();
                    tokio::spawn(async move {
                        me.sync_config(vec![robot], GATEWAY_PUSH, Push::Own).await
                    });
                }
            }
        }
        for (robot, goal) in goals {
            if let Some(g) = &self.goal_poses {
                g.sent(&robot, &goal);
            }
            self.link.goal(&robot, &goal).await?;
        }
        Ok(())
    }

    /// Sends the current shared configuration to `robots`, tells the book
    /// each answer, and records them in the history: what each robot said,
    /// by robot.
    pub async fn sync_config(
        &self,
        robots: Vec<String>,
        by: &str,
        push: Push,
    ) -> BTreeMap<String, Reply> {
        let Ok((sensing, version)) = self
            .store
            .lock()
            .map(|s| (s.config().node.clone(), s.version()))
        else {
            return BTreeMap::new();
        };
        let answers = self
            .link
            .push_config(
                self.fence(),
                robots,
                &sensing,
                version,
                by,
                self.robot_answer,
            )
            .await;
        let now = haptic_runtime::wall_clock_s();
        let mut acknowledged = BTreeMap::new();
        if let Ok(mut book) = self.book.lock() {
            for (robot, answer) in answers {
                book.config_answer(&robot, version, answer.as_ref().ok(), now);
                let reply = answer.unwrap_or_else(|e| Reply::refused(e.to_string()));
                acknowledged.insert(robot, reply);
            }
        }
        // A write is always recorded; the gateway's own pushes (to robots
        // coming online, or retried) only when they were taken, so that a
        // robot refusing every retry does not fill the history.
        let written = matches!(push, Push::Write { .. });
        if written || acknowledged.values().any(|r| r.accepted) {
            let change = match push {
                Push::Write { change } => change,
                Push::Own => None,
            };
            self.history.record(Record {
                robot: String::new(),
                t_s: now,
                event: EventDetail::Config(ConfigRecord {
                    version,
                    acknowledged: acknowledged.clone(),
                    by: written.then(|| by.to_owned()),
                    change,
                }),
                origin: None,
            });
        }
        acknowledged
    }

    /// Asks robot `robot` to reset its latched emergency stop, for
    /// `person`: its answer (a refusal says why), or why there was none.
    pub async fn reset(
        &self,
        robot: &str,
        person: String,
        reason: String,
    ) -> Result<Reply, AskError> {
        self.link
            .reset(self.fence(), robot, person, reason, self.robot_answer)
            .await
    }

    /// Sends a virtual touch to robot `robot`, at most
    /// [`MAX_TOUCHES_PER_S`](haptic_proto::touch::MAX_TOUCHES_PER_S) a
    /// second: a flood cannot fill its loop.
    pub async fn touch(
        &self,
        robot: &str,
        touch: VirtualTouch,
        now_s: f64,
    ) -> Result<(), TouchError> {
        let admitted = self
            .touch_rates
            .lock()
            .map_err(|_| SendError {
                robot: robot.to_owned(),
                why: "the touch counter is poisoned".into(),
            })?
            .entry(robot.to_owned())
            .or_default()
            .admit(now_s);
        if !admitted {
            return Err(TouchError::TooMany(robot.to_owned()));
        }
        Ok(self.link.touch(self.fence(), robot, touch).await?)
    }

    /// This gateway's id and epoch, on every command it sends.
    pub fn fence(&self) -> Fence {
        self.book
            .lock()
            .map(|b| b.fence())
            .unwrap_or_else(|poisoned| poisoned.into_inner().fence())
    }
}
