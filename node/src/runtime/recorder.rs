//! `haptic-node run --record-mcap FILE`: the live node recorded as MCAP
//! (ROS 2 profile) on a thread of its own. The sensing loop only hands
//! records over a bounded queue without waiting: when the queue is full the
//! record is dropped and counted (said once a second, and at the end), so
//! recording never holds the loop up. Chunks of 256 KiB: a recording cut by
//! kill -9 keeps everything up to its last complete chunk (about a second).

use crate::control::Event;
use crate::mcap::{McapOut, nanos};
use crate::ros2::{RosView, Topic};
use haptic_core::config::NodeConfig;
use std::io::BufWriter;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};

/// Readings per sample a record holds: the most a layout may have.
pub const MAX_READINGS: usize = haptic_proto::ranges::READING.items.1;

/// About 1.5 s of the loop's records at 1 kHz (readings and events).
const QUEUE: usize = 2048;

/// One record, by value (no allocation in the loop for readings: the
/// queue's slots are its fixed size).
#[allow(clippy::large_enum_variant)]
enum Rec {
    Readings {
        stamp_s: f64,
        n: usize,
        values: [f64; MAX_READINGS],
    },
    Event(Event),
}

/// The loop's side: hands records over, never waits.
#[derive(Debug, Clone)]
pub struct RecorderTx {
    tx: SyncSender<Rec>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for Rec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Rec::Readings { .. } => "Readings",
            Rec::Event(_) => "Event",
        })
    }
}

impl RecorderTx {
    fn send(&self, r: Rec) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send(r) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// One sample's raw readings (at most [`MAX_READINGS`]).
    pub fn readings(&self, stamp_s: f64, readings: &[f64]) {
        let n = readings.len().min(MAX_READINGS);
        let mut values = [0.0; MAX_READINGS];
        values[..n].copy_from_slice(&readings[..n]);
        self.send(Rec::Readings { stamp_s, n, values });
    }

    /// One of the loop's events.
    pub fn event(&self, e: &Event) {
        self.send(Rec::Event(e.clone()));
    }
}

/// The writing thread.
#[derive(Debug)]
pub struct Recorder {
    thread: std::thread::JoinHandle<()>,
}

/// Why a recording could not start.
#[derive(Debug, thiserror::Error)]
#[error("recording to {path}: {message}")]
pub struct RecorderError {
    path: String,
    message: String,
}

impl Recorder {
    /// Creates `path` and starts writing it: the readings on
    /// `<namespace>/readings` and every topic of [`crate::ros2`].
    pub fn start(
        path: &std::path::Path,
        config: &NodeConfig,
        six_axis: bool,
    ) -> Result<(Recorder, RecorderTx), RecorderError> {
        let fail = |message: String| RecorderError {
            path: path.display().to_string(),
            message,
        };
        let robot = &config.node.robot_id;
        let readings_topic = format!("{}/readings", super::ros2::namespace(&config.ros2, robot));
        let mut topics: Vec<(String, &str)> =
            vec![(readings_topic.clone(), "haptic_msgs/msg/Readings")];
        for t in Topic::ALL {
            let name = super::ros2::Ros2::topic_name(&config.ros2, robot, t);
            topics.push((name, t.type_name()));
        }
        let by_topic: Vec<(Topic, String)> = Topic::ALL
            .into_iter()
            .zip(topics[1..].iter().map(|(n, _)| n.clone()))
            .collect();
        let file = std::fs::File::create(path).map_err(|e| fail(e.to_string()))?;
        let pairs: Vec<(&str, &str)> = topics.iter().map(|(n, t)| (n.as_str(), *t)).collect();
        let mut out = McapOut::new_with_chunks(BufWriter::new(file), &pairs, 256 * 1024)
            .map_err(|e| fail(e.to_string()))?;
        let (tx, rx) = sync_channel::<Rec>(QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        let counted = dropped.clone();
        let frame = config.ros2.frame_id.clone();
        let (node_name, robot_id) = (config.ros2.node_name.clone(), robot.to_owned());
        let shown = path.display().to_string();
        let thread = std::thread::Builder::new()
            .name("mcap".into())
            .spawn(move || {
                let mut view = RosView::new(&frame, &node_name, &robot_id);
                let mut msgs = Vec::new();
                let mut said = 0u64;
                let mut next_say = std::time::Instant::now();
                let mut failed = false;
                for rec in rx {
                    if failed {
                        continue;
                    }
                    let written = match rec {
                        Rec::Readings { stamp_s, n, values } => out.write(
                            &readings_topic,
                            nanos(stamp_s),
                            &haptic_proto::ros2::readings(stamp_s, &frame, six_axis, &values[..n]),
                        ),
                        Rec::Event(e) => {
                            msgs.clear();
                            view.map(&e, &mut msgs);
                            let at = nanos(event_stamp(&e));
                            msgs.iter().try_for_each(|(t, cdr)| {
                                let name = by_topic
                                    .iter()
                                    .find(|(bt, _)| bt == t)
                                    .map_or("", |(_, n)| n.as_str());
                                out.write(name, at, cdr)
                            })
                        }
                    };
                    if let Err(e) = written {
                        tracing::error!(file = %shown, "recording stopped: {e}");
                        failed = true;
                    }
                    let d = counted.load(Ordering::Relaxed);
                    if d != said && std::time::Instant::now() >= next_say {
                        tracing::warn!(file = %shown, dropped = d, "recording fell behind: records dropped");
                        said = d;
                        next_say = std::time::Instant::now() + std::time::Duration::from_secs(1);
                    }
                }
                let d = counted.load(Ordering::Relaxed);
                match out.finish() {
                    Ok(()) => tracing::info!(file = %shown, dropped = d, "recording finished"),
                    Err(e) => tracing::error!(file = %shown, "finishing the recording: {e}"),
                }
            })
            .map_err(|e| fail(e.to_string()))?;
        Ok((Recorder { thread }, RecorderTx { tx, dropped }))
    }

    /// Waits for the file to be finished (once every sender is gone).
    pub fn finish(self) {
        let _ = self.thread.join();
    }
}

fn event_stamp(e: &Event) -> f64 {
    match e {
        Event::Emergency(m) => m.header.stamp_s,
        Event::Command(m) => m.header.stamp_s,
        Event::GoalStatus(m) => m.header.stamp_s,
        Event::Contact(m) => m.header.stamp_s,
        Event::Wrench(m) => m.header.stamp_s,
        Event::State(m) => m.header.stamp_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_and_counts_without_waiting() {
        let (tx, rx) = sync_channel::<Rec>(2);
        let r = RecorderTx {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        };
        for i in 0..5 {
            r.readings(i as f64, &[1.0, 2.0, 3.0]);
        }
        assert_eq!(r.dropped.load(Ordering::Relaxed), 3);
        let kept: Vec<f64> = rx
            .try_iter()
            .map(|rec| match rec {
                Rec::Readings { stamp_s, n, values } => {
                    assert_eq!(&values[..n], &[1.0, 2.0, 3.0]);
                    stamp_s
                }
                Rec::Event(_) => unreachable!(),
            })
            .collect();
        assert_eq!(kept, [0.0, 1.0], "the first ones kept, in order");
    }
}
