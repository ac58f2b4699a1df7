//! C controller plugins (`kind = "plugin"`, include/helictl_plugin.h) through the command
//! line: the example PD equals the built-in `pd` bit for bit on every trace column but the
//! diagnostics; the resolved scenario round-trips; `compare`, `sweep` and `--set` reach a
//! plugin's params; and every plugin error has its exit code and a message naming it. The
//! plugins are compiled with `cc` into a temporary folder.

use std::path::{Path, PathBuf};
use std::process::Output;

use helictl_testkit::{helictl, helictl_quiet_ok};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Compiles C `source` into `dir/lib{name}.so` with the example's flags.
fn cc(dir: &Path, name: &str, source: &str) -> PathBuf {
    let c = dir.join(format!("{name}.c"));
    std::fs::write(&c, source).unwrap();
    let lib = dir.join(format!("lib{name}.so"));
    let o = std::process::Command::new("cc")
        .args(["-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off"])
        .arg("-I")
        .arg(repo().join("include"))
        .arg("-I")
        .arg(repo().join("examples/plugin"))
        .arg("-o")
        .arg(&lib)
        .arg(&c)
        .arg("-lm")
        .output()
        .expect("the plugin tests need a C compiler `cc`");
    assert!(
        o.status.success(),
        "cc {name}.c: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    lib
}

fn example(name: &str) -> String {
    std::fs::read_to_string(repo().join("examples/plugin").join(name)).unwrap()
}

/// A scenario file in `dir` with `controllers` (TOML) and a 1 s paper-sim otherwise.
fn scenario(dir: &Path, file: &str, controllers: &str) -> PathBuf {
    let p = dir.join(file);
    std::fs::write(
        &p,
        format!("name = \"plugin-test\"\n[sim]\nduration = 1.0\n{controllers}"),
    )
    .unwrap();
    p
}

/// A temporary folder with the example PD plugin compiled in it and its scenario
/// [`MY_PD`] as `s.toml`.
fn my_pd_folder() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    cc(tmp.path(), "mypd", &example("mypd.c"));
    let s = scenario(tmp.path(), "s.toml", MY_PD);
    (tmp, s)
}

const MY_PD: &str = r#"
[[controller]]
kind = "plugin"
name = "my-pd"
library = "libmypd.so"
params = { kp = [36.0, 36.0], kd = [40.0, 40.0] }

[[controller]]
kind = "pd"
"#;

