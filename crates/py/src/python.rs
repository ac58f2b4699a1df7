//! The pyo3 glue of `helictl._helictl`: argument conversion, the GIL released around every
//! long call (`py.detach`), errors raised as `helictl.ScenarioError` / `helictl.RunError`
//! (defined in `helictl/_errors.py` so that they pickle), and results handed to NumPy
//! without copying. The public Python API is `helictl/__init__.py`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::exceptions::{PyKeyboardInterrupt, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use toml::{Table, Value};

use std::sync::Arc;

use helictl_scenario::ControllerSpec;

use crate::engine::{self, BindError, Column, SimOutput, Source};
use crate::interrupt::{interruptible, numpy_ready};
use crate::pycontroller::{Raised, factory_entry, object_entry};
use crate::runs::{self, Pick, TraceInput};

/// A `BindError` as the Python exception of the same meaning.
fn to_py(py: Python<'_>, e: BindError) -> PyErr {
    let raise = || -> PyResult<PyErr> {
        let errors = py.import("helictl._errors")?;
        let value = match &e {
            BindError::Scenario { field, message } => errors
                .getattr("ScenarioError")?
                .call1((message.as_str(), field.as_deref()))?,
            BindError::Run { message } => errors.getattr("RunError")?.call1((message.as_str(),))?,
            BindError::Interrupted => return Ok(PyKeyboardInterrupt::new_err(())),
        };
        Ok(PyErr::from_value(value))
    };
    raise().unwrap_or_else(|err| err)
}

impl From<BindError> for PyErr {
    fn from(e: BindError) -> PyErr {
        Python::attach(|py| to_py(py, e))
    }
}

/// The exception a Python controller raised, for the caller: a `KeyboardInterrupt` as it
/// is; any other as `helictl.RunError(message)` (which names the controller and the sample
/// time) with the original as its `__cause__`.
fn chained(py: Python<'_>, err: PyErr, message: String) -> PyErr {
    if err.is_instance_of::<PyKeyboardInterrupt>(py) {
        return err;
    }
    let e = to_py(py, BindError::Run { message });
    e.set_cause(py, Some(err));
    e
}

/// A Python controller's label: `name=`, else its `name` or `__name__` attribute (a str),
/// else its class name.
fn label(obj: &Bound<'_, PyAny>, name: Option<String>) -> PyResult<String> {
    if let Some(n) = name {
        return Ok(n);
    }
    for attr in ["name", "__name__"] {
        if let Ok(Some(v)) = obj.getattr_opt(attr)
            && let Ok(s) = v.extract::<String>()
        {
            return Ok(s);
        }
    }
    Ok(obj.get_type().name()?.to_string())
}

/// `obj` if it can be a controller (a callable, or an object with `step`), else a
/// `TypeError` saying what can.
fn controller_object<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Py<PyAny>> {
    if obj.is_callable() || obj.hasattr("step")? {
        return Ok(obj.clone().unbind());
    }
    Err(PyTypeError::new_err(format!(
        "{what}: expected a controller's name, a callable obj(t, y, ref) or an object with a \
         method step(t, y, ref); got a {}",
        obj.get_type().name()?
    )))
}

/// The run of a Python controller done: its `KeyboardInterrupt` raised as it is; any other
/// exception it raised in the dict's `exception` (the Python side raises `RunError` from
/// it, with the partial result).
fn python_run<'py>(
    py: Python<'py>,
    out: Result<SimOutput, BindError>,
    raised: &Raised,
) -> PyResult<Bound<'py, PyDict>> {
    let exception = raised.take();
    if let Some((e, _)) = &exception
        && e.is_instance_of::<PyKeyboardInterrupt>(py)
    {
        return Err(e.clone_ref(py));
    }
    let d = sim_dict(py, out.map_err(|e| to_py(py, e))?)?;
    if let Some((e, _)) = exception {
        d.set_item("exception", e.into_value(py))?;
    }
    Ok(d)
}

