//! Zenoh over mutual TLS in a provisioned cell (`provision` with `tls/`
//! endpoints), on loopback: its users connect and talk under the ACL; a
//! client with a certificate from another cell's authority, or with none,
//! cannot connect; and the bytes between a client and the router, read by
//! a TCP relay of the test's own in between, carry no key expression
//! (they do in the same cell over TCP, which shows the check can see one).

use crate::support::system::Router;
use haptic_runtime::acl::{Cell, provision, provision_with};
use serde_json::json;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const WAIT: Duration = Duration::from_secs(10);

fn cell() -> Cell {
    Cell {
        gateways: vec!["gw".into()],
        robots: vec!["arm-1".into()],
        workstations: vec!["ws".into()],
        ..Default::default()
    }
}

/// A relay on a free loopback port to `target`, keeping every byte that
/// crosses it, both ways.
async fn tap(target: std::net::SocketAddr) -> (std::net::SocketAddr, Arc<Mutex<Vec<u8>>>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let kept = seen.clone();
    tokio::spawn(async move {
        while let Ok((client, _)) = listener.accept().await {
            let Ok(server) = tokio::net::TcpStream::connect(target).await else {
                continue;
            };
            let (cr, cw) = client.into_split();
            let (sr, sw) = server.into_split();
            tokio::spawn(copy(cr, sw, kept.clone()));
            tokio::spawn(copy(sr, cw, kept.clone()));
        }
    });
    (addr, seen)
}

/// Copies `from` to `to`, keeping what passes.
async fn copy(
    mut from: tokio::net::tcp::OwnedReadHalf,
    mut to: tokio::net::tcp::OwnedWriteHalf,
    kept: Arc<Mutex<Vec<u8>>>,
) {
    let mut buf = vec![0u8; 65536];
    while let Ok(n) = from.read(&mut buf).await {
        if n == 0 || to.write_all(&buf[..n]).await.is_err() {
            break;
        }
        kept.lock().unwrap().extend_from_slice(&buf[..n]);
    }
    let _ = to.shutdown().await;
}

/// The router of the cell provisioned in `dir`, on a free loopback port.
async fn router(dir: &Path, scheme: &str) -> Router {
    Router::open(&dir.join("router.json5"), &format!("{scheme}/127.0.0.1:0")).await
}

/// Where `router` listens.
fn address_of(router: &Router) -> std::net::SocketAddr {
    let locator = &router.endpoint;
    locator
        .split_once('/')
        .unwrap()
        .1
        .parse()
        .unwrap_or_else(|e| panic!("{locator}: {e}"))
}

/// `user`'s session of the cell in `dir`, connecting to `addr` (giving up
/// after 3 s instead of retrying for ever), with `change` made to its
/// configuration.
async fn user(
    dir: &Path,
    name: &str,
    scheme: &str,
    addr: std::net::SocketAddr,
    change: impl FnOnce(&mut zenoh::Config),
) -> zenoh::Result<zenoh::Session> {
    let mut c = zenoh::Config::from_file(dir.join(format!("{name}.json5"))).unwrap();
    c.insert_json5(
        "connect/endpoints",
        &json!([format!("{scheme}/{addr}")]).to_string(),
    )
    .unwrap();
    c.insert_json5("connect/timeout_ms", "3000").unwrap();
    c.insert_json5("connect/exit_on_failure", "true").unwrap();
    change(&mut c);
    zenoh::open(c).await
}

/// A robot's put reaches the workstation through the relay in front of the
/// router: the relay's bytes.
async fn talk(dir: &Path, scheme: &str, addr: std::net::SocketAddr) -> Vec<u8> {
    let (at, seen) = tap(addr).await;
    let ws = user(dir, "ws", scheme, at, |_| {}).await.unwrap();
    let robot = user(dir, "arm-1", scheme, at, |_| {}).await.unwrap();
    let sub = ws.declare_subscriber("haptic/v1/**").await.unwrap();
    let key = "haptic/v1/robot/arm-1/state";
    let got = tokio::time::timeout(WAIT, async {
        loop {
            robot.put(key, "a state").await.unwrap();
            if let Ok(Ok(s)) =
                tokio::time::timeout(Duration::from_millis(200), sub.recv_async()).await
            {
                return s;
            }
        }
    })
    .await
    .unwrap_or_else(|_| panic!("{scheme}: the workstation heard nothing of the robot"));
    assert_eq!(got.key_expr().as_str(), key);
    ws.close().await.unwrap();
    robot.close().await.unwrap();
    seen.lock().unwrap().clone()
}