fn run(args: &[&str]) -> Output {
    helictl().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn trace_rows(dir: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(dir.join("trace.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn the_plugin_pd_equals_the_built_in_pd_bit_for_bit() {
    let (tmp, s) = my_pd_folder();
    let s = s.to_str().unwrap();
    for sensor in ["sensor.kind=\"ideal\"", "sensor.kind=\"encoder\""] {
        let out = |c: &str| tmp.path().join(format!("{c}-{}", sensor.len()));
        for c in ["my-pd", "pd"] {
            helictl_quiet_ok(&["run", s, "--controller", c, "--set", sensor], &out(c));
        }
        let (plugin, built_in) = (trace_rows(&out("my-pd")), trace_rows(&out("pd")));
        assert_eq!(plugin.len(), 1001, "{sensor}");
        assert_eq!(plugin[0], built_in[0], "the same columns");
        let diagnostics = plugin[0].len() - 14;
        for (k, (a, b)) in plugin.iter().zip(&built_in).enumerate().skip(1) {
            // the shortest text that reads back to the same f64: equal text, equal bits
            assert_eq!(a[..14], b[..14], "{sensor}: row {k}");
            assert!(
                a[14..].iter().all(|d| d == "NaN"),
                "{sensor}: row {k}: {a:?}"
            );
            assert_eq!(a.len(), 14 + diagnostics);
        }
        let summary = std::fs::read_to_string(out("my-pd").join("summary.json")).unwrap();
        assert!(
            summary.contains("\"kind\": \"plugin\"") || summary.contains("\"kind\":\"plugin\""),
            "{summary}"
        );
    }
}

#[test]
fn the_resolved_scenario_of_a_plugin_run_reruns_to_the_same_trace() {
    let (tmp, s) = my_pd_folder();
    let a = tmp.path().join("a");
    helictl_quiet_ok(&["run", s.to_str().unwrap(), "--controller", "my-pd"], &a);
    let resolved = std::fs::read_to_string(a.join("scenario.toml")).unwrap();
    assert!(resolved.contains("kind = \"plugin\""), "{resolved}");
    assert!(resolved.contains("libmypd.so"), "{resolved}");
    // from another folder: the library path is absolute in the resolved form
    let elsewhere = tempfile::tempdir().unwrap();
    std::fs::copy(a.join("scenario.toml"), elsewhere.path().join("again.toml")).unwrap();
    let b = tmp.path().join("b");
    let again = elsewhere.path().join("again.toml");
    helictl_quiet_ok(&["run", again.to_str().unwrap()], &b);
    assert_eq!(trace_rows(&a), trace_rows(&b));
}

#[test]
fn set_compare_and_sweep_reach_a_plugins_params() {
    let (tmp, s) = my_pd_folder();
    let s = s.to_str().unwrap();
    let out = |n: &str| tmp.path().join(n).to_str().unwrap().to_string();
    // --set controller.my-pd.params.kp changes the plugin's gains
    let soft_kp = "controller.my-pd.params.kp=[10.0, 10.0]";
    let run_my_pd = ["run", s, "--controller", "my-pd"];
    helictl_quiet_ok(
        &[&run_my_pd[..], &["--set", soft_kp]].concat(),
        Path::new(&out("soft")),
    );
    helictl_quiet_ok(&run_my_pd, Path::new(&out("stiff")));
    assert_ne!(
        trace_rows(Path::new(&out("soft"))),
        trace_rows(Path::new(&out("stiff")))
    );
    // compare: the plugin beside the built-in, one table
    let table = helictl_quiet_ok(&["compare", s], Path::new(&out("cmp")));
    assert!(table.contains("my-pd") && table.contains("pd"), "{table}");
    assert!(Path::new(&out("cmp")).join("my-pd/trace.csv").is_file());
    let json = std::fs::read_to_string(Path::new(&out("cmp")).join("compare.json")).unwrap();
    assert!(json.contains("\"my-pd\""), "{json}");
    // sweep: the plugin's params are sweep paths
    let sweep = tmp.path().join("w.toml");
    std::fs::write(
        &sweep,
        "scenario = \"s.toml\"\ncontrollers = [\"my-pd\"]\nset = [\"sim.duration=0.5\"]\n\
         [[grid]]\nkey = \"controller.my-pd.params.kp\"\nvalues = [[20.0, 20.0], [36.0, 36.0], [60.0, 60.0]]\n",
    )
    .unwrap();
    let o = run(&[
        "sweep",
        sweep.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        &out("sw"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(Path::new(&out("sw")).join("sweep.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(rows.iter().all(|r| r.contains(",ok,")), "{csv}");
}

/// A plugin that fails as its params say: `step` returns 7 from `fail_at`, writes NaN from
/// `nan_at`; `create` fails with `refuse`.
const FAULTY: &str = r#"
#include <math.h>
#include <stdlib.h>
#include "helictl_plugin.h"
#include "config.h"
typedef struct { double fail_at[2], nan_at[2]; } Faulty;
static void *create(const char *json, char *err, size_t len) {
    Faulty f;
    if (cfg_find(cfg_find(json, "params"), "refuse") != NULL) {
        snprintf(err, len, "params.refuse: this plugin was told to refuse");
        return NULL;
    }
    if (cfg_vec2(json, "fail_at", f.fail_at, err, len) || cfg_vec2(json, "nan_at", f.nan_at, err, len)) return NULL;
    Faulty *p = malloc(sizeof *p);
    *p = f;
    return p;
}
static int step(void *self, double t, const double y[4], const double r[6], double u[2]) {
    const Faulty *f = self;
    (void)y; (void)r;
    u[0] = t >= f->nan_at[0] ? NAN : 0.0;
    u[1] = 0.0;
    return t >= f->fail_at[0] ? 7 : 0;
}
static void destroy(void *self) { free(self); }
static const HelictlPluginV1 T = { HELICTL_PLUGIN_ABI, "faulty", create, step, NULL, destroy };
const HelictlPluginV1 *helictl_plugin_v1(void) { return &T; }
"#;

fn faulty_scenario(dir: &Path, library: &str, params: &str) -> PathBuf {
    scenario(
        dir,
        "f.toml",
        &format!(
            "[[controller]]\nkind = \"plugin\"\nname = \"bad\"\nlibrary = \"{library}\"\nparams = {{ {params} }}\n"
        ),
    )
}

/// `helictl run S -q --out OUT`, whatever its exit.
fn run_quiet(s: &Path, out: &Path) -> Output {
    run(&[
        "run",
        s.to_str().unwrap(),
        "-q",
        "--out",
        out.to_str().unwrap(),
    ])
}

/// `helictl run` of `s` that must exit 2 without writing; returns stderr.
fn rejected(s: &Path, out: &Path) -> String {
    let o = run_quiet(s, out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!out.exists(), "{} was written", out.display());
    stderr(&o)
}

#[test]
fn a_library_that_cannot_be_used_is_bad_input() {
    let (tmp, out) = helictl_testkit::temp_path("out");
    // missing file
    let e = rejected(&faulty_scenario(tmp.path(), "libnone.so", ""), &out);
    assert!(
        e.contains("controller.bad") && e.contains("libnone.so") && e.contains("no such file"),
        "{e}"
    );
    // missing symbol
    cc(
        tmp.path(),
        "nosym",
        "int helictl_plugin_v2(void) { return 0; }\n",
    );
    let e = rejected(&faulty_scenario(tmp.path(), "libnosym.so", ""), &out);
    assert!(
        e.contains("libnosym.so") && e.contains("does not export the symbol `helictl_plugin_v1`"),
        "{e}"
    );
    // wrong abi
    let wrong = FAULTY.replace("{ HELICTL_PLUGIN_ABI,", "{ 2,");
    cc(tmp.path(), "abi2", &wrong);
    let e = rejected(&faulty_scenario(tmp.path(), "libabi2.so", ""), &out);
    assert!(
        e.contains("libabi2.so") && e.contains("abi = 2") && e.contains("HELICTL_PLUGIN_ABI 1"),
        "{e}"
    );
    // failed create, its err text shown
    cc(tmp.path(), "faulty", FAULTY);
    let e = rejected(
        &faulty_scenario(tmp.path(), "libfaulty.so", "refuse = true"),
        &out,
    );
    assert!(
        e.contains("plugin `faulty`")
            && e.contains("create failed: params.refuse: this plugin was told to refuse"),
        "{e}"
    );
    let e = rejected(&faulty_scenario(tmp.path(), "libfaulty.so", ""), &out);
    assert!(
        e.contains("create failed: params.fail_at is missing"),
        "{e}"
    );
    // a non-finite param cannot reach JSON: named
    let e = rejected(
        &faulty_scenario(tmp.path(), "libfaulty.so", "fail_at = nan, nan_at = 9.0"),
        &out,
    );
    assert!(e.contains("controller.bad.params.fail_at"), "{e}");
}

#[test]
fn a_failing_step_or_a_nan_command_ends_the_run_as_a_failure() {
    let tmp = tempfile::tempdir().unwrap();
    cc(tmp.path(), "faulty", FAULTY);
    for (params, expected) in [
        ("fail_at = 0.5, nan_at = 9.0", "its step returned 7"),
        (
            "fail_at = 9.0, nan_at = 0.25",
            "non-finite command u[0] = NaN",
        ),
    ] {
        let s = faulty_scenario(tmp.path(), "libfaulty.so", params);
        let out = tmp.path().join(format!("o{}", params.len()));
        let o = run_quiet(&s, &out);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        let t = if expected.contains("7") {
            "t = 0.5 s"
        } else {
            "t = 0.25 s"
        };
        assert!(
            e.contains("`bad` (plugin faulty") && e.contains(expected) && e.contains(t),
            "{e}"
        );
        // the trace so far is kept, the summary says incomplete
        let rows = trace_rows(&out);
        let kept = if expected.contains("7") { 500 } else { 250 };
        assert_eq!(rows.len(), 1 + kept, "{params}");
        let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
        assert!(summary.contains("\"complete\": false"), "{summary}");
        assert!(summary.contains("\"reason\": \"controller\""), "{summary}");
    }
}

/// A plugin is tuned like a built-in (`--param params.kp[0]=…` reaches its params) and flies
/// like one: through the in-process lockstep rig a plugin PD's flight equals the built-in
/// PD's on every command column, and both complete.
#[test]
fn tune_and_fly_take_a_plugin_as_they_take_a_built_in() {
    let tmp = tempfile::tempdir().unwrap();
    cc(tmp.path(), "mypd", &example("mypd.c"));
    let s = scenario(tmp.path(), "s.toml", MY_PD);
    let s = s.to_str().unwrap();
    let tuned = tmp.path().join("tune");
    let tune = [
        "tune",
        s,
        "--controller",
        "my-pd",
        "--param",
        "params.kp[0]=10..80",
    ];
    let budget = [
        "--generations",
        "2",
        "--set",
        "sim.duration=0.3",
        "--jobs",
        "1",
    ];
    helictl_quiet_ok(&[&tune[..], &budget].concat(), &tuned);
    let best = std::fs::read_to_string(tuned.join("best.toml")).unwrap();
    assert!(
        best.contains("\"controller.my-pd.params.kp\" = ["),
        "{best}"
    );
    let fly = |c: &str| {
        let out = tmp.path().join(format!("fly-{c}"));
        let lockstep = ["--rig", "sim:lockstep", "--duration", "0.5"];
        helictl_quiet_ok(
            &[&["fly", s, "--controller", c][..], &lockstep].concat(),
            &out,
        );
        out
    };
    let (plugin, built_in) = (trace_rows(&fly("my-pd")), trace_rows(&fly("pd")));
    assert!(plugin.len() > 500, "{} rows", plugin.len());
    assert_eq!(plugin.len(), built_in.len());
    let h = &plugin[0];
    let cols: Vec<usize> = ["u1", "u2", "qu1", "qu2", "theta", "psi"]
        .iter()
        .map(|n| h.iter().position(|c| c == n).unwrap())
        .collect();
    for (k, (a, b)) in plugin.iter().zip(&built_in).enumerate().skip(1) {
        for &j in &cols {
            assert_eq!(a[j], b[j], "row {k}, column {}", h[j]);
        }
    }
}
