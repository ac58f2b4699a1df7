//! Status codes and the thread's last error: [`HelictlStatus`], the `HELICTL_OK` /
//! `HELICTL_ERR_*` constants (its values), [`helictl_last_error`] and
//! [`helictl_last_error_field`].

use std::cell::RefCell;
use std::ffi::{CString, c_char};

use helictl_scenario::ScenarioError;

/// Success.
pub const HELICTL_OK: i32 = 0;
/// A required pointer (handle, string or buffer) was NULL.
pub const HELICTL_ERR_NULL: i32 = 1;
/// Bad input: a scenario, parameter or argument that does not load or validate (the
/// message names the field, as the command line does).
pub const HELICTL_ERR_INPUT: i32 = 2;
/// A run or step that could not be completed (a non-finite state or command).
pub const HELICTL_ERR_RUN: i32 = 3;
/// A caller-provided buffer is too small (the needed number of samples is reported).
pub const HELICTL_ERR_BUFFER: i32 = 4;
/// An internal error (a caught panic); please report it.
pub const HELICTL_ERR_INTERNAL: i32 = 5;

/// The status every function returns, as a C enum: `HELICTL_STATUS_OK` = [`HELICTL_OK`],
/// `HELICTL_STATUS_ERR_NULL` = [`HELICTL_ERR_NULL`] and so on, the same integers. The
/// functions' return type stays `int32_t`, of the same size: C leaves an enum's integer
/// type to the compiler (GCC makes this one `unsigned int`, and comparing it with an
/// `int32_t` warns under `-Wsign-compare`), and MATLAB's `calllib` returns an enum-typed
/// result as the enumerator's name, which would break `status == 0`. A caller may convert:
/// `(HelictlStatus)helictl_controller_reset(c)`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HelictlStatus {
    /// Success.
    Ok = 0,
    /// A required pointer (handle, string or buffer) was NULL.
    ErrNull = 1,
    /// Bad input: a scenario, parameter or argument that does not load or validate (the
    /// message names the field, as the command line does).
    ErrInput = 2,
    /// A run or step that could not be completed (a non-finite state or command).
    ErrRun = 3,
    /// A caller-provided buffer is too small (the needed number of samples is reported).
    ErrBuffer = 4,
    /// An internal error (a caught panic); please report it.
    ErrInternal = 5,
}

impl HelictlStatus {
    /// The integer a function returns for this status.
    pub const fn code(self) -> i32 {
        self as i32
    }

    /// The status of an integer a function returned (`None` for no status).
    pub const fn from_code(code: i32) -> Option<HelictlStatus> {
        Some(match code {
            HELICTL_OK => HelictlStatus::Ok,
            HELICTL_ERR_NULL => HelictlStatus::ErrNull,
            HELICTL_ERR_INPUT => HelictlStatus::ErrInput,
            HELICTL_ERR_RUN => HelictlStatus::ErrRun,
            HELICTL_ERR_BUFFER => HelictlStatus::ErrBuffer,
            HELICTL_ERR_INTERNAL => HelictlStatus::ErrInternal,
            _ => return None,
        })
    }
}

impl From<HelictlStatus> for i32 {
    fn from(s: HelictlStatus) -> i32 {
        s.code()
    }
}

// The constants (which C compares against, and `#if` can read) are the enum's values.
const _: () = {
    assert!(HelictlStatus::Ok.code() == HELICTL_OK);
    assert!(HelictlStatus::ErrNull.code() == HELICTL_ERR_NULL);
    assert!(HelictlStatus::ErrInput.code() == HELICTL_ERR_INPUT);
    assert!(HelictlStatus::ErrRun.code() == HELICTL_ERR_RUN);
    assert!(HelictlStatus::ErrBuffer.code() == HELICTL_ERR_BUFFER);
    assert!(HelictlStatus::ErrInternal.code() == HELICTL_ERR_INTERNAL);
    assert!(size_of::<HelictlStatus>() == size_of::<i32>());
};

struct LastError {
    message: CString,
    field: CString,
}

thread_local! {
    static LAST_ERROR: RefCell<LastError> = RefCell::new(LastError {
        message: CString::default(),
        field: CString::default(),
    });
}

/// An error on its way to the caller.
pub(crate) struct Error {
    pub(crate) code: HelictlStatus,
    pub(crate) message: String,
    pub(crate) field: Option<String>,
}

impl Error {
    pub(crate) fn null(what: &str) -> Error {
        Error {
            code: HelictlStatus::ErrNull,
            message: format!("{what} is NULL"),
            field: Some(what.to_string()),
        }
    }
    pub(crate) fn input(field: &str, message: String) -> Error {
        Error {
            code: HelictlStatus::ErrInput,
            message,
            field: Some(field.to_string()),
        }
    }
    pub(crate) fn run(message: String) -> Error {
        Error {
            code: HelictlStatus::ErrRun,
            message,
            field: None,
        }
    }
}

impl From<ScenarioError> for Error {
    fn from(e: ScenarioError) -> Error {
        let field = match &e {
            ScenarioError::Io { .. } | ScenarioError::NotFound { .. } => Some("scenario".into()),
            ScenarioError::Syntax { .. } => None,
            ScenarioError::UnknownKey { path, key, .. } if path == "(top level)" => {
                Some(key.clone())
            }
            ScenarioError::UnknownKey { path, key, .. } => Some(format!("{path}.{key}")),
            ScenarioError::Invalid { path, .. } => Some(path.clone()),
            ScenarioError::Range { field, .. } => Some(field.clone()),
            ScenarioError::InfeasibleStart { .. } => Some("initial.q1".into()),
            ScenarioError::TooManySteps { .. } => Some("sim.duration".into()),
            ScenarioError::BadOverride { arg, .. } => Some(arg.clone()),
            ScenarioError::UnknownController { .. } => Some("controller".into()),
            ScenarioError::Plugin { controller, .. } | ScenarioError::Custom { controller, .. } => {
                Some(format!("controller.{controller}"))
            }
        };
        Error {
            code: HelictlStatus::ErrInput,
            message: e.to_string(),
            field,
        }
    }
}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

pub(crate) fn set_last_error(message: &str, field: Option<&str>) {
    LAST_ERROR.with(|l| {
        let mut l = l.borrow_mut();
        l.message = c_string(message);
        l.field = c_string(field.unwrap_or(""));
    });
}

/// The message of the last failed call on this thread ("" after a successful call). The
/// pointer stays valid until the next helictl call on the same thread.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_last_error() -> *const c_char {
    boundary!(value c"".as_ptr(); {
        LAST_ERROR.with(|l| l.borrow().message.as_ptr())
    })
}

/// The dotted path of the field the last error is about (`quantizer.epsilon`,
/// `controller.proposed.k11`, `y`), or "" when there is none. Valid until the next helictl
/// call on the same thread.
#[unsafe(no_mangle)]
pub extern "C" fn helictl_last_error_field() -> *const c_char {
    boundary!(value c"".as_ptr(); {
        LAST_ERROR.with(|l| l.borrow().field.as_ptr())
    })
}
