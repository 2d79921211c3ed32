//! A cell's certificates for Zenoh over TLS: a small certificate authority
//! of the cell's own, the router's certificate (naming every host it is
//! reached by) and one certificate per user, its common name the user
//! name. With mutual TLS the router learns a client's common name from its
//! certificate, and the ACL's subjects ask for both it and the password's
//! user name (Zenoh ANDs a subject's fields): a stolen password without the
//! key, or a key without the password, gets nothing.
//!
//! The authority's key stays with whoever provisions (`ca.key`, mode
//! 0600): it signs a renewed or a new user's certificate later without
//! touching the others'. Its distinguished name is fixed, so the authority
//! is rebuilt from its key alone ([`Authority::load`]).

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::ops::RangeInclusive;

/// How long a certificate is valid, days.
pub const CERT_DAYS: RangeInclusive<u32> = 1..=3650;
/// ... by default: a year.
pub const DEFAULT_CERT_DAYS: u32 = 365;
/// The authority's common name.
const CA_NAME: &str = "haptic cell CA";

/// A certificate that cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("a certificate valid {0} days: outside {min} to {max}", min = CERT_DAYS.start(), max = CERT_DAYS.end())]
    Days(u32),
    #[error("the cell's authority key {path}: {why}")]
    AuthorityKey { path: String, why: String },
    #[error("making the certificate of {who}: {why}")]
    Make { who: String, why: String },
    #[error("the certificate {path}: {why}")]
    Read { path: String, why: String },
}

/// Warn of a certificate this many days before it expires.
pub const WARN_DAYS: u64 = 30;

/// What a certificate says of itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Validity {
    pub common_name: String,
    pub not_before: std::time::SystemTime,
    pub not_after: std::time::SystemTime,
}

/// The validity of the (first) certificate in `pem` (`path` names it in
/// errors).
pub fn read_validity(pem: &[u8], path: &str) -> Result<Validity, TlsError> {
    let bad = |why: String| TlsError::Read {
        path: path.into(),
        why,
    };
    let (_, pem) = x509_parser::pem::parse_x509_pem(pem).map_err(|e| bad(e.to_string()))?;
    let cert = pem.parse_x509().map_err(|e| bad(e.to_string()))?;
    let at = |t: x509_parser::time::ASN1Time| {
        let s = t.timestamp();
        let magnitude = std::time::Duration::from_secs(s.unsigned_abs());
        if s >= 0 {
            std::time::UNIX_EPOCH + magnitude
        } else {
            std::time::UNIX_EPOCH - magnitude
        }
    };
    let common_name = cert
        .subject()
        .iter_common_name()
        .next()
        .and_then(|cn| cn.as_str().ok())
        .unwrap_or("")
        .to_owned();
    Ok(Validity {
        common_name,
        not_before: at(cert.validity().not_before),
        not_after: at(cert.validity().not_after),
    })
}

/// What is wrong with a certificate at `now`, if anything.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Standing {
    /// Expired this long ago: a peer refuses it.
    Expired(std::time::Duration),
    /// Valid only in this long: a peer refuses it (a clock behind?).
    NotYetValid(std::time::Duration),
    /// Valid, and expires within [`WARN_DAYS`]: in this long.
    ExpiresSoon(std::time::Duration),
    Valid,
}

impl Validity {
    pub fn at(&self, now: std::time::SystemTime) -> Standing {
        if let Ok(ago) = now.duration_since(self.not_after) {
            Standing::Expired(ago)
        } else if let Ok(until) = self.not_before.duration_since(now) {
            Standing::NotYetValid(until)
        } else {
            let left = self.not_after.duration_since(now).unwrap_or_default();
            if left.as_secs() < WARN_DAYS * 86_400 {
                Standing::ExpiresSoon(left)
            } else {
                Standing::Valid
            }
        }
    }
}

/// A certificate and its private key, both PEM.
#[derive(Debug, Clone)]
pub struct Issued {
    pub certificate_pem: String,
    pub key_pem: String,
}

