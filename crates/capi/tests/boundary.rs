//! The boundary seen from C: every required pointer of every function in the header is
//! checked (`HELICTL_ERR_NULL`, the last error naming it), the `*_free` functions ignore NULL
//! and leave the last error alone, and the statuses keep their integers.

mod common;

use std::ffi::{CString, c_char};
use std::ptr::{null, null_mut};

use common::*;
use helictl::*;

/// The prototypes of `include/helictl.h`: name and parameters (type and name), one line each.
fn header_prototypes() -> Vec<(String, Vec<(String, String)>)> {
    let header = include_str!("../../../include/helictl.h");
    header
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_alphabetic()) && l.ends_with(");"))
        .filter(|l| !l.starts_with("typedef"))
        .map(|l| {
            let (head, args) = l.trim_end_matches(");").split_once('(').unwrap();
            let name = head.rsplit([' ', '*']).next().unwrap().to_string();
            let args = args
                .split(", ")
                .filter(|a| *a != "void")
                .map(|a| {
                    let (ty, arg) = a.rsplit_once(' ').unwrap();
                    let stars = arg.matches('*').count();
                    (
                        format!("{ty}{}", "*".repeat(stars)),
                        arg.trim_start_matches('*').to_string(),
                    )
                })
                .collect();
            (name, args)
        })
        .collect()
}

/// Pointer parameters that may be NULL on purpose ("none", or an output not wanted).
const OPTIONAL: [(&str, &str); 12] = [
    ("helictl_controller_from_file", "controller"),
    ("helictl_controller_from_file", "overrides"),
    ("helictl_controller_from_toml", "controller"),
    ("helictl_controller_from_toml", "overrides"),
    ("helictl_controller_step", "reference"),
    ("helictl_controller_step", "u_cmd"),
    ("helictl_controller_step", "v_app"),
    ("helictl_plant_new", "overrides"),
    ("helictl_simulate_samples", "controller"),
    ("helictl_simulate_samples", "overrides"),
    ("helictl_simulate", "controller"),
    ("helictl_simulate", "overrides"),
];

/// Valid arguments for every function (leaked: they live as long as the test).
struct Args {
    params: *mut HelictlParams,
    plant_params: *mut HelictlPlantParams,
    scenario: *mut c_char,
    controller_name: *mut c_char,
    overrides: *mut c_char,
    toml: *mut c_char,
    paper: *mut c_char,
    controller: *mut HelictlController,
    plant: *mut HelictlPlant,
    x: *mut f64,
    reference: *mut f64,
    u: *mut f64,
    v: *mut f64,
    dx: *mut f64,
    buffer: *mut f64,
    capacity: usize,
    samples: *mut usize,
    out_controller: *mut *mut HelictlController,
    out_plant: *mut *mut HelictlPlant,
    sample_period: *mut f64,
}

fn leak<T>(v: T) -> *mut T {
    Box::into_raw(Box::new(v))
}

fn text(s: &str) -> *mut c_char {
    CString::new(s).unwrap().into_raw()
}

fn doubles(n: usize) -> *mut f64 {
    Box::leak(vec![0.0; n].into_boxed_slice()).as_mut_ptr()
}

impl Args {
    fn new() -> Args {
        let mut a = Args {
            params: leak(unsafe { std::mem::zeroed() }),
            plant_params: leak(unsafe { std::mem::zeroed() }),
            scenario: text("paper-sim"),
            controller_name: text("pd"),
            overrides: text("sim.duration=1"),
            toml: text("[[controller]]\nkind = \"pd\"\n"),
            paper: text("paper"),
            controller: null_mut(),
            plant: null_mut(),
            x: doubles(4),
            reference: doubles(8),
            u: doubles(2),
            v: doubles(2),
            dx: doubles(4),
            buffer: doubles(1001 * HELICTL_COLUMNS),
            capacity: 1001 * HELICTL_COLUMNS,
            samples: leak(0),
            out_controller: leak(null_mut()),
            out_plant: leak(null_mut()),
            sample_period: leak(0.0),
        };
        unsafe {
            assert_eq!(helictl_params_default(HELICTL_KIND_PD, a.params), 0);
            assert_eq!(helictl_plant_params_preset(a.paper, a.plant_params), 0);
            let (s, c) = (a.scenario, a.controller_name);
            assert_eq!(
                helictl_controller_from_file(s, c, null(), &mut a.controller),
                0
            );
            assert_eq!(helictl_plant_new(s, null(), &mut a.plant), 0);
        }
        a
    }
}

/// `p`, or NULL when `name` is the argument `null` names.
fn or_null<T>(null: &str, name: &str, p: *mut T) -> *mut T {
    if null == name { null_mut() } else { p }
}

