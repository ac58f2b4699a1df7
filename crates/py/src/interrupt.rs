//! Long calls that a Ctrl-C stops, and NumPy's C API fetched where an interrupt cannot turn
//! into a panic.
//!
//! Python runs signal handlers only on its main thread and only when that thread executes
//! Python code or calls `PyErr_CheckSignals`. A run with the GIL released does neither, so
//! [`interruptible`] runs the work on a thread of its own while the calling thread waits
//! with the GIL released, re-attaching every [`POLL`] to call `Python::check_signals`. When
//! a handler raises (`KeyboardInterrupt` from the default SIGINT handler), the work is told
//! to stop through a flag it looks at, and the caller gets the handler's exception itself.
//!
//! rust-numpy fetches NumPy's C API capsule on the first array conversion and panics when
//! that fails, which it does when a pending interrupt fires inside the Python code of the
//! fetch (`numpy.lib.NumpyVersion`). [`numpy_ready`] makes that first conversion at import
//! time and before every conversion until it succeeds, catching the panic (silently) and
//! raising a plain `KeyboardInterrupt` (or an `ImportError` for any other cause).

use std::cell::Cell;
use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use helictl_plugin::boundary::panic_text;
use numpy::PyArray1;
use pyo3::exceptions::{PyImportError, PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;

/// How often a waiting call looks at Python's signals: well inside the 100 ms a Ctrl-C may
/// take, and rare enough to cost nothing next to a run.
pub const POLL: Duration = Duration::from_millis(5);

/// Runs `work` with the GIL released on a scoped thread and returns its result, checking
/// Python's signals every [`POLL`] from the calling thread and calling `tick` there (with
/// the GIL: a progress callback). When either raises, `stop` is set, the work is waited for
/// (it must end soon once `stop` is set) and the exception is returned. `tick` is called once
/// more when the work has ended.
pub fn interruptible<T, W, K>(
    py: Python<'_>,
    stop: &AtomicBool,
    work: W,
    mut tick: K,
) -> PyResult<T>
where
    T: Send,
    W: FnOnce() -> T + Send,
    K: FnMut(Python<'_>) -> PyResult<()> + Send,
{
    py.detach(|| {
        std::thread::scope(|scope| {
            let (tx, rx) = mpsc::channel::<()>();
            let worker = scope.spawn(move || {
                let out = work();
                // The receiver may be gone after an interrupt: nothing waits then.
                let _ = tx.send(());
                out
            });
            let mut raised = None;
            loop {
                match rx.recv_timeout(POLL) {
                    Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                }
                let checked = Python::attach(|py| py.check_signals().and_then(|()| tick(py)));
                if let Err(e) = checked {
                    stop.store(true, Ordering::Relaxed);
                    raised = Some(e);
                    break;
                }
            }
            let out = worker.join();
            if let Some(e) = raised {
                return Err(e);
            }
            // A last tick, so that a progress bar shows the end.
            Python::attach(tick)?;
            // The work catches its own panics (`engine::no_panic`); this is a last resort.
            out.map_err(|_| PyRuntimeError::new_err("helictl: internal error (worker panicked)"))
        })
    })
}

thread_local! {
    /// Set while [`numpy_ready`] provokes the capsule fetch: its panic is expected and caught.
    static QUIET_PANIC: Cell<bool> = const { Cell::new(false) };
}

/// Installs (once) a panic hook that stays silent for the panic [`numpy_ready`] catches and
/// hands every other panic to the previous hook.
fn install_quiet_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET_PANIC.with(Cell::get) {
                previous(info);
            }
        }));
    });
}

/// Whether NumPy's C API has been fetched.
static NUMPY_READY: AtomicBool = AtomicBool::new(false);

/// Fetches NumPy's C API (the capsule and the array type rust-numpy hands data over with)
/// unless that is done already; a failure is a Python exception, never a panic: a plain
/// `KeyboardInterrupt` when an interrupt struck during the fetch, else an `ImportError`.
pub fn numpy_ready(py: Python<'_>) -> PyResult<()> {
    if NUMPY_READY.load(Ordering::Acquire) {
        return Ok(());
    }
    install_quiet_hook();
    QUIET_PANIC.with(|q| q.set(true));
    let fetched = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let _ = PyArray1::from_vec(py, vec![0.0_f64]);
    }));
    QUIET_PANIC.with(|q| q.set(false));
    match fetched {
        Ok(()) => {
            NUMPY_READY.store(true, Ordering::Release);
            Ok(())
        }
        Err(payload) => {
            let what = panic_text(payload.as_ref()).unwrap_or_default();
            if what.contains("KeyboardInterrupt") {
                Err(PyKeyboardInterrupt::new_err(()))
            } else {
                Err(PyImportError::new_err(format!(
                    "helictl: cannot use NumPy's C API: {what}"
                )))
            }
        }
    }
}
