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
