//! The `haptic` terminal client against a running gateway and a simulated
//! robot: every subcommand, its output, its errors and its exit codes.

use crate::support::gateway::{Cell, Gateway, TOKEN, WAIT, event};
use crate::support::node::Harness;
use haptic_proto::events::{EventDetail, GoalPhase};
use std::process::Output;

/// Runs `haptic` with `args` against `url` (none when empty; bounded; off
/// the runtime, so the in-process gateway keeps serving).
async fn haptic(url: &str, token: Option<&str>, args: &[&str]) -> Output {
    let mut cmd = std::process::Command::new(crate::support::bin("haptic"));
    if !url.is_empty() {
        cmd.arg("--url").arg(url);
    }
    cmd.args(args).env_remove("HAPTIC_TOKEN");
    if let Some(t) = token {
        cmd.env("HAPTIC_TOKEN", t);
    }
    let run = tokio::task::spawn_blocking(move || cmd.output().unwrap());
    tokio::time::timeout(WAIT, run)
        .await
        .expect("haptic did not finish")
        .unwrap()
}

/// Starts `haptic` with `args` (a `watch`): resolves the first once it
/// says it is watching, the second with its output once it ends.
fn watch(
    url: &str,
    args: &[&str],
) -> (
    tokio::sync::oneshot::Receiver<()>,
    tokio::task::JoinHandle<Output>,
) {
    use std::io::BufRead;
    use std::process::Stdio;
    let mut cmd = std::process::Command::new(crate::support::bin("haptic"));
    if !url.is_empty() {
        cmd.arg("--url").arg(url);
    }
    cmd.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    let (tx, rx) = tokio::sync::oneshot::channel();
    let run = tokio::task::spawn_blocking(move || {
        let mut child = cmd.spawn().unwrap();
        let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
        let mut first = String::new();
        stderr.read_line(&mut first).unwrap();
        assert!(first.starts_with("watching"), "{first}");
        let _ = tx.send(());
        child.wait_with_output().unwrap()
    });
    (rx, run)
}

