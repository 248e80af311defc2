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

#[derive(Serialize)]
struct PartOut {
    name: String,
    role: &'static str,
    file: String,
    unit: &'static str,
    collision: &'static str,
    triangles: usize,
    pieces: usize,
    bbox_mm: [f64; 3],
    watertight: bool,
    volume_mm3: Option<f64>,
    /// Solid and bore stretches along the assembly axis, measured on the collision geometry.
    profile: Vec<fitbench::cad::AxialSegment>,
    warnings: Vec<String>,
}

#[derive(Serialize)]
struct RobotBrief {
    name: String,
    file: String,
    base: String,
    tip: String,
    dof: usize,
}

#[derive(Serialize)]
struct PoseCheck {
    name: String,
    description: String,
    ik_ok: bool,
    /// The IK error when it failed (what limits it).
    ik_error: Option<String>,
    /// Some arm configuration that reaches the pose is free of collisions (arm, hand and part
    /// against the fixed part, the table and the arm itself; resting contact allowed).
    collision_free: bool,
    /// What collides in the nearest configuration when none is free.
    colliding: Vec<(String, String)>,
    q: Option<Vec<f64>>,
}

#[derive(Serialize)]
struct ShowOut {
    name: String,
    description: String,
    source: String,
    content_hash: String,
    /// The designed clearance the task file declares (mm).
    clearance_mm: Option<f64>,
    /// The diametral clearance measured on the collision geometry at the goal (mm): the
    /// narrowest over directions across the axis; `null` when the part is not held across it.
    clearance_measured_mm: Option<f64>,
    /// The widest over the same directions (mm).
    clearance_widest_mm: Option<f64>,
    /// How far off the axis the part can meet the entry and still start in (mm): the
    /// clearance per side, plus the chamfers' widths; `null` when it cannot pass on the axis.
    capture_mm: Option<f64>,
    success_mm: f64,
    horizon: fitbench::task::HorizonSpec,
    parts: Vec<PartOut>,
    robot: RobotBrief,
    starts: Vec<PoseCheck>,
    goal: PoseCheck,
}

fn part_out(
    role: &'static str,
    geometry: &fitbench::cad::PartGeometry,
    info: &fitbench::scene::PartInfo,
    spec: &fitbench::task::MeshSpec,
    profile: Vec<fitbench::cad::AxialSegment>,
) -> PartOut {
    PartOut {
        name: info.name.clone(),
        role,
        file: info.file.clone(),
        unit: spec.unit.name(),
        collision: spec.collision.name(),
        triangles: info.report.triangles,
        pieces: geometry.piece_count(),
        bbox_mm: info.report.bbox_mm,
        watertight: info.report.watertight,
        volume_mm3: info.report.volume_mm3,
        profile,
        warnings: info.warnings.iter().map(|w| w.to_string()).collect(),
    }
}

/// `fitbench show TASK [--json]`.
pub fn show(task: &str, json: bool) -> Result<(), Exit> {
    let t = LoadedTask::load(task).map_err(Exit::bad_input)?;
    let out = inspect(&t)?;
    if json {
        print_json(&out)?;
    } else {
        print_show(&out);
    }
    check_reachable(&t, &out)
}

/// Fail (exit 2) unless every start and the goal can be reached.
fn check_reachable(t: &LoadedTask, out: &ShowOut) -> Result<(), Exit> {
    let ok = out.goal.ik_ok && out.starts.iter().all(|c| c.ik_ok);
    if !ok {
        let bad: Vec<String> = out
            .starts
            .iter()
            .chain(std::iter::once(&out.goal))
            .filter(|c| !c.ik_ok)
            .map(|c| format!("{}: {}", c.name, c.ik_error.clone().unwrap_or_default()))
            .collect();
        return Err(Exit::bad_input(format!(
            "{}: not every start and the goal can be reached; {}. Move the start (starts.NAME.pose) or the fixed part (fixed.pose) into the arm's workspace",
            t.display(),
            bad.join("; ")
        )));
    }
    Ok(())
}

