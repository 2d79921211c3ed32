//! Zenoh over mutual TLS in a provisioned cell (`provision` with `tls/`
//! endpoints), on loopback: its users connect and talk under the ACL; a
//! client with a certificate from another cell's authority, or with none,
//! cannot connect; and the bytes between a client and the router, read by
//! a TCP relay of the test's own in between, carry no key expression
//! (they do in the same cell over TCP, which shows the check can see one).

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

/// The router of the cell provisioned in `dir`, on a free loopback port:
/// the session and its address.
async fn router(dir: &Path, scheme: &str) -> (zenoh::Session, std::net::SocketAddr) {
    let mut c = zenoh::Config::from_file(dir.join("router.json5")).unwrap();
    c.insert_json5(
        "listen/endpoints",
        &json!([format!("{scheme}/127.0.0.1:0")]).to_string(),
    )
    .unwrap();
    let session = zenoh::open(c).await.unwrap();
    let locator = session.info().locators().await[0].to_string();
    let addr = locator
        .split_once('/')
        .unwrap()
        .1
        .parse()
        .unwrap_or_else(|e| panic!("{locator}: {e}"));
    (session, addr)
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
    let (_router, addr) = router(dir.path(), "tls").await;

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
    let (_plain_router, plain_addr) = router(plain.path(), "tcp").await;
    let bytes = talk(plain.path(), "tcp", plain_addr).await;
    assert!(contains(&bytes, b"haptic/v1"), "over TCP the keys show");
}