/// A Python value as a TOML value (dicts, lists and tuples, bools, ints, floats, strings,
/// NumPy arrays and scalars); `what` names the argument in the error.
fn to_toml(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(Value::Integer(obj.extract()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(Value::Table(to_table(d, what)?));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items: PyResult<Vec<Value>> = obj.try_iter()?.map(|i| to_toml(&i?, what)).collect();
        return Ok(Value::Array(items?));
    }
    // NumPy arrays and scalars: their Python equivalents.
    if obj.hasattr("tolist")? {
        let plain = obj.call_method0("tolist")?;
        if !plain.is(obj) {
            return to_toml(&plain, what);
        }
    }
    Err(PyTypeError::new_err(format!(
        "{what}: cannot use a value of type {} (use numbers, strings, bools, lists or dicts)",
        obj.get_type().name()?
    )))
}

fn to_table(d: &Bound<'_, PyDict>, what: &str) -> PyResult<Table> {
    let mut t = Table::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("{what}: dict keys must be strings")))?;
        let value = to_toml(&v, &format!("{what}[{key:?}]"))?;
        t.insert(key, value);
    }
    Ok(t)
}

/// `scenario`: a preset name, a path (str or os.PathLike), TOML text or a dict.
fn source(obj: &Bound<'_, PyAny>) -> PyResult<Source> {
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(Source::Table(to_table(d, "scenario")?));
    }
    if let Ok(s) = obj.extract::<String>() {
        return Ok(Source::from_text(&s));
    }
    let fspath = obj.py().import("os")?.getattr("fspath")?;
    match fspath.call1((obj,)).and_then(|p| p.extract::<String>()) {
        Ok(p) => Ok(Source::from_text(&p)),
        Err(_) => Err(PyTypeError::new_err(
            "scenario: expected a preset name, a path, TOML text or a dict",
        )),
    }
}

/// `set`: a dict `{"key.path": value}`; string values are read as `--set` reads them.
fn overrides(set: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<(String, Value)>> {
    let Some(set) = set else {
        return Ok(Vec::new());
    };
    if set.is_none() {
        return Ok(Vec::new());
    }
    let d = set
        .cast::<PyDict>()
        .map_err(|_| PyTypeError::new_err("set: expected a dict {\"key.path\": value}"))?;
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err("set: keys must be strings like \"sim.duration\""))?;
        let value = engine::override_value(to_toml(&v, &format!("set[{key:?}]"))?);
        out.push((key, value));
    }
    Ok(out)
}

fn vec_n<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    let v: Vec<f64> = obj
        .extract()
        .map_err(|_| PyTypeError::new_err(format!("{what}: expected {N} numbers")))?;
    v.try_into().map_err(|v: Vec<f64>| {
        PyTypeError::new_err(format!("{what}: expected {N} numbers, got {}", v.len()))
    })
}

/// `(u_cmd, u_applied)` of a controller step.
type Pair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// A float64 array of `v` (NumPy's C API is fetched at import, see `interrupt`).
fn array<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v.to_vec())
}

/// A run laid out for `helictl.SimResult`: `data` (16 × n float64, the trace columns, owned
/// by NumPy without a copy), `columns`, `summary` (summary.json text), `scenario` (resolved
/// TOML), `success`, `message`, and the scenario's `sample_period`, `duration`,
/// `integrator`, `substeps` and `initial_state`.
fn sim_dict(py: Python<'_>, out: SimOutput) -> PyResult<Bound<'_, PyDict>> {
    numpy_ready(py)?;
    let n = out.n;
    let data = Array2::from_shape_vec((engine::COLUMNS, n), out.columns).map_err(|e| {
        to_py(
            py,
            BindError::Run {
                message: e.to_string(),
            },
        )
    })?;
    let d = PyDict::new(py);
    d.set_item("data", PyArray2::from_owned_array(py, data))?;
    d.set_item("columns", engine::column_names())?;
    d.set_item("summary", out.summary_json)?;
    d.set_item("scenario", out.scenario_toml)?;
    d.set_item("success", out.complete)?;
    d.set_item("message", out.message)?;
    let setup = &out.setup;
    d.set_item("sample_period", setup.sample_period)?;
    d.set_item("duration", setup.duration)?;
    d.set_item("integrator", setup.integrator)?;
    d.set_item("substeps", setup.substeps)?;
    d.set_item("initial_state", array(py, &setup.initial_state))?;
    Ok(d)
}

/// Runs one controller of a scenario as `helictl run` does and returns [`sim_dict`]'s dict.
/// `controller` is a controller's name in the scenario, or a Python controller (labelled
/// `name`, see [`label`]) that replaces the scenario's. A built-in runs with the GIL
/// released; a Python controller's run holds it on the calling thread. A Ctrl-C stops
/// either within a few milliseconds.
#[pyfunction]
#[pyo3(signature = (scenario, controller=None, case=None, set=None, name=None))]
fn simulate<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    controller: Option<&Bound<'py, PyAny>>,
    case: Option<String>,
    set: Option<&Bound<'py, PyAny>>,
    name: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let src = source(scenario)?;
    let set = overrides(set)?;
    let stop = AtomicBool::new(false);
    let by_name = match controller {
        None => None,
        Some(c) if c.is_none() => None,
        Some(c) if c.is_instance_of::<PyString>() => Some(c.extract::<String>()?),
        Some(obj) => {
            let name = label(obj, name)?;
            let raised = Raised::new();
            let entry = object_entry(&name, controller_object(obj, "controller")?, &raised);
            numpy_ready(py)?;
            let out = engine::no_panic(|| {
                let s = engine::resolve_with(&src, entry, case.as_deref(), &set)?;
                runs::simulate_until(&s, &stop)
            });
            return python_run(py, out, &raised);
        }
    };
    let work = || {
        engine::no_panic(|| {
            let s = engine::resolve(&src, by_name.as_deref(), case.as_deref(), &set)?;
            runs::simulate_until(&s, &stop)
        })
    };
    let out = interruptible(py, &stop, work, |_| Ok(()))?.map_err(|e| to_py(py, e))?;
    sim_dict(py, out)
}

