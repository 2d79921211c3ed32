//! The live, non-stored view of a robot for the dashboard: its contacts, the
//! force magnitude and rate from its wrench telemetry, its commands and its
//! pose, decimated to a rate a browser can draw. Pure: the runtime feeds the
//! events in (with their own stamps), the HTTP layer fans the output out.
//!
//! A node publishes wrench and contact updates at 100 Hz each (and its state
//! at 50 Hz); the decimator sends at most one [`LiveMsg::Sample`] per
//! [`SAMPLE_PERIOD_S`] per robot, carrying the peak |F| and the peak
//! |d|F|/dt| seen inside the window so that a slap's spike is never lost
//! between two windows, plus the window's last contact. A touch's end is sent
//! at once. States go out at [`STATE_PERIOD_S`]; commands all go out.

use crate::runtime::inbound::Inbound;
use haptic_proto::msg::{CommandEvent, ContactEvent, MotionState, RobotState, WrenchEvent};
use haptic_proto::{Command, ContactPhase, EmergencyCause};
use serde::Serialize;
use std::collections::HashMap;

/// At most one sample per robot this often (50 Hz).
pub const SAMPLE_PERIOD_S: f64 = 0.02;
/// At most one state per robot this often (10 Hz).
pub const STATE_PERIOD_S: f64 = 0.1;
/// The shortest stamp difference a force rate is taken over.
pub const MIN_RATE_DT_S: f64 = 0.005;

/// One message of a robot's live stream (`GET /api/v1/robots/{id}/live`).
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum LiveMsg {
    /// A window of force telemetry and contacts.
    Sample(LiveSample),
    /// A recognized command, with the recognizer's own force and rate.
    Command(LiveCommand),
    /// Where the robot is and what it does.
    State(LiveState),
}

impl LiveMsg {
    pub fn robot(&self) -> &str {
        match self {
            LiveMsg::Sample(s) => &s.robot,
            LiveMsg::Command(c) => &c.robot,
            LiveMsg::State(s) => &s.robot,
        }
    }

