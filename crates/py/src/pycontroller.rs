//! A Python object as a helictl controller: `simulate(scenario, controller=obj)`,
//! `compare(scenario, controllers=[…, obj])` and `sweep(file, controller=factory)`.
//!
//! [`PyCallback`] is a [`Controller`] like a C plugin's (`helictl-plugin`): the control path
//! runs it as a built-in, with the same measurement (after the sensor model), reference,
//! dither and actuator chain, and a fault of it ends the run with its label and `t`
//! (`Termination::Controller`). Each step hands the object two fresh float64 arrays,
//! `y = [θ, ψ, θ̇, ψ̇]` and `ref = [θ_d, ψ_d, θ̇_d, ψ̇_d, θ̈_d, ψ̈_d]` (the plugin's order), calls
//! `obj.step(t, y, ref)` (or `obj(t, y, ref)`) and reads two finite numbers back.
//!
//! The run holds the GIL from start to end (the loop runs on the calling thread: a Python
//! call per sample cannot afford to re-attach), so a step's `Python::attach` only counts
//! up. A step looks at Python's signals first; an exception of the object (a
//! `KeyboardInterrupt` included) is kept in the run's [`Raised`] for the caller, who raises
//! it with the sample time (chained as `__cause__`), and the step reports a fault.
//!
//! The object is made ready at the first step, not when the control path is built: scenario
//! validation builds (and drops) one instance of every controller, and that must neither
//! call the object's `reset()` nor a sweep's `factory()`.

use std::sync::{Arc, Mutex};

use helictl_core::controller::{Controller, ControllerContext};
use helictl_core::plant::State;
use helictl_core::reference::RefSample;
use helictl_core::{Real, Vec2};
use helictl_scenario::{ControllerEntry, FactoryResult};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};

/// The exception a Python controller raised during a run, with the sample time, for the
/// caller to raise (shared by every instance a factory makes for one call).
#[derive(Debug, Default)]
pub struct Raised(Mutex<Option<(PyErr, Real)>>);

impl Raised {
    /// A new, empty slot.
    pub fn new() -> Arc<Raised> {
        Arc::new(Raised::default())
    }

    /// Keeps `err` (raised at `t`) unless an earlier one is kept already.
    fn keep(&self, err: PyErr, t: Real) {
        let mut slot = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_none() {
            *slot = Some((err, t));
        }
    }

    /// The exception kept, if any, and the sample time; the slot is emptied.
    pub fn take(&self) -> Option<(PyErr, Real)> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).take()
    }
}

/// Where a run's Python controller comes from.
enum Origin {
    /// The one object a `simulate` / `compare` call was given.
    Object(Py<PyAny>),
    /// `factory()`, called for a fresh object at the start of each run of a sweep.
    Factory(Py<PyAny>),
}

/// One run's Python controller (see the module docs).
pub struct PyCallback {
    origin: Origin,
    /// `obj.step` (bound once) or `obj` itself, after the first step.
    call: Option<Py<PyAny>>,
    /// `obj.reset`, when it has one.
    reset: Option<Py<PyAny>>,
    raised: Arc<Raised>,
    fault: Option<String>,
}

impl PyCallback {
    /// The controller of `origin`; its exceptions go to `raised`.
    fn new(origin: Origin, raised: Arc<Raised>) -> PyCallback {
        PyCallback {
            origin,
            call: None,
            reset: None,
            raised,
            fault: None,
        }
    }

    /// The object (made by the factory for a sweep), its `reset()` called, its `step`
    /// bound: what the first step needs.
    fn start(&mut self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let obj = match &self.origin {
            Origin::Object(o) => o.clone_ref(py),
            Origin::Factory(f) => f.bind(py).call0()?.unbind(),
        };
        let obj = obj.bind(py);
        let reset = match obj.getattr_opt("reset")? {
            Some(r) if r.is_callable() => Some(r),
            _ => None,
        };
        if let Some(r) = &reset {
            r.call0()?;
        }
        let call = match obj.getattr_opt("step")? {
            Some(s) if s.is_callable() => s,
            _ if obj.is_callable() => obj.clone(),
            _ => {
                return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                    "a controller is a callable obj(t, y, ref) or an object with a method \
                     step(t, y, ref); got a {}",
                    type_name(obj)
                )));
            }
        };
        self.reset = reset.map(Bound::unbind);
        Ok(call.unbind())
    }

    /// One call: signals, the object's command, read back as two numbers.
    fn call(&mut self, py: Python<'_>, t: Real, y: &State, r: &RefSample) -> PyResult<[Real; 2]> {
        py.check_signals()?;
        let call = match &self.call {
            Some(c) => c.bind(py),
            None => {
                let c = self.start(py)?;
                self.call.insert(c).bind(py)
            }
        };
        let y = PyArray1::from_slice(py, &y.to_array());
        let r = PyArray1::from_slice(py, &r.to_array());
        let out = call.call1((t, y, r))?;
        match command(&out) {
            Ok(u) => Ok(u),
            Err(message) => {
                self.fault = Some(message);
                Ok([Real::NAN; 2])
            }
        }
    }
}

