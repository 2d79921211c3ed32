//! `haptic-node replay`: a recorded trace through the pipeline, one JSON
//! object per line out, with the field names and units of the wire
//! (`ContactInfo` and `Recognized` in `haptic_proto::msg`):
//!
//! ```text
//! {"type":"contact","t":1.234,"phase":"update","position_m":[x,y,z],"sigma_m":[sx,sy,sz],
//!  "force_n":[fx,fy,fz],"force_norm_n":3.0,"face":"top","flags":[],"follow_speed_mps":0.05}
//! {"type":"command","t":1.262,"command":"follow_left","force_norm_n":2.1,"force_rate_n_per_s":12.0,
//!  "direction":[-1,0,0],"speed_mps":0.03,"start_m":[x,y,z]}
//! {"type":"command","t":2.001,"command":"emergency_stop","cause":"force_rate",...}
//! {"type":"rejected","t":3.500,"reason":"too_short","detail":"stroke 8.1 mm is shorter than the minimum"}
//! ```
//!
//! A `contact` line is written for every sample in a touch; a `command` line
//! once, at the sample where the command is decided; a `rejected` line when
//! a touch in the gesture area ends without a recognisable stroke. Positions
//! in metres and forces in newtons, armor frame. In replay an emergency does
//! not latch: after the shell is released, touches are recognised again.

use haptic_core::config::NodeSetup;
use haptic_core::pipeline::{ContactSample, Motion, Output, Pipeline};
use haptic_core::sensors::SensorLayout;
use haptic_core::trace::{TraceError, TraceReader};
use haptic_proto::msg::{ContactInfo, Recognized};
use haptic_proto::{ContactFlag, ContactPhase};
use serde::Serialize;
use std::io::{BufRead, Seek, Write};

