//! A cell across hosts of the test's own (network namespaces, veth pairs
//! on bridges, see `support::netns`): two robot hosts, two gateway hosts
//! and a store host. The cell is provisioned (`haptic_runtime::acl::
//! provision`, as `haptic-gateway provision` does) and every process logs
//! in with its own credentials: each robot host runs the cell's router
//! (`haptic-gateway router`, authentication and the default-deny ACL), its
//! node a client of it; each gateway is a router of its own that listens
//! nowhere and logs in to both robot routers as itself (what `provision`
//! writes for a gateway of a cell with several routers), so losing a
//! gateway's host leaves the robots' routers up. Three networks: the
//! cell's (robots and gateways), the store's (gateways and PostgreSQL) and
//! a management one (the test's HTTP to the gateways), so that a gateway
//! can be cut off from the robots but not from the store, and the other
//! way round.
//!
//! The drills, one after the other on one cell, each with its figure
//! printed (never asserted): the active gateway's host cut off from the
//! robots (it gives way to the gateway that sees them); the active one cut
//! off from the store (it steps down, the other takes over); the standby
//! restarted while the active one serves; the active one hung (SIGSTOP)
//! and killed (kill -9) mid-goal; the store restarted mid-goal. Asserted
//! throughout: the robot stops a goal nobody stands behind, the new active
//! gateway's goals are obeyed under its epoch, and at the end both
//! gateways read the same history, in which every event a node published
//! is once. On a cell of its own, 50 ms of delay (a relay of the test's own
//! in front of each robot's router, since this kernel has no netem) and 5 %
//! loss (nftables) on every link between the robots' and the gateways'
//! hosts: goals go and come back.
//!
//! The gateways reach the robots' routers directly in the drills with cut
//! links, and through the relays only for the delay: a gateway whose link
//! to a robot's router closes and opens again through the relay can stay
//! deaf to that robot (its token kept, its states never again), in 2 to 9
//! of 10 cuts of 2 s (and 2 of 10 of 3.5 s), and in none of 30 cuts
//! without the relay. Subscribing again from the gateway did not bring the
//! states back; issue 25's notes have the figures.

use crate::support::api::Api;
use crate::support::netns::Net;
use crate::support::postgres::Postgres;
use crate::support::procs::Proc;
use crate::support::system::{TOKEN, WAIT, http_base};
use haptic_proto::events::{EventDetail, GoalPhase};
use std::time::{Duration, Instant};

const CELL: &str = "10.77.1";
const STORE: &str = "10.77.2";

/// The cell's router on robot host `host` (the provisioned
/// `router.json5`, listening on every address of the host).
async fn router(net: &Net, host: &str, zenoh: &std::path::Path) -> Proc {
    let mut c = net.command(host, &crate::support::bin("haptic-gateway"));
    c.arg("--zenoh-config")
        .arg(zenoh.join("router.json5"))
        .arg("router");
    let mut p = Proc::spawn_command(&format!("router-{host}"), &mut c, false);
    p.wait_line(WAIT, |l| l.starts_with("Zenoh router")).await;
    p
}

/// The node of `robot` on robot host `host`, logged in as itself to the
/// host's router.
fn robot(net: &Net, host: &str, robot: &str, zenoh: &std::path::Path) -> Proc {
    let mut c = net.command(host, &crate::support::bin("haptic-node"));
    c.args(["run", "--robot-id", robot, "--zenoh-config"])
        .arg(zenoh.join(format!("{robot}.json5")))
        .args(["--connect", "tcp/127.0.0.1:7447"]);
    Proc::spawn_command(robot, &mut c, false)
}

/// A relay on robot host `host` in front of its router (port 7448 to
/// 7447), holding each chunk for a delay set on its standard input: the
/// gateways reach the robots through it.
async fn relay(net: &Net, host: &str, addr: &str) -> Proc {
    let mut c = net.command(host, &crate::support::python());
    c.arg(crate::support::root().join("tests/python/delay_relay.py"))
        .args([&format!("{addr}:7448"), &format!("{addr}:7447"), "0"]);
    let mut p = Proc::spawn_command(&format!("relay-{host}"), &mut c, true);
    p.wait_line(WAIT, |l| l == "relaying").await;
    p
}

/// Sets every relay's delay.
async fn delay(relays: &mut [Proc], ms: u32) {
    for r in relays.iter_mut() {
        r.send_line(&ms.to_string());
        r.wait_line(WAIT, |l| l == format!("delay {ms}")).await;
    }
}

