//! Writing a cell's Zenoh files ([`provision`]), and changing them later
//! one user at a time ([`amend`], [`renew_certificate`]): the router's
//! configuration (listen endpoints, the password dictionary, the ACL), one
//! client configuration per user, with TLS the cell's certificates, and the
//! cell's manifest (`cell.json`: its users and endpoints, what [`amend`]
//! starts from).

use super::{AclError, Cell, access_control, tls};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What [`provision`] wrote.
#[derive(Debug, Clone)]
pub struct Provisioned {
    /// The router's configuration (ACL, and the dictionary of passwords).
    pub router: PathBuf,
    /// Each user's client configuration, by user name.
    pub clients: Vec<(String, PathBuf)>,
}

impl Provisioned {
    /// The client configuration of `user`.
    pub fn client(&self, user: &str) -> Option<&Path> {
        self.clients
            .iter()
            .find(|(u, _)| u == user)
            .map(|(_, p)| p.as_path())
    }
}

/// What a cell's directory was provisioned with (`cell.json`): [`amend`]
/// reads it to change one user.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    pub cell: Cell,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// How long a new certificate is valid, days (with TLS).
    pub cert_days: u32,
}

/// The manifest's file name in a cell's directory.
const MANIFEST: &str = "cell.json";
/// The password dictionary's.
const DICTIONARY: &str = "users.txt";
/// The hosts the router's certificate names, one a line (for renewing it).
const ROUTER_HOSTS: &str = "router-hosts.txt";

/// Writes a cell's Zenoh files into `dir`: `router.json5` (listening on
/// `listen`, authentication and the ACL), `users.txt` (one `user:password`
/// per line, read only by the router), one `<user>.json5` per user with
/// its own credentials, and `cell.json` (the cell and its endpoints, for
/// [`amend`]). Passwords are random (24 bytes, hex); the files holding them
/// are mode 0600. Run again to rotate every password; [`amend`] adds or
/// removes one user and leaves the others' files as they are.
///
/// With one `connect` endpoint every user is a client of that router. With
/// several, they are the cell's routers (each host its own, say, running
/// `router.json5`): gateways and workstations, who need every robot, dial
/// all of them (no router dials another: see `dials_every_router`); robots, sensor drivers and ROS
/// users stay clients of the first that answers (give a host's own with
/// `--connect`).
///
/// With `tls/` endpoints the cell speaks Zenoh over mutual TLS: `provision`
/// also writes a certificate authority of the cell's own (`ca.pem`, its key
/// `ca.key`), the router's certificate (`router.pem`, `router.key`, naming
/// every host of `listen` and `connect`) and one per user (`<user>.pem`,
/// `<user>.key`, its common name the user name), each valid `cert_days`
/// ([`tls::CERT_DAYS`]); keys are mode 0600. The ACL then asks for both the
/// password's user name and the certificate's common name
/// ([`super::Subject::cert_common_names`]), and the router closes a link
/// when its peer's certificate expires. [`renew_certificate`] renews one
/// user's.
pub fn provision(
    dir: &Path,
    cell: &Cell,
    listen: &[String],
    connect: &[String],
) -> Result<Provisioned, AclError> {
    provision_with(dir, cell, listen, connect, tls::DEFAULT_CERT_DAYS)
}

/// Whether these endpoints ask for TLS: all `tls/`, or none.
fn speaks_tls(listen: &[String], connect: &[String]) -> Result<bool, AclError> {
    let all: Vec<&String> = listen.iter().chain(connect).collect();
    let tls = all.iter().any(|e| e.starts_with("tls/"));
    match all.iter().find(|e| e.starts_with("tls/") != tls) {
        Some(e) if tls => Err(AclError::MixedTransports((*e).clone())),
        _ => Ok(tls),
    }
}

