//! Log lines about refused or dropped input, at most one a second per kind: a flood of bad input
//! must not become a flood of log lines, and the reader still learns how many there were.

/// Shortest interval between two log lines of one kind, s: one a second keeps a log readable under
/// a flood and still shows within a second that something is wrong (docs/security.md: a wrong key shows within a second).
pub const LOG_EVERY_S: f64 = 1.0;

/// Counts one kind of event and says when to log it: the first at once, then at most every
/// `LOG_EVERY_S`.
#[derive(Debug, Default, Clone, Copy)]
pub struct RateLog {
    since_log: u64,
    last_s: Option<f64>,
}

impl RateLog {
    /// One more event at time `now_s` (any clock in seconds; a clock stepped back counts as near);
    /// Some(n): log now, n events since the last log line.
    pub fn note(&mut self, now_s: f64) -> Option<u64> {
        self.since_log += 1;
        if self.last_s.is_some_and(|t| (now_s - t).abs() < LOG_EVERY_S) {
            return None;
        }
        self.last_s = Some(now_s);
        Some(std::mem::take(&mut self.since_log))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_at_once_then_one_a_second_with_the_count() {
        let mut l = RateLog::default();
        assert_eq!(l.note(10.0), Some(1));
        assert_eq!(l.note(10.2), None);
        assert_eq!(l.note(10.9), None);
        assert_eq!(l.note(11.0), Some(3));
        assert_eq!(l.note(10.5), None, "a clock stepped back is near");
    }
}
