//! Hosts of the test's own: network namespaces (`ip netns`, iproute2),
//! each joined to one or more networks by a veth pair whose other end is
//! on a bridge in a switch namespace. Addresses are on the test's own
//! subnets only, nothing routes out, and everything is deleted when the
//! [`Net`] is dropped. A link is cut with `ip link set ... down` and mended
//! with `up`; loss is made with nftables (`numgen random`), since this
//! kernel has no `netem`.

use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

static NEXT: AtomicU32 = AtomicU32::new(0);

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

/// A set of hosts and the networks between them.
pub struct Net {
    /// Unique per test: namespaces are `<tag>-<host>`.
    tag: String,
    switch: String,
    hosts: Vec<String>,
    /// Veth ends in this test's own (the root) namespace.
    root_links: Vec<String>,
}

impl Net {
    /// A switch with one bridge per name in `networks`.
    pub fn new(networks: &[&str]) -> Net {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tag = format!("hx{}{n}", std::process::id() % 100_000);
        let switch = format!("{tag}-sw");
        ip(&["netns", "add", &switch]);
        let net = Net {
            tag,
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

    /// Joins the test process itself (the root namespace) to `network`.
    pub fn join_here(&mut self, network: &str, cidr: &str) {
        let here = format!("{}{network}", self.tag);
        let here = here[..here.len().min(15)].to_owned();
        self.plug(&here, None, &format!("here-{network}"), network, cidr);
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