/// A manifest checked before anything is written: its users, its ACL and
/// whether it speaks TLS, worked out once for everything written from it.
struct Checked {
    users: Vec<(String, &'static str)>,
    acl: super::AccessControl,
    tls: bool,
}

impl Manifest {
    fn check(&self) -> Result<Checked, AclError> {
        Ok(Checked {
            users: self.cell.users()?,
            acl: access_control(&self.cell)?,
            tls: speaks_tls(&self.listen, &self.connect)?,
        })
    }
}

fn write_error(path: &Path) -> impl FnOnce(std::io::Error) -> AclError + use<> {
    let path = path.to_path_buf();
    move |source| AclError::Write { path, source }
}

fn read(dir: &Path, name: &str) -> Result<String, AclError> {
    let path = dir.join(name);
    std::fs::read_to_string(&path).map_err(|source| AclError::Read { path, source })
}

/// [`provision`], with certificates valid `cert_days` when the endpoints
/// are TLS.
pub fn provision_with(
    dir: &Path,
    cell: &Cell,
    listen: &[String],
    connect: &[String],
    cert_days: u32,
) -> Result<Provisioned, AclError> {
    let manifest = Manifest {
        cell: cell.clone(),
        listen: listen.to_vec(),
        connect: connect.to_vec(),
        cert_days,
    };
    let checked = manifest.check()?;
    std::fs::create_dir_all(dir).map_err(write_error(dir))?;
    let authority = if checked.tls {
        let ca = tls::Authority::create(cert_days)?;
        let ca_path = dir.join("ca.pem");
        write_file(&ca_path, &ca.certificate_pem, false).map_err(write_error(&ca_path))?;
        let key_path = dir.join("ca.key");
        write_file(&key_path, &ca.key_pem, true).map_err(write_error(&key_path))?;
        let mut hosts: Vec<String> = listen
            .iter()
            .chain(connect)
            .filter_map(|e| tls::endpoint_host(e))
            .collect();
        hosts.sort();
        hosts.dedup();
        if hosts.is_empty() {
            hosts.push("localhost".into());
        }
        let router = ca.issue("router", &hosts, cert_days)?;
        write_issued(dir, "router", &router)?;
        let hosts_path = dir.join(ROUTER_HOSTS);
        write_file(&hosts_path, &(hosts.join("\n") + "\n"), false)
            .map_err(write_error(&hosts_path))?;
        Some(ca)
    } else {
        None
    };
    let mut passwords = BTreeMap::new();
    let mut clients = Vec::new();
    for (user, kind) in &checked.users {
        let password = new_password()?;
        clients.push((
            user.clone(),
            write_user(dir, &manifest, user, kind, &password, authority.as_ref())?,
        ));
        passwords.insert(user.clone(), password);
    }
    let router = write_router(dir, &manifest, checked, &passwords)?;
    Ok(Provisioned { router, clients })
}

/// A change to a provisioned cell, one user at a time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Change {
    AddRobot(String),
    AddWorkstation(String),
    AddGateway(String),
    /// A user of any kind; a robot takes its sensor driver with it.
    Remove(String),
}

/// What [`amend`] changed.
#[derive(Debug, Clone)]
pub struct Amended {
    /// The router's configuration, rewritten (dictionary and rules).
    pub router: PathBuf,
    /// The new users' client configurations.
    pub added: Vec<(String, PathBuf)>,
    /// The users removed (their files deleted).
    pub removed: Vec<String>,
}

