//! The shard of this process: from the flags or the scheduler's environment.

/// The shard of this process: index, count and where they came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Shard {
    /// Index I.
    pub index: u64,
    /// Count N.
    pub count: u64,
    /// `flags`, or the environment variables used.
    pub source: String,
}

/// `SCHEDULERS[i] = (index variable, count variables)`, in order of precedence.
const SCHEDULERS: [(&str, &[&str]); 4] = [
    ("SLURM_ARRAY_TASK_ID", &["SLURM_ARRAY_TASK_COUNT"]),
    ("JOB_COMPLETION_INDEX", &["HELICTL_SHARD_COUNT"]),
    (
        "AWS_BATCH_JOB_ARRAY_INDEX",
        &["AWS_BATCH_JOB_ARRAY_SIZE", "HELICTL_SHARD_COUNT"],
    ),
    ("HELICTL_SHARD_INDEX", &["HELICTL_SHARD_COUNT"]),
];

/// Resolves the shard from the flags and the environment (`env` looks a variable up); `None`
/// means the whole sweep.
pub fn resolve_shard(
    index: Option<u64>,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<Shard>, String> {
    let num = |var: &str| -> Result<Option<u64>, String> {
        match env(var) {
            None => Ok(None),
            Some(s) if s.trim().is_empty() => Ok(None),
            Some(s) => s.trim().parse::<u64>().map(Some).map_err(|_| {
                format!("environment variable {var} = `{s}` is not a non-negative integer")
            }),
        }
    };
    let mut sources = Vec::new();
    let mut env_index = None;
    let mut env_count = None;
    for (ivar, cvars) in SCHEDULERS {
        if let Some(i) = num(ivar)? {
            if ivar == "SLURM_ARRAY_TASK_ID" && index.is_none() {
                check_slurm_array(&num)?;
            }
            env_index = Some((i, ivar));
            for cvar in cvars {
                if let Some(n) = num(cvar)? {
                    env_count = Some((n, *cvar));
                    break;
                }
            }
            break;
        }
    }
    if env_count.is_none()
        && let Some(n) = num("HELICTL_SHARD_COUNT")?
    {
        env_count = Some((n, "HELICTL_SHARD_COUNT"));
    }
    let index = match (index, env_index) {
        (Some(i), _) => {
            sources.push("--shard-index".to_string());
            Some(i)
        }
        (None, Some((i, var))) => {
            sources.push(var.to_string());
            Some(i)
        }
        (None, None) => None,
    };
    let count = match (count, env_count) {
        (Some(n), _) => {
            sources.push("--shard-count".to_string());
            Some(n)
        }
        // A count from the environment alone (no index anywhere) does not shard.
        (None, Some((n, var))) if index.is_some() => {
            sources.push(var.to_string());
            Some(n)
        }
        _ => None,
    };
    match (index, count) {
        (None, None) => Ok(None),
        (Some(i), None) => Err(format!(
            "shard index {i} (from {}) but no shard count: pass --shard-count N or set HELICTL_SHARD_COUNT",
            sources.join(", ")
        )),
        (None, Some(n)) => Err(format!(
            "--shard-count {n} without a shard index: pass --shard-index I (or run as an array job)"
        )),
        (Some(_), Some(0)) => Err(format!(
            "shard count 0 (from {}) is out of range: must be ≥ 1",
            sources.join(", ")
        )),
        (Some(i), Some(n)) if i >= n => {
            let from = sources.join(", ");
            let hint = if from.contains("SLURM") {
                format!(
                    "; the Slurm array must be one contiguous range, e.g. --array=0-{}",
                    n - 1
                )
            } else {
                String::new()
            };
            Err(format!(
                "shard index {i} is out of range for {n} shards (from {from}): must be in 0..{n}{hint}"
            ))
        }
        (Some(i), Some(n)) => Ok(Some(Shard {
            index: i,
            count: n,
            source: sources.join(" and "),
        })),
    }
}

/// Task ids are shard indices, so a Slurm array must be exactly `0-(N-1)`: an array starting
/// elsewhere (`--array=1-8`, or `--array=5` to redo one task) or with a step would otherwise
/// run the wrong runs or all of them.
fn check_slurm_array(num: &dyn Fn(&str) -> Result<Option<u64>, String>) -> Result<(), String> {
    let min = num("SLURM_ARRAY_TASK_MIN")?;
    let max = num("SLURM_ARRAY_TASK_MAX")?;
    let count = num("SLURM_ARRAY_TASK_COUNT")?;
    let redo = "to redo one shard, pass --shard-index I --shard-count N instead";
    if let Some(m) = min.filter(|&m| m != 0) {
        return Err(format!(
            "the Slurm array starts at {m} (SLURM_ARRAY_TASK_MIN), but task ids are shard indices: submit --array=0-{}; {redo}",
            count
                .filter(|&n| n > 1)
                .map_or("(N-1)".into(), |n| (n - 1).to_string())
        ));
    }
    if let (Some(max), Some(n)) = (max, count)
        && max + 1 != n
    {
        return Err(format!(
            "the Slurm array has {n} tasks up to id {max} (a step or gaps), but task ids are shard indices: submit --array=0-{}; {redo}",
            n.saturating_sub(1)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod variable_tests {
    use std::cell::RefCell;

    use helictl_study::sweep::SCHEDULER_VARIABLES;

    use super::resolve_shard;

    #[test]
    fn every_variable_read_is_a_listed_scheduler_variable() {
        // Whatever the environment holds (nothing, or every variable set), each variable
        // resolve_shard looks up is one a test removes (helictl-testkit clears the list).
        for value in [None, Some("1"), Some("0"), Some("x")] {
            let read = RefCell::new(Vec::<String>::new());
            let env = |v: &str| {
                read.borrow_mut().push(v.to_string());
                value.map(String::from)
            };
            let _ = resolve_shard(None, None, &env);
            let read = read.into_inner();
            assert!(!read.is_empty());
            for v in read {
                assert!(
                    SCHEDULER_VARIABLES.contains(&v.as_str()),
                    "{v} is not listed"
                );
            }
        }
    }
}
