//! The shared configuration the gateway serves and pushes
//! ([`SharedConfig`]: the workspace's territories and the robots' live
//! sensing configuration). Versioned for optimistic concurrency, validated
//! before it is kept, persisted atomically.

use crate::workspace::Workspace;
use haptic_proto::config::SharedConfig;
use haptic_proto::schema::{FieldProblem, check_doc};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The file: the document and its version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Stored {
    version: u64,
    config: SharedConfig,
}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("writing {path}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "{path} is not a configuration this gateway wrote ({message}); it is left untouched: fix or remove it"
    )]
    Corrupt { path: String, message: String },
    /// The problems of an invalid document, each with its dotted path.
    #[error("{}", haptic_proto::schema::joined(.0))]
    Invalid(Vec<FieldProblem>),
    #[error("encoding the configuration: {0}")]
    Encode(String),
    /// The shared store (its URL without the password, and why).
    #[error("the shared configuration: {0}")]
    Shared(String),
}

impl StoreError {
    /// Whether the write failed for lack of space (a full disk, a quota).
    pub fn is_out_of_space(&self) -> bool {
        match self {
            StoreError::Io { source, .. } => matches!(
                source.kind(),
                std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
            ),
            _ => false,
        }
    }
}

/// Checks a document: every value in its documented range, the workspace
/// sound, the sensing configuration valid (by the sensing core's rules).
/// Returns the workspace.
pub fn validate(c: &SharedConfig) -> Result<Workspace, StoreError> {
    let mut problems = Vec::new();
    check_doc(c, "", &mut problems);
    if !problems.is_empty() {
        return Err(StoreError::Invalid(problems));
    }
    let workspace =
        Workspace::from_config(&c.workspace).map_err(|p| StoreError::Invalid(vec![p]))?;
    haptic_core::config::validate_sensing(&c.node).map_err(|e| {
        let problems = e
            .problems()
            .iter()
            .map(|p| FieldProblem {
                field: format!("node.{}", p.field),
                message: p.message.clone(),
            })
            .collect::<Vec<_>>();
        if problems.is_empty() {
            StoreError::Invalid(vec![FieldProblem {
                field: "node".into(),
                message: e.to_string(),
            }])
        } else {
            StoreError::Invalid(problems)
        }
    })?;
    // What is pushed to the nodes must fit a payload they accept (a few
    // hundred bytes of envelope besides the configuration).
    let pushed = serde_json::to_vec(&c.node).map_or(usize::MAX, |b| b.len());
    if pushed + 1024 > haptic_proto::ranges::MAX_PAYLOAD_BYTES {
        return Err(StoreError::Invalid(vec![FieldProblem {
            field: "node".into(),
            message: format!(
                "is {pushed} bytes as JSON: a push to the nodes holds at most {} (fewer or shorter stroke templates)",
                haptic_proto::ranges::MAX_PAYLOAD_BYTES - 1024
            ),
        }]));
    }
    // Each taught template has its action, and each action its template.
    let taught = &c.node.recognition.stroke.taught;
    for (i, t) in taught.iter().enumerate() {
        if workspace.gesture(&t.name).is_none() {
            problems.push(FieldProblem {
                field: format!("node.recognition.stroke.taught[{i}].name"),
                message: format!("gesture `{}` has no action in workspace.gestures", t.name),
            });
        }
    }
    for (i, g) in c.workspace.gestures.iter().enumerate() {
        if !taught.iter().any(|t| t.name == g.name) {
            problems.push(FieldProblem {
                field: format!("workspace.gestures[{i}].name"),
                message: format!(
                    "no taught template named `{}` in node.recognition.stroke.taught",
                    g.name
                ),
            });
        }
    }
    if !problems.is_empty() {
        return Err(StoreError::Invalid(problems));
    }
    Ok(workspace)
}

/// The configuration, its version and its file.
#[derive(Debug)]
pub struct ConfigStore {
    path: PathBuf,
    version: u64,
    config: SharedConfig,
}

