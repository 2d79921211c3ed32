//! Live equals replay: one six-axis trace (taps, strokes, pushes, a still
//! press, a slap, an overload, with 2 % gain error) replayed offline by
//! `haptic_node::replay`, fed live to a node over Zenoh by a driver that
//! stamps each sample and sends them in bursts, and streamed live to a
//! node as a simulated Net F/T with a datagram in about 97 lost, one in 89
//! sent twice and one pair in 61 swapped, also in bursts: the three give
//! the same commands in the same order. Both live nodes run side by side
//! in real time (about 15 s).

use crate::support::netft::{LossyLink, net_ft_node, six_axis};
use crate::support::node::{Harness, WAIT};
use haptic_core::config::{NodeConfig, SourceKind};
use haptic_core::sim::scenario::Scenario;
use haptic_core::trace::{TraceReader, TraceWriter};
use haptic_proto::msg::{self, CommandEvent, SensorSample};
use haptic_proto::{Command, SCHEMA_VERSION, keys};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

/// Samples are sent this many at a time (the network and the OS bunch
/// them).
const BURST: usize = 4;

const SCENARIO: &str = r#"
seed = 2312
rate_hz = 1000.0
lead_in_s = 1.0
gap_s = 0.5
[sensors]
noise_n = 0.02
bias_n = 0.3
gain_error = 0.02
[[batch]]
kind = "tap"
count = 3
[[batch]]
kind = "stroke"
count = 3
[[batch]]
kind = "follow"
count = 3
[[batch]]
kind = "area_press"
count = 1
[[batch]]
kind = "slap"
count = 1
[[batch]]
kind = "overload"
count = 1
"#;

/// The trace's rows: (t, fx fy fz mx my mz).
fn trace() -> Vec<(f64, Vec<f64>)> {
    let setup = six_axis().validate().unwrap();
    let sim = Scenario::from_toml(SCENARIO, "sources")
        .unwrap()
        .plan(&setup)
        .unwrap();
    let mut rows = Vec::new();
    sim.run(|t, r| rows.push((t, r.to_vec())));
    rows
}

/// A command and where its touch started (armor frame, m), when placed.
type Heard = (Command, Option<[f64; 3]>);

/// The commands `haptic_node::replay` prints for the rows.
fn replayed(rows: &[(f64, Vec<f64>)]) -> Vec<Heard> {
    let mut w = TraceWriter::new(Vec::new(), 6, true).unwrap();
    for (t, r) in rows {
        w.row(*t, r).unwrap();
    }
    let csv = w.finish().unwrap();
    let reader = TraceReader::new(std::io::Cursor::new(csv), 6, true).unwrap();
    let mut out = Vec::new();
    haptic_node::replay::replay_samples::<_, _, std::fs::File>(
        six_axis().validate().unwrap(),
        reader,
        &mut out,
        None,
    )
    .unwrap();
    String::from_utf8(out)
        .unwrap()
        .lines()
        .filter_map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let start = v["start_m"]
                .as_array()
                .map(|p| std::array::from_fn(|i| p[i].as_f64().unwrap()));
            (v["type"] == "command")
                .then(|| Command::from_name(v["command"].as_str().unwrap()).map(|c| (c, start)))?
        })
        .collect()
}

/// Sleeps until `start + t` (the rows' pace).
fn pace(start: Instant, t: f64) {
    if let Some(wait) = (start + Duration::from_secs_f64(t)).checked_duration_since(Instant::now())
    {
        std::thread::sleep(wait);
    }
}

/// A simulated Net F/T streaming the rows from the first start request:
/// in bursts, every 97th record lost, every 89th sent twice, every 61st
/// pair swapped.
fn net_ft(socket: UdpSocket, rows: Vec<(f64, Vec<f64>)>) {
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut buf = [0u8; 64];
    let to = loop {
        if let Ok((8, from)) = socket.recv_from(&mut buf)
            && buf[..4] == [0x12, 0x34, 0x00, 0x02]
        {
            break from;
        }
    };
    let start = Instant::now();
    let mut link = LossyLink::default();
    for (k, (t, r)) in rows.iter().enumerate() {
        if k.is_multiple_of(BURST) {
            pace(start, *t + (BURST - 1) as f64 * 1e-3);
        }
        link.send(&socket, to, k as u32 + 1, 0, r);
    }
}