/// Load a task's models and check its starts and goal.
fn inspect(t: &LoadedTask) -> Result<ShowOut, Exit> {
    use fitbench::robot::IkOptions;
    use fitbench::seed::{Purpose, SeedTree};
    use nalgebra::{Unit, Vector3};

    let assets = fitbench::scene::load_assets(t).map_err(Exit::bad_input)?;
    let s = &t.spec;
    let goal_rel = s.goal.pose.to_isometry();
    let axis = Unit::new_normalize(Vector3::from(s.goal.axis));
    let [fixed_profile, grasped_profile] = assets.axial_profiles(&s.goal);
    let [fixed_out, grasped_out] = [
        (
            "fixed",
            &assets.fixed,
            &assets.fixed_info,
            s.fixed.mesh_spec(),
            fixed_profile,
        ),
        (
            "grasped",
            &assets.grasped,
            &assets.grasped_info,
            s.grasped.mesh_spec(),
            grasped_profile,
        ),
    ]
    .map(|(role, geometry, info, mesh, profile)| part_out(role, geometry, info, &mesh, profile));
    let measured = fitbench::cad::PartPair::from_geometry(
        &assets.grasped,
        &assets.fixed,
        fitbench::scene::WorldConfig::default().touch_tolerance,
    )
    .ok()
    .and_then(|pair| fitbench::cad::fit_clearance(&pair, &goal_rel, &axis, s.goal.depth));
    let capture = assets.capture_radius(&s.goal);
    let robot = &assets.robot;
    let grasp = s.grasped.grasp.to_isometry();
    let tree = SeedTree::new(0);
    let nominal = fitbench::scene::TrialGeometry::nominal(s);
    let plan_cfg = fitbench::plan::PlanConfig::from_task(t).map_err(Exit::bad_input)?;
    let world = assets
        .world(
            s,
            &nominal.fixed_est,
            &nominal.grasp_nominal,
            &plan_cfg.world,
        )
        .map_err(Exit::bad_input)?;
    let mut scratch = world.scratch();
    let mut check =
        |name: &str, description: &str, part_world: nalgebra::Isometry3<f64>, k: u64| {
            let mut rng = tree.rng(Purpose::Ik, &[k]);
            let target = part_world * grasp.inverse();
            let base = PoseCheck {
                name: name.into(),
                description: description.into(),
                ik_ok: false,
                ik_error: None,
                collision_free: false,
                colliding: Vec::new(),
                q: None,
            };
            match robot.ik_all(&target, &IkOptions::default(), &mut rng, None) {
                Ok(sols) if !sols.is_empty() => {
                    let free = sols.iter().find(|sol| world.is_free(&sol.q, &mut scratch));
                    match free {
                        Some(sol) => PoseCheck {
                            ik_ok: true,
                            collision_free: true,
                            q: Some(sol.q.clone()),
                            ..base
                        },
                        None => PoseCheck {
                            ik_ok: true,
                            colliding: world.colliding_pairs(&sols[0].q, &mut scratch),
                            q: Some(sols[0].q.clone()),
                            ..base
                        },
                    }
                }
                Ok(_) => PoseCheck {
                    ik_error: Some("no solution".into()),
                    ..base
                },
                Err(e) => PoseCheck {
                    ik_error: Some(e.to_string()),
                    ..base
                },
            }
        };
    let starts: Vec<PoseCheck> = s
        .starts
        .iter()
        .enumerate()
        .map(|(i, (n, st))| check(n, &st.description, st.pose.to_isometry(), i as u64 + 1))
        .collect();
    let goal = check(
        "goal",
        "the grasped part assembled",
        s.goal_in_world(&s.fixed.pose.to_isometry()),
        0,
    );
    let out = ShowOut {
        name: s.name.clone(),
        description: s.description.clone(),
        source: t.display(),
        content_hash: t.content_hash().map_err(Exit::bad_input)?,
        clearance_mm: s.clearance_mm,
        clearance_measured_mm: measured.map(|c| c.diametral_mm),
        clearance_widest_mm: measured.map(|c| c.widest_mm),
        capture_mm: capture.map(|c| c * 1e3),
        success_mm: s.success_mm,
        horizon: s.horizon.clone(),
        parts: vec![fixed_out, grasped_out],
        robot: RobotBrief {
            name: robot.name.clone(),
            file: t.file_display(&s.robot.urdf),
            base: s.robot.base_link.clone(),
            tip: s.robot.tip_link.clone(),
            dof: robot.dof(),
        },
        starts,
        goal,
    };
    Ok(out)
}

