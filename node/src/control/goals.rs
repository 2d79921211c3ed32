//! A goal's life at the node: whom it is trusted from (this node's
//! gateways, online, not fenced off), the deadman that stops it when its
//! gateway is gone or hung, and what became of it.

use super::fence::Fence;
use super::{Control, Event, expired};
use haptic_proto::msg::{self, Goal, GoalState};
use std::collections::HashMap;

/// A goal being executed.
#[derive(Debug, Clone)]
pub(super) struct ActiveGoal {
    pub(super) goal: Goal,
    /// When the source was last seen missing (the deadman runs from then).
    pub(super) missing_since: Option<f64>,
    /// When it was taken (wall clock, as heartbeats are stamped).
    pub(super) taken_s: f64,
}

/// The goal running and what is known of the gateways.
#[derive(Debug, Clone, Default)]
pub(super) struct Goals {
    pub(super) active: Option<ActiveGoal>,
    /// Gateways whose liveliness token is present.
    pub(super) alive: HashMap<String, bool>,
    /// Each gateway's last heartbeat: when it came (wall clock) and the
    /// epoch it said the gateway holds (None: a standby).
    pub(super) heartbeats: HashMap<String, (f64, Option<u64>)>,
    /// The highest epoch seen: who may command the node.
    pub(super) fence: Fence,
}

impl Control {
    pub(super) fn watch_goal(&mut self, t: f64, stamp: f64, out: &mut Vec<Event>) {
        let Some(active) = &mut self.goals.active else {
            return;
        };
        if self.arm.goal_reached() {
            let g = active.goal.clone();
            self.goals.active = None;
            self.goal_status(stamp, &g, GoalState::Reached, None, out);
            return;
        }
        let deadman = self.config.node.deadman_timeout_s;
        let source = &active.goal.fence.source;
        let alive = self.goals.alive.get(source).copied().unwrap_or(false);
        // Gone: its liveliness missing for the deadman time. Hung: its
        // heartbeats (once it sent some) silent for that long.
        let lost = if alive {
            active.missing_since = None;
            self.goals
                .heartbeats
                .get(source)
                .map(|(last, _)| stamp - last)
                .filter(|silent| *silent >= deadman)
                .map(|silent| format!("lost the goal's source: no heartbeat for {silent:.2} s"))
        } else {
            let since = *active.missing_since.get_or_insert(t);
            (t - since >= deadman).then(|| "lost the goal's source".to_owned())
        };
        // Stepped down: its gateway's heartbeat no longer says the goal's
        // epoch (a standby now, or a new tenure). Overruled: another
        // gateway leads with a higher epoch. Either way nobody stands
        // behind the goal any more.
        let epoch = active.goal.fence.epoch;
        // Only a heartbeat sent after the goal counts (one sent before it
        // may still be on its way when the goal comes): one that came a
        // heartbeat period after it.
        let taken_s = active.taken_s;
        let stepped_down = || match self.goals.heartbeats.get(source) {
            Some((at, _)) if *at < taken_s + haptic_proto::keys::HEARTBEAT_S => None,
            Some((_, None)) => Some(format!(
                "its gateway `{source}` stepped down (a standby now)"
            )),
            Some((_, Some(e))) if *e != epoch => Some(format!(
                "its gateway `{source}` holds epoch {e} now, not the goal's {epoch}"
            )),
            _ => None,
        };
        let overruled = || {
            self.goals
                .fence
                .leader()
                .filter(|l| l.epoch > epoch)
                .map(|l| {
                    format!(
                        "gateway `{}` leads with epoch {}, above the goal's {epoch}",
                        l.source, l.epoch
                    )
                })
        };
        let lost = lost.or_else(stepped_down).or_else(overruled);
        if let Some(reason) = lost {
            let g = active.goal.clone();
            self.goals.active = None;
            self.arm.stop();
            self.goal_status(stamp, &g, GoalState::Aborted, Some(&reason), out);
        }
    }

    /// Why a command from `source` is not to be obeyed: not a gateway this
    /// node lists (`node.gateways`, when it lists them).
    fn unlisted(&self, source: &str) -> Option<String> {
        let trusted = &self.config.node.gateways;
        (!trusted.is_empty() && !trusted.iter().any(|g| g == source)).then(|| {
            format!(
                "`{source}` is not one of this node's gateways ({})",
                trusted.join(", ")
            )
        })
    }

