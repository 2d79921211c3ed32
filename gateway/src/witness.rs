//! Presence from a robot's own states, when its liveliness token does not
//! reach this gateway. Pure: the dispatch passes each message and the time
//! in ([`Witness::feed`]) and the time alone at intervals
//! ([`Witness::tick`]), and handles the presence it is given first.
//!
//! Why: Zenoh 1.10.2's routers push the tokens that already exist to a
//! router that joins only when the routing tree says it is new there, and
//! a gateway restarted within about a second of being killed can take the
//! old one's place in the other routers' trees and be pushed nothing. Its
//! subscriptions still reach the robots, so their states come and their
//! tokens never do. Measured in `tests/it/hosts.rs`'s cell (a gateway
//! killed and started again at once, 20 times): a robot was missing in 8
//! of the 20 restarts, each time with its states arriving (about 500 in 10
//! s, counted as strays), and never once the restart waited 1.5 s (12 of
//! 12). The node's view of a restarted gateway was not affected in the
//! same drill (every goal taken was obeyed).
//!
//! So a robot whose states keep coming without its token is taken as
//! online, by its states: after [`WITNESS_STATES`] of them over at least
//! [`WITNESS_AFTER_S`] (a stray sample, or a few, make nothing), and
//! offline again once they stop for [`SILENT_S`] (the cell's Zenoh lease:
//! as long as a token outlives a cut link). The token, when it comes,
//! takes over (its going away is then what takes the robot offline). With
//! the router's access control, only the robot itself can publish its
//! states, as only it can declare its token.

use crate::runtime::inbound::Inbound;
use std::collections::{BTreeMap, BTreeSet};

/// States needed before a robot without a token counts as online (they
/// come at 50 Hz).
pub const WITNESS_STATES: u32 = 10;
/// ... and over at least this long, s.
pub const WITNESS_AFTER_S: f64 = 1.0;
/// A robot online by its states goes offline when none came for this
/// long, s (the lease of the cell's Zenoh links, `config/zenoh/*.json5`).
pub const SILENT_S: f64 = 3.0;
/// Robots without a token followed at once: ids beyond are not counted
/// (a flood of made-up ids cannot grow the map).
pub const MAX_UNSEEN: usize = 1024;

/// States from a robot whose token is not seen.
#[derive(Debug, Clone, Copy)]
struct Heard {
    first_s: f64,
    last_s: f64,
    count: u32,
    /// Taken as online (a presence was given for it).
    online: bool,
}

/// Which robots' tokens are seen, and what the others' states say.
#[derive(Debug, Default)]
pub struct Witness {
    tokens: BTreeSet<String>,
    heard: BTreeMap<String, Heard>,
}

impl Witness {
    pub fn new() -> Witness {
        Witness::default()
    }

    /// The presence to handle before `msg`, if `msg` makes a robot online
    /// by its states.
    pub fn feed(&mut self, msg: &Inbound, now: f64) -> Option<Inbound> {
        match msg {
            Inbound::Presence { robot, online } => {
                // The token speaks for the robot from now on.
                self.heard.remove(robot);
                if *online {
                    self.tokens.insert(robot.clone());
                } else {
                    self.tokens.remove(robot);
                }
                None
            }
            Inbound::State(s) if !self.tokens.contains(&s.header.robot) => {
                let robot = &s.header.robot;
                if !self.heard.contains_key(robot) && self.heard.len() >= MAX_UNSEEN {
                    return None;
                }
                let h = self.heard.entry(robot.clone()).or_insert(Heard {
                    first_s: now,
                    last_s: now,
                    count: 0,
                    online: false,
                });
                if !h.online && now - h.last_s > SILENT_S {
                    // A pause: counting starts again.
                    h.first_s = now;
                    h.count = 0;
                }
                h.count = h.count.saturating_add(1);
                h.last_s = now;
                let witnessed =
                    !h.online && h.count >= WITNESS_STATES && now - h.first_s >= WITNESS_AFTER_S;
                if witnessed {
                    h.online = true;
                    return Some(Inbound::Presence {
                        robot: robot.clone(),
                        online: true,
                    });
                }
                None
            }
            _ => None,
        }
    }

    /// The robots online by their states whose states stopped: each goes
    /// offline. Robots counted but never taken online are forgotten after
    /// the same silence.
    pub fn tick(&mut self, now: f64) -> Vec<Inbound> {
        let mut gone = Vec::new();
        self.heard.retain(|robot, h| {
            let silent = now - h.last_s > SILENT_S;
            if silent && h.online {
                gone.push(Inbound::Presence {
                    robot: robot.clone(),
                    online: false,
                });
            }
            !silent
        });
        gone
    }