/// The name of `obj`'s type, for messages.
fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The number at `item` of a command, or why it is not one.
fn number(item: &Bound<'_, PyAny>, i: usize) -> Result<Real, String> {
    item.extract::<Real>().map_err(|_| {
        format!(
            "it returned a command whose u[{i}] is a {}, not a number",
            type_name(item)
        )
    })
}

/// `[u_1, u_2]` from what the object returned: any sequence or 1-D array of two numbers.
/// (Finiteness is the control path's check, the same for every user's controller.)
fn command(out: &Bound<'_, PyAny>) -> Result<[Real; 2], String> {
    if let Ok(t) = out.cast::<PyTuple>() {
        return two(t.len(), |i| t.get_item(i).map_err(|e| e.to_string()));
    }
    if let Ok(a) = out.cast::<PyArray1<Real>>() {
        let ro = a.readonly();
        let v = ro.as_array();
        return if v.len() == 2 {
            Ok([v[0], v[1]])
        } else {
            Err(wrong_count(v.len()))
        };
    }
    if let Ok(l) = out.cast::<PyList>() {
        return two(l.len(), |i| l.get_item(i).map_err(|e| e.to_string()));
    }
    general_command(out)
}

/// Why `n` values are not a command.
fn wrong_count(n: usize) -> String {
    format!("it returned {n} values; a command is two numbers [u_1, u_2] (V)")
}

/// `[u_1, u_2]` from the `len` items of a sequence, read by `item` (its error as it says).
fn two<'py>(
    len: usize,
    item: impl Fn(usize) -> Result<Bound<'py, PyAny>, String>,
) -> Result<[Real; 2], String> {
    if len != 2 {
        return Err(wrong_count(len));
    }
    Ok([number(&item(0)?, 0)?, number(&item(1)?, 1)?])
}

/// [`command`] for any other sequence (an ndarray of another dtype, a custom sequence).
fn general_command(out: &Bound<'_, PyAny>) -> Result<[Real; 2], String> {
    let not_a_command = || {
        format!(
            "it returned a {}; a command is two numbers [u_1, u_2] (V): a sequence or a 1-D \
             ndarray",
            type_name(out)
        )
    };
    if let Ok(Some(ndim)) = out.getattr_opt("ndim")
        && ndim.extract::<usize>().ok() != Some(1)
    {
        let shape = out
            .getattr("shape")
            .and_then(|s| s.str().map(|s| s.to_string()))
            .unwrap_or_else(|_| "?".into());
        return Err(format!(
            "it returned an array of shape {shape}; a command is two numbers [u_1, u_2] \
             (V), shape (2,)"
        ));
    }
    let n = out.len().map_err(|_| not_a_command())?;
    two(n, |i| out.get_item(i).map_err(|_| not_a_command()))
}

impl Controller for PyCallback {
    fn step(&mut self, t: Real, y: &State, r: &RefSample) -> Vec2 {
        if self.fault.is_some() {
            return Vec2::new(Real::NAN, Real::NAN);
        }
        let u = Python::attach(|py| match self.call(py, t, y, r) {
            Ok(u) => u,
            Err(e) => {
                self.fault = Some(exception_message(py, &e));
                self.raised.keep(e, t);
                [Real::NAN; 2]
            }
        });
        Vec2::new(u[0], u[1])
    }

    fn reset(&mut self) {
        self.fault = None;
        let Some(reset) = &self.reset else {
            return;
        };
        Python::attach(|py| {
            if let Err(e) = reset.bind(py).call0() {
                self.fault = Some(exception_message(py, &e));
                self.raised.keep(e, Real::NAN);
            }
        });
    }

    fn fault(&self) -> Option<&str> {
        self.fault.as_deref()
    }
}

/// `it raised ValueError: message`, the fault of a step that raised `e`.
fn exception_message(py: Python<'_>, e: &PyErr) -> String {
    let kind = e
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "an exception".into());
    let text = e.value(py).str().map(|s| s.to_string()).unwrap_or_default();
    if text.is_empty() {
        format!("it raised {kind}")
    } else {
        format!("it raised {kind}: {text}")
    }
}

/// The controller entry `name` of Python object `obj` (a callable or an object with
/// `step`): every run made from it steps the same object; its exceptions go to `raised`.
pub fn object_entry(name: &str, obj: Py<PyAny>, raised: &Arc<Raised>) -> ControllerEntry {
    entry(name, Arc::new(obj), raised, false)
}

/// The controller entry `name` whose every run calls `factory()` for a fresh object.
pub fn factory_entry(name: &str, factory: Py<PyAny>, raised: &Arc<Raised>) -> ControllerEntry {
    entry(name, Arc::new(factory), raised, true)
}

fn entry(name: &str, obj: Arc<Py<PyAny>>, raised: &Arc<Raised>, factory: bool) -> ControllerEntry {
    let raised = raised.clone();
    ControllerEntry::custom(name, move |_: &ControllerContext| -> FactoryResult {
        let obj = Python::attach(|py| obj.clone_ref(py));
        let origin = if factory {
            Origin::Factory(obj)
        } else {
            Origin::Object(obj)
        };
        Ok(Box::new(PyCallback::new(origin, raised.clone())))
    })
}
