//! Gateway fan-out and REST throughput, measured end to end.
//!
//! `cargo bench -p haptic-gateway --bench fanout` runs the gateway
//! in-process (real Zenoh on loopback, real HTTP on loopback), lets 10
//! simulated robots publish command events at 20 Hz each for 5 s, and
//! measures, for 100 Server-Sent-Events clients, the delay from each event's
//! stamp at the robot to its arrival at the client (p50/p99/max). Then it
//! measures REST state queries per second with 8 concurrent clients.
//! Prints a table; the figures are recorded in README.md.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use haptic_gateway::config::GatewayConfig;
use haptic_gateway::runtime::{GatewayOptions, run};
use haptic_proto::msg::{self, CommandEvent, Header};
use haptic_proto::{Command, keys};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const ROBOTS: usize = 10;
const CLIENTS: usize = 100;
const RATE_HZ: u64 = 20;
const SECONDS: u64 = 5;

fn now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

fn zenoh_config(connect: Option<&[String]>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("listen/endpoints", "[\"tcp/127.0.0.1:0\"]")
        .unwrap();
    if let Some(to) = connect {
        c.insert_json5("connect/endpoints", &serde_json::json!(to).to_string())
            .unwrap();
    }
    c
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let dir = std::env::temp_dir().join(format!("haptic-fanout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut config = GatewayConfig::default();
    config.http.listen = "127.0.0.1:0".into();
    config.history.database = dir.join("history.sqlite").display().to_string();
    config.config_store = dir.join("config.json").display().to_string();
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let gw = tokio::spawn(run(
        GatewayOptions {
            config,
            zenoh: zenoh_config(None),
            token: Some("bench".into()),
        },
        Some(ready_tx),
        async {
            let _ = stop_rx.await;
        },
    ));
    let running = ready_rx.await.unwrap();
    let base = format!("http://{}", running.http_addr);

    // The robots: one session, ten liveliness tokens and publishers.
    let robots = zenoh::open(zenoh_config(Some(&running.locators)))
        .await
        .unwrap();
    let mut presence = running.events.subscribe();
    let mut tokens = Vec::new();
    let mut publishers = Vec::new();
    for r in 0..ROBOTS {
        let id = format!("r{r}");
        tokens.push(
            robots
                .liveliness()
                .declare_token(keys::robot_alive(&id))
                .await
                .unwrap(),
        );
        publishers.push((
            id.clone(),
            robots.declare_publisher(keys::command(&id)).await.unwrap(),
        ));
    }
    let mut seen = 0;
    while seen < ROBOTS {
        if presence.recv().await.unwrap().kind == "presence" {
            seen += 1;
        }
    }

    // The clients.
    let http = reqwest::Client::new();
    let expected = ROBOTS * (RATE_HZ * SECONDS) as usize;
    let mut clients = Vec::new();
    for _ in 0..CLIENTS {
        let mut resp = http
            .get(format!("{base}/api/v1/events/stream"))
            .send()
            .await
            .unwrap();
        clients.push(tokio::spawn(async move {
            let mut delays = Vec::with_capacity(expected);
            let mut buf = String::new();
            while delays.len() < expected {
                let chunk = match tokio::time::timeout(Duration::from_secs(20), resp.chunk()).await
                {
                    Ok(Ok(Some(c))) => c,
                    _ => break,
                };
                let received = now_s();
                buf.push_str(&String::from_utf8_lossy(&chunk));
                while let Some(end) = buf.find("\n\n") {
                    let block: String = buf.drain(..end + 2).collect();
                    if let Some(data) = block.lines().find_map(|l| l.strip_prefix("data:")) {
                        let v: serde_json::Value =
                            serde_json::from_str(data.trim()).unwrap_or_default();
                        if let Some(stamp) = v["detail"]["stamp_s"].as_f64() {
                            delays.push(received - stamp);
                        }
                    }
                }
            }
            delays
        }));
    }
    // Every client's stream is open once the broadcast counts it.
    let t0 = Instant::now();
    while running.events.receiver_count() < CLIENTS + 1 && t0.elapsed() < Duration::from_secs(20) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }

    // Publish: every robot at RATE_HZ.
    let start = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(1000 / RATE_HZ));
    for k in 0..RATE_HZ * SECONDS {
        tick.tick().await;
        for (id, p) in &publishers {
            let e = CommandEvent {
                header: Header::new(id, k + 1, now_s()),
                command: Command::FollowLeft,
                cause: None,
                force_n: 2.0,
                force_rate_n_per_s: 10.0,
                direction: Some([-1.0, 0.0, 0.0]),
                speed_mps: Some(0.03),
                start_m: None,
                stroke_length_m: None,
            };
            p.put(msg::encode(&e)).await.unwrap();
        }
    }
    let mut all = Vec::with_capacity(expected * CLIENTS);
    let mut short = 0;
    for c in clients {
        let d = c.await.unwrap();
        short += usize::from(d.len() < expected);
        all.extend(d);
    }
    let publish_s = start.elapsed().as_secs_f64();

    // REST state queries per second, 8 concurrent clients for 3 s.
    let until = Instant::now() + Duration::from_secs(3);
    let mut workers = Vec::new();
    for w in 0..8 {
        let http = http.clone();
        let url = format!("{base}/api/v1/robots/r{}", w % ROBOTS);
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
    let _ = stop_tx.send(());
    let _ = gw.await;
    let _ = std::fs::remove_dir_all(&dir);

    let ms = |x: f64| x * 1e3;
    println!(
        "gateway fan-out: {ROBOTS} robots x {RATE_HZ} Hz for {SECONDS} s ({publish_s:.1} s), {CLIENTS} SSE clients"
    );
    println!("| what | figure |");
    println!("|---|---|");
    println!(
        "| deliveries | {} of {} ({short} clients short) |",
        all.len(),
        expected * CLIENTS
    );
    println!(
        "| robot event -> SSE client, p50 / p99 / max | {:.2} / {:.2} / {:.2} ms |",
        ms(percentile(&mut all, 0.5)),
        ms(percentile(&mut all, 0.99)),
        ms(percentile(&mut all, 1.0))
    );
    println!(
        "| REST state queries, 8 clients | {:.0} /s |",
        queries as f64 / 3.0
    );
}
