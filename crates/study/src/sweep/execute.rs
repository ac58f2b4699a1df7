//! Executing a sweep: one run, a selection of runs (a shard), and the parallel, ordered
//! execution of a selection.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use super::{RunRecord, RunSpec, RunStatus, SinkError, Sweep, SweepError};
use helictl_control::trace::Trace;
use helictl_sim::run;

/// How many runs a worker may finish ahead of the oldest run not yet written: bounds the
/// reorder buffer of [`execute`] whatever the number of runs.
pub const REORDER_WINDOW: u64 = 1024;

impl Sweep {
    /// Runs run `run_id`; the trace is returned too when `keep_trace`.
    pub fn run(
        &self,
        run_id: u64,
        keep_trace: bool,
    ) -> Result<(RunRecord, Option<Trace>), SweepError> {
        let never = AtomicBool::new(false);
        let out = self.run_until(run_id, keep_trace, &never)?;
        Ok(out.expect("`never` is never set"))
    }

    /// [`run`](Self::run), abandoned (`Ok(None)`) once `abandon` is set: it is looked at
    /// after every sample of the run ([`run::run_until`]).
    pub fn run_until(
        &self,
        run_id: u64,
        keep_trace: bool,
        abandon: &AtomicBool,
    ) -> Result<Option<(RunRecord, Option<Trace>)>, SweepError> {
        let spec = self.spec(run_id)?;
        let error = |spec: RunSpec, e: String| RunRecord {
            spec,
            status: RunStatus::Error,
            message: e,
            summary: None,
        };
        let scenario = match self
            .scenario_for(&spec)
            .and_then(|s| s.validate().map(|()| s))
        {
            Ok(s) => s,
            Err(e) => return Ok(Some((error(spec, e.to_string()), None))),
        };
        let entry = &scenario.controllers[0];
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run::run_until(&scenario, entry, None, abandon)
        }));
        Ok(Some(match outcome {
            Ok(Ok(None)) => return Ok(None),
            Ok(Ok(Some(r))) => {
                let complete = r.summary.complete;
                let record = RunRecord {
                    spec,
                    status: if complete {
                        RunStatus::Ok
                    } else {
                        RunStatus::Incomplete
                    },
                    message: if complete {
                        String::new()
                    } else {
                        r.summary.termination.to_string()
                    },
                    summary: Some(r.summary),
                };
                (record, keep_trace.then_some(r.trace))
            }
            Ok(Err(e)) => (error(spec, e.to_string()), None),
            Err(panic) => {
                let what = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                (error(spec, format!("the run panicked: {what}")), None)
            }
        }))
    }
}

/// Which run ids to execute: `first, first + step, …` (`len` of them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Selection {
    /// First run id.
    pub first: u64,
    /// Distance between run ids.
    pub step: u64,
    /// Number of runs.
    pub len: u64,
}

impl Selection {
    /// Every run of a sweep of `total` runs.
    pub fn all(total: u64) -> Selection {
        Selection {
            first: 0,
            step: 1,
            len: total,
        }
    }

    /// Shard `index` of `count`: the runs `r` with `r mod count = index`.
    pub fn shard(total: u64, index: u64, count: u64) -> Selection {
        assert!(count > 0 && index < count, "shard {index} of {count}");
        Selection {
            first: index,
            step: count,
            len: if index >= total {
                0
            } else {
                (total - index - 1) / count + 1
            },
        }
    }

    /// Run `run_id` alone.
    pub fn only(run_id: u64) -> Selection {
        Selection {
            first: run_id,
            step: 1,
            len: 1,
        }
    }

    /// The `k`-th run id.
    pub fn get(&self, k: u64) -> u64 {
        self.first + k * self.step
    }

    /// The run ids in order.
    pub fn iter(&self) -> impl Iterator<Item = u64> + '_ {
        (0..self.len).map(|k| self.get(k))
    }
}

/// Writes one kept trace (`run_id`, trace); an error stops the sweep.
pub type TraceSink<'a> = &'a (dyn Fn(u64, &Trace) -> Result<(), SinkError> + Sync);

/// Called on a worker thread as each run finishes (any order), e.g. to advance a bar.
pub type DoneHook<'a> = &'a (dyn Fn(&RunRecord) + Sync);

/// Runs the selected runs on `pool` and hands every record to `sink` in run-id order, on the
/// calling thread. Traces, if `traces` is given, are written by the workers as runs finish.
///
/// Workers take run ids in order from a shared counter and never get more than
/// [`REORDER_WINDOW`] runs ahead of the oldest unwritten one, so memory does not grow with the
/// number of runs. Results do not depend on the pool size: each run is a pure function of the
/// sweep and its id.
pub fn execute<F>(
    sweep: &Sweep,
    selection: &Selection,
    pool: &rayon::ThreadPool,
    traces: Option<TraceSink<'_>>,
    done: Option<DoneHook<'_>>,
    sink: F,
) -> Result<(), SweepError>
where
    F: FnMut(RunRecord) -> Result<(), SinkError>,
{
    let ids = RunList::Selection(*selection);
    let never = AtomicBool::new(false);
    execute_list(
        sweep,
        &ids,
        pool,
        traces,
        done,
        Stop::finishing(&never),
        sink,
    )
    .map(|_| ())
}

