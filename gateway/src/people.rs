//! Who may do what over HTTP: each person has their own bearer token and a
//! role. Tokens are kept only as SHA-256 hashes, in a TOML file written by
//! `haptic-gateway token add` (which prints the new token once); no
//! plaintext token is ever stored or logged. The audit trail records the
//! name a token belongs to, never a name a request claims.
//!
//! ```toml
//! [[person]]
//! name = "alice"
//! role = "operator"      # viewer | operator | admin
//! sha256 = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08"
//! ```
//!
//! - viewer: reads and streams (anyone, without a token, unless
//!   `http.anonymous_reads = false`);
//! - operator: also goals, resets and virtual touches;
//! - admin: also the shared configuration.

use haptic_proto::api::Role;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

/// Someone a token belongs to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Person {
    pub name: String,
    pub role: Role,
}

/// A tokens file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PeopleError {
    #[error("reading {path}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("writing {path}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {why}")]
    Invalid { path: String, why: String },
    #[error("no randomness for a new token: {0}")]
    Random(String),
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    person: Vec<Entry>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    name: String,
    role: Role,
    sha256: String,
}

/// The people who may use the API, by the hash of their token.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct People {
    by_hash: BTreeMap<[u8; 32], Person>,
}

/// A token as the gateway keeps it: its SHA-256, never the token. A
/// request's key rides with it, so that a stream it opened ends when the
/// token is taken away.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Key([u8; 32]);

impl Key {
    pub fn of(token: &str) -> Key {
        Key(hash(token))
    }
}

