//! Simulation settings: the task's optional `[sim]` table.
//!
//! Every default below was chosen from measurements of rapier3d-f64 0.36 at sub-millimetre
//! clearance (`shared/notes/rapier-contact.md`); the reasons are given field by field, and the
//! tests in `tests/sim_*.rs` re-check the facts they rest on.

use serde::{Deserialize, Serialize};

use crate::task::TaskSpec;

use super::SimError;

fn d_length_unit() -> f64 {
    0.01
}
fn d_softness_hz() -> f64 {
    200.0
}
fn d_damping_ratio() -> f64 {
    10.0
}
fn d_iterations() -> usize {
    4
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

/// Settings of the physics of the cell (`[sim]` in the task file). Unknown fields are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// rapier's length unit (m). Default 0.01: it scales the prediction distance to 0.2 mm and
    /// the allowed penetration to 0.05 mm, which is what sub-mm clearances need (the default 1 m
    /// allows millimetres of error).
    #[serde(default = "d_length_unit")]
    pub length_unit: f64,
    /// Reuse contact points between steps. Default false: with recycling on (5 cm recycle
    /// distance at the default length unit) the peg stopped at the rim in every measured case.
    #[serde(default)]
    pub contact_recycling: bool,
    /// Natural frequency of the contact constraint's softness (Hz), for contacts between two
    /// moving bodies and against static ones alike. Default 200: rapier's 30/60 Hz let a 10-70 N
    /// push sink 0.1-0.4 mm into a part.
    #[serde(default = "d_softness_hz")]
    pub contact_natural_frequency: f64,
    /// Damping ratio of the contact softness (rapier's default 10, kept: it was the measured
    /// setting).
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
    /// Velocity-solver iterations per step. Default 4: 8 gave no measurable gain and cost 40%.
    #[serde(default = "d_iterations")]
    pub solver_iterations: usize,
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
    /// controller; without it the arm falls 1.4 rad in 0.5 s.
    #[serde(default = "d_true")]
    pub gravity_compensation: bool,
    /// Armature per joint (kg m^2): reflected rotor inertia added to the diagonal of the joint
    /// space mass matrix. One value for every joint, or one per joint. Default 0.01: it keeps the
    /// light wrist links (inertia 2e-4 kg m^2) stable under stiff feedback at 1 kHz, where
    /// explicit damping torques were measured to blow up.
    #[serde(default = "d_armature")]
    pub armature: Vec<f64>,
    /// Density of the grasped part (kg/m^3) for its mass and inertia in the hand. Default 1240
    /// (PLA).
    #[serde(default = "d_density")]
    pub part_density: f64,
    /// Arm links collide with the fixed part and the table. Default true.
    #[serde(default = "d_true")]
    pub arm_contacts: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            length_unit: d_length_unit(),
            contact_recycling: false,
            contact_natural_frequency: d_softness_hz(),
            contact_damping_ratio: d_damping_ratio(),
            contact_skin: 0.0,
            ccd: false,
            solver_iterations: d_iterations(),
            friction: d_friction(),
            gravity: true,
            gravity_compensation: true,
            armature: d_armature(),
            part_density: d_density(),
            arm_contacts: true,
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
        if !(self.length_unit.is_finite() && self.length_unit > 0.0) {
            return Err(bad(
                "length_unit",
                self.length_unit,
                "must be > 0 (m), e.g. 0.01",
            ));
        }
        if !(self.contact_natural_frequency.is_finite() && self.contact_natural_frequency > 0.0) {
            return Err(bad(
                "contact_natural_frequency",
                self.contact_natural_frequency,
                "must be > 0 Hz, e.g. 200",
            ));
        }
        if !(self.contact_damping_ratio.is_finite() && self.contact_damping_ratio > 0.0) {
            return Err(bad(
                "contact_damping_ratio",
                self.contact_damping_ratio,
                "must be > 0, e.g. 10",
            ));
        }
        if !(self.contact_skin.is_finite() && self.contact_skin >= 0.0) {
            return Err(bad(
                "contact_skin",
                self.contact_skin,
                "must be >= 0 m, e.g. 0",
            ));
        }
        if self.solver_iterations == 0 || self.solver_iterations > 100 {
            return Err(bad(
                "solver_iterations",
                self.solver_iterations as f64,
                "must be 1..=100, e.g. 4",
            ));
        }
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return Err(bad("friction", self.friction, "must be >= 0, e.g. 0.3"));
        }
        if self.armature.is_empty() {
            return Err(SimError::Config {
                field: "sim.armature".into(),
                message: "empty: give one value for all joints or one per joint (kg m^2)".into(),
            });
        }
        for &a in &self.armature {
            if !(a.is_finite() && a >= 0.0) {
                return Err(bad("armature", a, "must be >= 0 kg m^2, e.g. 0.01"));
            }
        }
        if !(self.part_density.is_finite() && self.part_density > 0.0) {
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
