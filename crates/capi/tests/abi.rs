//! The C ABI called as C calls it: NULL handles and bad parameters are error codes, the
//! loop through the ABI is `helictl run`'s, buffers are checked.

mod common;

use std::ffi::CStr;
use std::ptr::{null, null_mut};

use common::*;
use helictl::*;
use helictl_scenario::Scenario;
use helictl_sim::run;

#[test]
fn null_pointers_are_error_codes() {
    let y = [0.0; 4];
    let mut u = [0.0; 2];
    unsafe {
        assert_eq!(
            helictl_controller_step(
                null_mut(),
                0.0,
                y.as_ptr(),
                null(),
                u.as_mut_ptr(),
                null_mut()
            ),
            HELICTL_ERR_NULL
        );
        assert!(last_error().contains("controller is NULL"));
        assert_eq!(helictl_controller_reset(null_mut()), HELICTL_ERR_NULL);
        assert_eq!(
            helictl_controller_sample_period(null(), null_mut()),
            HELICTL_ERR_NULL
        );
        assert_eq!(
            helictl_controller_from_file(null(), null(), null(), null_mut()),
            HELICTL_ERR_NULL
        );
        let mut c = null_mut();
        assert_eq!(
            helictl_controller_from_file(null(), null(), null(), &mut c),
            HELICTL_ERR_NULL
        );
        assert_eq!(last_field(), "scenario");
        assert_eq!(
            helictl_controller_from_params(null(), &mut c),
            HELICTL_ERR_NULL
        );
        assert_eq!(
            helictl_plant_derivative(null(), 0.0, y.as_ptr(), u.as_ptr(), null_mut()),
            HELICTL_ERR_NULL
        );
        assert_eq!(
            helictl_simulate(null(), null(), null(), null_mut(), 0, null_mut()),
            HELICTL_ERR_NULL
        );
        assert_eq!(helictl_params_default(0, null_mut()), HELICTL_ERR_NULL);
        helictl_controller_free(null_mut());
        helictl_plant_free(null_mut());
        assert!(helictl_column_name(16).is_null());
        assert_eq!(
            CStr::from_ptr(helictl_column_name(7)).to_str().unwrap(),
            "z11"
        );
        let name = cs("paper-sim");
        assert_eq!(
            helictl_controller_from_file(name.as_ptr(), null(), null(), &mut c),
            HELICTL_OK
        );
        assert_eq!(last_error(), "");
        assert_eq!(
            helictl_controller_step(c, 0.0, null(), null(), u.as_mut_ptr(), null_mut()),
            HELICTL_ERR_NULL
        );
        assert_eq!(last_field(), "measurement");
        let nan = [f64::NAN, 0.0, 0.0, 0.0];
        assert_eq!(
            helictl_controller_step(c, 0.0, nan.as_ptr(), null(), u.as_mut_ptr(), null_mut()),
            HELICTL_ERR_RUN
        );
        assert!(last_error().contains("measurement[0]"), "{}", last_error());
        helictl_controller_free(c);
    }
}

