//! What the node knows of its sensor source: its name, when its latest
//! sample was taken, what it lost and what is wrong with how it times its
//! samples, and the latest sample it sent that was refused.

/// A refused sample this recent (beyond the silence itself) names the
/// cause of a no-data stop, s.
const REFUSED_RECENT_S: f64 = 0.1;

#[derive(Debug, Clone, Default)]
pub(super) struct Source {
    /// `sim`, `netft`, `zenoh`, ... (in the state).
    pub name: String,
    /// The latest sample's time, once one was sensed.
    pub last_t: Option<f64>,
    /// Records the source lost, when it can tell (a Net F/T).
    pub records_lost: Option<u64>,
    /// What is wrong with how the source times its samples.
    pub note: Option<String>,
    /// The latest sample refused (loop time), and why.
    pub refused: Option<(f64, String)>,
}

impl Source {
    pub fn named(name: &str) -> Source {
        Source {
            name: name.to_owned(),
            ..Source::default()
        }
    }

    /// A sample's time `ts`, taken forward past the latest one when the
    /// source's clock went back: the core's time only goes forward.
    pub fn forward(&self, ts: f64) -> f64 {
        match self.last_t {
            Some(last) => ts.max(last + 1e-6),
            None => ts,
        }
    }

    /// Why the source fell silent for `for_s` at loop time `t`, if samples
    /// came meanwhile and were refused.
    pub fn refused_while_silent(&self, t: f64, for_s: f64) -> Option<&str> {
        self.refused
            .as_ref()
            .filter(|(at, _)| t - at <= for_s + REFUSED_RECENT_S)
            .map(|(_, why)| why.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_only_goes_forward_and_a_refusal_is_told_while_recent() {
        let mut s = Source::named("zenoh");
        assert_eq!(s.forward(5.0), 5.0);
        s.last_t = Some(5.0);
        assert_eq!(s.forward(6.0), 6.0);
        assert!(s.forward(4.0) > 5.0, "a clock that went back");
        s.refused = Some((10.0, "not a number".into()));
        assert_eq!(s.refused_while_silent(10.3, 0.25), Some("not a number"));
        assert_eq!(s.refused_while_silent(10.5, 0.25), None);
    }
}
