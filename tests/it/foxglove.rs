//! The gateway's live Foxglove view, read by a plain WebSocket client
//! speaking `foxglove.sdk.v1` (no SDK on this side): the channels of a
//! simulated robot, the scene on subscribing, then a stroke and a slap as
//! JSON, log lines and scene updates. The JSON messages are checked against
//! the schemas their channels advertise by an independent validator
//! (Python's `jsonschema_rs`).

use crate::support::gateway::{Gateway, event};
use crate::support::node::{Harness, slap};
use foxglove::messages::{Log, SceneUpdate};
use futures_util::{SinkExt, StreamExt};
use haptic_proto::events::EventKind;
use haptic_proto::touch::VirtualTouch;
use prost::Message as _;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::time::Duration;
use tokio::time::timeout;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

const WAIT: Duration = Duration::from_secs(10);
const TOPICS: [&str; 7] = [
    "wrench",
    "contact",
    "command",
    "emergency",
    "log",
    "scene",
    "transform",
];

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// One message received on a subscription.
#[derive(Debug)]
struct Received {
    topic: &'static str,
    log_time_ns: u64,
    payload: Vec<u8>,
}

impl Received {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.payload).unwrap()
    }
}

/// The next binary message, by its subscription id (text messages, such as
/// new advertisements, are skipped).
async fn next<S>(
    ws: &mut tokio_tungstenite::WebSocketStream<S>,
    subs: &HashMap<u32, &'static str>,
) -> Received
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    loop {
        let m = timeout(WAIT, ws.next())
            .await
            .expect("a message from the Foxglove server")
            .unwrap()
            .unwrap();
        if let Message::Binary(b) = m {
            assert_eq!(b[0], 0x01, "message data opcode");
            let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
            let log_time_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
            return Received {
                topic: subs[&sub],
                log_time_ns,
                payload: b[13..].to_vec(),
            };
        }
    }
}

/// Collects messages until `done` says the last one completes the set,
/// within [`WAIT`] (the other topics keep streaming meanwhile, so each
/// message's own timeout alone would never end the wait).
async fn until(
    ws: &mut Ws,
    subs: &HashMap<u32, &'static str>,
    seen: &mut Vec<Received>,
    done: impl Fn(&Received) -> bool,
) {
    let deadline = tokio::time::Instant::now() + WAIT;
    loop {
        let r = tokio::time::timeout_at(deadline, next(ws, subs))
            .await
            .unwrap_or_else(|_| {
                let mut topics = std::collections::BTreeMap::<&str, usize>::new();
                for r in seen.iter() {
                    *topics.entry(r.topic).or_default() += 1;
                }
                panic!(
                    "the awaited message did not come within {WAIT:?}; seen meanwhile: {topics:?}"
                )
            });
        let stop = done(&r);
        seen.push(r);
        if stop {
            return;
        }
    }
}

