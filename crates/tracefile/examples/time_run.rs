//! Times one paper-sim run of each controller: the loop with a recorder alone, and the whole
//! `run::run` (loop, recorder, live metrics, summary metrics); then, for the proposed run's
//! trace, formatting it as CSV (one thread and every thread) and encoding it as Parquet, with
//! the bytes of each. Best of 15, release build:
//! `cargo run --release -p helictl-tracefile --example time_run`.

use std::time::Instant;

use helictl_scenario::Scenario;
use helictl_sim::run;
use helictl_sim::simulation::Recorder;

fn best(n: usize, mut f: impl FnMut()) -> f64 {
    (0..n)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let s = Scenario::load("paper-sim", &[]).expect("preset");
    for entry in &s.controllers {
        let (mut best_loop, mut best_run) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..15 {
            let mut sim = run::build(&s, entry).expect("valid");
            let t0 = Instant::now();
            let mut rec = Recorder::with_capacity(s.sim.sample_period, sim.samples);
            sim.run(&mut rec);
            best_loop = best_loop.min(t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            let r = run::run(&s, entry, None).expect("valid");
            best_run = best_run.min(t0.elapsed().as_secs_f64());
            assert!(r.summary.complete);
        }
        println!(
            "{:<14} loop + recorder {:6.2} ms ({:5.0}x real time)   whole run::run {:6.2} ms",
            entry.name,
            best_loop * 1e3,
            s.sim.duration / best_loop,
            best_run * 1e3
        );
    }
    let trace = run::run(&s, &s.controllers[0], None).expect("valid").trace;
    let mut csv = Vec::new();
    let csv1 = best(15, || {
        csv = helictl_tracefile::csvio::format_trace(&trace, true, 1)
    });
    let csv_all = best(15, || {
        csv = helictl_tracefile::csvio::format_trace(&trace, true, 0)
    });
    let mut pq = Vec::new();
    let parquet = best(15, || {
        pq.clear();
        helictl_tracefile::parquetio::write_trace(&mut pq, &trace, true).expect("in memory");
    });
    let rows = trace.samples.len();
    println!(
        "trace of {rows} rows: CSV {} bytes, formatted in {:.2} ms (1 thread), {:.2} ms (every thread); \
         Parquet {} bytes, encoded in {:.2} ms",
        csv.len(),
        csv1 * 1e3,
        csv_all * 1e3,
        pq.len(),
        parquet * 1e3
    );
}