/// Adds or removes one user of the cell provisioned into `dir` (its
/// `cell.json`): a new user gets a password, a client configuration and
/// with TLS a certificate signed by the cell's authority (`ca.key`); a
/// removed one's files are deleted. The router's dictionary, its rules
/// (`router.json5`) and `cell.json` are rewritten; every other user's
/// files and password stay as they were. The router reads its dictionary
/// and rules when it starts: restart it (the cell's sessions reconnect).
pub fn amend(dir: &Path, change: &Change) -> Result<Amended, AclError> {
    let text = read(dir, MANIFEST).map_err(|e| match e {
        AclError::Read { path, source } if source.kind() == std::io::ErrorKind::NotFound => {
            AclError::NoManifest(path)
        }
        e => e,
    })?;
    let mut manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| AclError::BadManifest {
            path: dir.join(MANIFEST),
            why: e.to_string(),
        })?;
    let mut passwords = BTreeMap::new();
    for (n, line) in read(dir, DICTIONARY)?.lines().enumerate() {
        let (user, password) = line.split_once(':').ok_or_else(|| AclError::BadManifest {
            path: dir.join(DICTIONARY),
            why: format!("line {}: not `user:password`", n + 1),
        })?;
        passwords.insert(user.to_owned(), password.to_owned());
    }
    let before: BTreeMap<String, &str> = manifest.cell.users()?.into_iter().collect();
    let cell = &mut manifest.cell;
    match change {
        Change::AddRobot(id) => cell.robots.push(id.clone()),
        Change::AddWorkstation(name) => cell.workstations.push(name.clone()),
        Change::AddGateway(id) => cell.gateways.push(id.clone()),
        Change::Remove(name) => {
            if !before.contains_key(name) {
                return Err(AclError::NoSuchUser(name.clone()));
            }
            let mut lists = vec![&mut cell.gateways, &mut cell.robots, &mut cell.workstations];
            if let Some(ros) = &mut cell.ros2 {
                lists.push(&mut ros.users);
            }
            for list in lists {
                list.retain(|n| n != name);
            }
            cell.sensor_drivers
                .retain(|r| r != name && super::sensor_user(r) != *name);
        }
    }
    let checked = manifest.check()?;
    let authority = if checked.tls {
        Some(authority(dir)?)
    } else {
        None
    };
    let mut added = Vec::new();
    for (user, kind) in &checked.users {
        if !before.contains_key(user) {
            let password = new_password()?;
            let path = write_user(dir, &manifest, user, kind, &password, authority.as_ref())?;
            added.push((user.clone(), path));
            passwords.insert(user.clone(), password);
        }
    }
    let mut removed = Vec::new();
    for user in before.keys() {
        if !checked.users.iter().any(|(u, _)| u == user) {
            for file in [
                format!("{user}.json5"),
                format!("{user}.pem"),
                format!("{user}.key"),
            ] {
                let path = dir.join(file);
                match std::fs::remove_file(&path) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(AclError::Write { path, source: e });
                    }
                    _ => {}
                }
            }
            passwords.remove(user);
            removed.push(user.clone());
        }
    }
    let router = write_router(dir, &manifest, checked, &passwords)?;
    Ok(Amended {
        router,
        added,
        removed,
    })
}

/// 24 random bytes, hex.
fn new_password() -> Result<String, AclError> {
    let mut raw = [0u8; 24];
    getrandom::fill(&mut raw).map_err(|e| AclError::Random(e.to_string()))?;
    Ok(raw.iter().map(|b| format!("{b:02x}")).collect())
}

/// `user`'s client configuration (and with TLS its certificate, signed by
/// `authority`), written into `dir`.
fn write_user(
    dir: &Path,
    manifest: &Manifest,
    user: &str,
    kind: &str,
    password: &str,
    authority: Option<&tls::Authority>,
) -> Result<PathBuf, AclError> {
    let connect = &manifest.connect;
    let dials = connect.len() > 1 && dials_every_router(kind);
    let mut client = json!({
        "mode": if dials { "router" } else { "client" },
        "connect": {
            "endpoints": connect,
            "timeout_ms": -1,
            "exit_on_failure": false,
            "retry": { "period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2.0 },
        },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "auth": { "usrpwd": { "user": user, "password": password } },
            "link": { "tx": { "lease": 3000, "keep_alive": 4 } },
        },
    });
    if let Some(ca) = authority {
        let issued = ca.issue(user, &[], manifest.cert_days)?;
        write_issued(dir, user, &issued)?;
        client["transport"]["link"]["tls"] = json!({
            "root_ca_certificate": dir.join("ca.pem").display().to_string(),
            "connect_certificate": dir.join(format!("{user}.pem")).display().to_string(),
            "connect_private_key": dir.join(format!("{user}.key")).display().to_string(),
            // Without it the client sends no certificate.
            "enable_mtls": true,
            "verify_name_on_connect": true,
            "close_link_on_expiration": true,
        });
    }
    let how = if dials {
        // A router of its own that nobody can reach: it has no
        // dictionary and no access control, so it must not listen.
        client["listen"] = json!({ "endpoints": [] });
        "a router of its own that listens nowhere and logs in to every router of the cell"
    } else {
        "a client of the cell's router"
    };
    let path = dir.join(format!("{user}.json5"));
    let text = format!(
        "// The Zenoh session of {kind} `{user}` (haptic-gateway provision), {how}: keep it private.\n{}\n",
        serde_json::to_string_pretty(&client).unwrap_or_default()
    );
    write_private(&path, &text).map_err(write_error(&path))?;
    Ok(path)
}

