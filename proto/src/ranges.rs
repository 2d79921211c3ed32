//! The named ranges of the wire: one meaning per name, used by every
//! declaration that holds such a value (the configuration's
//! [`section!`](crate::section)s, the payloads'
//! [`payload!`](macro@crate::payload)s, the virtual touches, the HTTP bodies),
//! so that a range is written once and its check, its JSON Schema and its
//! documentation follow. A leaf: it depends on [`crate::schema`] only.
//!
//! Each is declared on one line with what it is for; [`ALL`] lists them,
//! and the table of `docs/deployment.md` is [`markdown_table`]'s (a test
//! checks it). A payload larger than [`MAX_PAYLOAD_BYTES`] is refused
//! before it is parsed.

use crate::schema::{Limit, above, chars, range};

/// The largest payload any key accepts, bytes. A sensing configuration with
/// its defaults is about 4 KiB; the gateway refuses to store one whose push
/// would not fit (64 built-in templates of 256 points could).
pub const MAX_PAYLOAD_BYTES: usize = 256 * 1024;

/// Declares each named range (its doc, its name, its limit, what it is
/// for) and [`ALL`], the list of them.
macro_rules! named_ranges {
    ($( $(#[$doc:meta])* $name:ident = $limit:expr, $what:literal; )*) => {
        $( $(#[$doc])* pub const $name: Limit = $limit; )*
        /// Every named range: its name, its limit and what it is for.
        pub const ALL: &[(&str, Limit, &str)] = &[$((stringify!($name), $name, $what)),*];
    };
}

named_ranges! {
    /// Robot and gateway ids, a goal's source: one safe key chunk (no `/`,
    /// `*`, `$`, `#`, `?`), checked by [`crate::keys::check_id`] where an id
    /// enters and by every payload that carries one.
    ID = chars(1, 64).key_chars(), "robot, gateway and goal source ids (key chunks)";
    /// A goal id: a gateway's id, its process nonce and a counter.
    GOAL_ID = chars(1, 128), "goal ids";
    /// Who asks for something, kept in the history.
    BY = chars(1, 64), "who asks";
    /// A name of the workspace (territory, level).
    NAME = chars(1, 64), "a name of the workspace (territory, level)";
    /// A taught gesture's name (`gesture:<name>` stays within [`BY`] where a
    /// goal records who asked).
    GESTURE_NAME = chars(1, 48).key_chars(), "a taught gesture's name";
    /// Why a reset is asked.
    REASON = chars(1, 500), "why a reset is asked";
    /// What a node says: an emergency's detail, a refusal's reason.
    DETAIL = chars(0, 1000), "what a node says (details, refusals)";

    /// A wall-clock stamp, Unix seconds.
    STAMP_S = range(0.0, 1e11), "wall-clock stamps, Unix seconds";
    /// A point of the shell, or a length of its geometry, armor frame, m:
    /// within 2 m of the armor frame's origin.
    SHELL_M = range(-2.0, 2.0), "points of the shell and its geometry, armor frame, m";
    /// Any point or length a node reports in the armor frame (a contact
    /// point, its sigma, a stroke's start), m.
    ARMOR_M = range(-10.0, 10.0), "any point or length a node reports in the armor frame, m";
    /// A position in the workspace frame, m.
    WORKSPACE_M = range(-10.0, 10.0), "positions in the workspace frame, m";
    /// An angle, rad.
    ANGLE_RAD = range(-7.0, 7.0), "angles, rad";
    /// A force (N) or a moment (N m) a node reports: far beyond what the
    /// readings' own limit ([`READING`], 192 of them) can sum to, so that a
    /// real stop's figures are never refused; the bound is what keeps them
    /// finite.
    FORCE_N = range(-1e9, 1e9), "forces (N) and moments (N m) a node reports";
    /// A rate of force, N/s.
    FORCE_RATE = range(-1e12, 1e12), "rates of force, N/s";
    /// A force a hand can put on a shell (a virtual touch's), N.
    HAND_FORCE_N = above(0.0, 150.0), "forces a hand can put on a shell, N";
    /// The raw readings of one sample of a sensor driver (counts converted to
    /// N or N m): 64 three-axis sensors at most.
    READING = range(-1e5, 1e5).items(1, 192), "raw sensor readings";
    /// A speed, m/s.
    SPEED_MPS = range(0.0, 10.0), "speeds, m/s";
    /// A goal's cruise speed, m/s.
    CRUISE_MPS = above(0.0, 10.0), "a goal's cruise speed, m/s";
    /// A duration a node reports about its loop, s.
    LOOP_S = range(0.0, 1e6), "durations a node reports about its loop, s";
    /// A sensor channel's level, margin, bias or drift rate, in the channel's
    /// unit (N, N m, or per second).
    CHANNEL = range(-1e6, 1e6), "a sensor channel's level or margin, N or N m";
    /// A gateway's epoch: when its tenure as the cell's active gateway
    /// began, ms since 1970, and always above the one before it.
    EPOCH = range(1.0, 1e14), "a gateway's epoch (its tenure's start), ms since 1970";
    /// Seconds since something happened.
    SINCE_S = range(0.0, 1e10), "seconds since something happened";
}

/// The table of the named ranges, in Markdown: name, what it is for, range.
pub fn markdown_table() -> String {
    let mut out = String::from("| name | what | range |\n|---|---|---|\n");
    for (name, limit, what) in ALL {
        out.push_str(&format!("| `{name}` | {what} | {} |\n", limit.in_words()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_says_each_range_in_words() {
        let table = markdown_table();
        assert_eq!(table.lines().count(), 2 + ALL.len());
        for row in [
            "| `ID` | robot, gateway and goal source ids (key chunks) | 1 to 64 characters of `A-Za-z0-9_-` |",
            "| `HAND_FORCE_N` | forces a hand can put on a shell, N | (0, 150] |",
            "| `READING` | raw sensor readings | [-100000, 100000], 1 to 192 items |",
        ] {
            assert!(table.contains(row), "{row} not in\n{table}");
        }
    }

    #[test]
    fn the_id_pattern_is_the_id_rule() {
        assert_eq!(ID.pattern(), "^[A-Za-z0-9_-]{1,64}$");
        assert_eq!(GESTURE_NAME.pattern(), "^[A-Za-z0-9_-]{1,48}$");
    }
}
