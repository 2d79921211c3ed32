//! Repeated log lines, said once per interval with a count: a peer that
//! sends a thousand bad samples a second gets one line a second, not a
//! thousand (0.6 GB of log an hour), and nothing it sends is hidden.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a repeated line is said at most.
pub const EVERY: Duration = Duration::from_secs(1);

/// One kind of repeated line.
#[derive(Debug)]
pub struct Throttle {
    every: Duration,
    state: Mutex<(Option<Instant>, u64)>,
}

impl Default for Throttle {
    fn default() -> Throttle {
        Throttle::new(EVERY)
    }
}

impl Throttle {
    pub const fn new(every: Duration) -> Throttle {
        Throttle {
            every,
            state: Mutex::new((None, 0)),
        }
    }

    /// Whether to say it now (the first time, or `every` after the last
    /// time said); when yes, how many were not said since.
    pub fn allow(&self, now: Instant) -> Option<u64> {
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let (last, skipped) = &mut *s;
        match last {
            Some(l) if now.duration_since(*l) < self.every => {
                *skipped += 1;
                None
            }
            _ => {
                *last = Some(now);
                Some(std::mem::take(skipped))
            }
        }
    }
}

/// `tracing::warn!` through a [`Throttle`]: the line, then `(N more like
/// this not shown)` when some were held back.
#[macro_export]
macro_rules! warn_throttled {
    ($throttle:expr, $($arg:tt)+) => {
        if let Some(skipped) = $throttle.allow(::std::time::Instant::now()) {
            let line = format!($($arg)+);
            if skipped > 0 {
                ::tracing::warn!("{line} ({skipped} more like this not shown)");
            } else {
                ::tracing::warn!("{line}");
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_repeated_is_said_once_per_interval_with_the_count() {
        let t = Throttle::new(Duration::from_secs(1));
        let t0 = Instant::now();
        assert_eq!(t.allow(t0), Some(0));
        for k in 1..=999 {
            assert_eq!(t.allow(t0 + Duration::from_micros(k * 1000)), None);
        }
        assert_eq!(t.allow(t0 + Duration::from_secs(1)), Some(999));
        assert_eq!(t.allow(t0 + Duration::from_millis(1500)), None);
    }
}
