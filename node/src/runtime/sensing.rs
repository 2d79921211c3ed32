//! The sensing loop thread: a steady tick at the configured rate, reading
//! the sensor source, running [`Control`], and handing events to the
//! network tasks without ever waiting on them.

use super::sources::{Samples, Source};
use crate::control::{Control, Event};
use haptic_core::config::{NodeConfig, SensingConfig};
use haptic_core::sim::scenario::{Touch, admit};
use haptic_core::trace::TraceWriter;
use haptic_proto::msg::{self, Goal, LoopStats, Reply, ResetRequest, RobotState};
use haptic_runtime::{Throttle, warn_throttled};
use std::fs::File;
use std::io::BufWriter;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot};

/// What the network sends into the loop.
#[derive(Debug)]
pub enum LoopInput {
    Touch(msg::TouchRequest),
    /// A goal, void after `expires_s` (the node's wall clock).
    Goal {
        goal: Goal,
        expires_s: Option<f64>,
    },
    /// A reset, void after `expires_s` (the node's wall clock).
    Reset {
        request: ResetRequest,
        expires_s: Option<f64>,
        reply: oneshot::Sender<Reply>,
    },
    /// A new live sensing configuration, void after `expires_s`.
    Config {
        fence: msg::Fence,
        sensing: Box<SensingConfig>,
        version: Option<u64>,
        expires_s: Option<f64>,
        reply: oneshot::Sender<Reply>,
    },
    Gateway {
        id: String,
        alive: bool,
    },
    /// A gateway's heartbeat, with the epoch it holds when active.
    Heartbeat {
        id: String,
        epoch: Option<u64>,
    },
    /// An external driver's sample, with its own time when it gives one.
    Sensors {
        readings: Vec<f64>,
        stamp_s: Option<f64>,
    },
    /// An external sensor sample that could not be used, and why.
    SensorsRefused(String),
}

/// What the loop shares with the queryables.
#[derive(Debug)]
pub struct Shared {
    pub state: RobotState,
    pub config: NodeConfig,
}

/// The loop's channels and flags.
#[derive(Debug)]
pub struct LoopIo {
    pub inputs: Receiver<LoopInput>,
    /// Emergencies, commands, goal status: unbounded, never dropped.
    pub safety: mpsc::UnboundedSender<Event>,
    /// Contacts, wrenches, states, in batches of [`TELEMETRY_BATCH_S`]:
    /// bounded, dropped when full.
    pub telemetry: mpsc::Sender<Vec<Event>>,
    pub shared: Arc<Mutex<Shared>>,
    pub stop: Arc<AtomicBool>,
    pub record: Option<TraceWriter<BufWriter<File>>>,
    /// The MCAP recording's queue, if recording.
    pub mcap: Option<super::recorder::RecorderTx>,
    /// A real arm's latest pose, if its topic is subscribed.
    pub arm_pose: Option<super::ros2::LatestPose>,
    /// Where the learned bias goes to be kept (`node.tare_file`).
    pub tare_file: Option<std::sync::mpsc::Sender<super::tare_file::TareFile>>,
}

/// Telemetry leaves the loop in batches this long apart: one wake-up of the
/// publishing task (and of Zenoh's) per batch instead of one per message
/// cuts the node's idle CPU. Safety events are not batched.
pub const TELEMETRY_BATCH_S: f64 = 0.02;

/// Each tick's lateness and work over the last second, for the loop
/// statistics.
#[derive(Debug)]
struct Timing {
    /// Each tick's lateness behind its deadline, a ring of the last second.
    late: Vec<f64>,
    /// Each tick's work, wake to sleep, in the same ring.
    work: Vec<f64>,
    next: usize,
    ticks: u64,
    overruns: u64,
}

impl Timing {
    fn stats(&self, rate_hz: f64) -> LoopStats {
        let late = sorted(&self.late);
        let work = sorted(&self.work);
        LoopStats {
            rate_hz,
            ticks: self.ticks,
            overruns: self.overruns,
            jitter_p50_s: quantile(&late, 0.5),
            jitter_p99_s: quantile(&late, 0.99),
            jitter_max_s: quantile(&late, 1.0),
            work_p50_s: quantile(&work, 0.5),
            work_max_s: quantile(&work, 1.0),
        }
    }
}