fn out(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `haptic watch_args` (its events over `watch_url`, none when empty)
/// while a stroke is sent to arm-a over `url`'s HTTP API: the watcher's
/// output once it ended.
async fn watch_a_stroke(url: &str, watch_url: &str, watch_args: &[&str]) -> Output {
    let (watching, watch) = watch(watch_url, watch_args);
    tokio::time::timeout(WAIT, watching)
        .await
        .expect("the watcher's stream")
        .unwrap();
    let o = haptic(
        url,
        Some(TOKEN),
        &[
            "touch", "arm-a", "stroke", "--from", "0.01,0", "--to", "-0.04,0",
        ],
    )
    .await;
    assert!(o.status.success(), "{}", err(&o));
    let w = tokio::time::timeout(WAIT, watch).await.unwrap().unwrap();
    assert!(w.status.success(), "{}", err(&w));
    w
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_subcommand_works_against_a_gateway_and_says_why_when_it_cannot() {
    let dir = tempfile::tempdir().unwrap();
    let Cell {
        gw,
        mut events,
        robot: h,
        ..
    } = Cell::with_tared_robot(dir.path(), "arm-a").await;
    let url = format!("http://{}", gw.running.http_addr);
    let url = url.as_str();

    let o = haptic(url, None, &["robots"]).await;
    assert!(o.status.success(), "{}", err(&o));
    let table = out(&o);
    assert!(
        table.lines().any(|l| l.starts_with("arm-a")
            && l.contains("online")
            && l.contains("territory-1")
            && l.split_whitespace().nth(5) == Some("ok")),
        "{table}"
    );

    let o = haptic(
        url,
        None,
        &["config", "get", "workspace.territories.0.name"],
    )
    .await;
    assert_eq!(out(&o).trim(), "\"territory-1\"", "{}", err(&o));
    // A change with the ETag read; a value out of range names its field.
    let o = haptic(
        url,
        Some(TOKEN),
        &["config", "set", "node.recognition.emergency_force_n=30"],
    )
    .await;
    assert!(o.status.success(), "{}", err(&o));
    assert!(out(&o).contains("configuration version"), "{}", out(&o));
    let o = haptic(
        url,
        None,
        &["config", "get", "node.recognition.emergency_force_n"],
    )
    .await;
    assert_eq!(out(&o).trim(), "30.0");
    let o = haptic(
        url,
        Some(TOKEN),
        &["config", "set", "node.recognition.emergency_force_n=9000"],
    )
    .await;
    assert_eq!(o.status.code(), Some(1));
    assert!(
        err(&o).contains("node.recognition.emergency_force_n"),
        "{}",
        err(&o)
    );
    let o = haptic(url, Some(TOKEN), &["config", "set", "node.no_such=1"]).await;
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).contains("no key `node.no_such`"), "{}", err(&o));
    // Outside the robot's safety envelope (it published it): refused by
    // the gateway before anything is stored, naming robot, key and bound.
    let o = haptic(
        url,
        Some(TOKEN),
        &["config", "set", "node.recognition.emergency_force_n=80"],
    )
    .await;
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(
        err(&o).contains("node.recognition.emergency_force_n")
            && err(&o).contains("robot `arm-a`")
            && err(&o).contains("envelope.max_emergency_force_n = 50"),
        "{}",
        err(&o)
    );
    let o = haptic(
        url,
        None,
        &["config", "get", "node.recognition.emergency_force_n"],
    )
    .await;
    assert_eq!(out(&o).trim(), "30.0", "the refused value was stored");
    // Stored, but refused by the robot (its armor is its file's): said
    // per robot, exit 1.
    let o = haptic(
        url,
        Some(TOKEN),
        &["config", "set", "node.armor.mass_kg=0.4"],
    )
    .await;
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(
        err(&o).contains("robot `arm-a` refused it")
            && err(&o).contains("armor_and_sensors_from_network"),
        "{}",
        err(&o)
    );

    // A stroke on the robot, seen live by `watch` and kept by `history`.
    let w = watch_a_stroke(
        url,
        url,
        &["watch", "arm-a", "--kind", "command", "--count", "1"],
    )
    .await;
    assert!(out(&w).contains("command=move_left"), "{}", out(&w));
    let o = haptic(
        url,
        None,
        &["history", "--since", "10m", "--kind", "command", "--json"],
    )
    .await;
    assert!(o.status.success(), "{}", err(&o));
    assert!(
        out(&o).lines().any(|l| l.contains("\"move_left\"")),
        "{}",
        out(&o)
    );

    // A goal, its level the territory's entry level by default (once the
    // stroke's goal is reached: a robot on its way refuses no goal, but the
    // answer is clearer then).
    event(
        &mut events,
        |e| matches!(&e.event, EventDetail::Goal(g) if g.state == GoalPhase::Reached),
    )
    .await;
    let o = haptic(url, Some(TOKEN), &["goal", "arm-a", "territory-1"]).await;
    assert!(o.status.success(), "{}", err(&o));
    assert!(
        out(&o).contains("goal sent to arm-a: territory-1/home"),
        "{}",
        out(&o)
    );
    // Several kinds at once, in local time as people read it (`--json`
    // keeps Unix seconds, above).
    let o = haptic(url, None, &["history", "--kind", "command,goal"]).await;
    assert!(o.status.success(), "{}", err(&o));
    let text = out(&o);
    let lines: Vec<&str> = text.lines().collect();
    let kind_of = |l: &str| l.split_whitespace().nth(3).unwrap_or("").to_owned();
    assert!(
        lines.iter().any(|l| kind_of(l) == "command") && lines.iter().any(|l| kind_of(l) == "goal"),
        "{text}"
    );
    assert!(
        lines
            .iter()
            .all(|l| ["command", "goal"].contains(&kind_of(l).as_str())),
        "only the kinds asked: {text}"
    );
    for l in &lines {
        // `2026-12-23 12:27:48.455  arm-a ...`
        let stamp: Vec<char> = l.chars().take(23).collect();
        let shape: String = stamp
            .iter()
            .map(|c| if c.is_ascii_digit() { '9' } else { *c })
            .collect();
        assert_eq!(shape, "9999-99-99 99:99:99.999", "a local time: {l}");
    }

    // Nothing latched: the reset is refused, with the robot's reason.
    let o = haptic(
        url,
        Some(TOKEN),
        &["reset", "arm-a", "--reason", "checking"],
    )
    .await;
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(
        err(&o).contains("no emergency stop is latched"),
        "{}",
        err(&o)
    );

    // Without a token, a write is refused (1); an unknown kind is bad
    // usage (2), as a bad argument is; a gateway that is not there is
    // unreachable (3).
    let o = haptic(url, None, &["goal", "arm-a", "territory-2", "home"]).await;
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("401"), "{}", err(&o));
    let o = haptic(url, None, &["history", "--kind", "nonsense"]).await;
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).contains("not an event kind"), "{}", err(&o));
    let o = haptic("http://127.0.0.1:1", None, &["robots"]).await;
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert!(err(&o).contains("unreachable"), "{}", err(&o));
    let o = haptic(
        url,
        None,
        &["touch", "arm-a", "stroke", "--from", "x", "--to", "0,0"],
    )
    .await;
    assert_eq!(o.status.code(), Some(2));
    let o = haptic(url, None, &["--help"]).await;
    assert!(
        out(&o).contains("Examples:") && out(&o).contains("Exit codes"),
        "{}",
        out(&o)
    );
    h.stop().await;
    gw.stop().await;
}

