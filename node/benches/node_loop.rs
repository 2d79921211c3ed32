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
//! It prints a table; the figures are recorded in README.md. Linux only.
//! With `HAPTIC_BENCH_ROS2=1` the node also publishes its ROS 2 topics
//! (`[ros2]`), which a subscriber here receives (every `0/**` key): the
//! same table, to compare.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use haptic_proto::msg::{self, EmergencyEvent, ResetRequest, RobotState, TouchRequest};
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

/// CPU seconds (user + system) and resident/peak memory of a process.
fn usage(pid: u32) -> (f64, u64, u64) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap()
        .split_whitespace()
        .collect();
    // Fields after the command: state is 0, utime 11, stime 12 (clock ticks).
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb = |key: &str| {
        status
            .lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0)
    };
    (ticks / 100.0, kb("VmRSS:"), kb("VmHWM:"))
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

struct Node {
    child: Child,
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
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
    let robot = "bench";
    let ros2 = std::env::var("HAPTIC_BENCH_ROS2").is_ok_and(|v| v == "1");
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
    let node = Node {
        child: Command::new(env!("CARGO_BIN_EXE_haptic-node"))
            .args(&args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start haptic-node"),
    };
    let pid = node.child.id();
    let session = zenoh::open(config(Some(port), None)).await.unwrap();
    // The ROS 2 samples, received (a topic nobody subscribes to may cost
    // less than one a ROS machine reads).
    let ros_samples = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let _ros_sub = if ros2 {
        let n = ros_samples.clone();
        Some(
            session
                .declare_subscriber("0/**")
                .callback(move |_| {
                    n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                })
                .await
                .unwrap(),
        )
    } else {
        None
    };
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
        let s = states.recv_async().await.unwrap();
        let st: RobotState = msg::decode(&s.payload().to_bytes()).unwrap();
        if st.tared {
            break;
        }
    }
    // A subscriber nobody reads fills up and pushes back on the node.
    drop(states);