/// Counts from one replay.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReplayStats {
    pub samples: u64,
    pub contact_samples: u64,
    pub commands: u64,
    /// The tare at the end; not ready means nothing was recognised.
    pub tare: Option<haptic_core::compensation::TareStatus>,
}

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Trace(#[from] TraceError),
    #[error("writing the output: {0}")]
    Output(std::io::Error),
    #[error(transparent)]
    Mcap(#[from] crate::mcap::McapError),
}

/// Where samples come from: a CSV trace, or an MCAP recording's readings.
pub trait Samples: Send {
    /// The next sample's readings into `readings`, and its time; `None` at
    /// the end.
    fn next_sample(&mut self, readings: &mut [f64]) -> Result<Option<f64>, TraceError>;
}

impl<R: BufRead + Send> Samples for TraceReader<R> {
    fn next_sample(&mut self, readings: &mut [f64]) -> Result<Option<f64>, TraceError> {
        TraceReader::next_sample(self, readings)
    }
}

/// An MCAP recording's raw readings, checked against the sensor layout
/// (each error names the message).
#[derive(Debug)]
pub struct McapSamples {
    rows: std::vec::IntoIter<crate::mcap::Readings>,
    index: usize,
}

impl McapSamples {
    pub fn new(
        rows: Vec<crate::mcap::Readings>,
        channels: usize,
        six_axis: bool,
    ) -> Result<McapSamples, TraceError> {
        for (i, r) in rows.iter().enumerate() {
            if r.values.len() != channels || r.six_axis != six_axis {
                return Err(TraceError::Malformed {
                    line: i + 1,
                    message: format!(
                        "readings message {}: {} {} readings, the layout has {channels} {}",
                        i + 1,
                        r.values.len(),
                        if r.six_axis { "six-axis" } else { "three-axis" },
                        if six_axis { "six-axis" } else { "three-axis" }
                    ),
                });
            }
        }
        if rows.is_empty() {
            return Err(TraceError::Malformed {
                line: 0,
                message: "the recording has no haptic_msgs/msg/Readings messages".into(),
            });
        }
        Ok(McapSamples {
            rows: rows.into_iter(),
            index: 0,
        })
    }
}

impl Samples for McapSamples {
    fn next_sample(&mut self, readings: &mut [f64]) -> Result<Option<f64>, TraceError> {
        self.index += 1;
        Ok(self.rows.next().map(|r| {
            readings.copy_from_slice(&r.values);
            r.t
        }))
    }
}

/// The topics of a replay's recording, by index in
/// [`crate::mcap::REPLAY_TOPICS`].
const READINGS: usize = 0;
const WRENCH: usize = 1;
const CONTACT: usize = 2;
const CONTACT_EVENT: usize = 3;
const COMMAND: usize = 4;

/// One output line, as serde writes it. Contact lines, one per touched
/// sample, are written by [`write_contact`] (the same JSON, a test checks).
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Line {
    Contact {
        t: f64,
        #[serde(flatten)]
        contact: ContactInfo,
    },
    Command {
        t: f64,
        #[serde(flatten)]
        recognized: Recognized,
    },
    Rejected {
        t: f64,
        reason: &'static str,
        detail: String,
    },
}

/// The sample's command and rejection lines, in the order they are written
/// (after its contact line, which [`write_contact`] writes).
fn event_lines(t: f64, out: &Output) -> impl Iterator<Item = Line> {
    let step = &out.step;
    let command = step.command.as_ref().map(|c| Line::Command {
        t,
        recognized: c.into(),
    });
    let rejected = step.rejection.map(|r| {
        let (reason, detail) = (r.code(), r.to_string());
        Line::Rejected { t, reason, detail }
    });
    command.into_iter().chain(rejected)
}

/// What the writing thread writes: contact lines (one per touched sample)
/// are formatted there, by hand; the rare others arrive as bytes.
enum Rec {
    Contact(f64, ContactSample),
    Bytes(Vec<u8>),
    /// A recording's message: its topic's index, time, CDR.
    Mcap(usize, f64, Vec<u8>),
}

/// The recording's messages of one sample.
fn mcap_records(
    t: f64,
    seq: u64,
    readings: &[f64],
    six_axis: bool,
    out: &Output,
    shell: &haptic_core::shell::Shell,
    recs: &mut Vec<Rec>,
) {
    use haptic_proto::msg::{CommandEvent, ContactEvent, Header};
    use haptic_proto::ros2;
    const FRAME: &str = "haptic_armor";
    recs.push(Rec::Mcap(
        READINGS,
        t,
        ros2::readings(t, FRAME, six_axis, readings),
    ));
    let (f, m) = (out.external.force, out.external.moment);
    recs.push(Rec::Mcap(
        WRENCH,
        t,
        ros2::wrench_stamped(t, FRAME, f.into(), m.into()),
    ));
    if let Some(sample) = out.contact_sample() {
        if let (Some(p), false) = (sample.position_m, sample.phase == ContactPhase::End) {
            recs.push(Rec::Mcap(CONTACT, t, ros2::point_stamped(t, FRAME, p)));
        }
        let event = ContactEvent {
            header: Header::new("replay", seq, t),
            contact: sample.info(shell),
        };
        recs.push(Rec::Mcap(
            CONTACT_EVENT,
            t,
            ros2::contact_event(&event, FRAME),
        ));
    }
    if let Some(c) = out.step.command.as_ref() {
        let event = CommandEvent {
            header: Header::new("replay", seq, t),
            recognized: c.into(),
        };
        recs.push(Rec::Mcap(COMMAND, t, ros2::command(&event, FRAME)));
    }
}

/// Writes a contact line and its newline: the same JSON serde writes for
/// [`Line::Contact`] with [`ContactSample::info`] (a test checks it),
/// without its per-field machinery and allocation.
pub fn write_contact<W: Write>(
    out: &mut W,
    num: &mut zmij::Buffer,
    t: f64,
    c: &ContactSample,
    faces: &[String],
) -> std::io::Result<()> {
    out.write_all(b"{\"type\":\"contact\",\"t\":")?;
    number(out, num, t)?;
    out.write_all(match c.phase {
        ContactPhase::Start => b",\"phase\":\"start\",\"position_m\":",
        ContactPhase::Update => b",\"phase\":\"update\",\"position_m\":",
        ContactPhase::End => b",\"phase\":\"end\",\"position_m\":",
    })?;
    vec3(out, num, c.position_m.as_ref())?;
    out.write_all(b",\"sigma_m\":")?;
    vec3(out, num, c.sigma_m.as_ref())?;
    out.write_all(b",\"force_n\":")?;
    vec3(out, num, Some(&c.force_n))?;
    out.write_all(b",\"force_norm_n\":")?;
    number(out, num, c.force_norm_n)?;
    out.write_all(b",\"face\":")?;
    match c.surface.and_then(|i| faces.get(i)) {
        // Surface names come from the configuration: escaped by serde.
        Some(name) => serde_json::to_writer(&mut *out, name)?,
        None => out.write_all(b"null")?,
    }
    out.write_all(b",\"flags\":[")?;
    for (i, flag) in c.flags.iter().enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        out.write_all(match flag {
            ContactFlag::OffShell => b"\"off_shell\"".as_slice(),
            ContactFlag::Weak => b"\"weak\"",
            ContactFlag::MultiContact => b"\"multi_contact\"",
            ContactFlag::Untouchable => b"\"untouchable\"",
        })?;
    }
    out.write_all(b"]")?;
    if let Some(v) = c.follow_speed_mps {
        out.write_all(b",\"follow_speed_mps\":")?;
        number(out, num, v)?;
    }
    out.write_all(b"}\n")
}

