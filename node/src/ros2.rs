//! What the node says on ROS 2, per event (pure: events in, encoded
//! messages out; the publishing is in `runtime::ros2`).
//!
//! | topic (under the namespace) | type | from |
//! |---|---|---|
//! | `wrench` | geometry_msgs/msg/WrenchStamped | every wrench (100 Hz) |
//! | `contact` | geometry_msgs/msg/PointStamped | every located contact of a touch |
//! | `command` | haptic_msgs/msg/Command | every command |
//! | `contact_event` | haptic_msgs/msg/ContactEvent | every contact event |
//! | `emergency` | haptic_msgs/msg/Emergency | every emergency raised or cleared |
//! | `emergency_stop` | std_msgs/msg/Bool | the latched state, on change (transient local) |
//! | `servo_topic` | geometry_msgs/msg/TwistStamped | while following: the velocity, m/s, with every contact (100 Hz); a zero twist when it ends |
//! | `/diagnostics` (absolute) | diagnostic_msgs/msg/DiagnosticArray | the sensor health of every state that carries it: once a second, and at once when its level changes |

use crate::control::Event;
use haptic_proto::msg::EmergencyState;
use haptic_proto::ros2::{self, rmw::Qos};
use haptic_proto::{CommandClass, ContactPhase};

/// A topic the node publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    Wrench,
    Contact,
    Command,
    ContactEvent,
    Emergency,
    EmergencyStop,
    Servo,
    Diagnostics,
}

impl Topic {
    pub const ALL: [Topic; 8] = [
        Topic::Wrench,
        Topic::Contact,
        Topic::Command,
        Topic::ContactEvent,
        Topic::Emergency,
        Topic::EmergencyStop,
        Topic::Servo,
        Topic::Diagnostics,
    ];

    /// Its name under the namespace (the servo topic is absolute, from the
    /// configuration; `/diagnostics` is ROS's one place for them).
    pub fn leaf(self) -> &'static str {
        match self {
            Topic::Wrench => "wrench",
            Topic::Contact => "contact",
            Topic::Command => "command",
            Topic::ContactEvent => "contact_event",
            Topic::Emergency => "emergency",
            Topic::EmergencyStop => "emergency_stop",
            Topic::Servo => "servo",
            Topic::Diagnostics => "diagnostics",
        }
    }

    pub fn type_name(self) -> &'static str {
        match self {
            Topic::Wrench => "geometry_msgs/msg/WrenchStamped",
            Topic::Contact => "geometry_msgs/msg/PointStamped",
            Topic::Command => "haptic_msgs/msg/Command",
            Topic::ContactEvent => "haptic_msgs/msg/ContactEvent",
            Topic::Emergency => "haptic_msgs/msg/Emergency",
            Topic::EmergencyStop => "std_msgs/msg/Bool",
            Topic::Servo => "geometry_msgs/msg/TwistStamped",
            Topic::Diagnostics => "diagnostic_msgs/msg/DiagnosticArray",
        }
    }

    /// Reliable, keep-last 10; the latched emergency state keeps its last
    /// value for late subscribers (transient local, depth 1).
    pub fn qos(self) -> Qos {
        match self {
            Topic::EmergencyStop => Qos {
                reliable: true,
                transient_local: true,
                depth: 1,
            },
            _ => Qos {
                reliable: true,
                transient_local: false,
                depth: 10,
            },
        }
    }
}

/// What the mapping remembers between events.
#[derive(Debug, Clone)]
pub struct RosView {
    frame_id: String,
    /// The ROS node's name and the robot's id (the diagnostics' names).
    node: String,
    robot: String,
    /// While following: its unit direction, armor frame.
    following: Option<[f64; 3]>,
    /// The emergency state last said on `emergency_stop`.
    latched: Option<bool>,
    /// An emergency event was seen: from then on only events move the
    /// latch (a state batched before it must not flip it back).
    events_seen: bool,
}

impl RosView {
    pub fn new(frame_id: &str, node: &str, robot: &str) -> RosView {
        RosView {
            frame_id: frame_id.to_owned(),
            node: node.to_owned(),
            robot: robot.to_owned(),
            following: None,
            latched: None,
            events_seen: false,
        }
    }

    fn latch(&mut self, on: bool, out: &mut Vec<(Topic, Vec<u8>)>) {
        if self.latched != Some(on) {
            self.latched = Some(on);
            out.push((Topic::EmergencyStop, ros2::bool_msg(on)));
        }
    }