/// A gateway serving the Foxglove view on a free loopback port (its
/// configuration changed by `edit` too), with robot `arm-a` seen online.
async fn viewed_cell(
    dir: &std::path::Path,
    edit: impl FnOnce(&mut haptic_gateway::config::GatewayConfig),
) -> (Gateway, Harness) {
    let gw = Gateway::start_with(dir, |c| {
        c.foxglove.listen = Some("127.0.0.1:0".into());
        edit(c);
    })
    .await;
    let mut events = gw.running.events.subscribe();
    let h = Harness::launch("arm-a", |_| {}, None, gw.running.locators.clone()).await;
    event(&mut events, |e| {
        e.kind() == EventKind::Presence && e.robot == "arm-a"
    })
    .await;
    (gw, h)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn foxglove_shows_a_stroke_and_a_slap_on_a_simulated_robot() {
    let dir = tempfile::tempdir().unwrap();
    let (gw, h) = viewed_cell(dir.path(), |_| {}).await;
    let addr = gw
        .running
        .foxglove_addr
        .expect("the Foxglove view is served");

    // The legacy subprotocol is refused; the SDK's is accepted.
    let request = |protocol: &str| {
        let mut r = format!("ws://{addr}").into_client_request().unwrap();
        r.headers_mut()
            .insert("Sec-WebSocket-Protocol", protocol.parse().unwrap());
        r
    };
    let legacy = timeout(
        WAIT,
        tokio_tungstenite::connect_async(request("foxglove.websocket.v1")),
    )
    .await
    .unwrap();
    assert!(legacy.is_err(), "the legacy subprotocol was accepted");
    let (mut ws, response) = timeout(
        WAIT,
        tokio_tungstenite::connect_async(request("foxglove.sdk.v1")),
    )
    .await
    .unwrap()
    .unwrap();
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1"
    );

    // serverInfo, then the advertisements: arm-a's channels (it was online
    // before this client came).
    let mut channels: HashMap<String, Value> = HashMap::new();
    let mut server_info = None;
    while !TOPICS
        .iter()
        .all(|t| channels.contains_key(&format!("/arm-a/{t}")))
    {
        let m = timeout(WAIT, ws.next()).await.unwrap().unwrap().unwrap();
        let Message::Text(text) = m else { continue };
        let v: Value = serde_json::from_str(&text).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => server_info = Some(v),
            Some("advertise") => {
                for c in v["channels"].as_array().unwrap() {
                    channels.insert(c["topic"].as_str().unwrap().to_owned(), c.clone());
                }
            }
            _ => {}
        }
    }
    let info = server_info.expect("serverInfo first");
    eprintln!("serverInfo: {info}");
    assert_eq!(info["name"], "haptic gateway");
    // Read-only: nothing a viewer could publish or call.
    let caps = info["capabilities"].as_array().unwrap();
    for c in ["clientPublish", "services", "parameters"] {
        assert!(!caps.iter().any(|x| x == c), "{info}");
    }
    let kinds: Vec<(String, String, String)> = TOPICS
        .iter()
        .map(|t| {
            let c = &channels[&format!("/arm-a/{t}")];
            (
                t.to_string(),
                c["encoding"].as_str().unwrap().to_owned(),
                c["schemaName"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    let expected = [
        ("wrench", "json", "haptic.Wrench"),
        ("contact", "json", "haptic.Contact"),
        ("command", "json", "haptic.Command"),
        ("emergency", "json", "haptic.Emergency"),
        ("log", "protobuf", "foxglove.Log"),
        ("scene", "protobuf", "foxglove.SceneUpdate"),
        ("transform", "protobuf", "foxglove.FrameTransform"),
    ];
    for ((t, e, s), (et, ee, es)) in kinds.iter().zip(expected) {
        assert_eq!((t.as_str(), e.as_str(), s.as_str()), (et, ee, es));
    }

    let mut subs: HashMap<u32, &'static str> = HashMap::new();
    let subscriptions: Vec<Value> = TOPICS
        .iter()
        .enumerate()
        .map(|(i, t)| {
            subs.insert(i as u32 + 1, t);
            json!({"id": i + 1, "channelId": channels[&format!("/arm-a/{t}")]["id"]})
        })
        .collect();
    ws.send(Message::Text(
        json!({"op": "subscribe", "subscriptions": subscriptions})
            .to_string()
            .into(),
    ))
    .await
    .unwrap();

    // On subscribing, the scene: the shell and the gesture area.
    let mut seen = Vec::new();
    until(&mut ws, &subs, &mut seen, |r| r.topic == "scene").await;
    let scene = SceneUpdate::decode(seen.last().unwrap().payload.as_slice()).unwrap();
    let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["armor", "gesture_area"]);
    assert_eq!(scene.entities[0].frame_id, "arm-a/armor");
    let shell = &scene.entities[0].triangles[0];
    assert!(shell.indices.len() >= 3 * 12 && shell.indices.len() % 3 == 0);
    for p in &shell.points {
        // The paper's box: 0.2 x 0.101 x 0.107 m.
        assert!(p.x.abs() <= 0.1 + 1e-9 && p.y.abs() <= 0.0505 + 1e-9);
        assert!((-1e-9..=0.107 + 1e-9).contains(&p.z));
    }
    // The armor moves in the workspace: its pose, 50 Hz.
    until(&mut ws, &subs, &mut seen, |r| r.topic == "transform").await;
    let tf = foxglove::messages::FrameTransform::decode(seen.last().unwrap().payload.as_slice())
        .unwrap();
    assert_eq!(
        (tf.parent_frame_id.as_str(), tf.child_frame_id.as_str()),
        ("workspace", "arm-a/armor")
    );
    assert!(
        (tf.translation.unwrap().x - 0.3).abs() < 0.01,
        "robot-1 starts in territory-1"
    );

    // A stroke to the left on the gesture area.
    h.tared().await;
    seen.clear();
    h.touch(VirtualTouch::stroke(
        [0.01, 0.0, 0.107],
        [-0.04, 0.0, 0.107],
        2.5,
    ))
    .await;
    until(&mut ws, &subs, &mut seen, |r| r.topic == "command").await;
    let cmd = seen.last().unwrap().json();
    eprintln!("command: {cmd}");
    assert_eq!(cmd["label"], "move_left");
    assert_eq!(cmd["command"], "move_left");
    assert!(cmd["stroke_length_m"].as_f64().unwrap() > 0.03, "{cmd}");
    until(&mut ws, &subs, &mut seen, |r| r.topic == "log").await;
    let log = Log::decode(seen.last().unwrap().payload.as_slice()).unwrap();
    assert_eq!(
        (log.name.as_str(), log.level),
        ("arm-a", 2),
        "INFO: {log:?}"
    );
    assert!(log.message.starts_with("move_left: |F| "), "{log:?}");
    // The touch ends: the contact is removed from the scene (the command,
    // recognized when the stroke ends, may come before or after it).
    let contact_removed = |r: &Received| {
        r.topic == "scene"
            && SceneUpdate::decode(r.payload.as_slice())
                .unwrap()
                .deletions
                .iter()
                .any(|d| d.id == "contact")
    };
    if !seen.iter().any(contact_removed) {
        until(&mut ws, &subs, &mut seen, contact_removed).await;
    }
    // The touch's contacts: located on the top, with their 1-sigma, sliding
    // left; the scene draws each.
    let contacts: Vec<Value> = seen
        .iter()
        .filter(|r| r.topic == "contact")
        .map(Received::json)
        .collect();
    let located: Vec<&Value> = contacts
        .iter()
        .filter(|c| !c["position"].is_null())
        .collect();
    assert!(located.len() > 10, "{} contacts located", located.len());
    for c in &located {
        assert_eq!(c["frame_id"], "arm-a/armor");
        assert!(
            (c["position"]["z"].as_f64().unwrap() - 0.107).abs() < 0.005,
            "{c}"
        );
        // The 1-sigma shrinks as the force grows (the paper's 2.5 N).
        let bound = if c["force_norm_n"].as_f64().unwrap() > 2.0 {
            0.003
        } else {
            0.02
        };
        for k in ["x", "y", "z"] {
            let s = c["sigma"][k].as_f64().unwrap();
            assert!((0.0..bound).contains(&s), "{c}");
        }
    }
    let first_x = located[0]["position"]["x"].as_f64().unwrap();
    let last_x = located.last().unwrap()["position"]["x"].as_f64().unwrap();
    eprintln!(
        "{} contacts located, slid from {first_x:.4} to {last_x:.4} m",
        located.len()
    );
    // The stroke is 5 cm (its length is the command's, asserted above);
    // the located contacts seen here span 2.7 cm on an idle machine, and
    // contacts are telemetry, which a loaded machine drops (the gateway's
    // bounded queue, the Foxglove server's per-client one): a CI run saw
    // 1.75 cm. What is asserted is that they slide left.
    assert!(last_x < first_x - 0.01, "slid from {first_x} to {last_x}");
    let drawn = seen
        .iter()
        .filter(|r| r.topic == "scene")
        .map(|r| SceneUpdate::decode(r.payload.as_slice()).unwrap())
        .find(|s| s.entities.iter().any(|e| e.id == "contact"))
        .expect("the contact drawn in the scene");
    let e = &drawn.entities[0];
    assert_eq!((e.spheres.len(), e.arrows.len()), (1, 1));
    let wrench_z: Vec<f64> = seen
        .iter()
        .filter(|r| r.topic == "wrench")
        .map(|r| r.json()["force"]["z"].as_f64().unwrap())
        .collect();
    let deepest = wrench_z.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        (-3.5..-1.5).contains(&deepest),
        "the push was {deepest} N along z"
    );
    // Log times are the robot's own stamps, in order per channel.
    for t in TOPICS {
        let times: Vec<u64> = seen
            .iter()
            .filter(|r| r.topic == t)
            .map(|r| r.log_time_ns)
            .collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]), "{t} out of order");
    }

    // A slap: an emergency stop.
    h.touch(slap()).await;
    until(&mut ws, &subs, &mut seen, |r| r.topic == "emergency").await;
    let em = seen.last().unwrap().json();
    eprintln!("emergency: {em}");
    assert_eq!(em["state"], "raised");
    assert_eq!(em["cause"], "force_rate");
    let mut stop = None;
    let mut error_log = None;
    while stop.is_none() || error_log.is_none() {
        let r = next(&mut ws, &subs).await;
        match r.topic {
            "command" => {
                stop = stop
                    .or(Some(r.json()))
                    .filter(|c| c["command"] == "emergency_stop")
            }
            "log" => {
                let l = Log::decode(r.payload.as_slice()).unwrap();
                if l.level == 4 {
                    error_log = Some(l);
                }
            }
            _ => {}
        }
        seen.push(r);
    }
    assert_eq!(stop.unwrap()["cause"], "force_rate");
    let l = error_log.unwrap();
    assert!(l.message.contains("emergency"), "{l:?}");

    // Every JSON message against its channel's schema.
    let mut pairs = Vec::new();
    for t in ["wrench", "contact", "command", "emergency"] {
        let schema: Value =
            serde_json::from_str(channels[&format!("/arm-a/{t}")]["schema"].as_str().unwrap())
                .unwrap();
        let instances: Vec<Value> = seen
            .iter()
            .filter(|r| r.topic == t)
            .map(Received::json)
            .collect();
        assert!(!instances.is_empty(), "no {t} message");
        pairs.push(json!({"topic": t, "schema": schema, "instances": instances}));
    }
    let file = dir.path().join("pairs.json");
    std::fs::write(&file, serde_json::to_vec(&pairs).unwrap()).unwrap();
    let script = "import json, sys, jsonschema_rs\n\
        n = 0\n\
        for p in json.load(open(sys.argv[1])):\n\
        \x20   v = jsonschema_rs.validator_for(p['schema'])\n\
        \x20   for i in p['instances']:\n\
        \x20       v.validate(i)\n\
        \x20       n += 1\n\
        print(n)\n";
    let out = crate::support::procs::run_to_end(
        crate::support::python(),
        vec!["-c".into(), script.into(), file.display().to_string()],
    )
    .await;
    let n: usize = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
    eprintln!("{n} JSON messages valid against their schemas");
    assert_eq!(
        n,
        pairs
            .iter()
            .map(|p| p["instances"].as_array().unwrap().len())
            .sum::<usize>()
    );

    h.stop().await;
    gw.stop().await;
}

