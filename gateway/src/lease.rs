//! Which gateway of a cell is active, as the shared store's lease says
//! (pure: the runtime's `runtime::lease` asks the store and hands the
//! outcomes here, with the local time it asked at).
//!
//! One row per cell holds the holder, its URL, its epoch and the lease's
//! expiry on the store's clock. The holder renews it every `renew_s`; any
//! gateway takes it over once it has expired, with a new epoch (above the
//! last one and at least the store's time in ms). A holder counts itself
//! active only until `lease_s` after it *sent* its last successful renewal
//! (its local clock, so never later than the store lets another take
//! over): a holder that is hung, cut off from the store or slow steps down
//! by itself, and the nodes' fence refuses whatever it still sends.

/// The lease settings (`[store]` in the gateway's configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaseParams {
    /// How long a claim holds, s.
    pub lease_s: f64,
    /// How often the holder renews it (and a standby tries to take it), s.
    pub renew_s: f64,
}

/// The active gateway of the cell, as a standby sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Leader {
    pub id: String,
    /// Its HTTP API, where writes go.
    pub url: String,
    pub epoch: u64,
    /// Until its lease expires, s (negative: expired, not yet taken over).
    pub expires_in_s: f64,
}

/// What asking the store gave.
#[derive(Debug, Clone, PartialEq)]
pub enum Claim {
    /// This gateway holds the lease with `epoch` (renewed, or taken).
    Won { epoch: u64 },
    /// Another holds it.
    Held(Leader),
    /// Another gateway of the cell sees more robots online than this one
    /// (this one is cut off from some): it may not renew or take the lease.
    Outseen { by: String, theirs: u64, mine: u64 },
    /// The store could not be asked (unreachable, too slow): why.
    Failed(String),
}

/// This gateway's role.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    /// It holds the lease with this epoch: it answers writes and commands
    /// the robots.
    Active { epoch: u64 },
    /// It serves reads; writes go to the leader, when known; `why` says
    /// why it is not active.
    Standby { leader: Option<Leader>, why: String },
}

impl Role {
    pub fn epoch(&self) -> Option<u64> {
        match self {
            Role::Active { epoch } => Some(*epoch),
            Role::Standby { .. } => None,
        }
    }
}

/// The lease as this gateway knows it.
#[derive(Debug, Clone)]
pub struct Lease {
    params: LeaseParams,
    role: Role,
    /// While active: active until this local time, s.
    valid_until: f64,
    /// The local time the lease was last renewed or taken, s.
    renewed_t: Option<f64>,
}

impl Lease {
    pub fn new(params: LeaseParams) -> Lease {
        Lease {
            params,
            role: Role::Standby {
                leader: None,
                why: "the store was not asked yet".into(),
            },
            valid_until: f64::NEG_INFINITY,
            renewed_t: None,
        }
    }

    pub fn role(&self) -> &Role {
        &self.role
    }

    pub fn params(&self) -> LeaseParams {
        self.params
    }

    /// The epoch to renew: the one held, if active.
    pub fn held(&self) -> Option<u64> {
        self.role.epoch()
    }

    /// How long ago the lease was last renewed, s, at local time `now_t`.
    pub fn age_s(&self, now_t: f64) -> Option<f64> {
        self.renewed_t.map(|t| now_t - t)
    }

    /// What the store answered to a claim sent at local time `sent_t`;
    /// the new role, when it changed.
    pub fn claimed(&mut self, sent_t: f64, claim: Claim) -> Option<Role> {
        let role = match claim {
            Claim::Won { epoch } => {
                self.valid_until = sent_t + self.params.lease_s;
                self.renewed_t = Some(sent_t);
                Role::Active { epoch }
            }
            Claim::Held(leader) => {
                self.valid_until = f64::NEG_INFINITY;
                let why = format!("`{}` holds the lease (epoch {})", leader.id, leader.epoch);
                Role::Standby {
                    leader: Some(leader),
                    why,
                }
            }
            Claim::Outseen { by, theirs, mine } => {
                self.valid_until = f64::NEG_INFINITY;
                Role::Standby {
                    leader: None,
                    why: format!(
                        "`{by}` reaches {theirs} robot(s), this gateway {mine}: the better connected one leads"
                    ),
                }
            }
            // Still active until the lease it had runs out (`tick`).
            Claim::Failed(why) => match &self.role {
                Role::Active { .. } => return None,
                Role::Standby { leader, .. } => Role::Standby {
                    leader: leader.clone(),
                    why: format!("the store cannot be asked: {why}"),
                },
            },
        };
        self.change(role)
    }