    fn stop_following(&mut self, stamp_s: f64, out: &mut Vec<(Topic, Vec<u8>)>) {
        if self.following.take().is_some() {
            out.push((
                Topic::Servo,
                ros2::twist_stamped(stamp_s, &self.frame_id, [0.0; 3], [0.0; 3]),
            ));
        }
    }

    /// The ROS messages `e` makes, appended to `out`.
    pub fn map(&mut self, e: &Event, out: &mut Vec<(Topic, Vec<u8>)>) {
        let frame = self.frame_id.clone();
        match e {
            Event::Wrench(w) => out.push((
                Topic::Wrench,
                ros2::wrench_stamped(w.header.stamp_s, &frame, w.force_n, w.moment_nm),
            )),
            Event::Contact(c) => {
                out.push((Topic::ContactEvent, ros2::contact_event(c, &frame)));
                let stamp = c.header.stamp_s;
                if c.contact.phase == ContactPhase::End {
                    self.stop_following(stamp, out);
                    return;
                }
                if let Some(p) = c.contact.position_m {
                    out.push((Topic::Contact, ros2::point_stamped(stamp, &frame, p)));
                }
                if let (Some(d), Some(v)) = (self.following, c.contact.follow_speed_mps) {
                    let linear = d.map(|x| x * v);
                    out.push((
                        Topic::Servo,
                        ros2::twist_stamped(stamp, &frame, linear, [0.0; 3]),
                    ));
                }
            }
            Event::Command(c) => {
                out.push((Topic::Command, ros2::command(c, &frame)));
                let r = &c.recognized;
                match r.command.class() {
                    CommandClass::ForceFollowing => {
                        self.following = r.direction.or_else(|| r.command.follow_direction());
                    }
                    CommandClass::Emergency => self.stop_following(c.header.stamp_s, out),
                    CommandClass::Gesture => {}
                }
            }
            Event::Emergency(em) => {
                out.push((Topic::Emergency, ros2::emergency(em, &frame)));
                if em.state == EmergencyState::Raised {
                    self.stop_following(em.header.stamp_s, out);
                }
                self.events_seen = true;
                self.latch(em.state == EmergencyState::Raised, out);
            }
            Event::State(s) => {
                // The state says the latched emergency from the start (and
                // after any event lost on the way).
                if !self.events_seen {
                    self.latch(s.emergency.is_some(), out);
                }
                // The node puts its sensor health in a state once a second
                // (`diagnostic_updater`'s period) and on a change.
                if let Some(h) = &s.health {
                    let status = ros2::diagnostics(h, &self.node, &self.robot);
                    out.push((
                        Topic::Diagnostics,
                        ros2::diagnostic_array(s.header.stamp_s, "", &status),
                    ));
                }
            }
            Event::GoalStatus(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haptic_proto::msg::{CommandEvent, ContactEvent, ContactInfo, Header, Recognized};
    use haptic_proto::ros2::cdr::CdrReader;
    use haptic_proto::{Command, EmergencyCause};

    fn contact(phase: ContactPhase, follow: Option<f64>) -> Event {
        Event::Contact(ContactEvent {
            header: Header::new("r", 1, 2.0),
            contact: ContactInfo {
                phase,
                position_m: Some([0.1, 0.0, 0.05]),
                sigma_m: Some([0.001; 3]),
                force_n: [-3.0, 0.0, 0.0],
                force_norm_n: 3.0,
                face: Some("right".into()),
                flags: Vec::new(),
                follow_speed_mps: follow,
            },
        })
    }

    fn command(c: Command, direction: Option<[f64; 3]>) -> Event {
        Event::Command(CommandEvent {
            header: Header::new("r", 1, 2.0),
            recognized: Recognized {
                command: c,
                cause: (c == Command::EmergencyStop).then_some(EmergencyCause::ForceRate),
                force_norm_n: 3.0,
                force_rate_n_per_s: 1.0,
                direction,
                speed_mps: direction.map(|_| 0.04),
                start_m: None,
                stroke_length_m: None,
                gesture: None,
                area_margin_m: None,
                area_margin_sigma_m: None,
            },
        })
    }

    /// The linear part of a TwistStamped.
    fn linear(b: &[u8]) -> [f64; 3] {
        let mut r = CdrReader::new(b).unwrap();
        r.i32().unwrap();
        r.u32().unwrap();
        r.string().unwrap();
        [r.f64().unwrap(), r.f64().unwrap(), r.f64().unwrap()]
    }

    fn servo(out: &[(Topic, Vec<u8>)]) -> Vec<[f64; 3]> {
        out.iter()
            .filter(|(t, _)| *t == Topic::Servo)
            .map(|(_, b)| linear(b))
            .collect()
    }

    #[test]
    fn following_sends_twists_along_the_push_and_a_zero_at_the_end() {
        let mut v = RosView::new("haptic_armor", "haptic_node", "r");
        let mut out = Vec::new();
        // Before following: contacts, no twist.
        v.map(&contact(ContactPhase::Start, None), &mut out);
        assert!(servo(&out).is_empty());
        let topics: Vec<Topic> = out.iter().map(|(t, _)| *t).collect();
        assert_eq!(topics, [Topic::ContactEvent, Topic::Contact]);
        v.map(
            &command(Command::FollowLeft, Some([-1.0, 0.0, 0.0])),
            &mut out,
        );
        v.map(&contact(ContactPhase::Update, Some(0.05)), &mut out);
        v.map(&contact(ContactPhase::Update, Some(0.08)), &mut out);
        assert_eq!(servo(&out), [[-0.05, 0.0, 0.0], [-0.08, 0.0, 0.0]]);
        out.clear();
        v.map(&contact(ContactPhase::End, None), &mut out);
        assert_eq!(servo(&out), [[0.0; 3]]);
        // Only once, and nothing after.
        out.clear();
        v.map(&contact(ContactPhase::End, None), &mut out);
        v.map(&contact(ContactPhase::Start, None), &mut out);
        assert!(servo(&out).is_empty());
    }

    #[test]
    fn the_sensor_health_goes_to_diagnostics_once_a_second_and_on_a_change() {
        let config = haptic_core::config::NodeConfig::default();
        let mut control = crate::control::Control::new(
            config.clone(),
            config.validate().unwrap(),
            Box::new(crate::arm::SimArm::from_config(&config.arm)),
            "sim",
        );
        let mut v = RosView::new("f", "haptic_node", "r");
        let mut said = Vec::new();
        for k in 0..150 {
            // States at 50 Hz for 3 s, the node's own.
            let stamp = 100.0 + f64::from(k) / 50.0;
            let s = control.state(stamp);
            let mut out = Vec::new();
            v.map(&Event::State(Box::new(s)), &mut out);
            if out.iter().any(|(t, _)| *t == Topic::Diagnostics) {
                said.push(k);
            }
        }
        assert_eq!(said, [0, 50, 100], "once a second");
    }

    #[test]
    fn an_emergency_stops_the_twists_and_latches_the_state() {
        let mut v = RosView::new("f", "haptic_node", "r");
        let mut out = Vec::new();
        v.map(&command(Command::FollowUp, None), &mut out);
        v.map(&contact(ContactPhase::Update, Some(0.1)), &mut out);
        assert_eq!(
            servo(&out),
            [[0.0, 0.0, 0.1]],
            "the command's own direction"
        );
        out.clear();
        v.map(&command(Command::EmergencyStop, None), &mut out);
        assert_eq!(servo(&out), [[0.0; 3]]);
        let em = |state| {
            Event::Emergency(haptic_proto::msg::EmergencyEvent {
                header: Header::new("r", 1, 3.0),
                state,
                cause: EmergencyCause::ForceRate,
                detail: "slap".into(),
                reset_by: None,
                reset_reason: None,
            })
        };
        out.clear();
        v.map(&em(EmergencyState::Raised), &mut out);
        v.map(&em(EmergencyState::Raised), &mut out);
        let latched: Vec<&Vec<u8>> = out
            .iter()
            .filter(|(t, _)| *t == Topic::EmergencyStop)
            .map(|(_, b)| b)
            .collect();
        assert_eq!(latched, [&ros2::bool_msg(true)], "said on change only");
        // A state batched before the event (no emergency yet) does not
        // flip it back.
        let mut state = crate::control::Control::new(
            haptic_core::config::NodeConfig::default(),
            haptic_core::config::NodeConfig::default()
                .validate()
                .unwrap(),
            Box::new(crate::arm::SimArm::from_config(&Default::default())),
            "sim",
        )
        .state(3.0);
        state.emergency = None;
        state.health = None;
        out.clear();
        v.map(&Event::State(Box::new(state)), &mut out);
        assert!(out.is_empty(), "{out:?}");
        out.clear();
        v.map(&em(EmergencyState::Cleared), &mut out);
        assert!(out.contains(&(Topic::EmergencyStop, ros2::bool_msg(false))));
        assert!(servo(&out).is_empty());
    }
}
