//! MCAP recordings in the ROS 2 profile: `ros2msg` schemas (the `.msg`
//! definitions in `ros2/`, as rosbag2 writes them) and CDR messages, so
//! that a file opens in Foxglove and plays with `ros2 bag play`. The raw
//! sensor readings are recorded too (`haptic_msgs/msg/Readings`), and
//! `haptic-node replay FILE.mcap` reads them back.
//!
//! Messages go into chunks (uncompressed: no C code); a file cut short
//! (kill -9) is readable up to its last complete chunk.

use haptic_proto::ros2::{self, cdr::CdrReader};
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// The topics a replay records, with their types.
pub const REPLAY_TOPICS: [(&str, &str); 5] = [
    ("/haptic/readings", "haptic_msgs/msg/Readings"),
    ("/haptic/wrench", "geometry_msgs/msg/WrenchStamped"),
    ("/haptic/contact", "geometry_msgs/msg/PointStamped"),
    ("/haptic/contact_event", "haptic_msgs/msg/ContactEvent"),
    ("/haptic/command", "haptic_msgs/msg/Command"),
];

/// What went wrong with a recording.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error("writing the MCAP file: {0}")]
    Write(#[from] mcap::McapError),
    #[error("{0}")]
    Read(String),
}

/// An MCAP file being written.
pub struct McapOut<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: HashMap<String, u16>,
    seq: u32,
}

impl<W: Write + Seek> std::fmt::Debug for McapOut<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapOut")
            .field("channels", &self.channels.len())
            .finish_non_exhaustive()
    }
}

impl<W: Write + Seek> McapOut<W> {
    /// A file with a channel per `(topic, type)`.
    pub fn new(w: W, topics: &[(&str, &str)]) -> Result<McapOut<W>, McapError> {
        McapOut::new_with_chunks(w, topics, 768 * 1024)
    }

    /// The same, with chunks of `chunk_bytes` (what a file cut short
    /// loses at most).
    pub fn new_with_chunks(
        w: W,
        topics: &[(&str, &str)],
        chunk_bytes: u64,
    ) -> Result<McapOut<W>, McapError> {
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("haptic-node/", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .chunk_size(Some(chunk_bytes))
            .create(w)?;
        let mut channels = HashMap::new();
        let mut schemas = HashMap::new();
        for (topic, type_name) in topics {
            let schema = match schemas.get(type_name) {
                Some(id) => *id,
                None => {
                    let def = ros2::ros2msg_definition(type_name).ok_or_else(|| {
                        McapError::Read(format!("`{type_name}` is not defined in ros2/"))
                    })?;
                    let id = writer.add_schema(type_name, "ros2msg", def.as_bytes())?;
                    schemas.insert(*type_name, id);
                    id
                }
            };
            let id = writer.add_channel(schema, topic, "cdr", &BTreeMap::new())?;
            channels.insert((*topic).to_owned(), id);
        }
        Ok(McapOut {
            writer,
            channels,
            seq: 0,
        })
    }

    /// One CDR message on `topic` at `log_time_ns`.
    pub fn write(&mut self, topic: &str, log_time_ns: u64, cdr: &[u8]) -> Result<(), McapError> {
        let Some(&channel_id) = self.channels.get(topic) else {
            return Err(McapError::Read(format!("no channel `{topic}`")));
        };
        self.seq = self.seq.wrapping_add(1);
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.seq,
                log_time: log_time_ns,
                publish_time: log_time_ns,
            },
            cdr,
        )?;
        Ok(())
    }

    /// Writes the summary and the footer.
    pub fn finish(mut self) -> Result<(), McapError> {
        self.writer.finish()?;
        Ok(())
    }
}

/// Nanoseconds of `t` seconds (negative: 0).
pub fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// One sample of raw readings read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Readings {
    pub t: f64,
    pub six_axis: bool,
    pub values: Vec<f64>,
}

/// Every `haptic_msgs/msg/Readings` message of an MCAP file, in log-time
/// order. Refused, naming the message, when one does not decode; a file
/// cut short gives what its complete chunks hold.
pub fn read_readings(bytes: &[u8]) -> Result<Vec<Readings>, McapError> {
    let stream = mcap::MessageStream::new(bytes)
        .map_err(|e| McapError::Read(format!("not an MCAP file: {e}")))?;
    let mut out = Vec::new();
    for (i, m) in stream.enumerate() {
        let m = match m {
            Ok(m) => m,
            // Cut short: what came before is kept.
            Err(mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc) => break,
            Err(e) => return Err(McapError::Read(format!("message {}: {e}", i + 1))),
        };
        let is_readings = m
            .channel
            .schema
            .as_ref()
            .is_some_and(|s| s.name == "haptic_msgs/msg/Readings");
        if !is_readings {
            continue;
        }
        let bad = |e: ros2::cdr::CdrError| {
            McapError::Read(format!("message {} on {}: {e}", i + 1, m.channel.topic))
        };
        let mut r = CdrReader::new(&m.data).map_err(bad)?;
        let sec = r.i32().map_err(bad)?;
        let nanosec = r.u32().map_err(bad)?;
        let _frame = r.string().map_err(bad)?;
        let six_axis = r.bool().map_err(bad)?;
        let n = r.u32().map_err(bad)? as usize;
        let most = haptic_proto::ranges::READING.items.1;
        if n > most {
            return Err(McapError::Read(format!(
                "message {} on {}: {n} readings (at most {most})",
                i + 1,
                m.channel.topic
            )));
        }
        let mut values = Vec::with_capacity(n);
        for _ in 0..n {
            values.push(r.f64().map_err(bad)?);
        }
        out.push(Readings {
            t: f64::from(sec) + f64::from(nanosec) / 1e9,
            six_axis,
            values,
        });
    }
    out.sort_by(|a, b| a.t.total_cmp(&b.t));
    Ok(out)
}
