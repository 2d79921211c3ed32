//! Hosts of the test's own: network namespaces (`ip netns`, iproute2),
//! each joined to one or more networks by a veth pair whose other end is
//! on a bridge in a switch namespace. Addresses are on the test's own
//! subnets only, nothing routes out, and everything is deleted when the
//! [`Net`] is dropped. A link is cut with `ip link set ... down` and mended
//! with `up`; loss is made with nftables (`numgen random`), since this
//! kernel has no `netem`.

use std::process::Command;

/// Runs `ip args` (as root), asserting it worked.
fn ip(args: &[&str]) {
    run("ip", args);
}

fn run(tool: &str, args: &[&str]) {
    let out = Command::new(tool)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{tool}: {e}"));
    assert!(
        out.status.success(),
        "{tool} {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// How many [`Net`]s can live at once on this machine, across test
/// processes: each leases one number below this.
const LEASES: u32 = 250;

/// Leases a number below [`LEASES`] that no other living [`Net`], in this
/// process or another, holds: the lock of its file in the temporary
/// directory is held until the returned file is closed. A number whose
/// namespaces or subnet are still there (left by a test that was killed)
/// is skipped.
fn lease() -> (u32, std::fs::File) {
    let here = String::from_utf8_lossy(
        &Command::new("ip")
            .args(["-o", "addr"])
            .output()
            .expect("ip -o addr")
            .stdout,
    )
    .into_owned();
    let namespaces = String::from_utf8_lossy(
        &Command::new("ip")
            .args(["netns", "list"])
            .output()
            .expect("ip netns list")
            .stdout,
    )
    .into_owned();
    for n in 0..LEASES {
        let path = std::env::temp_dir().join(format!("haptic-netns-{n}.lock"));
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if file.try_lock().is_ok()
            && !here.contains(&format!(" {}.", Net::subnet_of(n)))
            && !namespaces.contains(&format!("{}-", Net::tag_of(n)))
        {
            return (n, file);
        }
    }
    panic!("all {LEASES} network leases are taken: are that many tests running?");
}

/// A set of hosts and the networks between them.
pub struct Net {
    /// Unique on this machine while the `Net` lives (leased): namespaces
    /// are `<tag>-<host>`.
    tag: String,
    /// The /24 of this `Net`'s own (leased with the tag), for the links to
    /// the test process: see [`Net::here`].
    here: String,
    /// Holds the lease.
    _lease: std::fs::File,
    switch: String,
    hosts: Vec<String>,
    /// Veth ends in this test's own (the root) namespace.
    root_links: Vec<String>,
}

impl Net {
    /// A switch with one bridge per name in `networks`.
    pub fn new(networks: &[&str]) -> Net {
        let (n, lease) = lease();
        let tag = Net::tag_of(n);
        let switch = format!("{tag}-sw");
        ip(&["netns", "add", &switch]);
        let net = Net {
            tag,
            here: Net::subnet_of(n),
            _lease: lease,
            switch,
            hosts: Vec::new(),
            root_links: Vec::new(),
        };
        for b in networks {
            ip(&["-n", &net.switch, "link", "add", b, "type", "bridge"]);
            ip(&["-n", &net.switch, "link", "set", b, "up"]);
        }
        net
    }

    fn tag_of(n: u32) -> String {
        format!("hx{n}")
    }

    fn subnet_of(n: u32) -> String {
        format!("10.78.{n}")
    }

    /// The first three numbers of a /24 (`10.78.n`) that is this `Net`'s
    /// alone on the machine: the root namespace, where the test process
    /// runs, is shared by every test process, so a network the test joins
    /// ([`Net::join_here`]) must be on a subnet no other test uses.
    pub fn here(&self) -> &str {
        &self.here
    }

    /// The namespace of `host`.
    pub fn ns(&self, host: &str) -> String {
        format!("{}-{host}", self.tag)
    }

    /// A new host, its loopback up.
    pub fn host(&mut self, host: &str) {
        let ns = self.ns(host);
        ip(&["netns", "add", &ns]);
        ip(&["-n", &ns, "link", "set", "lo", "up"]);
        self.hosts.push(ns);
    }

    /// Joins `host` to `network` with address `cidr` (e.g. `10.77.1.21/24`)
    /// on its interface named after the network.
    pub fn join(&self, host: &str, network: &str, cidr: &str) {
        self.plug(
            network,
            Some(&self.ns(host)),
            &format!("{host}-{network}"),
            network,
            cidr,
        );
    }

    /// Joins the test process itself (the root namespace) to `network`, as
    /// address `n` of [`Net::here`] (the one network it may join).
    pub fn join_here(&mut self, network: &str, n: u8) {
        assert!(
            self.root_links.is_empty(),
            "one network joins the test process"
        );
        let cidr = format!("{}.{n}/24", self.here);
        let here = format!("{}{network}", self.tag);
        let here = here[..here.len().min(15)].to_owned();
        self.plug(&here, None, &format!("here-{network}"), network, &cidr);
        self.root_links.push(here);
    }

    /// A veth pair: `end` (in namespace `ns`, or here) with address `cidr`,
    /// `port` on `network`'s bridge; both up.
    fn plug(&self, end: &str, ns: Option<&str>, port: &str, network: &str, cidr: &str) {
        let mut add = vec!["link", "add", "name", end];
        if let Some(ns) = ns {
            add.extend(["netns", ns]);
        }
        add.extend(["type", "veth", "peer", "name", port, "netns", &self.switch]);
        ip(&add);
        ip(&["-n", &self.switch, "link", "set", port, "master", network]);
        ip(&["-n", &self.switch, "link", "set", port, "up"]);
        let on = |args: &[&str]| match ns {
            Some(ns) => ip(&[&["-n", ns], args].concat()),
            None => ip(args),
        };
        on(&["addr", "add", cidr, "dev", end]);
        on(&["link", "set", end, "up"]);
    }

    /// Cuts `host` off `network` (its interface down), or mends the link.
    pub fn link(&self, host: &str, network: &str, up: bool) {
        ip(&[
            "-n",
            &self.ns(host),
            "link",
            "set",
            network,
            if up { "up" } else { "down" },
        ]);
    }

    /// Drops `percent` % of what `host` sends on `network`, at random
    /// (nftables' `numgen`); 0 removes the rule.
    pub fn loss(&self, host: &str, network: &str, percent: u32) {
        let ns = self.ns(host);
        let nft = |rule: &str| {
            run("ip", &["netns", "exec", &ns, "nft", rule]);
        };
        if percent == 0 {
            nft("delete table inet haptic_loss");
            return;
        }
        nft("add table inet haptic_loss");
        nft("add chain inet haptic_loss out { type filter hook output priority 0 ; }");
        nft(&format!(
            "add rule inet haptic_loss out oifname \"{network}\" numgen random mod 100 < {percent} drop"
        ));
    }

    /// `program` to be run on `host`.
    pub fn command(&self, host: &str, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.ns(host)]).arg(program);
        c
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for ns in self.hosts.iter().chain(std::iter::once(&self.switch)) {
            let _ = Command::new("ip").args(["netns", "del", ns]).output();
        }
        for l in &self.root_links {
            let _ = Command::new("ip").args(["link", "del", l]).output();
        }
    }
}