/// The Python controllers of a comparison by name, each with the slot of its exceptions.
type Slots = Vec<(String, Arc<Raised>)>;

/// `compare`'s `controllers`: names, `(name, obj)` pairs and Python controllers (labelled
/// by [`label`]), each Python one with the slot of its exceptions.
fn picks(list: &[Bound<'_, PyAny>]) -> PyResult<(Vec<Pick>, Slots)> {
    let mut picks = Vec::with_capacity(list.len());
    let mut slots = Vec::new();
    for item in list {
        if let Ok(n) = item.extract::<String>() {
            picks.push(Pick::Name(n));
            continue;
        }
        let (name, obj) = match item.cast::<PyTuple>() {
            Ok(t) if t.len() == 2 && t.get_item(0)?.is_instance_of::<PyString>() => {
                (t.get_item(0)?.extract::<String>()?, t.get_item(1)?)
            }
            _ => (label(item, None)?, item.clone()),
        };
        let raised = Raised::new();
        let obj = controller_object(&obj, "controllers")?;
        picks.push(Pick::Entry(Box::new(object_entry(&name, obj, &raised))));
        slots.push((name, raised));
    }
    Ok((picks, slots))
}

/// Runs every controller of a scenario (or those given, in order: names in the scenario,
/// Python controllers, `(name, controller)` pairs), one case, as `helictl compare` does;
/// a list of [`sim_dict`]'s dicts. Built-ins run with the GIL released, Python
/// controllers on the calling thread; a Ctrl-C stops it.
#[pyfunction]
#[pyo3(signature = (scenario, controllers=None, case=None, set=None))]
fn compare<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    controllers: Option<Vec<Bound<'py, PyAny>>>,
    case: Option<String>,
    set: Option<&Bound<'py, PyAny>>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let src = source(scenario)?;
    let set = overrides(set)?;
    let (chosen, slots) = match &controllers {
        Some(list) => {
            let (p, s) = picks(list)?;
            (Some(p), s)
        }
        None => (None, Vec::new()),
    };
    numpy_ready(py)?;
    let s = engine::no_panic(|| {
        Ok(runs::resolve_picks(
            &src,
            chosen.as_deref(),
            case.as_deref(),
            &set,
        )?)
    })
    .map_err(|e| to_py(py, e))?;
    let stop = AtomicBool::new(false);
    let mut outs = Vec::with_capacity(s.controllers.len());
    for i in 0..s.controllers.len() {
        let one = runs::one_controller(&s, i);
        let run = || engine::no_panic(|| runs::simulate_until(&one, &stop));
        let slot = slots.iter().find(|(n, _)| *n == s.controllers[i].name);
        let d = match (&s.controllers[i].spec, slot) {
            (ControllerSpec::Custom(_), Some((_, raised))) => python_run(py, run(), raised)?,
            _ => sim_dict(py, interruptible(py, &stop, run, |_| Ok(()))??)?,
        };
        // a Python controller's exception ends the comparison (raised from it by the caller)
        let raised = d.contains("exception")?;
        outs.push(d);
        if raised {
            break;
        }
    }
    Ok(outs)
}

