//! The one way tests start the `helictl` binary: with every scheduler variable the sweep
//! reads removed ([`helictl_study::sweep::SCHEDULER_VARIABLES`]), so that a test run inside a
//! Slurm, Kubernetes or AWS Batch array job does not shard its sweeps.

use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};

use helictl_study::sweep::SCHEDULER_VARIABLES;

/// The `helictl` binary of this build.
pub fn bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("helictl")
}

/// `helictl` as a [`std::process::Command`] (for tests that spawn, signal or kill it),
/// scheduler variables removed.
pub fn helictl_process() -> std::process::Command {
    let mut c = std::process::Command::new(bin());
    for v in SCHEDULER_VARIABLES {
        c.env_remove(v);
    }
    c
}

/// `helictl` as an [`assert_cmd::Command`], scheduler variables removed.
pub fn helictl() -> assert_cmd::Command {
    assert_cmd::Command::from_std(helictl_process())
}

/// `helictl ARGS… -q --out OUT`, which must exit 0 (the failure shows its stderr); returns
/// its stdout.
pub fn helictl_quiet_ok(args: &[&str], out: &Path) -> String {
    let o = helictl_process()
        .args(args)
        .arg("-q")
        .arg("--out")
        .arg(out)
        .output()
        .unwrap_or_else(|e| panic!("{args:?}: {e}"));
    assert!(
        o.status.success(),
        "{args:?}: {:?}: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap_or_else(|e| panic!("{args:?}: stdout: {e}"))
}

/// A path as a command argument (the tests' temporary paths are UTF-8).
pub fn path_arg(path: &Path) -> &str {
    path.to_str()
        .unwrap_or_else(|| panic!("{} is not UTF-8", path.display()))
}

/// A finished command's `output` says it exited 0; the failure names `what` (the command,
/// its arguments or its task) and shows its status and stderr.
pub fn assert_ok(output: &std::process::Output, what: &str) {
    assert!(
        output.status.success(),
        "{what}: {:?}: {}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
}

/// `helictl ARGS…`: its exit code (-1 if a signal ended it) and its stderr.
pub fn helictl_code<I, S>(args: I) -> (i32, String)
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    code_and_stderr(helictl_process().args(args))
}

/// Runs `command` to its end: its exit code (-1 if a signal ended it) and its stderr.
pub fn code_and_stderr(command: &mut std::process::Command) -> (i32, String) {
    let o = command
        .output()
        .unwrap_or_else(|e| panic!("{command:?}: {e}"));
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `helictl ARGS…`, which must exit with `code` (the failure names the arguments and shows
/// stderr); returns its stderr.
pub fn helictl_exits<I, S>(code: i32, args: I) -> String
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let args: Vec<OsString> = args.into_iter().map(|a| a.as_ref().to_owned()).collect();
    let (got, err) = helictl_code(&args);
    assert_eq!(got, code, "{args:?}: {err}");
    err
}

/// `text` (a command's stderr) names every one of `words`; the failure shows the first
/// word missing and the whole text.
pub fn assert_names_all(text: &str, words: &[&str]) {
    if let Some(w) = words.iter().find(|w| !text.contains(**w)) {
        panic!("`{w}` not named in: {text}");
    }
}

/// The arguments `run paper-sim --controller pd`, then `--set S` for each of `sets`.
pub fn pd_run<'a>(sets: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["run", "paper-sim", "--controller", "pd"];
    for s in sets {
        args.extend(["--set", s]);
    }
    args
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scheduler_variable_is_removed() {
        let c = helictl_process();
        let removed: Vec<String> = c
            .get_envs()
            .filter(|(_, v)| v.is_none())
            .map(|(k, _)| k.to_string_lossy().into_owned())
            .collect();
        for v in SCHEDULER_VARIABLES {
            assert!(removed.iter().any(|r| r == v), "{v} is not removed");
        }
    }
}