/// How [`execute_list`] stops early: when `flag` becomes true no run starts; the runs in
/// flight either finish and are handed on, or are abandoned where they are.
#[derive(Debug, Clone, Copy)]
pub struct Stop<'a> {
    /// Set (from any thread) to stop.
    pub flag: &'a AtomicBool,
    /// Whether the runs in flight are abandoned (their records lost) rather than finished.
    pub abandon: bool,
}

impl<'a> Stop<'a> {
    /// Runs in flight finish and reach the sink (a requeued job keeps them).
    pub fn finishing(flag: &'a AtomicBool) -> Self {
        Stop {
            flag,
            abandon: false,
        }
    }

    /// Runs in flight are abandoned within a sample (a caller that drops a stopped sweep).
    pub fn abandoning(flag: &'a AtomicBool) -> Self {
        Stop {
            flag,
            abandon: true,
        }
    }
}

/// The runs [`execute_list`] executes, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunList {
    /// Every run of a selection.
    Selection(Selection),
    /// These run ids (e.g. the runs of a selection a journal does not have yet).
    Ids(Vec<u64>),
}

impl RunList {
    /// Number of runs.
    pub fn len(&self) -> u64 {
        match self {
            RunList::Selection(s) => s.len,
            RunList::Ids(v) => v.len() as u64,
        }
    }

    /// Whether there are no runs.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The `k`-th run id.
    pub fn get(&self, k: u64) -> u64 {
        match self {
            RunList::Selection(s) => s.get(k),
            RunList::Ids(v) => v[k as usize],
        }
    }
}

/// [`execute`] over any list of runs, stopping early when `stop.flag` becomes true: no run
/// starts after that, and the runs in flight finish and reach `sink`, in order, unless
/// `stop.abandon`. Returns the number of runs handed to `sink` (the whole list unless
/// stopped).
pub fn execute_list<F>(
    sweep: &Sweep,
    selection: &RunList,
    pool: &rayon::ThreadPool,
    traces: Option<TraceSink<'_>>,
    done: Option<DoneHook<'_>>,
    stop: Stop<'_>,
    mut sink: F,
) -> Result<u64, SweepError>
where
    F: FnMut(RunRecord) -> Result<(), SinkError>,
{
    let total = selection.len();
    let next = AtomicU64::new(0);
    let written = AtomicU64::new(0);
    let abort = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<Result<(u64, RunRecord), SweepError>>();
    let never = AtomicBool::new(false);
    let abandon = if stop.abandon { stop.flag } else { &never };
    std::thread::scope(|scope| {
        let (next, written, abort) = (&next, &written, &abort);
        scope.spawn(move || {
            pool.broadcast(|_| {
                let tx = tx.clone();
                loop {
                    if abort.load(Ordering::Relaxed) {
                        break;
                    }
                    if stop.flag.load(Ordering::Relaxed) {
                        break;
                    }
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= total {
                        break;
                    }
                    while k >= written.load(Ordering::Acquire) + REORDER_WINDOW {
                        if abort.load(Ordering::Relaxed) {
                            return;
                        }
                        if stop.flag.load(Ordering::Relaxed) {
                            // not started; runs after it that finish are not handed on
                            return;
                        }
                        std::thread::sleep(Duration::from_millis(2));
                    }
                    let id = selection.get(k);
                    let ran = sweep.run_until(id, traces.is_some(), abandon);
                    let Some(ran) = ran.transpose() else {
                        break; // abandoned: the runs after it are not handed on
                    };
                    let msg = ran.and_then(|(rec, trace)| {
                        if let (Some(write), Some(trace)) = (traces, &trace) {
                            write(id, trace)
                                .map_err(|error| SweepError::Output { run_id: id, error })?;
                        }
                        if let Some(d) = done {
                            d(&rec);
                        }
                        Ok((k, rec))
                    });
                    let failed = msg.is_err();
                    if tx.send(msg).is_err() || failed {
                        abort.store(true, Ordering::Relaxed);
                        break;
                    }
                }
            });
            drop(tx);
        });
        let mut pending: BTreeMap<u64, RunRecord> = BTreeMap::new();
        let mut want = 0u64;
        let result = (|| {
            for msg in rx.iter() {
                let (k, rec) = msg?;
                pending.insert(k, rec);
                while let Some(rec) = pending.remove(&want) {
                    let id = rec.spec.run_id;
                    sink(rec).map_err(|error| SweepError::Output { run_id: id, error })?;
                    want += 1;
                    written.store(want, Ordering::Release);
                }
            }
            Ok(want)
        })();
        if result.is_err() {
            abort.store(true, Ordering::Relaxed);
        }
        result
    })
}
