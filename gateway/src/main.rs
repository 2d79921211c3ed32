//! `haptic-gateway`: the shared workspace brain.

use anyhow::{Context, Result};
use clap::{CommandFactory, FromArgMatches, Parser};
use haptic_gateway::config::GatewayConfig;
use haptic_gateway::runtime::{GatewayOptions, Running, run, where_to_look};
use haptic_proto::api::Role;
use haptic_runtime::zenoh::ZenohArgs;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// The haptic gateway: watches every robot node on Zenoh, turns their
/// gesture commands into goals in the shared workspace, keeps the event
/// history and serves the HTTP API and the dashboard.
///
/// Without `--listen` or `--zenoh-config`, its Zenoh session listens on
/// tcp/127.0.0.1:7447 (loopback, the Zenoh default port).
#[derive(Debug, Parser)]
#[command(
    version,
    after_help = "Examples:\n  haptic-gateway                                   loopback only: HTTP on 127.0.0.1:8080, Zenoh on tcp/127.0.0.1:7447\n  HAPTIC_TOKEN=secret haptic-gateway --config config/gateway.toml \\\n      --zenoh-config config/zenoh/client.json5 --connect tcp/router:7447 --http-listen 0.0.0.0:8080"
)]
struct Cli {
    /// Gateway configuration (TOML); the paper's two territories when omitted.
    #[arg(long, short = 'c', value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where the HTTP API listens, an IP address and port such as
    /// 127.0.0.1:8080 (overrides `http.listen`).
    #[arg(long, value_name = "ADDR")]
    http_listen: Option<String>,
    /// Serve the live Foxglove view (WebSocket, read-only) on this IP
    /// address and port, such as 127.0.0.1:8765 (overrides
    /// `foxglove.listen`).
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<String>,
    #[command(flatten)]
    zenoh: ZenohArgs,
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Debug, clap::Subcommand)]
#[expect(clippy::large_enum_variant, reason = "parsed once, at start")]
enum Cmd {
    /// People's API tokens (`http.tokens_file`): stored as SHA-256 hashes;
    /// a new token is printed once, on stdout.
    #[command(
        subcommand,
        after_help = "Examples:\n  haptic-gateway token add alice --role operator --file /etc/haptic/tokens.toml\n  haptic-gateway token list --file /etc/haptic/tokens.toml\n  haptic-gateway token remove alice --file /etc/haptic/tokens.toml"
    )]
    Token(TokenCmd),
    /// Copies a SQLite history (the `history.database` of a gateway that
    /// ran alone) into the cell's shared store: `[store] postgres_url` and
    /// `cell` of `--config`. The file is only read; an event imported
    /// before is not imported again.
    #[command(
        after_help = "Example:\n  haptic-gateway --config /etc/haptic/gateway.toml import-history /var/lib/haptic/history.sqlite"
    )]
    ImportHistory {
        /// The SQLite history file.
        #[arg(value_name = "FILE")]
        file: PathBuf,
    },
    /// Runs one of the cell's Zenoh routers until SIGINT or SIGTERM, from
    /// `--zenoh-config` (the provisioned `router.json5`) and `--listen`
    /// (this host's address): for a host with no `zenohd`, such as each
    /// robot host of a cell whose hosts each have a router.
    #[command(
        after_help = "Example (on each robot host):\n  haptic-gateway --zenoh-config /etc/haptic/zenoh/router.json5 --listen tcp/0.0.0.0:7447 router"
    )]
    Router,
    /// Writes a cell's Zenoh files: the router's configuration with
    /// user/password authentication and a default-deny access control list
    /// (only gateways command robots, each robot speaks only for itself,
    /// workstations only read), the password dictionary, and one client
    /// configuration per user, with a random password (files mode 0600).
    /// On a provisioned directory, `--add-robot`, `--add-workstation`,
    /// `--add-gateway` or `--remove` changes one user: only its files, the
    /// router's dictionary and rules change (restart the router to load
    /// them); run it whole again to renew every password. With
    /// `--ros2-domain` the robots' ROS 2 topics cross the router too,
    /// under the same rules.
    #[command(
        after_help = "Examples:\n  haptic-gateway provision --out /etc/haptic/zenoh --gateway gateway-1 \\\n      --robot robot-1 --robot robot-2 --workstation ws-1 \\\n      --listen tcp/0.0.0.0:7447 --connect tcp/router.local:7447\n  haptic-gateway provision --out /etc/haptic/zenoh --gateway gateway-1 --robot robot-1 \\\n      --ros2-domain 0 --ros2-user arm-pc --ros2-user-topic /arm --ros2-user-topic /tf \\\n      (robot-1's ROS 2 topics; arm-pc runs the arm's ROS stack, publishing under /arm and /tf)\n  zenohd -c /etc/haptic/zenoh/router.json5        (or haptic-gateway --zenoh-config .../router.json5)\n  haptic-node run --robot-id robot-1 --zenoh-config /etc/haptic/zenoh/robot-1.json5\n  haptic-gateway provision --out /etc/haptic/zenoh --add-robot robot-3   (then restart the router)\n  haptic-gateway provision --out /etc/haptic/zenoh --remove ws-1"
    )]
    #[command(group(clap::ArgGroup::new("change").args(["add_robot", "add_workstation", "add_gateway", "remove"])
        .conflicts_with_all(["gateways", "robots", "workstations", "sensor_drivers", "ros2_domain",
            "ros2_servo_topic", "ros2_users", "ros2_user_topics", "listen", "connect", "cert_days"])))]
    Provision {
        /// The directory to write into (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// A gateway id (repeatable; at least one).
        #[arg(
            long = "gateway",
            value_name = "ID",
            required_unless_present = "change"
        )]
        gateways: Vec<String>,
        /// A robot id (repeatable; at least one).
        #[arg(long = "robot", value_name = "ID", required_unless_present = "change")]
        robots: Vec<String>,
        /// A workstation name: a read-only user (repeatable).
        #[arg(long = "workstation", value_name = "NAME")]
        workstations: Vec<String>,
        /// A robot whose sensors an external driver publishes, as user
        /// `sensor-<robot>` (repeatable).
        #[arg(long = "sensor-driver", value_name = "ROBOT")]
        sensor_drivers: Vec<String>,
        /// The robots speak ROS 2 on this domain (their `[ros2]` with the
        /// default namespace, `/haptic/<robot>`): each may publish only
        /// there and on the servo topic, the gateways only goal poses.
        #[arg(long, value_name = "ID")]
        ros2_domain: Option<u32>,
        /// The robots' `ros2.servo_topic`, when not MoveIt Servo's
        /// `/servo_node/delta_twist_cmds` (implies `--ros2-domain 0` unless
        /// given).
        #[arg(long, value_name = "TOPIC")]
        ros2_servo_topic: Option<String>,
        /// A machine of the ROS stack (an arm's driver, MoveIt): it reads
        /// and writes the ROS domain, except haptic's `/haptic` names
        /// (repeatable; implies `--ros2-domain 0` unless given).
        #[arg(long = "ros2-user", value_name = "NAME")]
        ros2_users: Vec<String>,
        /// What the ROS users may publish and serve: this ROS name and
        /// everything under it (repeatable, never under `/haptic`).
        /// Without it they may write the whole domain but `/haptic`'s
        /// names, which a wildcard put still reaches.
        #[arg(long = "ros2-user-topic", value_name = "TOPIC")]
        ros2_user_topics: Vec<String>,
        /// Where the router listens (repeatable).
        #[arg(long, value_name = "ENDPOINT", default_value = "tcp/0.0.0.0:7447")]
        listen: Vec<String>,
        /// Where the clients find the router (repeatable). Several are the
        /// cell's routers, one per host: gateways and workstations then
        /// log in to every one, the others to the first that answers.
        #[arg(long, value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
        connect: Vec<String>,
        /// With `tls/` endpoints: how long the certificates are valid, days
        /// (1 to 3650).
        #[arg(long, value_name = "DAYS", default_value_t = haptic_runtime::acl::tls::DEFAULT_CERT_DAYS)]
        cert_days: u32,
        /// Adds this robot to the cell provisioned in DIR.
        #[arg(long, value_name = "ID")]
        add_robot: Option<String>,
        /// Adds this workstation (a read-only user) to the cell in DIR.
        #[arg(long, value_name = "NAME")]
        add_workstation: Option<String>,
        /// Adds this gateway to the cell in DIR.
        #[arg(long, value_name = "ID")]
        add_gateway: Option<String>,
        /// Removes this user (of any kind; a robot takes its sensor driver
        /// with it) from the cell in DIR, deleting its files.
        #[arg(long, value_name = "NAME")]
        remove: Option<String>,
    },
    /// Renews one user's certificate (or the router's, as `router`) in a
    /// cell provisioned with `tls/` endpoints, signed by the cell's
    /// authority (`ca.key` in DIR): only that user's `.pem` and `.key`
    /// change; every other file and every password stay.
    #[command(
        after_help = "Example:\n  haptic-gateway renew-certificate --out /etc/haptic/zenoh robot-1 --cert-days 365"
    )]
    RenewCertificate {
        /// The cell's directory, as given to `provision --out`.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The user (or `router`).
        user: String,
        /// How long the new certificate is valid, days (1 to 3650).
        #[arg(long, value_name = "DAYS", default_value_t = haptic_runtime::acl::tls::DEFAULT_CERT_DAYS)]
        cert_days: u32,
    },
}

