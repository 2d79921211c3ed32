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
    /// F/T, from its sequence numbers; a driver's queue, what overflowed).
    pub fn records_lost(&self) -> Option<u64> {
        match self {
            Source::NetFt(n) => Some(n.counters().lost),
            Source::Zenoh(q) => Some(q.overflowed),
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
    /// The last sample handed over: its stamp, if it had one, and its
    /// time.
    last: Option<(Option<f64>, f64)>,
    /// Samples dropped because the queue was full.
    pub overflowed: u64,
}

/// Samples waiting for the loop: a quarter second at 8 kHz.
const DRIVER_QUEUE: usize = 2048;

/// A stamp this far after the last one starts the driver's clock over
/// (a gap, a restarted driver), s.
const STAMP_GAP_S: f64 = 1.0;

impl DriverQueue {
    /// A sample arrived at loop time `t`.
    pub fn push(&mut self, t: f64, stamp_s: Option<f64>, readings: Vec<f64>) {
        if self.queue.len() >= DRIVER_QUEUE {
            self.queue.pop_front();
            self.overflowed += 1;
        }
        self.queue.push_back((t, stamp_s, readings));
    }

    /// Hands every queued sample to `out`, in order: a stamped one as far
    /// after the last one as its stamp says (the driver's own spacing; a
    /// stamp not after the last one's is a late or repeated sample, and
    /// dropped; one more than [`STAMP_GAP_S`] after it starts over at its
    /// arrival), an unstamped one spread over the period before `t` with
    /// the others of its tick.
    fn drain(&mut self, t: f64, out: &mut Samples) {
        let n = self.queue.len();
        let base = self.last.map_or(t - 1e-3, |l| l.1).min(t);
        for (k, (arrived, stamp, r)) in self.queue.drain(..).enumerate() {
            let at = match (stamp, self.last) {
                (Some(s), Some((Some(ls), lt))) if s - ls <= STAMP_GAP_S => {
                    if s <= ls {
                        continue;
                    }
                    lt + (s - ls)
                }
                (Some(_), Some((_, lt))) => arrived.max(lt + 1e-6),
                (Some(_), None) => arrived,
                (None, _) => base + (t - base) * (k + 1) as f64 / n as f64,
            };
            self.last = Some((stamp, at));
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
