//! What the node publishes when: per-key sequence numbers, contacts and
//! wrenches at their configured rates, the sensor health in a state once a
//! second and on a change of its level.

use super::{Control, Event};
use haptic_core::pipeline::Output;
use haptic_proto::ContactPhase;
use haptic_proto::msg::{ContactEvent, WrenchEvent};

/// Per-key sequence counters.
#[derive(Debug, Clone, Default)]
pub(super) struct Seqs {
    pub(super) contact: u64,
    pub(super) command: u64,
    pub(super) emergency: u64,
    pub(super) wrench: u64,
    pub(super) state: u64,
    pub(super) goal_status: u64,
}

/// The sensor health rides in a state this often (and on a change), s.
pub const HEALTH_EVERY_S: f64 = 1.0;

/// The cadence's clocks.
#[derive(Debug, Clone, Default)]
pub(super) struct Cadence {
    pub(super) seq: Seqs,
    pub(super) next_contact_t: f64,
    pub(super) next_wrench_t: f64,
    pub(super) next_state_t: f64,
    /// The sensor health last put in a state: when (the stamp) and its
    /// level.
    pub(super) health_said: Option<(f64, haptic_proto::health::HealthLevel)>,
}

impl Control {
    pub(super) fn telemetry(&mut self, t: f64, stamp: f64, o: &Output, out: &mut Vec<Event>) {
        if let Some(sample) = o.contact_sample() {
            let due = t >= self.cadence.next_contact_t;
            if sample.phase != ContactPhase::Update || due {
                self.cadence.next_contact_t = t + 1.0 / self.config.node.contact_rate_hz;
                let shell = self.pipeline.estimator().shell();
                out.push(Event::Contact(ContactEvent {
                    header: Self::header(
                        &self.robot,
                        self.boot,
                        &mut self.cadence.seq.contact,
                        stamp,
                    ),
                    contact: sample.info(shell),
                }));
            }
        }
        if o.tared && t >= self.cadence.next_wrench_t {
            self.cadence.next_wrench_t = t + 1.0 / self.config.node.wrench_rate_hz;
            out.push(Event::Wrench(WrenchEvent {
                header: Self::header(&self.robot, self.boot, &mut self.cadence.seq.wrench, stamp),
                force_n: o.external.force.into(),
                moment_nm: o.external.moment.into(),
            }));
        }
    }

    /// The sensor health for a state stamped `stamp`: in the first, then at
    /// most every [`HEALTH_EVERY_S`] and whenever its level changes (the
    /// states between carry none; the queryable and the gateway keep the
    /// last).
    pub(super) fn health_due(&mut self, stamp: f64) -> Option<haptic_proto::health::SensorHealth> {
        let h = self.health();
        let due = self
            .cadence
            .health_said
            .is_none_or(|(at, level)| stamp - at >= HEALTH_EVERY_S || level != h.level);
        due.then(|| {
            self.cadence.health_said = Some((stamp, h.level));
            h
        })
    }
}
