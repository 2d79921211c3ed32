//! `haptic-node replay`: a recorded trace through the pipeline, one JSON
//! object per line out.
//!
//! ```text
//! {"t":1.234,"type":"contact","phase":"update","position":[x,y,z],"sigma_m":[sx,sy,sz],
//!  "force":[fx,fy,fz],"force_n":3.0,"face":"top","flags":[],"follow_speed_mps":0.05}
//! {"t":1.262,"type":"command","command":"follow_left","force_n":2.1,"force_rate_n_per_s":12.0,
//!  "direction":[-1,0,0],"speed_mps":0.03,"start":[x,y,z]}
//! {"t":2.001,"type":"command","command":"emergency_stop","cause":"force_rate",...}
//! {"t":3.500,"type":"rejected","reason":"too_short","detail":"stroke 8.1 mm < 20.0 mm"}
//! ```
//!
//! A `contact` line is written for every sample in a touch; a `command` line
//! once, at the sample where the command is decided; a `rejected` line when
//! a touch in the gesture area ends without a recognisable stroke. Positions
//! in metres and forces in newtons, armor frame. In replay an emergency does
//! not latch: after the shell is released, touches are recognised again.

use crate::config::NodeSetup;
use crate::pipeline::{Motion, Output, Pipeline};
use crate::recognition::Rejection;
use crate::sensors::SensorLayout;
use crate::trace::{TraceError, TraceReader};
use haptic_proto::{Command, ContactFlag, ContactPhase, EmergencyCause};
use serde::Serialize;
use std::io::{BufRead, Write};

/// Counts from one replay.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReplayStats {
    pub samples: u64,
    pub contact_samples: u64,
    pub commands: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Trace(#[from] TraceError),
    #[error("writing the output: {0}")]
    Output(std::io::Error),
}

/// One output line.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Line<'a> {
    Contact {
        t: f64,
        phase: ContactPhase,
        position: Option<[f64; 3]>,
        sigma_m: Option<[f64; 3]>,
        force: [f64; 3],
        force_n: f64,
        face: Option<&'a str>,
        flags: Vec<ContactFlag>,
        #[serde(skip_serializing_if = "Option::is_none")]
        follow_speed_mps: Option<f64>,
    },
    Command {
        t: f64,
        command: Command,
        #[serde(skip_serializing_if = "Option::is_none")]
        cause: Option<EmergencyCause>,
        force_n: f64,
        force_rate_n_per_s: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        direction: Option<[f64; 3]>,
        #[serde(skip_serializing_if = "Option::is_none")]
        speed_mps: Option<f64>,
        #[serde(skip_serializing_if = "Option::is_none")]
        start: Option<[f64; 3]>,
        #[serde(skip_serializing_if = "Option::is_none")]
        stroke_length_m: Option<f64>,
    },
    Rejected {
        t: f64,
        reason: &'static str,
        detail: String,
    },
}

/// The lines for one sample's output, in the order they are written.
pub fn lines<'a>(t: f64, out: &Output, pipeline: &'a Pipeline) -> impl Iterator<Item = Line<'a>> {
    let step = &out.step;
    let contact = step.phase.map(|phase| {
        let located = out.contact.located;
        Line::Contact {
            t,
            phase,
            position: located.map(|l| l.position.into()),
            sigma_m: located.map(|l| l.sigma.into()),
            force: out.contact.force.into(),
            force_n: out.contact.force.norm(),
            face: located.map(|l| {
                pipeline.estimator().shell().surfaces()[l.surface]
                    .name
                    .as_str()
            }),
            flags: out.contact.flags.iter().collect(),
            follow_speed_mps: step.follow_speed_mps,
        }
    });
    let command = step.command.map(|c| Line::Command {
        t,
        command: c.command,
        cause: c.cause,
        force_n: c.force_n,
        force_rate_n_per_s: c.force_rate_n_per_s,
        direction: c.direction.map(Into::into),
        speed_mps: c.speed_mps,
        start: c.start.map(Into::into),
        stroke_length_m: c.stroke.map(|s| s.length_m),
    });
    let rejected = step.rejection.map(|r| {
        let (reason, detail) = describe(r);
        Line::Rejected { t, reason, detail }
    });
    contact.into_iter().chain(command).chain(rejected)
}