    /// Whether `robot` is online by its states (its token not seen): what
    /// the unit tests look at.
    #[cfg(test)]
    pub fn by_states(&self, robot: &str) -> bool {
        self.heard.get(robot).is_some_and(|h| h.online)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haptic_proto::msg::Pose;

    fn state(robot: &str) -> Inbound {
        let pose = Pose {
            position_m: [0.4, 0.0, 0.3],
            rpy_rad: [0.0; 3],
        };
        Inbound::State(Box::new(crate::robots::tests::robot_state(
            robot, pose, false, false,
        )))
    }

    fn presence(robot: &str, online: bool) -> Inbound {
        Inbound::Presence {
            robot: robot.into(),
            online,
        }
    }

    /// States at 50 Hz from `t0` for `secs`: the presences given.
    fn states(w: &mut Witness, robot: &str, t0: f64, secs: f64) -> Vec<(f64, Inbound)> {
        let mut out = Vec::new();
        let n = (secs * 50.0) as u32;
        for i in 0..n {
            let t = t0 + f64::from(i) * 0.02;
            if let Some(p) = w.feed(&state(robot), t) {
                out.push((t, p));
            }
        }
        out
    }

    fn is_presence(m: &Inbound, id: &str, on: bool) -> bool {
        matches!(m, Inbound::Presence { robot, online } if robot == id && *online == on)
    }

    #[test]
    fn states_without_a_token_make_a_robot_online_after_a_second_and_offline_when_they_stop() {
        let mut w = Witness::new();
        let given = states(&mut w, "arm-b", 100.0, 2.0);
        assert_eq!(given.len(), 1, "{given:?}");
        let (t, p) = &given[0];
        assert!(is_presence(p, "arm-b", true));
        assert!((t - 100.0 - WITNESS_AFTER_S).abs() < 0.03, "after {t}");
        assert!(w.by_states("arm-b"));
        // Still coming: nothing to say.
        assert!(w.tick(102.5).is_empty());
        // Stopped at 102: offline once silent for SILENT_S.
        assert!(w.tick(102.0 + SILENT_S - 0.1).is_empty());
        let gone = w.tick(102.0 + SILENT_S + 0.1);
        assert_eq!(gone.len(), 1);
        assert!(is_presence(&gone[0], "arm-b", false));
        assert!(!w.by_states("arm-b"));
        // Back again: online again after the same second.
        let again = states(&mut w, "arm-b", 110.0, 1.5);
        assert_eq!(again.len(), 1);
    }

    #[test]
    fn a_few_stray_states_or_a_burst_make_no_robot() {
        let mut w = Witness::new();
        // Nine states spread over three seconds: fewer than needed.
        for i in 0..9 {
            assert!(w.feed(&state("ghost"), f64::from(i) * 0.3).is_none());
        }
        // A burst of a hundred within 0.1 s: not for a second.
        let mut w = Witness::new();
        for i in 0..100 {
            assert!(w.feed(&state("ghost"), f64::from(i) * 0.001).is_none());
        }
        // One every four seconds: each pause starts the count again.
        let mut w = Witness::new();
        for i in 0..20 {
            assert!(w.feed(&state("ghost"), f64::from(i) * 4.0).is_none());
        }
        assert!(w.tick(1000.0).is_empty());
    }

    #[test]
    fn a_robot_with_its_token_is_never_witnessed_and_the_token_takes_over() {
        let mut w = Witness::new();
        assert!(w.feed(&presence("arm-a", true), 0.0).is_none());
        assert!(states(&mut w, "arm-a", 0.0, 3.0).is_empty());
        // Online by its states, then its token arrives: nothing more to
        // give, and its silence no longer takes it offline (the token's
        // going away will).
        assert_eq!(states(&mut w, "arm-b", 0.0, 2.0).len(), 1);
        assert!(w.feed(&presence("arm-b", true), 2.0).is_none());
        assert!(!w.by_states("arm-b"));
        assert!(w.tick(100.0).is_empty());
        // The token gone: its states count again from the start.
        assert!(w.feed(&presence("arm-b", false), 100.0).is_none());
        let given = states(&mut w, "arm-b", 101.0, 2.0);
        assert_eq!(given.len(), 1);
        assert!(given[0].0 >= 101.0 + WITNESS_AFTER_S - 0.03);
    }

    #[test]
    fn made_up_ids_cannot_grow_it_past_its_bound() {
        let mut w = Witness::new();
        for i in 0..(MAX_UNSEEN + 500) {
            w.feed(&state(&format!("r{i}")), 0.0);
        }
        assert_eq!(w.heard.len(), MAX_UNSEEN);
        // Forgotten after the silence.
        assert!(w.tick(SILENT_S + 1.0).is_empty());
        assert!(w.heard.is_empty());
    }
}
