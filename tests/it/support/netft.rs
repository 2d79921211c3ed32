//! A simulated ATI Net F/T's side of the link: its RDT records, with a
//! record in 97 lost, one in 89 sent twice and one pair in 61 swapped
//! (overtaken on the way), about 3 % of the stream.

use haptic_core::netft::{RECORD_LEN, Record};
use std::net::{SocketAddr, UdpSocket};

/// The counts per newton (and per newton metre) the simulated sensors use.
pub const COUNTS: f64 = 1_000_000.0;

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