/// The cell's certificate authority.
pub struct Authority {
    issuer: Issuer<'static, KeyPair>,
    /// Its own certificate (what every side trusts), PEM.
    pub certificate_pem: String,
    /// Its key, PEM: kept private by whoever provisions.
    pub key_pem: String,
}

fn ca_params(days: u32) -> Result<CertificateParams, TlsError> {
    let mut params = CertificateParams::new(Vec::<String>::new()).map_err(|e| TlsError::Make {
        who: CA_NAME.into(),
        why: e.to_string(),
    })?;
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.distinguished_name.push(DnType::CommonName, CA_NAME);
    params.key_usages = vec![
        KeyUsagePurpose::DigitalSignature,
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
    ];
    validity(&mut params, days)?;
    Ok(params)
}

/// Valid from an hour ago (clocks differ a little) for `days`.
fn validity(params: &mut CertificateParams, days: u32) -> Result<(), TlsError> {
    if !CERT_DAYS.contains(&days) {
        return Err(TlsError::Days(days));
    }
    let now = time::OffsetDateTime::now_utc();
    params.not_before = now - time::Duration::hours(1);
    params.not_after = now + time::Duration::days(i64::from(days));
    Ok(())
}

/// Its key never in a log.
impl std::fmt::Debug for Authority {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Authority").finish_non_exhaustive()
    }
}

impl Authority {
    /// A new authority, valid `days` (its certificates cannot outlive it:
    /// give it the longest of them, or more).
    pub fn create(days: u32) -> Result<Authority, TlsError> {
        let make = |e: rcgen::Error| TlsError::Make {
            who: CA_NAME.into(),
            why: e.to_string(),
        };
        let key = KeyPair::generate().map_err(make)?;
        let params = ca_params(days)?;
        let cert = params.self_signed(&key).map_err(make)?;
        let key_pem = key.serialize_pem();
        Ok(Authority {
            certificate_pem: cert.pem(),
            key_pem,
            issuer: Issuer::new(params, key),
        })
    }

    /// The authority of `certificate_pem`, from its key (`path` names the
    /// key's file in errors).
    pub fn load(certificate_pem: &str, key_pem: &str, path: &str) -> Result<Authority, TlsError> {
        let key = KeyPair::from_pem(key_pem).map_err(|e| TlsError::AuthorityKey {
            path: path.into(),
            why: e.to_string(),
        })?;
        Ok(Authority {
            certificate_pem: certificate_pem.to_owned(),
            key_pem: key_pem.to_owned(),
            issuer: Issuer::new(ca_params(DEFAULT_CERT_DAYS)?, key),
        })
    }

    /// A certificate for `name` (its common name), valid `days`: a server's
    /// naming `hosts` (DNS names or IP addresses, as clients dial them), or
    /// a client's.
    pub fn issue(&self, name: &str, hosts: &[String], days: u32) -> Result<Issued, TlsError> {
        let mut params = CertificateParams::default();
        validity(&mut params, days)?;
        self.issue_valid(
            name,
            hosts,
            params.not_before.into(),
            params.not_after.into(),
        )
    }

    /// [`Authority::issue`], valid from `not_before` to `not_after`
    /// whatever they are (drills: a certificate that has expired, or is
    /// not valid yet).
    pub fn issue_valid(
        &self,
        name: &str,
        hosts: &[String],
        not_before: std::time::SystemTime,
        not_after: std::time::SystemTime,
    ) -> Result<Issued, TlsError> {
        let make = |e: rcgen::Error| TlsError::Make {
            who: name.into(),
            why: e.to_string(),
        };
        let mut params = CertificateParams::new(hosts.to_vec()).map_err(make)?;
        params.distinguished_name.push(DnType::CommonName, name);
        params.use_authority_key_identifier_extension = true;
        params.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        params.extended_key_usages = if hosts.is_empty() {
            vec![ExtendedKeyUsagePurpose::ClientAuth]
        } else {
            vec![
                ExtendedKeyUsagePurpose::ServerAuth,
                ExtendedKeyUsagePurpose::ClientAuth,
            ]
        };
        params.not_before = not_before.into();
        params.not_after = not_after.into();
        let key = KeyPair::generate().map_err(make)?;
        let cert = params.signed_by(&key, &self.issuer).map_err(make)?;
        Ok(Issued {
            certificate_pem: cert.pem(),
            key_pem: key.serialize_pem(),
        })
    }
}