/// The router's dictionary (`passwords`, in the order of `checked`'s
/// users), its configuration (`checked`'s ACL) and the manifest, written
/// into `dir`.
fn write_router(
    dir: &Path,
    manifest: &Manifest,
    checked: Checked,
    passwords: &BTreeMap<String, String>,
) -> Result<PathBuf, AclError> {
    let Checked {
        users,
        mut acl,
        tls,
    } = checked;
    if tls {
        // Both names must match: the password's and the certificate's.
        for s in &mut acl.subjects {
            s.cert_common_names = s.usernames.clone();
        }
    }
    // In the order of the cell's users.
    let dictionary: String = users
        .iter()
        .filter_map(|(u, _)| passwords.get(u).map(|p| format!("{u}:{p}\n")))
        .collect();
    let users_path = dir.join(DICTIONARY);
    write_private(&users_path, &dictionary).map_err(write_error(&users_path))?;
    let mut router = json!({
        "mode": "router",
        "listen": { "endpoints": manifest.listen },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "auth": { "usrpwd": { "dictionary_file": users_path.display().to_string() } },
            "link": { "tx": { "lease": 3000, "keep_alive": 4,
                "queue": { "congestion_control": { "block": { "wait_before_close": 250000 } } } } },
        },
        "access_control": acl.to_json(),
    });
    if tls {
        router["transport"]["link"]["tls"] = json!({
            "root_ca_certificate": dir.join("ca.pem").display().to_string(),
            "listen_certificate": dir.join("router.pem").display().to_string(),
            "listen_private_key": dir.join("router.key").display().to_string(),
            "enable_mtls": true,
            "close_link_on_expiration": true,
        });
    }
    let router_path = dir.join("router.json5");
    let text = format!(
        "// The cell's Zenoh router (haptic-gateway provision): authentication and a default-deny ACL.\n// zenohd -c {0}, or haptic-gateway --zenoh-config {0}\n{1}\n",
        router_path.display(),
        serde_json::to_string_pretty(&router).unwrap_or_default()
    );
    write_private(&router_path, &text).map_err(write_error(&router_path))?;
    let manifest_path = dir.join(MANIFEST);
    let text = serde_json::to_string_pretty(manifest).unwrap_or_default() + "\n";
    write_file(&manifest_path, &text, false).map_err(write_error(&manifest_path))?;
    Ok(router_path)
}

/// Whether a user of this kind ([`Cell::users`]) reaches every robot of a
/// cell with several routers by dialing each of them: gateways and
/// workstations do. Authentication is one-way (the router that accepts a
/// link learns who opened it; the opener learns nothing), so a router can
/// enforce the ACL only on links it accepted: the cell's routers never dial
/// each other, and whoever needs all of them logs in to each, under its own
/// rules. Traffic between two routers through such a user's router is
/// checked under that user's rules too, so it carries only what that user
/// may send (a robot's data does not cross from one router to another).
fn dials_every_router(kind: &str) -> bool {
    matches!(kind, "gateway" | "workstation")
}

fn write_private(path: &Path, text: &str) -> std::io::Result<()> {
    write_file(path, text, true)
}

/// Writes `text` to `path`, mode 0600 when `private` (also when the file
/// was there before with another mode), 0644 otherwise.
fn write_file(path: &Path, text: &str, private: bool) -> std::io::Result<()> {
    let mode = if private { 0o600 } else { 0o644 };
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(mode);
    }
    let mut f = options.open(path)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        f.set_permissions(std::fs::Permissions::from_mode(mode))?;
    }
    f.write_all(text.as_bytes())?;
    f.sync_all()
}

