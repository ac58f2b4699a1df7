//! The one safe wrapper around Quanser's HIL C library (`libhil.so` of the Quanser SDK for
//! Linux), loaded at run time: no build-time dependency, no Quanser code here. Every foreign
//! call of the Quanser backend is in this file.
//!
//! The prototypes are those of the SDK's public `hil.h` (and `quanser_messages.h` for the
//! error text), with its types: `t_card`, `t_task` opaque pointers; `t_uint32`/`t_uint`
//! channel arrays (`u32`); `t_int32` counts; `t_double` voltages; `t_error` an `int`,
//! negative on failure; `t_clock` an `int` enum (`HARDWARE_CLOCK_0 = 0`).

use std::ffi::{CStr, CString, c_char, c_double, c_int, c_void};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The environment variable naming the HIL library to load instead of the SDK's.
pub const LIBRARY_ENV: &str = "HELICTL_HIL_LIBRARY";

/// Where the library is looked for when [`LIBRARY_ENV`] is not set, in order: the HIL SDK's
/// install folder (`/opt/quanser/hil_sdk`), the Debian package's library folders, and last
/// the dynamic linker's own search (`LD_LIBRARY_PATH`, `ld.so.cache`).
pub const DEFAULT_LOCATIONS: &[&str] = &[
    "/opt/quanser/hil_sdk/lib/libhil.so",
    "/usr/lib/x86_64-linux-gnu/libhil.so",
    "/usr/lib/x86_64-linux-gnu/libhil.so.1",
    "/usr/lib/libhil.so",
    "/usr/local/lib/libhil.so",
    "libhil.so",
];

/// `HARDWARE_CLOCK_0` of `t_clock`.
const HARDWARE_CLOCK_0: c_int = 0;
/// `INFINITE` samples for `hil_task_start`: run until `hil_task_stop`.
const INFINITE: u32 = u32::MAX;

type TError = c_int;
type TCard = *mut c_void;
type TTask = *mut c_void;

/// Why the HIL library could not be used.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// No candidate could be loaded.
    #[error(
        "cannot load the Quanser HIL library: {tried}; install the Quanser SDK for Linux or set {LIBRARY_ENV} to the path of libhil.so"
    )]
    Missing {
        /// Each path tried with the loader's reason.
        tried: String,
    },
    /// The library lacks a function.
    #[error(
        "{path} is not a Quanser HIL library: it has no `{symbol}` ({reason}); set {LIBRARY_ENV} to the SDK's libhil.so"
    )]
    Symbol {
        /// The library loaded.
        path: String,
        /// The function missing.
        symbol: &'static str,
        /// The loader's message.
        reason: String,
    },
}

/// A failed HIL call: its name, code and the SDK's text for the code.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{call} failed: {message} (Quanser error {code})")]
pub struct HilError {
    /// The function called.
    pub call: &'static str,
    /// Its (negative) return code.
    pub code: i32,
    /// The text of `msg_get_error_message`.
    pub message: String,
}

/// The functions of `hil.h` the backend calls.
struct Api {
    open: unsafe extern "C" fn(*const c_char, *const c_char, *mut TCard) -> TError,
    close: unsafe extern "C" fn(TCard) -> TError,
    set_encoder_counts: unsafe extern "C" fn(TCard, *const u32, u32, *const i32) -> TError,
    read_encoder: unsafe extern "C" fn(TCard, *const u32, u32, *mut i32) -> TError,
    write_analog: unsafe extern "C" fn(TCard, *const u32, u32, *const c_double) -> TError,
    watchdog_set_analog_expiration_state:
        unsafe extern "C" fn(TCard, *const u32, u32, *const c_double) -> TError,
    watchdog_start: unsafe extern "C" fn(TCard, c_double) -> TError,
    watchdog_reload: unsafe extern "C" fn(TCard) -> TError,
    watchdog_is_expired: unsafe extern "C" fn(TCard) -> TError,
    watchdog_stop: unsafe extern "C" fn(TCard) -> TError,
    task_create_encoder_reader:
        unsafe extern "C" fn(TCard, u32, *const u32, u32, *mut TTask) -> TError,
    task_start: unsafe extern "C" fn(TTask, c_int, c_double, u32) -> TError,
    task_read_encoder: unsafe extern "C" fn(TTask, u32, *mut i32) -> TError,
    task_stop: unsafe extern "C" fn(TTask) -> TError,
    task_delete: unsafe extern "C" fn(TTask) -> TError,
    /// `msg_get_error_message` (exported as `msg_get_error_messageA`, the `char` form),
    /// if the library has it.
    error_message:
        Option<unsafe extern "C" fn(*const c_char, TError, *mut c_char, usize) -> TError>,
}

