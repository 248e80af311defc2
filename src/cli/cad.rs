//! `fitbench cad FILE`: import a mesh, check it, and build its collision geometry.

use std::path::Path;
use std::time::Instant;

use fitbench::cad;
use fitbench::task::{CollisionKind, LengthUnit};
use serde::Serialize;

use super::print_json;
use crate::Exit;

#[derive(Serialize)]
struct CadOut {
    file: String,
    unit: &'static str,
    collision: &'static str,
    triangles: usize,
    bbox_mm: [f64; 3],
    watertight: bool,
    volume_mm3: Option<f64>,
    groups: usize,
    pieces: usize,
    warnings: Vec<String>,
    import_ms: f64,
    collision_ms: f64,
}

/// `fitbench cad FILE [--unit U] [--collision KIND] [--resolution N] [--json]`.
pub fn cad(
    file: &Path,
    unit: &str,
    collision: &str,
    resolution: u32,
    json: bool,
) -> Result<(), Exit> {
    let unit = LengthUnit::parse(unit).ok_or_else(|| {
        Exit::bad_input(format!("--unit {unit}: unknown unit; use mm, cm, m or in"))
    })?;
    let kind = CollisionKind::parse(collision).ok_or_else(|| Exit::bad_input(format!("--collision {collision}: unknown approximation; use convex_hull, convex_pieces, decompose or trimesh")))?;
    let t0 = Instant::now();
    let (mesh, warnings) = cad::load_mesh_file(file, unit).map_err(Exit::bad_input)?;
    let import_ms = t0.elapsed().as_secs_f64() * 1e3;
    let report = cad::mesh_report(&mesh);
    let t1 = Instant::now();
    let geometry = cad::part_geometry(mesh, kind, resolution)
        .map_err(|e| Exit::bad_input(format!("{}: {e}", file.display())))?;
    let collision_ms = t1.elapsed().as_secs_f64() * 1e3;
    let out = CadOut {
        file: file.display().to_string(),
        unit: unit.name(),
        collision: kind.name(),
        triangles: report.triangles,
        bbox_mm: report.bbox_mm,
        watertight: report.watertight,
        volume_mm3: report.volume_mm3,
        groups: report.groups.len(),
        pieces: geometry.piece_count(),
        warnings: warnings.iter().map(|w| w.to_string()).collect(),
        import_ms,
        collision_ms,
    };
    if json {
        return print_json(&out);
    }
    println!(
        "{}  ({}, {} triangles, {} group{})",
        out.file,
        out.unit,
        out.triangles,
        out.groups,
        if out.groups == 1 { "" } else { "s" }
    );
    println!(
        "  size        {:.2} x {:.2} x {:.2} mm",
        out.bbox_mm[0], out.bbox_mm[1], out.bbox_mm[2]
    );
    println!(
        "  watertight  {}",
        if out.watertight {
            "yes"
        } else {
            "no (open surface)"
        }
    );
    match out.volume_mm3 {
        Some(v) => println!("  volume      {v:.1} mm^3"),
        None => println!("  volume      - (not closed)"),
    }
    println!(
        "  collision   {} -> {} piece{}  ({:.1} ms; import {:.1} ms)",
        out.collision,
        out.pieces,
        if out.pieces == 1 { "" } else { "s" },
        out.collision_ms,
        out.import_ms
    );
    for w in &out.warnings {
        println!("  warning: {w}");
    }
    Ok(())
}
