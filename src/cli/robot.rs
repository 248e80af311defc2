//! `fitbench robot URDF`: load a URDF's serial chain and report its kinematics.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use fitbench::robot::{Geometry, RobotModel, guess_chain};
use serde::Serialize;

use super::print_json;
use crate::Exit;

#[derive(Serialize)]
struct JointOut {
    name: String,
    kind: &'static str,
    lower: Option<f64>,
    upper: Option<f64>,
    effort: f64,
    velocity: f64,
}

#[derive(Serialize)]
struct Meshes {
    loaded: usize,
    missing: Vec<String>,
}

#[derive(Serialize)]
struct RobotOut {
    name: String,
    file: String,
    base: String,
    tip: String,
    dof: usize,
    joints: Vec<JointOut>,
    tip_at_zero: [f64; 3],
    mass_kg: f64,
    collision_meshes: Meshes,
}

/// Parse `NAME=DIR` package mappings.
fn packages(specs: &[String]) -> Result<BTreeMap<String, PathBuf>, Exit> {
    let mut out = BTreeMap::new();
    for s in specs {
        let (name, dir) = s.split_once('=').ok_or_else(|| Exit::bad_input(format!("--package {s}: expected NAME=DIR, e.g. --package example-robot-data=../shared/data/example-robot-data")))?;
        if name.is_empty() || dir.is_empty() {
            return Err(Exit::bad_input(format!(
                "--package {s}: expected NAME=DIR with both parts non-empty"
            )));
        }
        out.insert(name.to_string(), PathBuf::from(dir));
    }
    Ok(out)
}

/// `fitbench robot URDF [--base LINK] [--tip LINK] [--package NAME=DIR]... [--json]`.
pub fn robot(
    urdf: &Path,
    base: Option<&str>,
    tip: Option<&str>,
    package: &[String],
    json: bool,
) -> Result<(), Exit> {
    let pk = packages(package)?;
    let xml = std::fs::read_to_string(urdf)
        .map_err(|e| Exit::bad_input(format!("{}: cannot read: {e}", urdf.display())))?;
    let (base, tip) = match (base, tip) {
        (Some(b), Some(t)) => (b.to_string(), t.to_string()),
        (b, t) => {
            let (gb, gt) = guess_chain(&xml).map_err(|e| {
                Exit::bad_input(format!(
                    "{}: {e}; name the chain with --base LINK --tip LINK",
                    urdf.display()
                ))
            })?;
            (
                b.map(str::to_string).unwrap_or(gb),
                t.map(str::to_string).unwrap_or(gt),
            )
        }
    };
    let (model, warnings) =
        RobotModel::from_urdf_file(urdf, &base, &tip, &pk).map_err(Exit::bad_input)?;
    let q0 = vec![0.0; model.dof()];
    let tip0 = model.tip_pose(&q0).translation.vector;
    let loaded = model
        .bodies
        .iter()
        .flat_map(|b| &b.collisions)
        .filter(|c| matches!(c.geometry, Geometry::Mesh(_)))
        .count();
    let finite = |v: f64| v.is_finite().then_some(v);
    let out = RobotOut {
        name: model.name.clone(),
        file: urdf.display().to_string(),
        base,
        tip,
        dof: model.dof(),
        joints: model
            .joints
            .iter()
            .map(|j| JointOut {
                name: j.name.clone(),
                kind: j.kind.name(),
                lower: finite(j.lower),
                upper: finite(j.upper),
                effort: j.effort,
                velocity: j.velocity,
            })
            .collect(),
        tip_at_zero: [tip0.x, tip0.y, tip0.z],
        mass_kg: model
            .bodies
            .iter()
            .skip(1)
            .filter_map(|b| b.inertial.map(|i| i.mass))
            .sum(),
        collision_meshes: Meshes {
            loaded,
            missing: warnings.iter().map(|w| w.to_string()).collect(),
        },
    };
    if json {
        return print_json(&out);
    }
    println!(
        "{} ({}): {} -> {}, {} DoF, moving mass {:.2} kg",
        out.name, out.file, out.base, out.tip, out.dof, out.mass_kg
    );
    println!(
        "  {:24} {:10} {:>9} {:>9} {:>9} {:>9}",
        "JOINT", "KIND", "LOWER", "UPPER", "EFFORT", "VELOCITY"
    );
    let lim = |v: Option<f64>| v.map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into());
    for j in &out.joints {
        println!(
            "  {:24} {:10} {:>9} {:>9} {:>9.1} {:>9.2}",
            j.name,
            j.kind,
            lim(j.lower),
            lim(j.upper),
            j.effort,
            j.velocity
        );
    }
    println!(
        "  tip at q = 0: [{:.4}, {:.4}, {:.4}] m",
        out.tip_at_zero[0], out.tip_at_zero[1], out.tip_at_zero[2]
    );
    println!(
        "  collision meshes: {} loaded, {} missing",
        out.collision_meshes.loaded,
        out.collision_meshes.missing.len()
    );
    for w in &out.collision_meshes.missing {
        eprintln!("warning: {w}");
    }
    Ok(())
}
