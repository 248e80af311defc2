//! `tasks`, `show`, `robot`, `cad`, `new-task`.

use std::path::{Path, PathBuf};

use fitbench::task::{BUILTIN_TASKS, LoadedTask};
use serde::Serialize;

use super::print_json;
use crate::Exit;

#[derive(Serialize)]
struct TaskEntry {
    name: String,
    description: String,
    path: String,
}

/// Task files `tasks/*/task.toml` under `dir`.
fn local_tasks(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir.join("tasks")) {
        for e in rd.flatten() {
            let p = e.path().join("task.toml");
            if p.is_file() {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// `fitbench tasks [--json]`.
pub fn tasks(json: bool) -> Result<(), Exit> {
    let mut entries = Vec::new();
    for name in BUILTIN_TASKS {
        let t = LoadedTask::load_builtin(name).map_err(Exit::bad_input)?;
        entries.push(TaskEntry {
            name: t.spec.name.clone(),
            description: t.spec.description.clone(),
            path: format!("(built in) tasks/{name}/task.toml"),
        });
    }
    let mut problems = Vec::new();
    for p in local_tasks(Path::new(".")) {
        match LoadedTask::from_file(&p) {
            Ok(t) => entries.push(TaskEntry {
                name: t.spec.name.clone(),
                description: t.spec.description.clone(),
                path: p.display().to_string(),
            }),
            Err(e) => problems.push(e.to_string()),
        }
    }
    if json {
        #[derive(Serialize)]
        struct Out {
            tasks: Vec<TaskEntry>,
        }
        print_json(&Out { tasks: entries })?;
    } else {
        let w = entries
            .iter()
            .map(|e| e.name.len())
            .max()
            .unwrap_or(4)
            .max(4);
        println!("{:w$}  DESCRIPTION", "TASK");
        for e in &entries {
            println!("{:w$}  {}", e.name, e.description);
            println!("{:w$}    {}", "", e.path);
        }
    }
    for p in problems {
        eprintln!("warning: skipped a local task: {p}");
    }
    Ok(())
}
