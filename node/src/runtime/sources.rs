//! The sensor sources of the live node: the simulated armor (touched over
//! Zenoh, optionally playing a start-up scenario), a recorded trace played
//! in real time, the samples an external driver published, or a Net F/T.
//!
//! Each tick, a source hands the loop every sample that came since the
//! last one, in order, each at its own time on the loop's clock: a trace's
//! rows at their times, a driver's samples at their stamps, a Net F/T's
//! records by their sequence numbers at the sensor's measured rate. So the
//! sensing core sees what a replay of the same samples would show it,
//! whatever the network did to their arrival (bursts, jitter, a late
//! datagram), and nothing is dropped for coming in the same tick.

use super::NodeError;
use haptic_core::config::{NodeConfig, NodeSetup, SourceKind};
use haptic_core::pipeline::Motion;
use haptic_core::rng::Rng;
use haptic_core::sensors::SensorLayout;
use haptic_core::shell::Shell;
use haptic_core::sim::scenario::{Scenario, Touch};
use haptic_core::sim::{SensorErrors, SimArmor};
use haptic_core::trace::TraceReader;
use std::fs::File;
use std::io::BufReader;

/// Where readings come from.
#[allow(clippy::large_enum_variant)] // one per node, never moved in a hot path
pub enum Source {
    /// The simulated armor and the touches being played on it.
    Sim {
        armor: SimArmor,
        shell: Shell,
        rng: Rng,
        playing: Vec<(f64, Touch)>,
    },
    /// A trace played in real time.
    Replay {
        reader: TraceReader<BufReader<File>>,
        /// Loop time minus trace time, set at the first row.
        offset: Option<f64>,
        pending: Option<(f64, Vec<f64>)>,
        done: bool,
    },
    /// The samples an external driver published.
    Zenoh(DriverQueue),
    /// An ATI Net F/T sensor over UDP.
    NetFt(Box<super::netft::NetFt>),
}

impl std::fmt::Debug for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Source {
    pub fn name(&self) -> &'static str {
        match self {
            Source::Sim { .. } => "sim",
            Source::Replay { .. } => "replay",
            Source::Zenoh(_) => "zenoh",
            Source::NetFt(_) => "netft",
        }
    }

    /// What the sensor itself reports of its samples, when it reports a
    /// problem (a Net F/T's status word, in words).
    pub fn reported(&self) -> Option<&str> {
        match self {
            Source::NetFt(n) => n.reported(),
            _ => None,
        }
    }

    /// Records the source lost since start-up, when it can tell (a Net
    /// F/T, from its sequence numbers; a driver's queue, what it dropped).
    pub fn records_lost(&self) -> Option<u64> {
        match self {
            Source::NetFt(n) => Some(n.counters().lost),
            Source::Zenoh(q) => Some(q.dropped),
            _ => None,
        }
    }

    /// What is wrong with how the source times its samples, if anything
    /// (a driver's stamps that are not seconds).
    pub fn note(&self) -> Option<&str> {
        match self {
            Source::Zenoh(q) => q.note.as_deref(),
            _ => None,
        }
    }

    /// The samples of the tick at loop time `t` into `out` (emptied first).
    pub(super) fn read(&mut self, t: f64, motion: &Motion, out: &mut Samples) {
        out.clear();
        match self {
            Source::Sim {
                armor,
                shell,
                playing,
                ..
            } => {
                playing.retain(|(t0, touch)| t - t0 <= touch.duration());
                let mut contacts = Vec::new();
                for (t0, touch) in playing.iter() {
                    touch.contacts(t - t0, shell, &mut contacts);
                }
                let r = out.next(t, armor.channels());
                armor.readings(t, &contacts, motion, r);
            }
            Source::Replay {
                reader,
                offset,
                pending,
                done,
            } => {
                // Every row whose time has come, at its own time (so a
                // loop that ran late catches up with every sample of a
                // slap), at most a second's worth a tick.
                for _ in 0..MAX_PER_TICK {
                    if pending.is_none() && !*done {
                        let mut buf = vec![0.0; reader.channels()];
                        match reader.next_sample(&mut buf) {
                            Ok(Some(rt)) => *pending = Some((rt, buf)),
                            Ok(None) => *done = true,
                            Err(e) => {
                                tracing::error!("replay stopped: {e}");
                                *done = true;
                            }
                        }
                    }
                    let due = pending.as_ref().is_some_and(|(rt, _)| {
                        let off = *offset.get_or_insert(t - rt);
                        rt + off <= t + 1e-9
                    });
                    let Some((rt, r)) = pending.take_if(|_| due) else {
                        break;
                    };
                    let off = offset.unwrap_or(0.0);
                    out.next(rt + off, r.len()).copy_from_slice(&r);
                }
            }
            Source::NetFt(n) => n.read(t, out),
            Source::Zenoh(queue) => queue.drain(t, out),
        }
    }
}