/// `--zenoh`: the robots and their events straight from the Zenoh session
/// of the cell (here the gateway's), no HTTP; commanding is refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_zenoh_it_reads_the_robots_and_refuses_to_command_them() {
    let dir = tempfile::tempdir().unwrap();
    let Cell { gw, robot: h, .. } = Cell::with_tared_robot(dir.path(), "arm-a").await;
    let url = format!("http://{}", gw.running.http_addr);
    let url = url.as_str();
    let z = gw.running.locators[0].as_str();

    let o = haptic("", None, &["--zenoh", z, "robots"]).await;
    assert!(o.status.success(), "{}", err(&o));
    let table = out(&o);
    assert!(
        table.lines().any(|l| l.starts_with("arm-a")
            && l.contains("online")
            && l.contains("idle")
            && l.split_whitespace().nth(7) == Some("ok")),
        "{table}"
    );
    let o = haptic("", None, &["--zenoh", z, "--json", "robots"]).await;
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["robots"][0]["id"], "arm-a", "{v}");
    assert_eq!(v["robots"][0]["state"]["robot"], "arm-a", "{v}");
    assert_eq!(v["robots"][0]["state"]["tared"], true, "{v}");

    // A stroke (sent over HTTP): its command, then the goal the gateway
    // sent for it, as the robot publishes them.
    let w = watch_a_stroke(
        url,
        "",
        &[
            "--zenoh",
            z,
            "watch",
            "arm-a",
            "--kind",
            "command,goal",
            "--count",
            "2",
        ],
    )
    .await;
    let lines: Vec<String> = out(&w).lines().map(str::to_owned).collect();
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(
        lines[0].contains("arm-a") && lines[0].contains("command=move_left"),
        "{lines:?}"
    );
    assert!(
        lines[1].contains("goal") && lines[1].contains("state=active"),
        "{lines:?}"
    );

    // Commanding, the history and the configuration are the gateway's:
    // bad usage (2), nothing sent; so is a kind only the history has.
    for args in [
        &["goal", "arm-a", "territory-1"][..],
        &["reset", "arm-a", "--reason", "x"],
        &["history"],
        &["config", "get"],
    ] {
        let mut a = vec!["--zenoh", z];
        a.extend_from_slice(args);
        let o = haptic("", Some(TOKEN), &a).await;
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", err(&o));
        assert!(err(&o).contains("use --url"), "{}", err(&o));
    }
    let o = haptic("", None, &["--zenoh", z, "watch", "--kind", "place"]).await;
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).contains("the gateway's history"), "{}", err(&o));
    // A router that is not there is unreachable (3); an endpoint that is
    // not one is bad usage (2), as is asking both ways at once.
    let o = haptic(url, None, &["--zenoh", z, "robots"]).await;
    assert_eq!(o.status.code(), Some(2), "{}", err(&o));
    assert!(err(&o).contains("cannot be used with"), "{}", err(&o));
    let o = haptic("", None, &["--zenoh", "tcp/127.0.0.1:1", "robots"]).await;
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert!(err(&o).contains("tcp/127.0.0.1:1"), "{}", err(&o));
    let o = haptic("", None, &["--zenoh", "127.0.0.1:7447", "robots"]).await;
    assert_eq!(o.status.code(), Some(2), "{}", err(&o));
    assert!(
        err(&o).starts_with("haptic: --zenoh `127.0.0.1:7447`: an endpoint is"),
        "{}",
        err(&o)
    );

    h.stop().await;
    gw.stop().await;
}