    /// Local time `now_t` passes: an active gateway whose lease was not
    /// renewed in time steps down.
    pub fn tick(&mut self, now_t: f64) -> Option<Role> {
        match self.role {
            Role::Active { epoch } if now_t >= self.valid_until => self.change(Role::Standby {
                leader: None,
                why: format!(
                    "the lease of epoch {epoch} was not renewed within {} s",
                    self.params.lease_s
                ),
            }),
            _ => None,
        }
    }

    fn change(&mut self, role: Role) -> Option<Role> {
        let changed = match (&self.role, &role) {
            (Role::Active { epoch: a }, Role::Active { epoch: b }) => a != b,
            (Role::Standby { leader: a, why: wa }, Role::Standby { leader: b, why: wb }) => {
                a.as_ref().map(|l| (&l.id, l.epoch)) != b.as_ref().map(|l| (&l.id, l.epoch))
                    || wa != wb
            }
            _ => true,
        };
        self.role = role;
        changed.then(|| self.role.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: LeaseParams = LeaseParams {
        lease_s: 0.6,
        renew_s: 0.1,
    };

    fn other(epoch: u64) -> Leader {
        Leader {
            id: "gw-b".into(),
            url: "http://127.0.0.1:8081".into(),
            epoch,
            expires_in_s: 0.5,
        }
    }

    #[test]
    fn a_holder_is_active_until_its_lease_from_the_claim_sent_runs_out() {
        let mut l = Lease::new(P);
        assert!(matches!(l.role(), Role::Standby { leader: None, .. }));
        assert_eq!(
            l.claimed(1.0, Claim::Won { epoch: 7 }),
            Some(Role::Active { epoch: 7 })
        );
        assert_eq!(l.claimed(1.1, Claim::Won { epoch: 7 }), None, "renewed");
        assert_eq!(l.held(), Some(7));
        // The store unreachable: still active while the last renewal holds,
        // counted from when it was sent.
        assert_eq!(l.claimed(1.2, Claim::Failed("timeout".into())), None);
        assert_eq!(l.tick(1.69), None);
        let down = l.tick(1.71).unwrap();
        assert!(
            matches!(&down, Role::Standby { why, .. } if why.contains("not renewed within 0.6 s")),
            "{down:?}"
        );
        assert_eq!(l.held(), None);
        assert!((l.age_s(2.0).unwrap() - 0.9).abs() < 1e-9, "renewed at 1.1");
    }

    #[test]
    fn a_standby_knows_the_leader_and_takes_over_with_a_new_epoch() {
        let mut l = Lease::new(P);
        let r = l.claimed(0.0, Claim::Held(other(5))).unwrap();
        assert!(
            matches!(&r, Role::Standby { leader: Some(b), why } if b.id == "gw-b" && why.contains("epoch 5")),
            "{r:?}"
        );
        assert_eq!(l.claimed(0.1, Claim::Held(other(5))), None, "said once");
        assert_eq!(
            l.claimed(0.7, Claim::Won { epoch: 6 }),
            Some(Role::Active { epoch: 6 })
        );
        // Taken over by another while it thought it held it.
        assert!(matches!(
            l.claimed(0.8, Claim::Held(other(9))),
            Some(Role::Standby { .. })
        ));
        assert_eq!(l.held(), None);
    }

    #[test]
    fn a_holder_that_reaches_fewer_robots_than_another_gateway_steps_down_at_once() {
        let mut l = Lease::new(P);
        l.claimed(0.0, Claim::Won { epoch: 7 });
        let outseen = Claim::Outseen {
            by: "gw-b".into(),
            theirs: 2,
            mine: 0,
        };
        let down = l.claimed(0.1, outseen).unwrap();
        assert!(
            matches!(&down, Role::Standby { leader: None, why }
                if why.contains("`gw-b` reaches 2 robot(s), this gateway 0")),
            "{down:?}"
        );
        // Not active for what remains of its last renewal either.
        assert_eq!(l.tick(0.2), None);
        assert_eq!(l.held(), None);
    }
}