/// A WebSocket through the gateway's HTTP listener (`GET
/// /api/v1/foxglove`), with `token` as a bearer token when given.
async fn through_the_door(
    url: &str,
    protocol: &str,
    token: Option<&str>,
) -> Result<Ws, tokio_tungstenite::tungstenite::Error> {
    let mut r = url.into_client_request().unwrap();
    r.headers_mut()
        .insert("Sec-WebSocket-Protocol", protocol.parse().unwrap());
    if let Some(t) = token {
        r.headers_mut()
            .insert("Authorization", format!("Bearer {t}").parse().unwrap());
    }
    timeout(WAIT, tokio_tungstenite::connect_async(r))
        .await
        .expect("an answer to the upgrade")
        .map(|(ws, _)| ws)
}

/// The HTTP status a refused upgrade got.
fn refused(r: Result<Ws, tokio_tungstenite::tungstenite::Error>) -> u16 {
    match r {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => response.status().as_u16(),
        Err(e) => panic!("refused otherwise: {e}"),
        Ok(_) => panic!("the upgrade was accepted"),
    }
}

/// Subscribes to `/<robot>/wrench` once it is advertised and returns its
/// first message's force: the view streams.
async fn first_wrench<S>(ws: &mut tokio_tungstenite::WebSocketStream<S>, robot: &str) -> Value
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    let topic = format!("/{robot}/wrench");
    let channel = timeout(WAIT, async {
        loop {
            let Message::Text(text) = ws.next().await.unwrap().unwrap() else {
                continue;
            };
            let v: Value = serde_json::from_str(&text).unwrap();
            if v["op"] == "advertise"
                && let Some(c) = v["channels"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|c| c["topic"] == topic.as_str())
            {
                return c["id"].clone();
            }
        }
    })
    .await
    .expect("the wrench channel advertised");
    let subscribe = json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel}]});
    ws.send(Message::Text(subscribe.to_string().into()))
        .await
        .unwrap();
    let subs = HashMap::from([(1, "wrench")]);
    next(ws, &subs).await.json()["force"].clone()
}