/// The readable form of `show`.
fn print_show(out: &ShowOut) {
    {
        println!("{}: {}", out.name, out.description);
        println!("  from {}  (content {})", out.source, out.content_hash);
        if let Some(c) = out.clearance_mm {
            println!(
                "  clearance {c} mm (diametral, declared); success within {} mm at t = T",
                out.success_mm
            );
        }
        match (out.clearance_measured_mm, out.clearance_widest_mm) {
            (Some(c), Some(w)) => println!(
                "  clearance measured on the collision geometry at the goal: {c:.3} mm diametral across the axis ({w:.3} mm at the widest)"
            ),
            _ => println!(
                "  clearance measured on the collision geometry at the goal: none (the grasped part is not held across the axis)"
            ),
        }
        match out.capture_mm {
            Some(c) => println!(
                "  capture radius at the entry: {c:.3} mm (the part starts in when it meets the entry this close to the axis)"
            ),
            None => println!(
                "  capture radius at the entry: none (the part does not pass the entry on the axis)"
            ),
        }
        println!(
            "  horizon T = {} + {} steps of {} s (physics {} s)",
            out.horizon.t_traj, out.horizon.t_final, out.horizon.dt, out.horizon.physics_dt
        );
        println!(
            "  robot {} ({}), {} -> {}, {} DoF",
            out.robot.name, out.robot.file, out.robot.base, out.robot.tip, out.robot.dof
        );
        for p in &out.parts {
            println!(
                "  {} part `{}`: {} ({}), {} triangles, {} piece{} ({}), {:.2} x {:.2} x {:.2} mm{}",
                p.role,
                p.name,
                p.file,
                p.unit,
                p.triangles,
                p.pieces,
                if p.pieces == 1 { "" } else { "s" },
                p.collision,
                p.bbox_mm[0],
                p.bbox_mm[1],
                p.bbox_mm[2],
                if p.watertight { "" } else { ", OPEN surface" }
            );
            for seg in p.profile.iter().filter(|s| s.length_mm() >= 2.0) {
                let what = match seg.kind {
                    fitbench::cad::AxialKind::Solid => "solid",
                    fitbench::cad::AxialKind::Bore => "bore ",
                };
                println!(
                    "      {what} diameter {:7.3} mm over {:6.2} mm ({:.1} to {:.1} along the axis)",
                    seg.diameter_mm,
                    seg.length_mm(),
                    seg.from_mm,
                    seg.to_mm
                );
            }
            for w in &p.warnings {
                println!("      warning: {w}");
            }
        }
        for c in out.starts.iter().chain(std::iter::once(&out.goal)) {
            let status = if c.ik_ok && c.collision_free {
                "reachable, collision-free".to_string()
            } else if c.ik_ok {
                let pairs: Vec<String> = c
                    .colliding
                    .iter()
                    .map(|(a, b)| format!("{a} with {b}"))
                    .collect();
                format!("reachable but IN COLLISION: {}", pairs.join(", "))
            } else {
                format!("NOT reachable: {}", c.ik_error.clone().unwrap_or_default())
            };
            println!("  {:5} {:26} {}", c.name, status, c.description);
        }
    }
}

