//! Guard: no function outside tests is longer than [`MAX_LINES`] lines.
//!
//! Scans every `crates/*/src/**/*.rs`, finds every `fn` item (free functions, methods, trait
//! methods with a default body, functions nested in other functions' bodies) and measures it
//! from the line of its `fn` keyword to the line of its closing brace (attributes and doc
//! comments are not counted). Items inside `#[cfg(test)]` modules (inline, or the files a
//! `#[cfg(test)] mod name;` loads) and `#[test]` functions are skipped, and so are the
//! bodies of `macro_rules!`, which are not parsed as items. Fails listing every function
//! over the limit with `file:line` and length.

use std::path::{Path, PathBuf};

use syn::visit::Visit;

/// The longest a function may be, in lines.
const MAX_LINES: usize = 100;

/// One function found too long.
struct Long {
    file: PathBuf,
    line: usize,
    name: String,
    lines: usize,
}

/// Walks one parsed file, recording every function over the limit.
struct Scanner<'a> {
    file: &'a Path,
    /// The file as found on disk (for the modules it loads).
    disk: &'a Path,
    /// The files and directories of the `#[cfg(test)] mod name;` modules it declares.
    test_paths: Vec<PathBuf>,
    /// The enclosing `impl` / `trait` type name, for readable reports.
    owner: Vec<String>,
    found: Vec<Long>,
}

/// Whether `attrs` holds `#[test]` or `#[cfg(test)]` (also `#[cfg(all(test, ...))]`).
fn is_test(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|a| {
        let path = a.path();
        if path.is_ident("test") {
            return true;
        }
        if !path.is_ident("cfg") {
            return false;
        }
        let mut test = false;
        let _ = a.parse_nested_meta(|meta| {
            if meta.path.is_ident("test") {
                test = true;
            } else if meta.path.is_ident("all") {
                meta.parse_nested_meta(|inner| {
                    if inner.path.is_ident("test") {
                        test = true;
                    }
                    Ok(())
                })?;
            }
            Ok(())
        });
        test
    })
}

impl Scanner<'_> {
    /// Measures one function from its `fn` keyword to its closing brace.
    fn check(&mut self, name: &syn::Ident, sig: &syn::Signature, block: &syn::Block) {
        let start = sig.fn_token.span.start().line;
        let end = block.brace_token.span.close().end().line;
        let lines = end + 1 - start;
        if lines > MAX_LINES {
            let name = match self.owner.last() {
                Some(owner) => format!("{owner}::{name}"),
                None => name.to_string(),
            };
            self.found.push(Long {
                file: self.file.to_path_buf(),
                line: start,
                name,
                lines,
            });
        }
    }
}

/// The last path segment of a type, e.g. `Foo` of `crate::a::Foo<T>`.
fn type_name(ty: &syn::Type) -> String {
    match ty {
        syn::Type::Path(p) => p
            .path
            .segments
            .last()
            .map_or_else(String::new, |s| s.ident.to_string()),
        _ => String::from("?"),
    }
}

impl<'ast> Visit<'ast> for Scanner<'_> {
    fn visit_item_mod(&mut self, m: &'ast syn::ItemMod) {
        if !is_test(&m.attrs) {
            syn::visit::visit_item_mod(self, m);
        } else if m.content.is_none() {
            self.test_paths.extend(module_paths(self.disk, m));
        }
    }

    fn visit_item_fn(&mut self, f: &'ast syn::ItemFn) {
        self.function(&f.attrs, &f.sig, Some(&f.block), |s| {
            syn::visit::visit_item_fn(s, f)
        });
    }

    fn visit_item_impl(&mut self, i: &'ast syn::ItemImpl) {
        self.owned(&i.attrs, type_name(&i.self_ty), |s| {
            syn::visit::visit_item_impl(s, i)
        });
    }

    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        self.function(&f.attrs, &f.sig, Some(&f.block), |s| {
            syn::visit::visit_impl_item_fn(s, f)
        });
    }

    fn visit_item_trait(&mut self, t: &'ast syn::ItemTrait) {
        self.owned(&t.attrs, t.ident.to_string(), |s| {
            syn::visit::visit_item_trait(s, t)
        });
    }

    fn visit_trait_item_fn(&mut self, f: &'ast syn::TraitItemFn) {
        self.function(&f.attrs, &f.sig, f.default.as_ref(), |s| {
            syn::visit::visit_trait_item_fn(s, f)
        });
    }
}