fn number<W: Write>(out: &mut W, buf: &mut zmij::Buffer, v: f64) -> std::io::Result<()> {
    if v.is_finite() {
        out.write_all(buf.format_finite(v).as_bytes())
    } else {
        out.write_all(b"null")
    }
}

fn vec3<W: Write>(
    out: &mut W,
    buf: &mut zmij::Buffer,
    v: Option<&[f64; 3]>,
) -> std::io::Result<()> {
    let Some(v) = v else {
        return out.write_all(b"null");
    };
    out.write_all(b"[")?;
    number(out, buf, v[0])?;
    out.write_all(b",")?;
    number(out, buf, v[1])?;
    out.write_all(b",")?;
    number(out, buf, v[2])?;
    out.write_all(b"]")
}

/// Rows handed from the reading thread to the processing one at a time.
const BATCH_ROWS: usize = 4096;

/// Replays a trace: reads samples from `input`, writes JSON lines to `output`.
///
/// Three threads in a row, handing batches of 4096 rows on: one reads and
/// parses the CSV, the caller's runs the pipeline, one formats and writes
/// the lines -- each about a third of the work, so a two-core machine keeps
/// both cores busy. The output is what one thread would write; an
/// error in the trace stops the replay once every line before it has been
/// written.
pub fn replay<R: BufRead + Send, W: Write + Send>(
    setup: NodeSetup,
    input: R,
    output: W,
) -> Result<ReplayStats, ReplayError> {
    let six_axis = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
    let reader = TraceReader::new(input, setup.solver.channels(), six_axis)?;
    replay_samples::<_, _, std::fs::File>(setup, reader, output, None)
}