    /// Why a command from `fence` is fenced off (an epoch below the highest
    /// seen, or another gateway's): logged with both epochs.
    fn fenced(&mut self, fence: &msg::Fence, stamp: f64) -> Option<String> {
        let refused = self.goals.fence.admit(fence, stamp).err();
        if let Some(why) = &refused {
            tracing::warn!(robot = %self.robot, "{why}");
        }
        refused
    }

    /// Why a goal from `fence` is not to be obeyed: not from a listed
    /// gateway, fenced off, or its gateway not online here (its liveliness
    /// unseen, so no deadman could watch it).
    fn untrusted(&mut self, fence: &msg::Fence, stamp: f64) -> Option<String> {
        let source = &fence.source;
        if let Some(why) = self.unlisted(source) {
            return Some(why);
        }
        // Fenced off first: a gateway that lost its lead is told so, even
        // while its heartbeats are still coming back.
        if let Err(why) = self.goals.fence.check(fence, stamp) {
            tracing::warn!(robot = %self.robot, "{why}");
            return Some(why);
        }
        if !self.gateway_there(source, stamp) {
            return Some(format!(
                "gateway `{source}` is not online here (its liveliness is not seen)"
            ));
        }
        self.fenced(fence, stamp)
    }

    /// A command other than a goal (a reset, a virtual touch, a
    /// configuration push) from `fence`: refused, saying why, when fenced.
    pub fn admit(&mut self, fence: &msg::Fence, stamp: f64) -> Result<(), String> {
        match self
            .unlisted(&fence.source)
            .or_else(|| self.fenced(fence, stamp))
        {
            Some(why) => Err(why),
            None => Ok(()),
        }
    }

    /// A goal from the network.
    pub fn goal(&mut self, stamp: f64, goal: Goal, expires_s: Option<f64>, out: &mut Vec<Event>) {
        let refuse = if let Some(late) = expired(stamp, expires_s) {
            late.reason
        } else if let Some(why) = self.untrusted(&goal.fence, stamp) {
            Some(why)
        } else if self.latched.is_some() {
            Some("an emergency stop is latched".to_owned())
        } else if !self.pipeline.tare().is_ready() {
            // Without the tare nothing is recognised: no safety reflex.
            Some(format!("not tared yet: {}", self.pipeline.tare().status()))
        } else if self.pipeline.recognizer().in_touch() {
            Some("the robot is being touched".to_owned())
        } else {
            self.arm.goal(goal.pose, goal.max_speed_mps).err()
        };
        if let Some(reason) = refuse {
            self.goal_status(stamp, &goal, GoalState::Refused, Some(&reason), out);
            return;
        }
        if let Some(old) = self.goals.active.take() {
            self.goal_status(
                stamp,
                &old.goal,
                GoalState::Aborted,
                Some("replaced by a newer goal"),
                out,
            );
        }
        self.goal_status(stamp, &goal, GoalState::Active, None, out);
        self.goals.active = Some(ActiveGoal {
            goal,
            missing_since: None,
            taken_s: stamp,
        });
    }

    /// A gateway's liveliness appeared or vanished.
    pub fn gateway(&mut self, id: &str, alive: bool) {
        self.goals.alive.insert(id.to_owned(), alive);
        if !alive {
            self.goals.heartbeats.remove(id);
            self.goals.fence.gone(id);
        }
    }

    /// A gateway's heartbeat, received at wall-clock `stamp` (not loop
    /// time: a simulated source catching up after an overrun runs its loop
    /// time ahead of the heartbeats), with the epoch it holds if active.
    pub fn heartbeat(&mut self, id: &str, epoch: Option<u64>, stamp: f64) {
        self.goals.heartbeats.insert(id.to_owned(), (stamp, epoch));
        if let Some(said) = self.goals.fence.heard(id, epoch, stamp) {
            tracing::info!(robot = %self.robot, "{said}");
        }
    }

    /// A gateway counts as there while its liveliness is present and, once
    /// it has sent heartbeats, while they keep coming (a hung gateway keeps
    /// its liveliness until its link's lease ends).
    fn gateway_there(&self, id: &str, stamp: f64) -> bool {
        let alive = self.goals.alive.get(id).copied().unwrap_or(false);
        let beating = self
            .goals
            .heartbeats
            .get(id)
            .is_none_or(|(last, _)| stamp - last < self.config.node.deadman_timeout_s);
        alive && beating
    }
}