/// `fitbench new-task DIR --fixed FILE --grasped FILE [--unit U] [--robot URDF] [--force]`.
pub fn new_task(
    dir: &Path,
    fixed: &Path,
    grasped: &Path,
    unit: &str,
    robot: Option<&Path>,
    force: bool,
) -> Result<(), Exit> {
    use fitbench::scene::{DraftInput, draft_task};
    use fitbench::task::LengthUnit;

    let unit = LengthUnit::parse(unit).ok_or_else(|| {
        Exit::bad_input(format!("--unit {unit}: unknown unit; use mm, cm, m or in"))
    })?;
    for (flag, p) in [("--fixed", fixed), ("--grasped", grasped)] {
        if !p.is_file() {
            return Err(Exit::bad_input(format!(
                "{flag} {}: no such file",
                p.display()
            )));
        }
    }
    let file = dir.join("task.toml");
    refuse_overwrite(&file, force)?;
    std::fs::create_dir_all(dir)
        .map_err(|e| Exit::bad_input(format!("{}: cannot create: {e}", dir.display())))?;
    let draft = draft_task(&DraftInput {
        dir: dir.to_path_buf(),
        fixed: fixed.to_path_buf(),
        grasped: grasped.to_path_buf(),
        unit,
        robot: robot.map(Path::to_path_buf),
        fixed_xy: [0.6, -0.15],
    })
    .map_err(Exit::bad_input)?;
    for (rel, bytes) in &draft.files {
        let p = dir.join(rel);
        std::fs::write(&p, bytes)
            .map_err(|e| Exit::bad_input(format!("{}: cannot write: {e}", p.display())))?;
    }
    std::fs::write(&file, &draft.task_toml)
        .map_err(|e| Exit::bad_input(format!("{}: cannot write: {e}", file.display())))?;
    println!("wrote {}", file.display());
    for n in &draft.notes {
        println!("  {n}");
    }
    let t = LoadedTask::from_file(&file).map_err(|e| {
        Exit::bad_input(format!(
            "the drafted task does not load (a bug in new-task; please report it): {e}"
        ))
    })?;
    let out = inspect(&t)?;
    print_show(&out);
    if let Err(e) = check_reachable(&t, &out) {
        return Err(Exit::bad_input(format!(
            "{}\nedit {} (starts.NAME.pose, fixed.pose or grasped.grasp) and check again with `fitbench show {}`",
            e.message,
            file.display(),
            file.display()
        )));
    }
    Ok(())
}

/// Exit 2 when `file` exists and `--force` was not given.
fn refuse_overwrite(file: &Path, force: bool) -> Result<(), Exit> {
    if file.exists() && !force {
        return Err(Exit::bad_input(format!(
            "{}: already exists; pass --force to replace it",
            file.display()
        )));
    }
    Ok(())
}

/// The family dimensions given on the command line (mm, deg); `None` keeps the member's or the
/// default.
pub struct FamilyFlags {
    /// `--width-mm`.
    pub width_mm: Option<f64>,
    /// `--thickness-mm`.
    pub thickness_mm: Option<f64>,
    /// `--clearance-mm`.
    pub clearance_mm: Option<f64>,
    /// `--depth-mm`.
    pub depth_mm: Option<f64>,
    /// `--chamfer-mm`.
    pub chamfer_mm: Option<f64>,
    /// `--peg-length-mm`.
    pub peg_length_mm: Option<f64>,
    /// `--tilt-deg`.
    pub tilt_deg: Option<f64>,
}