/// A path argument (str or os.PathLike) as a string.
fn path_arg(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let fspath = obj.py().import("os")?.getattr("fspath")?;
    fspath.call1((obj,))?.extract()
}

/// A run's output folder read back ([`runs::load_run`]) as [`sim_dict`]'s dict.
#[pyfunction]
fn load<'py>(py: Python<'py>, dir: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
    let dir = path_arg(dir)?;
    let out = engine::no_panic(|| runs::load_run(std::path::Path::new(&dir)))
        .map_err(|e| to_py(py, e))?;
    sim_dict(py, out)
}

/// The columns `metrics` reads (see `helictl_tracefile::anytrace`).
#[pyfunction]
fn metric_input_columns() -> Vec<&'static str> {
    helictl_tracefile::anytrace::METRIC_INPUT_COLUMNS.to_vec()
}

/// The SPEC §8 metrics (summary.json's `metrics`, JSON text) of `columns` (a dict of
/// float64 arrays named as the trace's columns) or of the trace file / run folder `path`;
/// `scenario` (with `set`) gives the sample period, c(t), the settling band and v_max
/// (default for a file: its scenario.toml); `sample_period` overrides the period.
#[pyfunction]
#[pyo3(signature = (columns=None, path=None, scenario=None, set=None, sample_period=None))]
fn metrics<'py>(
    py: Python<'py>,
    columns: Option<&Bound<'py, PyDict>>,
    path: Option<&Bound<'py, PyAny>>,
    scenario: Option<&Bound<'py, PyAny>>,
    set: Option<&Bound<'py, PyAny>>,
    sample_period: Option<f64>,
) -> PyResult<String> {
    let scenario = match scenario {
        Some(sc) if !sc.is_none() => {
            let src = source(sc)?;
            let set = overrides(set)?;
            let s = engine::no_panic(|| {
                let s = src.load(&set)?;
                s.validate()?;
                Ok(s)
            })
            .map_err(|e| to_py(py, e))?;
            Some(s)
        }
        _ => None,
    };
    let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
    let file = match (columns, path) {
        (Some(d), None) => {
            numpy_ready(py)?;
            for (k, v) in d.iter() {
                let name: String = k.extract()?;
                let values: PyReadonlyArray1<'_, f64> = v.extract().map_err(|_| {
                    PyTypeError::new_err(format!("column {name:?}: expected a 1-D float64 array"))
                })?;
                cols.push((name, values.as_array().to_vec()));
            }
            None
        }
        (None, Some(p)) => Some(path_arg(p)?),
        _ => {
            return Err(PyTypeError::new_err("metrics: give either columns or path"));
        }
    };
    let input = match &file {
        Some(p) => TraceInput::File(std::path::Path::new(p)),
        None => TraceInput::Columns(&cols),
    };
    py.detach(|| engine::no_panic(|| runs::metrics_json(input, scenario.as_ref(), sample_period)))
        .map_err(|e| to_py(py, e))
}

/// The 2-DOF helicopter plant of helictl (SPEC §1): `Plant("paper")`, `Plant("quanser")`,
/// `Plant({"preset": "paper", "m": 1.1})` (the keys of a scenario's `[plant]`), or
/// `Plant.from_scenario(scenario)` for a scenario's true plant (its `[true_plant]` scale
/// factors and disturbance included), which is what `simulate` integrates.
#[pyclass(module = "helictl", name = "Plant", frozen)]
struct PyPlant {
    inner: engine::Plant,
}

#[pymethods]
impl PyPlant {
    #[new]
    fn new(py: Python<'_>, params: &Bound<'_, PyAny>) -> PyResult<Self> {
        let r = if let Ok(name) = params.extract::<String>() {
            engine::no_panic(|| engine::Plant::preset(&name))
        } else if let Ok(d) = params.cast::<PyDict>() {
            let t = to_table(d, "params")?;
            engine::no_panic(|| engine::Plant::params(t))
        } else {
            return Err(PyTypeError::new_err(
                "Plant: expected a preset name (\"paper\", \"quanser\") or a dict of parameters",
            ));
        };
        r.map(|inner| PyPlant { inner }).map_err(|e| to_py(py, e))
    }