/// The host of a `tls/<host>:<port>` endpoint (brackets of an IPv6
/// address removed), if it is one; a wildcard address names no host.
pub fn endpoint_host(endpoint: &str) -> Option<String> {
    let rest = endpoint.strip_prefix("tls/")?;
    let rest = rest.split(['?', '#']).next().unwrap_or(rest);
    let host = rest.rsplit_once(':').map_or(rest, |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    match host {
        "" | "0.0.0.0" | "::" => None,
        h => Some(h.to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_come_from_tls_endpoints_and_wildcards_name_none() {
        assert_eq!(
            endpoint_host("tls/router.local:7447").as_deref(),
            Some("router.local")
        );
        assert_eq!(
            endpoint_host("tls/10.0.0.5:7447").as_deref(),
            Some("10.0.0.5")
        );
        assert_eq!(endpoint_host("tls/[::1]:7447").as_deref(), Some("::1"));
        assert_eq!(endpoint_host("tls/0.0.0.0:7447"), None);
        assert_eq!(endpoint_host("tcp/10.0.0.5:7447"), None);
    }

    #[test]
    fn a_certificate_says_when_it_expires_and_is_judged_at_a_time() {
        let ca = Authority::create(30).unwrap();
        let day = std::time::Duration::from_secs(86_400);
        let now = std::time::SystemTime::now();
        let issued = ca.issue_valid("ws", &[], now - 2 * day, now - day).unwrap();
        let v = read_validity(issued.certificate_pem.as_bytes(), "ws.pem").unwrap();
        assert_eq!(v.common_name, "ws");
        // Certificates keep whole seconds.
        let secs =
            |t: std::time::SystemTime| t.duration_since(std::time::UNIX_EPOCH).unwrap().as_secs();
        assert_eq!(secs(v.not_after), secs(now - day));
        assert!(matches!(v.at(now), Standing::Expired(ago) if ago.as_secs() >= 86_399));
        assert!(matches!(v.at(now - 3 * day), Standing::NotYetValid(_)));
        assert!(matches!(
            v.at(now - day - 10 * day / 24 / 60),
            Standing::ExpiresSoon(_)
        ));
        let year = ca.issue("ws", &[], 365).unwrap();
        let v = read_validity(year.certificate_pem.as_bytes(), "ws.pem").unwrap();
        assert_eq!(v.at(now), Standing::Valid);
        assert!(matches!(v.at(now + 340 * day), Standing::ExpiresSoon(_)));
        let e = read_validity(b"not a certificate", "/x/ws.pem")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/x/ws.pem"), "{e}");
    }

    #[test]
    fn validity_out_of_range_is_refused_naming_the_range() {
        let e = Authority::create(0).err().unwrap().to_string();
        assert!(e.contains("0 days") && e.contains("1 to 3650"), "{e}");
        assert!(Authority::create(3651).is_err());
    }

    #[test]
    fn a_reloaded_authority_signs_for_the_same_certificate() {
        let ca = Authority::create(30).unwrap();
        let again = Authority::load(&ca.certificate_pem, &ca.key_pem, "ca.key").unwrap();
        let issued = again.issue("robot-1", &[], 30).unwrap();
        assert!(
            issued
                .certificate_pem
                .starts_with("-----BEGIN CERTIFICATE-----")
        );
        assert!(issued.key_pem.contains("PRIVATE KEY"));
        let e = Authority::load(&ca.certificate_pem, "not a key", "/x/ca.key")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("/x/ca.key"), "{e}");
    }
}