fn sorted(v: &[f64]) -> Vec<f64> {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// The `q` quantile of sorted samples (nearest rank), 0 without any.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted
        .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// Runs the loop until `io.stop` is set. Returns the control for inspection.
pub fn run_loop(mut control: Control, mut source: Source, mut io: LoopIo) -> Control {
    let rate = control.config().node.rate_hz;
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now();
    let mut deadline = start;
    let mut events = Vec::with_capacity(64);
    let mut telemetry = Vec::with_capacity(64);
    let mut samples = Samples::default();
    let mut timing = Timing {
        late: Vec::with_capacity(rate as usize),
        work: Vec::with_capacity(rate as usize),
        next: 0,
        ticks: 0,
        overruns: 0,
    };
    let window = (rate as usize).max(1);
    let batch_ticks = ((rate * TELEMETRY_BATCH_S).round() as u64).max(1);
    let catch_up_after_overrun = !matches!(source, Source::Zenoh(_));
    let mut notes = Notes::default();
    let wall_start = haptic_runtime::wall_clock_s();
    let mut kept = KeptBias::default();
    let mut k: u64 = 0;
    while !io.stop.load(Ordering::Relaxed) {
        // Sleep to the tick's deadline. No spinning: the loop must stay a
        // few percent of one core; the kernel's timer slack is the jitter.
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        let woke = Instant::now();
        let late = woke.saturating_duration_since(deadline).as_secs_f64();
        // This tick's slot in the rings (its work is filled in at the end).
        let slot = if timing.late.len() < window {
            timing.late.push(late);
            timing.work.push(0.0);
            timing.late.len() - 1
        } else {
            let slot = timing.next;
            timing.late[slot] = late;
            timing.next = (timing.next + 1) % window;
            slot
        };
        timing.ticks += 1;
        let t = k as f64 / rate;
        let stamp = haptic_runtime::wall_clock_s();

        // Inputs, without blocking.
        while let Ok(input) = io.inputs.try_recv() {
            handle_input(
                &mut control,
                &mut source,
                &mut notes,
                &io.shared,
                t,
                stamp,
                input,
                &mut events,
            );
        }
        // A real arm's pose: only the latest counts (a flood of them costs
        // the loop one read a tick).
        if let Some(q) = io.arm_pose.as_ref().and_then(|p| p.take())
            && let Err(e) = control.arm_pose(t, q)
        {
            warn_throttled!(notes.pose_refused, "arm pose refused: {e}");
        }
        // Sense and act: every sample that came, at its own time.
        let motion = control.arm().state().armor_motion();
        source.read(t, &motion, &mut samples);
        for (ts, readings) in samples.iter() {
            if let Some(rec) = io.record.as_mut()
                && let Err(e) = rec.row(ts, readings)
            {
                tracing::error!("recording stopped: {e}");
                io.record = None;
            }
            if let Some(m) = &io.mcap {
                // On the wall clock, spaced as the samples were taken.
                m.readings(wall_start + ts, readings);
            }
        }
        control.report_sensor(source.reported());
        control.set_records_lost(source.records_lost());
        control.set_source_note(source.note());
        control.tick_samples(t, stamp, samples.iter(), &mut events);
        if let Some(m) = &io.mcap {
            events.iter().for_each(|e| m.event(e));
        }
        if k.is_multiple_of((window as u64 / 10).max(1)) {
            control.set_loop_stats(timing.stats(rate));
        }
        if let Some(tx) = &io.tare_file {
            kept.offer(&control, t, stamp, tx, false);
        }
        // The queryable's state first, so that whoever receives this tick's
        // events and then asks for the state sees it already.
        if let Some(Event::State(s)) = events.iter().rev().find(|e| matches!(e, Event::State(_)))
            && let Ok(mut shared) = io.shared.lock()
        {
            // (The sensor health comes in a state a second: the queryable
            // keeps the last one.)
            let health = shared.state.health.take();
            shared.state = (**s).clone();
            if shared.state.health.is_none() {
                shared.state.health = health;
            }
        }
        // Hand out the events: safety ones at once, always; telemetry in
        // batches, if there is room -- and at once too in a tick with a
        // safety event, so that the state that goes with it is not late.
        let mut urgent = false;
        for e in events.drain(..) {
            if e.is_telemetry() {
                telemetry.push(e);
            } else {
                urgent = true;
                let _ = io.safety.send(e);
            }
        }
        if (urgent || k.is_multiple_of(batch_ticks)) && !telemetry.is_empty() {
            let _ = io.telemetry.try_send(std::mem::take(&mut telemetry));
        }
        timing.work[slot] = woke.elapsed().as_secs_f64();
        k += 1;
        deadline = start + period.mul_f64(k as f64);
        if Instant::now() > deadline + period {
            timing.overruns += 1;
            // A live sensor's missed samples are gone: skip to now rather
            // than burst through ticks that would all find no data. A
            // simulated or replayed one can still give every sample: catch
            // up, so that no part of a touch is lost.
            if !catch_up_after_overrun {
                let behind = (Instant::now() - start).as_secs_f64() * rate;
                k = behind.floor() as u64;
                deadline = start + period.mul_f64(k as f64);
            }
        }
    }
    if let Some(rec) = io.record.take()
        && let Err(e) = rec.finish()
    {
        tracing::error!("finishing the recording: {e}");
    }
    if let Some(tx) = &io.tare_file {
        let t = k as f64 / rate;
        kept.offer(&control, t, haptic_runtime::wall_clock_s(), tx, true);
    }
    control
}

/// The learned bias as last handed to the tare file's thread.
#[derive(Debug, Default)]
struct KeptBias {
    bias: Option<haptic_core::sensors::Wrench>,
    next_t: f64,
}

impl KeptBias {
    /// Hands over the learned bias, once confirmed, when it moved (by a
    /// millinewton) and [`super::tare_file::SAVE_EVERY_S`] has passed, or
    /// at the end.
    fn offer(
        &mut self,
        control: &Control,
        t: f64,
        stamp: f64,
        tx: &std::sync::mpsc::Sender<super::tare_file::TareFile>,
        last: bool,
    ) {
        if t < self.next_t && !last {
            return;
        }
        // Only a confirmed tare (a touch came and went after it): a
        // provisional one may hold a load that was on the shell at
        // start-up.
        let tare = control.pipeline().tare();
        if tare.status() != haptic_core::compensation::TareStatus::Ready {
            return;
        }
        let Some(bias) = tare.bias() else {
            return;
        };
        let moved = self.bias.is_none_or(|b| {
            (b.force - bias.force).norm() > 1e-3 || (b.moment - bias.moment).norm() > 1e-4
        });
        if moved {
            self.bias = Some(bias);
            self.next_t = t + super::tare_file::SAVE_EVERY_S;
            let _ = tx.send(super::tare_file::TareFile::new(
                control.config(),
                &bias,
                stamp,
            ));
        }
    }
}

/// What the loop has already said, so that it says it once (or once a
/// second).
#[derive(Debug, Default)]
struct Notes {
    touch_refused: Throttle,
    sample_refused: Throttle,
    pose_refused: Throttle,
    said_not_zenoh: bool,
}

#[allow(clippy::too_many_arguments)]
fn handle_input(
    control: &mut Control,
    source: &mut Source,
    notes: &mut Notes,
    shared: &Mutex<Shared>,
    t: f64,
    stamp: f64,
    input: LoopInput,
    events: &mut Vec<Event>,
) {
    match input {
        LoopInput::Touch(request) => match source {
            _ if let Err(why) = control.admit(&request.fence, stamp) => {
                warn_throttled!(notes.touch_refused, "virtual touch refused: {why}")
            }
            Source::Sim {
                shell,
                rng,
                playing,
                ..
            } => match Touch::resolve(&request.touch, shell, rng)
                .map_err(|e| e.to_string())
                .and_then(|touch| admit(playing.iter().map(|p| &p.1), &touch).map(|()| touch))
            {
                Ok(touch) => playing.push((t, touch)),
                Err(e) => warn_throttled!(notes.touch_refused, "virtual touch refused: {e}"),
            },
            _ => warn_throttled!(
                notes.touch_refused,
                "virtual touch ignored: the sensor source is {}",
                source.name()
            ),
        },
        LoopInput::Goal { goal, expires_s } => control.goal(stamp, goal, expires_s, events),
        LoopInput::Reset {
            request,
            expires_s,
            reply,
        } => {
            let r = control.reset(stamp, &request, expires_s, events);
            let _ = reply.send(r);
        }
        LoopInput::Config {
            fence,
            sensing,
            version,
            expires_s,
            reply,
        } => {
            let r = match control.admit(&fence, stamp) {
                Ok(()) => control.configure(*sensing, version, stamp, expires_s),
                Err(why) => Reply::refused(why),
            };
            if r.accepted
                && let Ok(mut s) = shared.lock()
            {
                s.config = control.config().clone();
            }
            let _ = reply.send(r);
        }
        LoopInput::Gateway { id, alive } => control.gateway(&id, alive),
        LoopInput::Heartbeat { id, epoch } => control.heartbeat(&id, epoch, stamp),
        LoopInput::Sensors {
            readings: r,
            stamp_s,
        } => match source {
            Source::Zenoh(queue) => {
                let channels = control.pipeline().channels();
                if r.len() == channels {
                    queue.push(t, stamp_s, r);
                } else {
                    let why = format!(
                        "a sample of {} readings, the layout has {channels}",
                        r.len()
                    );
                    warn_throttled!(notes.sample_refused, "sensor sample refused: {why}");
                    control.sample_refused(t, why);
                }
            }
            _ if !notes.said_not_zenoh => {
                notes.said_not_zenoh = true;
                tracing::warn!(
                    "sensor samples on the network are ignored: this node's source is `{}` (said once)",
                    source.name()
                );
            }
            _ => {}
        },
        LoopInput::SensorsRefused(why) => {
            if matches!(source, Source::Zenoh(_)) {
                control.sample_refused(t, why);
            }
        }
    }
}