/// The loaded HIL library (see the module docs).
pub struct HilLibrary {
    api: Api,
    path: String,
    // Declared last: dropped after the function pointers copied from it are gone.
    _lib: libloading::Library,
}

/// The path `HELICTL_HIL_LIBRARY` names, or [`DEFAULT_LOCATIONS`].
pub fn candidates() -> Vec<PathBuf> {
    match std::env::var_os(LIBRARY_ENV) {
        Some(p) if !p.is_empty() => vec![PathBuf::from(p)],
        _ => DEFAULT_LOCATIONS.iter().map(PathBuf::from).collect(),
    }
}

impl HilLibrary {
    /// Loads the first of [`candidates`] that loads and checks it has every function.
    pub fn load() -> Result<HilLibrary, LoadError> {
        let mut tried = Vec::new();
        for path in candidates() {
            match HilLibrary::load_from(&path) {
                Ok(l) => return Ok(l),
                Err(LoadError::Missing { tried: t }) => tried.push(t),
                Err(e) => return Err(e),
            }
        }
        Err(LoadError::Missing {
            tried: tried.join("; "),
        })
    }

    /// Loads the library at `path`.
    pub fn load_from(path: &Path) -> Result<HilLibrary, LoadError> {
        let shown = path.display().to_string();
        // SAFETY: loading runs the library's initializers. The library is the one the user
        // named (or the SDK's): trusting it to be the Quanser HIL library is the contract
        // of this backend, as linking against it would be.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| {
            let e = e.to_string();
            LoadError::Missing {
                // the loader's message usually names the path already
                tried: if e.contains(&shown) {
                    e
                } else {
                    format!("{shown}: {e}")
                },
            }
        })?;
        macro_rules! sym {
            ($name:literal) => {{
                // SAFETY: the symbol's type is the prototype of `hil.h` for this name; the
                // pointer copied out stays valid while `_lib` is loaded, which outlives it
                // in `HilLibrary`.
                let s = unsafe { lib.get(concat!($name, "\0").as_bytes()) };
                *s.map_err(|e| LoadError::Symbol {
                    path: shown.clone(),
                    symbol: $name,
                    reason: e.to_string(),
                })?
            }};
        }
        let error_message = ["msg_get_error_messageA\0", "msg_get_error_message\0"]
            .iter()
            // SAFETY: as in `sym!`, the prototype of `quanser_messages.h`.
            .find_map(|n| unsafe { lib.get(n.as_bytes()) }.ok().map(|s| *s));
        let api = Api {
            open: sym!("hil_open"),
            close: sym!("hil_close"),
            set_encoder_counts: sym!("hil_set_encoder_counts"),
            read_encoder: sym!("hil_read_encoder"),
            write_analog: sym!("hil_write_analog"),
            watchdog_set_analog_expiration_state: sym!("hil_watchdog_set_analog_expiration_state"),
            watchdog_start: sym!("hil_watchdog_start"),
            watchdog_reload: sym!("hil_watchdog_reload"),
            watchdog_is_expired: sym!("hil_watchdog_is_expired"),
            watchdog_stop: sym!("hil_watchdog_stop"),
            task_create_encoder_reader: sym!("hil_task_create_encoder_reader"),
            task_start: sym!("hil_task_start"),
            task_read_encoder: sym!("hil_task_read_encoder"),
            task_stop: sym!("hil_task_stop"),
            task_delete: sym!("hil_task_delete"),
            error_message,
        };
        Ok(HilLibrary {
            api,
            path: shown,
            _lib: lib,
        })
    }

    /// The path the library was loaded from.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The SDK's text for error `code` (`msg_get_error_message`), or a plain one.
    pub fn message(&self, code: i32) -> String {
        let Some(f) = self.api.error_message else {
            return format!("error {code} (the library has no msg_get_error_message)");
        };
        let mut buf = [0 as c_char; 512];
        // SAFETY: a NULL locale is the documented default; the buffer and its length are
        // ours and the function writes at most `length` chars, NUL-terminated.
        let r = unsafe { f(std::ptr::null(), code, buf.as_mut_ptr(), buf.len()) };
        buf[buf.len() - 1] = 0;
        if r < 0 {
            return format!("error {code}");
        }
        // SAFETY: NUL-terminated above, inside our buffer.
        let text = unsafe { CStr::from_ptr(buf.as_ptr()) };
        text.to_string_lossy().trim().to_string()
    }

    fn check(&self, call: &'static str, r: TError) -> Result<TError, HilError> {
        if r < 0 {
            Err(HilError {
                call,
                code: r,
                message: self.message(r),
            })
        } else {
            Ok(r)
        }
    }

    /// `hil_open(card_type, card_identifier, &card)`.
    pub fn open(self: &Arc<Self>, card_type: &str, id: &str) -> Result<Card, HilError> {
        let bad = |what: &str| HilError {
            call: "hil_open",
            code: 0,
            message: format!("the {what} holds a NUL character"),
        };
        let t = CString::new(card_type).map_err(|_| bad("card type"))?;
        let i = CString::new(id).map_err(|_| bad("card identifier"))?;
        let mut card: TCard = std::ptr::null_mut();
        // SAFETY: two NUL-terminated strings that outlive the call and a place for the
        // handle, as `hil_open` takes them.
        let r = unsafe { (self.api.open)(t.as_ptr(), i.as_ptr(), &mut card) };
        self.check("hil_open", r)?;
        if card.is_null() {
            return Err(HilError {
                call: "hil_open",
                code: 0,
                message: "it succeeded but returned no card handle".into(),
            });
        }
        Ok(Card {
            lib: self.clone(),
            card,
            task: None,
        })
    }
}

