//! Stopping a sweep cleanly on SIGTERM or SIGINT: the handler only raises a flag, which the
//! workers read before they start a run.

use std::sync::atomic::AtomicBool;

/// Raised by the first SIGTERM or SIGINT.
static STOP: AtomicBool = AtomicBool::new(false);

#[cfg(unix)]
extern "C" fn on_signal(sig: libc::c_int) {
    STOP.store(true, std::sync::atomic::Ordering::SeqCst);
    // A second signal of the same kind ends the process as it would have without us.
    // SAFETY: signal(2) is async-signal-safe; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(sig, libc::SIG_DFL);
    }
}

/// Installs the handlers (once; later calls only return the flag) and returns the flag
/// they raise.
pub fn stop_on_term() -> &'static AtomicBool {
    #[cfg(unix)]
    {
        static INSTALLED: std::sync::Once = std::sync::Once::new();
        // SAFETY: the handler only stores to an atomic and calls signal(2), both
        // async-signal-safe.
        unsafe { crate::output::on_term_signals(&INSTALLED, on_signal) };
    }
    &STOP
}