impl ConfigStore {
    /// Loads the file if it exists, else starts from `initial` at version 1
    /// (written at the first change). A file that cannot be read as ours is
    /// an error, never overwritten.
    pub fn open(path: &Path, initial: SharedConfig) -> Result<ConfigStore, StoreError> {
        let shown = path.display().to_string();
        match std::fs::read_to_string(path) {
            Ok(text) => {
                let stored: Stored =
                    serde_json::from_str(&text).map_err(|e| StoreError::Corrupt {
                        path: shown.clone(),
                        message: e.to_string(),
                    })?;
                validate(&stored.config).map_err(|e| StoreError::Corrupt {
                    path: shown,
                    message: e.to_string(),
                })?;
                Ok(ConfigStore {
                    path: path.to_owned(),
                    version: stored.version,
                    config: stored.config,
                })
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(ConfigStore {
                path: path.to_owned(),
                version: 1,
                config: initial,
            }),
            Err(source) => Err(StoreError::Io {
                path: shown,
                source,
            }),
        }
    }

    pub fn config(&self) -> &SharedConfig {
        &self.config
    }

    pub fn version(&self) -> u64 {
        self.version
    }

    /// The entity tag of the current version.
    pub fn etag(&self) -> String {
        format!("\"{}\"", self.version)
    }

    /// Takes a version read from the shared store (already validated):
    /// only a newer one, since versions only grow. Whether it was newer.
    pub fn adopt(&mut self, version: u64, config: SharedConfig) -> bool {
        if version <= self.version {
            return false;
        }
        self.follow(version, config);
        true
    }

    /// Takes the shared store's version whatever this one was: at
    /// start-up, the store's configuration is the cell's.
    pub fn follow(&mut self, version: u64, config: SharedConfig) {
        self.version = version;
        self.config = config;
    }

    /// Replaces the configuration: validated, then [`ConfigStore::commit`]ted.
    pub fn replace(&mut self, new: SharedConfig) -> Result<Workspace, StoreError> {
        let workspace = validate(&new)?;
        self.commit(new)?;
        Ok(workspace)
    }

    /// Stores a configuration already [`validate`]d: written to a temporary
    /// file, synced, then renamed over the old one (a crash leaves the old
    /// file or the new one, never a torn one). On any error the old one
    /// stays, in memory and on disk.
    pub fn commit(&mut self, new: SharedConfig) -> Result<(), StoreError> {
        let stored = Stored {
            version: self.version + 1,
            config: new,
        };
        let bytes =
            serde_json::to_vec_pretty(&stored).map_err(|e| StoreError::Encode(e.to_string()))?;
        let io = |source| StoreError::Io {
            path: self.path.display().to_string(),
            source,
        };
        let tmp = self.path.with_extension("json.tmp");
        let written = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
            std::fs::rename(&tmp, &self.path)
        })();
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            return Err(io(e));
        }
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = std::fs::File::open(dir)
        {
            let _ = d.sync_all();
        }
        self.version = stored.version;
        self.config = stored.config;
        Ok(())
    }
}

/// The configuration in the shared store (`[store] postgres_url`): one row
/// per cell, the version and the document. Every write is a compare and
/// set on the version it was made from, so two gateways can never both
/// write version `n + 1`, and versions only grow.
#[derive(Debug)]
pub struct Shared {
    store: crate::runtime::pg::Reconnecting,
    cell: String,
}

const SHARED_SCHEMA: &str = "CREATE TABLE IF NOT EXISTS haptic_config (
        cell text PRIMARY KEY,
        version bigint NOT NULL,
        config text NOT NULL,
        changed_by text NOT NULL,
        changed_at timestamptz NOT NULL DEFAULT clock_timestamp()
    )";

impl Shared {
    /// Connects; a cell without a row yet gets `seed`'s (the first gateway
    /// brings its file's configuration, and its version, into the store).
    /// Answers the store's current version and configuration.
    pub async fn open(
        url: &str,
        cell: &str,
        seed: &ConfigStore,
        by: &str,
    ) -> Result<(Shared, u64, SharedConfig), StoreError> {
        let store = crate::runtime::pg::Reconnecting::open(
            url,
            SHARED_SCHEMA,
            std::time::Duration::from_secs(2),
        )
        .await
        .map_err(StoreError::Shared)?;
        let shared = Shared {
            store,
            cell: cell.to_owned(),
        };
        let text =
            serde_json::to_string(seed.config()).map_err(|e| StoreError::Encode(e.to_string()))?;
        let version = i64::try_from(seed.version()).unwrap_or(i64::MAX);
        shared
            .store
            .run(async |c| {
                c.execute(
                    "INSERT INTO haptic_config (cell, version, config, changed_by) VALUES ($1, $2, $3, $4)
                     ON CONFLICT (cell) DO NOTHING",
                    &[&shared.cell, &version, &text, &by],
                )
                .await
            })
            .await
            .map_err(StoreError::Shared)?;
        let (version, config, _) = shared.newer_than(0).await?.ok_or_else(|| {
            StoreError::Shared(format!(
                "cell `{cell}` has no configuration row after its seed"
            ))
        })?;
        Ok((shared, version, config))
    }

    /// The stored version, its configuration and workspace, when it is newer
    /// than `known` (only then is the document read and validated: a row
    /// that is not a valid configuration is an error naming the cell, never
    /// taken).
    pub async fn newer_than(
        &self,
        known: u64,
    ) -> Result<Option<(u64, SharedConfig, Workspace)>, StoreError> {
        let known = i64::try_from(known).unwrap_or(i64::MAX);
        let row: Option<(i64, String)> = self
            .store
            .run(async |c| {
                c.query_opt(
                    "SELECT version, config FROM haptic_config WHERE cell = $1 AND version > $2",
                    &[&self.cell, &known],
                )
                .await
                .map(|r| r.map(|r| (r.get(0), r.get(1))))
            })
            .await
            .map_err(StoreError::Shared)?;
        let Some((version, text)) = row else {
            return Ok(None);
        };
        let corrupt = |message: String| StoreError::Corrupt {
            path: format!("the shared store's configuration of cell `{}`", self.cell),
            message,
        };
        let config: SharedConfig =
            serde_json::from_str(&text).map_err(|e| corrupt(e.to_string()))?;
        let workspace = validate(&config).map_err(|e| corrupt(e.to_string()))?;
        Ok(Some((
            u64::try_from(version).unwrap_or(0),
            config,
            workspace,
        )))
    }

