//! A private PostgreSQL cluster for one test (Debian's `postgresql`
//! package, installed by `tests/setup.sh`): its own data directory and
//! socket directory, on a free loopback port, trust authentication for
//! local connections, stopped (immediately) when dropped. `initdb` refuses
//! to run as root: the cluster runs as the `postgres` user.

use std::path::{Path, PathBuf};
use std::process::Command;

pub struct Postgres {
    dir: tempfile::TempDir,
    bin: PathBuf,
    /// The network namespace (a test's host) it runs in, if not here.
    ns: Option<String>,
    /// The server's options (port, socket directory, listen address).
    options: String,
    /// `postgresql://postgres@127.0.0.1:<port>/haptic`
    pub url: String,
}

/// The newest installed major version's binaries.
fn bin_dir() -> PathBuf {
    let root = Path::new("/usr/lib/postgresql");
    let mut majors: Vec<u32> = std::fs::read_dir(root)
        .unwrap_or_else(|e| panic!("{}: {e} (run tests/setup.sh)", root.display()))
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .collect();
    majors.sort_unstable();
    let major = majors.last().expect("a PostgreSQL version installed");
    root.join(major.to_string()).join("bin")
}

/// Runs `tool` as the `postgres` user, on host `ns` if given.
fn as_postgres(ns: Option<&str>, bin: &Path, tool: &str, args: &[&str]) {
    let mut c = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns, "runuser"]);
            c
        }
        None => Command::new("runuser"),
    };
    let out = c
        .args(["-u", "postgres", "--"])
        .arg(bin.join(tool))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{tool}: {e}"));
    assert!(
        out.status.success(),
        "{tool} {args:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Postgres {
    /// On loopback, here.
    pub fn start() -> Postgres {
        Postgres::start_in(None, "127.0.0.1", None)
    }

    /// On host `ns` (a network namespace), listening on `addr`, and
    /// trusting clients from `clients` (a CIDR such as `10.77.2.0/24`)
    /// besides loopback.
    pub fn start_in(ns: Option<&str>, addr: &str, clients: Option<&str>) -> Postgres {
        let bin = bin_dir();
        let dir = tempfile::Builder::new()
            .prefix("haptic-pg-")
            .tempdir()
            .unwrap();
        let path = dir.path().display().to_string();
        let chown = Command::new("chown")
            .args(["-R", "postgres:postgres", &path])
            .status()
            .unwrap();
        assert!(chown.success());
        let data = format!("{path}/data");
        as_postgres(
            ns,
            &bin,
            "initdb",
            &["-D", &data, "-A", "trust", "-U", "postgres"],
        );
        if let Some(cidr) = clients {
            let hba = format!("{data}/pg_hba.conf");
            let mut rules = std::fs::read_to_string(&hba).unwrap();
            rules.push_str(&format!("host all all {cidr} trust\n"));
            std::fs::write(&hba, rules).unwrap();
        }
        // A free port here is free on a host of the test's own too.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let options = format!("-p {port} -k {path} -c listen_addresses={addr} -c fsync=off");
        let log = format!("{path}/log");
        as_postgres(
            ns,
            &bin,
            "pg_ctl",
            &["-D", &data, "-o", &options, "-l", &log, "-w", "start"],
        );
        let port_s = port.to_string();
        as_postgres(
            ns,
            &bin,
            "createdb",
            &["-h", addr, "-p", &port_s, "-U", "postgres", "haptic"],
        );
        Postgres {
            dir,
            bin,
            ns: ns.map(str::to_owned),
            options,
            url: format!("postgresql://postgres@{addr}:{port}/haptic"),
        }
    }
}

impl Postgres {
    fn data(&self) -> String {
        self.dir.path().join("data").display().to_string()
    }

    /// Stops the server at once (clients' connections are cut, as a crash
    /// of its host would).
    pub fn stop(&self) {
        as_postgres(
            self.ns.as_deref(),
            &self.bin,
            "pg_ctl",
            &["-D", &self.data(), "-m", "immediate", "-w", "stop"],
        );
    }

    /// Starts it again, same port, same data (after [`Postgres::stop`]).
    pub fn start_again(&self) {
        let log = self.dir.path().join("log").display().to_string();
        as_postgres(
            self.ns.as_deref(),
            &self.bin,
            "pg_ctl",
            &[
                "-D",
                &self.data(),
                "-o",
                &self.options,
                "-l",
                &log,
                "-w",
                "start",
            ],
        );
    }
}

impl Drop for Postgres {
    fn drop(&mut self) {
        let data = self.dir.path().join("data").display().to_string();
        let mut c = match &self.ns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns, "runuser"]);
                c
            }
            None => Command::new("runuser"),
        };
        let _ = c
            .args(["-u", "postgres", "--"])
            .arg(self.bin.join("pg_ctl"))
            .args(["-D", &data, "-m", "immediate", "-w", "stop"])
            .output();
    }
}
