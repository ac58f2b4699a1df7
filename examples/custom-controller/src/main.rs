//! A super-twisting sliding-mode controller (not one of helictl's built-ins) run through
//! helictl: one simulation, a comparison with the built-in controllers on the same
//! scenario, and a sweep over the true plant's mass. See docs/custom-controller.md.
//!
//! With `HELICTL_SUPERTWIST_LIB` set to the C build of the same law
//! (`examples/plugin/supertwist.c`), it also runs the plugin and checks that the two
//! traces are identical, bit for bit.

use std::process::ExitCode;

use helictl_core::controller::{Controller, ControllerContext};
use helictl_core::plant::State;
use helictl_core::reference::RefSample;
use helictl_core::{Real, Vec2};
use helictl_scenario::{ControllerEntry, Scenario};
use helictl_sim::run::{self, RunResult};
use helictl_study::sweep::{RunStatus, Sweep};

/// Gains of the super-twisting law, per axis `[θ, ψ]`.
#[derive(Debug, Clone, Copy)]
pub struct SuperTwistingParams {
    /// Slope λ of the sliding surface `s = ż1 + λ z1` (1/s).
    pub lambda: [Real; 2],
    /// Linear gain on s (V·s/rad).
    pub ks: [Real; 2],
    /// Square-root gain (V/√(rad/s)).
    pub k1: [Real; 2],
    /// Gain of the integral of sign(s) (V/s).
    pub k2: [Real; 2],
}

impl Default for SuperTwistingParams {
    fn default() -> Self {
        SuperTwistingParams {
            lambda: [2.0, 2.0],
            ks: [40.0, 40.0],
            k1: [4.0, 4.0],
            k2: [20.0, 20.0],
        }
    }
}

/// Levant's super-twisting algorithm with a linear term, per axis:
/// `u = −ks s − k1 √|s| sign(s) + v`, `v ← v − k2 Ts sign(s)`, with `z1 = q1 − q_d` and
/// `s = ż1 + λ z1`. The integral state v learns the gravity load the PD leaves as an offset.
#[derive(Debug, Clone)]
pub struct SuperTwisting {
    p: SuperTwistingParams,
    sample_period: Real,
    v: [Real; 2],
}

impl SuperTwisting {
    /// A controller for the scenario's context (only its sample period is used).
    pub fn new(p: SuperTwistingParams, ctx: &ControllerContext) -> Self {
        SuperTwisting {
            p,
            sample_period: ctx.sample_period,
            v: [0.0; 2],
        }
    }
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
            let s = z1_dot + self.p.lambda[i] * z1;
            let sg = sign(s);
            *ui = -self.p.ks[i] * s - self.p.k1[i] * s.abs().sqrt() * sg + self.v[i];
            self.v[i] -= self.p.k2[i] * self.sample_period * sg;
        }
        Vec2::new(u[0], u[1])
    }

    fn reset(&mut self) {
        self.v = [0.0; 2];
    }
    // diagnostics: the default (NaN columns in the trace); fault: never.
}

/// The scenario entry: a fresh controller for every run.
fn super_twisting() -> ControllerEntry {
    ControllerEntry::custom("super-twisting", |ctx| {
        Ok(Box::new(SuperTwisting::new(
            SuperTwistingParams::default(),
            ctx,
        )))
    })
}

fn report(label: &str, r: &RunResult) {
    let m = &r.summary.metrics;
    println!(
        "{label:<16} RMS z = [{:.3e}, {:.3e}] rad  max|z| = [{:.3e}, {:.3e}]  energy {:>8.1}  {}",
        m.theta.rms,
        m.psi.rms,
        m.theta.max_abs,
        m.psi.max_abs,
        m.theta.control_energy + m.psi.control_energy,
        if r.summary.complete {
            "complete"
        } else {
            "INCOMPLETE"
        }
    );
}

fn main() -> ExitCode {
    match run_all() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_all() -> Result<(), String> {
    // 1. One simulation: paper-sim (10 s) with the custom controller added.
    let mut s =
        Scenario::load("paper-sim", &["sim.duration=10".into()]).map_err(|e| e.to_string())?;
    s.controllers.push(super_twisting());
    s.validate().map_err(|e| e.to_string())?;
    let entry = s.controllers.last().expect("just added").clone();
    let ours = run::run(&s, &entry, None).map_err(|e| e.to_string())?;
    println!(
        "== one run: {} on {} ({} samples)",
        entry.name,
        s.name,
        ours.trace.samples.len()
    );
    report(&entry.name, &ours);

    // 2. A comparison: every controller of the scenario, built-ins and ours alike.
    println!("== compared with the built-ins");
    for e in &s.controllers {
        report(&e.name, &run::run(&s, e, None).map_err(|e| e.to_string())?);
    }

    // 3. A sweep: the built-in PD and ours over the true plant's mass (a fresh controller
    //    per run from the factory).
    let text = r#"
        scenario = "paper-sim"
        controllers = ["pd"]
        set = ["sim.duration=5"]
        [[grid]]
        key = "true_plant.scale.m"
        values = [0.8, 1.0, 1.2]
    "#;
    let sweep = Sweep::from_toml(text, "example sweep", std::path::Path::new("."))
        .and_then(|w| w.with_controller(super_twisting()))
        .map_err(|e| e.to_string())?;
    sweep.check().map_err(|e| e.to_string())?;
    println!("== sweep: {} runs", sweep.total_runs());
    for id in 0..sweep.total_runs() {
        let (rec, _) = sweep.run(id, false).map_err(|e| e.to_string())?;
        let m = rec.summary.as_ref().map(|s| &s.metrics);
        println!(
            "run {id}: {:<15} m × {}  RMS θ = {}  status {}",
            rec.spec.controller,
            rec.spec.values[0].1,
            m.map(|m| format!("{:.3e}", m.theta.rms))
                .unwrap_or_default(),
            rec.status.as_str()
        );
        if rec.status != RunStatus::Ok {
            return Err(format!(
                "sweep run {id} ended `{}`: {}",
                rec.status.as_str(),
                rec.message
            ));
        }
    }

    // 4. Optional: the same law as a C plugin gives the same trace, bit for bit.
    if let Some(lib) = std::env::var_os("HELICTL_SUPERTWIST_LIB") {
        let p = SuperTwistingParams::default();
        let params = format!(
            "lambda = {:?}\nks = {:?}\nk1 = {:?}\nk2 = {:?}\n",
            p.lambda, p.ks, p.k1, p.k2
        )
        .parse()
        .map_err(|e| format!("{e}"))?;
        let plugin = ControllerEntry::plugin("super-twisting-c", lib, params);
        let theirs = run::run(&s, &plugin, None).map_err(|e| e.to_string())?;
        let same = ours.trace.samples.len() == theirs.trace.samples.len()
            && ours
                .trace
                .samples
                .iter()
                .zip(&theirs.trace.samples)
                .all(|(a, b)| {
                    a.columns()
                        .iter()
                        .zip(b.columns())
                        .all(|(x, y)| x.to_bits() == y.to_bits())
                });
        if !same {
            return Err("the C plugin's trace differs from the Rust controller's".into());
        }
        println!("== the C plugin's trace equals the Rust controller's, bit for bit");
    }
    Ok(())
}