#[test]
fn bad_parameters_name_the_field() {
    unsafe {
        let mut p = std::mem::zeroed::<HelictlParams>();
        assert_eq!(
            helictl_params_default(HELICTL_KIND_PROPOSED, &mut p),
            HELICTL_OK
        );
        let mut c = null_mut();
        for (edit, field) in [
            (
                Box::new(|p: &mut HelictlParams| p.proposed.k11 = -1.0)
                    as Box<dyn Fn(&mut HelictlParams)>,
                "controller.proposed.k11",
            ),
            (
                Box::new(|p: &mut HelictlParams| p.quantizer_epsilon = 1.5),
                "quantizer.epsilon",
            ),
            (
                Box::new(|p: &mut HelictlParams| p.plant.m = f64::NAN),
                "plant.m",
            ),
            (
                Box::new(|p: &mut HelictlParams| p.sample_period = 0.0),
                "sim.sample_period",
            ),
            (Box::new(|p: &mut HelictlParams| p.kind = 42), "kind"),
            (
                Box::new(|p: &mut HelictlParams| p.quantizer = -3),
                "quantizer",
            ),
            (
                Box::new(|p: &mut HelictlParams| p.proposed.nodes = 0),
                "controller.proposed.nodes",
            ),
        ] {
            let mut q = p;
            edit(&mut q);
            assert_eq!(
                helictl_controller_from_params(&q, &mut c),
                HELICTL_ERR_INPUT,
                "{field}"
            );
            assert!(c.is_null());
            assert_eq!(last_field(), field, "{}", last_error());
        }
        let text = cs("[sim]\ndration = 1\n[[controller]]\nkind = \"pd\"\n");
        assert_eq!(
            helictl_controller_from_toml(text.as_ptr(), null(), null(), &mut c),
            HELICTL_ERR_INPUT
        );
        assert_eq!(last_field(), "sim.dration");
        let name = cs("paper-sim");
        let set = cs("quantizer.epsilon=1.5");
        assert_eq!(
            helictl_controller_from_file(name.as_ptr(), null(), set.as_ptr(), &mut c),
            HELICTL_ERR_INPUT
        );
        let cli = Scenario::load("paper-sim", &["quantizer.epsilon=1.5".into()])
            .unwrap()
            .validate()
            .unwrap_err();
        assert_eq!(last_error(), cli.to_string());
        let nope = cs("nope");
        assert_eq!(
            helictl_controller_from_file(name.as_ptr(), nope.as_ptr(), null(), &mut c),
            HELICTL_ERR_INPUT
        );
        assert_eq!(last_field(), "controller");
        let mut pp = std::mem::zeroed::<HelictlPlantParams>();
        assert_eq!(
            helictl_plant_params_preset(nope.as_ptr(), &mut pp),
            HELICTL_ERR_INPUT
        );
        assert_eq!(last_field(), "plant.preset");
        // Every default parameter set makes a controller.
        for kind in 0..5 {
            assert_eq!(helictl_params_default(kind, &mut p), HELICTL_OK);
            assert_eq!(
                helictl_controller_from_params(&p, &mut c),
                HELICTL_OK,
                "{}",
                last_error()
            );
            helictl_controller_free(c);
        }
    }
}

fn rk4(p: *const HelictlPlant, x: &mut [f64; 4], v: &[f64; 2], t0: f64, t1: f64, n: u32) {
    let f = |t: f64, x: &[f64; 4]| {
        let mut d = [0.0; 4];
        assert_eq!(
            unsafe { helictl_plant_derivative(p, t, x.as_ptr(), v.as_ptr(), d.as_mut_ptr()) },
            HELICTL_OK
        );
        d
    };
    let h = (t1 - t0) / f64::from(n);
    let mut ta = t0;
    for i in 1..=n {
        let tb = if i == n { t1 } else { t0 + f64::from(i) * h };
        let (hh, half) = (tb - ta, 0.5 * (tb - ta));
        let tm = ta + half;
        let add = |k: &[f64; 4], s: f64| std::array::from_fn::<f64, 4, _>(|j| x[j] + s * k[j]);
        let k1 = f(ta, x);
        let k2 = f(tm, &add(&k1, half));
        let k3 = f(tm, &add(&k2, half));
        let k4 = f(tb, &add(&k3, hh));
        for j in 0..4 {
            let mut s = -0.0;
            s += (1.0 / 6.0) * k1[j];
            s += (2.0 / 6.0) * k2[j];
            s += (2.0 / 6.0) * k3[j];
            s += (1.0 / 6.0) * k4[j];
            x[j] += hh * s;
        }
        ta = tb;
    }
}

