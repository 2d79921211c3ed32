//! Gateway fan-out and REST throughput, measured end to end.
//!
//! `cargo bench -p haptic-gateway --bench fanout` runs, in this process, a
//! Zenoh router on loopback (as deployed), the gateway as its client (real
//! HTTP on loopback), simulated robots as clients (each with its liveliness
//! token, streaming contact events at a fixed rate and a command event once
//! a second), Server-Sent-Events clients on the gateway's event stream, and
//! Zenoh workstation sessions subscribed to every robot's commands. For each
//! configuration it measures the delay from a command's stamp at the robot
//! to its arrival at every SSE client (through the gateway: decode, book,
//! SQLite, broadcast) and at every Zenoh subscriber (through the router),
//! p50/p99/max, and how many arrived; then REST state queries per second.
//! The SSE clients run in a second process (this binary, re-run), each a
//! bare HTTP/1.1 connection that finds the stamp of command events; the
//! Zenoh workstations are sessions in this one; all share the same two
//! cores. Right after, the same clients measure a bare TCP server sending
//! the same frames at the same rate (the fan-out's floor on this machine,
//! see `floor`). Prints one table.
//!
//! `FANOUT_ONLY=<robots>x<sse>x<zenoh>` runs one configuration.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use haptic_gateway::config::GatewayConfig;
use haptic_gateway::runtime::{GatewayOptions, run};
use haptic_proto::events::EventKind;
use haptic_proto::msg::{self, CommandEvent, ContactEvent, ContactInfo, Header, Recognized};
use haptic_proto::{Command, ContactPhase, keys};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const CONTACT_HZ: u64 = 100;
const SECONDS: u64 = 5;

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

fn zenoh_config(mode: &str, listen: Option<&str>, connect: Option<&str>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", &format!("\"{mode}\"")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    if let Some(l) = listen {
        c.insert_json5("listen/endpoints", &format!("[\"{l}\"]"))
            .unwrap();
    }
    if let Some(to) = connect {
        c.insert_json5("connect/endpoints", &format!("[\"{to}\"]"))
            .unwrap();
    }
    c
}

#[derive(Debug, Clone, Copy)]
struct Setup {
    robots: usize,
    sse: usize,
    zenoh: usize,
}

type Summary = (usize, usize, f64, f64, f64);

struct Figures {
    sse: Summary,
    /// The same fan-out from a bare TCP server (see `floor`).
    floor: Summary,
    zenoh: Summary,
    rest_qps: f64,
}

fn summary(mut d: Vec<f64>, expected: usize) -> Summary {
    let n = d.len();
    (
        n,
        expected,
        percentile(&mut d, 0.5) * 1e3,
        percentile(&mut d, 0.99) * 1e3,
        percentile(&mut d, 1.0) * 1e3,
    )
}

fn contact(robot: &str, seq: u64) -> ContactEvent {
    ContactEvent {
        header: Header::new(robot, seq, now_s()),
        contact: ContactInfo {
            phase: ContactPhase::Update,
            position_m: Some([0.1, -0.0076, 0.0467]),
            sigma_m: Some([0.0, 0.0066, 0.0068]),
            force_n: [-3.1, 0.03, 0.02],
            force_norm_n: 3.1,
            face: Some("right".into()),
            flags: Vec::new(),
            follow_speed_mps: Some(0.05),
        },
    }
}

fn command(robot: &str, seq: u64) -> CommandEvent {
    CommandEvent {
        header: Header::new(robot, seq, now_s()),
        recognized: Recognized {
            command: Command::MoveLeft,
            cause: None,
            force_norm_n: 2.0,
            force_rate_n_per_s: 10.0,
            direction: None,
            speed_mps: None,
            start_m: None,
            stroke_length_m: Some(0.05),
            gesture: None,
            area_margin_m: None,
            area_margin_sigma_m: None,
        },
    }
}

