//! A simulated ATI Net F/T's side of the link: its RDT records, with a
//! record in 97 lost, one in 89 sent twice and one pair in 61 swapped
//! (overtaken on the way), about 3 % of the stream.

use haptic_core::config::{NodeConfig, SixAxisConfig, SourceKind};
use haptic_core::netft::{RECORD_LEN, Record};
use std::net::{SocketAddr, UdpSocket};

/// The counts per newton (and per newton metre) the simulated sensors use.
pub const COUNTS: f64 = 1_000_000.0;

/// The default shell on one six-axis sensor.
pub fn six_axis() -> NodeConfig {
    let mut c = NodeConfig::default();
    c.sensors.three_axis.clear();
    c.sensors.six_axis = Some(SixAxisConfig::default());
    c
}

/// `c` made a node of a simulated Net F/T on loopback `port` (the default
/// shell on it, `c`'s own node section kept).
pub fn net_ft_node(c: &mut NodeConfig, port: u16) {
    *c = NodeConfig {
        node: c.node.clone(),
        ..six_axis()
    };
    c.node.source = SourceKind::NetFt;
    c.netft.address = "127.0.0.1".into();
    c.netft.port = u32::from(port);
    c.netft.counts_per_force = COUNTS;
    c.netft.counts_per_torque = COUNTS;
}

/// Sends a sensor's records the way a lossy network delivers them.
#[derive(Debug, Default)]
pub struct LossyLink {
    held: Option<[u8; RECORD_LEN]>,
}

impl LossyLink {
    /// Record `seq` of `readings` (fx fy fz in N, mx my mz in N m) with
    /// `status`, sent to `to` (or lost, late or twice).
    pub fn send(
        &mut self,
        socket: &UdpSocket,
        to: SocketAddr,
        seq: u32,
        status: u32,
        readings: &[f64],
    ) {
        let mut counts = [0i32; 6];
        for (c, r) in counts.iter_mut().zip(readings) {
            *c = (r * COUNTS).round() as i32;
        }
        let record = Record {
            rdt_sequence: seq,
            ft_sequence: seq.wrapping_mul(7),
            status,
            counts,
        }
        .encode();
        if seq.is_multiple_of(97) {
            return;
        }
        if seq.is_multiple_of(61) {
            self.held = Some(record);
            return;
        }
        let _ = socket.send_to(&record, to);
        if let Some(late) = self.held.take() {
            let _ = socket.send_to(&late, to);
        }
        if seq.is_multiple_of(89) {
            let _ = socket.send_to(&record, to);
        }
    }
}
