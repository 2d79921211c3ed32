//! The gateway's HTTP API, over real HTTP on loopback, with a live node.

use crate::support::api::Api;
use crate::support::gateway::{Gateway, TOKEN, url};
use crate::support::node::Harness;
use crate::support::sse::{SseReader, wait_sse};
use haptic_proto::api::Role;
use reqwest::{Client, StatusCode};
use serde_json::{Value, json};
use std::time::Duration;
use tokio::time::timeout;

const WAIT: Duration = Duration::from_secs(10);

async fn online(gw: &Gateway, robot: &str) {
    let mut events = gw.running.events.subscribe();
    if gw
        .running
        .book
        .lock()
        .unwrap()
        .robot(robot)
        .is_some_and(|r| r.online && r.territory.is_some())
    {
        return;
    }
    crate::support::gateway::event(&mut events, |e| {
        e.kind() == haptic_proto::events::EventKind::Place && e.robot == robot
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_clear_4xx_problems() {
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let h = Harness::launch("http-a", |_| {}, None, gw.running.locators.clone()).await;
    online(&gw, "http-a").await;
    let c = Client::new();
    let robots: Value = c
        .get(url(&gw, "/api/v1/robots"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(robots["robots"][0]["id"], "http-a");
    assert_eq!(robots["robots"][0]["online"], true);

    let missing = c.get(url(&gw, "/api/v1/robots/nope")).send().await.unwrap();
    assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    assert_eq!(
        missing.headers()["content-type"],
        "application/problem+json"
    );
    let goal = url(&gw, "/api/v1/robots/http-a/goal");
    let body = json!({ "territory": "territory-2", "level": "home", "by": "alice" });
    let r = c.post(&goal).json(&body).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let r = c
        .post(&goal)
        .bearer_auth("wrong")
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    // Who asks is known before any body is read: no token and a malformed
    // or oversized body is still a 401, not the parser's word.
    let r = c
        .post(&goal)
        .header("content-type", "application/json")
        .body("{\"territory\": ")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let r = c
        .post(&goal)
        .json(&json!({ "territory": "x".repeat(100_000) }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    // Its body was not read: the connection is closed after the answer, so
    // the client does not reuse it for the next request.
    assert_eq!(r.headers()["connection"], "close");
    // Roles: a viewer may not send goals, an operator may not configure.
    let r = c
        .post(&goal)
        .bearer_auth(&gw.vic)
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    let p: Value = r.json().await.unwrap();
    assert!(
        p["detail"].as_str().unwrap().contains("vic is a viewer"),
        "{p}"
    );
    let r = c
        .patch(url(&gw, "/api/v1/config"))
        .bearer_auth(&gw.alice)
        .header("If-Match", "*")
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    let me = Api::new(url(&gw, ""))
        .as_holder(&gw.alice)
        .whoami()
        .await
        .expect("who alice is");
    assert_eq!((me.name.as_str(), me.role), ("alice", Role::Operator));
    // A configuration patch with a value of the wrong type, or an unknown
    // key, is a 422 naming the field's path, once.
    for (patch, field) in [
        (
            json!({ "node": { "recognition": { "emergency_force_n": "high" } } }),
            "node.recognition.emergency_force_n",
        ),
        (json!({ "node": { "recognitoin": {} } }), "node.recognitoin"),
        (
            json!({ "node": { "recognition": { "emergency_force_n": 1e308 } } }),
            "node.recognition.emergency_force_n",
        ),
    ] {
        let r = c
            .patch(url(&gw, "/api/v1/config"))
            .bearer_auth(TOKEN)
            .header("If-Match", "*")
            .json(&patch)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
        let p: Value = r.json().await.unwrap();
        assert_eq!(p["field"], field, "{p}");
        let detail = p["detail"].as_str().unwrap();
        assert_eq!(detail.matches(field).count(), 1, "{p}");
    }
    // A touch goes out on Zenoh as JSON, like every payload.
    let zenoh = {
        let mut c = zenoh::Config::default();
        c.insert_json5("mode", "\"client\"").unwrap();
        c.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        c.insert_json5(
            "connect/endpoints",
            &serde_json::to_string(&gw.running.locators).unwrap(),
        )
        .unwrap();
        zenoh::open(c).await.unwrap()
    };
    let touches = zenoh
        .declare_subscriber(haptic_proto::keys::Leaf::Touch.of("http-a"))
        .await
        .unwrap();
    let touch = url(&gw, "/api/v1/robots/http-a/touch");
    let light = json!({ "touch": { "kind": "slap", "point_m": [0.1, 0.0, 0.05], "peak_n": 1.0 } });
    // (The subscription reaches the gateway's session a moment after it is
    // declared: a touch put before that is not routed to it. Touch again
    // until one arrives, bounded.)
    let mut sample = None;
    for _ in 0..40 {
        let r = c
            .post(&touch)
            .bearer_auth(&gw.alice)
            .json(&light)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::ACCEPTED);
        if let Ok(s) = timeout(Duration::from_millis(250), touches.recv_async()).await {
            sample = Some(s.unwrap());
            break;
        }
    }
    let sample = sample.expect("no touch reached the Zenoh subscriber");
    assert!(
        sample
            .encoding()
            .to_string()
            .starts_with("application/json"),
        "{}",
        sample.encoding()
    );
    drop(touches);
    zenoh.close().await.unwrap();
    // Touches are rate-limited per robot: a burst gets 429s, naming the limit.
    let started = std::time::Instant::now();
    let (mut accepted, mut limited) = (0, 0);
    for _ in 0..60 {
        let r = c
            .post(&touch)
            .bearer_auth(&gw.alice)
            .json(&light)
            .send()
            .await
            .unwrap();
        match r.status() {
            StatusCode::ACCEPTED => accepted += 1,
            StatusCode::TOO_MANY_REQUESTS => {
                let p: Value = r.json().await.unwrap();
                assert!(p["detail"].as_str().unwrap().contains("at most 20"), "{p}");
                limited += 1;
            }
            other => panic!("touch: {other}"),
        }
    }
    let seconds = started.elapsed().as_secs_f64().ceil() as usize + 1;
    assert!(limited > 0, "no touch was limited");
    assert!(
        accepted <= 20 * seconds,
        "{accepted} touches in {seconds} s"
    );
    let r = c
        .post(&goal)
        .bearer_auth(TOKEN)
        .header("content-type", "application/json")
        .body("{\"territory\": ")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    let p: Value = r.json().await.unwrap();
    assert!(p["detail"].as_str().unwrap().contains("EOF"), "{p}");
    let r = c
        .post(&goal)
        .bearer_auth(TOKEN)
        .json(&json!({ "territory": "x", "levle": "home", "by": "a" }))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_client_error(), "{}", r.status());
    let p: Value = r.json().await.unwrap();
    assert!(p["detail"].as_str().unwrap().contains("levle"), "{p}");
    let big = "x".repeat(100_000);
    let r = c
        .post(&goal)
        .bearer_auth(TOKEN)
        .json(&json!({ "territory": big, "level": "home", "by": "a" }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::PAYLOAD_TOO_LARGE);
    let r = c
        .post(&goal)
        .bearer_auth(TOKEN)
        .json(&json!({ "territory": "kitchen", "level": "home", "by": "a" }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::CONFLICT);
    let p: Value = r.json().await.unwrap();
    assert!(p["detail"].as_str().unwrap().contains("kitchen"), "{p}");
    let r = c
        .get(url(&gw, "/api/v1/events?limit=0"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    let r = c
        .get(url(&gw, "/api/v1/events?since_s=yesterday"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    let ready = c.get(url(&gw, "/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), StatusCode::OK);
    let metrics = c
        .get(url(&gw, "/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(metrics.contains("haptic_robots_online 1"), "{metrics}");
    h.stop().await;
    gw.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rest_goals_slaps_and_resets_show_on_the_stream_and_survive_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let h = Harness::launch("http-b", |_| {}, None, gw.running.locators.clone()).await;
    online(&gw, "http-b").await;
    h.tared().await;
    let c = Client::new();
    let mut sse = SseReader::new(
        c.get(url(&gw, "/api/v1/events/stream"))
            .send()
            .await
            .unwrap(),
    );
    // A goal through REST: the robot goes to territory 2.
    let r = c
        .post(url(&gw, "/api/v1/robots/http-b/goal"))
        .bearer_auth(TOKEN)
        .json(&json!({ "territory": "territory-2", "level": "home", "by": "alice" }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    wait_sse(&mut sse, |kind, d| {
        kind == "place" && d["detail"]["territory"] == "territory-2"
    })
    .await;
    wait_sse(&mut sse, |kind, d| {
        kind == "goal" && d["detail"]["state"] == "reached"
    })
    .await;
    let robot: Value = c
        .get(url(&gw, "/api/v1/robots/http-b"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(robot["territory"], "territory-2");
    // A slap through REST, then the reset.
    let slap = json!({ "touch": { "kind": "slap", "point_m": [0.0, 0.0, 0.107], "peak_n": 12.0 } });
    let r = c
        .post(url(&gw, "/api/v1/robots/http-b/touch"))
        .bearer_auth(TOKEN)
        .json(&slap)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let stop = wait_sse(&mut sse, |kind, _| kind == "emergency").await;
    assert_eq!(stop["detail"]["cause"], "force_rate");
    // The history names the token's holder, whatever the body claims.
    let reset = json!({ "by": "mallory", "reason": "checked the arm" });
    let mut accepted = false;
    for _ in 0..50 {
        let r = c
            .post(url(&gw, "/api/v1/robots/http-b/reset"))
            .bearer_auth(&gw.alice)
            .json(&reset)
            .send()
            .await
            .unwrap();
        if r.status() == StatusCode::OK {
            accepted = true;
            break;
        }
        // Refused while the slap is still on the shell: a 409 with why.
        assert_eq!(r.status(), StatusCode::CONFLICT);
        let p: Value = r.json().await.unwrap();
        assert!(p["detail"].as_str().unwrap().contains("pressed"), "{p}");
    }
    assert!(accepted);
    let cleared = wait_sse(&mut sse, |kind, _| kind == "reset").await;
    assert_eq!(cleared["detail"]["by"], "alice");
    let last_id = cleared["id"].as_i64().unwrap();
    // The slap was a contact too: the robot's last contact is on record.
    let robot: Value = c
        .get(url(&gw, "/api/v1/robots/http-b"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(
        robot["last_contact"]["phase"].is_string(),
        "{}",
        robot["last_contact"]
    );
    assert_eq!(robot["last_command"], "emergency_stop");
    h.stop().await;
    gw.stop().await;

    // A new gateway on the same database has the history.
    let gw = Gateway::start(dir.path()).await;
    let page: Value = c
        .get(url(&gw, "/api/v1/events?robot=http-b&kind=emergency"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(page["events"].as_array().unwrap().len(), 1, "{page}");
    // A stream resumed from before the reset gives it again.
    let r = c
        .get(url(&gw, "/api/v1/events/stream"))
        .header("Last-Event-ID", (last_id - 1).to_string())
        .send()
        .await
        .unwrap();
    let mut sse = SseReader::new(r);
    let again = wait_sse(&mut sse, |kind, _| kind == "reset").await;
    assert_eq!(again["id"], last_id);
    gw.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_config_edits_lose_nothing_and_reach_the_robots() {
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let h = Harness::launch("http-c", |_| {}, None, gw.running.locators.clone()).await;
    online(&gw, "http-c").await;
    let c = Client::new();
    let cfg = url(&gw, "/api/v1/config");
    let r = c.get(&cfg).send().await.unwrap();
    let etag = r.headers()["etag"].to_str().unwrap().to_owned();
    assert_eq!(etag, "\"1\"");
    let doc: Value = r.json().await.unwrap();
    assert_eq!(doc["node"]["recognition"]["emergency_force_n"], 25.0);

    // No If-Match: refused, nothing changes.
    let r = c
        .put(&cfg)
        .bearer_auth(TOKEN)
        .json(&doc)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::PRECONDITION_REQUIRED);
    // Alice edits version 1 first; Bob, who also read version 1, is refused.
    let alice = json!({ "node": { "recognition": { "emergency_force_n": 30.0 } } });
    let r = c
        .patch(&cfg)
        .bearer_auth(TOKEN)
        .header("If-Match", &etag)
        .json(&alice)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["etag"], "\"2\"");
    let done: Value = r.json().await.unwrap();
    assert_eq!(done["acknowledged"]["http-c"]["accepted"], true, "{done}");
    let bob = json!({ "node": { "recognition": { "emergency_force_n": 20.0 } } });
    let r = c
        .patch(&cfg)
        .bearer_auth(TOKEN)
        .header("If-Match", &etag)
        .json(&bob)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::PRECONDITION_FAILED);
    // An invalid edit is refused with its field; the stored one stays.
    let bad = json!({ "node": { "recognition": { "release_threshold_n": 9.0 } } });
    let r = c
        .patch(&cfg)
        .bearer_auth(TOKEN)
        .header("If-Match", "\"2\"")
        .json(&bad)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    let p: Value = r.json().await.unwrap();
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("release_threshold_n"),
        "{p}"
    );
    let r = c
        .patch(&cfg)
        .bearer_auth(TOKEN)
        .header("If-Match", "\"2\"")
        .json(&json!({ "node": { "colour": 1 } }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    // The robot runs with Alice's value.
    let doc: haptic_proto::msg::NodeConfigDoc =
        h.query(haptic_proto::keys::config(&h.robot), None).await;
    assert_eq!(doc.config.recognition.emergency_force_n, 30.0);
    h.stop().await;
    gw.stop().await;
    // And after a restart, so does the gateway.
    let gw = Gateway::start(dir.path()).await;
    let r = c.get(url(&gw, "/api/v1/config")).send().await.unwrap();
    assert_eq!(r.headers()["etag"], "\"2\"");
    let doc: Value = r.json().await.unwrap();
    assert_eq!(doc["node"]["recognition"]["emergency_force_n"], 30.0);
    gw.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_openapi_document_is_served_and_matches_the_routes() {
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let c = Client::new();
    let doc: Value = c
        .get(url(&gw, "/api/v1/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(
        doc["openapi"].as_str().unwrap().starts_with("3.1"),
        "{}",
        doc["openapi"]
    );
    assert!(doc["components"]["securitySchemes"]["bearer"].is_object());
    let paths = doc["paths"].as_object().unwrap();
    assert!(paths.len() >= 12, "{:?}", paths.keys().collect::<Vec<_>>());
    assert!(paths.contains_key("/api/v1/robots/{id}/live"));
    // Every documented operation is served: nothing falls to the 404 of
    // unknown routes (a robot that does not exist is a different 404).
    for (path, ops) in paths {
        let concrete = path.replace("{id}", "nobody");
        for method in ops.as_object().unwrap().keys() {
            let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
            if path.ends_with("/stream") {
                continue; // an endless stream; served, checked elsewhere
            }
            let r = c.request(m, url(&gw, &concrete)).send().await.unwrap();
            if r.status() == StatusCode::NOT_FOUND {
                let p: Value = r.json().await.unwrap();
                assert_ne!(
                    p["detail"], "no such route",
                    "{method} {path} is documented but not served"
                );
            }
        }
    }
    let unknown: Value = c
        .get(url(&gw, "/api/v1/nothing"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(unknown["detail"], "no such route");
    gw.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_live_stream_keeps_a_slaps_spike_and_the_dashboard_is_served() {
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let h = Harness::launch("http-live", |_| {}, None, gw.running.locators.clone()).await;
    online(&gw, "http-live").await;
    h.tared().await;
    let c = Client::new();
    let missing = c
        .get(url(&gw, "/api/v1/robots/nobody/live"))
        .send()
        .await
        .unwrap();
    assert_eq!(missing.status(), StatusCode::NOT_FOUND);
    let mut live = SseReader::new(
        c.get(url(&gw, "/api/v1/robots/http-live/live"))
            .send()
            .await
            .unwrap(),
    );
    let state = wait_sse(&mut live, |kind, _| kind == "state").await;
    assert_eq!(state["robot"], "http-live");
    assert_eq!(state["position_m"], json!([0.3, 0.4, 0.3]));
    let slap = json!({ "touch": { "kind": "slap", "point_m": [0.0, 0.0, 0.107], "peak_n": 12.0 } });
    let r = c
        .post(url(&gw, "/api/v1/robots/http-live/touch"))
        .bearer_auth(TOKEN)
        .json(&slap)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    // The 12 ms slap is seen in the 50 Hz windows (the node's 100 Hz
    // telemetry samples it at least once above 2 N), and its command carries
    // the recognizer's own rate; either may come first.
    // Contacts and wrenches reach the gateway on two subscriptions, so the
    // peak force and the peak rate may land in neighbouring windows.
    let (mut spike, mut steep, mut stop) = (None, None, None);
    timeout(WAIT, async {
        while spike.is_none() || steep.is_none() || stop.is_none() {
            let e = live.next().await.expect("the live stream ended");
            let d: Value = serde_json::from_str(&e.data).unwrap();
            match e.event.as_deref() {
                Some("sample") => {
                    if d["peak_force_n"].as_f64().unwrap() > 2.0 {
                        spike = Some(d.clone());
                    }
                    if d["peak_rate_n_per_s"].as_f64().unwrap() > 100.0 {
                        steep = Some(d);
                    }
                }
                Some("command") if d["command"] == "emergency_stop" => stop = Some(d),
                _ => {}
            }
        }
    })
    .await
    .expect("the slap on the live stream");
    let stop = stop.unwrap();
    assert!(
        stop["force_rate_n_per_s"].as_f64().unwrap() > 400.0,
        "{stop}"
    );
    // The page and its modules, with their types and revalidation.
    let page = c.get(url(&gw, "/")).send().await.unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    assert_eq!(page.headers()["content-type"], "text/html; charset=utf-8");
    let etag = page.headers()["etag"].clone();
    assert!(page.text().await.unwrap().contains("/assets/app.js"));
    let again = c
        .get(url(&gw, "/"))
        .header("if-none-match", etag)
        .send()
        .await
        .unwrap();
    assert_eq!(again.status(), StatusCode::NOT_MODIFIED);
    let js = c.get(url(&gw, "/assets/app.js")).send().await.unwrap();
    assert_eq!(
        js.headers()["content-type"],
        "text/javascript; charset=utf-8"
    );
    let none = c.get(url(&gw, "/assets/nothing.js")).send().await.unwrap();
    assert_eq!(none.status(), StatusCode::NOT_FOUND);
    assert_eq!(none.headers()["content-type"], "application/problem+json");
    h.stop().await;
    gw.stop().await;
}

/// The listener's limits: a connection that sends no request headers in
/// time is closed, also a kept-alive one idle between requests, and one
/// more than the cap closes the one idle longest and is served (every
/// connection busy, it would be answered 503: `gateway/src/http/serve.rs`'s
/// tests); the API serves on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_and_excess_connections_are_closed_and_the_api_serves_on() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::TcpStream;
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start_with(dir.path(), |c| {
        c.http.max_connections = 4;
        c.http.max_streams = 2;
        c.http.header_read_timeout_s = 2.0;
    })
    .await;
    let addr = gw.running.http_addr;
    let mut idle = Vec::new();
    for _ in 0..3 {
        idle.push(TcpStream::connect(addr).await.unwrap());
    }
    // The fourth asks once and then stays open, idle.
    let mut kept = TcpStream::connect(addr).await.unwrap();
    kept.write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\n\r\n")
        .await
        .unwrap();
    let mut buf = vec![0u8; 4096];
    let n = timeout(WAIT, kept.read(&mut buf)).await.unwrap().unwrap();
    assert!(String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 200"));
    // One more than the cap: the first idle socket (idle longest) is
    // closed for it, and it is served.
    let mut extra = TcpStream::connect(addr).await.unwrap();
    extra
        .write_all(b"GET /healthz HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut answer = Vec::new();
    timeout(WAIT, extra.read_to_end(&mut answer))
        .await
        .unwrap()
        .unwrap();
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    let first = timeout(WAIT, idle[0].read(&mut buf)).await.unwrap();
    assert!(matches!(first, Ok(0) | Err(_)), "{first:?}");
    // The other idle ones, and the kept-alive one, are closed by the
    // gateway in time.
    for s in idle.iter_mut().skip(1).chain(std::iter::once(&mut kept)) {
        let closed = timeout(WAIT, s.read(&mut buf)).await.unwrap();
        assert!(matches!(closed, Ok(0) | Err(_)), "{closed:?}");
    }
    // Room again: the API answers.
    let r = Client::new()
        .get(url(&gw, "/healthz"))
        .timeout(WAIT)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    gw.stop().await;
}

/// Tokens change without a restart: a person added to the tokens file
/// (`haptic-gateway token add`) is let in within a second, one removed is
/// refused within a second and the event stream they had open is cut.
/// The delays are printed; what is asserted is the cause (admitted,
/// refused, the stream's end).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_added_or_removed_takes_effect_on_a_running_gateway_and_cuts_its_streams() {
    use std::time::Instant;
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let tokens = dir.path().join("tokens.toml");
    let api = Api::new(url(&gw, ""));
    let c = Client::new();
    // Alice's stream, open.
    let mut alice_stream = SseReader::new(
        c.get(url(&gw, "/api/v1/events/stream"))
            .bearer_auth(&gw.alice)
            .send()
            .await
            .unwrap(),
    );
    // Bob added while it runs.
    let added = Instant::now();
    let bob = haptic_gateway::people::add(&tokens, "bob", Role::Operator).unwrap();
    loop {
        match api.as_holder(&bob).whoami().await {
            Ok(me) => {
                assert_eq!((me.name.as_str(), me.role), ("bob", Role::Operator));
                break;
            }
            Err(r) => assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{r:?}"),
        }
        assert!(added.elapsed() < Duration::from_secs(5), "bob never let in");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    eprintln!("a token added was taken after {:?}", added.elapsed());
    // Alice's browser session: its cookie stands for her token on reads,
    // never on a write.
    let r = c
        .post(url(&gw, "/api/v1/session"))
        .bearer_auth(&gw.alice)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
    let set = r.headers()["set-cookie"].to_str().unwrap().to_owned();
    assert!(
        set.contains("HttpOnly") && set.contains("SameSite=Strict"),
        "{set}"
    );
    let session = set.split(';').next().unwrap().to_owned();
    let with_cookie = |method: reqwest::Method, path: &str| {
        c.request(method, url(&gw, path))
            .header("cookie", session.clone())
    };
    let me: Value = with_cookie(reqwest::Method::GET, "/api/v1/whoami")
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(me["name"], "alice");
    let r = with_cookie(reqwest::Method::POST, "/api/v1/robots/any/reset")
        .json(&json!({ "by": "x", "reason": "y" }))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "a write on a cookie");
    // Alice removed: her stream ends, her token is refused; vic's stays.
    let removed = Instant::now();
    assert!(haptic_gateway::people::remove(&tokens, "alice").unwrap());
    let ended = timeout(Duration::from_secs(5), async {
        while alice_stream.next().await.is_some() {}
    })
    .await;
    assert!(ended.is_ok(), "alice's stream still open");
    eprintln!(
        "a removed token's stream ended after {:?}",
        removed.elapsed()
    );
    let r = api.as_holder(&gw.alice).whoami().await.unwrap_err();
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{r:?}");
    assert_eq!(api.as_holder(&gw.vic).whoami().await.unwrap().name, "vic");
    // Her session went with her token.
    let r = with_cookie(reqwest::Method::GET, "/api/v1/whoami")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::OK, "reads are open here");
    let me: Value = r.json().await.unwrap();
    assert_eq!(
        me["name"], "anonymous",
        "the session no longer stands for alice"
    );
    // A broken edit locks nobody out: the tokens before it are kept.
    std::fs::write(&tokens, "[[person]]\nname = ").unwrap();
    let broken = Instant::now();
    while broken.elapsed() < crate::support::gateway::WAIT / 10 {
        assert_eq!(api.as_holder(&bob).whoami().await.unwrap().name, "bob");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    gw.stop().await;
}

/// Writes are never starved by reads: with every stream slot taken (40,
/// from four client addresses) and 1 000 idle sockets open (more than
/// `http.max_connections`, 512 here: each new one closes the one idle
/// longest), an operator's
/// reset still finds a connection and the robot's answer; one stream more
/// is 503 with `Retry-After`, and one address cannot take more than its
/// share. The reset's delay is printed; what is asserted is its answer.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_stream_slot_taken_and_idle_sockets_leave_the_reset_path_open() {
    use crate::support::gateway::Cell;
    use std::net::IpAddr;
    use std::time::Instant;
    let dir = tempfile::tempdir().unwrap();
    let cell = Cell::with_robot_where(dir.path(), "arm-r", |c| {
        c.http.max_streams = 40;
        c.http.max_streams_per_client = 10;
        c.http.max_connections = 512;
    })
    .await;
    let gw = &cell.gw;
    let stream = url(gw, "/api/v1/events/stream");
    let from = |last: u8| {
        Client::builder()
            .local_address(IpAddr::from([127, 0, 0, last]))
            .timeout(Duration::from_secs(30))
            .build()
            .unwrap()
    };
    let mut open = Vec::new();
    for last in 2..=5 {
        let c = from(last);
        for _ in 0..10 {
            let r = c.get(&stream).send().await.unwrap();
            assert_eq!(r.status(), StatusCode::OK);
            open.push(r);
        }
        // Its eleventh: over its share.
        let r = c.get(&stream).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
        let p: Value = r.json().await.unwrap();
        assert!(
            p["detail"]
                .as_str()
                .unwrap()
                .contains("the most one client may"),
            "{p}"
        );
    }
    // Every slot taken: a fifth address is refused too, told to retry.
    let r = from(6).get(&stream).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(r.headers()["retry-after"], "1");
    let p: Value = r.json().await.unwrap();
    assert!(
        p["detail"].as_str().unwrap().contains("40 streams open"),
        "{p}"
    );
    // And a thousand idle sockets on top.
    let mut idle = Vec::new();
    for _ in 0..1000 {
        idle.push(
            tokio::net::TcpStream::connect(gw.running.http_addr)
                .await
                .unwrap(),
        );
    }
    let asked = Instant::now();
    let r = Client::new()
        .post(url(gw, "/api/v1/robots/arm-r/reset"))
        .bearer_auth(&gw.alice)
        .json(&json!({ "by": "alice", "reason": "checking" }))
        .timeout(Duration::from_secs(5))
        .send()
        .await
        .expect("the reset found a connection");
    let took = asked.elapsed();
    let p: Value = r.json().await.unwrap();
    eprintln!(
        "with 40 streams and 1000 idle sockets open, the reset was answered after {took:?}: {p}"
    );
    // The robot's own answer: nothing is latched.
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("no emergency stop is latched"),
        "{p}"
    );
    // A stream closed gives its slot back.
    drop(open.pop());
    let mut again = None;
    for _ in 0..100 {
        let r = from(6).get(&stream).send().await.unwrap();
        if r.status() == StatusCode::OK {
            again = Some(r);
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(again.is_some(), "the freed slot was never given back");
    drop(idle);
    drop(open);
    let Cell { gw, robot, .. } = cell;
    robot.stop().await;
    gw.stop().await;
}
