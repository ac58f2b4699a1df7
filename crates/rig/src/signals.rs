//! SIGINT and SIGTERM as a flag: the handler only sets an atomic, and the loop does the
//! shutdown (the ramp to 0 V, the flush), since nothing else is safe in a signal handler.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    SIGNAL.store(sig, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGINT and SIGTERM (idempotent).
pub fn install() {
    // SAFETY: the handler is async-signal-safe (two atomic stores); the sigaction struct is
    // zero-initialized and then filled with a valid handler and an empty mask.
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal as *const () as libc::sighandler_t;
        libc::sigemptyset(&mut sa.sa_mask);
        sa.sa_flags = 0;
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
    }
}

/// The flag the handler sets.
pub fn stop_flag() -> &'static AtomicBool {
    &STOP
}

/// The last signal received (0: none).
pub fn last_signal() -> i32 {
    SIGNAL.load(Ordering::SeqCst)
}
