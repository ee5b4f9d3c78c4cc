//! The architecture's rules, checked from the sources and the dependency graph (see
//! ARCHITECTURE.md): the estimator links no networking, the coordinator links no estimator,
//! no module imports from its ancestors (the crate's root included), and no imports run in a
//! cycle.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

use common::repo;

/// The crates of the workspace: (folder of sources, root file).
const CRATES: &[(&str, &str)] = &[
    ("job/src", "lib.rs"),
    ("scene/src", "lib.rs"),
    ("render/src", "lib.rs"),
    ("worker/src", "lib.rs"),
    ("coordinator/src", "lib.rs"),
    ("proto/src", "lib.rs"),
    ("src", "main.rs"),
];

/// Every package in `package`'s normal (non-dev, non-build) dependency closure.
fn dependency_closure(package: &str) -> BTreeSet<String> {
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .current_dir(repo())
        .output()
        .expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn the_estimator_links_no_networking_and_the_coordinator_no_estimator() {
    for package in ["tessera-render", "tessera-job", "tessera-scene"] {
        let deps = dependency_closure(package);
        for forbidden in ["tokio", "tonic", "prost", "hyper"] {
            assert!(
                !deps.contains(forbidden),
                "{package} depends on {forbidden}"
            );
        }
    }
    let deps = dependency_closure("tessera-coordinator");
    for forbidden in ["obvhs", "tessera-render", "rayon"] {
        assert!(
            !deps.contains(forbidden),
            "tessera-coordinator depends on {forbidden}"
        );
    }
}

/// A module's path inside its crate (`[]` is the root).
type Module = Vec<String>;

/// Every source file of a crate by its module path, with its non-test code (everything before
/// `#[cfg(test)]`, comment lines dropped).
fn modules(dir: &Path, root: &str) -> BTreeMap<Module, String> {
    fn walk(dir: &Path, prefix: &[String], root: &str, out: &mut BTreeMap<Module, String>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if path.is_dir() {
                let mut p = prefix.to_vec();
                p.push(name);
                walk(&path, &p, root, out);
                continue;
            }
            let Some(stem) = name.strip_suffix(".rs") else {
                continue;
            };
            let module: Module = if (prefix.is_empty() && name == root) || stem == "mod" {
                prefix.to_vec()
            } else {
                let mut p = prefix.to_vec();
                p.push(stem.to_string());
                p
            };
            let text = std::fs::read_to_string(&path).unwrap();
            let code: String = text
                .split("#[cfg(test)]")
                .next()
                .unwrap()
                .lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .map(|l| format!("{l}\n"))
                .collect();
            out.insert(module, code);
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, &[], root, &mut out);
    out
}

/// The paths a file names after `crate::` or `super::`, resolved from module `at`, as
/// segment lists (braces expanded: `crate::a::{b, c::d}` names `a::b` and `a::c::d`).
fn referenced_paths(code: &str, at: &Module) -> Vec<Vec<String>> {
    fn path_items(s: &[u8], i: &mut usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
        let mut segs = prefix;
        loop {
            let start = *i;
            while *i < s.len() && (s[*i].is_ascii_alphanumeric() || s[*i] == b'_') {
                *i += 1;
            }
            if *i > start {
                segs.push(String::from_utf8_lossy(&s[start..*i]).into_owned());
            }
            if s[*i..].starts_with(b"::") {
                *i += 2;
                if s.get(*i) == Some(&b'{') {
                    *i += 1;
                    loop {
                        while *i < s.len() && (s[*i] == b' ' || s[*i] == b'\n' || s[*i] == b',') {
                            *i += 1;
                        }
                        if *i >= s.len() || s[*i] == b'}' {
                            *i += 1;
                            return;
                        }
                        path_items(s, i, segs.clone(), out);
                    }
                }
                continue;
            }
            out.push(segs);
            return;
        }
    }
    let s = code.as_bytes();
    let mut out = Vec::new();
    for (key, base) in [
        ("crate::", Vec::new()),
        ("super::", {
            // `super` of module `a::b` (file `a/b.rs` or `a/b/mod.rs`) is `a`.
            let mut b = at.clone();
            b.pop();
            b
        }),
    ] {
        let mut from = 0;
        while let Some(pos) = code[from..].find(key) {
            let begin = from + pos;
            from = begin + key.len();
            let preceded =
                begin > 0 && (s[begin - 1].is_ascii_alphanumeric() || s[begin - 1] == b'_');
            if preceded {
                continue;
            }
            let mut i = from;
            let mut found = Vec::new();
            if s.get(i) == Some(&b'{') {
                i += 1;
                loop {
                    while i < s.len() && (s[i] == b' ' || s[i] == b'\n' || s[i] == b',') {
                        i += 1;
                    }
                    if i >= s.len() || s[i] == b'}' {
                        break;
                    }
                    path_items(s, &mut i, base.clone(), &mut found);
                }
            } else {
                path_items(s, &mut i, base.clone(), &mut found);
            }
            out.extend(found);
        }
    }
    out
}

/// The module a path lands in: its longest prefix that is a module of the crate.
fn target(path: &[String], modules: &BTreeMap<Module, String>) -> Module {
    (0..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|p| modules.contains_key(p))
        .unwrap_or_default()
}

#[test]
fn no_module_imports_from_its_ancestors_and_no_imports_form_a_cycle() {
    let mut problems = Vec::new();
    for (dir, root) in CRATES {
        let modules = modules(&repo().join(dir), root);
        let mut edges: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
        for (m, code) in &modules {
            // A module depends on the modules it declares…
            for child in modules.keys() {
                if child.len() == m.len() + 1 && child.starts_with(m) {
                    edges.entry(m.clone()).or_default().insert(child.clone());
                }
            }
            // …and on those it names.
            for path in referenced_paths(code, m) {
                let t = target(&path, &modules);
                if t == *m {
                    continue;
                }
                if m.starts_with(&t) {
                    let problem = format!(
                        "{dir}: module `{}` imports from its ancestor `{}` (`{}`)",
                        m.join("::"),
                        if t.is_empty() {
                            "crate root".to_string()
                        } else {
                            t.join("::")
                        },
                        path.join("::")
                    );
                    if !problems.contains(&problem) {
                        problems.push(problem);
                    }
                    continue;
                }
                edges.entry(m.clone()).or_default().insert(t);
            }
        }
        // Depth-first search for a cycle.
        fn visit(
            m: &Module,
            edges: &BTreeMap<Module, BTreeSet<Module>>,
            state: &mut BTreeMap<Module, u8>,
            stack: &mut Vec<Module>,
            found: &mut Option<Vec<Module>>,
        ) {
            if found.is_some() {
                return;
            }
            match state.get(m) {
                Some(2) => return,
                Some(1) => {
                    let from = stack.iter().position(|s| s == m).unwrap();
                    *found = Some(stack[from..].to_vec());
                    return;
                }
                _ => {}
            }
            state.insert(m.clone(), 1);
            stack.push(m.clone());
            for n in edges.get(m).into_iter().flatten() {
                visit(n, edges, state, stack, found);
            }
            stack.pop();
            state.insert(m.clone(), 2);
        }
        let mut state = BTreeMap::new();
        let mut found = None;
        for m in modules.keys() {
            visit(m, &edges, &mut state, &mut Vec::new(), &mut found);
        }
        if let Some(cycle) = found {
            let names: Vec<String> = cycle
                .iter()
                .map(|m| {
                    if m.is_empty() {
                        "crate".into()
                    } else {
                        m.join("::")
                    }
                })
                .collect();
            problems.push(format!("{dir}: an import cycle: {}", names.join(" → ")));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
