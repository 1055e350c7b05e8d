//! Replaying at the recorded pace: message k is due `(log_time_k - log_time_0) / rate` after the
//! first one was sent.

use std::time::{Duration, Instant};

/// Says how long to wait before sending a message with a given log time.
#[derive(Debug, Clone)]
pub struct Pacer {
    rate: f64,
    origin: Option<(u64, Instant)>,
}

impl Pacer {
    /// `rate` 1.0 is the recorded pace, 2.0 twice as fast. Non-positive or non-finite rates are
    /// taken as 1.0.
    pub fn new(rate: f64) -> Self {
        let rate = if rate.is_finite() && rate > 0.0 {
            rate
        } else {
            1.0
        };
        Self { rate, origin: None }
    }

    /// How long from `now` until the message logged at `log_time_ns` is due.
    pub fn delay_until_due(&mut self, log_time_ns: u64, now: Instant) -> Duration {
        let (first_log, first_instant) = *self.origin.get_or_insert((log_time_ns, now));
        let offset_ns = log_time_ns.saturating_sub(first_log) as f64 / self.rate;
        let due = first_instant + Duration::from_nanos(offset_ns as u64);
        due.saturating_duration_since(now)
    }

    /// Sleeps the calling thread until the message is due.
    pub fn wait_for(&mut self, log_time_ns: u64) {
        let delay = self.delay_until_due(log_time_ns, Instant::now());
        if !delay.is_zero() {
            std::thread::sleep(delay);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_recorded_spacing_scaled_by_rate() {
        let mut pacer = Pacer::new(2.0);
        let start = Instant::now();
        assert_eq!(pacer.delay_until_due(1_000_000_000, start), Duration::ZERO);
        assert_eq!(
            pacer.delay_until_due(1_500_000_000, start),
            Duration::from_millis(250)
        );
        let later = start + Duration::from_millis(300);
        assert_eq!(pacer.delay_until_due(1_500_000_000, later), Duration::ZERO);
        assert_eq!(Pacer::new(f64::NAN).rate, 1.0);
    }
}