impl Scanner<'_> {
    /// A function that is not a test: checked if it has a body, then visited by `visit`
    /// without the enclosing owner (nested functions are reported on their own).
    fn function(
        &mut self,
        attrs: &[syn::Attribute],
        sig: &syn::Signature,
        block: Option<&syn::Block>,
        visit: impl FnOnce(&mut Self),
    ) {
        if is_test(attrs) {
            return;
        }
        if let Some(block) = block {
            self.check(&sig.ident, sig, block);
        }
        let owner = std::mem::take(&mut self.owner);
        visit(self);
        self.owner = owner;
    }

    /// An impl or trait that is not a test: visited by `visit` with `owner` the owner of its
    /// functions.
    fn owned(&mut self, attrs: &[syn::Attribute], owner: String, visit: impl FnOnce(&mut Self)) {
        if is_test(attrs) {
            return;
        }
        self.owner.push(owner);
        visit(self);
        self.owner.pop();
    }
}

/// Where the module `m`, declared without a body in `file`, may be loaded from: its
/// `#[path]`, else `name.rs` and the directory `name/` (its `mod.rs` and submodules) beside
/// `file` (a `mod.rs`, `lib.rs` or `main.rs`) or in the directory of `file`'s own module.
fn module_paths(file: &Path, m: &syn::ItemMod) -> Vec<PathBuf> {
    let parent = file.parent().unwrap_or(Path::new("."));
    for a in &m.attrs {
        if let syn::Meta::NameValue(nv) = &a.meta
            && nv.path.is_ident("path")
            && let syn::Expr::Lit(syn::ExprLit {
                lit: syn::Lit::Str(s),
                ..
            }) = &nv.value
        {
            return vec![parent.join(s.value())];
        }
    }
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let dir = if matches!(stem, "mod" | "lib" | "main") {
        parent.to_path_buf()
    } else {
        parent.join(stem)
    };
    let name = m.ident.to_string();
    vec![dir.join(format!("{name}.rs")), dir.join(name)]
}

/// Every `.rs` file under `dir`, recursively, sorted.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for path in paths {
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn no_function_outside_tests_is_longer_than_the_limit() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let crates = workspace.join("crates");
    let mut crate_dirs: Vec<PathBuf> = std::fs::read_dir(&crates)
        .expect("crates/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path().join("src")))
        .filter(|p| p.is_dir())
        .collect();
    crate_dirs.sort();
    let mut files = Vec::new();
    for dir in &crate_dirs {
        rust_files(dir, &mut files);
    }
    assert!(
        files.len() > 20,
        "found only {} source files under {}",
        files.len(),
        crates.display()
    );

    let mut parsed = Vec::new();
    for path in &files {
        let text = std::fs::read_to_string(path).expect("source file is readable");
        let file = syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        parsed.push((path, file));
    }
    let mut long = Vec::new();
    let mut test_paths = Vec::new();
    for (path, file) in &parsed {
        let rel = path.strip_prefix(&workspace).unwrap_or(path);
        let mut scanner = Scanner {
            file: rel,
            disk: path,
            test_paths: Vec::new(),
            owner: Vec::new(),
            found: Vec::new(),
        };
        scanner.visit_file(file);
        long.extend(scanner.found.into_iter().map(|l| (path, l)));
        test_paths.extend(scanner.test_paths);
    }
    // what a `#[cfg(test)] mod name;` loads is test code too
    long.retain(|(path, _)| !test_paths.iter().any(|t| path.starts_with(t)));
    let long: Vec<Long> = long.into_iter().map(|(_, l)| l).collect();
    assert!(
        !test_paths.is_empty(),
        "no `#[cfg(test)] mod name;` found: the scan of module files is broken"
    );

    let report: Vec<String> = long
        .iter()
        .map(|l| {
            format!(
                "{}:{}: `{}` is {} lines",
                l.file.display(),
                l.line,
                l.name,
                l.lines
            )
        })
        .collect();
    assert!(
        report.is_empty(),
        "{} function(s) longer than {MAX_LINES} lines (split them into named steps):\n{}",
        report.len(),
        report.join("\n")
    );
}