/// The same from any [`Samples`], also recording to `mcap` when given: the
/// raw readings and wrench of every sample, the contact point and event of
/// every touched one, and every command ([`crate::mcap::REPLAY_TOPICS`]),
/// stamped with the trace's time.
pub fn replay_samples<S: Samples, W: Write + Send, M: Write + Seek + Send>(
    setup: NodeSetup,
    mut reader: S,
    mut output: W,
    mut mcap: Option<crate::mcap::McapOut<M>>,
) -> Result<ReplayStats, ReplayError> {
    let six_axis = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
    let mut pipeline = Pipeline::new(setup);
    let channels = pipeline.channels();
    let recording = mcap.is_some();
    let mut seq = 0u64;
    let faces: Vec<String> = pipeline
        .estimator()
        .shell()
        .surfaces()
        .iter()
        .map(|s| s.name.clone())
        .collect();
    let motion = Motion::at_rest();
    let mut stats = ReplayStats::default();
    let width = channels + 1;
    let (rows_tx, rows_rx) = std::sync::mpsc::sync_channel::<Result<Vec<f64>, TraceError>>(4);
    let (recs_tx, recs_rx) = std::sync::mpsc::sync_channel::<Vec<Rec>>(4);
    std::thread::scope(|scope| {
        scope.spawn(move || {
            let mut readings = vec![0.0; channels];
            loop {
                let mut batch = Vec::with_capacity(BATCH_ROWS * width);
                let mut end = false;
                while batch.len() < BATCH_ROWS * width {
                    match reader.next_sample(&mut readings) {
                        Ok(Some(t)) => {
                            batch.push(t);
                            batch.extend_from_slice(&readings);
                        }
                        Ok(None) => {
                            end = true;
                            break;
                        }
                        Err(e) => {
                            let _ = rows_tx.send(Ok(batch));
                            let _ = rows_tx.send(Err(e));
                            return;
                        }
                    }
                }
                if rows_tx.send(Ok(batch)).is_err() || end {
                    return;
                }
            }
        });
        let writer = scope.spawn(move || -> Result<(), ReplayError> {
            let num = &mut zmij::Buffer::new();
            for batch in recs_rx {
                for rec in &batch {
                    match rec {
                        Rec::Contact(t, c) => write_contact(&mut output, num, *t, c, &faces)
                            .map_err(ReplayError::Output)?,
                        Rec::Bytes(b) => output.write_all(b).map_err(ReplayError::Output)?,
                        Rec::Mcap(topic, t, cdr) => {
                            if let Some(m) = mcap.as_mut() {
                                m.write(
                                    crate::mcap::REPLAY_TOPICS[*topic].0,
                                    crate::mcap::nanos(*t),
                                    cdr,
                                )?;
                            }
                        }
                    }
                }
            }
            output.flush().map_err(ReplayError::Output)?;
            if let Some(m) = mcap {
                m.finish()?;
            }
            Ok(())
        });
        let mut process = || -> Result<(), ReplayError> {
            for batch in &rows_rx {
                let batch = batch?;
                let mut recs = Vec::with_capacity(BATCH_ROWS);
                for row in batch.chunks_exact(width) {
                    let (t, readings) = (row[0], &row[1..]);
                    let out = pipeline.process(t, readings, &motion);
                    stats.samples += 1;
                    if recording {
                        seq += 1;
                        let shell = pipeline.estimator().shell();
                        mcap_records(t, seq, readings, six_axis, &out, shell, &mut recs);
                    }
                    if let Some(sample) = out.contact_sample() {
                        stats.contact_samples += 1;
                        recs.push(Rec::Contact(t, sample));
                    }
                    if out.step.command.is_some() {
                        stats.commands += 1;
                    }
                    for line in event_lines(t, &out) {
                        let mut bytes =
                            serde_json::to_vec(&line).map_err(|e| ReplayError::Output(e.into()))?;
                        bytes.push(b'\n');
                        recs.push(Rec::Bytes(bytes));
                    }
                }
                if recs_tx.send(recs).is_err() {
                    // The writer stopped: its error is reported below.
                    break;
                }
            }
            Ok(())
        };
        let processed = process();
        drop(recs_tx);
        drop(rows_rx);
        let written = writer.join().unwrap_or_else(|_| {
            Err(ReplayError::Output(std::io::Error::other(
                "the writing thread panicked",
            )))
        });
        written?;
        processed?;
        stats.tare = Some(pipeline.tare().status());
        Ok(stats)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Past the first batches of rows, an error still names its line.
    #[test]
    fn a_bad_row_far_into_a_trace_names_its_line() {
        let setup = haptic_core::config::NodeConfig::default()
            .validate()
            .unwrap();
        let mut csv = haptic_core::trace::header(9, false);
        csv.push('\n');
        for k in 0..3 * BATCH_ROWS {
            csv.push_str(&format!("{:.3},0,0,-1,0,0,-1,0,0,-1\n", k as f64 * 0.001));
        }
        csv.push_str("99.0,0,0,oops,0,0,-1,0,0,-1\n");
        let err = replay(setup, csv.as_bytes(), Vec::new()).unwrap_err();
        let want = format!("line {}:", 3 * BATCH_ROWS + 2);
        assert!(err.to_string().starts_with(&want), "{err}");
    }

    /// The hand-written contact lines are the JSON serde writes.
    #[test]
    fn contact_lines_are_what_serde_would_write() {
        use haptic_core::math::Vec3;
        use haptic_core::shell::{Shell, box_surfaces};
        let mut surfaces = box_surfaces(Vec3::new(-0.1, -0.05, 0.0), Vec3::new(0.1, 0.05, 0.1));
        surfaces[1].name = "odd \"name\"\n".into();
        let shell = Shell::new(surfaces, Vec3::new(0.0, 0.0, 0.05)).unwrap();
        let faces: Vec<String> = shell.surfaces().iter().map(|s| s.name.clone()).collect();
        let all = [
            ContactFlag::OffShell,
            ContactFlag::Weak,
            ContactFlag::MultiContact,
            ContactFlag::Untouchable,
        ];
        let cases = [
            (
                ContactPhase::Start,
                Some([0.1, -0.0076, 0.0467]),
                Some(0),
                0..0,
                None,
            ),
            (ContactPhase::Update, None, None, 1..2, Some(0.035)),
            (
                ContactPhase::End,
                Some([1e-9, -0.0, 123456.789]),
                Some(1),
                0..4,
                Some(0.0),
            ),
        ];
        for (phase, position_m, surface, flag_range, follow_speed_mps) in cases {
            let mut flags = haptic_core::contact::Flags::default();
            for f in &all[flag_range] {
                flags.set(*f);
            }
            let sample = ContactSample {
                phase,
                position_m,
                sigma_m: position_m.map(|p| p.map(|v: f64| v.abs() / 7.0)),
                force_n: [-0.791, 0.031, f64::NAN],
                force_norm_n: 0.792,
                surface,
                flags,
                follow_speed_mps,
            };
            let line = Line::Contact {
                t: 12.345,
                contact: sample.info(&shell),
            };
            let mut ours = Vec::new();
            write_contact(&mut ours, &mut zmij::Buffer::new(), 12.345, &sample, &faces).unwrap();
            let mut theirs = serde_json::to_vec(&line).unwrap();
            theirs.push(b'\n');
            assert_eq!(
                String::from_utf8(ours).unwrap(),
                String::from_utf8(theirs).unwrap()
            );
        }
    }
}
