//! The named ranges of the wire: one meaning per name, used by every
//! declaration that holds such a value (the configuration's
//! [`section!`](crate::section)s, the payloads'
//! [`payload!`](macro@crate::payload)s, the virtual touches, the HTTP bodies),
//! so that a range is written once and its check, its JSON Schema and its
//! documentation follow. A leaf: it depends on [`crate::schema`] only.
//!
//! | name | what | range |
//! |---|---|---|
//! | [`ID`] | robot, gateway and goal source ids (key chunks) | 1 to 64 of `A-Z a-z 0-9 _ -` |
//! | [`GOAL_ID`] | goal ids | 1 to 128 characters |
//! | [`BY`] | who asks | 1 to 64 characters |
//! | [`NAME`] | a name of the workspace (territory, level) | 1 to 64 characters |
//! | [`GESTURE_NAME`] | a taught gesture's name | 1 to 48 of `A-Z a-z 0-9 _ -` |
//! | [`REASON`] | why a reset is asked | 1 to 500 characters |
//! | [`DETAIL`] | what a node says (details, refusals) | 0 to 1000 characters |
//! | [`STAMP_S`] | wall-clock stamps, Unix seconds | 0 to 1e11 |
//! | [`SHELL_M`] | points of the shell and its geometry, armor frame, m | ±2 |
//! | [`ARMOR_M`] | any point or length a node reports in the armor frame, m | ±10 |
//! | [`WORKSPACE_M`] | positions in the workspace frame, m | ±10 |
//! | [`ANGLE_RAD`] | angles, rad | ±7 |
//! | [`FORCE_N`] | forces (N) and moments (N m) a node reports | ±1e9 |
//! | [`FORCE_RATE`] | rates of force, N/s | ±1e12 |
//! | [`HAND_FORCE_N`] | forces a hand can put on a shell, N | (0, 150] |
//! | [`READING`] | raw sensor readings | ±1e5 each, 1 to 192 of them |
//! | [`SPEED_MPS`] | speeds, m/s | 0 to 10 |
//! | [`CRUISE_MPS`] | a goal's cruise speed, m/s | (0, 10] |
//! | [`LOOP_S`] | durations a node reports about its loop, s | 0 to 1e6 |
//! | [`CHANNEL`] | a sensor channel's level or margin, N or N m | ±1e6 |
//! | [`SINCE_S`] | seconds since something happened | 0 to 1e10 |
//!
//! A payload larger than [`MAX_PAYLOAD_BYTES`] is refused before it is
//! parsed.

use crate::schema::{Limit, above, chars, range};

/// The largest payload any key accepts, bytes. A sensing configuration with
/// its defaults is about 4 KiB; the gateway refuses to store one whose push
/// would not fit (64 built-in templates of 256 points could).
pub const MAX_PAYLOAD_BYTES: usize = 256 * 1024;

/// Robot and gateway ids, a goal's source: one safe key chunk (no `/`,
/// `*`, `$`, `#`, `?`), checked by [`crate::keys::check_id`] where an id
/// enters and by every payload that carries one.
pub const ID: Limit = chars(1, 64).key_chars();
/// A goal id: a gateway's id, its process nonce and a counter.
pub const GOAL_ID: Limit = chars(1, 128);
/// Who asks for something, kept in the history.
pub const BY: Limit = chars(1, 64);
/// A name of the workspace (territory, level).
pub const NAME: Limit = chars(1, 64);
/// A taught gesture's name (`gesture:<name>` stays within [`BY`] where a
/// goal records who asked).
pub const GESTURE_NAME: Limit = chars(1, 48).key_chars();
/// Why a reset is asked.
pub const REASON: Limit = chars(1, 500);
/// What a node says: an emergency's detail, a refusal's reason.
pub const DETAIL: Limit = chars(0, 1000);

/// A wall-clock stamp, Unix seconds.
pub const STAMP_S: Limit = range(0.0, 1e11);
/// A point of the shell, or a length of its geometry, armor frame, m:
/// within 2 m of the armor frame's origin.
pub const SHELL_M: Limit = range(-2.0, 2.0);
/// Any point or length a node reports in the armor frame (a contact
/// point, its sigma, a stroke's start), m.
pub const ARMOR_M: Limit = range(-10.0, 10.0);
/// A position in the workspace frame, m.
pub const WORKSPACE_M: Limit = range(-10.0, 10.0);
/// An angle, rad.
pub const ANGLE_RAD: Limit = range(-7.0, 7.0);
/// A force (N) or a moment (N m) a node reports: far beyond what the
/// readings' own limit ([`READING`], 192 of them) can sum to, so that a
/// real stop's figures are never refused; the bound is what keeps them
/// finite.
pub const FORCE_N: Limit = range(-1e9, 1e9);
/// A rate of force, N/s.
pub const FORCE_RATE: Limit = range(-1e12, 1e12);
/// A force a hand can put on a shell (a virtual touch's), N.
pub const HAND_FORCE_N: Limit = above(0.0, 150.0);
/// The raw readings of one sample of a sensor driver (counts converted to
/// N or N m): 64 three-axis sensors at most.
pub const READING: Limit = range(-1e5, 1e5).items(1, 192);
/// A speed, m/s.
pub const SPEED_MPS: Limit = range(0.0, 10.0);
/// A goal's cruise speed, m/s.
pub const CRUISE_MPS: Limit = above(0.0, 10.0);
/// A duration a node reports about its loop, s.
pub const LOOP_S: Limit = range(0.0, 1e6);
/// A sensor channel's level, margin, bias or drift rate, in the channel's
/// unit (N, N m, or per second).
pub const CHANNEL: Limit = range(-1e6, 1e6);
/// Seconds since something happened.
pub const SINCE_S: Limit = range(0.0, 1e10);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_id_pattern_is_the_id_rule() {
        assert_eq!(ID.pattern(), "^[A-Za-z0-9_-]{1,64}$");
        assert_eq!(GESTURE_NAME.pattern(), "^[A-Za-z0-9_-]{1,48}$");
    }
}
