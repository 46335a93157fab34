//! Thread placement: which cores a thread may run on and whether it runs under the real-time
//! `SCHED_FIFO` policy. The control thread asks for its own core and a real-time priority
//! (`[control] cpu`, `realtime_priority`), the camera threads for the other cores
//! (`[media] cpus`), so the encoder cannot delay a control step (docs/media.md "Control loop
//! and the camera").
//!
//! Each call applies to the calling thread only, once, at its start. Where the system refuses
//! (no `CAP_SYS_NICE`, an RT budget of 0, a core outside the process's set, not Linux) the call
//! returns an error the caller logs once, and the thread runs with ordinary scheduling.

/// Where and how one thread should run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Placement {
    /// Cores the thread may run on (empty: wherever the process may).
    pub cpus: Vec<usize>,
    /// `SCHED_FIFO` priority 1–99 (0: ordinary scheduling).
    pub realtime_priority: u8,
}

impl Placement {
    /// Whether it asks for nothing.
    pub fn is_default(&self) -> bool {
        self.cpus.is_empty() && self.realtime_priority == 0
    }
}

/// Why a placement could not be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PlacementError {
    /// `sched_setaffinity` failed.
    #[error("pinning to cores {cpus:?} failed: {reason}")]
    Affinity {
        /// The cores asked for.
        cpus: Vec<usize>,
        /// The system's answer.
        reason: String,
    },
    /// `pthread_setschedparam(SCHED_FIFO)` failed (usually: not permitted).
    #[error("SCHED_FIFO priority {priority} refused: {reason}")]
    Realtime {
        /// The priority asked for.
        priority: u8,
        /// The system's answer.
        reason: String,
    },
    /// This platform has neither call.
    #[error("thread placement is not supported on this platform")]
    Unsupported,
}

/// Applies `placement` to the calling thread: affinity first, then the policy. Both are
/// attempted; the first failure is returned.
pub fn apply_to_current_thread(placement: &Placement) -> Result<(), PlacementError> {
    if placement.is_default() {
        return Ok(());
    }
    let affinity = if placement.cpus.is_empty() {
        Ok(())
    } else {
        os::set_affinity(&placement.cpus)
    };
    let realtime = if placement.realtime_priority == 0 {
        Ok(())
    } else {
        os::set_fifo(placement.realtime_priority)
    };
    affinity.and(realtime)
}

/// Applies `placement` to the calling thread and logs the outcome once under `thread`'s name.
pub fn apply_and_log(thread: &str, placement: &Placement) {
    if placement.is_default() {
        return;
    }
    match apply_to_current_thread(placement) {
        Ok(()) => tracing::info!(
            thread,
            cpus = ?placement.cpus,
            realtime_priority = placement.realtime_priority,
            "thread placed"
        ),
        Err(error) => tracing::warn!(
            thread,
            "{error}; the thread runs with ordinary scheduling where that part failed"
        ),
    }
}

/// Makes the calling thread's sleeps end within a nanosecond of their deadline instead of the
/// default 50 µs timer slack (Linux `PR_SET_TIMERSLACK`; permitted to any thread). Returns
/// whether it was applied. For threads that pace time by sleeping (the emulators' wire time), so
/// they can sleep closer to a deadline and spin less.
pub fn tighten_timer_slack() -> bool {
    os::set_timer_slack_ns(1)
}

/// The calling thread's current scheduling policy is `SCHED_FIFO` (tests and benchmarks).
pub fn current_thread_is_fifo() -> bool {
    os::is_fifo()
}

#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
mod os {
    use super::PlacementError;

    pub(super) fn set_affinity(cpus: &[usize]) -> Result<(), PlacementError> {
        let error = |reason: String| PlacementError::Affinity {
            cpus: cpus.to_vec(),
            reason,
        };
        // SAFETY: cpu_set_t is plain data; all-zero is the empty set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &cpu in cpus {
            if cpu >= libc::CPU_SETSIZE as usize {
                return Err(error(format!("core {cpu} is beyond CPU_SETSIZE")));
            }
            // SAFETY: `cpu` is below CPU_SETSIZE, the size of `set`.
            unsafe { libc::CPU_SET(cpu, &mut set) };
        }
        // SAFETY: pid 0 is the calling thread; `set` is a valid cpu_set_t of the size passed.
        let rc =
            unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
        if rc == 0 {
            Ok(())
        } else {
            Err(error(std::io::Error::last_os_error().to_string()))
        }
    }

    pub(super) fn set_fifo(priority: u8) -> Result<(), PlacementError> {
        let param = libc::sched_param {
            sched_priority: i32::from(priority.clamp(1, 99)),
        };
        // SAFETY: pthread_self() is the calling thread; `param` outlives the call.
        let rc =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc == 0 {
            Ok(())
        } else {
            Err(PlacementError::Realtime {
                priority,
                reason: std::io::Error::from_raw_os_error(rc).to_string(),
            })
        }
    }

    pub(super) fn set_timer_slack_ns(slack_ns: libc::c_ulong) -> bool {
        // SAFETY: PR_SET_TIMERSLACK takes one integer argument and changes only the calling
        // thread's timer slack; the unused arguments are zero.
        unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack_ns, 0, 0, 0) == 0 }
    }

    #[cfg(test)]
    pub(super) fn timer_slack_ns() -> i32 {
        // SAFETY: PR_GET_TIMERSLACK only reads the calling thread's timer slack.
        unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) }
    }

    pub(super) fn is_fifo() -> bool {
        // SAFETY: pid 0 is the calling thread; the call only reads.
        unsafe { libc::sched_getscheduler(0) == libc::SCHED_FIFO }
    }
}

#[cfg(not(target_os = "linux"))]
mod os {
    use super::PlacementError;

    pub(super) fn set_affinity(_cpus: &[usize]) -> Result<(), PlacementError> {
        Err(PlacementError::Unsupported)
    }

    pub(super) fn set_fifo(_priority: u8) -> Result<(), PlacementError> {
        Err(PlacementError::Unsupported)
    }

    pub(super) fn set_timer_slack_ns(_slack_ns: u64) -> bool {
        false
    }

    pub(super) fn is_fifo() -> bool {
        false
    }
}

#[cfg(test)]
mod tests;
