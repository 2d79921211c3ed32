//! A gateway in-process, HTTP on a free loopback port, and a wait on its
//! events.

use crate::support::api::Api;
use crate::support::node::Harness;
use haptic_gateway::config::GatewayConfig;
use haptic_gateway::people;
use haptic_gateway::runtime::{GatewayOptions, Running, run};
use haptic_proto::api::Role;
use haptic_proto::events::StoredEvent;
use haptic_runtime::zenoh::ZenohArgs;
use std::time::Duration;
use tokio::sync::{broadcast, oneshot};
use tokio::time::timeout;

pub const WAIT: Duration = Duration::from_secs(10);

pub const TOKEN: &str = "test-token";

pub struct Gateway {
    pub running: Running,
    /// Tokens of the people in its tokens file: an operator, a viewer.
    pub alice: String,
    pub vic: String,
    stop: Option<oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Gateway {
    /// A gateway with its history in `dir`, HTTP on a free loopback port.
    pub async fn start(dir: &std::path::Path) -> Gateway {
        Gateway::start_with(dir, |_| {}).await
    }

    /// The same, its configuration changed by `edit` first.
    pub async fn start_with(
        dir: &std::path::Path,
        edit: impl FnOnce(&mut GatewayConfig),
    ) -> Gateway {
        let (ready_tx, ready_rx) = oneshot::channel();
        let (stop_tx, stop_rx) = oneshot::channel::<()>();
        let mut config = GatewayConfig::default();
        config.http.listen = "127.0.0.1:0".into();
        config.history.database = dir.join("history.sqlite").display().to_string();
        config.config_store = dir.join("config.json").display().to_string();
        let tokens = dir.join("tokens.toml");
        let alice = people::add(&tokens, "alice", Role::Operator).unwrap();
        let vic = people::add(&tokens, "vic", Role::Viewer).unwrap();
        config.http.tokens_file = Some(tokens.display().to_string());
        edit(&mut config);
        let opts = GatewayOptions {
            config,
            zenoh: ZenohArgs::default().to_config("tcp/127.0.0.1:0").unwrap(),
            token: Some(TOKEN.into()),
        };
        let task = tokio::spawn(async move {
            run(opts, Some(ready_tx), async {
                let _ = stop_rx.await;
            })
            .await
            .unwrap();
        });
        let running = timeout(WAIT, ready_rx).await.unwrap().unwrap();
        Gateway {
            running,
            alice,
            vic,
            stop: Some(stop_tx),
            task: Some(task),
        }
    }

    pub async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.task.take() {
            timeout(WAIT, t).await.unwrap().unwrap();
        }
    }
}

/// The next history event `pick` accepts.
pub async fn event(
    rx: &mut broadcast::Receiver<StoredEvent>,
    pick: impl Fn(&StoredEvent) -> bool,
) -> StoredEvent {
    timeout(WAIT, async {
        loop {
            let e = rx.recv().await.unwrap();
            eprintln!("EV {} {:?}", e.robot, e.event);
            if pick(&e) {
                return e;
            }
        }
    })
    .await
    .expect("the awaited gateway event did not come")
}

/// The URL of `path` on the gateway's HTTP API.
pub fn url(gw: &Gateway, path: &str) -> String {
    format!("http://{}{path}", gw.running.http_addr)
}

/// A gateway in-process with one simulated robot it has seen come
/// online and take the shared configuration (so that it takes goals):
/// `let cell = Cell::with_tared_robot(dir.path(), "arm-a").await;`
pub struct Cell {
    pub gw: Gateway,
    /// Its history events, from before the robot came online.
    pub events: broadcast::Receiver<StoredEvent>,
    pub robot: Harness,
    /// Its HTTP API, as the holder of the gateway's own token.
    pub api: Api,
}

impl Cell {
    /// Robot `robot` online at the gateway (not yet tared).
    pub async fn with_robot(dir: &std::path::Path, robot: &str) -> Cell {
        Cell::with_robot_where(dir, robot, |_| {}).await
    }

    /// The same, the gateway's configuration changed by `edit` first.
    pub async fn with_robot_where(
        dir: &std::path::Path,
        robot: &str,
        edit: impl FnOnce(&mut GatewayConfig),
    ) -> Cell {
        let gw = Gateway::start_with(dir, edit).await;
        let mut events = gw.running.events.subscribe();
        let h = Harness::launch(robot, |_| {}, None, gw.running.locators.clone()).await;
        event(&mut events, |e| {
            e.kind() == haptic_proto::events::EventKind::Presence && e.robot == robot
        })
        .await;
        event(&mut events, |e| {
            matches!(&e.event, haptic_proto::events::EventDetail::Config(c)
                if c.acknowledged.get(robot).is_some_and(|r| r.accepted))
        })
        .await;
        let api = Api::new(url(&gw, "")).as_holder(TOKEN);
        Cell {
            gw,
            events,
            robot: h,
            api,
        }
    }

    /// The same, the robot tared.
    pub async fn with_tared_robot(dir: &std::path::Path, robot: &str) -> Cell {
        let cell = Cell::with_robot(dir, robot).await;
        cell.robot.tared().await;
        cell
    }
}
