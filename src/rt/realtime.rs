//! Opt-in real-time scheduling for the real-time runner (Linux `SCHED_FIFO`).
//!
//! The runner's deadlines (the 120 ms iteration, the staleness watchdogs) are met by waking on time.
//! On a shared machine an ordinary thread can wait tens of milliseconds for a core while compilers
//! run; a `SCHED_FIFO` thread preempts them. `palpate --rt-priority N` (or `PALPATE_RT_PRIORITY=N`,
//! N in 1..=99) runs the async runtime's threads — the one that drives the loop and the workers
//! that drive the socket and timer events — at FIFO priority N. It needs `CAP_SYS_NICE` (root, or
//! `setcap cap_sys_nice+ep palpate`) or an `rtprio` limit in `/etc/security/limits.conf`; without
//! it the runner says so once and runs at normal priority. The loop never spins: it sleeps in the
//! kernel between events, so a FIFO priority cannot starve the machine.

use std::sync::{Arc, Mutex};

use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// Why real-time scheduling could not be set.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RealtimeError {
    /// The priority is outside 1..=99.
    #[error("--rt-priority {priority}: outside 1..=99")]
    Priority {
        /// The value given.
        priority: u8,
    },
    /// The kernel refused (no `CAP_SYS_NICE` or `rtprio` limit, or not Linux).
    #[error(
        "SCHED_FIFO priority {priority} refused ({message}): running at normal priority; grant CAP_SYS_NICE or an rtprio limit"
    )]
    Refused {
        /// The priority asked for.
        priority: u8,
        /// The OS's answer.
        message: String,
    },
}

/// Puts the calling thread on `SCHED_FIFO` at `priority` (1..=99).
pub fn set_current_thread_fifo(priority: u8) -> Result<(), RealtimeError> {
    if !(1..=99).contains(&priority) {
        return Err(RealtimeError::Priority { priority });
    }
    let value = ThreadPriority::Crossplatform(
        priority
            .try_into()
            .map_err(|_| RealtimeError::Priority { priority })?,
    );
    set_thread_priority_and_policy(
        thread_native_id(),
        value,
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| RealtimeError::Refused {
        priority,
        message: format!("{e:?}"),
    })
}

/// A multi-threaded tokio runtime with `worker_threads` workers; with `priority`, the calling thread
/// and every runtime thread run at `SCHED_FIFO` `priority`. The second value is the first refusal,
/// if any (the runtime then runs at normal priority where it was refused).
pub fn runtime(
    worker_threads: usize,
    priority: Option<u8>,
) -> std::io::Result<(tokio::runtime::Runtime, Option<RealtimeError>)> {
    let refused: Arc<Mutex<Option<RealtimeError>>> = Arc::new(Mutex::new(None));
    let note = {
        let refused = Arc::clone(&refused);
        move |r: Result<(), RealtimeError>| {
            if let Err(e) = r
                && let Ok(mut slot) = refused.lock()
            {
                slot.get_or_insert(e);
            }
        }
    };
    if let Some(p) = priority {
        note(set_current_thread_fifo(p));
    }
    let mut builder = tokio::runtime::Builder::new_multi_thread();
    builder.worker_threads(worker_threads).enable_all();
    if let Some(p) = priority {
        builder.on_thread_start(move || note(set_current_thread_fifo(p)));
    }
    let runtime = builder.build()?;
    // The workers ask from their start hook; the calling thread asked first, with the same rights,
    // so its answer is the one to report.
    let first = refused.lock().ok().and_then(|slot| slot.clone());
    Ok((runtime, first))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_priority_outside_1_to_99_is_refused_before_asking_the_kernel() {
        assert_eq!(
            set_current_thread_fifo(0),
            Err(RealtimeError::Priority { priority: 0 })
        );
        assert_eq!(
            set_current_thread_fifo(100),
            Err(RealtimeError::Priority { priority: 100 })
        );
    }
}
