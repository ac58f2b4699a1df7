//! # helictl-plugin
//!
//! Controllers in shared libraries: a C (or any language's) plugin built against
//! `include/helictl_plugin.h` exports one symbol, `helictl_plugin_v1`, returning a static
//! [`HelictlPluginV1`] table of function pointers. [`Plugin::open`] loads the library, checks
//! the table's `abi` before anything else is read or called, and [`Plugin::create`] makes one
//! instance, a [`PluginController`]: a [`Controller`] that every helictl driver runs through
//! the same control path as a built-in.
//!
//! Every foreign call of helictl goes through this crate, and through these two types only:
//! the `unsafe` is here and nowhere else. No Rust code is called from the plugin (there are
//! no callbacks), so no panic can unwind across the boundary; a failing plugin reports by
//! its return values (a NULL `create` with its `err` text, a non-zero `step`), which become
//! [`PluginError`]s and [`Controller::fault`]s.
//!
//! A library stays loaded for the rest of the process once opened (sweeps create one
//! instance per run from it); it is opened afresh when the file at its path changes.
#![warn(missing_docs)]

pub mod boundary;

use std::collections::HashMap;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::SystemTime;

use helictl_core::controller::Controller;
use helictl_core::plant::State;
use helictl_core::reference::RefSample;
use helictl_core::{Real, Vec2};

/// The version of the plugin ABI this helictl speaks (`HELICTL_PLUGIN_ABI` of the header).
pub const HELICTL_PLUGIN_ABI: u32 = 1;

/// The one symbol a plugin exports: `const HelictlPluginV1 *helictl_plugin_v1(void)`.
pub const ENTRY_SYMBOL: &str = "helictl_plugin_v1";

/// The size of the buffer `create` may write its error message into (bytes, with the NUL).
pub const ERR_LEN: usize = 1024;

/// `create(config_json, err, err_len)`: a new instance, or NULL with a message in `err`.
pub type CreateFn = unsafe extern "C" fn(*const c_char, *mut c_char, usize) -> *mut c_void;
/// `step(self, t, y[4], ref[6], u[2])`: 0, or non-zero to stop the run.
pub type StepFn = unsafe extern "C" fn(*mut c_void, f64, *const f64, *const f64, *mut f64) -> c_int;
/// `reset(self)` and `destroy(self)`.
pub type InstanceFn = unsafe extern "C" fn(*mut c_void);

/// The table a plugin's `helictl_plugin_v1` returns: `HelictlPluginV1` of
/// `include/helictl_plugin.h`, field for field (a test compiles the header and compares
/// every offset).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct HelictlPluginV1 {
    /// [`HELICTL_PLUGIN_ABI`]; read before any other field.
    pub abi: u32,
    /// The plugin's name (NUL-terminated; NULL: the file's name is used).
    pub name: *const c_char,
    /// Makes an instance from the configuration JSON (required).
    pub create: Option<CreateFn>,
    /// One control step (required).
    pub step: Option<StepFn>,
    /// Back to the initial state (may be NULL: nothing to reset).
    pub reset: Option<InstanceFn>,
    /// Frees an instance (may be NULL: nothing to free).
    pub destroy: Option<InstanceFn>,
}

