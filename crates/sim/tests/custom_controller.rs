//! A user's controller in the offline loop: a Rust `impl Controller` runs as a built-in
//! does (the same measurement, reference, actuator chain and metrics; NaN diagnostic
//! columns, c(t) from the constraint), and the same non-built-in law as a Rust type and as
//! the C plugin `examples/plugin/supertwist.c` gives identical traces, bit for bit. The law
//! is written here as `examples/custom-controller/` writes it, operation for operation.

use std::path::Path;

use helictl_core::controller::{Controller, ControllerContext};
use helictl_core::plant::State;
use helictl_core::reference::RefSample;
use helictl_core::{Real, Vec2};
use helictl_scenario::{ControllerEntry, Scenario};
use helictl_sim::run;

/// `u = −ks s − k1 √|s| sign(s) + v`, `v ← v − k2 Ts sign(s)`, `s = ż1 + λ z1`.
struct SuperTwisting {
    lambda: [Real; 2],
    ks: [Real; 2],
    k1: [Real; 2],
    k2: [Real; 2],
    sample_period: Real,
    v: [Real; 2],
}

fn sign(s: Real) -> Real {
    if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl Controller for SuperTwisting {
    fn step(&mut self, _t: Real, y: &State, r: &RefSample) -> Vec2 {
        let mut u = [0.0; 2];
        for (i, ui) in u.iter_mut().enumerate() {
            let z1 = y.q1[i] - r.qd[i];
            let z1_dot = y.q2[i] - r.qd_dot[i];
            let s = z1_dot + self.lambda[i] * z1;
            let sg = sign(s);
            *ui = -self.ks[i] * s - self.k1[i] * s.abs().sqrt() * sg + self.v[i];
            self.v[i] -= self.k2[i] * self.sample_period * sg;
        }
        Vec2::new(u[0], u[1])
    }
    fn reset(&mut self) {
        self.v = [0.0; 2];
    }
}

fn rust_entry() -> ControllerEntry {
    ControllerEntry::custom("st-rust", |ctx: &ControllerContext| {
        Ok(Box::new(SuperTwisting {
            lambda: [2.0, 2.0],
            ks: [40.0, 40.0],
            k1: [4.0, 4.0],
            k2: [20.0, 20.0],
            sample_period: ctx.sample_period,
            v: [0.0; 2],
        }))
    })
}

fn compile_supertwist(dir: &Path) -> std::path::PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let lib = dir.join("libsupertwist.so");
    let o = std::process::Command::new("cc")
        .args(["-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off"])
        .arg("-I")
        .arg(repo.join("include"))
        .arg("-o")
        .arg(&lib)
        .arg(repo.join("examples/plugin/supertwist.c"))
        .arg("-lm")
        .output()
        .expect("this test needs a C compiler `cc`");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    lib
}

#[test]
fn the_same_law_in_rust_and_as_a_c_plugin_gives_identical_traces() {
    let tmp = tempfile::tempdir().unwrap();
    let lib = compile_supertwist(tmp.path());
    let params: toml::Table =
        "lambda = [2.0, 2.0]\nks = [40.0, 40.0]\nk1 = [4.0, 4.0]\nk2 = [20.0, 20.0]\n"
            .parse()
            .unwrap();
    for sets in [vec![], vec!["sensor.kind=\"encoder\"".to_string()]] {
        let mut s = Scenario::load(
            "paper-sim",
            &[&["sim.duration=3".to_string()], &sets[..]].concat(),
        )
        .unwrap();
        s.controllers = vec![
            rust_entry(),
            ControllerEntry::plugin("st-c", &lib, params.clone()),
        ];
        s.validate().unwrap();
        let a = run::run(&s, &s.controllers[0], None).unwrap();
        let b = run::run(&s, &s.controllers[1], None).unwrap();
        assert!(a.summary.complete, "{}", a.summary.termination);
        assert_eq!(a.trace.samples.len(), 3000);
        for (k, (x, y)) in a.trace.samples.iter().zip(&b.trace.samples).enumerate() {
            let (x, y) = (x.columns(), y.columns());
            assert!(
                x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()),
                "{sets:?}: sample {k}: {x:?} vs {y:?}"
            );
        }
        assert_eq!(a.summary.metrics, b.summary.metrics);
        assert_eq!(
            (a.summary.kind.as_str(), b.summary.kind.as_str()),
            ("custom", "plugin")
        );
    }
}

#[test]
fn a_custom_controller_has_nan_diagnostics_and_the_constraints_c() {
    let mut s = Scenario::load("paper-sim", &["sim.duration=0.5".to_string()]).unwrap();
    s.controllers = vec![rust_entry()];
    s.validate().unwrap();
    let r = run::run(&s, &s.controllers[0], None).unwrap();
    assert!(r.summary.complete);
    for x in &r.trace.samples {
        assert!(x.theta_hat_norm.is_nan() && x.delta_hat.is_nan());
        assert_eq!(x.c, s.constraint.c(x.t));
    }
    assert_eq!(r.summary.controller_violations, 0);
    // a factory that fails is bad input naming the controller
    s.controllers = vec![ControllerEntry::custom("nope", |_| {
        Err("no gains given".into())
    })];
    let e = s.validate().unwrap_err().to_string();
    assert!(
        e.contains("controller.nope") && e.contains("no gains given"),
        "{e}"
    );
}

/// A custom controller that faults at t = 0.1 s ends the run, naming it and t.
#[test]
fn a_custom_controllers_fault_ends_the_run_naming_it() {
    struct Faulty(bool);
    impl Controller for Faulty {
        fn step(&mut self, t: Real, _: &State, _: &RefSample) -> Vec2 {
            self.0 = t >= 0.1;
            Vec2::zeros()
        }
        fn reset(&mut self) {}
        fn fault(&self) -> Option<&str> {
            self.0.then_some("the model diverged")
        }
    }
    let mut s = Scenario::load("paper-sim", &["sim.duration=0.5".to_string()]).unwrap();
    s.controllers = vec![ControllerEntry::custom("f", |_| {
        Ok(Box::new(Faulty(false)))
    })];
    let r = run::run(&s, &s.controllers[0], None).unwrap();
    assert!(!r.summary.complete);
    assert_eq!(r.trace.samples.len(), 100);
    let m = r.summary.termination.to_string();
    assert_eq!(
        m,
        "controller `f` (custom) failed at t = 0.1 s: the model diverged"
    );
}