fn hash(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Option<[u8; 32]> {
    if s.len() != 64 || !s.is_ascii() {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

impl People {
    /// Nobody.
    pub fn none() -> People {
        People::default()
    }

    /// Adds the holder of `token` (a token given in full, such as the
    /// single `HAPTIC_TOKEN` of a small cell).
    pub fn with_token(mut self, token: &str, name: &str, role: Role) -> People {
        self.by_hash.insert(
            hash(token),
            Person {
                name: name.to_owned(),
                role,
            },
        );
        self
    }

    /// These people and `others` (theirs wins for a token in both).
    pub fn and(mut self, others: &People) -> People {
        self.by_hash
            .extend(others.by_hash.iter().map(|(k, p)| (*k, p.clone())));
        self
    }

    /// Reads a tokens file: each entry's name (1 to 64 characters among
    /// A-Z a-z 0-9 _ - . @), role and 64-hex-digit hash checked.
    pub fn load(path: &Path) -> Result<People, PeopleError> {
        People::from_file(path, read(path)?)
    }

    /// The same, from the file's text (read by whoever watches it).
    pub fn parse(path: &Path, text: &str) -> Result<People, PeopleError> {
        People::from_file(path, parse(path, text)?)
    }

    fn from_file(path: &Path, file: File) -> Result<People, PeopleError> {
        let mut people = People::none();
        for (i, e) in file.person.into_iter().enumerate() {
            let bad = |why: String| PeopleError::Invalid {
                path: path.display().to_string(),
                why: format!("person[{i}] ({}): {why}", e.name),
            };
            check_name(&e.name).map_err(bad)?;
            let h = unhex(&e.sha256)
                .ok_or_else(|| bad("sha256 must be 64 hexadecimal digits".into()))?;
            if people.by_hash.values().any(|p| p.name == e.name) {
                return Err(bad("this name is already in the file".into()));
            }
            people.by_hash.insert(
                h,
                Person {
                    name: e.name,
                    role: e.role,
                },
            );
        }
        Ok(people)
    }

    /// Whose token this is.
    pub fn who(&self, token: &str) -> Option<&Person> {
        self.by_hash.get(&hash(token))
    }

    /// Whether the token of `key` is still someone's.
    pub fn holds(&self, key: &Key) -> bool {
        self.by_hash.contains_key(&key.0)
    }

    /// Whose token `key` is.
    pub fn holder(&self, key: &Key) -> Option<&Person> {
        self.by_hash.get(&key.0)
    }

    pub fn is_empty(&self) -> bool {
        self.by_hash.is_empty()
    }

    pub fn len(&self) -> usize {
        self.by_hash.len()
    }
}

/// Browser sessions: what a dashboard's event streams carry instead of a
/// token (a browser's EventSource cannot send one). `POST /api/v1/session`
/// with a bearer token opens one and sets its id in an HttpOnly,
/// SameSite=Strict cookie; the cookie is then taken for the token on reads
/// only (never on a write, so that no other site can make a browser write),
/// for [`SESSION_S`] at most, and only while the token it was opened with
/// is someone's. Ids are 32 random bytes, kept hashed; at most
/// [`MAX_SESSIONS`] (the oldest go first).
#[derive(Debug, Default)]
pub struct Sessions {
    /// By the SHA-256 of the id: the token's key and when it ends.
    open: BTreeMap<[u8; 32], (Key, f64)>,
}

/// How long a session lasts, s (12 h: a shift).
pub const SESSION_S: f64 = 12.0 * 3600.0;
/// The most sessions kept at once.
pub const MAX_SESSIONS: usize = 4096;
/// The session cookie's name.
pub const SESSION_COOKIE: &str = "haptic_session";

impl Sessions {
    /// A new session for the token of `key`, at `now` (Unix seconds): its id.
    pub fn open(&mut self, key: Key, now: f64) -> Result<String, PeopleError> {
        self.open.retain(|_, (_, ends)| *ends > now);
        while self.open.len() >= MAX_SESSIONS {
            let oldest = self
                .open
                .iter()
                .min_by(|a, b| a.1.1.total_cmp(&b.1.1))
                .map(|(h, _)| *h);
            match oldest {
                Some(h) => self.open.remove(&h),
                None => break,
            };
        }
        let mut raw = [0u8; 32];
        getrandom::fill(&mut raw).map_err(|e| PeopleError::Random(e.to_string()))?;
        let id = hex(&raw);
        self.open.insert(hash(&id), (key, now + SESSION_S));
        Ok(id)
    }

    /// The key of session `id` at `now`, if it is open.
    pub fn key(&self, id: &str, now: f64) -> Option<Key> {
        self.open
            .get(&hash(id))
            .filter(|(_, ends)| *ends > now)
            .map(|(k, _)| *k)
    }

    /// Ends session `id`.
    pub fn close(&mut self, id: &str) {
        self.open.remove(&hash(id));
    }
}

/// The value of cookie `name` in a `Cookie` header.
pub fn cookie<'a>(header: &'a str, name: &str) -> Option<&'a str> {
    header.split(';').find_map(|c| {
        let (k, v) = c.trim().split_once('=')?;
        (k == name).then_some(v)
    })
}

/// Who a request without a token is.
pub const ANONYMOUS: &str = "anonymous";
/// Who holds the single `HAPTIC_TOKEN`.
pub const ADMIN: &str = "admin";
/// Names the gateway gives itself: nobody in a tokens file may have them.
pub const RESERVED: [&str; 2] = [ANONYMOUS, ADMIN];

/// A person's name: 1 to 64 characters among A-Z a-z 0-9 _ - . @, not one
/// of the [`RESERVED`] names (`anonymous` for requests without a token,
/// `admin` for the holder of the single `HAPTIC_TOKEN`).
pub fn check_name(name: &str) -> Result<(), String> {
    if RESERVED.contains(&name) {
        return Err(format!("`{name}` is reserved: choose another name"));
    }
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-.@".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "`{name}` is not a valid name: use 1 to 64 characters among A-Z a-z 0-9 _ - . @"
        ))
    }
}

fn read(path: &Path) -> Result<File, PeopleError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(File::default()),
        Err(source) => {
            return Err(PeopleError::Read {
                path: path.display().to_string(),
                source,
            });
        }
    };
    parse(path, &text)
}

fn parse(path: &Path, text: &str) -> Result<File, PeopleError> {
    toml::from_str(text).map_err(|e| PeopleError::Invalid {
        path: path.display().to_string(),
        why: e.to_string().trim().to_owned(),
    })
}

/// Adds `name` with `role` to the tokens file at `path` (created if need
/// be, written whole to a temporary file and renamed, so that a crash
/// leaves the old file or the new one), replacing a person of that name.
/// Returns the new token: the only time it is shown.
pub fn add(path: &Path, name: &str, role: Role) -> Result<String, PeopleError> {
    check_name(name).map_err(|why| PeopleError::Invalid {
        path: path.display().to_string(),
        why,
    })?;
    let mut file = read(path)?;
    let mut raw = [0u8; 24];
    getrandom::fill(&mut raw).map_err(|e| PeopleError::Random(e.to_string()))?;
    let token = format!("hpt_{}", hex(&raw));
    file.person.retain(|p| p.name != name);
    file.person.push(Entry {
        name: name.to_owned(),
        role,
        sha256: hex(&hash(&token)),
    });
    write(path, &file)?;
    Ok(token)
}

