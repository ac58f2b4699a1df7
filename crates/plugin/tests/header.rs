//! `include/helictl_plugin.h` is the ABI [`HelictlPluginV1`] implements: a C program built
//! from the header prints `HELICTL_PLUGIN_ABI`, the struct's size and every field's offset,
//! and they must be this crate's. A header that drifts from the loader fails here.

use std::mem::{offset_of, size_of};
use std::path::Path;

use helictl_plugin::{HELICTL_PLUGIN_ABI, HelictlPluginV1};

#[test]
fn the_header_matches_the_loaders_table() {
    let tmp = tempfile::tempdir().unwrap();
    let include = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../include");
    let src = tmp.path().join("layout.c");
    std::fs::write(
        &src,
        r#"#include <stddef.h>
#include <stdio.h>
#include "helictl_plugin.h"
const HelictlPluginV1 *(*entry)(void) = helictl_plugin_v1; /* the declared signature */
const HelictlPluginV1 *helictl_plugin_v1(void) { return NULL; }
int main(void) {
    printf("%d %zu %zu %zu %zu %zu %zu %zu\n", HELICTL_PLUGIN_ABI, sizeof(HelictlPluginV1),
           offsetof(HelictlPluginV1, abi), offsetof(HelictlPluginV1, name),
           offsetof(HelictlPluginV1, create), offsetof(HelictlPluginV1, step),
           offsetof(HelictlPluginV1, reset), offsetof(HelictlPluginV1, destroy));
    return 0;
}
"#,
    )
    .unwrap();
    let exe = tmp.path().join("layout");
    let o = std::process::Command::new("cc")
        .args(["-std=c99", "-Wall", "-Werror", "-I"])
        .arg(&include)
        .arg("-o")
        .arg(&exe)
        .arg(&src)
        .output()
        .expect("this test needs a C compiler `cc`");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed = std::process::Command::new(&exe).output().unwrap();
    let printed = String::from_utf8(printed.stdout).unwrap();
    let expected = format!(
        "{} {} {} {} {} {} {} {}\n",
        HELICTL_PLUGIN_ABI,
        size_of::<HelictlPluginV1>(),
        offset_of!(HelictlPluginV1, abi),
        offset_of!(HelictlPluginV1, name),
        offset_of!(HelictlPluginV1, create),
        offset_of!(HelictlPluginV1, step),
        offset_of!(HelictlPluginV1, reset),
        offset_of!(HelictlPluginV1, destroy),
    );
    assert_eq!(
        printed, expected,
        "include/helictl_plugin.h and HelictlPluginV1 differ"
    );
}
