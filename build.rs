//! Embeds every file under `tasks/` into the binary, so built-in tasks work from any directory.
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = rd.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("tasks");
    println!("cargo:rerun-if-changed=tasks");
    let mut files = Vec::new();
    walk(&root, &mut files);
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("embedded_tasks.rs");
    let mut f = fs::File::create(out).unwrap();
    writeln!(
        f,
        "/// Every file under tasks/, by path relative to tasks/ with '/' separators."
    )
    .unwrap();
    writeln!(f, "pub static EMBEDDED: &[(&str, &[u8])] = &[").unwrap();
    for p in files {
        println!("cargo:rerun-if-changed={}", p.display());
        let rel = p.strip_prefix(&root).unwrap();
        let key: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        writeln!(
            f,
            "    ({:?}, include_bytes!({:?})),",
            key.join("/"),
            p.display().to_string()
        )
        .unwrap();
    }
    writeln!(f, "];").unwrap();
}
