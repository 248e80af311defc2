//! The pipeline's order, read from the source: each stage of the library uses only the stages
//! before it and those of its own level, so a lower stage never imports a higher one.

use std::path::{Path, PathBuf};

/// The library's modules by level, lowest first. A module may use any module of its own
/// level or a lower one. The controller and the simulation share a level: the simulation
/// drives a `control::Policy`, and a controller is laid out on the simulation's state.
const LEVELS: &[&[&str]] = &[
    &["seed", "task"],
    &["cad", "robot"],
    &["scene"],
    &["plan"],
    &["control", "sim"],
    &["gps", "nn"],
    &["experiment"],
    &["workbench"],
    &["session"],
    &["tui"],
];

fn level(module: &str) -> Option<usize> {
    LEVELS.iter().position(|l| l.contains(&module))
}

/// Every `.rs` file below `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The library modules `text` names as `crate::NAME`, outside comments.
fn uses(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(at) = rest.find("crate::") {
            let name: String = rest[at + 7..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            out.push((i + 1, name));
            rest = &rest[at + 7..];
        }
    }
    out
}

#[test]
fn no_stage_uses_a_later_one() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut bad = Vec::new();
    let mut checked = 0;
    for modules in LEVELS {
        for &m in *modules {
            let mut files = Vec::new();
            let dir = src.join(m);
            if dir.is_dir() {
                sources(&dir, &mut files);
            } else {
                files.push(src.join(format!("{m}.rs")));
            }
            for f in files {
                let text = std::fs::read_to_string(&f).unwrap();
                for (line, used) in uses(&text) {
                    checked += 1;
                    match level(&used) {
                        Some(l) if l > level(m).unwrap() => bad.push(format!(
                            "{}:{line}: {m} uses {used}, a later stage",
                            f.strip_prefix(&src).unwrap().display()
                        )),
                        _ => {}
                    }
                }
            }
        }
    }
    assert!(
        checked > 100,
        "only {checked} uses found: is the source there?"
    );
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // Every module of the library is in a level.
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    for line in lib.lines() {
        if let Some(m) = line.strip_prefix("pub mod ") {
            let m = m.trim_end_matches(';');
            assert!(level(m).is_some(), "module {m} has no level in LEVELS");
        }
    }
}

#[test]
fn the_stage_check_sees_a_use_and_skips_comments() {
    let text = "use crate::sim::Cell;\n/// see [`crate::tui`]\nlet x = crate::gps::f(); // crate::workbench\n";
    let got: Vec<String> = uses(text).into_iter().map(|(_, m)| m).collect();
    assert_eq!(got, ["sim", "gps"]);
    assert!(level("tui").unwrap() > level("sim").unwrap());
}
