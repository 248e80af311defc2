//! The `fitbench` command line: a thin front over the library. This is the only place that
//! uses anyhow and decides process exit codes (0 done, 1 an assertion or success criterion
//! failed, 2 bad input).

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// fitbench: learn contact-rich robotic assembly from CAD.
///
/// A geometric motion plan computed from the CAD guides iLQG policy search in a contact-rich
/// physics simulation of the robot cell. With no subcommand it opens the workbench on the
/// default task (peg).
#[derive(Parser, Debug)]
#[command(name = "fitbench", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// Where sessions are stored (default: the platform data directory; env FITBENCH_SESSIONS).
    #[arg(long, global = true, value_name = "DIR")]
    pub sessions: Option<std::path::PathBuf>,
    /// Worker threads for parallel rollouts (default: all cores). Results do not depend on it.
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress output on stderr.
    #[arg(long, global = true)]
    pub quiet: bool,
    /// What to do.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The experiments (`fitbench experiment ...`).
#[derive(Subcommand, Debug)]
pub enum ExperimentKind {
    /// Tables I and II: TRIALS independent trainings (each with its own estimation and
    /// exploration noise) of each method from each start of each task; successes out of
    /// trials, and the median rollouts to the first success. Each successful trial is then
    /// polished as `train` polishes, and its kept controller executed again (--repeats).
    /// Trial k of a cell draws from index k of the root seed. A shard's share: trial k of
    /// cell c, counted over every cell in order, is in shard (c x trials + k) mod N + 1.
    FixedStarts {
        /// Tasks, comma-separated: built-in names (peg, gear, u_shape) or paths of task.toml
        /// files, such as those `new-task` drafts.
        #[arg(long, default_value = "peg,gear,u_shape")]
        tasks: String,
        /// Methods, comma-separated (mp-ilqg, ilqg, mp-pd, mp-cost, pd-warm).
        #[arg(long, default_value = "mp-ilqg,ilqg,mp-pd")]
        methods: String,
        /// Trials per task, start and method.
        #[arg(long, default_value_t = 5)]
        trials: u64,
        /// Iterations at most per trial (5 rollouts each).
        #[arg(long, default_value_t = 20)]
        iterations: u64,
        #[command(flatten)]
        seed: SeedArgs,
        /// Times each trial's final controller is executed again on a perturbed cell (see
        /// `train --help`); a cell reports them over its successful trials (default 20).
        #[arg(long)]
        repeats: Option<u64>,
        /// Scale of those executions' perturbations (default 1; 0 = exact repeats).
        #[arg(long)]
        perturb: Option<f64>,
        #[command(flatten)]
        shard: ShardArgs,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Table III: iLQG on TRAIN placements of the part, cloning into the network, then its
    /// noise-free rollout from every training and TEST placement with a plan as its input,
    /// beside the mp-pd baseline's (the plan tracked by the joint PD, no network). The root
    /// seed draws the placements, iLQG's noise and the networks. A shard trains only its
    /// share of the teachers, no network: training placement i is unit i, auxiliary
    /// placement j unit train + j, and unit u is in shard u mod N + 1; it needs
    /// --gps-rounds 0 (those rounds go on training the teachers), and `merge` then clones,
    /// runs the DAgger rounds and evaluates.
    Generalize(GeneralizeArgs),
}

/// The flags of `experiment generalize`.
#[derive(clap::Args, Debug)]
pub struct GeneralizeArgs {
    /// A built-in task (peg, gear, u_shape) or the path of a task.toml.
    #[arg(long, default_value = "u_shape")]
    pub task: String,
    /// Training placements.
    #[arg(long, default_value_t = 10)]
    pub train: u64,
    /// Test placements.
    #[arg(long, default_value_t = 20)]
    pub test: u64,
    /// attention, mlp or both.
    #[arg(long, default_value = "attention")]
    pub policy: String,
    #[command(flatten)]
    pub seed: SeedArgs,
    /// iLQG iterations at most per placement (default: the task's max_iterations).
    #[arg(long)]
    pub iterations: Option<u64>,
    /// Auxiliary placements to pre-train on (default 16; 0 = none): an iLQG teacher each,
    /// from a random start to a random goal (the paper's auxiliary data).
    #[arg(long)]
    pub pretrain: Option<u64>,
    /// Where those auxiliary references end: `moved` (the default: the fixed part moved
    /// on the table, up to 6 cm and 30 degrees, and inserted into, so they end in a fit at
    /// a goal that is never evaluated), `free` (random goals in free space above the
    /// fixed part, no insertion) or `task` (the task's goal from random starts: more
    /// insertions at the goal that is evaluated, training placements in all but name).
    /// `moved` teaches the network insertions without teaching it the evaluated goal
    /// (docs/results.md compares them).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(
        fitbench::workbench::PretrainGoals::NAMES
    ))]
    pub pretrain_goals: Option<String>,
    /// DAgger rounds after cloning (default 2; 0 = the paper's single supervised step):
    /// the network drives from every training and auxiliary placement and that
    /// placement's iLQG teacher relabels the states it visits near the teacher's own
    /// trajectory, then the network is fine-tuned on all of it: it learns to recover
    /// from the states its own errors lead to, which cloning alone never shows it
    /// (docs/results.md measures both).
    #[arg(long)]
    pub dagger: Option<u64>,
    /// Guided-policy-search rounds after cloning (0 = the paper's single supervised step):
    /// each teacher takes an iLQG step whose cost adds its distance to the network's
    /// action (weight: `set gps_weight`, default 0.01), then the network is fine-tuned on
    /// the new teachers.
    #[arg(long, default_value_t = 0)]
    pub gps_rounds: u64,
    /// Weight of the network term in the teachers' cost in those rounds (default 0.01).
    #[arg(long)]
    pub gps_weight: Option<f64>,
    /// The placements' pose estimates: `none` (the default) knows the fixed part's pose
    /// and the grasp exactly, as the paper's simulated Table III does ("only one rollout
    /// is taken for each condition because the system is deterministic"); `task` draws
    /// each placement's estimation error of the fixed part and grasp slip from the task's
    /// `[noise]`, as every other experiment does (u_shape: the fixed part's position 2 mm
    /// off, 4 times its 0.5 mm clearance, which a network given that plan can only find by
    /// contact). The TUI's Generalize screen runs with the session's noise parameters
    /// (`set fixed_pos_mm 0` and the other three for exact poses). Either way the cell
    /// has the task's systematic errors (`[noise]` taught_pos_mm, payload_mass_frac,
    /// joint_friction_frac, joint_stiction_frac), the same in every rollout of a placement.
    #[arg(long, default_value = "none", value_parser = ["none", "task"])]
    pub noise: String,
    /// The settings of a named protocol, reported by name: `paper` (section V-B of the
    /// paper: auxiliary goals in free space, one supervised step, i.e. `--pretrain-goals
    /// free --dagger 0`) or `fitbench` (the defaults: auxiliary placements with the fixed
    /// part moved, two DAgger rounds). Either knows the poses exactly, and neither goes
    /// with the flags it sets. Without it, the report still names the protocol its
    /// settings make (`custom` when they are neither).
    #[arg(long, value_parser = ["paper", "fitbench"],
          conflicts_with_all = ["dagger", "pretrain_goals", "gps_rounds", "noise"])]
    pub protocol: Option<String>,
    #[command(flatten)]
    pub shard: ShardArgs,
    /// One JSON document on stdout (`{"results":[...]}` with --policy both).
    #[arg(long)]
    pub json: bool,
}