/// A robot that cannot tare (here: it asks for 10 s of quiet, the alarm
/// after 0.5 s) raises an alarm that its state, the gateway's robot view,
/// `/metrics` and `haptic robots` all show, with why and the measured
/// noise; its stops run meanwhile (the property tests in haptic-core).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_that_cannot_tare_raises_an_alarm_everyone_sees() {
    let dir = tempfile::tempdir().unwrap();
    // The cell's shared configuration (the gateway pushes its sensing
    // sections to every robot): 10 s of quiet to tare, the alarm at 0.5 s.
    let mut shared = haptic_proto::config::SharedConfig {
        workspace: haptic_gateway::config::GatewayConfig::default().workspace,
        ..Default::default()
    };
    shared.node.tare.startup_s = 10.0;
    shared.node.tare.alarm_after_s = 0.5;
    std::fs::write(
        dir.path().join("config.json"),
        serde_json::json!({"version": 1, "config": shared}).to_string(),
    )
    .unwrap();
    let gw = Gateway::start(dir.path()).await;
    let h = Harness::launch(
        "arm-alarm",
        |c| {
            c.tare.startup_s = 10.0;
            c.tare.alarm_after_s = 0.5;
        },
        None,
        gw.running.locators.clone(),
    )
    .await;
    let url = format!("http://{}", gw.running.http_addr);
    let client = reqwest::Client::new();
    let view: serde_json::Value = tokio::time::timeout(WAIT, async {
        loop {
            let v: serde_json::Value = client
                .get(format!("{url}/api/v1/robots/arm-alarm"))
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            if v["state"]["health"]["tare"]["alarm"].is_string() {
                return v;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
    })
    .await
    .expect("the alarm in the gateway's robot view");
    let health = &view["state"]["health"];
    let alarm = health["tare"]["alarm"].as_str().unwrap();
    assert!(
        alarm.contains("not tared") && alarm.contains("N per force axis"),
        "{alarm}"
    );
    assert_eq!(health["level"], "error", "{health}");
    assert_eq!(health["tare"]["tared"], false);
    assert_eq!(view["state"]["tared"], false);
    let noise = health["sensors"][0]["channels"][2]["noise"]
        .as_f64()
        .unwrap();
    assert!(
        noise > 0.01 && noise < 0.03,
        "the simulated 0.02 N: {noise}"
    );

    let metrics = client
        .get(format!("{url}/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    for line in [
        "haptic_tare_alarm{robot=\"arm-alarm\"} 1",
        "haptic_sensor_health{robot=\"arm-alarm\"} 2",
        "haptic_tared{robot=\"arm-alarm\"} 0",
    ] {
        assert!(
            metrics.lines().any(|l| l == line),
            "no `{line}` in:\n{metrics}"
        );
    }
    assert!(
        metrics.lines().any(|l| l.starts_with(
            "haptic_sensor_channel_noise{robot=\"arm-alarm\",sensor=\"sensor 1\",channel=\"fz\",unit=\"N\"} 0.0"
        )),
        "{metrics}"
    );

    let o = haptic(&url, None, &["robots"]).await;
    assert!(o.status.success(), "{}", err(&o));
    let table = out(&o);
    let line = table
        .lines()
        .find(|l| l.starts_with("arm-alarm"))
        .unwrap_or_else(|| panic!("{table}"));
    assert_eq!(line.split_whitespace().nth(5), Some("error"), "{line}");
    assert!(line.contains("not tared"), "{line}");
    h.stop().await;
}

/// `haptic teach` and `haptic workspace export|import`: a place taught
/// from where a person pushed the robot, the workspace written to a file
/// and read into a twin cell's gateway, equal (and moved by an offset on
/// request); a slower goal to try the place.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_place_is_taught_exported_and_imported_into_a_twin_cell_from_the_terminal() {
    use crate::support::node::state_until;
    use haptic_proto::config::WorkspaceConfig;
    use haptic_proto::msg::MotionState;
    let dir = tempfile::tempdir().unwrap();
    let Cell {
        gw, robot: h, api, ..
    } = Cell::with_tared_robot(dir.path(), "arm-a").await;
    let url = format!("http://{}", gw.running.http_addr);
    let url = url.as_str();
    let states = h.subscribe(haptic_proto::keys::state("arm-a")).await;
    // Not guided yet: refused with the reason, exit 1.
    let o = haptic(url, Some(TOKEN), &["teach", "arm-a", "bench", "home"]).await;
    assert_eq!(o.status.code(), Some(1), "{}", out(&o));
    assert!(err(&o).contains("not following"), "{}", err(&o));
    // Pushed towards -x and left there; taught once the gateway saw it
    // stand (asked again at each state while it was still stopping).
    h.touch(crate::support::node::push_left(1.0)).await;
    state_until(&states, |s| s.motion == MotionState::Following).await;
    let at = state_until(&states, |s| s.motion == MotionState::Idle)
        .await
        .pose;
    let mut taught = None;
    for _ in 0..100 {
        let o = haptic(url, Some(TOKEN), &["teach", "arm-a", "bench", "home"]).await;
        if o.status.success() {
            taught = Some(out(&o));
            break;
        }
        assert!(err(&o).contains("still stopping"), "{}", err(&o));
        state_until(&states, |_| true).await;
    }
    let taught = taught.expect("taught once the robot stood");
    assert!(
        taught.contains("bench/home (a new territory) at x ")
            && taught.contains("from arm-a; configuration version"),
        "{taught}"
    );
    // Exported: the file is the workspace, the place with who taught it.
    let file = dir.path().join("cell.json");
    let o = haptic(url, None, &["workspace", "export", file.to_str().unwrap()]).await;
    assert!(o.status.success(), "{}", err(&o));
    assert!(
        err(&o).contains("3 territories, 7 places written"),
        "{}",
        err(&o)
    );
    let exported: WorkspaceConfig =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(exported, api.workspace().await.0);
    let bench = exported
        .territories
        .iter()
        .find(|t| t.name == "bench")
        .unwrap();
    // Where the push left it, give or take the push's last millimetre (the
    // gateway may take the place from its last `following` state).
    let d = (0..3)
        .map(|i| (bench.levels[0].position_m[i] - at.position_m[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d < 0.005, "{:?} vs {at:?}", bench.levels[0]);
    assert_eq!(bench.levels[0].taught.as_ref().unwrap().robot, "arm-a");
    // A twin cell's gateway (another directory, no robot yet): imported
    // equal; then again moved by an offset (its robot stands 5 cm further
    // right).
    let twin_dir = tempfile::tempdir().unwrap();
    let twin = Gateway::start(twin_dir.path()).await;
    let twin_url = format!("http://{}", twin.running.http_addr);
    let twin_api = crate::support::api::Api::new(twin_url.clone()).as_holder(TOKEN);
    let o = haptic(
        &twin_url,
        Some(TOKEN),
        &["workspace", "import", file.to_str().unwrap()],
    )
    .await;
    assert!(o.status.success(), "{}", err(&o));
    assert!(
        out(&o).contains("imported: configuration version 2"),
        "{}",
        out(&o)
    );
    assert_eq!(
        twin_api.workspace().await.0,
        exported,
        "the round trip is equal"
    );
    let o = haptic(
        &twin_url,
        Some(TOKEN),
        &[
            "workspace",
            "import",
            file.to_str().unwrap(),
            "--offset-m",
            "0.05,0,0",
        ],
    )
    .await;
    assert!(o.status.success(), "{}", err(&o));
    let moved = twin_api.workspace().await.0;
    for (a, b) in moved
        .territories
        .iter()
        .flat_map(|t| &t.levels)
        .zip(exported.territories.iter().flat_map(|t| &t.levels))
    {
        assert!(
            (a.position_m[0] - b.position_m[0] - 0.05).abs() < 1e-12,
            "{a:?} {b:?}"
        );
        assert_eq!(a.position_m[1..], b.position_m[1..]);
    }
    // Bad input: a file that is not a workspace, an offset that is not x,y,z.
    std::fs::write(dir.path().join("bad.json"), "{\"territories\": 3}").unwrap();
    let bad = dir.path().join("bad.json");
    let o = haptic(
        &twin_url,
        Some(TOKEN),
        &["workspace", "import", bad.to_str().unwrap()],
    )
    .await;
    assert_eq!(o.status.code(), Some(2), "{}", err(&o));
    assert!(err(&o).contains("bad.json: not a workspace"), "{}", err(&o));
    let o = haptic(
        &twin_url,
        Some(TOKEN),
        &[
            "workspace",
            "import",
            file.to_str().unwrap(),
            "--offset-m",
            "1,2",
        ],
    )
    .await;
    assert_eq!(o.status.code(), Some(2), "{}", err(&o));
    // Trying the place slower than the gateway's goals: from territory 1.
    let o = haptic(url, Some(TOKEN), &["goal", "arm-a", "territory-1", "home"]).await;
    assert!(o.status.success(), "{}", err(&o));
    state_until(&states, |s| s.motion == MotionState::ToGoal).await;
    state_until(&states, |s| {
        s.motion == MotionState::Idle && s.goal.is_none()
    })
    .await;
    let o = haptic(
        url,
        Some(TOKEN),
        &["goal", "arm-a", "bench", "home", "--max-speed", "0.04"],
    )
    .await;
    assert!(o.status.success(), "{}", err(&o));
    state_until(&states, |s| s.motion == MotionState::ToGoal).await;
    let mut fastest: f64 = 0.0;
    state_until(&states, |s| {
        let v = s.velocity_mps;
        fastest = fastest.max((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
        s.motion == MotionState::Idle
    })
    .await;
    assert!(fastest > 0.0 && fastest <= 0.04 + 1e-9, "{fastest}");
    twin.stop().await;
    h.stop().await;
    gw.stop().await;
}

/// `haptic foxglove` lends its token to whoever connects, so it listens on
/// loopback only; against a gateway that serves no Foxglove view it says
/// so before listening.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn foxglove_listens_on_loopback_only_and_names_a_gateway_without_the_view() {
    let dir = tempfile::tempdir().unwrap();
    let gw = Gateway::start(dir.path()).await;
    let url = format!("http://{}", gw.running.http_addr);
    let out = haptic(&url, Some(TOKEN), &["foxglove", "--listen", "0.0.0.0:8765"]).await;
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("`0.0.0.0:8765` is not loopback"), "{err}");
    let out = haptic(&url, Some(TOKEN), &["foxglove", "--listen", "127.0.0.1:0"]).await;
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("serves no Foxglove view"), "{err}");
    let out = haptic(&url, Some("wrong"), &["foxglove"]).await;
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("this bearer token is not valid"), "{err}");
    gw.stop().await;
}