/// At most this many samples are handed over in one tick (a second of a
/// fast sensor; a backlog beyond it waits for the next tick).
const MAX_PER_TICK: usize = 10_000;

/// The samples of one tick: each one's time on the loop's clock and its
/// readings, in order.
#[derive(Debug, Default)]
pub struct Samples {
    times: Vec<f64>,
    values: Vec<f64>,
    channels: usize,
}

impl Samples {
    pub fn clear(&mut self) {
        self.times.clear();
        self.values.clear();
    }

    /// Room for the next sample, taken at `t`, of `channels` readings.
    pub fn next(&mut self, t: f64, channels: usize) -> &mut [f64] {
        self.channels = channels;
        self.times.push(t);
        let start = self.values.len();
        self.values.resize(start + channels, 0.0);
        &mut self.values[start..]
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Each sample's time and readings.
    pub fn iter(&self) -> impl Iterator<Item = (f64, &[f64])> + Clone {
        self.times
            .iter()
            .copied()
            .zip(self.values.chunks_exact(self.channels.max(1)))
    }
}

/// An external driver's samples as they arrive, until the loop takes them.
#[derive(Debug, Default)]
pub struct DriverQueue {
    queue: std::collections::VecDeque<(f64, Option<f64>, Vec<f64>)>,
    /// The last sample handed over: its time, and its stamp if it was
    /// timed by it.
    last: Option<(f64, Option<f64>)>,
    /// Where the stamps' clock started: (stamp, arrival), to check it
    /// against the arrivals.
    origin: Option<(f64, f64)>,
    /// Stamps in a row that jumped ahead by more than [`STAMP_STEP_S`].
    jumps: u32,
    /// Why the stamps are not used, when they are not.
    pub note: Option<String>,
    /// Samples dropped: the queue full, or a stamp not after the last one.
    pub dropped: u64,
}

/// Samples waiting for the loop: a quarter second at 8 kHz.
const DRIVER_QUEUE: usize = 2048;

/// A stamp more than this after the last one is a gap, and the driver's
/// clock starts over at its arrival (a sensor silent for it is a fault
/// anyway), s.
const STAMP_STEP_S: f64 = 0.1;

/// A stamp this far before the last one is another clock (a restarted
/// driver), not a late sample, s.
const STAMP_BACK_S: f64 = 1.0;

/// The stamps' clock must keep to the arrivals within this ratio, checked
/// over [`STAMP_CHECK_S`]: stamps in other units (a thousand times off for
/// milliseconds) would misplace every sample in time, while a loaded
/// machine's late and bunched arrivals (half or twice the pace for a
/// while) must not make good stamps suspect.
const STAMP_RATIO: f64 = 10.0;
const STAMP_CHECK_S: f64 = 2.0;

impl DriverQueue {
    /// A sample arrived at loop time `t`.
    pub fn push(&mut self, t: f64, stamp_s: Option<f64>, readings: Vec<f64>) {
        if self.queue.len() >= DRIVER_QUEUE {
            self.queue.pop_front();
            self.dropped += 1;
        }
        self.queue.push_back((t, stamp_s, readings));
    }