/// With reads closed, the Foxglove view is reached through the HTTP
/// listener only with a token (its own port is on loopback): refused
/// without one, served with a viewer's, cut off within a second of that
/// token's removal; and `haptic foxglove` gives a Foxglove app, which sends
/// no credentials, the view on its own machine with the holder's token.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_reads_closed_the_foxglove_view_needs_a_token_and_a_removed_one_is_cut_off() {
    use crate::support::procs::Proc;
    use std::time::Instant;
    let dir = tempfile::tempdir().unwrap();
    let (gw, h) = viewed_cell(dir.path(), |c| {
        c.http.anonymous_reads = false;
        // Every client here is 127.0.0.1: two views at once.
        c.http.max_streams_per_client = 2;
    })
    .await;
    let door = format!("ws://{}/api/v1/foxglove", gw.running.http_addr);

    // No token, a wrong one, the legacy subprotocol: refused, each saying so.
    assert_eq!(
        refused(through_the_door(&door, "foxglove.sdk.v1", None).await),
        401
    );
    assert_eq!(
        refused(through_the_door(&door, "foxglove.sdk.v1", Some("not-a-token")).await),
        401
    );
    assert_eq!(
        refused(through_the_door(&door, "foxglove.websocket.v1", Some(&gw.vic)).await),
        400
    );
    // Not an upgrade at all: a problem naming what is missing.
    let r = reqwest::Client::new()
        .get(door.replace("ws://", "http://"))
        .bearer_auth(&gw.vic)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 400);
    let problem: Value = r.json().await.unwrap();
    assert!(
        problem["detail"].as_str().unwrap().contains("Upgrade"),
        "{problem}"
    );

    // A viewer's token: the view, as on its own port.
    let mut ws = through_the_door(&door, "foxglove.sdk.v1", Some(&gw.vic))
        .await
        .expect("a viewer let in");
    let force = first_wrench(&mut ws, "arm-a").await;
    assert!(force["z"].is_number(), "{force}");

    // `haptic foxglove` with the operator's token: an app connects to it
    // with nothing but the address.
    let token_file = dir.path().join("alice.token");
    std::fs::write(&token_file, &gw.alice).unwrap();
    let mut forwarder = Proc::spawn(
        "haptic foxglove",
        "haptic",
        &[
            "--url".into(),
            format!("http://{}", gw.running.http_addr),
            "--token-file".into(),
            token_file.display().to_string(),
            "--json".into(),
            "foxglove".into(),
            "--listen".into(),
            "127.0.0.1:0".into(),
        ],
    );
    let line = forwarder
        .wait_line(WAIT, |l| l.contains("\"listen\""))
        .await;
    let said: Value = serde_json::from_str(&line).unwrap();
    assert_eq!(
        (said["name"].as_str(), said["role"].as_str()),
        (Some("alice"), Some("operator"))
    );
    let local = said["listen"].as_str().unwrap().to_owned();
    let mut app = through_the_door(&local, "foxglove.sdk.v1", None)
        .await
        .expect("the app let in through haptic foxglove");
    let force = first_wrench(&mut app, "arm-a").await;
    assert!(force["z"].is_number(), "{force}");
    // Each view holds a stream slot: a third from the same address waits.
    assert_eq!(
        refused(through_the_door(&door, "foxglove.sdk.v1", Some(&gw.alice)).await),
        503
    );

    // The viewer's token removed: their view ends; alice's goes on.
    let removed = Instant::now();
    assert!(haptic_gateway::people::remove(&dir.path().join("tokens.toml"), "vic").unwrap());
    let ended = timeout(Duration::from_secs(5), async {
        while let Some(Ok(_)) = ws.next().await {}
    })
    .await;
    assert!(
        ended.is_ok(),
        "the removed viewer's Foxglove view is still open"
    );
    eprintln!(
        "a removed token's Foxglove view ended after {:?}",
        removed.elapsed()
    );
    let subs = HashMap::from([(1, "wrench")]);
    next(&mut app, &subs).await;
    assert_eq!(
        refused(through_the_door(&door, "foxglove.sdk.v1", Some(&gw.vic)).await),
        401
    );

    drop(forwarder);
    h.stop().await;
    gw.stop().await;
}