    /// The true plant of a scenario (preset name, path, TOML text or dict), with `set`
    /// overrides as in `simulate`.
    #[staticmethod]
    #[pyo3(signature = (scenario, set=None))]
    fn from_scenario(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let src = source(scenario)?;
        let set = overrides(set)?;
        engine::no_panic(|| {
            let s = src.load(&set)?;
            s.validate()?;
            Ok(engine::Plant::of_scenario(&s))
        })
        .map(|inner| PyPlant { inner })
        .map_err(|e| to_py(py, e))
    }

    /// `ẋ = f(t, x, v)` for the state `x = [θ, ψ, θ̇, ψ̇]` (rad, rad/s) and the applied
    /// voltages `v = [V_f, V_d]` (V), as a float64 array of 4. `t` matters only for a
    /// time-varying disturbance.
    #[pyo3(signature = (x, v, t=0.0))]
    fn derivative<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = vec_n::<4>(x, "x")?;
        let v = vec_n::<2>(v, "v")?;
        Ok(array(py, &self.inner.derivative(t, &x, &v)))
    }

    /// The parameters in use as a dict (`J_f, J_d, l, m, D_f, D_d, K_pp, K_py, K_yp, K_yy,
    /// g`).
    #[getter]
    fn parameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.inner.parameters();
        let d = PyDict::new(py);
        for (k, v) in p.named() {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let p = self.inner.parameters();
        format!("Plant(J_f={}, J_d={}, m={}, l={})", p.j_f, p.j_d, p.m, p.l)
    }
}

/// One controller of a scenario behind the control path `simulate` uses (reference,
/// controller, quantizer and saturation): `Controller("paper-sim", controller="pd")`.
/// `step(t, measurement)` returns `(u_cmd, u_applied)`; call it once per sample period, at
/// `t = k·Ts`, with the measured `[θ, ψ, θ̇, ψ̇]`.
#[pyclass(module = "helictl", name = "Controller")]
struct PyController {
    // A user's controller in the control path is `Send` but not `Sync`: the lock makes the
    // Python object shareable between threads, as a pyclass must be.
    inner: std::sync::Mutex<engine::Controller>,
}

impl PyController {
    /// The controller, for the call at hand (a poisoned lock still holds a usable value:
    /// a panic inside a step is caught and turned into an error before it unwinds here).
    fn c(&self) -> std::sync::MutexGuard<'_, engine::Controller> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (scenario, controller=None, case=None, set=None))]
    fn new(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        controller: Option<String>,
        case: Option<String>,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let src = source(scenario)?;
        let set = overrides(set)?;
        engine::no_panic(|| {
            let s = engine::resolve(&src, controller.as_deref(), case.as_deref(), &set)?;
            engine::Controller::new(s)
        })
        .map(|inner| PyController {
            inner: std::sync::Mutex::new(inner),
        })
        .map_err(|e| to_py(py, e))
    }

    /// One sample: `u_cmd` and the applied voltages `v_app = clamp(Q(clamp(u_cmd)))` (two
    /// float64 arrays of 2) for the measurement `[θ, ψ, θ̇, ψ̇]` at time `t`. The reference is
    /// the scenario's at `t` unless `reference` gives `(q_d, q̇_d, q̈_d[, q⃛_d])`, each two
    /// numbers. The adaptive states advance by one sample period.
    #[pyo3(signature = (t, measurement, reference=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        measurement: &Bound<'py, PyAny>,
        reference: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Pair<'py>> {
        let y = vec_n::<4>(measurement, "measurement")?;
        let r = match reference {
            Some(r) if !r.is_none() => {
                let parts: Vec<Bound<'py, PyAny>> = r.try_iter()?.collect::<PyResult<_>>()?;
                if !(3..=4).contains(&parts.len()) {
                    return Err(PyTypeError::new_err(
                        "reference: expected (q_d, q_d_dot, q_d_ddot[, q_d_dddot])",
                    ));
                }
                let get = |i: usize| -> PyResult<[f64; 2]> {
                    parts
                        .get(i)
                        .map_or(Ok([0.0; 2]), |p| vec_n::<2>(p, "reference"))
                };
                Some(engine::ref_sample(get(0)?, get(1)?, get(2)?, get(3)?))
            }
            _ => None,
        };
        let mut guard = self.c();
        let inner = &mut *guard;
        let out = engine::no_panic(|| inner.step(t, &y, r.as_ref())).map_err(|e| to_py(py, e))?;
        Ok((array(py, &out.u_cmd), array(py, &out.u_applied)))
    }

    /// The scenario's sensor model applied to the true state `x` (the identity for an ideal
    /// sensor; quantized angles and filtered rates for `sensor.kind = "encoder"`).
    fn measure<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = vec_n::<4>(x, "x")?;
        Ok(array(py, &self.c().measure(&x)))
    }

    /// Every internal state (adaptive laws, quantizer memory, sensor model) back to its
    /// start.
    fn reset(&mut self) {
        self.c().reset();
    }

    /// The sample period Ts (s).
    #[getter]
    fn sample_period(&self) -> f64 {
        self.c().sample_period()
    }

    /// The controller's name in the scenario.
    #[getter]
    fn name(&self) -> String {
        self.c().scenario.controllers[0].name.clone()
    }

    /// The controller's kind (`proposed`, `pd`, `finite-time`, …).
    #[getter]
    fn kind(&self) -> &'static str {
        self.c().scenario.controllers[0].kind_name()
    }

    /// The resolved scenario (TOML) the controller was made from.
    #[getter]
    fn scenario(&self) -> String {
        self.c().scenario.to_resolved_toml()
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller(name={:?}, kind={:?}, scenario={:?})",
            self.name(),
            self.kind(),
            self.c().scenario.name
        )
    }
}