    /// Hands every queued sample to `out`, in order, at increasing times:
    /// a stamped one as far after the last one as its stamp says (the
    /// driver's own spacing); a stamp not after the last one's is a late or
    /// repeated sample, and dropped; a jump ahead by more than
    /// [`STAMP_STEP_S`] or back by more than [`STAMP_BACK_S`] starts the
    /// driver's clock over. Unstamped samples, those of a new clock's first
    /// tick and all of them once the stamps are found not to keep to the
    /// arrivals, are spread over the period before `t` with the others of
    /// their tick.
    fn drain(&mut self, t: f64, out: &mut Samples) {
        let n = self.queue.len();
        let base = self.last.map_or(t - 1e-3, |l| l.0).min(t);
        let spread = |k: usize| base + (t - base) * (k + 1) as f64 / n as f64;
        for (k, (arrived, stamp, r)) in self.queue.drain(..).enumerate() {
            let stamp = stamp.filter(|_| self.note.is_none());
            let (last_t, last_stamp) = match self.last {
                Some((lt, ls)) => (Some(lt), ls),
                None => (None, None),
            };
            let at = match (stamp, last_stamp) {
                (Some(s), Some(ls)) if s > ls && s - ls <= STAMP_STEP_S => {
                    self.jumps = 0;
                    last_t.unwrap_or(arrived) + (s - ls)
                }
                (Some(s), Some(ls)) if s <= ls && ls - s <= STAMP_BACK_S => {
                    self.dropped += 1;
                    continue;
                }
                (Some(s), _) => {
                    // A new clock, or a gap in this one.
                    self.origin = Some((s, arrived));
                    self.jumps += u32::from(last_stamp.is_some());
                    if self.jumps >= 10 {
                        self.note = Some(format!(
                            "the driver's stamp_s jumps by more than {STAMP_STEP_S} s from sample to sample: not seconds? The samples are timed by their arrival"
                        ));
                    }
                    spread(k)
                }
                (None, _) => spread(k),
            };
            let at = last_t.map_or(at, |l| at.max(l + 1e-6));
            if let (Some(s), Some((s0, a0))) = (stamp, self.origin)
                && arrived - a0 >= STAMP_CHECK_S
            {
                let ratio = (s - s0) / (arrived - a0);
                if !(1.0 / STAMP_RATIO..=STAMP_RATIO).contains(&ratio) {
                    self.note = Some(format!(
                        "the driver's stamp_s runs {ratio:.3} times as fast as the samples arrive: not seconds, or a clock that runs wrong? The samples are timed by their arrival"
                    ));
                }
            }
            self.last = Some((at, stamp.filter(|_| self.note.is_none())));
            out.next(at, r.len()).copy_from_slice(&r);
        }
    }
}

/// Builds the sensor source named in the configuration.
pub fn make_source(config: &NodeConfig, setup: &NodeSetup) -> Result<Source, NodeError> {
    Ok(match config.node.source {
        SourceKind::Sim => {
            let s = &config.sim;
            let errors = SensorErrors {
                noise_n: s.noise_n,
                bias_n: s.bias_n,
                gain_error: s.gain_error,
                ..SensorErrors::default()
            };
            let mut rng = Rng::seed(s.seed ^ 0x5EED);
            let mut playing = Vec::new();
            if let Some(path) = &s.startup_scenario {
                let text = std::fs::read_to_string(path).map_err(|source| NodeError::Io {
                    what: format!("reading the start-up scenario {path}"),
                    source,
                })?;
                let scenario = Scenario::from_toml(&text, path)
                    .map_err(|e| NodeError::Setup(e.to_string()))?;
                let mut t = scenario.lead_in_s;
                for (i, ep) in scenario.episodes.iter().enumerate() {
                    let touch = Touch::resolve(&ep.touch, &setup.shell, &mut rng)
                        .map_err(|e| NodeError::Setup(format!("{path}: episode[{i}]: {e}")))?;
                    let d = touch.duration();
                    playing.push((t, touch));
                    t += d + scenario.gap_s;
                }
            }
            Source::Sim {
                armor: SimArmor::new(setup.solver.layout().clone(), setup.mass, errors, s.seed),
                shell: setup.shell.clone(),
                rng,
                playing,
            }
        }
        SourceKind::Replay => {
            let path = config.node.replay_file.clone().unwrap_or_default();
            let file = std::fs::File::open(&path).map_err(|source| NodeError::Io {
                what: format!("opening the replay trace {path}"),
                source,
            })?;
            let six = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
            let reader =
                TraceReader::new(std::io::BufReader::new(file), setup.solver.channels(), six)
                    .map_err(|e| NodeError::Setup(format!("{path}: {e}")))?;
            Source::Replay {
                reader,
                offset: None,
                pending: None,
                done: false,
            }
        }
        SourceKind::Zenoh => Source::Zenoh(DriverQueue::default()),
        SourceKind::NetFt => Source::NetFt(Box::new(super::netft::NetFt::open(
            &config.netft,
            config.node.rate_hz,
        )?)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Times handed over for samples arriving a tick at a time.
    fn times(q: &mut DriverQueue, ticks: &[(f64, Vec<Option<f64>>)]) -> Vec<f64> {
        let mut out = Samples::default();
        let mut all = Vec::new();
        for (t, stamps) in ticks {
            for s in stamps {
                q.push(*t, *s, vec![0.0; 3]);
            }
            out.clear();
            q.drain(*t, &mut out);
            all.extend(out.iter().map(|(at, _)| at));
        }
        all
    }

    #[test]
    fn stamped_samples_keep_their_spacing_and_late_ones_are_dropped() {
        let mut q = DriverQueue::default();
        // Three in a burst, then one late (repeated) and one in order.
        let got = times(
            &mut q,
            &[
                (1.0, vec![Some(50.000)]),
                (1.004, vec![Some(50.001), Some(50.002), Some(50.003)]),
                (1.005, vec![Some(50.002), Some(50.004)]),
            ],
        );
        assert_eq!(got.len(), 5);
        for w in got.windows(2) {
            assert!((w[1] - w[0] - 0.001).abs() < 1e-9, "{got:?}");
        }
        assert_eq!(q.dropped, 1);
    }

    #[test]
    fn a_restarted_driver_or_stamps_that_are_not_seconds_never_stall_it() {
        // A driver restarted (its clock back at 0): a new clock, not late
        // samples for ever.
        let mut q = DriverQueue::default();
        let mut ticks: Vec<(f64, Vec<Option<f64>>)> = (0..10)
            .map(|k| (k as f64 * 1e-3, vec![Some(500.0 + k as f64 * 1e-3)]))
            .collect();
        ticks.extend((10..20).map(|k| (k as f64 * 1e-3, vec![Some((k - 10) as f64 * 1e-3)])));
        let got = times(&mut q, &ticks);
        assert_eq!(got.len(), 20, "{got:?}");
        assert!(got.windows(2).all(|w| w[1] > w[0]), "{got:?}");
        // Stamps in milliseconds: seen for what they are, the samples
        // timed by their arrival.
        let mut q = DriverQueue::default();
        let ticks: Vec<(f64, Vec<Option<f64>>)> = (0..100)
            .map(|k| (k as f64 * 1e-3, vec![Some(k as f64)]))
            .collect();
        let got = times(&mut q, &ticks);
        assert!(
            q.note.as_deref().is_some_and(|n| n.contains("not seconds")),
            "{:?}",
            q.note
        );
        let last: Vec<f64> = got[50..].windows(2).map(|w| w[1] - w[0]).collect();
        assert!(last.iter().all(|d| (d - 1e-3).abs() < 1e-9), "{last:?}");
        // Stamps in units of 0.05 s (a step of 0.02 "s" at 1 kHz): found
        // out over two seconds. Arrivals at half the pace for a while (a
        // loaded machine) are not.
        let mut q = DriverQueue::default();
        let ticks: Vec<(f64, Vec<Option<f64>>)> = (0..2500)
            .map(|k| (k as f64 * 1e-3, vec![Some(k as f64 * 0.02)]))
            .collect();
        times(&mut q, &ticks);
        assert!(
            q.note
                .as_deref()
                .is_some_and(|n| n.contains("20.000 times")),
            "{:?}",
            q.note
        );
        let mut q = DriverQueue::default();
        let ticks: Vec<(f64, Vec<Option<f64>>)> = (0..2500)
            .map(|k| (k as f64 * 2e-3, vec![Some(k as f64 * 1e-3)]))
            .collect();
        times(&mut q, &ticks);
        assert_eq!(q.note, None);
    }
}