/// The seed of an experiment: which stream, and the root in it.
#[derive(clap::Args, Debug)]
pub struct SeedArgs {
    /// The root seed of the run's draws (a development seed; with --reporting, a reporting
    /// seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run --seed N of the reporting stream (root 2^63 + N) instead of the development
    /// stream: the seeds every documented figure comes from, never tuned on.
    #[arg(long)]
    pub reporting: bool,
}

/// One share of an experiment, for one job of a cluster's array, and where it goes.
#[derive(clap::Args, Debug)]
pub struct ShardArgs {
    /// Run only the I-th of N shares of the run (I from 1; the command's description says
    /// what a share holds); needs --out. `fitbench merge DIR` then prints the whole run's
    /// report, as the command prints it unsharded (docs/cluster.md).
    #[arg(long, value_name = "I/N", value_parser = parse_shard, requires = "out")]
    pub shard: Option<fitbench::experiment::Shard>,
    /// The directory the shard's results are written into (created if missing), the same
    /// for every shard of a run: COMMAND-shard-I-of-N.json.
    #[arg(long, value_name = "DIR", requires = "shard")]
    pub out: Option<std::path::PathBuf>,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// The interactive workbench (the default with no subcommand): task, plan, train,
    /// generalize and sessions screens; every change is recorded as a session.
    Tui {
        /// A built-in task (peg, gear, u_shape) or the path of a task.toml (default: peg).
        task: Option<String>,
        /// Open stored session ID read-only, to step through its recorded outcomes.
        #[arg(long, value_name = "ID", conflicts_with = "task")]
        replay: Option<String>,
    },
    /// List the built-in tasks and any tasks/*/task.toml under the current directory.
    Tasks {
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Describe a task: its parts and their fit, the robot, and whether each start and the
    /// goal can be reached.
    Show {
        /// A built-in task (peg, gear, u_shape) or the path of a task.toml.
        task: String,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Write a task from your own CAD: two meshes exported in the assembly's frame, or a
    /// generated member of the peg-in-hole family (`--family`).
    ///
    /// The goal comes from the files themselves (both parts in the assembly frame). The
    /// direction the grasped part comes out in is found from the collision geometry (whichever
    /// way it goes in), with the insertion depth along it and the fit's clearance across it;
    /// the fixed part is put on the table in front of the arm; a grasp over the part's outer
    /// end the arm can reach, an `easy` start (pulled straight back along the axis) and a
    /// `hard` start (on the table beside it, turned) are chosen and checked as `show` does.
    /// Edit the commented task.toml to refine it.
    ///
    /// With `--family NAME` the two meshes are generated into DIR (fixed.obj, grasped.obj, in
    /// mm) and drafted the same way: NAME is a member of the fixed sample (`--family list`
    /// prints them) or a profile (round, square, hex, flat) with the dimensions below.
    NewTask {
        /// The directory to write task.toml into (created if missing).
        dir: std::path::PathBuf,
        /// The fixed part's mesh (STL or OBJ), in the assembly frame. Required unless
        /// `--family` is given.
        #[arg(long, conflicts_with = "family")]
        fixed: Option<std::path::PathBuf>,
        /// The grasped part's mesh (STL or OBJ), in the assembly frame. Required unless
        /// `--family` is given.
        #[arg(long, conflicts_with = "family")]
        grasped: Option<std::path::PathBuf>,
        /// The unit both meshes are written in: mm, cm, m, in (a family is always mm).
        #[arg(long, default_value = "mm")]
        unit: String,
        /// The robot's URDF (default: fitbench's 7-DoF arm, copied next to the task).
        #[arg(long)]
        robot: Option<std::path::PathBuf>,
        /// Replace an existing task.toml (and, with `--family`, fixed.obj and grasped.obj).
        #[arg(long)]
        force: bool,
        /// Generate the assembly: a sample member (e.g. `square-sharp-c0.5-d30`), `list` to
        /// print the sample, or a profile (`round`, `square`, `hex`, `flat`) sized by the flags
        /// below (they also override a sample member's dimensions).
        #[arg(long, value_name = "NAME")]
        family: Option<String>,
        /// Family: the peg's width (mm): diameter, side, across flats, or the flat key's long
        /// side; 5 to 50. Default 20.
        #[arg(long, value_name = "MM", requires = "family")]
        width_mm: Option<f64>,
        /// Family: the flat key's short side (mm), 2 to the width; other profiles ignore it.
        /// Default 8.
        #[arg(long, value_name = "MM", requires = "family")]
        thickness_mm: Option<f64>,
        /// Family: diametral clearance, the hole's width minus the peg's (mm); 0.1 to 2.
        /// Default 0.5.
        #[arg(long, value_name = "MM", requires = "family")]
        clearance_mm: Option<f64>,
        /// Family: depth of the blind hole (mm); 5 to 60. Default 30.
        #[arg(long, value_name = "MM", requires = "family")]
        depth_mm: Option<f64>,
        /// Family: 45-degree chamfer on the peg's bottom edge and the hole's rim (mm); 0 (the
        /// default) leaves them sharp; at most 2 and a quarter of the peg's narrowest side.
        #[arg(long, value_name = "MM", requires = "family")]
        chamfer_mm: Option<f64>,
        /// Family: the peg's length (mm); at least the depth + 5, at most 150. Default: the
        /// depth + 10.
        #[arg(long, value_name = "MM", requires = "family")]
        peg_length_mm: Option<f64>,
        /// Family: direction of insertion (deg), the assembly turned about y: 0 (the default)
        /// goes in from above, 90 sideways along +x; -90 to 90.
        #[arg(
            long,
            value_name = "DEG",
            requires = "family",
            allow_hyphen_values = true
        )]
        tilt_deg: Option<f64>,
    },
    /// Plan from a start to the goal: RRT-Connect to the free end of a straight disassembly
    /// motion found in the CAD, shortcut, time-parametrised into the reference the controllers
    /// track. Each run plans against an estimate of the fixed part drawn with the task's noise.
    Plan {
        /// A built-in task (peg, gear, u_shape) or the path of a task.toml.
        task: String,
        /// The start (default: easy).
        #[arg(long)]
        start: Option<String>,
        /// The first seed; run k uses seed + k.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// How many runs (for timing and robustness figures).
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Write the first run's reference trajectory as JSON to FILE.
        #[arg(long, value_name = "FILE")]
        out: Option<std::path::PathBuf>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Train a controller for one task from one start: plan against a noisy estimate of the
    /// fixed part, then iLQG policy search until the noise-free rollout puts the part within
    /// the task's success distance of its true goal (or the iteration limit). Then it polishes:
    /// the first successful controller, and each that succeeds in up to `[gps]
    /// polish_iterations` (default 5) more iterations, is rehearsed 10 times on a perturbed cell
    /// (draws apart from those it is then judged on), and the one rehearsed best is kept.
    /// Recorded as a session; exit 1 when it did not succeed.
    ///
    /// Methods: mp-ilqg (the paper's: plan cost + PD warm start), ilqg (goal cost, default
    /// initialisation), mp-pd (1 kHz joint PD on the plan, no learning), mp-cost and pd-warm
    /// (the two ablations).
    Train {
        /// A built-in task (peg, gear, u_shape) or the path of a task.toml.
        task: String,
        /// The start (default: easy).
        #[arg(long)]
        start: Option<String>,
        /// The method (default: mp-ilqg).
        #[arg(long)]
        method: Option<String>,
        /// The root seed: estimation noise, planning and exploration streams (a development
        /// seed; with --reporting, a reporting seed).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Run --seed N of the reporting stream (root 2^63 + N) instead of the development
        /// stream: the seeds every documented figure comes from, never tuned on.
        #[arg(long)]
        reporting: bool,
        /// Iterations at most (default 20; each one 5 rollouts).
        #[arg(long)]
        iterations: Option<u64>,
        /// Times the final controller is executed again, without exploration noise, on a cell
        /// perturbed as --perturb says; reported as repeat_successes / repeats (default 20;
        /// 0 = none).
        #[arg(long)]
        repeats: Option<u64>,
        /// Scale of those executions' perturbations: friction within 20%, the grasp slipping a
        /// quarter of the task's grasp noise, 1% torque error at the servo rate, 14-bit joint
        /// encoders (default 1; 0 = an exact repeat of the training cell).
        #[arg(long)]
        perturb: Option<f64>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// The paper's experiments in simulation.
    Experiment {
        #[command(subcommand)]
        which: ExperimentKind,
    },
    /// Measure the hot paths on this machine: the simulation in contact, the planner, one
    /// iLQG iteration, the networks' forward pass and training step. Figures are wall-clock
    /// and, where the OS gives it, CPU time (which a loaded machine does not inflate).
    Bench {
        /// What to measure: sim, plan, ilqg, nn or all.
        #[arg(default_value = "all")]
        what: String,
        /// The task for sim and plan.
        #[arg(long, default_value = "peg")]
        task: String,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Load a URDF's serial chain and report its joints, limits and collision meshes.
    ///
    /// With one obvious chain, base and tip are found by themselves; otherwise the error
    /// lists the candidate tips. Meshes that cannot be found are warnings here (the kinematics
    /// are still reported); in a task they are an error.
    Robot {
        /// The URDF file.
        urdf: std::path::PathBuf,
        /// The chain's base link (default: the URDF's root).
        #[arg(long)]
        base: Option<String>,
        /// The chain's tip link (default: the end of the only longest chain).
        #[arg(long)]
        tip: Option<String>,
        /// Resolve `package://NAME/...` as DIR/...; repeatable.
        #[arg(long, value_name = "NAME=DIR")]
        package: Vec<String>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Import a CAD mesh (STL or OBJ), check it, and build its collision geometry.
    ///
    /// Reports triangles, size, whether the surface is closed, volume, and the convex pieces
    /// the chosen approximation gives. Use it to pick `collision` for a task's part.
    Cad {
        /// The mesh file (.stl binary or ASCII, .obj).
        file: std::path::PathBuf,
        /// The unit the file is written in: mm, cm, m, in.
        #[arg(long, default_value = "mm")]
        unit: String,
        /// Collision approximation: convex_hull, convex_pieces, decompose, trimesh.
        #[arg(long, default_value = "convex_pieces")]
        collision: String,
        /// VHACD voxel resolution for `--collision decompose` (8-512).
        #[arg(long, default_value_t = 64)]
        resolution: u32,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Run a script of workbench commands non-interactively (one command per line; `help`
    /// lists them). Exit 1 if an assertion failed, 2 on a bad line.
    Run {
        /// The script file (`.fbs`).
        script: std::path::PathBuf,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// List recorded sessions, oldest first; `sessions show ID`, `sessions rm ID`.
    Sessions {
        /// Show or remove one session.
        #[command(subcommand)]
        action: Option<cli::session::SessionsAction>,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Print a recorded session, or re-execute it and compare every outcome (--verify).
    Replay {
        /// Session id (or the path of a session folder).
        id: String,
        /// Re-execute from the recorded seed and compare outcomes bit for bit; exit 1 on a
        /// difference.
        #[arg(long)]
        verify: bool,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Put the shards of one `experiment fixed-starts` or `experiment generalize` run (with
    /// `--shard I/N --out DIR`) together and print its report as the unsharded command prints
    /// it (with --json, the same document). For fixed-starts the session is the shards'
    /// sessions and the time their times added up; for generalize the merge clones from the
    /// shards' teachers, runs the DAgger rounds and evaluates, as a session of its own.
    ///
    /// Refuses (exit 2) a directory with a shard missing or there twice, or one run with other
    /// settings (another fitbench, other tasks or task files, methods, trials, seed, or a
    /// task file changed since), naming the file.
    Merge {
        /// The directory the shards were written into.
        dir: std::path::PathBuf,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
}

/// `--shard I/N`.
fn parse_shard(s: &str) -> Result<fitbench::experiment::Shard, String> {
    fitbench::experiment::Shard::parse(s)
}

/// An error that carries its exit code.
#[derive(Debug)]
pub struct Exit {
    /// The process exit code.
    pub code: u8,
    /// The message for stderr (empty: nothing to print).
    pub message: String,
}

impl Exit {
    /// Bad input: exit code 2.
    pub fn bad_input(e: impl std::fmt::Display) -> Exit {
        Exit {
            code: 2,
            message: e.to_string(),
        }
    }
    /// A failed assertion or success criterion: exit code 1.
    pub fn failed(e: impl std::fmt::Display) -> Exit {
        Exit {
            code: 1,
            message: e.to_string(),
        }
    }
}

impl From<anyhow::Error> for Exit {
    fn from(e: anyhow::Error) -> Exit {
        Exit {
            code: 2,
            message: format!("{e:#}"),
        }
    }
}

fn main() -> ExitCode {
    // A closed pipe (`fitbench tasks | head`) ends the process quietly, as for any Unix tool,
    // instead of a panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        if n == 0 {
            eprintln!("error: --threads must be at least 1");
            return ExitCode::from(2);
        }
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global();
    }
    match cli::dispatch(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if !e.message.is_empty() {
                eprintln!("error: {}", e.message);
            }
            ExitCode::from(e.code)
        }
    }
}