#[derive(Debug, clap::Subcommand)]
enum TokenCmd {
    /// Gives NAME a new token with ROLE (replacing any token NAME had).
    Add {
        /// 1 to 64 characters among A-Z a-z 0-9 _ - . @
        name: String,
        /// viewer (reads), operator (goals, resets, touches) or admin (also
        /// the configuration).
        #[arg(long)]
        role: Role,
        /// The tokens file (created if missing, mode 0600).
        #[arg(long, value_name = "FILE")]
        file: PathBuf,
    },
    /// Takes NAME's token away.
    Remove {
        name: String,
        #[arg(long, value_name = "FILE")]
        file: PathBuf,
    },
    /// The names and roles in the file (never the tokens).
    List {
        #[arg(long, value_name = "FILE")]
        file: PathBuf,
    },
}

fn token(cmd: TokenCmd) -> Result<()> {
    use haptic_gateway::people;
    match cmd {
        TokenCmd::Add { name, role, file } => {
            let token = people::add(&file, &name, role)?;
            eprintln!(
                "{name} ({role}) added to {} (a running gateway takes it within a second); their token (shown only now):",
                file.display()
            );
            writeln!(std::io::stdout(), "{token}")?;
        }
        TokenCmd::Remove { name, file } => {
            if !people::remove(&file, &name)? {
                anyhow::bail!("no `{name}` in {}", file.display());
            }
            eprintln!(
                "{name} removed from {} (a running gateway refuses the token and ends its streams within a second)",
                file.display()
            );
        }
        TokenCmd::List { file } => {
            for (name, role) in people::list(&file)? {
                writeln!(std::io::stdout(), "{name}\t{role}")?;
            }
        }
    }
    Ok(())
}

