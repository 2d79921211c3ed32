//! The fence: which gateway may command this node. Every goal, reset,
//! virtual touch and configuration push carries its gateway's id and epoch
//! (`msg::Fence`); the node keeps the highest epoch it has seen, from the
//! commands it took and from the gateways' heartbeats (whose key says which
//! gateway sent them), and refuses a command below it, or at it from
//! another gateway. A gateway that lost its lease (hung, cut off) and
//! comes back still believing it leads is refused here, whatever the
//! network did: at most one gateway commands the robot.
//!
//! Two rules keep the fence from holding a node nobody can command: an
//! epoch more than [`FUTURE_MS`] ahead of the node's clock is refused (a
//! tenure cannot begin in the future), and the highest epoch of a gateway
//! that is gone (its liveliness vanished) is forgotten, back to the highest
//! one a gateway still there holds.

use haptic_proto::msg;
use std::collections::HashMap;

/// How far ahead of this node's clock an epoch may be (clock skew between
/// hosts), ms.
pub const FUTURE_MS: u64 = 60_000;

#[derive(Debug, Clone, Default)]
pub(super) struct Fence {
    /// The highest epoch seen, and the gateway holding it.
    highest: Option<(u64, String)>,
    /// The highest epoch each gateway was seen to hold (its heartbeats, the
    /// commands taken from it).
    held: HashMap<String, u64>,
}

impl Fence {
    /// The gateway holding the highest epoch, and the epoch.
    pub fn leader(&self) -> Option<msg::Fence> {
        self.highest.as_ref().map(|(e, g)| msg::Fence {
            source: g.clone(),
            epoch: *e,
        })
    }

    /// A command from `f`, at wall-clock `now_s`: taken (its epoch, if
    /// higher, becomes the highest), or refused saying both epochs.
    pub fn admit(&mut self, f: &msg::Fence, now_s: f64) -> Result<(), String> {
        self.check(f, now_s)?;
        self.hold(&f.source, f.epoch);
        Ok(())
    }

    /// Whether a command from `f` would be taken, the fence unchanged.
    pub fn check(&self, f: &msg::Fence, now_s: f64) -> Result<(), String> {
        not_in_the_future(f.epoch, now_s)
            .map_err(|why| format!("gateway `{}`: {why}: refused", f.source))?;
        match &self.highest {
            Some((e, g)) if f.epoch < *e => Err(format!(
                "fenced: gateway `{}` sent epoch {}, below epoch {e} of `{g}`",
                f.source, f.epoch
            )),
            Some((e, g)) if f.epoch == *e && *g != f.source => Err(format!(
                "fenced: gateway `{}` sent epoch {e}, which `{g}` holds",
                f.source
            )),
            _ => Ok(()),
        }
    }

    /// Gateway `id`'s heartbeat says it holds `epoch` (`None`: a standby).
    /// Returns what changed, to log, when the highest epoch rose.
    pub fn heard(&mut self, id: &str, epoch: Option<u64>, now_s: f64) -> Option<String> {
        let epoch = epoch?;
        if not_in_the_future(epoch, now_s).is_err() {
            return None;
        }
        let before = self.highest.clone();
        self.hold(id, epoch);
        (self.highest != before).then(|| match before {
            Some((e, g)) => {
                format!("gateway `{id}` leads with epoch {epoch} (was `{g}`, epoch {e})")
            }
            None => format!("gateway `{id}` leads with epoch {epoch}"),
        })
    }

    /// Gateway `id` is gone (its liveliness vanished): what it held is
    /// forgotten.
    pub fn gone(&mut self, id: &str) {
        self.held.remove(id);
        if self.highest.as_ref().is_some_and(|(_, g)| g == id) {
            self.highest = self
                .held
                .iter()
                .max_by_key(|(g, e)| (**e, std::cmp::Reverse((*g).clone())))
                .map(|(g, e)| (*e, g.clone()));
        }
    }

    fn hold(&mut self, id: &str, epoch: u64) {
        let held = self.held.entry(id.to_owned()).or_insert(epoch);
        *held = (*held).max(epoch);
        if self.highest.as_ref().is_none_or(|(e, _)| epoch > *e) {
            self.highest = Some((epoch, id.to_owned()));
        }
    }
}

fn not_in_the_future(epoch: u64, now_s: f64) -> Result<(), String> {
    let now_ms = (now_s * 1e3) as u64;
    match epoch > now_ms.saturating_add(FUTURE_MS) {
        true => Err(format!(
            "epoch {epoch} is more than {} s ahead of this node's clock ({now_ms})",
            FUTURE_MS / 1000
        )),
        false => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOW_S: f64 = 1.8e9;

    fn from(source: &str, epoch: u64) -> msg::Fence {
        msg::Fence {
            source: source.into(),
            epoch,
        }
    }

    #[test]
    fn a_lower_epoch_or_another_gateways_epoch_is_refused_naming_both() {
        let mut f = Fence::default();
        assert!(f.admit(&from("gw-a", 100), NOW_S).is_ok());
        assert!(f.admit(&from("gw-a", 100), NOW_S).is_ok(), "its own again");
        // gw-b takes over.
        assert!(f.admit(&from("gw-b", 200), NOW_S).is_ok());
        assert_eq!(f.leader(), Some(from("gw-b", 200)));
        let why = f.admit(&from("gw-a", 100), NOW_S).unwrap_err();
        assert_eq!(
            why,
            "fenced: gateway `gw-a` sent epoch 100, below epoch 200 of `gw-b`"
        );
        let why = f.admit(&from("gw-a", 200), NOW_S).unwrap_err();
        assert!(why.contains("epoch 200, which `gw-b` holds"), "{why}");
        assert!(f.admit(&from("gw-a", 300), NOW_S).is_ok(), "a new tenure");
    }

    #[test]
    fn heartbeats_raise_the_fence_before_any_command() {
        let mut f = Fence::default();
        assert!(f.heard("gw-a", None, NOW_S).is_none(), "a standby");
        let said = f.heard("gw-a", Some(100), NOW_S).unwrap();
        assert_eq!(said, "gateway `gw-a` leads with epoch 100");
        let said = f.heard("gw-b", Some(200), NOW_S).unwrap();
        assert!(said.contains("was `gw-a`, epoch 100"), "{said}");
        assert!(f.heard("gw-b", Some(200), NOW_S).is_none(), "said once");
        // The old leader's late goal, before gw-b sent any command.
        assert!(f.admit(&from("gw-a", 100), NOW_S).is_err());
    }

    #[test]
    fn an_epoch_in_the_future_or_of_a_gateway_gone_cannot_hold_the_node() {
        let mut f = Fence::default();
        let now_ms = (NOW_S * 1e3) as u64;
        let why = f
            .admit(&from("forger", now_ms + FUTURE_MS + 1), NOW_S)
            .unwrap_err();
        assert!(why.contains("ahead of this node's clock"), "{why}");
        assert!(f.heard("forger", Some(u64::MAX / 2), NOW_S).is_none());
        assert_eq!(f.leader(), None);
        // A gateway that held the highest epoch is gone: back to the
        // highest one still there.
        f.heard("gw-a", Some(100), NOW_S);
        f.heard("gw-b", Some(200), NOW_S);
        f.gone("gw-b");
        assert_eq!(f.leader(), Some(from("gw-a", 100)));
        assert!(f.admit(&from("gw-a", 100), NOW_S).is_ok());
        f.gone("gw-a");
        assert_eq!(f.leader(), None);
    }
}
