//! The live node at 1 kHz, measured from the outside.
//!
//! `cargo bench -p haptic-node --bench node_loop` starts `haptic-node run`
//! as a child process (simulated armor and arm, loopback Zenoh) and reports:
//! - its CPU share of one core and its memory (resident, peak), idle and
//!   while being touched, from /proc;
//! - its sensing loop's jitter (p50/p99/max), from its state queryable;
//! - the delay from the tick that detects a slap to the emergency event
//!   arriving at a remote subscriber through a Zenoh router (node process ->
//!   router -> subscriber, all clients of the router as deployed), next to
//!   a raw Zenoh publish-to-subscribe of a payload of the same size from
//!   another process (this binary, re-run as a publisher) over the same
//!   router, measured in the same run;
//! - the slap's detection delay in samples, from the pipeline.
//!
//! Everything the node publishes is received here, as a gateway would.
//! It prints a table; the figures are recorded in docs/performance.md. Linux only.
//! With `HAPTIC_BENCH_ROS2=1` a second node runs beside the first with its
//! ROS 2 topics on (`[ros2]`), received here too (every `0/**` key): both
//! are measured over the same seconds and slapped in turn, a column each
//! (this machine's speed moves between runs by more than the difference);
//! `HAPTIC_BENCH_ROS2=first` starts the node with them on first, and
//! `HAPTIC_BENCH_ROS2=control` runs the second node with them off too, to
//! show the method's own spread.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use haptic_proto::msg::{self, EmergencyEvent, LoopStats, ResetRequest, RobotState, TouchRequest};
use haptic_proto::touch::VirtualTouch;
use haptic_proto::{SCHEMA_VERSION, keys};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const ROLE: &str = "HAPTIC_BENCH_ROLE";

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A router listening on `port` (`connect` None), or a client of it.
fn config(connect: Option<u16>, listen: Option<u16>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    let mode = if connect.is_some() {
        "client"
    } else {
        "router"
    };
    c.insert_json5("mode", &format!("\"{mode}\"")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let listen = listen.map_or_else(
        || "[\"tcp/127.0.0.1:0\"]".to_owned(),
        |p| format!("[\"tcp/127.0.0.1:{p}\"]"),
    );
    c.insert_json5("listen/endpoints", &listen).unwrap();
    if let Some(p) = connect {
        c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{p}\"]"))
            .unwrap();
    }
    c
}

/// CPU seconds on a core (every thread's, from the scheduler's
/// nanosecond accounting: /proc ticks are 10 ms, a tenth of the idle node's
/// second) and resident/peak memory of a process.
fn usage(pid: u32) -> (f64, u64, u64) {
    let mut ns = 0u64;
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).unwrap() {
        let path = task.unwrap().path().join("schedstat");
        // A thread that ended meanwhile is gone with its time.
        if let Ok(text) = std::fs::read_to_string(path) {
            ns += text
                .split_whitespace()
                .next()
                .and_then(|v| v.parse::<u64>().ok())
                .unwrap_or(0);
        }
    }
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb = |key: &str| {
        status
            .lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0)
    };
    (ns as f64 * 1e-9, kb("VmRSS:"), kb("VmHWM:"))
}

/// CPU seconds by /proc's 10 ms ticks (user + system; threads that ended
/// count too): a cross-check of [`usage`]'s, which loses a thread's time
/// when it ends.
fn ticks_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap()
        .split_whitespace()
        .collect();
    // Fields after the command: state is 0, utime 11, stime 12.
    (fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap()) / 100.0
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