/// Where the gateway listens when neither `--listen` nor a Zenoh
/// configuration file says otherwise: loopback, the Zenoh default port.
const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

fn main() -> ExitCode {
    haptic_runtime::init_logging("info");
    let cmd = haptic_runtime::zenoh::default_listen_help(Cli::command(), DEFAULT_LISTEN);
    let cli = match Cli::from_arg_matches(&cmd.get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    match start(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn start(cli: Cli) -> Result<()> {
    match cli.command {
        Some(Cmd::Token(cmd)) => return token(cmd),
        Some(Cmd::Provision {
            out,
            gateways,
            robots,
            workstations,
            sensor_drivers,
            ros2_domain,
            ros2_servo_topic,
            ros2_users,
            ros2_user_topics,
            listen,
            connect,
            cert_days,
            add_robot,
            add_workstation,
            add_gateway,
            remove,
        }) => {
            use haptic_runtime::acl::Change;
            let change = add_robot
                .map(Change::AddRobot)
                .or(add_workstation.map(Change::AddWorkstation))
                .or(add_gateway.map(Change::AddGateway))
                .or(remove.map(Change::Remove));
            if let Some(change) = change {
                let done = haptic_runtime::acl::amend(&out, &change)?;
                let mut o = std::io::stdout().lock();
                for (user, path) in &done.added {
                    writeln!(o, "added    {user}  {}", path.display())?;
                }
                for user in &done.removed {
                    writeln!(o, "removed  {user}")?;
                }
                writeln!(
                    o,
                    "router   {}  (restart the cell's routers to load the new users and rules)",
                    done.router.display()
                )?;
                return Ok(());
            }
            let on = ros2_domain.is_some()
                || ros2_servo_topic.is_some()
                || !ros2_users.is_empty()
                || !ros2_user_topics.is_empty();
            let ros2 = on.then(|| {
                let default = haptic_runtime::acl::RosCell::default();
                haptic_runtime::acl::RosCell {
                    domain_id: ros2_domain.unwrap_or(default.domain_id),
                    servo_topic: ros2_servo_topic.unwrap_or(default.servo_topic),
                    users: ros2_users,
                    user_topics: ros2_user_topics,
                }
            });
            let cell = haptic_runtime::acl::Cell {
                gateways,
                robots,
                workstations,
                sensor_drivers,
                ros2,
            };
            let done =
                haptic_runtime::acl::provision_with(&out, &cell, &listen, &connect, cert_days)?;
            let mut o = std::io::stdout().lock();
            let w = done
                .clients
                .iter()
                .map(|(u, _)| u.len())
                .max()
                .unwrap_or(0)
                .max(6);
            writeln!(o, "{:<w$}  {}", "router", done.router.display())?;
            for (user, path) in done.clients {
                writeln!(o, "{user:<w$}  {}", path.display())?;
            }
            return Ok(());
        }
        Some(Cmd::RenewCertificate {
            out,
            user,
            cert_days,
        }) => {
            let path = haptic_runtime::acl::renew_certificate(&out, &user, cert_days)?;
            writeln!(
                std::io::stdout(),
                "{user}'s certificate renewed, valid {cert_days} days: {} (restart its session to use it)",
                path.display()
            )?;
            return Ok(());
        }
        Some(Cmd::Router) => {
            let config = cli.zenoh.to_config(DEFAULT_LISTEN)?;
            // Zenoh needs tokio's multi-thread scheduler.
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .context("starting the async runtime")?;
            let ready = |zid: String, at: Vec<String>| {
                let mut o = std::io::stdout().lock();
                let _ = writeln!(o, "Zenoh router {zid} listening on {}", at.join(" "));
                let _ = o.flush();
            };
            rt.block_on(haptic_runtime::zenoh::router(
                config,
                ready,
                haptic_runtime::shutdown_signal(),
            ))?;
            return Ok(());
        }
        Some(Cmd::ImportHistory { file }) => {
            let config = GatewayConfig::load(cli.config.as_deref())?;
            config.validate()?;
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .context("starting the async runtime")?;
            let (read, new) =
                rt.block_on(haptic_gateway::runtime::history::import(&config, &file))?;
            writeln!(
                std::io::stdout(),
                "{read} events read from {}, {new} new in cell `{}`",
                file.display(),
                config.store.cell
            )?;
            return Ok(());
        }
        None => {}
    }
    let mut config = GatewayConfig::load(cli.config.as_deref())?;
    if let Some(addr) = &cli.http_listen {
        haptic_gateway::config::check_listen(addr)
            .map_err(|m| anyhow::anyhow!("--http-listen: {m}"))?;
        config.http.listen = addr.clone();
    }
    if let Some(addr) = &cli.foxglove {
        haptic_gateway::config::check_listen(addr)
            .map_err(|m| anyhow::anyhow!("--foxglove: {m}"))?;
        config.foxglove.listen = Some(addr.clone());
    }
    config.validate()?;
    // Clients' sockets and the Zenoh session share the open-files limit.
    if let Some(n) = haptic_runtime::raise_open_files_limit() {
        tracing::info!(open_files = n, "open-files limit");
    }
    let opts = GatewayOptions {
        config,
        zenoh: cli.zenoh.to_config(DEFAULT_LISTEN)?,
        token: None,
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel::<Running>();
    rt.spawn(async move {
        if let Ok(r) = ready_rx.await {
            // Where to look, on stdout (tests read the `HTTP API` line).
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "haptic-gateway ready");
            for line in where_to_look(&r.http_base, &r.locators, r.foxglove_addr) {
                let _ = writeln!(out, "{line}");
            }
            let _ = out.flush();
        }
    });
    rt.block_on(run(opts, Some(ready_tx), haptic_runtime::shutdown_signal()))?;
    Ok(())
}