/// Over HTTPS the door is `wss://`, with the same token: a client that
/// trusts the listener's certificate is refused without a token and gets
/// the view with a viewer's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_https_the_foxglove_view_is_wss_with_the_token() {
    use rustls::pki_types::ServerName;
    let dir = tempfile::tempdir().unwrap();
    let cert = rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
    let (cert_file, key_file) = (dir.path().join("http.pem"), dir.path().join("http.key"));
    std::fs::write(&cert_file, cert.cert.pem()).unwrap();
    std::fs::write(&key_file, cert.signing_key.serialize_pem()).unwrap();
    let (gw, h) = viewed_cell(dir.path(), |c| {
        c.http.anonymous_reads = false;
        c.http.tls_certificate = Some(cert_file.display().to_string());
        c.http.tls_private_key = Some(key_file.display().to_string());
    })
    .await;
    let mut roots = rustls::RootCertStore::empty();
    roots.add(cert.cert.der().clone()).unwrap();
    // ring, as the gateway's listener (serve.rs::tls_config).
    #[allow(deprecated)]
    let provider = rustls::crypto::ring::default_provider();
    let tls = rustls::ClientConfig::builder_with_provider(std::sync::Arc::new(provider))
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    let connector = tokio_rustls::TlsConnector::from(std::sync::Arc::new(tls));
    let connect = async |token: Option<&str>| {
        let tcp = tokio::net::TcpStream::connect(gw.running.http_addr)
            .await
            .unwrap();
        let stream = connector
            .connect(ServerName::try_from("localhost").unwrap(), tcp)
            .await
            .expect("the TLS handshake with the HTTPS listener");
        let mut r = format!(
            "wss://localhost:{}/api/v1/foxglove",
            gw.running.http_addr.port()
        )
        .into_client_request()
        .unwrap();
        r.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        if let Some(t) = token {
            r.headers_mut()
                .insert("Authorization", format!("Bearer {t}").parse().unwrap());
        }
        timeout(WAIT, tokio_tungstenite::client_async(r, stream))
            .await
            .expect("an answer to the upgrade")
    };
    match connect(None).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 401),
        other => panic!("without a token: {:?}", other.map(|(_, r)| r.status())),
    }
    let (mut ws, response) = connect(Some(&gw.vic))
        .await
        .expect("a viewer let in over wss");
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1"
    );
    let force = first_wrench(&mut ws, "arm-a").await;
    assert!(force["z"].is_number(), "{force}");
    h.stop().await;
    gw.stop().await;
}
