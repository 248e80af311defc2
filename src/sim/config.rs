//! Simulation settings: the task's optional `[sim]` table.
//!
//! Every default below is chosen for rapier3d-f64 0.36 at sub-millimetre clearance; the
//! reasons are given field by field, the measurements in docs/decisions.md ("The simulation's
//! settings"), and the tests in `tests/it/sim_*.rs` re-check the facts they rest on.

use serde::{Deserialize, Serialize};

use crate::task::TaskSpec;

use super::SimError;

fn d_length_unit() -> f64 {
    0.01
}
fn d_recycle() -> f64 {
    1e-5
}
fn d_prediction() -> f64 {
    1e-5
}
fn d_softness_hz() -> f64 {
    200.0
}
fn d_damping_ratio() -> f64 {
    10.0
}
fn d_iterations() -> usize {
    1
}
fn d_one() -> usize {
    1
}
fn d_pgs() -> usize {
    2
}
fn d_friction() -> f64 {
    0.3
}
fn d_true() -> bool {
    true
}
fn d_armature() -> Vec<f64> {
    vec![0.01]
}
fn d_density() -> f64 {
    1240.0
}
fn d_soft_ccd() -> f64 {
    2e-3
}
fn d_piece_frames() -> usize {
    1
}

/// Settings of the physics of the cell (`[sim]` in the task file). Unknown fields are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// rapier's length unit (m). Default 0.01: it scales the prediction distance to 0.2 mm and
    /// the allowed penetration to 0.05 mm, which is what sub-mm clearances need (the default 1 m
    /// allows millimetres of error).
    #[serde(default = "d_length_unit")]
    pub length_unit: f64,
    /// Contact prediction distance (m): contacts are generated for gaps below it (more for a
    /// fast arm body, see `soft_ccd_prediction`). Default 1e-5 (0.01 mm): the contacts a slow
    /// insertion needs are those that can close within one 1 ms step, and each wall facet in
    /// range of a bore costs the solver a manifold of its own (docs/decisions.md, "The
    /// simulation's settings").
    #[serde(default = "d_prediction")]
    pub prediction_distance: f64,
    /// Reuse a pair's contact points while the pair moved less than
    /// `contact_recycle_distance`. Default true: faster, with every physical fact of the
    /// tests unchanged at the 0.01 mm distance (docs/decisions.md, "The simulation's settings").
    #[serde(default = "d_true")]
    pub contact_recycling: bool,
    /// Largest relative motion (m) under which a contact pair keeps its contact points when
    /// `contact_recycling` is on. Default 1e-5 (0.01 mm, a fifth of the allowed penetration);
    /// rapier's default at length unit 0.01 is 0.5 mm, twice the peg's radial clearance.
    #[serde(default = "d_recycle")]
    pub contact_recycle_distance: f64,
    /// Natural frequency of the contact constraint's softness (Hz), for contacts between two
    /// moving bodies and against static ones alike. Default 200: rapier's 30/60 Hz are too soft
    /// for sub-mm clearances, a part pushed into another sinks into it by a sizeable fraction of
    /// the clearance (docs/decisions.md, "The simulation's settings").
    #[serde(default = "d_softness_hz")]
    pub contact_natural_frequency: f64,
    /// Damping ratio of the contact softness. Default 10, rapier's own: the setting the other
    /// defaults were chosen with.
    #[serde(default = "d_damping_ratio")]
    pub contact_damping_ratio: f64,
    /// Contact skin of every collider (m). Default 0: a 0.05 mm skin per collider closes a 0.2 mm
    /// clearance.
    #[serde(default)]
    pub contact_skin: f64,
    /// Continuous collision detection on the moving part. Default off: no effect at the speeds
    /// of an insertion, and it costs time.
    #[serde(default)]
    pub ccd: bool,
    /// Solver iterations per physics step; in rapier 0.36 each is a substep that also rebuilds
    /// the arm's joint-space mass matrix and its factorisation (a large share of a peg step in
    /// contact). Default 1, with 2 Gauss-Seidel sweeps inside it (`pgs_iterations`): every
    /// physical fact of the tests (full insertions, penetration < 0.05 mm, rim stop, friction
    /// jam) holds with it, at less cost than more iterations (docs/decisions.md, "The
    /// simulation's settings").
    #[serde(default = "d_iterations")]
    pub solver_iterations: usize,
    /// Projected Gauss-Seidel sweeps inside each solver iteration (rapier's
    /// `num_internal_pgs_iterations`). Default 2 (rapier's is 1): see `solver_iterations`.
    #[serde(default = "d_pgs")]
    pub pgs_iterations: usize,
    /// Stabilisation (unbiased) sweeps inside each solver iteration (rapier's
    /// `num_internal_stabilization_iterations`). Default 1 (rapier's).
    #[serde(default = "d_one")]
    pub stabilization_iterations: usize,
    /// Coulomb friction coefficient between the parts and between the parts and the table.
    /// Default 0.3: dry PLA on PLA measures about 0.2-0.35 (static) in the literature on printed
    /// parts; 0.3 is the middle of that range and the value at which a compliant, force-limited
    /// insertion slides in while 0.8 jams (a fact the tests check). Combined by rapier's default
    /// rule (average) when both sides carry this value, so the pair sees exactly this value.
    #[serde(default = "d_friction")]
    pub friction: f64,
    /// Gravity on (9.81 m/s^2 along -z of the world, the robot base frame). Default on.
    #[serde(default = "d_true")]
    pub gravity: bool,
    /// Add gravity-compensation torques (computed every physics step from the body Jacobians:
    /// tau = -sum J_v^T m g) to the commanded torques. Default on, as on the real arm's
    /// controller; without it the arm falls under its own weight.
    #[serde(default = "d_true")]
    pub gravity_compensation: bool,
    /// Armature per joint (kg m^2): reflected rotor inertia added to the diagonal of the joint
    /// space mass matrix. One value for every joint, or one per joint. Default 0.01: it keeps the
    /// light wrist links (inertia 2e-4 kg m^2) stable under stiff feedback at 1 kHz, where
    /// explicit damping torques blow up (docs/decisions.md, "The cell's systematic errors").
    #[serde(default = "d_armature")]
    pub armature: Vec<f64>,
    /// Density of the grasped part (kg/m^3) for its mass and inertia in the hand. Default 1240
    /// (PLA).
    #[serde(default = "d_density")]
    pub part_density: f64,
    /// Arm links (all but the hand) collide with the fixed part and the table. Default true.
    #[serde(default = "d_true")]
    pub arm_contacts: bool,
    /// The hand (the tip body's own collision geometry, not the grasped part) collides with
    /// the fixed part and the table. Default false: the default arm lumps its gripper into one
    /// palm box reaching to the palm frame, while the built-in grasps hold the parts 10-40 mm
    /// beyond it between the fingers, which a real gripper's fingers would clear; the box
    /// would hit the fixed U and the gear's shaft part way in.
    #[serde(default)]
    pub hand_contacts: bool,
    /// Convex pieces recognised as regular lofts (stacks of regular n-gons around one axis:
    /// the peg, the shaft) use [`crate::sim::RegularLoft`]: the same vertices with O(1) support
    /// functions instead of parry's scan of every vertex and face (docs/decisions.md, "The
    /// regular loft's support functions"). Default true; false gives parry's plain hull.
    #[serde(default = "d_true")]
    pub loft_shapes: bool,
    /// Number of frames, turned about the insertion axis by multiples of 90°/`piece_frames`,
    /// among which each convex piece of a part takes the one where its bounding box is
    /// smallest; each frame's pieces form one collider (see `frame_groups` in cell.rs), so
    /// parry's box test skips the wedges of a bore that cannot touch. Default 1 (one collider
    /// per part): rapier clusters only the manifolds of one collider, and with the chamfer's
    /// facets split over several the friction test's jam does not happen (docs/decisions.md,
    /// "The simulation's settings").
    #[serde(default = "d_piece_frames")]
    pub piece_frames: usize,
    /// rapier's soft CCD on every arm body (m): a pair's contacts are searched up to
    /// max(`prediction_distance`, the body's travel in one step), capped at this distance, and
    /// kept when they can close within the step, so the small prediction distance does not let
    /// a fast part tunnel into the fixed one. Default 2e-3: the travel of a body at 2 m/s in a
    /// 1 ms step, above what the arm reaches (joint velocity limits of a few rad/s at < 1 m
    /// reach). At an insertion's speeds it changes nothing; it is there for fast impacts
    /// (docs/decisions.md, "The simulation's settings"). 0 turns it off.
    #[serde(default = "d_soft_ccd")]
    pub soft_ccd_prediction: f64,
    /// Test a convex piece pair's last separating axis before running GJK on it
    /// ([`crate::sim::SeparationCache`]): the same contacts, found faster when a part sits in
    /// a bore of many pieces. Default true; false gives parry's plain dispatcher.
    #[serde(default = "d_true")]
    pub separation_cache: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            length_unit: d_length_unit(),
            prediction_distance: d_prediction(),
            contact_recycling: true,
            contact_recycle_distance: d_recycle(),
            contact_natural_frequency: d_softness_hz(),
            contact_damping_ratio: d_damping_ratio(),
            contact_skin: 0.0,
            ccd: false,
            solver_iterations: d_iterations(),
            pgs_iterations: d_pgs(),
            stabilization_iterations: 1,
            friction: d_friction(),
            gravity: true,
            gravity_compensation: true,
            armature: d_armature(),
            part_density: d_density(),
            arm_contacts: true,
            hand_contacts: false,
            loft_shapes: true,
            piece_frames: d_piece_frames(),
            soft_ccd_prediction: d_soft_ccd(),
            separation_cache: true,
        }
    }
}