    // 1. Idle: CPU and memory over 10 s.
    let (cpu0, _, _) = usage(pid);
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs(10)).await;
    let (cpu1, rss_idle, _) = usage(pid);
    let idle_share = (cpu1 - cpu0) / t0.elapsed().as_secs_f64();
    let query_state = || async {
        let replies = session.get(keys::state(robot)).await.unwrap();
        let r = replies.recv_async().await.unwrap();
        msg::decode::<RobotState>(&r.result().unwrap().payload().to_bytes()).unwrap()
    };
    let idle_loop = query_state().await.loop_stats;

    // 2. Slaps: emergency delay from the detecting tick to this subscriber.
    let emergencies = session
        .declare_subscriber(keys::emergency(robot))
        .await
        .unwrap();
    let touch = |t: VirtualTouch| {
        msg::encode(&TouchRequest {
            schema: SCHEMA_VERSION,
            touch: t,
        })
        .unwrap()
    };
    let slap = VirtualTouch::Slap {
        point_m: [0.0, 0.0, 0.107],
        direction: None,
        peak_n: 10.0,
        duration_s: 0.012,
    };
    let reset = msg::encode(&ResetRequest {
        schema: SCHEMA_VERSION,
        by: "bench".into(),
        reason: "next slap".into(),
        deadline: None,
    })
    .unwrap();
    let (cpu_a, _, _) = usage(pid);
    let t_a = Instant::now();
    let mut delays = Vec::new();
    let mut size = 0;
    for i in 0..100 {
        session
            .put(keys::touch(robot), touch(slap.clone()))
            .await
            .unwrap();
        loop {
            let s = tokio::time::timeout(Duration::from_secs(5), emergencies.recv_async())
                .await
                .unwrap_or_else(|_| panic!("slap {i}: no emergency within 5 s"))
                .unwrap();
            let received = now_s();
            let bytes = s.payload().to_bytes();
            let e: EmergencyEvent = msg::decode(&bytes).unwrap();
            if e.state == msg::EmergencyState::Raised {
                delays.push(received - e.header.stamp_s);
                size = bytes.len();
                break;
            }
        }
        // Reset once released (retry while still pressed).
        for attempt in 0.. {
            assert!(attempt < 100, "slap {i}: the reset was never accepted");
            tokio::time::sleep(Duration::from_millis(30)).await;
            let replies = session
                .get(keys::reset(robot))
                .payload(reset.clone())
                .await
                .unwrap();
            let r = replies.recv_async().await.unwrap();
            let reply: msg::Reply = msg::decode(&r.result().unwrap().payload().to_bytes()).unwrap();
            if reply.accepted {
                break;
            }
            if attempt > 20 {
                eprintln!("slap {i}: reset refused: {:?}", reply.reason);
            }
        }
    }
    let (cpu_b, _, peak) = usage(pid);
    let busy_share = (cpu_b - cpu_a) / t_a.elapsed().as_secs_f64();
    let busy_loop = query_state().await.loop_stats;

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
    drop(node);
    router.close().await.unwrap();
    let ms = |x: f64| x * 1e3;
    let (e50, e99) = (
        percentile(&mut delays.clone(), 0.5),
        percentile(&mut delays, 0.99),
    );
    let (r50, r99) = (
        percentile(&mut raw.clone(), 0.5),
        percentile(&mut raw, 0.99),
    );
    println!(
        "node at 1 kHz (simulated armor and arm), {} cores, ROS 2 topics {}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        if ros2 {
            format!(
                "on ({} ROS samples received)",
                ros_samples.load(std::sync::atomic::Ordering::Relaxed)
            )
        } else {
            "off".to_owned()
        }
    );
    println!("| what | figure |");
    println!("|---|---|");
    println!(
        "| CPU share of one core, idle | {:.1} % |",
        idle_share * 100.0
    );
    println!(
        "| CPU share of one core, slapped and reset 100 times | {:.1} % |",
        busy_share * 100.0
    );
    println!(
        "| a bare 1 kHz sleep loop (the platform's floor): CPU share, lateness p50 / p99 | {:.1} %, {:.3} / {:.3} ms |",
        bare_share * 100.0,
        ms(bare50),
        ms(bare99)
    );
    println!(
        "| the loop's own work per tick (wake to sleep), idle: p50 / max, and p50 as a share of one core | {:.1} / {:.0} us, {:.2} % |",
        idle_loop.work_p50_s * 1e6,
        idle_loop.work_max_s * 1e6,
        idle_loop.work_p50_s * idle_loop.rate_hz * 100.0
    );
    println!(
        "| the same, slapped | {:.1} / {:.0} us, {:.2} % |",
        busy_loop.work_p50_s * 1e6,
        busy_loop.work_max_s * 1e6,
        busy_loop.work_p50_s * busy_loop.rate_hz * 100.0
    );
    println!(
        "| resident memory idle / peak | {:.1} MB / {:.1} MB |",
        rss_idle as f64 / 1024.0,
        peak as f64 / 1024.0
    );
    println!(
        "| loop jitter p50 / p99 / max, idle | {:.3} / {:.3} / {:.3} ms |",
        ms(idle_loop.jitter_p50_s),
        ms(idle_loop.jitter_p99_s),
        ms(idle_loop.jitter_max_s)
    );
    println!(
        "| loop jitter p50 / p99 / max, busy | {:.3} / {:.3} / {:.3} ms (overruns {}) |",
        ms(busy_loop.jitter_p50_s),
        ms(busy_loop.jitter_p99_s),
        ms(busy_loop.jitter_max_s),
        busy_loop.overruns
    );
    println!(
        "| emergency: detecting tick -> remote subscriber via a router, p50 / p99 ({size} B) | {:.3} / {:.3} ms |",
        ms(e50),
        ms(e99)
    );
    println!(
        "| raw Zenoh put -> subscriber via the router, same size, p50 / p99 | {:.3} / {:.3} ms |",
        ms(r50),
        ms(r99)
    );
    println!("| ratio p50 / p99 | {:.2} / {:.2} |", e50 / r50, e99 / r99);
    println!(
        "| slap detection delay, samples p50 / max (200 slaps, 8-20 ms, 5-20 N) | {:.0} / {:.0} |",
        percentile(&mut samples.clone(), 0.5),
        percentile(&mut samples, 1.0)
    );
}