/// A TLS cell of [`cell`] in `dir`, its router on loopback, certificates
/// valid 30 days.
fn provision_tls(dir: &Path) {
    provision_with(
        dir,
        &cell(),
        &["tls/127.0.0.1:0".into()],
        &["tls/127.0.0.1:7447".into()],
        30,
    )
    .unwrap();
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tls_cell_admits_only_its_users_and_carries_no_plaintext() {
    let dir = tempfile::tempdir().unwrap();
    provision_tls(dir.path());
    let cell_router = router(dir.path(), "tls").await;
    let addr = address_of(&cell_router);

    // Its users talk, and the wire carries no key expression.
    let bytes = talk(dir.path(), "tls", addr).await;
    assert!(bytes.len() > 1000, "{} bytes relayed", bytes.len());
    for plain in [&b"haptic/v1"[..], b"arm-1", b"a state"] {
        assert!(
            !contains(&bytes, plain),
            "{:?} in clear",
            String::from_utf8_lossy(plain)
        );
    }
    eprintln!(
        "over TLS: {} bytes between the users and the router, no key expression, user name or payload in them",
        bytes.len()
    );

    // Another cell's workstation (its authority not this one's) cannot
    // connect, nor this cell's without its certificate.
    let other = tempfile::tempdir().unwrap();
    provision_tls(other.path());
    assert!(
        user(other.path(), "ws", "tls", addr, |_| {}).await.is_err(),
        "a certificate of another authority connected"
    );
    let no_certificate = user(dir.path(), "ws", "tls", addr, |c| {
        c.insert_json5("transport/link/tls/connect_certificate", "null")
            .unwrap();
        c.insert_json5("transport/link/tls/connect_private_key", "null")
            .unwrap();
    })
    .await;
    assert!(
        no_certificate.is_err(),
        "a client without a certificate connected"
    );
    // Its certificate with another user's password: the ACL wants both
    // names, so nothing it puts reaches anyone (the router drops it).
    let pretender = user(dir.path(), "ws", "tls", addr, |c| {
        let users = std::fs::read_to_string(dir.path().join("users.txt")).unwrap();
        let pw = users
            .lines()
            .find_map(|l| l.strip_prefix("arm-1:"))
            .unwrap()
            .to_owned();
        c.insert_json5("transport/auth/usrpwd/user", "\"arm-1\"")
            .unwrap();
        c.insert_json5("transport/auth/usrpwd/password", &json!(pw).to_string())
            .unwrap();
    })
    .await
    .unwrap();
    let ws = user(dir.path(), "ws", "tls", addr, |_| {}).await.unwrap();
    let sub = ws.declare_subscriber("haptic/v1/**").await.unwrap();
    for _ in 0..10 {
        pretender
            .put("haptic/v1/robot/arm-1/state", "forged")
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(
        tokio::time::timeout(Duration::from_millis(500), sub.recv_async())
            .await
            .is_err(),
        "the workstation's certificate with the robot's password spoke for the robot"
    );

    // The same cell over TCP: the relay sees the key expressions, so the
    // check above could have seen them.
    let plain = tempfile::tempdir().unwrap();
    provision(
        plain.path(),
        &cell(),
        &["tcp/127.0.0.1:0".into()],
        &["tcp/127.0.0.1:7447".into()],
    )
    .unwrap();
    let plain_router = router(plain.path(), "tcp").await;
    let bytes = talk(plain.path(), "tcp", address_of(&plain_router)).await;
    assert!(contains(&bytes, b"haptic/v1"), "over TCP the keys show");
}

/// A TLS cell running on loopback (router, robot arm-1, workstations ws and
/// ws-old) changed by `provision --add-robot arm-2` and `--remove ws-old`:
/// only those users' files and the router's change; the router is
/// restarted to load them, and meanwhile arm-1 keeps its stop (a slap
/// scripted on its simulated armor while the router is down latches it).
/// Afterwards arm-1 (the same process: its boot unchanged) and the
/// workstation are back with their old files and passwords, arm-2 comes
/// online, and ws-old, which kept a copy of its files, is refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_added_to_a_running_cell_comes_online_and_the_others_keep_their_files_and_their_stop()
 {
    use crate::support::system::{ZenohWs, node_as};
    use haptic_proto::keys;
    let dir = tempfile::tempdir().unwrap();
    let z = dir.path().join("zenoh");
    let cell = Cell {
        workstations: vec!["ws".into(), "ws-old".into()],
        ..cell()
    };
    provision_with(
        &z,
        &cell,
        &["tls/127.0.0.1:0".into()],
        &["tls/127.0.0.1:7447".into()],
        30,
    )
    .unwrap();
    let mut router = router(&z, "tls").await;
    let at = address_of(&router);
    let scenario = dir.path().join("late-slap.toml");
    std::fs::write(
        &scenario,
        "lead_in_s = 8.0\n\n[[episode]]\nkind = \"slap\"\npoint_m = [0.1, 0.0, 0.05]\npeak_n = 10.0\n",
    )
    .unwrap();
    let file = |user: &str| z.join(format!("{user}.json5")).display().to_string();
    let set = format!("sim.startup_scenario={:?}", scenario.display().to_string());
    let mut arm_1 = node_as("arm-1", &router.endpoint, &file("arm-1"), &["--set", &set]);
    let ws = ZenohWs::open_as(&router.endpoint, &file("ws")).await;
    ws.alive(keys::robot_alive("arm-1")).await;
    let boot = ws.state_until("arm-1", |s| s.tared).await.header.boot;
    // ws-old keeps a copy of its files (as a machine that was retired
    // might); it connects now.
    let kept = tempfile::tempdir().unwrap();
    for f in ["ws-old.json5", "ws-old.pem", "ws-old.key"] {
        std::fs::copy(z.join(f), kept.path().join(f)).unwrap();
    }
    let old_ws = |kept: &Path| {
        let pem = kept.join("ws-old.pem").display().to_string();
        let key = kept.join("ws-old.key").display().to_string();
        move |c: &mut zenoh::Config| {
            c.insert_json5(
                "transport/link/tls/connect_certificate",
                &json!(pem).to_string(),
            )
            .unwrap();
            c.insert_json5(
                "transport/link/tls/connect_private_key",
                &json!(key).to_string(),
            )
            .unwrap();
        }
    };
    user(kept.path(), "ws-old", "tls", at, old_ws(kept.path()))
        .await
        .expect("ws-old connects while it is a user")
        .close()
        .await
        .unwrap();

    // The cell changes: one robot more, one workstation less.
    let files = |dir: &Path| -> std::collections::BTreeMap<String, Vec<u8>> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect()
    };
    let before = files(&z);
    let gateway = crate::support::bin("haptic-gateway");
    let out_dir = z.display().to_string();
    for (change, said) in [
        ("--add-robot", "added    arm-2"),
        ("--remove", "removed  ws-old"),
    ] {
        let name = if change == "--remove" {
            "ws-old"
        } else {
            "arm-2"
        };
        let out = crate::support::procs::run_to_end(
            gateway.clone(),
            vec![
                "provision".into(),
                "--out".into(),
                out_dir.clone(),
                change.into(),
                name.into(),
            ],
        )
        .await;
        let out = String::from_utf8_lossy(&out.stdout);
        assert!(out.contains(said), "{out}");
        assert!(out.contains("restart the cell's routers"), "{out}");
    }
    let after = files(&z);
    let mut changed: Vec<&str> = after
        .keys()
        .chain(before.keys())
        .filter(|f| before.get(*f) != after.get(*f))
        .map(String::as_str)
        .collect();
    changed.sort();
    changed.dedup();
    assert_eq!(
        changed,
        [
            "arm-2.json5",
            "arm-2.key",
            "arm-2.pem",
            "cell.json",
            "router.json5",
            "users.txt",
            "ws-old.json5",
            "ws-old.key",
            "ws-old.pem"
        ]
    );

    // The router restarts on the new files; the slap comes while it is
    // down, and arm-1's own reflex latches the stop.
    router.stop().await;
    let down_s = haptic_runtime::wall_clock_s();
    let line = arm_1
        .wait_line(Duration::from_secs(20), |l| l.contains("emergency stop"))
        .await;
    assert!(line.contains("ForceRate"), "{line}");
    router.restart().await;
    let up_s = haptic_runtime::wall_clock_s();
    let mut arm_2 = node_as("arm-2", &router.endpoint, &file("arm-2"), &[]);
    ws.alive(keys::robot_alive("arm-2")).await;
    ws.state_until("arm-2", |s| s.tared).await;
    let st = ws.state_until("arm-1", |s| s.emergency.is_some()).await;
    assert_eq!(st.header.boot, boot, "arm-1 was not restarted");
    let latched = st.emergency.unwrap();
    assert_eq!(latched.cause, haptic_proto::EmergencyCause::ForceRate);
    assert!(
        latched.since_s > down_s && latched.since_s < up_s,
        "raised at {} while the router was down from {down_s} to {up_s}",
        latched.since_s
    );
    eprintln!(
        "router restarted with arm-2 added and ws-old removed: down {:.2} s; arm-1's slap latched {:.2} s after it went down",
        up_s - down_s,
        latched.since_s - down_s
    );
    // ws-old, with its old password and a certificate of the cell's
    // authority, is no user any more.
    assert!(
        user(kept.path(), "ws-old", "tls", at, old_ws(kept.path()))
            .await
            .is_err(),
        "a removed workstation connected"
    );
    arm_1.kill9();
    arm_2.kill9();
    router.stop().await;
}

/// A provisioned client file of `user` in `z`, written as `name` into
/// `to` with `change` made to it (the file is JSON after its comment line).
fn client_file(
    z: &Path,
    user: &str,
    to: &Path,
    name: &str,
    change: impl FnOnce(&mut serde_json::Value),
) -> std::path::PathBuf {
    let text = std::fs::read_to_string(z.join(format!("{user}.json5"))).unwrap();
    let json: String = text.lines().filter(|l| !l.starts_with("//")).collect();
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    change(&mut v);
    let path = to.join(name);
    std::fs::write(&path, v.to_string()).unwrap();
    path
}

/// The cell across two hosts of the test's own (network namespaces on one
/// network): the router on one, robot arm-1 (the node) and the
/// workstation (the official Python client) on the other. The workstation
/// hears the robot; a client without a certificate, with one of another
/// cell's authority or with an expired one of this cell's cannot connect
/// (and with the expired one the router and the refused node both log
/// why); and every frame
/// on the router's interface (read from a raw socket in its namespace)
/// carries no key expression or user name.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tls_cell_across_two_hosts_admits_only_its_certificates_and_its_link_carries_no_plaintext()
 {
    use crate::support::netns::Net;
    use crate::support::procs::Proc;
    let dir = tempfile::tempdir().unwrap();
    let z = dir.path().join("zenoh");
    let mut net = Net::new(&["lan"]);
    for h in ["router", "robot"] {
        net.host(h);
    }
    net.join("router", "lan", "10.77.3.1/24");
    net.join("robot", "lan", "10.77.3.2/24");
    provision_with(
        &z,
        &cell(),
        &["tls/0.0.0.0:7447".into()],
        &["tls/10.77.3.1:7447".into()],
        30,
    )
    .unwrap();
    let python = crate::support::python();
    let script = crate::support::root().join("tests/python/tls_hosts.py");
    let py = |host: &str, args: &[&str]| {
        let mut c = net.command(host, &python);
        c.arg(&script).args(args);
        c
    };
    let wire = dir.path().join("wire.bin");
    let mut capture = Proc::spawn_command(
        "capture",
        &mut py("router", &["capture", "lan", &wire.display().to_string()]),
        true,
    );
    capture.wait_line(WAIT, |l| l == "capturing").await;
    let mut c = net.command("router", &crate::support::bin("haptic-gateway"));
    c.arg("--zenoh-config")
        .arg(z.join("router.json5"))
        .arg("router");
    let mut router = Proc::spawn_command("router", &mut c, false);
    router
        .wait_line(WAIT, |l| l.starts_with("Zenoh router"))
        .await;
    let mut c = net.command("robot", &crate::support::bin("haptic-node"));
    c.args(["run", "--robot-id", "arm-1", "--zenoh-config"])
        .arg(z.join("arm-1.json5"));
    let mut robot = Proc::spawn_command("arm-1", &mut c, false);

    // The workstation hears the robot.
    let ws = z.join("ws.json5").display().to_string();
    let key = "haptic/v1/robot/arm-1/state";
    let mut listen = Proc::spawn_command("ws", &mut py("robot", &["listen", &ws, key]), false);
    listen
        .wait_line(Duration::from_secs(30), |l| l.starts_with("heard"))
        .await;

    // Refused: no certificate; another cell's authority; an expired one.
    let other = tempfile::tempdir().unwrap();
    provision_tls(other.path());
    let cases = dir.path().join("cases");
    std::fs::create_dir_all(&cases).unwrap();
    let ca = haptic_runtime::acl::tls::Authority::load(
        &std::fs::read_to_string(z.join("ca.pem")).unwrap(),
        &std::fs::read_to_string(z.join("ca.key")).unwrap(),
        "ca.key",
    )
    .unwrap();
    let day = Duration::from_secs(86_400);
    let now = std::time::SystemTime::now();
    let expired = ca
        .issue_valid("arm-1", &[], now - 30 * day, now - day)
        .unwrap();
    let (pem, keyfile) = (cases.join("expired.pem"), cases.join("expired.key"));
    std::fs::write(&pem, &expired.certificate_pem).unwrap();
    std::fs::write(&keyfile, &expired.key_pem).unwrap();
    let refused = [
        (
            "no certificate",
            client_file(&z, "ws", &cases, "none.json5", |v| {
                let tls = v["transport"]["link"]["tls"].as_object_mut().unwrap();
                tls.remove("connect_certificate");
                tls.remove("connect_private_key");
            }),
        ),
        (
            "another cell's authority",
            client_file(other.path(), "ws", &cases, "other.json5", |v| {
                v["connect"]["endpoints"] = json!(["tls/10.77.3.1:7447"]);
            }),
        ),
    ];
    for (case, file) in &refused {
        let mut p = Proc::spawn_command(
            case,
            &mut py("robot", &["connect", &file.display().to_string()]),
            false,
        );
        let line = p
            .wait_line(Duration::from_secs(20), |l| l.starts_with('{'))
            .await;
        let said: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(said["connected"], false, "{case}: {line}\n{}", p.tail());
        eprintln!("{case}: refused ({})", said["error"]);
    }
    // A node with an expired certificate of this cell's: refused, and both
    // sides say why (the router through Zenoh, the node by itself, since
    // Zenoh's client side logs only a timeout).
    let file = client_file(&z, "arm-1", &cases, "expired.json5", |v| {
        let tls = &mut v["transport"]["link"]["tls"];
        tls["connect_certificate"] = json!(pem.display().to_string());
        tls["connect_private_key"] = json!(keyfile.display().to_string());
    });
    let mut c = net.command("robot", &crate::support::bin("haptic-node"));
    c.args(["run", "--robot-id", "arm-1", "--zenoh-config"])
        .arg(&file);
    let mut stale = Proc::spawn_command("arm-1 (expired)", &mut c, false);
    let node_says = stale
        .wait_line(WAIT, |l| l.contains("TLS certificate"))
        .await;
    assert!(
        node_says.contains("expired 1.0 days ago") && node_says.contains("renew-certificate"),
        "{node_says}"
    );
    let router_says = router
        .wait_line(WAIT, |l| l.contains("certificate expired"))
        .await;
    eprintln!(
        "an expired certificate: the node says {node_says:?}\nthe router says {router_says:?}"
    );
    stale.kill9();
    // The running robot was never disturbed.
    let mut listen = Proc::spawn_command("ws", &mut py("robot", &["listen", &ws, key]), false);
    listen
        .wait_line(Duration::from_secs(30), |l| l.starts_with("heard"))
        .await;

    capture.send_line("stop");
    capture.wait_line(WAIT, |l| l.starts_with("kept")).await;
    let bytes = std::fs::read(&wire).unwrap();
    assert!(bytes.len() > 5000, "{} bytes captured", bytes.len());
    // They are the hosts' packets: the robot host's address is in them.
    assert!(
        contains(&bytes, &[10, 77, 3, 2]),
        "no packet of the robot host"
    );
    for plain in [&b"haptic/v1"[..], b"arm-1", b"usrpwd"] {
        assert!(
            !contains(&bytes, plain),
            "{:?} in clear on the wire",
            String::from_utf8_lossy(plain)
        );
    }
    eprintln!(
        "{} bytes on the router's interface, no key expression or user name in them",
        bytes.len()
    );
    robot.kill9();
    router.kill9();
    drop(net);
}

/// Steady traffic both ways over one TLS link each (the gateway puts goals
/// on the robot while the robot publishes states to it): every message
/// arrives and neither link closes (the robot's liveliness token never
/// goes). Zenoh 1.10.2's TLS link read and wrote one stream at once
/// (eclipse-zenoh/zenoh#2557) and closed such links within seconds; the
/// workspace builds a patched copy (`vendor/zenoh-link-tls`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_links_carry_traffic_both_ways_without_closing() {
    use zenoh::Wait;
    use zenoh::qos::CongestionControl;
    use zenoh::sample::SampleKind;
    // At 1 kHz each way, as a robot's wrench and a gateway's commands
    // might (well below what the links carry: no congestion).
    const N: usize = 3_000;
    let dir = tempfile::tempdir().unwrap();
    provision_tls(dir.path());
    let cell_router = router(dir.path(), "tls").await;
    let at = address_of(&cell_router);
    let gw = user(dir.path(), "gw", "tls", at, |_| {}).await.unwrap();
    let robot = user(dir.path(), "arm-1", "tls", at, |_| {}).await.unwrap();
    let (goal, state) = ("haptic/v1/robot/arm-1/goal", "haptic/v1/robot/arm-1/state");
    let _token = robot
        .liveliness()
        .declare_token("haptic/v1/robot/arm-1/alive")
        .await
        .unwrap();
    let alive = gw
        .liveliness()
        .declare_subscriber("haptic/v1/robot/arm-1/alive")
        .history(true)
        .await
        .unwrap();
    let first = tokio::time::timeout(WAIT, alive.recv_async())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(first.kind(), SampleKind::Put);
    // Counted in the subscribers' callbacks (never blocking Zenoh's
    // receiving tasks), sent from blocking threads (a put blocked by
    // congestion blocks its thread, not the test's scheduler).
    let counter = |s: &zenoh::Session, key: &'static str| {
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<()>();
        let sub = s
            .declare_subscriber(key)
            .callback(move |_| {
                let _ = tx.send(());
            })
            .wait()
            .unwrap();
        let counted = tokio::spawn(async move {
            let mut n = 0;
            while n < N {
                match tokio::time::timeout(Duration::from_secs(20), rx.recv()).await {
                    Ok(Some(())) => n += 1,
                    _ => break,
                }
            }
            n
        });
        (sub, counted)
    };
    let (_goals, got_goals) = counter(&robot, goal);
    let (_states, got_states) = counter(&gw, state);
    // Both subscriptions known to the router before anything is sent.
    let publisher = |s: &zenoh::Session, key: &'static str| {
        s.declare_publisher(key)
            .congestion_control(CongestionControl::Block)
            .wait()
            .unwrap()
    };
    let (to_robot, to_gw) = (publisher(&gw, goal), publisher(&robot, state));
    tokio::time::timeout(WAIT, async {
        while !(to_robot.matching_status().await.unwrap().matching()
            && to_gw.matching_status().await.unwrap().matching())
        {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .expect("the subscriptions reached the router");
    let t = std::time::Instant::now();
    let send = |p: zenoh::pubsub::Publisher<'static>| {
        tokio::task::spawn_blocking(move || {
            for _ in 0..N {
                p.put(vec![0x5au8; 512]).wait().unwrap();
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    let (a, b) = (send(to_robot), send(to_gw));
    tokio::time::timeout(Duration::from_secs(60), async {
        a.await.unwrap();
        b.await.unwrap();
    })
    .await
    .expect("the puts were sent");
    let (g, s) = (got_goals.await.unwrap(), got_states.await.unwrap());
    eprintln!(
        "over TLS, {N} messages of 512 bytes each way at 1 kHz at once: {g} goals and {s} states arrived in {:?}",
        t.elapsed()
    );
    assert_eq!((g, s), (N, N), "messages lost: a link closed");
    assert!(
        alive.try_recv().unwrap().is_none(),
        "the robot's token went: its link closed"
    );
}