struct Gw {
    proc: Proc,
    api: Api,
    base: String,
}

/// How the gateways reach the robots' routers.
#[derive(Debug, Clone, Copy)]
enum Via {
    /// Their port, 7447.
    Direct,
    /// Each robot host's relay, 7448 (see [`relay`]).
    Relay,
}

impl Via {
    fn port(self) -> u16 {
        match self {
            Via::Direct => 7447,
            Via::Relay => 7448,
        }
    }
}

/// Gateway `id` on host `host` (management address `.{n}`), logged in as
/// itself to both robot routers (through their relays: its provisioned
/// file).
async fn gateway(net: &Net, dir: &std::path::Path, pg: &Postgres, id: &str, n: u8) -> Gw {
    let zenoh = dir.join("zenoh").join(format!("{id}.json5"));
    let dir = dir.join(id);
    std::fs::create_dir_all(&dir).unwrap();
    let toml = format!(
        "gateway_id = {id:?}\ngoal_speed_mps = 0.2\nconfig_store = {:?}\n\
         store = {{ postgres_url = {:?}, lease_s = 0.6, renew_s = 0.1 }}\n\n\
         [http]\nlisten = \"{}.{n}:8080\"\ntoken = {TOKEN:?}\n\n[history]\ndatabase = {:?}\n",
        dir.join("config.json").display().to_string(),
        pg.url,
        net.here(),
        dir.join("history.sqlite").display().to_string(),
    );
    let path = dir.join("gateway.toml");
    std::fs::write(&path, toml).unwrap();
    let mut c = net.command(id, &crate::support::bin("haptic-gateway"));
    c.arg("--config")
        .arg(&path)
        .arg("--zenoh-config")
        .arg(&zenoh);
    let mut proc = Proc::spawn_command(id, &mut c, false);
    let base = http_base(&mut proc).await;
    Gw {
        proc,
        api: Api::new(&base).as_holder(TOKEN),
        base,
    }
}

/// `gw`'s readiness (a gateway that is not ready answers its problem).
async fn ready(gw: &Gw) -> serde_json::Value {
    let r = reqwest::Client::new()
        .get(format!("{}/readyz", gw.base))
        .timeout(Duration::from_secs(2))
        .send()
        .await;
    match r {
        Ok(r) => r.json().await.unwrap_or_default(),
        Err(_) => serde_json::Value::Null,
    }
}