/// Writes one line and its newline. Contact lines, one per touched sample,
/// are written by hand (the same JSON serde would write, without its
/// per-field machinery: the replay's largest cost after float parsing);
/// the rare others through serde.
pub fn write_line<W: Write>(out: &mut W, line: &Line<'_>) -> std::io::Result<()> {
    let Line::Contact {
        t,
        phase,
        position,
        sigma_m,
        force,
        force_n,
        face,
        flags,
        follow_speed_mps,
    } = line
    else {
        serde_json::to_writer(&mut *out, line)?;
        return out.write_all(b"\n");
    };
    let num = &mut zmij::Buffer::new();
    out.write_all(b"{\"type\":\"contact\",\"t\":")?;
    number(out, num, *t)?;
    out.write_all(match phase {
        ContactPhase::Start => b",\"phase\":\"start\",\"position\":",
        ContactPhase::Update => b",\"phase\":\"update\",\"position\":",
        ContactPhase::End => b",\"phase\":\"end\",\"position\":",
    })?;
    vec3(out, num, position.as_ref())?;
    out.write_all(b",\"sigma_m\":")?;
    vec3(out, num, sigma_m.as_ref())?;
    out.write_all(b",\"force\":")?;
    vec3(out, num, Some(force))?;
    out.write_all(b",\"force_n\":")?;
    number(out, num, *force_n)?;
    out.write_all(b",\"face\":")?;
    match face {
        // Surface names come from the configuration: escaped by serde.
        Some(name) => serde_json::to_writer(&mut *out, name)?,
        None => out.write_all(b"null")?,
    }
    out.write_all(b",\"flags\":[")?;
    for (i, flag) in flags.iter().enumerate() {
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
    if let Some(v) = follow_speed_mps {
        out.write_all(b",\"follow_speed_mps\":")?;
        number(out, num, *v)?;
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

fn describe(r: Rejection) -> (&'static str, String) {
    match r {
        Rejection::TooLight { peak_n } => (
            "too_light",
            format!("the touch peaked at {peak_n:.2} N, below the command force"),
        ),
        Rejection::TooFewPoints => (
            "too_few_points",
            "the touch was too brief to draw a stroke".into(),
        ),
        Rejection::TooShort { length_m } => (
            "too_short",
            format!(
                "stroke {:.1} mm is shorter than the minimum",
                length_m * 1e3
            ),
        ),
        Rejection::NotStraight { lateral_ratio } => (
            "not_straight",
            format!(
                "lateral deviation {:.0} % of the stroke's length",
                lateral_ratio * 100.0
            ),
        ),
        Rejection::NoTemplate { distance } => (
            "no_template",
            format!("nearest template {distance:.2} chord lengths away"),
        ),
        Rejection::Ambiguous { best, runner_up } => {
            ("ambiguous", format!("between {best} and {runner_up}"))
        }
    }
}

/// Rows handed from the reading thread to the processing one at a time.
const BATCH_ROWS: usize = 4096;

/// Replays a trace: reads samples from `input`, writes JSON lines to `output`.
///
/// Two threads: one reads and parses the CSV (a quarter of the work), the
/// caller's runs the pipeline and writes the lines, in batches of rows, so
/// a two-core machine does both at once (issue 7). The output is the same
/// as one thread would write; an error in the trace stops the replay after
/// every line before it has been written, as it would then.
pub fn replay<R: BufRead + Send, W: Write>(
    setup: NodeSetup,
    input: R,
    mut output: W,
) -> Result<ReplayStats, ReplayError> {
    let six_axis = matches!(setup.solver.layout(), SensorLayout::SixAxis { .. });
    let mut pipeline = Pipeline::new(setup);
    let channels = pipeline.channels();
    let mut reader = TraceReader::new(input, channels, six_axis)?;
    let motion = Motion::at_rest();
    let mut stats = ReplayStats::default();
    let width = channels + 1;
    // Batches of rows (t, readings...) one way, emptied buffers back.
    let (rows_tx, rows_rx) = std::sync::mpsc::sync_channel::<Result<Vec<f64>, TraceError>>(4);
    let (back_tx, back_rx) = std::sync::mpsc::channel::<Vec<f64>>();
    std::thread::scope(|scope| {
        scope.spawn(move || {
            let mut readings = vec![0.0; channels];
            loop {
                let mut batch = back_rx
                    .try_recv()
                    .unwrap_or_else(|_| Vec::with_capacity(BATCH_ROWS * width));
                batch.clear();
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
        for batch in rows_rx {
            let batch = batch?;
            for row in batch.chunks_exact(width) {
                let (t, readings) = (row[0], &row[1..]);
                let out = pipeline.process(t, readings, &motion);
                stats.samples += 1;
                if out.step.phase.is_some() {
                    stats.contact_samples += 1;
                }
                if out.step.command.is_some() {
                    stats.commands += 1;
                }
                for line in lines(t, &out, &pipeline) {
                    write_line(&mut output, &line).map_err(ReplayError::Output)?;
                }
            }
            let _ = back_tx.send(batch);
        }
        output.flush().map_err(ReplayError::Output)?;
        Ok(stats)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Past the first batches of rows, an error still names its line.
    #[test]
    fn a_bad_row_far_into_a_trace_names_its_line() {
        let setup = crate::config::NodeConfig::default().validate().unwrap();
        let mut csv = crate::trace::header(9, false);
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
        let cases = [
            (
                ContactPhase::Start,
                Some([0.1, -0.0076, 0.0467]),
                Some("right"),
                vec![],
                None,
            ),
            (
                ContactPhase::Update,
                None,
                None,
                vec![ContactFlag::Weak],
                Some(0.035),
            ),
            (
                ContactPhase::End,
                Some([1e-9, -0.0, 123456.789]),
                Some("odd \"name\"\n"),
                vec![
                    ContactFlag::OffShell,
                    ContactFlag::MultiContact,
                    ContactFlag::Untouchable,
                ],
                Some(0.0),
            ),
        ];
        for (phase, position, face, flags, follow_speed_mps) in cases {
            let line = Line::Contact {
                t: 12.345,
                phase,
                position,
                sigma_m: position.map(|p| p.map(|v: f64| v.abs() / 7.0)),
                force: [-0.791, 0.031, f64::NAN],
                force_n: 0.792,
                face,
                flags,
                follow_speed_mps,
            };
            let mut ours = Vec::new();
            write_line(&mut ours, &line).unwrap();
            let mut theirs = serde_json::to_vec(&line).unwrap();
            theirs.push(b'\n');
            assert_eq!(
                String::from_utf8(ours).unwrap(),
                String::from_utf8(theirs).unwrap()
            );
        }
    }
}
