//! A one-slot hand-off between two threads: the producer never waits, a newer item replaces an
//! unread one (counted as dropped), the consumer waits with a timeout.

use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// The slot.
#[derive(Debug)]
pub struct Handoff<T> {
    slot: Mutex<Option<T>>,
    ready: Condvar,
}

impl<T> Default for Handoff<T> {
    fn default() -> Self {
        Self {
            slot: Mutex::new(None),
            ready: Condvar::new(),
        }
    }
}

impl<T> Handoff<T> {
    /// Puts `item` in the slot; returns true if it replaced an item nobody took (a drop).
    pub fn offer(&self, item: T) -> bool {
        let replaced = match self.slot.lock() {
            Ok(mut slot) => slot.replace(item).is_some(),
            Err(poisoned) => poisoned.into_inner().replace(item).is_some(),
        };
        self.ready.notify_one();
        replaced
    }

    /// Takes the item, waiting up to `timeout` for one.
    pub fn take(&self, timeout: Duration) -> Option<T> {
        let guard = self
            .slot
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let (mut guard, _) = self
            .ready
            .wait_timeout_while(guard, timeout, |slot| slot.is_none())
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        guard.take()
    }
}
