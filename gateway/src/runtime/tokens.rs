//! The people who may use the API, kept current while the gateway runs:
//! the tokens file (`http.tokens_file`) is read again every [`POLL`], and
//! when its text changed and it is valid, its people replace the ones
//! before (a token added works, a token removed or replaced is refused,
//! and the event streams it opened end: see `sse::follow`). A file that
//! does not parse is logged, once per change, and the people before it are
//! kept: a half-written edit never locks everyone out. The holder of the
//! single `HAPTIC_TOKEN` stays the admin throughout.

use crate::people::{People, PeopleError};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// How often the tokens file is read: a change takes effect within this
/// (and the stream it ends, within this and one frame).
pub const POLL: Duration = Duration::from_millis(250);

/// The people of the tokens file `file` (none when it is missing) and
/// `admin` (the holder of the single `HAPTIC_TOKEN`, if any).
pub fn people(file: Option<&Path>, admin: &People) -> Result<People, PeopleError> {
    let people = match file {
        Some(path) => People::load(path)?,
        None => People::none(),
    };
    Ok(people.and(admin))
}

/// Reads `file` every [`POLL`] until `closing`, and sends its people (and
/// `admin`) on `tx` whenever they change.
pub async fn watch(
    file: PathBuf,
    admin: People,
    tx: watch::Sender<Arc<People>>,
    mut closing: watch::Receiver<bool>,
) {
    // Read at the first tick, and sent only if it differs from what the
    // gateway started with (the file may have changed since).
    let mut last = None;
    let mut every = tokio::time::interval(POLL);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = every.tick() => {}
            _ = closing.wait_for(|c| *c) => return,
        }
        let now = tokio::fs::read(&file).await.ok();
        match reread(&file, &admin, &mut last, now) {
            Reread::Same => {}
            Reread::People(p) => {
                if **tx.borrow() != p {
                    tracing::info!(file = %file.display(), people = p.len(), "API tokens reloaded");
                    tx.send_replace(Arc::new(p));
                }
            }
            Reread::Unusable(why) => tracing::warn!(
                file = %file.display(),
                "the tokens file changed but cannot be used ({why}): keeping the tokens read before"
            ),
        }
    }
}

/// What one reading of the tokens file says.
#[derive(Debug, PartialEq)]
enum Reread {
    /// The same bytes as the last reading.
    Same,
    /// Its people now (with the admin).
    People(People),
    /// Changed, but not a tokens file: why.
    Unusable(String),
}

/// Compares `now` (the file's bytes, `None` when missing) with `last` and
/// reads what changed.
fn reread(file: &Path, admin: &People, last: &mut Option<Vec<u8>>, now: Option<Vec<u8>>) -> Reread {
    if now == *last {
        return Reread::Same;
    }
    *last = now.clone();
    let text = match now.map(String::from_utf8) {
        None => String::new(),
        Some(Ok(t)) => t,
        Some(Err(_)) => return Reread::Unusable("it is not UTF-8 text".into()),
    };
    match People::parse(file, &text) {
        Ok(p) => Reread::People(p.and(admin)),
        Err(e) => Reread::Unusable(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use haptic_proto::api::Role;

    #[test]
    fn each_change_is_read_and_a_broken_file_is_said_not_taken() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens.toml");
        let alice = crate::people::add(&path, "alice", Role::Operator).unwrap();
        let root = People::none().with_token("root", crate::people::ADMIN, Role::Admin);
        let mut last = std::fs::read(&path).ok();
        let now = || std::fs::read(&path).ok();
        assert_eq!(reread(&path, &root, &mut last, now()), Reread::Same);
        let bob = crate::people::add(&path, "bob", Role::Viewer).unwrap();
        let Reread::People(p) = reread(&path, &root, &mut last, now()) else {
            panic!("bob's token not read");
        };
        assert_eq!(p.who(&bob).unwrap().name, "bob");
        assert_eq!(p.who(&alice).unwrap().name, "alice");
        assert_eq!(p.who("root").unwrap().role, Role::Admin);
        std::fs::write(&path, "[[person]]\nname = ").unwrap();
        let Reread::Unusable(why) = reread(&path, &root, &mut last, now()) else {
            panic!("a broken file taken");
        };
        assert!(why.contains("tokens.toml"), "{why}");
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert!(
            matches!(reread(&path, &People::none(), &mut last, now()), Reread::Unusable(w) if w.contains("UTF-8"))
        );
        // Gone: nobody but the admin.
        std::fs::remove_file(&path).unwrap();
        let Reread::People(p) = reread(&path, &root, &mut last, now()) else {
            panic!("a removed file not read");
        };
        assert_eq!(p.len(), 1);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn the_watcher_sends_each_new_set_of_people_until_closing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens.toml");
        let alice = crate::people::add(&path, "alice", Role::Operator).unwrap();
        let (tx, mut rx) = watch::channel(Arc::new(people(Some(&path), &People::none()).unwrap()));
        let (close_tx, close_rx) = watch::channel(false);
        let task = tokio::spawn(watch(path.clone(), People::none(), tx, close_rx));
        let wait = Duration::from_secs(5);
        crate::people::remove(&path, "alice").unwrap();
        tokio::time::timeout(wait, rx.changed())
            .await
            .unwrap()
            .unwrap();
        assert!(rx.borrow_and_update().who(&alice).is_none());
        close_tx.send(true).unwrap();
        tokio::time::timeout(wait, task).await.unwrap().unwrap();
    }
}