/// An open card (and its encoder reader task, if created). Closing it is the caller's:
/// [`Card::close`] consumes it; a `Card` dropped unclosed closes itself (outputs are the
/// caller's business before that, see the backend's shutdown).
pub struct Card {
    lib: Arc<HilLibrary>,
    card: TCard,
    task: Option<TTask>,
}

impl Card {
    /// `name`, one of the HIL calls that write two values to two channels, as `f`:
    /// `f(card, channels, 2, values)`.
    fn write_two<T>(
        &self,
        name: &'static str,
        f: unsafe extern "C" fn(TCard, *const u32, u32, *const T) -> TError,
        channels: &[u32; 2],
        values: &[T; 2],
    ) -> Result<(), HilError> {
        // SAFETY: the open card, two channels and two values in arrays of that length, the
        // arguments `f` (a function of the loaded library) takes.
        let r = unsafe { f(self.card, channels.as_ptr(), 2, values.as_ptr()) };
        self.lib.check(name, r).map(|_| ())
    }

    /// `hil_set_encoder_counts` of `channels` to `counts`.
    pub fn set_encoder_counts(
        &self,
        channels: &[u32; 2],
        counts: [i32; 2],
    ) -> Result<(), HilError> {
        let f = self.lib.api.set_encoder_counts;
        self.write_two("hil_set_encoder_counts", f, channels, &counts)
    }

    /// `hil_read_encoder` of `channels` (host-paced: the present counts).
    pub fn read_encoder(&self, channels: &[u32; 2]) -> Result<[i32; 2], HilError> {
        let mut counts = [0i32; 2];
        // SAFETY: the open card, two channels, room for two counts.
        let r = unsafe {
            (self.lib.api.read_encoder)(self.card, channels.as_ptr(), 2, counts.as_mut_ptr())
        };
        self.lib.check("hil_read_encoder", r).map(|_| counts)
    }

    /// `hil_write_analog` of `volts` (card outputs) to `channels`.
    pub fn write_analog(&self, channels: &[u32; 2], volts: [f64; 2]) -> Result<(), HilError> {
        let f = self.lib.api.write_analog;
        self.write_two("hil_write_analog", f, channels, &volts)
    }

    /// `hil_watchdog_set_analog_expiration_state`: `volts` on `channels` once expired.
    pub fn watchdog_set_analog_expiration_state(
        &self,
        channels: &[u32; 2],
        volts: [f64; 2],
    ) -> Result<(), HilError> {
        let f = self.lib.api.watchdog_set_analog_expiration_state;
        self.write_two(
            "hil_watchdog_set_analog_expiration_state",
            f,
            channels,
            &volts,
        )
    }

    /// `hil_watchdog_start` with `timeout` seconds.
    pub fn watchdog_start(&self, timeout: f64) -> Result<(), HilError> {
        // SAFETY: the open card and a number.
        let r = unsafe { (self.lib.api.watchdog_start)(self.card, timeout) };
        self.lib.check("hil_watchdog_start", r).map(|_| ())
    }

