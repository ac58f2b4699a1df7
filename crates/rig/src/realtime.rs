//! `--realtime`: SCHED_FIFO and locked memory, and a plain report of what was granted.

use serde::Serialize;

/// What `--realtime` obtained.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealtimeReport {
    /// Whether it was asked for.
    pub requested: bool,
    /// SCHED_FIFO at this priority, if granted.
    pub sched_fifo_priority: Option<i32>,
    /// Whether all memory is locked (`mlockall`).
    pub memory_locked: bool,
    /// What was refused and why, in words.
    pub message: String,
}

/// The SCHED_FIFO priority asked for (of 1–99; below the kernel's own threads at 99).
pub const PRIORITY: i32 = 80;

/// Asks for SCHED_FIFO at [`PRIORITY`] and `mlockall(MCL_CURRENT | MCL_FUTURE)`.
pub fn request() -> RealtimeReport {
    let mut msgs = Vec::new();
    let param = libc::sched_param {
        sched_priority: PRIORITY,
    };
    // SAFETY: pid 0 is this thread; `param` is a valid sched_param.
    let fifo = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
    if !fifo {
        msgs.push(format!(
            "SCHED_FIFO not granted ({}); needs root, CAP_SYS_NICE or an rtprio limit (ulimit -r)",
            std::io::Error::last_os_error()
        ));
    }
    // SAFETY: mlockall takes flags only.
    let locked = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    if !locked {
        msgs.push(format!(
            "memory not locked ({}); needs CAP_IPC_LOCK or a memlock limit (ulimit -l)",
            std::io::Error::last_os_error()
        ));
    }
    RealtimeReport {
        requested: true,
        sched_fifo_priority: fifo.then_some(PRIORITY),
        memory_locked: locked,
        message: if msgs.is_empty() {
            "SCHED_FIFO and locked memory granted".into()
        } else {
            msgs.join("; ")
        },
    }
}

/// The report when `--realtime` was not given.
pub fn not_requested() -> RealtimeReport {
    RealtimeReport {
        requested: false,
        sched_fifo_priority: None,
        memory_locked: false,
        message: "not requested (--realtime)".into(),
    }
}