/// Removes `name` from the tokens file; whether it was there.
pub fn remove(path: &Path, name: &str) -> Result<bool, PeopleError> {
    let mut file = read(path)?;
    let before = file.person.len();
    file.person.retain(|p| p.name != name);
    let removed = file.person.len() != before;
    if removed {
        write(path, &file)?;
    }
    Ok(removed)
}

/// The names and roles in the tokens file.
pub fn list(path: &Path) -> Result<Vec<(String, Role)>, PeopleError> {
    Ok(read(path)?
        .person
        .into_iter()
        .map(|p| (p.name, p.role))
        .collect())
}

fn write(path: &Path, file: &File) -> Result<(), PeopleError> {
    let werr = |source| PeopleError::Write {
        path: path.display().to_string(),
        source,
    };
    let text = toml::to_string(file).map_err(|e| PeopleError::Invalid {
        path: path.display().to_string(),
        why: e.to_string(),
    })?;
    let text = format!(
        "# haptic gateway tokens: SHA-256 hashes only (haptic-gateway token add/remove/list).\n{text}"
    );
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(werr)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o600)).map_err(werr)?;
    }
    std::fs::rename(&tmp, path).map_err(werr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_stored_hashed_and_name_their_holder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens.toml");
        let alice = add(&path, "alice", Role::Operator).unwrap();
        let bob = add(&path, "bob", Role::Admin).unwrap();
        assert_ne!(alice, bob);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(!text.contains(&alice) && !text.contains(&bob), "{text}");
        let people = People::load(&path).unwrap();
        assert_eq!(people.who(&alice).unwrap().name, "alice");
        assert_eq!(people.who(&bob).unwrap().role, Role::Admin);
        assert!(people.who("hpt_guess").is_none());
        // A new token for alice replaces the old one.
        let again = add(&path, "alice", Role::Viewer).unwrap();
        let people = People::load(&path).unwrap();
        assert!(people.who(&alice).is_none());
        assert_eq!(people.who(&again).unwrap().role, Role::Viewer);
        assert!(remove(&path, "bob").unwrap());
        assert_eq!(list(&path).unwrap(), [("alice".into(), Role::Viewer)]);
    }

    #[test]
    fn a_session_stands_for_its_token_until_it_ends() {
        let key = Key::of("alice-token");
        let mut s = Sessions::default();
        let id = s.open(key, 100.0).unwrap();
        assert_eq!(id.len(), 64);
        assert_eq!(s.key(&id, 100.0 + SESSION_S - 1.0), Some(key));
        assert_eq!(s.key(&id, 100.0 + SESSION_S), None, "ended");
        assert_eq!(s.key("guess", 100.0), None);
        s.close(&id);
        assert_eq!(s.key(&id, 101.0), None);
        // Never more than the cap: the oldest go.
        let first = s.open(key, 0.0).unwrap();
        for i in 0..MAX_SESSIONS {
            s.open(key, 1.0 + i as f64).unwrap();
        }
        assert_eq!(s.open.len(), MAX_SESSIONS);
        assert_eq!(s.key(&first, 2.0), None);
        assert_eq!(
            cookie("a=1; haptic_session=abc; b=2", SESSION_COOKIE),
            Some("abc")
        );
        assert_eq!(cookie("a=1", SESSION_COOKIE), None);
    }

    #[test]
    fn a_bad_tokens_file_is_refused_naming_the_entry() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens.toml");
        std::fs::write(
            &path,
            "[[person]]\nname = \"eve\"\nrole = \"operator\"\nsha256 = \"abc\"\n",
        )
        .unwrap();
        let err = People::load(&path).unwrap_err().to_string();
        assert!(err.contains("person[0] (eve): sha256 must be 64"), "{err}");
        std::fs::write(
            &path,
            "[[person]]\nname = \"eve\"\nrole = \"root\"\nsha256 = \"\"\n",
        )
        .unwrap();
        let err = People::load(&path).unwrap_err().to_string();
        assert!(err.contains("root"), "{err}");
        assert!(add(&path, "a b", Role::Viewer).is_err());
        let err = add(&path, "anonymous", Role::Admin)
            .unwrap_err()
            .to_string();
        assert!(err.contains("reserved"), "{err}");
    }
}