/// Commands heard until `quiet` passes without one after `done`.
async fn commands_of(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    until: Instant,
) -> Vec<Heard> {
    let mut got = Vec::new();
    loop {
        let left = until.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, sub.recv_async()).await {
            Ok(Ok(s)) => {
                let c: CommandEvent = msg::decode(&s.payload().to_bytes()).unwrap();
                got.push((c.recognized.command, c.recognized.start_m));
            }
            _ => return got,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_trace_gives_the_same_commands_replayed_over_zenoh_and_from_a_net_ft() {
    let rows = trace();
    let duration = rows.last().unwrap().0;
    let want = replayed(&rows);
    assert!(
        want.iter().any(|c| c.0 == Command::EmergencyStop) && want.len() >= 8,
        "the trace's commands: {want:?}"
    );

    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = socket.local_addr().unwrap().port();
    let ft = Harness::start("src-netft", |c| net_ft_node(c, port)).await;
    let driven = Harness::start("src-zenoh", |c| {
        *c = NodeConfig {
            node: c.node.clone(),
            ..six_axis()
        };
        c.node.source = SourceKind::Zenoh;
    })
    .await;
    let ft_commands = ft.subscribe(keys::command(&ft.robot)).await;
    let zenoh_commands = driven.subscribe(keys::command(&driven.robot)).await;
    let sensor = {
        let rows = rows.clone();
        std::thread::spawn(move || net_ft(socket, rows))
    };
    // The driver: each sample stamped on its own clock (an arbitrary
    // origin), sent a burst at a time.
    let publisher = driven
        .ws
        .declare_publisher(keys::sensors(&driven.robot))
        .await
        .unwrap();
    let start = Instant::now();
    for (k, (t, r)) in rows.iter().enumerate() {
        if k.is_multiple_of(BURST)
            && let Some(wait) = (start + Duration::from_secs_f64(t + (BURST - 1) as f64 * 1e-3))
                .checked_duration_since(Instant::now())
        {
            tokio::time::sleep(wait).await;
        }
        let sample = SensorSample {
            schema: SCHEMA_VERSION,
            readings: r.clone(),
            stamp_s: Some(5000.0 + t),
        };
        publisher.put(msg::encode(&sample).unwrap()).await.unwrap();
    }
    let until = Instant::now() + Duration::from_secs(1);
    let from_zenoh = commands_of(&zenoh_commands, until).await;
    let from_ft = commands_of(&ft_commands, until).await;
    assert!(
        start.elapsed() < Duration::from_secs_f64(duration) + WAIT,
        "paced in real time"
    );
    let names = |h: &[Heard]| h.iter().map(|c| c.0).collect::<Vec<_>>();
    eprintln!(
        "replay {:?}\nzenoh  {:?}\nnet ft {:?}",
        names(&want),
        names(&from_zenoh),
        names(&from_ft)
    );
    assert_eq!(names(&from_zenoh), names(&want), "the Zenoh source");
    assert_eq!(names(&from_ft), names(&want), "the Net F/T source");
    // Placed where the replay places them: the same samples at the same
    // times (the Net F/T's lost records move a start by a fraction of a
    // millimetre).
    for (source, heard, within_m) in [("zenoh", &from_zenoh, 1e-6), ("net ft", &from_ft, 1e-3)] {
        for (h, w) in heard.iter().zip(&want) {
            if let (Some(a), Some(b)) = (h.1, w.1) {
                let d = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
                eprintln!(
                    "{source} {:?} start {:.3} mm from the replay's",
                    h.0,
                    d * 1e3
                );
                assert!(d <= within_m, "{source}: {:?} started {d} m away", h.0);
            }
        }
    }
    sensor.join().unwrap();
    ft.stop().await;
    driven.stop().await;
}