    /// The SSE event name.
    pub fn kind(&self) -> &'static str {
        match self {
            LiveMsg::Sample(_) => "sample",
            LiveMsg::Command(_) => "command",
            LiveMsg::State(_) => "state",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct LiveSample {
    pub robot: String,
    /// Stamp of the window's last event, Unix seconds.
    pub t_s: f64,
    /// The last external force, armor frame.
    pub force_n: [f64; 3],
    /// The largest |F| inside the window.
    pub peak_force_n: f64,
    /// The largest |d|F|/dt| inside the window, from wrench samples at
    /// least [`MIN_RATE_DT_S`] apart (the node's recognizer measures its
    /// own, finer rate at 1 kHz: see the commands).
    pub peak_rate_n_per_s: f64,
    /// A touch started inside the window (a new stroke trail begins).
    pub touch_began: bool,
    /// The window's last contact event, if any.
    #[schema(value_type = Option<Object>)]
    pub contact: Option<ContactEvent>,
}

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct LiveCommand {
    pub robot: String,
    pub t_s: f64,
    #[schema(value_type = String)]
    pub command: Command,
    #[schema(value_type = Option<String>)]
    pub cause: Option<EmergencyCause>,
    /// For a `gesture` command: the taught gesture's name.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gesture: Option<String>,
    pub force_norm_n: f64,
    pub force_rate_n_per_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct LiveState {
    pub robot: String,
    pub t_s: f64,
    /// The armor frame's origin in the workspace frame.
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    #[schema(value_type = String)]
    pub motion: MotionState,
    pub touched: bool,
    pub emergency: bool,
    /// The goal's position, if one is active.
    pub goal_position_m: Option<[f64; 3]>,
}

/// One robot's open window.
#[derive(Debug, Default)]
struct Window {
    /// Stamp from which the next sample may go.
    next_sample_t: f64,
    next_state_t: f64,
    /// Anything accumulated since the last sample.
    pending: bool,
    peak_force_n: f64,
    peak_rate_n_per_s: f64,
    force_n: [f64; 3],
    touch_began: bool,
    contact: Option<ContactEvent>,
    /// The previous wrench sample's stamp and |F|, for the rate.
    last_wrench: Option<(f64, f64)>,
}

/// Every robot's windows.
#[derive(Debug, Default)]
pub struct Decimator {
    robots: HashMap<String, Window>,
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl Decimator {
    pub fn new() -> Decimator {
        Decimator::default()
    }

    fn window(&mut self, robot: &str) -> &mut Window {
        self.robots.entry(robot.to_owned()).or_default()
    }

    /// A wrench telemetry sample; returns a sample when the window is due.
    pub fn wrench(&mut self, w: &WrenchEvent) -> Option<LiveMsg> {
        let t = w.header.stamp_s;
        let robot = w.header.robot.clone();
        let win = self.window(&robot);
        let magnitude = norm(w.force_n);
        // Stamps are the wall clock when a tick ran: a node catching up
        // after an overrun stamps samples close together, so the rate is
        // only taken over at least MIN_RATE_DT_S.
        match win.last_wrench {
            Some((t0, m0)) if t - t0 >= MIN_RATE_DT_S => {
                let rate = ((magnitude - m0) / (t - t0)).abs();
                win.peak_rate_n_per_s = win.peak_rate_n_per_s.max(rate);
                win.last_wrench = Some((t, magnitude));
            }
            Some((t0, _)) if t >= t0 => {}
            _ => win.last_wrench = Some((t, magnitude)),
        }
        win.peak_force_n = win.peak_force_n.max(magnitude);
        win.force_n = w.force_n;
        win.pending = true;
        Self::due(&robot, win, t, false)
    }

    /// A contact event; a touch's end goes out at once.
    pub fn contact(&mut self, c: &ContactEvent) -> Option<LiveMsg> {
        let t = c.header.stamp_s;
        let robot = c.header.robot.clone();
        let win = self.window(&robot);
        win.peak_force_n = win.peak_force_n.max(c.contact.force_norm_n);
        win.force_n = c.contact.force_n;
        if c.contact.phase == ContactPhase::Start {
            win.touch_began = true;
        }
        let end = c.contact.phase == ContactPhase::End;
        win.contact = Some(c.clone());
        win.pending = true;
        Self::due(&robot, win, t, end)
    }

    fn due(robot: &str, win: &mut Window, t: f64, now: bool) -> Option<LiveMsg> {
        if !win.pending || (!now && t < win.next_sample_t) {
            return None;
        }
        win.next_sample_t = t + SAMPLE_PERIOD_S;
        win.pending = false;
        let sample = LiveSample {
            robot: robot.to_owned(),
            t_s: t,
            force_n: win.force_n,
            peak_force_n: std::mem::take(&mut win.peak_force_n),
            peak_rate_n_per_s: std::mem::take(&mut win.peak_rate_n_per_s),
            touch_began: std::mem::take(&mut win.touch_began),
            contact: win.contact.take(),
        };
        Some(LiveMsg::Sample(sample))
    }

    /// A robot state; returns one at most every [`STATE_PERIOD_S`].
    pub fn state(&mut self, s: &RobotState) -> Option<LiveMsg> {
        let t = s.header.stamp_s;
        let win = self.window(&s.header.robot);
        if t < win.next_state_t {
            return None;
        }
        win.next_state_t = t + STATE_PERIOD_S;
        Some(LiveMsg::State(LiveState {
            robot: s.header.robot.clone(),
            t_s: t,
            position_m: s.pose.position_m,
            velocity_mps: s.velocity_mps,
            motion: s.motion,
            touched: s.touched,
            emergency: s.emergency.is_some(),
            goal_position_m: s.goal.as_ref().map(|g| g.pose.position_m),
        }))
    }

    /// Every command goes out.
    pub fn command(c: &CommandEvent) -> LiveMsg {
        LiveMsg::Command(LiveCommand {
            robot: c.header.robot.clone(),
            t_s: c.header.stamp_s,
            command: c.recognized.command,
            cause: c.recognized.cause,
            gesture: c.recognized.gesture.clone(),
            force_norm_n: c.recognized.force_norm_n,
            force_rate_n_per_s: c.recognized.force_rate_n_per_s,
        })
    }

    /// Any message from a robot: what goes out to its live view, if anything.
    pub fn feed(&mut self, m: &Inbound) -> Option<LiveMsg> {
        match m {
            Inbound::Wrench(w) => self.wrench(w),
            Inbound::Contact(c) => self.contact(c),
            Inbound::State(s) => self.state(s),
            Inbound::Command(c) => Some(Self::command(c)),
            Inbound::Presence { .. } | Inbound::Emergency(_) | Inbound::GoalStatus(_) => None,
        }
    }

    /// A robot that went offline: its windows are dropped.
    pub fn forget(&mut self, robot: &str) {
        self.robots.remove(robot);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use haptic_proto::msg::Header;

    fn wrench(robot: &str, t: f64, fz: f64) -> WrenchEvent {
        WrenchEvent {
            header: Header::new(robot, 0, t),
            force_n: [0.0, 0.0, -fz],
            moment_nm: [0.0; 3],
        }
    }

    fn contact(t: f64, phase: ContactPhase, x: f64) -> ContactEvent {
        ContactEvent {
            header: Header::new("a", 0, t),
            contact: haptic_proto::msg::ContactInfo {
                phase,
                position_m: Some([x, 0.0, 0.107]),
                sigma_m: Some([0.001; 3]),
                force_n: [0.0, 0.0, -2.0],
                force_norm_n: 2.0,
                face: Some("top".into()),
                flags: Vec::new(),
                follow_speed_mps: None,
            },
        }
    }

    fn sample(m: Option<LiveMsg>) -> Option<LiveSample> {
        match m {
            Some(LiveMsg::Sample(s)) => Some(s),
            _ => None,
        }
    }

    #[test]
    fn telemetry_at_100_hz_leaves_at_50_hz_with_the_spike_kept() {
        let mut d = Decimator::new();
        let mut out = Vec::new();
        // One second at 100 Hz; a slap peaks at 10 N in one sample at 0.505 s.
        for k in 0..100 {
            let t = 1000.0 + f64::from(k) * 0.01 + 0.005;
            let f = if k == 50 { 10.0 } else { 0.1 };
            out.extend(sample(d.wrench(&wrench("a", t, f))));
        }
        assert!(
            (49..=51).contains(&out.len()),
            "{} samples in a second",
            out.len()
        );
        let peak = out.iter().map(|s| s.peak_force_n).fold(0.0_f64, f64::max);
        assert!((peak - 10.0).abs() < 1e-9, "peak {peak}");
        let rate = out
            .iter()
            .map(|s| s.peak_rate_n_per_s)
            .fold(0.0_f64, f64::max);
        assert!((rate - 990.0).abs() < 1e-6, "rate {rate}");
        // Every window after the spike's reports it once, not repeatedly.
        assert_eq!(out.iter().filter(|s| s.peak_force_n > 5.0).count(), 1);
    }

    #[test]
    fn samples_stamped_close_together_do_not_make_a_rate_spike() {
        let mut d = Decimator::new();
        let _ = d.wrench(&wrench("a", 10.0, 1.0));
        // A catch-up burst: 0.5 N more, stamped 0.1 ms later.
        let _ = d.wrench(&wrench("a", 10.0001, 1.5));
        let s = sample(d.wrench(&wrench("a", 10.03, 1.5))).unwrap();
        assert!((s.peak_rate_n_per_s - 0.5 / 0.03).abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn robots_have_their_own_windows_and_a_touch_end_goes_at_once() {
        let mut d = Decimator::new();
        assert!(sample(d.wrench(&wrench("a", 10.0, 1.0))).is_some());
        assert!(sample(d.wrench(&wrench("b", 10.001, 1.0))).is_some());
        let start = sample(d.contact(&contact(10.002, ContactPhase::Start, 0.0)));
        assert!(start.is_none(), "inside the window");
        let next = sample(d.contact(&contact(10.025, ContactPhase::Update, 0.01))).unwrap();
        assert!(next.touch_began);
        assert_eq!(next.contact.unwrap().contact.position_m.unwrap()[0], 0.01);
        let end = sample(d.contact(&contact(10.03, ContactPhase::End, 0.02))).unwrap();
        assert!(!end.touch_began);
        assert_eq!(end.contact.unwrap().contact.phase, ContactPhase::End);
    }
}