/// Why a plugin could not be loaded or could not make an instance: bad input, reported
/// before a run starts.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PluginError {
    /// No file at the library path.
    #[error(
        "plugin library {path}: no such file ({message}); `library` names a shared library built against include/helictl_plugin.h, relative to the scenario file or absolute"
    )]
    Missing {
        /// The path looked at.
        path: String,
        /// The OS error.
        message: String,
    },
    /// The dynamic loader refused the file.
    #[error("plugin library {path} cannot be loaded: {message}")]
    Load {
        /// The library.
        path: String,
        /// The loader's message.
        message: String,
    },
    /// The library does not export [`ENTRY_SYMBOL`].
    #[error(
        "plugin library {path} does not export the symbol `helictl_plugin_v1` (`const HelictlPluginV1 *helictl_plugin_v1(void)` of include/helictl_plugin.h): {message}"
    )]
    Symbol {
        /// The library.
        path: String,
        /// The loader's message.
        message: String,
    },
    /// `helictl_plugin_v1()` returned NULL.
    #[error(
        "plugin library {path}: helictl_plugin_v1() returned NULL; it must return a pointer to a static HelictlPluginV1"
    )]
    NullTable {
        /// The library.
        path: String,
    },
    /// The table's `abi` is not [`HELICTL_PLUGIN_ABI`].
    #[error(
        "plugin library {path}: abi = {found}, but this helictl speaks HELICTL_PLUGIN_ABI {expected}; rebuild the plugin against include/helictl_plugin.h"
    )]
    Abi {
        /// The library.
        path: String,
        /// Its `abi` field.
        found: u32,
        /// [`HELICTL_PLUGIN_ABI`].
        expected: u32,
    },
    /// A required function pointer is NULL.
    #[error(
        "plugin library {path}: the function `{field}` of HelictlPluginV1 is NULL; `create` and `step` are required"
    )]
    MissingFunction {
        /// The library.
        path: String,
        /// `create` or `step`.
        field: &'static str,
    },
    /// `create` returned NULL.
    #[error("plugin `{plugin}` ({path}): create failed: {message}")]
    Create {
        /// The plugin's name.
        plugin: String,
        /// The library.
        path: String,
        /// The text `create` wrote into `err` (`(no message)` when it wrote none).
        message: String,
    },
    /// The configuration JSON holds a NUL byte, so C cannot read it.
    #[error("plugin `{plugin}`: config_json holds a NUL byte at byte {at}")]
    Config {
        /// The plugin's name.
        plugin: String,
        /// Where.
        at: usize,
    },
}

/// A loaded plugin library: its table checked and its function pointers copied.
#[derive(Debug)]
pub struct Plugin {
    path: PathBuf,
    name: String,
    create: CreateFn,
    step: StepFn,
    reset: Option<InstanceFn>,
    destroy: Option<InstanceFn>,
    // Last: the function pointers above point into it, so it stays loaded while they live.
    _library: libloading::Library,
}

type CacheKey = (PathBuf, Option<SystemTime>, u64);

fn cache() -> &'static Mutex<HashMap<CacheKey, Arc<Plugin>>> {
    static CACHE: OnceLock<Mutex<HashMap<CacheKey, Arc<Plugin>>>> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