    /// Writes `new` as the version after `from` (already validated): the
    /// new version, or None when the store is past `from` (another gateway
    /// wrote meanwhile; nothing was changed).
    pub async fn put(
        &self,
        from: u64,
        new: &SharedConfig,
        by: &str,
    ) -> Result<Option<u64>, StoreError> {
        let text = serde_json::to_string(new).map_err(|e| StoreError::Encode(e.to_string()))?;
        let from = i64::try_from(from).unwrap_or(i64::MAX);
        let row = self
            .store
            .run(async |c| {
                c.query_opt(
                    "UPDATE haptic_config SET version = version + 1, config = $3, changed_by = $4,
                         changed_at = clock_timestamp()
                     WHERE cell = $1 AND version = $2 RETURNING version",
                    &[&self.cell, &from, &text, &by],
                )
                .await
            })
            .await
            .map_err(StoreError::Shared)?;
        Ok(row.map(|r| u64::try_from(r.get::<_, i64>(0)).unwrap_or(0)))
    }
}

/// RFC 7386 JSON merge patch.
pub fn merge_patch(target: &mut serde_json::Value, patch: &serde_json::Value) {
    match patch {
        serde_json::Value::Object(p) => {
            if !target.is_object() {
                *target = serde_json::Value::Object(serde_json::Map::new());
            }
            if let Some(t) = target.as_object_mut() {
                for (k, v) in p {
                    if v.is_null() {
                        t.remove(k);
                    } else {
                        merge_patch(t.entry(k.clone()).or_insert(serde_json::Value::Null), v);
                    }
                }
            }
        }
        other => *target = other.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_persist_with_their_version_and_bad_ones_change_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.json");
        let mut store = ConfigStore::open(&path, SharedConfig::default()).unwrap();
        assert_eq!(store.etag(), "\"1\"");
        let mut c = SharedConfig::default();
        c.node.recognition.emergency_force_n = 30.0;
        store.replace(c.clone()).unwrap();
        let mut bad = c.clone();
        bad.node.recognition.release_threshold_n = 9.0;
        let err = store.replace(bad).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("node.recognition.release_threshold_n"),
            "{err}"
        );
        let mut out_of_range = c.clone();
        out_of_range.node.recognition.emergency_force_n = 1e308;
        let err = store.replace(out_of_range).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("node.recognition.emergency_force_n: must be in (0, 150]"),
            "{err}"
        );
        let reopened = ConfigStore::open(&path, SharedConfig::default()).unwrap();
        assert_eq!(reopened.version(), 2);
        assert_eq!(reopened.config(), &c);
    }

    #[test]
    fn a_configuration_too_large_to_push_and_a_gesture_without_action_are_refused() {
        use haptic_proto::Command;
        use haptic_proto::config::{TaughtConfig, TemplateConfig};
        let mut c = SharedConfig::default();
        let path: Vec<[f64; 2]> = (0..256)
            .map(|i| [i as f64 * 0.123456789, 1.0 / 3.0])
            .collect();
        c.node.recognition.stroke.templates = (0..64)
            .map(|_| TemplateConfig {
                command: Command::MoveRight,
                path: path.clone(),
            })
            .collect();
        let Err(StoreError::Invalid(p)) = validate(&c) else {
            panic!("a push larger than a node takes was accepted");
        };
        assert_eq!(p[0].field, "node");
        assert!(p[0].message.contains("bytes"), "{}", p[0].message);
        let mut c = SharedConfig::default();
        c.node.recognition.stroke.taught.push(TaughtConfig {
            name: "ell".into(),
            path: vec![[0.0, 0.0], [0.03, 0.0], [0.03, 0.03]],
        });
        let Err(StoreError::Invalid(p)) = validate(&c) else {
            panic!("a taught gesture without its action was accepted");
        };
        assert_eq!(p[0].field, "node.recognition.stroke.taught[0].name");
    }

    #[test]
    fn a_corrupt_file_is_refused_and_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.json");
        std::fs::write(&path, "{ torn").unwrap();
        let err = ConfigStore::open(&path, SharedConfig::default()).unwrap_err();
        assert!(err.to_string().contains("left untouched"), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{ torn");
    }

    #[test]
    fn merge_patch_follows_rfc_7386() {
        let mut t = serde_json::json!({ "a": { "b": 1, "c": 2 }, "d": [1] });
        merge_patch(
            &mut t,
            &serde_json::json!({ "a": { "b": null, "e": 3 }, "d": [2] }),
        );
        assert_eq!(t, serde_json::json!({ "a": { "c": 2, "e": 3 }, "d": [2] }));
    }
}