/// Waits until `gw` is `role` (asked again until then, bounded).
async fn role_is(gw: &Gw, role: &str, within: Duration) {
    let deadline = Instant::now() + within;
    loop {
        let r = ready(gw).await;
        if r["role"] == role {
            return;
        }
        assert!(Instant::now() < deadline, "{} not {role}: {r}", gw.base);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A counter of `gw`'s `/metrics`, if it answers.
async fn metric(gw: &Gw, name: &str) -> Option<f64> {
    let text = reqwest::Client::new()
        .get(format!("{}/metrics", gw.base))
        .timeout(Duration::from_secs(2))
        .send()
        .await
        .ok()?
        .text()
        .await
        .ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.trim().parse().ok())
}

/// Waits until `gw` sees `robots` online, tared, their states coming (a
/// state newer than the one it had when asked first: a view kept from
/// before a cut link does not count).
async fn sees(gw: &Gw, robots: &[&str]) {
    sees_within(gw, robots, WAIT).await;
}

async fn sees_within(gw: &Gw, robots: &[&str], within: Duration) {
    let deadline = Instant::now() + within;
    let mut first: std::collections::BTreeMap<String, u64> = Default::default();
    loop {
        let list = gw.api.robots().await.robots;
        let fresh = |id: &str| {
            list.iter().any(|r| {
                r.id == id
                    && r.online
                    && r.state.as_ref().is_some_and(|s| {
                        let seq = s.header.seq;
                        s.tared && first.get(id).is_some_and(|f| seq > *f)
                    })
            })
        };
        if robots.iter().all(|id| fresh(id)) {
            return;
        }
        for r in &list {
            if let Some(s) = &r.state {
                first.entry(r.id.clone()).or_insert(s.header.seq);
            }
        }
        if Instant::now() >= deadline {
            // What reached it without a liveliness token (counted, dropped).
            let strays = metric(gw, "haptic_stray_messages_total").await;
            panic!(
                "{} does not see {robots:?} with states coming: {:?} (the first seq seen: {first:?}; messages about robots never seen online: {strays:?})",
                gw.base,
                list.iter()
                    .map(|r| (
                        &r.id,
                        r.online,
                        r.state.as_ref().map(|s| (s.tared, s.header.seq))
                    ))
                    .collect::<Vec<_>>()
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Asks `gw` for a goal of `robot` until it takes one (a standby, or a
/// robot still being brought up to date, is asked again): its id and when.
async fn goal_taken(gw: &Gw, robot: &str, territory: &str, within: Duration) -> (String, Instant) {
    let deadline = Instant::now() + within;
    loop {
        match gw.api.goal(robot, territory, "home").await {
            Ok(g) => return (g.goal_id, Instant::now()),
            Err(r) => assert!(
                Instant::now() < deadline,
                "{robot}'s goal on {}: {r:?}",
                gw.base
            ),
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Waits until `robot`, as `gw` sees it, has no goal or another than
/// `goal`: the node stopped it (or ended it).
async fn goal_over(gw: &Gw, robot: &str, goal: &str, within: Duration) {
    let deadline = Instant::now() + within;
    loop {
        if let Ok(v) = gw.api.robot(robot).await
            && v.state
                .as_ref()
                .is_some_and(|s| s.goal.as_ref().is_none_or(|g| g.goal_id != goal))
        {
            return;
        }
        assert!(Instant::now() < deadline, "{robot} still runs {goal}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Waits until `robot` runs `goal` (as `gw` sees it): obeyed.
async fn obeyed(gw: &Gw, robot: &str, goal: &str) {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Ok(v) = gw.api.robot(robot).await
            && v.state
                .as_ref()
                .is_some_and(|s| s.goal.as_ref().is_some_and(|g| g.goal_id == goal))
        {
            return;
        }
        assert!(Instant::now() < deadline, "{robot} never ran {goal}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// How `goal` of `robot` ended, as the node said (read from `gw`'s
/// history, once stored there).
async fn ended(gw: &Gw, robot: &str, goal: &str) -> String {
    let deadline = Instant::now() + WAIT;
    loop {
        let events = gw
            .api
            .events(&format!("robot={robot}&kind=goal&limit=1000"))
            .await
            .events;
        if let Some(why) = events.iter().find_map(|e| match &e.event {
            EventDetail::Goal(g)
                if g.goal_id == goal && g.seq.is_some() && g.state != GoalPhase::Active =>
            {
                Some(format!(
                    "{:?}: {}",
                    g.state,
                    g.reason.clone().unwrap_or_default()
                ))
            }
            _ => None,
        }) {
            return why;
        }
        assert!(Instant::now() < deadline, "{goal}'s end never stored");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The cell's hosts, networks, store, robots and relays, before any
/// gateway.
struct Hosts {
    dir: tempfile::TempDir,
    net: Net,
    pg: Postgres,
    arm_a: Proc,
    arm_b: Proc,
    relays: Vec<Proc>,
    /// The cell's routers, one per robot host.
    routers: [Proc; 2],
}

async fn hosts(via: Via) -> Hosts {
    let dir = tempfile::tempdir().unwrap();
    let mut net = Net::new(&["cell", "store", "mgmt"]);
    // The management network is the test process's way in: its /24 is
    // this test's alone (two test processes on one subnet would reach
    // each other's gateways).
    let m = net.here().to_owned();
    for h in ["r1", "r2", "g1", "g2", "db"] {
        net.host(h);
    }
    net.join("r1", "cell", &format!("{CELL}.11/24"));
    net.join("r2", "cell", &format!("{CELL}.12/24"));
    for (g, n) in [("g1", 21), ("g2", 22)] {
        net.join(g, "cell", &format!("{CELL}.{n}/24"));
        net.join(g, "store", &format!("{STORE}.{n}/24"));
        net.join(g, "mgmt", &format!("{m}.{n}/24"));
    }
    net.join("db", "store", &format!("{STORE}.30/24"));
    net.join_here("mgmt", 100);
    let pg = Postgres::start_in(
        Some(&net.ns("db")),
        &format!("{STORE}.30"),
        Some(&format!("{STORE}.0/24")),
    );
    // The cell's Zenoh files: the gateways dial both robot routers
    // (`via`), the nodes are clients of their host's.
    let zenoh = dir.path().join("zenoh");
    let cell = haptic_runtime::acl::Cell {
        gateways: vec!["g1".into(), "g2".into()],
        robots: vec!["arm-a".into(), "arm-b".into()],
        workstations: vec!["ws".into()],
        ..Default::default()
    };
    haptic_runtime::acl::provision(
        &zenoh,
        &cell,
        &["tcp/0.0.0.0:7447".into()],
        &[
            format!("tcp/{CELL}.11:{}", via.port()),
            format!("tcp/{CELL}.12:{}", via.port()),
        ],
    )
    .unwrap();
    let routers = [
        router(&net, "r1", &zenoh).await,
        router(&net, "r2", &zenoh).await,
    ];
    let arm_a = robot(&net, "r1", "arm-a", &zenoh);
    let arm_b = robot(&net, "r2", "arm-b", &zenoh);
    let relays = vec![
        relay(&net, "r1", &format!("{CELL}.11")).await,
        relay(&net, "r2", &format!("{CELL}.12")).await,
    ];
    Hosts {
        dir,
        net,
        pg,
        arm_a,
        arm_b,
        relays,
        routers,
    }
}

/// The cell's two gateways: g1 active, g2 its standby, both seeing both
/// robots.
async fn two_gateways(h: &Hosts) -> (Gw, Gw) {
    let g1 = gateway(&h.net, h.dir.path(), &h.pg, "g1", 21).await;
    role_is(&g1, "active", WAIT).await;
    let g2 = gateway(&h.net, h.dir.path(), &h.pg, "g2", 22).await;
    role_is(&g2, "standby", WAIT).await;
    for gw in [&g1, &g2] {
        sees(gw, &["arm-a", "arm-b"]).await;
    }
    (g1, g2)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cell_across_hosts_survives_cut_links_a_hung_killed_or_restarted_gateway_and_store() {
    let h = hosts(Via::Direct).await;
    let (mut g1, mut g2) = two_gateways(&h).await;
    let Hosts {
        dir,
        net,
        pg,
        mut arm_a,
        mut arm_b,
        mut relays,
        mut routers,
    } = h;
    let zenoh = dir.path().join("zenoh");
    // 0. Between hosts the credentials and the access control hold: from a
    // gateway's host, the official Python client cannot connect to a
    // robot's router without a password or with a wrong one, a
    // workstation's login reads but cannot command, a robot's cannot speak
    // for the other (tests/python/acl_attack.py, as on loopback in
    // system.rs); and nothing it forged reached the robots.
    let mut c = net.command("g2", &crate::support::python());
    c.arg(crate::support::root().join("tests/python/acl_attack.py"))
        .arg(format!("tcp/{CELL}.11:7447"))
        .arg(&zenoh)
        .args(["arm-a", "arm-b"]);
    Proc::spawn_command("python attacker on g2", &mut c, false)
        .checks(Duration::from_secs(60), 7)
        .await;
    let (goal, _) = goal_taken(&g1, "arm-a", "territory-2", WAIT).await;
    obeyed(&g2, "arm-a", &goal).await;
    let forged = g1.api.events("robot=arm-a&limit=1000").await.events;
    assert!(
        forged.iter().all(|e| match &e.event {
            EventDetail::Goal(g) => g.goal_id == goal,
            EventDetail::Emergency(_) => false,
            _ => true,
        }),
        "something forged reached arm-a: {forged:#?}"
    );
    let ids: Vec<String> = g1
        .api
        .robots()
        .await
        .robots
        .into_iter()
        .map(|r| r.id)
        .collect();
    assert_eq!(
        ids,
        ["arm-a", "arm-b"],
        "a forged liveliness token made up a robot"
    );

    // 1. The active gateway's host cut off from the robots, not from the
    // store: the robot stops its goal (no heartbeat), and g1, seeing no
    // robot while g2 sees both, gives way.
    net.link("g1", "cell", false);
    let cut = Instant::now();
    goal_over(&g2, "arm-a", &goal, WAIT).await;
    let stopped = cut.elapsed();
    let why = ended(&g2, "arm-a", &goal).await;
    let (goal, taken) = goal_taken(&g2, "arm-a", "territory-1", Duration::from_secs(20)).await;
    obeyed(&g2, "arm-a", &goal).await;
    eprintln!(
        "g1 cut from the robots -> the robot stopped g1's goal after {stopped:?} ({why}); g2 took a goal after {:?}",
        taken - cut
    );
    net.link("g1", "cell", true);
    sees(&g1, &["arm-a", "arm-b"]).await;
    role_is(&g1, "standby", WAIT).await;

    // 2. The active one (g2) cut off from the store, not from the robots:
    // it steps down, its goal is stopped, g1 takes over.
    goal_over(&g2, "arm-a", &goal, Duration::from_secs(20)).await;
    let (goal, _) = goal_taken(&g2, "arm-a", "territory-2", WAIT).await;
    obeyed(&g2, "arm-a", &goal).await;
    net.link("g2", "store", false);
    let cut = Instant::now();
    goal_over(&g1, "arm-a", &goal, WAIT).await;
    let stopped = cut.elapsed();
    let why = ended(&g1, "arm-a", &goal).await;
    let (goal, taken) = goal_taken(&g1, "arm-a", "territory-1", WAIT).await;
    obeyed(&g1, "arm-a", &goal).await;
    eprintln!(
        "g2 cut from the store -> the robot stopped g2's goal after {stopped:?} ({why}); g1 took a goal after {:?}",
        taken - cut
    );
    net.link("g2", "store", true);
    role_is(&g2, "standby", WAIT).await;
    goal_over(&g1, "arm-a", &goal, Duration::from_secs(20)).await;

    // Both robots to territory 2 (where the later drills start from).
    for robot in ["arm-a", "arm-b"] {
        let (goal, _) = goal_taken(&g1, robot, "territory-2", WAIT).await;
        obeyed(&g1, robot, &goal).await;
        goal_over(&g1, robot, &goal, Duration::from_secs(20)).await;
    }

    // 3. The standby restarted while the active one serves: the active
    // keeps taking goals, and the standby comes back a standby.
    g2.proc.kill9();
    let (goal, _) = goal_taken(&g1, "arm-b", "territory-1", WAIT).await;
    obeyed(&g1, "arm-b", &goal).await;
    let restarted = Instant::now();
    g2 = gateway(&net, dir.path(), &pg, "g2", 22).await;
    role_is(&g2, "standby", WAIT).await;
    sees_within(&g2, &["arm-a", "arm-b"], Duration::from_secs(30)).await;
    eprintln!(
        "g2 restarted -> a standby seeing both robots after {:?}; g1 active throughout",
        restarted.elapsed()
    );
    role_is(&g1, "active", Duration::from_millis(1)).await;
    goal_over(&g1, "arm-b", &goal, Duration::from_secs(20)).await;

    // 4. The active one (g1) hung mid-goal: the robot stops the goal (its
    // heartbeat falls silent), g2 takes over; g1 resumed steps down.
    let (goal, _) = goal_taken(&g1, "arm-a", "territory-1", WAIT).await;
    obeyed(&g2, "arm-a", &goal).await;
    g1.proc.signal("STOP");
    let hung = Instant::now();
    goal_over(&g2, "arm-a", &goal, WAIT).await;
    let stopped = hung.elapsed();
    let why = ended(&g2, "arm-a", &goal).await;
    let (goal, taken) = goal_taken(&g2, "arm-a", "territory-2", WAIT).await;
    obeyed(&g2, "arm-a", &goal).await;
    eprintln!(
        "g1 hung (SIGSTOP) -> the robot stopped its goal after {stopped:?} ({why}); g2 took a goal after {:?}",
        taken - hung
    );
    g1.proc.signal("CONT");
    role_is(&g1, "standby", WAIT).await;

    // 5. The active one (g2) killed mid-goal: the same, g1 takes over.
    goal_over(&g2, "arm-a", &goal, Duration::from_secs(20)).await;
    let (goal, _) = goal_taken(&g2, "arm-a", "territory-1", WAIT).await;
    obeyed(&g1, "arm-a", &goal).await;
    g2.proc.kill9();
    let killed = Instant::now();
    goal_over(&g1, "arm-a", &goal, WAIT).await;
    let stopped = killed.elapsed();
    let why = ended(&g1, "arm-a", &goal).await;
    let (goal, taken) = goal_taken(&g1, "arm-a", "territory-2", WAIT).await;
    obeyed(&g1, "arm-a", &goal).await;
    eprintln!(
        "g2 killed (kill -9) -> the robot stopped its goal after {stopped:?} ({why}); g1 took a goal after {:?}",
        taken - killed
    );
    g2 = gateway(&net, dir.path(), &pg, "g2", 22).await;
    role_is(&g2, "standby", WAIT).await;
    sees_within(&g2, &["arm-a", "arm-b"], Duration::from_secs(30)).await;

    // 6. The store restarted mid-goal: nobody can hold the lease, the
    // robot stops its goal; once the store is back a gateway takes goals.
    goal_over(&g1, "arm-a", &goal, Duration::from_secs(20)).await;
    let (goal, _) = goal_taken(&g1, "arm-a", "territory-1", WAIT).await;
    obeyed(&g2, "arm-a", &goal).await;
    pg.stop();
    let stopped_at = Instant::now();
    goal_over(&g2, "arm-a", &goal, WAIT).await;
    let stopped = stopped_at.elapsed();
    let stopped_goal = goal.clone();
    pg.start_again();
    let back = Instant::now();
    let active = loop {
        if ready(&g1).await["role"] == "active" {
            break &g1;
        }
        if ready(&g2).await["role"] == "active" {
            break &g2;
        }
        assert!(
            back.elapsed() < WAIT,
            "no gateway active after the store came back"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let (goal, taken) = goal_taken(active, "arm-b", "territory-2", WAIT).await;
    obeyed(active, "arm-b", &goal).await;
    let why = ended(active, "arm-a", &stopped_goal).await;
    eprintln!(
        "store stopped -> the robot stopped its goal after {stopped:?} ({why}); restarted -> {} took a goal after {:?}",
        active.base,
        taken - back
    );

    // One history, each node report once, read alike from both.
    goal_over(active, "arm-b", &goal, Duration::from_secs(20)).await;
    let deadline = Instant::now() + WAIT;
    let events = loop {
        let (e1, e2) = (
            g1.api.events("limit=1000").await.events,
            g2.api.events("limit=1000").await.events,
        );
        if e1 == e2 && e1.iter().any(|e| matches!(&e.event, EventDetail::Goal(g) if g.goal_id == goal && g.seq.is_some() && g.state != GoalPhase::Active)) {
            break e1;
        }
        assert!(Instant::now() < deadline, "the gateways' histories differ");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    crate::support::each_node_report_once(&events);
    for p in [&mut g1.proc, &mut g2.proc, &mut arm_a, &mut arm_b]
        .into_iter()
        .chain(relays.iter_mut())
        .chain(routers.iter_mut())
    {
        p.kill9();
    }
    drop(pg);
    drop(net);
}

/// A gateway killed and started again at once, several times: each time it
/// sees both robots (the robots' liveliness tokens may not reach it: Zenoh
/// does not always push them to a router that comes back that quickly, and
/// the gateway then takes them as online by their states, see
/// `gateway/src/witness.rs`). How long each took is printed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gateway_restarted_at_once_sees_every_robot() {
    let h = hosts(Via::Direct).await;
    let (g1, mut g2) = two_gateways(&h).await;
    let mut took = Vec::new();
    for _ in 0..6 {
        g2.proc.kill9();
        let t = Instant::now();
        g2 = gateway(&h.net, h.dir.path(), &h.pg, "g2", 22).await;
        sees_within(&g2, &["arm-a", "arm-b"], Duration::from_secs(10)).await;
        took.push(t.elapsed());
    }
    eprintln!("killed and started again at once, 6 times -> both robots seen after {took:?}");
    // The active one was never disturbed.
    role_is(&g1, "active", Duration::from_millis(1)).await;
}

/// 50 ms of delay each way and 5 % of every packet lost between the
/// robots' and the gateways' hosts (the gateways reach the robots through
/// the relays): goals still go and come back, from the active gateway, and
/// the standby sees them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goals_go_and_come_back_over_delay_and_loss() {
    let mut h = hosts(Via::Relay).await;
    let (g1, g2) = two_gateways(&h).await;
    delay(&mut h.relays, 50).await;
    for host in ["r1", "r2", "g1", "g2"] {
        h.net.loss(host, "cell", 5);
    }
    let t = Instant::now();
    for (robot, to) in [("arm-a", "territory-2"), ("arm-b", "territory-2")] {
        let (goal, _) = goal_taken(&g1, robot, to, WAIT).await;
        obeyed(&g1, robot, &goal).await;
        obeyed(&g2, robot, &goal).await;
        goal_over(&g1, robot, &goal, Duration::from_secs(20)).await;
    }
    eprintln!(
        "50 ms delay and 5 % loss on the cell's links -> two goals sent and run to their end in {:?}",
        t.elapsed()
    );
    for host in ["r1", "r2", "g1", "g2"] {
        h.net.loss(host, "cell", 0);
    }
    delay(&mut h.relays, 0).await;

    role_is(&g1, "active", Duration::from_millis(1)).await;
}