/// `fitbench new-task DIR --family NAME [--width-mm W ...]`: generate the member's two meshes
/// into DIR (fixed.obj, grasped.obj, mm) and draft the task from them as from any CAD.
pub fn new_family_task(
    dir: &Path,
    name: &str,
    flags: &FamilyFlags,
    robot: Option<&Path>,
    force: bool,
) -> Result<(), Exit> {
    use fitbench::cad::family::{FAMILY_SAMPLE, FamilySpec, Profile, family_member};
    use fitbench::cad::generate::to_obj;

    if name == "list" {
        println!("the family sample (fitbench new-task DIR --family NAME):");
        for m in &FAMILY_SAMPLE {
            let size = match m.profile {
                Profile::Flat => format!("{} x {}", m.width_mm, m.thickness_mm),
                _ => format!("{}", m.width_mm),
            };
            println!(
                "  {:32} {} peg {size} mm, {} mm long; clearance {} mm; hole {} mm deep; chamfer {} mm; tilt {} deg",
                m.name(),
                m.profile.name(),
                m.peg_length_mm,
                m.clearance_mm,
                m.depth_mm,
                m.chamfer_mm,
                m.tilt_deg
            );
        }
        println!(
            "or a profile ({}) with --width-mm, --thickness-mm, --clearance-mm, --depth-mm, --chamfer-mm, --peg-length-mm, --tilt-deg",
            Profile::ALL.map(Profile::name).join(", ")
        );
        return Ok(());
    }
    let mut spec = match Profile::parse(name) {
        Some(profile) => FamilySpec {
            profile,
            width_mm: 20.0,
            thickness_mm: 8.0,
            clearance_mm: 0.5,
            depth_mm: 30.0,
            chamfer_mm: 0.0,
            peg_length_mm: f64::NAN,
            tilt_deg: 0.0,
        },
        None => family_member(name).map_err(|e| {
            Exit::bad_input(format!(
                "--family {name}: {e}; or a profile: {}",
                Profile::ALL.map(Profile::name).join(", ")
            ))
        })?,
    };
    let given_length = flags.peg_length_mm.is_some();
    let set = |v: &mut f64, f: Option<f64>| {
        if let Some(x) = f {
            *v = x;
        }
    };
    set(&mut spec.width_mm, flags.width_mm);
    set(&mut spec.thickness_mm, flags.thickness_mm);
    set(&mut spec.clearance_mm, flags.clearance_mm);
    let sample_extra = spec.peg_length_mm - spec.depth_mm;
    set(&mut spec.depth_mm, flags.depth_mm);
    set(&mut spec.chamfer_mm, flags.chamfer_mm);
    set(&mut spec.peg_length_mm, flags.peg_length_mm);
    set(&mut spec.tilt_deg, flags.tilt_deg);
    if !given_length {
        // The peg stands out of the hole as the member's (or 10 mm by default).
        let extra = if sample_extra.is_finite() {
            sample_extra
        } else {
            10.0
        };
        spec.peg_length_mm = spec.depth_mm + extra;
    }
    let (fixed, grasped) = spec.generate().map_err(|e| {
        let flag = match &e {
            fitbench::cad::family::FamilyError::OutOfRange { field, .. } => {
                format!("--{}: ", field.replace('_', "-"))
            }
            _ => String::new(),
        };
        Exit::bad_input(format!("--family {name}: {flag}{e}"))
    })?;
    let file = dir.join("task.toml");
    let fixed_path = dir.join("fixed.obj");
    let grasped_path = dir.join("grasped.obj");
    for p in [&file, &fixed_path, &grasped_path] {
        refuse_overwrite(p, force)?;
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| Exit::bad_input(format!("{}: cannot create: {e}", dir.display())))?;
    for (p, part) in [(&fixed_path, &fixed), (&grasped_path, &grasped)] {
        std::fs::write(p, to_obj(part))
            .map_err(|e| Exit::bad_input(format!("{}: cannot write: {e}", p.display())))?;
    }
    println!(
        "generated family member {} into {} and {}",
        spec.name(),
        fixed_path.display(),
        grasped_path.display()
    );
    new_task(dir, &fixed_path, &grasped_path, "mm", robot, true)
}