#[test]
fn the_loop_through_the_abi_is_the_rust_run() {
    for name in ["proposed", "pd", "finite-time"] {
        let set = "sim.duration=3";
        let s = Scenario::load("paper-sim", &[set.into()])
            .and_then(|mut s| s.select_controller(name).map(|()| s))
            .unwrap();
        let direct = run::run(&s, &s.controllers[0], None).unwrap();
        let (scn, ctl, ovr) = (cs("paper-sim"), cs(name), cs(set));
        unsafe {
            let mut c = null_mut();
            let mut p = null_mut();
            assert_eq!(
                helictl_controller_from_file(scn.as_ptr(), ctl.as_ptr(), ovr.as_ptr(), &mut c),
                HELICTL_OK
            );
            assert_eq!(
                helictl_plant_new(scn.as_ptr(), ovr.as_ptr(), &mut p),
                HELICTL_OK
            );
            let mut x = [0.01; 4];
            for (k, sample) in direct.trace.samples.iter().enumerate() {
                assert_eq!(x, sample.x, "{name} sample {k}");
                let (mut u, mut v) = ([0.0; 2], [0.0; 2]);
                let t = k as f64 * 0.001;
                assert_eq!(
                    helictl_controller_step(
                        c,
                        t,
                        x.as_ptr(),
                        null(),
                        u.as_mut_ptr(),
                        v.as_mut_ptr()
                    ),
                    HELICTL_OK
                );
                assert_eq!((u, v), (sample.u_cmd, sample.v_app));
                rk4(p, &mut x, &v, t, (k + 1) as f64 * 0.001, s.sim.substeps);
            }
            // The whole run into a caller's buffer: too small first, then exact.
            let n = direct.trace.samples.len();
            let mut buf = vec![0.0; n * HELICTL_COLUMNS];
            // (status, samples reported) of a run into `buf` said to hold `capacity` doubles
            let mut simulate = |capacity: usize| {
                let mut got = 0usize;
                let status = helictl_simulate(
                    scn.as_ptr(),
                    ctl.as_ptr(),
                    ovr.as_ptr(),
                    buf.as_mut_ptr(),
                    capacity,
                    &mut got,
                );
                (status, got)
            };
            assert_eq!(simulate(10), (HELICTL_ERR_BUFFER, n));
            assert_eq!(simulate(n * HELICTL_COLUMNS), (HELICTL_OK, n));
            let s3 = &direct.trace.samples[3];
            assert_eq!(
                &buf[3 * HELICTL_COLUMNS..3 * HELICTL_COLUMNS + 5],
                &[s3.t, s3.x[0], s3.x[1], s3.x[2], s3.x[3]]
            );
            assert_eq!(buf[3 * HELICTL_COLUMNS + 15], s3.delta_hat);
            // Reset gives the first command again; a supplied reference equal to the
            // scenario's gives the same command.
            let mut r = [0.0; 8];
            assert_eq!(
                helictl_controller_reference(c, 0.0, r.as_mut_ptr()),
                HELICTL_OK
            );
            assert_eq!(helictl_controller_reset(c), HELICTL_OK);
            let x0 = [0.01; 4];
            let mut u = [0.0; 2];
            assert_eq!(
                helictl_controller_step(
                    c,
                    0.0,
                    x0.as_ptr(),
                    r.as_ptr(),
                    u.as_mut_ptr(),
                    null_mut()
                ),
                HELICTL_OK
            );
            assert_eq!(u, direct.trace.samples[0].u_cmd);
            helictl_controller_free(c);
            helictl_plant_free(p);
        }
    }
}

#[test]
fn an_incomplete_run_keeps_its_samples() {
    let (scn, ovr) = (
        cs("paper-sim"),
        cs("sim.duration=1; true_plant.disturbance={kind=\"constant\", value=[1e306, 1e306]}"),
    );
    let mut buf = vec![0.0; 1000 * HELICTL_COLUMNS];
    let mut got = 0;
    let s = unsafe {
        helictl_simulate(
            scn.as_ptr(),
            null(),
            ovr.as_ptr(),
            buf.as_mut_ptr(),
            buf.len(),
            &mut got,
        )
    };
    assert_eq!(s, HELICTL_ERR_RUN, "{}", last_error());
    assert_eq!(got, 1);
    assert!(last_error().contains("non-finite"), "{}", last_error());
}

#[test]
fn last_error_is_per_thread() {
    let mut c = null_mut();
    let bad = cs("no-such-preset");
    assert_eq!(
        unsafe { helictl_controller_from_file(bad.as_ptr(), null(), null(), &mut c) },
        HELICTL_ERR_INPUT
    );
    let other = std::thread::spawn(last_error).join().unwrap();
    assert_eq!(other, "");
    assert!(last_error().contains("no-such-preset"));
}

/// One resolve path: a scenario with cases, an unknown scenario and a bad gain give, through
/// C, the error (message and field) `Scenario::load_spec` + `resolve_single` give in Rust,
/// which the command line and Python report too.
#[test]
fn the_c_abi_reports_the_one_resolve_error() {
    for (spec, set, field) in [
        ("paper-ic", "", "case"),
        ("no-such-scenario", "", "scenario"),
        (
            "paper-sim",
            "controller.proposed.k11=-1",
            "controller.proposed.k11",
        ),
    ] {
        let sets: Vec<String> = (!set.is_empty())
            .then(|| set.to_string())
            .into_iter()
            .collect();
        let want = Scenario::load_spec(spec, &sets)
            .and_then(|s| s.resolve_single(None, None))
            .unwrap_err();
        assert_eq!(want.field().as_deref(), Some(field));
        let (scn, ovr) = (cs(spec), cs(set));
        let mut c = null_mut();
        let status = unsafe {
            helictl_controller_from_file(scn.as_ptr(), std::ptr::null(), ovr.as_ptr(), &mut c)
        };
        assert_eq!(status, HELICTL_ERR_INPUT, "{spec}");
        assert_eq!(last_field(), field, "{spec}");
        assert_eq!(last_error(), want.to_string(), "{spec}");
    }
}