impl SimConfig {
    /// Read the task's `[sim]` table (defaults when absent), then check every value.
    pub fn from_task(spec: &TaskSpec) -> Result<SimConfig, SimError> {
        let cfg: SimConfig = match &spec.sim {
            None => SimConfig::default(),
            Some(table) => {
                SimConfig::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
                    SimError::Config {
                        field: "sim".into(),
                        message: e.to_string(),
                    }
                })?
            }
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check the ranges of the values (called by [`SimConfig::from_task`]).
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &str, value: f64, why: &str| SimError::Config {
            field: format!("sim.{field}"),
            message: format!("{value}: {why}"),
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        // Each value, whether it is in range, and the rule: the first out of range is the error.
        let checks: [(&str, f64, bool, &str); 12] = [
            (
                "length_unit",
                self.length_unit,
                positive(self.length_unit),
                "must be > 0 (m), e.g. 0.01",
            ),
            (
                "prediction_distance",
                self.prediction_distance,
                positive(self.prediction_distance),
                "must be > 0 m, e.g. 1e-4",
            ),
            (
                "contact_recycle_distance",
                self.contact_recycle_distance,
                non_negative(self.contact_recycle_distance),
                "must be >= 0 m, e.g. 1e-5",
            ),
            (
                "contact_natural_frequency",
                self.contact_natural_frequency,
                positive(self.contact_natural_frequency),
                "must be > 0 Hz, e.g. 200",
            ),
            (
                "contact_damping_ratio",
                self.contact_damping_ratio,
                positive(self.contact_damping_ratio),
                "must be > 0, e.g. 10",
            ),
            (
                "contact_skin",
                self.contact_skin,
                non_negative(self.contact_skin),
                "must be >= 0 m, e.g. 0",
            ),
            (
                "solver_iterations",
                self.solver_iterations as f64,
                (1..=100).contains(&self.solver_iterations),
                "must be 1..=100, e.g. 4",
            ),
            (
                "pgs_iterations",
                self.pgs_iterations as f64,
                (1..=100).contains(&self.pgs_iterations),
                "must be 1..=100, e.g. 1",
            ),
            (
                "stabilization_iterations",
                self.stabilization_iterations as f64,
                self.stabilization_iterations <= 100,
                "must be 0..=100, e.g. 1",
            ),
            (
                "soft_ccd_prediction",
                self.soft_ccd_prediction,
                non_negative(self.soft_ccd_prediction),
                "must be >= 0 m, e.g. 0.002 (0: off)",
            ),
            (
                "piece_frames",
                self.piece_frames as f64,
                (1..=360).contains(&self.piece_frames),
                "must be 1..=360, e.g. 16 (1: one collider per part)",
            ),
            (
                "friction",
                self.friction,
                non_negative(self.friction),
                "must be >= 0, e.g. 0.3",
            ),
        ];
        if let Some(&(field, value, _, why)) = checks.iter().find(|c| !c.2) {
            return Err(bad(field, value, why));
        }
        if self.armature.is_empty() {
            return Err(SimError::Config {
                field: "sim.armature".into(),
                message: "empty: give one value for all joints or one per joint (kg m^2)".into(),
            });
        }
        for &a in &self.armature {
            if !non_negative(a) {
                return Err(bad("armature", a, "must be >= 0 kg m^2, e.g. 0.01"));
            }
        }
        if !positive(self.part_density) {
            return Err(bad(
                "part_density",
                self.part_density,
                "must be > 0 kg/m^3, e.g. 1240",
            ));
        }
        Ok(())
    }

    /// The armature of joint `i` (one value for all, or per joint; the last repeats).
    pub fn armature_of(&self, i: usize) -> f64 {
        match self.armature.get(i) {
            Some(&a) => a,
            None => self.armature.last().copied().unwrap_or(0.0),
        }
    }
}