/// `<name>.pem` (its certificate) and `<name>.key` (mode 0600) in `dir`.
fn write_issued(dir: &Path, name: &str, issued: &tls::Issued) -> Result<(), AclError> {
    for (path, text, private) in [
        (
            dir.join(format!("{name}.pem")),
            &issued.certificate_pem,
            false,
        ),
        (dir.join(format!("{name}.key")), &issued.key_pem, true),
    ] {
        write_file(&path, text, private).map_err(|source| AclError::Write {
            path: path.clone(),
            source,
        })?;
    }
    Ok(())
}

/// Renews `user`'s certificate in a cell provisioned with TLS into `dir`,
/// valid `cert_days`, signed by the cell's authority (`ca.pem`, `ca.key`):
/// only `<user>.pem` and `<user>.key` change, every other file and every
/// password stay. The user's session picks the new files up when it next
/// opens its link (restart it).
pub fn renew_certificate(dir: &Path, user: &str, cert_days: u32) -> Result<PathBuf, AclError> {
    if user != "router" && !dir.join(format!("{user}.json5")).is_file() {
        return Err(AclError::NoSuchUser(user.to_owned()));
    }
    let ca = authority(dir)?;
    let hosts = if user == "router" {
        // The names it was provisioned with, one a line.
        read(dir, ROUTER_HOSTS)?
            .lines()
            .map(str::to_owned)
            .filter(|l| !l.is_empty())
            .collect()
    } else {
        Vec::new()
    };
    let issued = ca.issue(user, &hosts, cert_days)?;
    write_issued(dir, user, &issued)?;
    Ok(dir.join(format!("{user}.pem")))
}