/// Re-run of this binary as a raw publisher: the same payload size as an
/// emergency event, its stamp set just before each put.
async fn raw_publisher(port: u16, count: usize, size: usize) {
    let session = zenoh::open(config(Some(port), None)).await.unwrap();
    let publisher = session
        .declare_publisher("bench/raw")
        .priority(zenoh::qos::Priority::RealTime)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .await
        .unwrap();
    // Wait until the subscriber is matched, then publish at 50 Hz.
    let matching = publisher.matching_status().await.unwrap();
    if !matching.matching() {
        let listener = publisher.matching_listener().await.unwrap();
        while let Ok(s) = listener.recv_async().await {
            if s.matching() {
                break;
            }
        }
    }
    for _ in 0..count {
        let mut body = format!("{:.9}", now_s()).into_bytes();
        body.resize(size, b' ');
        publisher.put(body).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    session.close().await.unwrap();
}

/// Re-run of this binary as the platform's floor: a bare loop sleeping to
/// 1 kHz deadlines, doing nothing else. Prints its lateness p50 and p99.
fn bare_loop(seconds: u64) {
    let period = Duration::from_millis(1);
    let start = Instant::now();
    let mut late = Vec::new();
    let mut k = 1u32;
    while start.elapsed() < Duration::from_secs(seconds) {
        let next = start + period * k;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        late.push((Instant::now() - next).as_secs_f64());
        k += 1;
    }
    println!(
        "{} {}",
        percentile(&mut late.clone(), 0.5),
        percentile(&mut late, 0.99)
    );
}

/// A `haptic-node run` child process, killed when dropped.
struct Node {
    robot: String,
    ros2: bool,
    child: Child,
}

impl Node {
    fn spawn(robot: &str, port: u16, ros2: bool) -> Node {
        let mut args = vec![
            "run".to_owned(),
            "--robot-id".into(),
            robot.into(),
            "--mode".into(),
            "client".into(),
            "--connect".into(),
            format!("tcp/127.0.0.1:{port}"),
        ];
        if ros2 {
            args.extend(["--set".into(), "ros2.enabled=true".into()]);
        }
        let child = Command::new(env!("CARGO_BIN_EXE_haptic-node"))
            .args(&args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start haptic-node");
        Node {
            robot: robot.to_owned(),
            ros2,
            child,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn cpu_s(&self) -> f64 {
        usage(self.pid()).0
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Waits until `robot` is up and tared.
async fn ready(session: &zenoh::Session, robot: &str) {
    let alive = session
        .liveliness()
        .declare_subscriber(keys::robot_alive(robot))
        .history(true)
        .await
        .unwrap();
    tokio::time::timeout(Duration::from_secs(20), alive.recv_async())
        .await
        .expect("node up")
        .unwrap();
    let states = session
        .declare_subscriber(keys::state(robot))
        .await
        .unwrap();
    loop {
        let s = tokio::time::timeout(Duration::from_secs(20), states.recv_async())
            .await
            .expect("a state")
            .unwrap();
        let st: RobotState = msg::decode(&s.payload().to_bytes()).unwrap();
        if st.tared {
            break;
        }
    }
}

async fn query_state(session: &zenoh::Session, robot: &str) -> RobotState {
    let replies = session.get(keys::state(robot)).await.unwrap();
    let r = tokio::time::timeout(Duration::from_secs(5), replies.recv_async())
        .await
        .expect("a state reply")
        .unwrap();
    msg::decode::<RobotState>(&r.result().unwrap().payload().to_bytes()).unwrap()
}

/// Slaps `robot` once and waits for its emergency; returns the delay from
/// the detecting tick to here, and the event's size. Then resets it.
async fn slap_and_reset(
    session: &zenoh::Session,
    robot: &str,
    emergencies: &zenoh::pubsub::Subscriber<
        zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>,
    >,
    i: usize,
) -> (f64, usize) {
    let slap = VirtualTouch::Slap(haptic_proto::touch::Slap {
        point_m: [0.0, 0.0, 0.107],
        direction: None,
        peak_n: 10.0,
        duration_s: 0.012,
    });
    // No gateway here: the bench commands as one.
    let fence = || msg::Fence {
        source: "bench".into(),
        epoch: 1,
    };
    let touch = msg::encode(&TouchRequest {
        schema: SCHEMA_VERSION,
        fence: fence(),
        touch: slap,
    })
    .unwrap();
    let reset = msg::encode(&ResetRequest {
        schema: SCHEMA_VERSION,
        fence: fence(),
        by: "bench".into(),
        reason: "next slap".into(),
        deadline: None,
    })
    .unwrap();
    session.put(keys::touch(robot), touch).await.unwrap();
    let found = loop {
        let s = tokio::time::timeout(Duration::from_secs(5), emergencies.recv_async())
            .await
            .unwrap_or_else(|_| panic!("{robot}, slap {i}: no emergency within 5 s"))
            .unwrap();
        let received = now_s();
        let bytes = s.payload().to_bytes();
        let e: EmergencyEvent = msg::decode(&bytes).unwrap();
        if e.state == msg::EmergencyState::Raised {
            break (received - e.header.stamp_s, bytes.len());
        }
    };
    // Reset once released (retry while still pressed).
    for attempt in 0.. {
        assert!(
            attempt < 100,
            "{robot}, slap {i}: the reset was never accepted"
        );
        tokio::time::sleep(Duration::from_millis(30)).await;
        let replies = session
            .get(keys::reset(robot))
            .payload(reset.clone())
            .await
            .unwrap();
        let r = tokio::time::timeout(Duration::from_secs(5), replies.recv_async())
            .await
            .expect("a reset reply")
            .unwrap();
        let reply: msg::Reply = msg::decode(&r.result().unwrap().payload().to_bytes()).unwrap();
        if reply.accepted {
            break;
        }
        if attempt > 20 {
            eprintln!("{robot}, slap {i}: reset refused: {:?}", reply.reason);
        }
    }
    found
}

/// One node's figures.
struct Figures {
    idle_share: f64,
    idle_ticks_share: f64,
    busy_share: f64,
    rss_idle_kb: u64,
    peak_kb: u64,
    idle_loop: LoopStats,
    busy_loop: LoopStats,
    delays: Vec<f64>,
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    if let Ok(role) = std::env::var(ROLE) {
        if role == "bare" {
            bare_loop(10);
            return;
        }
        let mut parts = role.split(':');
        let (_, port, count, size) = (parts.next(), parts.next(), parts.next(), parts.next());
        raw_publisher(
            port.unwrap().parse().unwrap(),
            count.unwrap().parse().unwrap(),
            size.unwrap().parse().unwrap(),
        )
        .await;
        return;
    }
    if std::env::args().any(|a| a == "--list") {
        // cargo bench --list: nothing to list in a custom harness.
        return;
    }
    let port = free_port();
    let router = zenoh::open(config(None, Some(port))).await.unwrap();
    let second = std::env::var("HAPTIC_BENCH_ROS2").unwrap_or_default();
    let nodes: Vec<Node> = match second.as_str() {
        "1" => vec![
            Node::spawn("bench", port, false),
            Node::spawn("bench-ros", port, true),
        ],
        // The other way round: the second node has shown to cost a few
        // per cent less than the first here (see `control`).
        "first" => vec![
            Node::spawn("bench-ros", port, true),
            Node::spawn("bench", port, false),
        ],
        // The method's own spread: two identical nodes side by side.
        "control" => vec![
            Node::spawn("bench", port, false),
            Node::spawn("bench-control", port, false),
        ],
        _ => vec![Node::spawn("bench", port, false)],
    };
    let session = zenoh::open(config(Some(port), None)).await.unwrap();
    // Everything the nodes publish is received, as deployed: their own keys
    // by a gateway, their ROS 2 topics by a ROS machine (a key nobody
    // subscribes to is never sent, and would cost less).
    let counter = |key: String| {
        let n = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let m = n.clone();
        let sub = session
            .declare_subscriber(key)
            .callback(move |_| {
                m.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            })
            .into_future();
        async move { (sub.await.unwrap(), n) }
    };
    let (_own_sub, own_samples) = counter(format!("{}/robot/*/**", keys::PREFIX)).await;
    let (_ros_sub, ros_samples) = counter("0/**".into()).await;
    for n in &nodes {
        ready(&session, &n.robot).await;
    }

    // 1. Idle: CPU and memory over 10 s.
    let cpu0: Vec<f64> = nodes.iter().map(Node::cpu_s).collect();
    let ticks0: Vec<f64> = nodes.iter().map(|n| ticks_s(n.pid())).collect();
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs(10)).await;
    let idle: Vec<(f64, u64)> = nodes
        .iter()
        .zip(&cpu0)
        .map(|(n, c0)| {
            let (c1, rss, _) = usage(n.pid());
            ((c1 - c0) / t0.elapsed().as_secs_f64(), rss)
        })
        .collect();
    let idle_ticks: Vec<f64> = nodes
        .iter()
        .zip(&ticks0)
        .map(|(n, c0)| (ticks_s(n.pid()) - c0) / t0.elapsed().as_secs_f64())
        .collect();
    let mut idle_loops = Vec::new();
    for n in &nodes {
        idle_loops.push(query_state(&session, &n.robot).await.loop_stats);
    }

    // 2. Slaps: emergency delay from the detecting tick to this subscriber,
    // each node in turn.
    let mut emergencies = Vec::new();
    for n in &nodes {
        emergencies.push(
            session
                .declare_subscriber(keys::emergency(&n.robot))
                .await
                .unwrap(),
        );
    }
    let cpu_a: Vec<f64> = nodes.iter().map(Node::cpu_s).collect();
    let t_a = Instant::now();
    let mut delays = vec![Vec::new(); nodes.len()];
    let mut size = 0;
    for i in 0..100 {
        // Each node first every other round.
        let order: Vec<usize> = match i % 2 {
            0 => (0..nodes.len()).collect(),
            _ => (0..nodes.len()).rev().collect(),
        };
        for k in order {
            let n = &nodes[k];
            let (d, s) = slap_and_reset(&session, &n.robot, &emergencies[k], i).await;
            delays[k].push(d);
            size = s;
        }
    }
    let nodes_ros2: Vec<bool> = nodes.iter().map(|n| n.ros2).collect();
    let mut figures = Vec::new();
    for (k, n) in nodes.iter().enumerate() {
        let (cpu_b, _, peak) = usage(n.pid());
        figures.push(Figures {
            idle_share: idle[k].0,
            idle_ticks_share: idle_ticks[k],
            busy_share: (cpu_b - cpu_a[k]) / t_a.elapsed().as_secs_f64(),
            rss_idle_kb: idle[k].1,
            peak_kb: peak,
            idle_loop: idle_loops[k],
            busy_loop: query_state(&session, &n.robot).await.loop_stats,
            delays: std::mem::take(&mut delays[k]),
        });
    }

    // 3. Raw Zenoh, same size, from another process, same run.
    let raw_sub = session.declare_subscriber("bench/raw").await.unwrap();
    let mut raw_child = Command::new(std::env::current_exe().unwrap())
        .env(ROLE, format!("raw:{port}:200:{size}"))
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let mut raw = Vec::new();
    while raw.len() < 200 {
        let s = tokio::time::timeout(Duration::from_secs(20), raw_sub.recv_async())
            .await
            .unwrap()
            .unwrap();
        let received = now_s();
        let text = String::from_utf8_lossy(&s.payload().to_bytes())
            .trim()
            .to_owned();
        raw.push(received - text.parse::<f64>().unwrap());
    }
    let _ = raw_child.wait();

    // 4. The platform's floor: a bare 1 kHz sleep loop, same machine, same run.
    let bare = Command::new(std::env::current_exe().unwrap())
        .env(ROLE, "bare")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let bare_pid = bare.id();
    let (bare_cpu0, _, _) = usage(bare_pid);
    let t_bare = Instant::now();
    let (bare_cpu1, _, _) = {
        // Sample the CPU just before it exits.
        tokio::time::sleep(Duration::from_millis(9_800)).await;
        usage(bare_pid)
    };
    let bare_share = (bare_cpu1 - bare_cpu0) / t_bare.elapsed().as_secs_f64();
    let out = bare.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let mut it = text.split_whitespace().map(|v| v.parse::<f64>().unwrap());
    let (bare50, bare99) = (it.next().unwrap(), it.next().unwrap());

    // 5. Detection delay in samples, from the pipeline on the same slap.
    let setup = haptic_core::config::NodeConfig::default()
        .validate()
        .unwrap();
    let scenario = haptic_core::sim::scenario::Scenario::from_toml(
        "[[batch]]\nkind = \"slap\"\ncount = 200\n[sensors]\nnoise_n = 0.02\n",
        "bench",
    )
    .unwrap();
    let sim = scenario.plan(&setup).unwrap();
    let mut pipeline = haptic_core::pipeline::Pipeline::new(setup);
    let mut stops = Vec::new();
    let truth = sim.run(|t, r| {
        if pipeline
            .process(t, r, &haptic_core::pipeline::Motion::at_rest())
            .step
            .command
            .is_some()
        {
            stops.push(t);
        }
    });
    let mut samples: Vec<f64> = truth
        .episodes
        .iter()
        .filter_map(|e| {
            stops
                .iter()
                .find(|&&t| t >= e.t_start)
                .map(|t| ((t - e.t_start) * 1000.0).round())
        })
        .collect();

    session.close().await.unwrap();
    drop(nodes);
    router.close().await.unwrap();
    let ms = |x: f64| x * 1e3;
    let (r50, r99) = (
        percentile(&mut raw.clone(), 0.5),
        percentile(&mut raw, 0.99),
    );
    println!(
        "node at 1 kHz (simulated armor and arm), {} cores; received: {} samples on haptic's keys, {} on ROS 2's",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        own_samples.load(std::sync::atomic::Ordering::Relaxed),
        ros_samples.load(std::sync::atomic::Ordering::Relaxed),
    );
    // One column per node, side by side over the same seconds.
    let heads: Vec<&str> = nodes_ros2
        .iter()
        .enumerate()
        .map(|(k, &r)| match (k, r) {
            (_, true) => "ROS 2 on",
            (k, false) if k == 0 || second != "control" => "ROS 2 off",
            _ => "ROS 2 off (control)",
        })
        .collect();
    println!("| what | {} |", heads.join(" | "));
    println!("|---|{}", "---|".repeat(heads.len()));
    let row = |what: &str, f: &dyn Fn(&Figures) -> String| {
        let cells: Vec<String> = figures.iter().map(f).collect();
        println!("| {what} | {} |", cells.join(" | "));
    };
    row("CPU share of one core, idle (and by /proc ticks)", &|f| {
        format!(
            "{:.2} % ({:.1} %)",
            f.idle_share * 100.0,
            f.idle_ticks_share * 100.0
        )
    });
    row("CPU share of one core, slapped and reset 100 times", &|f| {
        format!("{:.2} %", f.busy_share * 100.0)
    });
    let work = |l: &LoopStats| {
        format!(
            "{:.1} / {:.0} us, {:.2} %",
            l.work_p50_s * 1e6,
            l.work_max_s * 1e6,
            l.work_p50_s * l.rate_hz * 100.0
        )
    };
    row(
        "the loop's own work per tick (wake to sleep), idle: p50 / max, and p50 as a share of one core",
        &|f| work(&f.idle_loop),
    );
    row("the same, slapped", &|f| work(&f.busy_loop));
    row("resident memory idle / peak", &|f| {
        format!(
            "{:.1} MB / {:.1} MB",
            f.rss_idle_kb as f64 / 1024.0,
            f.peak_kb as f64 / 1024.0
        )
    });
    row("loop jitter p50 / p99 / max, idle", &|f| {
        format!(
            "{:.3} / {:.3} / {:.3} ms",
            ms(f.idle_loop.jitter_p50_s),
            ms(f.idle_loop.jitter_p99_s),
            ms(f.idle_loop.jitter_max_s)
        )
    });
    row("loop jitter p50 / p99 / max, busy", &|f| {
        format!(
            "{:.3} / {:.3} / {:.3} ms (overruns {})",
            ms(f.busy_loop.jitter_p50_s),
            ms(f.busy_loop.jitter_p99_s),
            ms(f.busy_loop.jitter_max_s),
            f.busy_loop.overruns
        )
    });
    row(
        &format!(
            "emergency: detecting tick -> remote subscriber via a router, p50 / p99 ({size} B, the last node's)"
        ),
        &|f| {
            let mut d = f.delays.clone();
            format!(
                "{:.3} / {:.3} ms",
                ms(percentile(&mut d, 0.5)),
                ms(percentile(&mut d, 0.99))
            )
        },
    );
    row("ratio to the raw put below, p50 / p99", &|f| {
        let mut d = f.delays.clone();
        format!(
            "{:.2} / {:.2}",
            percentile(&mut d, 0.5) / r50,
            percentile(&mut d, 0.99) / r99
        )
    });
    println!(
        "| raw Zenoh put -> subscriber via the router, same size, p50 / p99 | {:.3} / {:.3} ms |",
        ms(r50),
        ms(r99)
    );
    println!(
        "| a bare 1 kHz sleep loop (the platform's floor): CPU share, lateness p50 / p99 | {:.1} %, {:.3} / {:.3} ms |",
        bare_share * 100.0,
        ms(bare50),
        ms(bare99)
    );
    println!(
        "| slap detection delay, samples p50 / max (200 slaps, 8-20 ms, 5-20 N) | {:.0} / {:.0} |",
        percentile(&mut samples.clone(), 0.5),
        percentile(&mut samples, 1.0)
    );
}