impl Plugin {
    /// Loads the plugin at `path` (or returns the one loaded already from the same,
    /// unchanged file), checks its `abi` and its required functions.
    pub fn open(path: &Path) -> Result<Arc<Plugin>, PluginError> {
        let shown = path.display().to_string();
        let meta = std::fs::metadata(path).map_err(|e| PluginError::Missing {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        if !meta.is_file() {
            return Err(PluginError::Missing {
                path: shown,
                message: "not a regular file".into(),
            });
        }
        let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        let key = (canonical, meta.modified().ok(), meta.len());
        let mut cached = cache().lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = cached.get(&key) {
            return Ok(p.clone());
        }
        let plugin = Arc::new(Plugin::load(path)?);
        cached.insert(key, plugin.clone());
        Ok(plugin)
    }

    fn load(path: &Path) -> Result<Plugin, PluginError> {
        let shown = path.display().to_string();
        // SAFETY: loading runs the library's initialisers; a plugin is code the user chose
        // to run, as a program on their PATH is.
        let library = unsafe { libloading::Library::new(path) }.map_err(|e| PluginError::Load {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        type Entry = unsafe extern "C" fn() -> *const HelictlPluginV1;
        // SAFETY: the symbol's type is the one the header declares.
        let entry: Entry = unsafe { library.get::<Entry>(ENTRY_SYMBOL.as_bytes()) }
            .map(|s| *s)
            .map_err(|e| PluginError::Symbol {
                path: shown.clone(),
                message: e.to_string(),
            })?;
        // SAFETY: a function of no arguments, as declared.
        let table = unsafe { entry() };
        if table.is_null() {
            return Err(PluginError::NullTable { path: shown });
        }
        // SAFETY: every ABI version begins with `uint32_t abi`; nothing past it is read
        // before it matches.
        let abi = unsafe { table.cast::<u32>().read_unaligned() };
        if abi != HELICTL_PLUGIN_ABI {
            return Err(PluginError::Abi {
                path: shown,
                found: abi,
                expected: HELICTL_PLUGIN_ABI,
            });
        }
        // SAFETY: ABI 1: the table is a HelictlPluginV1, static in the loaded library.
        let t = unsafe { table.read() };
        let missing = |field| PluginError::MissingFunction {
            path: shown.clone(),
            field,
        };
        let create = t.create.ok_or_else(|| missing("create"))?;
        let step = t.step.ok_or_else(|| missing("step"))?;
        Ok(Plugin {
            path: path.to_path_buf(),
            name: plugin_name(t.name, path),
            create,
            step,
            reset: t.reset,
            destroy: t.destroy,
            _library: library,
        })
    }

    /// The plugin's `name`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The library's path, as it was opened.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// One instance, made by the plugin's `create` from `config_json`.
    pub fn create(self: &Arc<Self>, config_json: &str) -> Result<PluginController, PluginError> {
        let json = CString::new(config_json).map_err(|e| PluginError::Config {
            plugin: self.name.clone(),
            at: e.nul_position(),
        })?;
        let mut err = [0 as c_char; ERR_LEN];
        // SAFETY: a NUL-terminated string and a buffer of ERR_LEN bytes, as the header says.
        let handle = unsafe { (self.create)(json.as_ptr(), err.as_mut_ptr(), ERR_LEN) };
        let Some(handle) = NonNull::new(handle) else {
            err[ERR_LEN - 1] = 0;
            // SAFETY: NUL-terminated within the buffer (its last byte was just set).
            let text = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy();
            let text = text.trim();
            return Err(PluginError::Create {
                plugin: self.name.clone(),
                path: self.path.display().to_string(),
                message: if text.is_empty() {
                    "(no message)".into()
                } else {
                    text.to_string()
                },
            });
        };
        Ok(PluginController {
            plugin: self.clone(),
            handle,
            fault: None,
        })
    }
}

/// The table's `name`, at most 256 bytes of it; the file's stem when NULL or empty.
fn plugin_name(name: *const c_char, path: &Path) -> String {
    let stem = || {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "plugin".into())
    };
    if name.is_null() {
        return stem();
    }
    // SAFETY: a NUL-terminated string (the header's contract), read up to 256 bytes.
    let bytes: Vec<u8> = (0..256)
        .map(|i| unsafe { *name.add(i) } as u8)
        .take_while(|&b| b != 0)
        .collect();
    let s = String::from_utf8_lossy(&bytes).into_owned();
    if s.is_empty() { stem() } else { s }
}

/// One instance of a plugin: a [`Controller`] whose every call goes to the plugin. It frees
/// the instance (`destroy`) when dropped.
#[derive(Debug)]
pub struct PluginController {
    plugin: Arc<Plugin>,
    handle: NonNull<c_void>,
    fault: Option<String>,
}

// SAFETY: the header's contract: an instance is used by one thread at a time (helictl's
// drivers own it), and may be moved to another thread between calls.
unsafe impl Send for PluginController {}

impl PluginController {
    /// The plugin this instance belongs to.
    pub fn plugin(&self) -> &Plugin {
        &self.plugin
    }
}

impl Controller for PluginController {
    /// Calls the plugin's `step`; `u` starts as NaN, so a `step` that writes no command
    /// gives a non-finite one. A non-zero return is recorded as the [`fault`](Self::fault).
    fn step(&mut self, t: Real, y: &State, r: &RefSample) -> Vec2 {
        let y = y.to_array();
        let r = r.to_array();
        let mut u = [Real::NAN; 2];
        // SAFETY: a live instance, 4, 6 and 2 doubles, as the header says.
        let status = unsafe {
            (self.plugin.step)(
                self.handle.as_ptr(),
                t,
                y.as_ptr(),
                r.as_ptr(),
                u.as_mut_ptr(),
            )
        };
        self.fault = (status != 0).then(|| format!("its step returned {status}"));
        Vec2::new(u[0], u[1])
    }

    fn reset(&mut self) {
        self.fault = None;
        if let Some(reset) = self.plugin.reset {
            // SAFETY: a live instance.
            unsafe { reset(self.handle.as_ptr()) }
        }
    }

    fn fault(&self) -> Option<&str> {
        self.fault.as_deref()
    }
}

impl Drop for PluginController {
    fn drop(&mut self) {
        if let Some(destroy) = self.plugin.destroy {
            // SAFETY: a live instance, destroyed once.
            unsafe { destroy(self.handle.as_ptr()) }
        }
    }
}