    /// `hil_watchdog_reload`: `Ok(true)` if reloaded in time, `Ok(false)` if the watchdog
    /// had already expired.
    pub fn watchdog_reload(&self) -> Result<bool, HilError> {
        // SAFETY: the open card.
        let r = unsafe { (self.lib.api.watchdog_reload)(self.card) };
        self.lib.check("hil_watchdog_reload", r).map(|r| r != 0)
    }

    /// `hil_watchdog_is_expired`.
    pub fn watchdog_is_expired(&self) -> Result<bool, HilError> {
        // SAFETY: the open card.
        let r = unsafe { (self.lib.api.watchdog_is_expired)(self.card) };
        self.lib.check("hil_watchdog_is_expired", r).map(|r| r != 0)
    }

    /// `hil_watchdog_stop`.
    pub fn watchdog_stop(&self) -> Result<(), HilError> {
        // SAFETY: the open card.
        let r = unsafe { (self.lib.api.watchdog_stop)(self.card) };
        self.lib.check("hil_watchdog_stop", r).map(|_| ())
    }

    /// `hil_task_create_encoder_reader` of `channels` with a buffer of `samples` samples,
    /// then `hil_task_start` on `HARDWARE_CLOCK_0` at `frequency` Hz, running until stopped.
    /// A task created but not started is deleted.
    pub fn start_encoder_task(
        &mut self,
        channels: &[u32; 2],
        samples: u32,
        frequency: f64,
    ) -> Result<(), HilError> {
        let mut task: TTask = std::ptr::null_mut();
        // SAFETY: the open card, two channels, a place for the task handle.
        let r = unsafe {
            (self.lib.api.task_create_encoder_reader)(
                self.card,
                samples,
                channels.as_ptr(),
                2,
                &mut task,
            )
        };
        self.lib.check("hil_task_create_encoder_reader", r)?;
        self.task = Some(task);
        // SAFETY: the task just created, a clock, a frequency, a sample count.
        let r = unsafe { (self.lib.api.task_start)(task, HARDWARE_CLOCK_0, frequency, INFINITE) };
        if let Err(e) = self.lib.check("hil_task_start", r) {
            let _ = self.delete_task();
            return Err(e);
        }
        Ok(())
    }

    /// `hil_task_read_encoder` of one sample: blocks until the card's clock has taken it.
    pub fn task_read_encoder(&self) -> Result<[i32; 2], HilError> {
        let Some(task) = self.task else {
            return Err(HilError {
                call: "hil_task_read_encoder",
                code: 0,
                message: "no task is running".into(),
            });
        };
        let mut counts = [0i32; 2];
        // SAFETY: the running task of two channels, room for one sample of two counts.
        let r = unsafe { (self.lib.api.task_read_encoder)(task, 1, counts.as_mut_ptr()) };
        match self.lib.check("hil_task_read_encoder", r)? {
            0 => Err(HilError {
                call: "hil_task_read_encoder",
                code: 0,
                message: "no sample (the task stopped)".into(),
            }),
            _ => Ok(counts),
        }
    }

    /// `hil_task_stop` then `hil_task_delete` of the task, if there is one; the first error
    /// is returned, both are called.
    pub fn delete_task(&mut self) -> Result<(), HilError> {
        let Some(task) = self.task.take() else {
            return Ok(());
        };
        // SAFETY: the task created on this card, stopped then deleted once (`take` above).
        let (stopped, deleted) = unsafe {
            (
                (self.lib.api.task_stop)(task),
                (self.lib.api.task_delete)(task),
            )
        };
        self.lib.check("hil_task_stop", stopped)?;
        self.lib.check("hil_task_delete", deleted).map(|_| ())
    }

    /// `hil_close` (the task, if any, deleted first).
    pub fn close(mut self) -> Result<(), HilError> {
        let task = self.delete_task();
        let card = std::mem::replace(&mut self.card, std::ptr::null_mut());
        // SAFETY: the card opened by `hil_open`, closed once (the handle is taken).
        let r = unsafe { (self.lib.api.close)(card) };
        task.and(self.lib.check("hil_close", r).map(|_| ()))
    }
}

impl Drop for Card {
    fn drop(&mut self) {
        if self.card.is_null() {
            return;
        }
        let _ = self.delete_task();
        // SAFETY: the card opened by `hil_open` and not closed (`close` nulls the handle).
        unsafe { (self.lib.api.close)(self.card) };
    }
}
