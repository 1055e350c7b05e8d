//! Counting what a recorder missed: each DDS writer numbers its samples, so a gap in one writer's
//! sequence numbers is a sample published and never received.

use std::collections::HashMap;
use std::hash::Hash;

/// What arrived on one topic, by writer (`W`: a DDS writer's GUID): samples received and the
/// sequence numbers a writer skipped, which are samples published but never received.
pub struct TopicTally<W> {
    last: HashMap<W, i64>,
    pub received: u64,
    pub missing: u64,
}

impl<W: Eq + Hash> Default for TopicTally<W> {
    fn default() -> Self {
        TopicTally {
            last: HashMap::new(),
            received: 0,
            missing: 0,
        }
    }
}

impl<W: Eq + Hash> TopicTally<W> {
    /// Counts one sample; a sequence number more than one past the writer's previous one means
    /// samples in between never arrived.
    pub fn see(&mut self, writer: W, sequence: i64) {
        self.received += 1;
        if let Some(previous) = self.last.insert(writer, sequence) {
            if sequence > previous + 1 {
                self.missing += (sequence - previous - 1) as u64;
            }
        }
    }

    pub fn writers(&self) -> usize {
        self.last.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_in_each_writer_s_sequence_count_as_missing() {
        let mut tally = TopicTally::default();
        for (writer, sequence) in [("a", 1), ("a", 2), ("b", 7), ("a", 5), ("b", 8), ("b", 10)] {
            tally.see(writer, sequence);
        }
        assert_eq!((tally.received, tally.missing, tally.writers()), (6, 3, 2));
    }
}