/// `sweep`'s result: the column names, the columns, and the names of the count columns.
type SweepColumns<'py> = (Vec<String>, Vec<Bound<'py, PyAny>>, Vec<String>);

/// The number of runs of `sw` (or of its shard), for a progress bar.
fn selected_runs(sw: &helictl_study::sweep::Sweep, shard: Option<(u64, u64)>) -> u64 {
    let total = sw.total_runs();
    match shard {
        Some((i, n)) if n > 0 && i < n => helictl_study::sweep::Selection::shard(total, i, n).len,
        _ => total,
    }
}

/// The sweep columns of a table, for Python.
fn sweep_columns(py: Python<'_>, t: engine::SweepTable) -> PyResult<SweepColumns<'_>> {
    numpy_ready(py)?;
    let mut cols = Vec::with_capacity(t.columns.len());
    for c in t.columns {
        cols.push(match c {
            Column::Int(v) => PyArray1::from_vec(py, v).into_any(),
            Column::Float(v) => PyArray1::from_vec(py, v).into_any(),
            Column::Text(v) => PyList::new(py, v)?.into_any(),
        });
    }
    Ok((t.names, cols, t.counts))
}

/// Runs a sweep (a sweep file path or a dict of the sweep format) on `jobs` threads (all
/// cores when None), optionally only shard `(index, count)`, and returns `(names, columns,
/// counts)`: the columns of `sweep.csv` as float64 / int64 arrays or lists of str, and the
/// metric columns that are counts. `progress(done, total)` is called from the calling thread
/// as runs finish. With `controller` (a factory of Python controllers, see
/// [`sweep_python`]) the runs go one at a time. Releases the GIL; a Ctrl-C stops it (no run
/// starts after it).
#[pyfunction]
#[pyo3(signature = (sweep, jobs=None, shard=None, progress=None, controller=None, name=None))]
fn sweep<'py>(
    py: Python<'py>,
    sweep: &Bound<'py, PyAny>,
    jobs: Option<usize>,
    shard: Option<(u64, u64)>,
    progress: Option<Py<PyAny>>,
    controller: Option<&Bound<'py, PyAny>>,
    name: Option<String>,
) -> PyResult<SweepColumns<'py>> {
    let (path, table) = if let Ok(d) = sweep.cast::<PyDict>() {
        (None, Some(to_table(d, "sweep")?))
    } else {
        (Some(path_arg(sweep)?), None)
    };
    let sw = engine::no_panic(|| engine::load_sweep(path.as_deref(), table))
        .map_err(|e| to_py(py, e))?;
    if let Some(factory) = controller.filter(|c| !c.is_none()) {
        return sweep_python(py, sw, shard, progress, factory, name);
    }
    let total = selected_runs(&sw, shard);
    let (stop, done) = (AtomicBool::new(false), AtomicU64::new(0));
    let work = || engine::no_panic(|| engine::run_sweep(&sw, jobs, shard, &stop, &done));
    let mut shown = None;
    let tick = |py: Python<'_>| -> PyResult<()> {
        let now = done.load(Ordering::Relaxed);
        match &progress {
            Some(cb) if shown != Some(now) => {
                shown = Some(now);
                cb.call1(py, (now, total)).map(drop)
            }
            _ => Ok(()),
        }
    };
    let t = interruptible(py, &stop, work, tick)?.map_err(|e| to_py(py, e))?;
    sweep_columns(py, t)
}