async fn measure(s: Setup) -> Figures {
    let dir =
        std::env::temp_dir().join(format!("haptic-fanout-{}-{}", std::process::id(), s.robots));
    std::fs::create_dir_all(&dir).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let router = zenoh::open(zenoh_config("router", Some(&ep), None))
        .await
        .unwrap();
    let mut config = GatewayConfig::default();
    config.http.listen = "127.0.0.1:0".into();
    config.history.database = dir.join("history.sqlite").display().to_string();
    config.config_store = dir.join("config.json").display().to_string();
    // Every SSE client comes from 127.0.0.1: the bench raises the stream
    // caps above its own clients (a deployment's are 512, 32 per address).
    config.http.max_streams = 2048;
    config.http.max_streams_per_client = 2048;
    config.http.max_connections = 4096;
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let gw = tokio::spawn(run(
        GatewayOptions {
            config,
            zenoh: zenoh_config("client", None, Some(&ep)),
            token: Some("bench".into()),
        },
        Some(ready_tx),
        async {
            let _ = stop_rx.await;
        },
    ));
    let running = ready_rx.await.unwrap();
    let base = format!("http://{}", running.http_addr);

    // The robots: one client session, a token and two publishers each.
    let robots = zenoh::open(zenoh_config("client", None, Some(&ep)))
        .await
        .unwrap();
    let mut presence = running.events.subscribe();
    let mut tokens = Vec::new();
    let mut publishers = Vec::new();
    for r in 0..s.robots {
        let id = format!("r{r}");
        tokens.push(
            robots
                .liveliness()
                .declare_token(keys::robot_alive(&id))
                .await
                .unwrap(),
        );
        let contacts = robots
            .declare_publisher(keys::contact(&id))
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .await
            .unwrap();
        let commands = robots
            .declare_publisher(keys::command(&id))
            .priority(zenoh::qos::Priority::InteractiveHigh)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
            .unwrap();
        publishers.push((id, contacts, commands));
    }
    let mut seen = 0;
    while seen < s.robots {
        if presence.recv().await.unwrap().kind() == EventKind::Presence {
            seen += 1;
        }
    }
    let expected = s.robots * SECONDS as usize;

    // Zenoh workstations: one client session each, subscribed to commands.
    let zdelays = Arc::new(Mutex::new(Vec::with_capacity(expected * s.zenoh)));
    let mut workstations = Vec::new();
    for _ in 0..s.zenoh {
        let ws = zenoh::open(zenoh_config("client", None, Some(&ep)))
            .await
            .unwrap();
        let d = zdelays.clone();
        let sub = ws
            .declare_subscriber(keys::Leaf::Command.of_all())
            .callback(move |sample| {
                let received = now_s();
                if let Ok(c) = msg::decode::<CommandEvent>(&sample.payload().to_bytes()) {
                    d.lock().unwrap().push(received - c.header.stamp_s);
                }
            })
            .await
            .unwrap();
        workstations.push((ws, sub));
    }

    let http = reqwest::Client::new();
    let clients = spawn_clients(running.http_addr, s.sse, expected);
    let t0 = Instant::now();
    while running.sse.receiver_count() < s.sse && t0.elapsed() < Duration::from_secs(30) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // Let the subscriptions reach the router before publishing.
    for (ws, _) in &workstations {
        let _ = ws.info().zid().await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    zdelays.lock().unwrap().clear();

    // Publish: contacts at CONTACT_HZ from every robot; each robot's command
    // once a second, the robots spread over the second.
    let mut tick = tokio::time::interval(Duration::from_millis(1000 / CONTACT_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    for k in 0..CONTACT_HZ * SECONDS {
        tick.tick().await;
        for (r, (id, contacts, commands)) in publishers.iter().enumerate() {
            contacts
                .put(msg::encode(&contact(id, k + 1)).unwrap())
                .await
                .unwrap();
            if turn(k, r, s.robots) {
                let e = command(id, k / CONTACT_HZ + 1);
                commands.put(msg::encode(&e).unwrap()).await.unwrap();
            }
        }
    }
    let all = delays(clients).await;
    let zall = std::mem::take(&mut *zdelays.lock().unwrap());

    // REST state queries per second, 8 concurrent clients for 2 s.
    let until = Instant::now() + Duration::from_secs(2);
    let mut workers = Vec::new();
    for w in 0..8 {
        let http = http.clone();
        let url = format!("{base}/api/v1/robots/r{}", w % s.robots);
        workers.push(tokio::spawn(async move {
            let mut n = 0u64;
            while Instant::now() < until {
                let r = http.get(&url).send().await.unwrap();
                assert!(r.status().is_success());
                let _ = r.bytes().await.unwrap();
                n += 1;
            }
            n
        }));
    }
    let mut queries = 0;
    for w in workers {
        queries += w.await.unwrap();
    }
    drop(tokens);
    for (ws, sub) in workstations {
        drop(sub);
        ws.close().await.unwrap();
    }
    robots.close().await.unwrap();
    let _ = stop_tx.send(());
    let _ = gw.await;
    router.close().await.unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    Figures {
        sse: summary(all, expected * s.sse),
        floor: floor(s).await,
        zenoh: summary(zall, expected * s.zenoh),
        rest_qps: queries as f64 / 2.0,
    }
}

/// Whether robot `r` of `robots` publishes its command at tick `k`: once a
/// second each, the robots spread over the second.
fn turn(k: u64, r: usize, robots: usize) -> bool {
    (k as usize + r * CONTACT_HZ as usize / robots).is_multiple_of(CONTACT_HZ as usize)
}

/// The SSE clients, in another process (this binary, re-run), so that
/// their work is not the gateway's process's.
fn spawn_clients(addr: std::net::SocketAddr, n: usize, expected: usize) -> std::process::Child {
    std::process::Command::new(std::env::current_exe().unwrap())
        .env(ROLE, format!("{addr} {n} {expected}"))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Every delay the clients measured, when they are done.
async fn delays(clients: std::process::Child) -> Vec<f64> {
    let out = tokio::task::spawn_blocking(move || clients.wait_with_output().unwrap())
        .await
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .filter_map(|v| v.parse().ok())
        .collect()
}

/// The floor of the SSE fan-out on this machine, measured right after the
/// gateway: the same number of commands a second, each as a frame of the
/// gateway's size, to the same clients (the same child process), from a
/// bare TCP server in this process -- one task per connection fed by a
/// broadcast channel and one write per frame, as in the gateway, but no
/// HTTP, no Zenoh, no SQLite, no robots streaming contacts.
async fn floor(s: Setup) -> Summary {
    use haptic_gateway::runtime::sse::Frame;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, _) = tokio::sync::broadcast::channel::<Frame>(4096);
    let subscribed = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let server = tokio::spawn({
        let tx = tx.clone();
        let subscribed = subscribed.clone();
        async move {
            loop {
                let (mut conn, _) = listener.accept().await.unwrap();
                let mut rx = tx.subscribe();
                subscribed.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                tokio::spawn(async move {
                    let mut request = Vec::new();
                    while !request.ends_with(b"\r\n\r\n") {
                        if conn.read_buf(&mut request).await.unwrap_or(0) == 0 {
                            return;
                        }
                    }
                    let head = b"HTTP/1.1 200 OK\r\ncontent-type: text/event-stream\r\n\r\n";
                    if conn.write_all(head).await.is_err() {
                        return;
                    }
                    while let Ok(f) = rx.recv().await {
                        if conn.write_all(&f.bytes).await.is_err() {
                            return;
                        }
                    }
                });
            }
        }
    });
    let expected = s.robots * SECONDS as usize;
    let clients = spawn_clients(addr, s.sse, expected);
    let t0 = Instant::now();
    while subscribed.load(std::sync::atomic::Ordering::SeqCst) < s.sse
        && t0.elapsed() < Duration::from_secs(30)
    {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut tick = tokio::time::interval(Duration::from_millis(1000 / CONTACT_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut id = 0;
    for k in 0..CONTACT_HZ * SECONDS {
        tick.tick().await;
        for r in 0..s.robots {
            if turn(k, r, s.robots) {
                id += 1;
                let robot = format!("r{r}");
                let detail = command(&robot, k / CONTACT_HZ + 1);
                let json = serde_json::json!({
                    "id": id, "robot": robot, "kind": "command", "t_s": now_s(), "detail": detail,
                });
                let _ = tx.send(Frame::new(
                    Some(id),
                    Some(&robot),
                    "command",
                    &json.to_string(),
                ));
            }
        }
    }
    let all = delays(clients).await;
    server.abort();
    summary(all, expected * s.sse)
}

/// `SSE clients` re-run: `<host:port> <clients> <events each>`; prints every
/// delay, in seconds, one per line.
const ROLE: &str = "HAPTIC_FANOUT_CLIENTS";

/// `n` clients on the event stream, each until it has `expected` commands;
/// every delay from a command's stamp to its arrival. Each client is a bare
/// HTTP/1.1 connection that looks only for the stamp of command events, so
/// that the clients' own cost stays small beside the gateway's.
async fn sse_clients(addr: &str, n: usize, expected: usize) -> Vec<f64> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut clients = Vec::new();
    for _ in 0..n {
        let mut conn = tokio::net::TcpStream::connect(addr).await.unwrap();
        conn.write_all(
            format!("GET /api/v1/events/stream HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\r\n")
                .as_bytes(),
        )
        .await
        .unwrap();
        clients.push(tokio::spawn(async move {
            let mut delays = Vec::with_capacity(expected);
            let mut buf = Vec::with_capacity(1 << 16);
            let mut from = 0;
            while delays.len() < expected {
                let read = tokio::time::timeout(Duration::from_secs(10), conn.read_buf(&mut buf));
                match read.await {
                    Ok(Ok(got)) if got > 0 => {}
                    _ => break,
                }
                let received = now_s();
                // Whole messages only; a chunk-size line of the transfer
                // encoding falls between two of them.
                while let Some(end) = find(&buf[from..], b"\n\n") {
                    let message = &buf[from..from + end];
                    from += end + 2;
                    if find(message, b"event: command\n").is_none() {
                        continue;
                    }
                    if let Some(stamp) = stamp(message) {
                        delays.push(received - stamp);
                    }
                }
                buf.drain(..from);
                from = 0;
            }
            delays
        }));
    }
    let mut all = Vec::with_capacity(n * expected);
    for c in clients {
        all.extend(c.await.unwrap());
    }
    all
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// The `"stamp_s":` number of a message.
fn stamp(message: &[u8]) -> Option<f64> {
    const KEY: &[u8] = b"\"stamp_s\":";
    let at = find(message, KEY)? + KEY.len();
    let rest = &message[at..];
    let len = rest
        .iter()
        .position(|c| !(c.is_ascii_digit() || b".-+eE".contains(c)))
        .unwrap_or(rest.len());
    std::str::from_utf8(&rest[..len]).ok()?.parse().ok()
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    if let Ok(role) = std::env::var(ROLE) {
        let mut it = role.split_whitespace();
        let addr = it.next().unwrap().to_owned();
        let n: usize = it.next().unwrap().parse().unwrap();
        let expected: usize = it.next().unwrap().parse().unwrap();
        let delays = sse_clients(&addr, n, expected).await;
        let mut out = String::with_capacity(delays.len() * 12);
        for d in delays {
            out.push_str(&format!("{d}\n"));
        }
        std::io::Write::write_all(&mut std::io::stdout(), out.as_bytes()).unwrap();
        return;
    }
    let mut setups = vec![
        Setup {
            robots: 10,
            sse: 10,
            zenoh: 10,
        },
        Setup {
            robots: 100,
            sse: 10,
            zenoh: 10,
        },
        Setup {
            robots: 10,
            sse: 1000,
            zenoh: 100,
        },
        Setup {
            robots: 100,
            sse: 100,
            zenoh: 100,
        },
        Setup {
            robots: 100,
            sse: 1000,
            zenoh: 100,
        },
    ];
    if let Ok(only) = std::env::var("FANOUT_ONLY") {
        let n: Vec<usize> = only.split('x').map(|v| v.parse().unwrap()).collect();
        setups = vec![Setup {
            robots: n[0],
            sse: n[1],
            zenoh: n[2],
        }];
    }
    println!(
        "gateway fan-out: robots stream contacts at {CONTACT_HZ} Hz and a command each second for {SECONDS} s; {} cores",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!(
        "| robots | SSE clients | Zenoh subscribers | command -> SSE p50 / p99 / max (delivered) | bare TCP fan-out floor p50 / p99 / max | command -> Zenoh p50 / p99 / max (delivered) | REST q/s |"
    );
    println!("|---|---|---|---|---|---|---|");
    for s in setups {
        let f = measure(s).await;
        println!(
            "| {} | {} | {} | {:.2} / {:.2} / {:.2} ms ({} of {}) | {:.2} / {:.2} / {:.2} ms | {:.2} / {:.2} / {:.2} ms ({} of {}) | {:.0} |",
            s.robots,
            s.sse,
            s.zenoh,
            f.sse.2,
            f.sse.3,
            f.sse.4,
            f.sse.0,
            f.sse.1,
            f.floor.2,
            f.floor.3,
            f.floor.4,
            f.zenoh.2,
            f.zenoh.3,
            f.zenoh.4,
            f.zenoh.0,
            f.zenoh.1,
            f.rest_qps
        );
    }
}
