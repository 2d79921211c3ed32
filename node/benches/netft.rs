//! Cost of the Net F/T driver per record: datagrams waiting on a loopback
//! socket, drained, ordered, decoded, timed and converted by one `read`.
//!
//! `cargo bench -p haptic-node --bench netft`. Each benchmark counts
//! records, so divan reports the time per record. Figures in docs/hardware.md ("An ATI Net F/T sensor").

#![allow(clippy::unwrap_used, clippy::expect_used)]

use divan::Bencher;
use divan::counter::ItemsCount;
use haptic_core::config::NetFtConfig;
use haptic_core::netft::Record;
use haptic_node::runtime::netft::NetFt;
use haptic_node::runtime::sources::Samples;
use std::net::UdpSocket;

fn main() {
    divan::main();
}

/// Records waiting when the loop reads: 1 at a 1 kHz sensor, 7 at 7 kHz.
#[divan::bench(args = [1, 7, 64])]
fn read(bencher: Bencher<'_, '_>, waiting: usize) {
    let sensor = UdpSocket::bind("127.0.0.1:0").unwrap();
    let config = NetFtConfig {
        address: "127.0.0.1".into(),
        port: u32::from(sensor.local_addr().unwrap().port()),
        rerequest_s: 1e9,
        ..NetFtConfig::default()
    };
    let mut driver = NetFt::open(&config, 1000.0).unwrap();
    let mut out = Samples::default();
    // The first read asks the sensor to stream: where to send.
    driver.read(0.0, &mut out);
    let mut buf = [0u8; 16];
    let (_, to) = sensor.recv_from(&mut buf).unwrap();
    let mut seq = 0u32;
    let mut t = 0.0;
    bencher
        .counter(ItemsCount::new(waiting))
        .with_inputs(|| {
            for _ in 0..waiting {
                seq += 1;
                let r = Record {
                    rdt_sequence: seq,
                    ft_sequence: seq,
                    status: 0,
                    counts: [1_000_000, -2_000_000, 3, 4, 5, 6],
                };
                sensor.send_to(&r.encode(), to).unwrap();
            }
        })
        .bench_local_values(|()| {
            t += 1e-3;
            out.clear();
            driver.read(t, &mut out);
            assert_eq!(out.len(), waiting);
        });
}