/// A sweep with a Python controller added to every grid point (named `name`, see
/// [`label`]): each of its runs calls `factory()` for a fresh object. The runs go one at a
/// time in run-id order on the calling thread (`engine::run_sweep_each`): a Python
/// controller's on it, holding the GIL; the built-ins' with the GIL released. An exception
/// of a controller stops the sweep and is raised chained (`chained`).
fn sweep_python<'py>(
    py: Python<'py>,
    sw: helictl_study::sweep::Sweep,
    shard: Option<(u64, u64)>,
    progress: Option<Py<PyAny>>,
    factory: &Bound<'py, PyAny>,
    name: Option<String>,
) -> PyResult<SweepColumns<'py>> {
    if !factory.is_callable() {
        return Err(PyTypeError::new_err(
            "controller: expected a factory, a callable that returns a fresh controller",
        ));
    }
    let name = label(factory, name)?;
    let raised = Raised::new();
    let entry = factory_entry(&name, factory.clone().unbind(), &raised);
    let sw = sw.with_controller(entry).map_err(|e| to_py(py, e.into()))?;
    numpy_ready(py)?;
    let total = selected_runs(&sw, shard);
    let (stop, never) = (AtomicBool::new(false), AtomicBool::new(false));
    let mut done = 0u64;
    let t = engine::run_sweep_each(&sw, shard, |id| -> PyResult<_> {
        py.check_signals()?;
        let ours = sw.spec(id).is_ok_and(|spec| spec.controller == name);
        let run = |stop: &AtomicBool| {
            engine::no_panic(|| sw.run_until(id, false, stop).map_err(BindError::from))
        };
        let ran = if ours {
            run(&never)
        } else {
            interruptible(py, &stop, || run(&stop), |_| Ok(()))?
        }?;
        if let Some((e, _)) = raised.take() {
            let why = ran
                .as_ref()
                .map_or(String::new(), |(r, _)| r.message.clone());
            return Err(chained(py, e, format!("sweep run {id}: {why}")));
        }
        done += 1;
        if let Some(cb) = &progress {
            cb.call1(py, (done, total))?;
        }
        Ok(ran.map(|(rec, _)| rec))
    })?;
    sweep_columns(py, t)
}

/// `helictl paper --out OUT [--set S]… [--force]` in this process (the report as a library):
/// releases the GIL while it runs; a Ctrl-C abandons it within a sample of every run in
/// flight.
#[pyfunction]
#[pyo3(signature = (out, sets, force=false, quiet=true))]
fn paper(
    py: Python<'_>,
    out: PathBuf,
    sets: Vec<String>,
    force: bool,
    quiet: bool,
) -> PyResult<()> {
    let stop = AtomicBool::new(false);
    let work = || engine::no_panic(|| engine::paper(&out, &sets, force, quiet, &stop));
    interruptible(py, &stop, work, |_| Ok(()))?.map_err(|e| to_py(py, e))
}

/// The trace column names, in the order of `simulate`'s `data` rows.
#[pyfunction]
fn column_names() -> Vec<&'static str> {
    engine::column_names()
}

/// The shipped scenario presets: a list of `(name, description)`.
#[pyfunction]
fn presets(py: Python<'_>) -> PyResult<Vec<(String, String)>> {
    engine::no_panic(|| {
        helictl_scenario::PRESETS
            .iter()
            .map(|(n, _)| {
                let s = helictl_scenario::Scenario::load(n, &[])?;
                Ok((n.to_string(), s.description))
            })
            .collect()
    })
    .map_err(|e| to_py(py, e))
}

/// The native part of the `helictl` package.
#[pymodule]
fn _helictl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The C API of NumPy now, while nothing else runs (see `interrupt`).
    numpy_ready(m.py())?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metric_input_columns, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(paper, m)?)?;
    m.add_function(wrap_pyfunction!(column_names, m)?)?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_class::<PyPlant>()?;
    m.add_class::<PyController>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