/// The cell's authority, from `ca.pem` and `ca.key` in `dir`.
fn authority(dir: &Path) -> Result<tls::Authority, AclError> {
    let key = dir.join("ca.key");
    Ok(tls::Authority::load(
        &read(dir, "ca.pem")?,
        &read(dir, "ca.key")?,
        &key.display().to_string(),
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::acl::tests::cell;
    use serde_json::Value;

    #[test]
    fn with_tls_endpoints_every_user_gets_a_certificate_and_the_acl_asks_for_both_names() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let p = provision_with(
            d,
            &cell(),
            &["tls/0.0.0.0:7447".into()],
            &["tls/router.local:7447".into(), "tls/10.0.0.2:7447".into()],
            30,
        )
        .unwrap();
        let mode = |name: &str| {
            std::fs::metadata(d.join(name))
                .unwrap()
                .permissions()
                .mode()
                & 0o777
        };
        for key in ["ca.key", "router.key", "robot-1.key", "gateway-1.key"] {
            assert_eq!(mode(key), 0o600, "{key}");
        }
        assert_eq!(mode("ca.pem"), 0o644);
        assert_eq!(
            std::fs::read_to_string(d.join("router-hosts.txt")).unwrap(),
            "10.0.0.2\nrouter.local\n"
        );
        // Zenoh reads every file as configuration.
        let router = zenoh::Config::from_file(&p.router).unwrap();
        let get = |c: &zenoh::Config, key: &str| -> Value {
            serde_json::from_str(&c.get_json(key).unwrap()).unwrap()
        };
        assert_eq!(get(&router, "transport/link/tls/enable_mtls"), json!(true));
        assert_eq!(
            get(&router, "transport/link/tls/close_link_on_expiration"),
            json!(true)
        );
        let subjects = get(&router, "access_control/subjects");
        for s in subjects.as_array().unwrap() {
            assert_eq!(s["usernames"], s["cert_common_names"], "{s}");
        }
        let robot = zenoh::Config::from_file(p.client("robot-1").unwrap()).unwrap();
        assert_eq!(
            get(&robot, "transport/link/tls/connect_certificate"),
            json!(d.join("robot-1.pem").display().to_string())
        );
        for key in ["verify_name_on_connect", "enable_mtls"] {
            assert_eq!(
                get(&robot, &format!("transport/link/tls/{key}")),
                json!(true),
                "{key}"
            );
        }
        // One user renewed: only its files change.
        let before = |name: &str| std::fs::read(d.join(name)).unwrap();
        let (r1_pem, r2_pem, ca, dict) = (
            before("robot-1.pem"),
            before("robot-2.pem"),
            before("ca.pem"),
            before("users.txt"),
        );
        renew_certificate(d, "robot-1", 365).unwrap();
        assert_ne!(before("robot-1.pem"), r1_pem);
        assert_eq!(
            (before("robot-2.pem"), before("ca.pem"), before("users.txt")),
            (r2_pem, ca, dict)
        );
        renew_certificate(d, "router", 365).unwrap();
        let e = renew_certificate(d, "nobody", 365).unwrap_err().to_string();
        assert!(e.contains("`nobody` is not a user"), "{e}");
        let e = renew_certificate(d, "robot-1", 0).unwrap_err().to_string();
        assert!(e.contains("1 to 3650"), "{e}");
        // A cell is all TLS or all TCP.
        let e = provision(
            d,
            &cell(),
            &["tls/0.0.0.0:7447".into()],
            &["tcp/10.0.0.1:7447".into()],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("tcp/10.0.0.1:7447"), "{e}");
        // Without TLS, no certificate and no common names.
        let plain = tempfile::tempdir().unwrap();
        let p = provision(
            plain.path(),
            &cell(),
            &["tcp/0.0.0.0:7447".into()],
            &["tcp/10.0.0.1:7447".into()],
        )
        .unwrap();
        assert!(!plain.path().join("ca.pem").exists());
        let router = std::fs::read_to_string(&p.router).unwrap();
        assert!(!router.contains("cert_common_names"));
    }

    #[test]
    fn with_several_routers_gateways_and_workstations_dial_every_one_and_listen_nowhere() {
        let dir = tempfile::tempdir().unwrap();
        let routers = [
            "tcp/10.0.0.1:7447".to_owned(),
            "tcp/10.0.0.2:7447".to_owned(),
        ];
        let p = provision(dir.path(), &cell(), &["tcp/0.0.0.0:7447".into()], &routers).unwrap();
        let session = |user: &str| {
            let c = zenoh::Config::from_file(p.client(user).unwrap()).unwrap();
            let get =
                |key: &str| -> Value { serde_json::from_str(&c.get_json(key).unwrap()).unwrap() };
            (
                get("mode"),
                get("listen/endpoints"),
                get("connect/endpoints"),
            )
        };
        for user in ["gateway-1", "ws-1"] {
            assert_eq!(
                session(user),
                (json!("router"), json!([]), json!(routers)),
                "{user}"
            );
        }
        for user in ["robot-1", "sensor-robot-2", "ros-pc"] {
            let (mode, _, connect) = session(user);
            assert_eq!((mode, connect), (json!("client"), json!(routers)), "{user}");
        }
        // With one router, everyone is its client.
        let one = provision(
            dir.path(),
            &cell(),
            &["tcp/0.0.0.0:7447".into()],
            &routers[..1],
        )
        .unwrap();
        let c = zenoh::Config::from_file(one.client("gateway-1").unwrap()).unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"client\"");
    }

    #[test]
    fn provisioned_files_hold_private_random_passwords_and_load_in_zenoh() {
        let dir = tempfile::tempdir().unwrap();
        let p = provision(
            dir.path(),
            &cell(),
            &["tcp/127.0.0.1:0".into()],
            &["tcp/127.0.0.1:7447".into()],
        )
        .unwrap();
        let users = std::fs::read_to_string(dir.path().join("users.txt")).unwrap();
        assert_eq!(users.lines().count(), 6);
        let mut passwords: Vec<&str> = users
            .lines()
            .map(|l| l.split(':').nth(1).unwrap())
            .collect();
        passwords.dedup();
        assert_eq!(passwords.len(), 6);
        for (_, path) in &p.clients {
            zenoh::Config::from_file(path).unwrap();
        }
        zenoh::Config::from_file(&p.router).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(dir.path().join("users.txt"))
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o077, 0, "{mode:o}");
        }
    }

    /// Every file of `dir`, by name.
    fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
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
    }

    #[test]
    fn a_user_added_or_removed_changes_only_its_files_and_the_routers() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        provision(
            d,
            &cell(),
            &["tls/0.0.0.0:7447".into()],
            &["tls/router.local:7447".into()],
        )
        .unwrap();
        let before = files(d);
        let done = amend(d, &Change::AddRobot("robot-3".into())).unwrap();
        assert_eq!(done.added.len(), 1);
        let after = files(d);
        let router_files = ["users.txt", "router.json5", "cell.json"];
        for (name, bytes) in &before {
            if !router_files.contains(&name.as_str()) {
                assert_eq!(after.get(name), Some(bytes), "{name} changed");
            }
        }
        let new: Vec<&String> = after.keys().filter(|n| !before.contains_key(*n)).collect();
        assert_eq!(new, ["robot-3.json5", "robot-3.key", "robot-3.pem"]);
        // The others keep their passwords; the new one has its own.
        let dictionary = |files: &BTreeMap<String, Vec<u8>>| -> BTreeMap<String, String> {
            String::from_utf8(files["users.txt"].clone())
                .unwrap()
                .lines()
                .map(|l| {
                    let (u, p) = l.split_once(':').unwrap();
                    (u.to_owned(), p.to_owned())
                })
                .collect()
        };
        let (old, now) = (dictionary(&before), dictionary(&after));
        for (u, p) in &old {
            assert_eq!(now.get(u), Some(p), "{u}");
        }
        assert_eq!(now.len(), old.len() + 1);
        // The router's rules know it, with both names; Zenoh reads it all.
        let router = zenoh::Config::from_file(&done.router).unwrap();
        let acl: Value = serde_json::from_str(&router.get_json("access_control").unwrap()).unwrap();
        let subject = acl["subjects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["usernames"] == json!(["robot-3"]))
            .expect("robot-3's subject");
        assert_eq!(subject["cert_common_names"], json!(["robot-3"]));
        assert!(
            acl["rules"]
                .as_array()
                .unwrap()
                .iter()
                .any(|r| r["id"] == "robot_robot-3_in_publish")
        );
        zenoh::Config::from_file(d.join("robot-3.json5")).unwrap();

        // Removing a robot takes its sensor driver (and both files) away.
        let done = amend(d, &Change::Remove("robot-2".into())).unwrap();
        assert_eq!(done.removed, ["robot-2", "sensor-robot-2"]);
        let left = files(d);
        for gone in ["robot-2.json5", "robot-2.pem", "sensor-robot-2.key"] {
            assert!(!left.contains_key(gone), "{gone}");
        }
        assert!(!String::from_utf8_lossy(&left["users.txt"]).contains("robot-2"));
        assert_eq!(left["robot-1.json5"], before["robot-1.json5"]);
        let manifest: Manifest = serde_json::from_slice(&left["cell.json"]).unwrap();
        assert_eq!(manifest.cell.robots, ["robot-1", "robot-3"]);
        assert!(manifest.cell.sensor_drivers.is_empty());

        // Refused, naming what is wrong; nothing written.
        let e = amend(d, &Change::Remove("nobody".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`nobody` is not a user"), "{e}");
        let e = amend(d, &Change::AddWorkstation("robot-1".into())).unwrap_err();
        assert!(
            matches!(e, AclError::Duplicate(ref u) if u == "robot-1"),
            "{e}"
        );
        let e = amend(d, &Change::AddRobot("a/b".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a/b"), "{e}");
        let e = amend(d, &Change::Remove("gateway-1".into())).unwrap_err();
        assert!(matches!(e, AclError::Empty), "{e}");
        assert_eq!(files(d), left);
        let empty = tempfile::tempdir().unwrap();
        let e = amend(empty.path(), &Change::AddRobot("r".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cell.json: no such file"), "{e}");

        // Over TCP there is no certificate to issue.
        let plain = tempfile::tempdir().unwrap();
        provision(
            plain.path(),
            &cell(),
            &["tcp/0.0.0.0:7447".into()],
            &["tcp/10.0.0.1:7447".into()],
        )
        .unwrap();
        let done = amend(plain.path(), &Change::AddWorkstation("ws-2".into())).unwrap();
        assert_eq!(done.added[0].0, "ws-2");
        assert!(!plain.path().join("ws-2.pem").exists());
    }
}