/// Calls function `name` with valid arguments but the one named `z` (none for ""), which
/// is NULL; `None` for a function without a row.
fn call(a: &Args, name: &str, z: &str) -> Option<i32> {
    let (scn, ctl, ovr) = (a.scenario, a.controller_name, a.overrides);
    Some(unsafe {
        match name {
            "helictl_params_default" => {
                helictl_params_default(HELICTL_KIND_PD, or_null(z, "out", a.params))
            }
            "helictl_plant_params_preset" => helictl_plant_params_preset(
                or_null(z, "name", a.paper),
                or_null(z, "out", a.plant_params),
            ),
            "helictl_controller_from_file" => helictl_controller_from_file(
                or_null(z, "scenario", scn),
                ctl,
                ovr,
                or_null(z, "out", a.out_controller),
            ),
            "helictl_controller_from_toml" => helictl_controller_from_toml(
                or_null(z, "toml_text", a.toml),
                null(),
                null(),
                or_null(z, "out", a.out_controller),
            ),
            "helictl_controller_from_params" => helictl_controller_from_params(
                or_null(z, "params", a.params),
                or_null(z, "out", a.out_controller),
            ),
            "helictl_controller_step" => helictl_controller_step(
                or_null(z, "controller", a.controller),
                0.0,
                or_null(z, "measurement", a.x),
                a.reference,
                a.u,
                a.v,
            ),
            "helictl_controller_reference" => helictl_controller_reference(
                or_null(z, "controller", a.controller),
                0.0,
                or_null(z, "reference", a.reference),
            ),
            "helictl_controller_reset" => {
                helictl_controller_reset(or_null(z, "controller", a.controller))
            }
            "helictl_controller_sample_period" => helictl_controller_sample_period(
                or_null(z, "controller", a.controller),
                or_null(z, "out", a.sample_period),
            ),
            "helictl_plant_new" => helictl_plant_new(
                or_null(z, "scenario", scn),
                ovr,
                or_null(z, "out", a.out_plant),
            ),
            "helictl_plant_from_params" => helictl_plant_from_params(
                or_null(z, "params", a.plant_params),
                or_null(z, "out", a.out_plant),
            ),
            "helictl_plant_derivative" => helictl_plant_derivative(
                or_null(z, "plant", a.plant),
                0.0,
                or_null(z, "x", a.x),
                or_null(z, "v", a.v),
                or_null(z, "dx", a.dx),
            ),
            "helictl_simulate_samples" => helictl_simulate_samples(
                or_null(z, "scenario", scn),
                ctl,
                ovr,
                or_null(z, "samples", a.samples),
            ),
            "helictl_simulate" => helictl_simulate(
                or_null(z, "scenario", scn),
                ctl,
                ovr,
                or_null(z, "buffer", a.buffer),
                a.capacity,
                or_null(z, "samples", a.samples),
            ),
            _ => return None,
        }
    })
}

#[test]
fn every_required_pointer_of_every_entry_point_is_checked() {
    let a = Args::new();
    let mut checked = 0;
    for (name, args) in header_prototypes() {
        let required: Vec<&str> = args
            .iter()
            .filter(|(ty, arg)| ty.ends_with('*') && !OPTIONAL.contains(&(name.as_str(), arg)))
            .map(|(_, arg)| arg.as_str())
            .collect();
        if name.ends_with("_free") {
            // NULL is ignored, and the last error is left as it is.
            assert_eq!(required.len(), 1, "{name}");
            unsafe {
                helictl_controller_from_file(null(), null(), null(), null_mut());
                helictl_controller_free(null_mut());
                helictl_plant_free(null_mut());
            }
            assert_eq!(last_error(), "out is NULL", "{name}");
            continue;
        }
        // With every argument valid, the call succeeds.
        let Some(status) = call(&a, &name, "") else {
            assert!(
                required.is_empty(),
                "{name} takes {required:?} and has no row"
            );
            continue;
        };
        assert_eq!(status, HELICTL_OK, "{name}: {}", last_error());
        unsafe {
            helictl_controller_free(a.out_controller.replace(null_mut()));
            helictl_plant_free(a.out_plant.replace(null_mut()));
        }
        for arg in &required {
            assert_eq!(
                call(&a, &name, arg),
                Some(HELICTL_ERR_NULL),
                "{name}({arg} = NULL)"
            );
            assert_eq!(last_field(), *arg, "{name}({arg} = NULL)");
            assert_eq!(last_error(), format!("{arg} is NULL"), "{name}");
            checked += 1;
        }
    }
    assert_eq!(checked, 29);
    unsafe {
        helictl_controller_free(a.controller);
        helictl_plant_free(a.plant);
    }
}

#[test]
fn a_free_leaves_the_last_error_alone() {
    let a = Args::new();
    unsafe {
        assert_eq!(helictl_controller_reset(null_mut()), HELICTL_ERR_NULL);
        helictl_controller_free(a.controller);
        helictl_plant_free(a.plant);
    }
    assert_eq!(last_error(), "controller is NULL");
    assert_eq!(last_field(), "controller");
}

#[test]
fn statuses_keep_their_integers() {
    let old = [
        (HelictlStatus::Ok, 0, HELICTL_OK),
        (HelictlStatus::ErrNull, 1, HELICTL_ERR_NULL),
        (HelictlStatus::ErrInput, 2, HELICTL_ERR_INPUT),
        (HelictlStatus::ErrRun, 3, HELICTL_ERR_RUN),
        (HelictlStatus::ErrBuffer, 4, HELICTL_ERR_BUFFER),
        (HelictlStatus::ErrInternal, 5, HELICTL_ERR_INTERNAL),
    ];
    for (status, value, constant) in old {
        assert_eq!(status.code(), value);
        assert_eq!(status as i32, value);
        assert_eq!(i32::from(status), value);
        assert_eq!(constant, value);
        assert_eq!(HelictlStatus::from_code(value), Some(status));
    }
    assert_eq!(HelictlStatus::from_code(6), None);
    assert_eq!(HelictlStatus::from_code(-1), None);
    // The size of the int32_t the functions return.
    assert_eq!(size_of::<HelictlStatus>(), size_of::<i32>());
    // The header's enum has the same values.
    let header = include_str!("../../../include/helictl.h");
    for (c, v) in [
        ("OK", 0),
        ("ERR_NULL", 1),
        ("ERR_INPUT", 2),
        ("ERR_RUN", 3),
        ("ERR_BUFFER", 4),
        ("ERR_INTERNAL", 5),
    ] {
        assert!(
            header.contains(&format!("  HELICTL_STATUS_{c} = {v},\n")),
            "{c}"
        );
        assert!(
            header.contains(&format!("#define HELICTL_{c} {v}\n")),
            "{c}"
        );
    }
}
