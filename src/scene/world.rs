//! The collision world the planner checks configurations against.
//!
//! Objects: the arm's bodies (convex hulls of link meshes, or primitives), the grasped part
//! attached to the tip at the NOMINAL grasp (convex pieces), the fixed part at its ESTIMATED
//! pose (convex pieces, or its trimesh) and the table (a cuboid whose top is at `table.z`).
//!
//! Checked pairs:
//! * every arm body and the grasped part against the fixed part and the table (the static
//!   base body is not checked against them: neither moves);
//! * self-collision between arm bodies, except [`RobotModel::disabled_collisions`] (neighbours)
//!   and pairs found colliding in every one of [`WorldConfig::sample_configs`] random
//!   configurations (SRDF-style "always in collision": the pair overlaps by construction, so
//!   checking it would only reject every configuration). Pairs that never collided in the
//!   samples are KEPT (never-colliding pairs are disabled by MoveIt's setup assistant; we do not
//!   loosen checks on the strength of a sample);
//! * "knuckle" pairs are disabled too: bodies `i` and `i + 2` when the joint of body `i + 2`
//!   sits at the origin of body `i + 1` (two joint axes through one point, as at the PR2-style
//!   shoulder, elbow and wrist). Body `i + 1` is then only a joint housing and the two bodies
//!   turn about a common point: whether they may touch is set by the URDF's joint limits, and
//!   primitive collision shapes that reach into the joint (cylinders ending at the elbow)
//!   would otherwise collide in many configurations, including every one that reaches the
//!   table (`docs/decisions.md`, "The collision world's knuckle pairs"). MoveIt treats such
//!   links as adjacent in the same way when the middle link has no geometry;
//! * the grasped part against the arm bodies except the hand (the body it is held by), and
//!   except bodies it overlaps in every sample (a part held deep in the fingers).
//!
//! The table top is the task's `table.z`, lowered to the estimated fixed part's lowest point
//! when an estimate sinks the part into the table (the believed table moves with the belief).
//!
//! Resting contact: the task's goal puts the grasped part ON the fixed part (a peg on the bottom
//! of its hole), so for the part-against-fixed-part and part-against-table pairs touching is
//! not a collision; penetration deeper than [`WorldConfig::touch_tolerance`] (default 1 um) is.
//! Every other pair collides as soon as the shapes intersect.
//!
//! Queries are allocation-free: they work in a [`WorldScratch`] made once by
//! [`CollisionWorld::scratch`]. The broad phase compares world AABBs of every checked pair of
//! shapes before any narrow-phase (GJK) query.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::math::{Pose, Rot3, Vec3};
use parry3d_f64::query;
use parry3d_f64::shape::SharedShape;

use crate::cad::{PartGeometry, PartPair, ShapeError};
use crate::robot::{Geometry, JointKind, RobotModel};
use crate::seed::{Purpose, SeedTree};
use crate::task::{TableSpec, TaskSpec};

/// Settings of the collision world.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Random configurations sampled to find always-colliding pairs (SRDF-style). Default 1000.
    pub sample_configs: usize,
    /// Penetration accepted as touching between the grasped part and the fixed part or the
    /// table (m). Default 1e-6 (1 um): resting contact at the goal, nothing more.
    pub touch_tolerance: f64,
    /// Thickness of the table slab below its top (m). Default 0.05.
    pub table_thickness: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            sample_configs: 1000,
            touch_tolerance: 1e-6,
            table_thickness: 0.05,
        }
    }
}

/// Errors of building the collision world.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// A collision mesh or piece has no usable convex hull (all points on a plane or a line).
    #[error(
        "{object}: collision geometry '{what}' has no convex hull ({points} points, all coplanar or collinear); fix the mesh or use primitives"
    )]
    DegenerateShape {
        /// The body or part.
        object: String,
        /// The link mesh or piece.
        what: String,
        /// Number of points it had.
        points: usize,
    },
    /// A part has neither convex pieces nor a valid trimesh.
    #[error(
        "{object}: no collision geometry (0 pieces and an invalid trimesh); check the part's mesh and its `collision` setting"
    )]
    NoGeometry {
        /// The part.
        object: String,
    },
    /// The world config holds a value out of range.
    #[error("plan.world.{field} = {value}: {reason}")]
    BadConfig {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What the range is.
        reason: &'static str,
    },
}

/// What a collision object is (for messages and pair rules).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ObjKind {
    /// Arm body `i` (`robot.bodies[i]`).
    Body(usize),
    /// The grasped part.
    Part,
    /// The fixed part.
    Fixed,
    /// The table.
    Table,
}

/// One convex (or trimesh) shape attached to a frame.
struct Collider {
    shape: SharedShape,
    /// Object index (into `CollisionWorld::objects`).
    object: usize,
    /// Frame index: 0..=dof body frames, dof + 1 the grasped part, dof + 2 the world.
    frame: usize,
    /// Pose of the shape in its frame.
    local: Pose,
}

/// A pair of colliders to check.
#[derive(Debug, Clone, Copy)]
struct PairCheck {
    a: u32,
    b: u32,
    /// Touching is allowed (part against fixed part or table).
    touch_ok: bool,
    /// Both colliders move with the arm (their relative motion is bounded by twice the bound
    /// of one).
    self_pair: bool,
    /// The grasped part against the fixed part.
    part_fixed: bool,
}

/// Consecutive pairs of one moving collider against the colliders of one object; for a
/// static object, the union of their AABBs lets a query skip the whole group at once.
#[derive(Debug, Clone)]
struct PairGroup {
    a: u32,
    start: u32,
    end: u32,
    static_aabb: Option<Aabb>,
}

/// Reusable buffers of the collision queries (one per thread of work).
#[derive(Debug, Clone)]
pub struct WorldScratch {
    frames: Vec<Isometry3<f64>>,
    poses: Vec<Pose>,
    aabbs: Vec<Aabb>,
    q: Vec<f64>,
}

/// Minimum distances split by kind of pair (m); `f64::INFINITY` where no pair was closer than
/// the cap of the query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Between an arm body or the grasped part and the fixed part or the table.
    pub env: f64,
    /// Between two moving objects (arm bodies, grasped part).
    pub selfc: f64,
}

/// The planner's collision world: immutable after construction, except the fixed part's pose
/// ([`CollisionWorld::set_fixed_pose`]).
pub struct CollisionWorld {
    robot: Arc<RobotModel>,
    objects: Vec<(ObjKind, String)>,
    colliders: Vec<Collider>,
    pairs: Vec<PairCheck>,
    /// `pairs` grouped by moving collider and other object (two-level broad phase).
    groups: Vec<PairGroup>,
    /// Indices of colliders that never move (fixed part, table).
    static_colliders: Vec<usize>,
    grasp: Isometry3<f64>,
    fixed_pose: Isometry3<f64>,
    touch_tolerance: f64,
    /// lever[i]: upper bound of the distance from joint i's axis to any point of a collider it
    /// moves (m per rad; 1 for prismatic joints).
    lever: Vec<f64>,
    /// lever_part[i]: the same bound for the grasped part's points only.
    lever_part: Vec<f64>,
    /// Object pairs disabled because they collided in every sample (names).
    always_colliding: Vec<(String, String)>,
    /// Moving-object pairs and the fraction of samples they collided in.
    sample_fractions: Vec<(String, String, f64)>,
    /// Farthest grasped-part point from the tip origin (m).
    part_radius: f64,
    /// The table top as the task states it (m) and the slab's half thickness (m).
    table_top: (f64, f64),
    /// Bounding spheres of the moving shapes: (body index, centre in the body frame, radius);
    /// the grasped part is one sphere on the last body.
    spheres: Vec<(usize, Point3<f64>, f64)>,
    /// The grasped part against the fixed part alone (the disassembly search's queries).
    pair: PartPair,
}

/// Converts a nalgebra isometry to parry's pose.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.into_inner();
    Pose::from_parts(
        Vec3::new(t.x, t.y, t.z),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

fn to_vec3(p: &Point3<f64>) -> Vec3 {
    Vec3::new(p.x, p.y, p.z)
}

fn aabb_distance(a: &Aabb, b: &Aabb) -> f64 {
    let dx = (b.mins.x - a.maxs.x).max(a.mins.x - b.maxs.x).max(0.0);
    let dy = (b.mins.y - a.maxs.y).max(a.mins.y - b.maxs.y).max(0.0);
    let dz = (b.mins.z - a.maxs.z).max(a.mins.z - b.maxs.z).max(0.0);
    (dx * dx + dy * dy + dz * dz).sqrt()
}

fn part_shapes(object: &str, part: &PartGeometry) -> Result<Vec<SharedShape>, SceneError> {
    part.collision_shapes().map_err(|e| match e {
        ShapeError::Degenerate { what, points } => SceneError::DegenerateShape {
            object: object.to_string(),
            what,
            points,
        },
        ShapeError::Empty => SceneError::NoGeometry {
            object: object.to_string(),
        },
    })
}

/// The arm's bodies as objects of the world and their URDF collision geometry as colliders
/// (a mesh as its convex hull; parry's cylinder turned from its y axis to URDF's z).
fn add_arm_colliders(
    robot: &RobotModel,
    objects: &mut Vec<(ObjKind, String)>,
    colliders: &mut Vec<Collider>,
) -> Result<(), SceneError> {
    for (bi, body) in robot.bodies.iter().enumerate() {
        let obj = objects.len();
        objects.push((ObjKind::Body(bi), format!("arm body '{}'", body.name)));
        for c in &body.collisions {
            let (shape, extra) = match &c.geometry {
                Geometry::Box { half_extents: h } => {
                    (SharedShape::cuboid(h.x, h.y, h.z), Pose::IDENTITY)
                }
                Geometry::Cylinder { radius, length } => (
                    SharedShape::cylinder(0.5 * length, *radius),
                    // parry's cylinder runs along y, URDF's along z.
                    Pose::from_rotation(Rot3::from_rotation_x(std::f64::consts::FRAC_PI_2)),
                ),
                Geometry::Sphere { radius } => (SharedShape::ball(*radius), Pose::IDENTITY),
                Geometry::Capsule { radius, length } => (
                    SharedShape::capsule_z(0.5 * length, *radius),
                    Pose::IDENTITY,
                ),
                Geometry::Mesh(m) => {
                    let pts: Vec<Vec3> = m.vertices.iter().map(to_vec3).collect();
                    let s = SharedShape::convex_hull(&pts).ok_or_else(|| {
                        SceneError::DegenerateShape {
                            object: format!("arm body '{}'", body.name),
                            what: m.source.clone(),
                            points: pts.len(),
                        }
                    })?;
                    (s, Pose::IDENTITY)
                }
            };
            colliders.push(Collider {
                shape,
                object: obj,
                frame: bi,
                local: to_pose(&c.origin) * extra,
            });
        }
    }
    Ok(())
}

/// Levers: per joint, a bound of the distance from its axis to any collider point it moves,
/// over all colliders and over the grasped part's (in the tip frame at `grasp`, frame
/// `part_frame`); and the part's radius about the tip.
fn levers(
    robot: &RobotModel,
    colliders: &[Collider],
    grasp: &Isometry3<f64>,
    part_frame: usize,
) -> (Vec<f64>, Vec<f64>, f64) {
    let link_len: Vec<f64> = robot
        .joints
        .iter()
        .map(|j| j.origin.translation.vector.norm())
        .collect();
    let dof = robot.dof();
    let tip_part = robot.tip_offset * grasp;
    let mut lever = vec![0.0f64; dof];
    let mut lever_part = vec![0.0f64; dof];
    let mut part_radius = 0.0f64;
    for c in colliders {
        let (body, local) = if c.frame == part_frame {
            (dof, to_pose(&tip_part) * c.local)
        } else if c.frame <= dof {
            (c.frame, c.local)
        } else {
            continue;
        };
        let bs = c.shape.compute_bounding_sphere(&local);
        let rad = bs.center().length() + bs.radius();
        if c.frame == part_frame {
            let bs_t = c.shape.compute_bounding_sphere(&to_pose(grasp));
            part_radius = part_radius.max(bs_t.center().length() + bs_t.radius());
        }
        for i in 0..body.min(dof) {
            let chain: f64 = link_len[i + 1..body].iter().sum();
            let l = match robot.joints[i].kind {
                JointKind::Prismatic => 1.0,
                _ => chain + rad,
            };
            lever[i] = lever[i].max(l);
            if c.frame == part_frame {
                lever_part[i] = lever_part[i].max(l);
            }
        }
    }
    (lever, lever_part, part_radius)
}

/// Bounding spheres for the configuration-dependent motion bound of `motion_free`: one per
/// arm collider on its body, and one about all of the grasped part's on the last body
/// (`tip_part`: the part's pose in it).
fn motion_spheres(
    colliders: &[Collider],
    dof: usize,
    part_frame: usize,
    tip_part: &Isometry3<f64>,
) -> Vec<(usize, Point3<f64>, f64)> {
    let mut spheres = Vec::new();
    let mut part_pts: Vec<(Point3<f64>, f64)> = Vec::new();
    for c in colliders {
        let bs = c.shape.compute_bounding_sphere(&c.local);
        let ctr = bs.center();
        let ctr = Point3::new(ctr.x, ctr.y, ctr.z);
        if c.frame == part_frame {
            part_pts.push((ctr, bs.radius()));
        } else if c.frame <= dof {
            spheres.push((c.frame, ctr, bs.radius()));
        }
    }
    if !part_pts.is_empty() {
        let n = part_pts.len() as f64;
        let centre = Point3::from(
            part_pts
                .iter()
                .map(|(p, _)| p.coords)
                .sum::<nalgebra::Vector3<f64>>()
                / n,
        );
        let r = part_pts
            .iter()
            .map(|(p, r)| (p - centre).norm() + r)
            .fold(0.0, f64::max);
        spheres.push((dof, tip_part * centre, r));
    }
    spheres
}

/// Which object pairs a motion check covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pairs {
    /// Every checked pair.
    All,
    /// Every pair but the grasped part against the fixed part: for motions whose part
    /// trajectory was checked against the fixed part on its own (the disassembly line, an
    /// exact translation checked by [`CollisionWorld::part_fixed_distance`]).
    ExceptPartFixed,
}

impl CollisionWorld {
    /// Builds the world for `robot` holding `grasped` (its geometry and name) at `grasp` (the
    /// part's pose in the tip frame; the NOMINAL grasp for planning), with `fixed` at
    /// `fixed_pose` (the ESTIMATED pose) on `table`. Samples `cfg.sample_configs`
    /// configurations (a fixed stream, independent of any plan seed) to find always-colliding
    /// pairs.
    pub fn new(
        robot: Arc<RobotModel>,
        (grasped, grasped_name): (&PartGeometry, &str),
        grasp: &Isometry3<f64>,
        (fixed, fixed_name): (&PartGeometry, &str),
        fixed_pose: &Isometry3<f64>,
        table: &TableSpec,
        cfg: &WorldConfig,
    ) -> Result<CollisionWorld, SceneError> {
        if !(cfg.touch_tolerance >= 0.0 && cfg.touch_tolerance < 1e-4) {
            return Err(SceneError::BadConfig {
                field: "touch_tolerance",
                value: cfg.touch_tolerance,
                reason: "must be in [0, 1e-4) m: it accepts resting contact, not overlap",
            });
        }
        if !(cfg.table_thickness > 0.0 && cfg.table_thickness.is_finite()) {
            return Err(SceneError::BadConfig {
                field: "table_thickness",
                value: cfg.table_thickness,
                reason: "must be a positive length (m)",
            });
        }
        let dof = robot.dof();
        let part_frame = dof + 1;
        let world_frame = dof + 2;
        let mut objects = Vec::new();
        let mut colliders = Vec::new();
        add_arm_colliders(&robot, &mut objects, &mut colliders)?;
        let part_obj = objects.len();
        objects.push((ObjKind::Part, format!("grasped part '{grasped_name}'")));
        let part_pieces = part_shapes(grasped_name, grasped)?;
        let fixed_pieces = part_shapes(fixed_name, fixed)?;
        let pair = PartPair::new(
            part_pieces.clone(),
            fixed_pieces.clone(),
            fixed_pose,
            cfg.touch_tolerance,
        );
        for s in part_pieces {
            colliders.push(Collider {
                shape: s,
                object: part_obj,
                frame: part_frame,
                local: Pose::IDENTITY,
            });
        }
        let fixed_obj = objects.len();
        objects.push((ObjKind::Fixed, format!("fixed part '{fixed_name}'")));
        for s in fixed_pieces {
            colliders.push(Collider {
                shape: s,
                object: fixed_obj,
                frame: world_frame,
                local: to_pose(fixed_pose),
            });
        }
        let table_obj = objects.len();
        objects.push((ObjKind::Table, "table".to_string()));
        let th = 0.5 * cfg.table_thickness;
        colliders.push(Collider {
            shape: SharedShape::cuboid(table.half_extents[0], table.half_extents[1], th),
            object: table_obj,
            frame: world_frame,
            local: Pose::from_translation(Vec3::new(
                table.center[0],
                table.center[1],
                table.z - th,
            )),
        });
        let static_colliders: Vec<usize> = (0..colliders.len())
            .filter(|&i| colliders[i].frame == world_frame)
            .collect();

        let tip_part = robot.tip_offset * grasp;
        let (lever, lever_part, part_radius) = levers(&robot, &colliders, grasp, part_frame);

        let spheres = motion_spheres(&colliders, dof, part_frame, &tip_part);
        let mut world = CollisionWorld {
            robot,
            objects,
            colliders,
            pairs: Vec::new(),
            groups: Vec::new(),
            static_colliders,
            grasp: *grasp,
            fixed_pose: *fixed_pose,
            touch_tolerance: cfg.touch_tolerance,
            lever,
            lever_part,
            always_colliding: Vec::new(),
            sample_fractions: Vec::new(),
            part_radius,
            table_top: (table.z, th),
            spheres,
            pair,
        };
        world.place_table();
        world.build_pairs(cfg.sample_configs);
        Ok(world)
    }

    /// Decide the checked pairs: rules of the module doc plus always-colliding sampling.
    fn build_pairs(&mut self, samples: usize) {
        let dof = self.robot.dof();
        let hand = dof; // the body the tip link belongs to
        let n_obj = self.objects.len();
        let mut obj_pairs: Vec<(usize, usize, bool, bool)> = Vec::new(); // (a, b, touch_ok, moving-moving)
        let mut candidates: Vec<(usize, usize)> = Vec::new(); // moving-moving pairs to sample
        for a in 0..n_obj {
            for b in a + 1..n_obj {
                let (ka, kb) = (self.objects[a].0, self.objects[b].0);
                use ObjKind::*;
                match (ka, kb) {
                    (Body(i), Body(j)) => {
                        let (lo, hi) = (i.min(j), i.max(j));
                        let knuckle = hi == lo + 2
                            && self.robot.joints[hi - 1].origin.translation.vector.norm() < 1e-9;
                        let dis = knuckle
                            || self
                                .robot
                                .disabled_collisions
                                .iter()
                                .any(|&(x, y)| (x == i && y == j) || (x == j && y == i));
                        if !dis {
                            candidates.push((a, b));
                        }
                    }
                    (Body(i), Part) | (Part, Body(i)) if i != hand => candidates.push((a, b)),
                    (Body(0), Fixed | Table) | (Fixed | Table, Body(0)) => {}
                    (Body(_), Fixed | Table) | (Fixed | Table, Body(_)) => {
                        obj_pairs.push((a, b, false, false))
                    }
                    (Part, Fixed | Table) | (Fixed | Table, Part) => {
                        obj_pairs.push((a, b, true, false))
                    }
                    _ => {}
                }
            }
        }
        // Temporarily check every candidate pair to count collisions at random samples.
        let mk = |a: usize,
                  b: usize,
                  touch_ok: bool,
                  self_pair: bool,
                  cols: &[Collider],
                  objs: &[(ObjKind, String)]| {
            let mut v = Vec::new();
            for (ia, ca) in cols.iter().enumerate() {
                if ca.object != a {
                    continue;
                }
                for (ib, cb) in cols.iter().enumerate() {
                    if cb.object == b {
                        let kinds = (objs[a].0, objs[b].0);
                        v.push(PairCheck {
                            a: ia as u32,
                            b: ib as u32,
                            touch_ok,
                            self_pair,
                            part_fixed: matches!(
                                kinds,
                                (ObjKind::Part, ObjKind::Fixed) | (ObjKind::Fixed, ObjKind::Part)
                            ),
                        });
                    }
                }
            }
            v
        };
        let mut counts = vec![0usize; candidates.len()];
        if samples > 0 {
            let tree = SeedTree::new(0x5E1F);
            let mut rng = tree.rng(Purpose::Planning, &[0xC011]);
            let mut s = self.scratch();
            let per: Vec<Vec<PairCheck>> = candidates
                .iter()
                .map(|&(a, b)| mk(a, b, false, true, &self.colliders, &self.objects))
                .collect();
            for _ in 0..samples {
                let q = self.robot.random_config(&mut rng);
                self.update(&q, &mut s);
                for (k, pcs) in per.iter().enumerate() {
                    if pcs.iter().any(|p| self.pair_colliding(p, &s)) {
                        counts[k] += 1;
                    }
                }
            }
        }
        let mut pairs = Vec::new();
        for (k, &(a, b)) in candidates.iter().enumerate() {
            if samples > 0 {
                self.sample_fractions.push((
                    self.objects[a].1.clone(),
                    self.objects[b].1.clone(),
                    counts[k] as f64 / samples as f64,
                ));
            }
            if samples > 0 && counts[k] == samples {
                self.always_colliding
                    .push((self.objects[a].1.clone(), self.objects[b].1.clone()));
            } else {
                pairs.extend(mk(a, b, false, true, &self.colliders, &self.objects));
            }
        }
        for (a, b, t, sp) in obj_pairs {
            pairs.extend(mk(a, b, t, sp, &self.colliders, &self.objects));
        }
        self.pairs = pairs;
        self.build_groups();
    }

    fn build_groups(&mut self) {
        let world_frame = self.robot.dof() + 2;
        let mut groups: Vec<PairGroup> = Vec::new();
        for (k, p) in self.pairs.iter().enumerate() {
            let ob = self.colliders[p.b as usize].object;
            let same = groups.last().is_some_and(|g| {
                g.a == p.a && self.colliders[self.pairs[g.start as usize].b as usize].object == ob
            });
            if same {
                if let Some(g) = groups.last_mut() {
                    g.end = k as u32 + 1;
                }
            } else {
                groups.push(PairGroup {
                    a: p.a,
                    start: k as u32,
                    end: k as u32 + 1,
                    static_aabb: None,
                });
            }
        }
        for g in &mut groups {
            let mut bb: Option<Aabb> = None;
            let mut all_static = true;
            for p in &self.pairs[g.start as usize..g.end as usize] {
                let c = &self.colliders[p.b as usize];
                if c.frame != world_frame {
                    all_static = false;
                    break;
                }
                let a = c.shape.compute_aabb(&c.local);
                bb = Some(match bb {
                    Some(x) => x.merged(&a),
                    None => a,
                });
            }
            g.static_aabb = if all_static { bb } else { None };
        }
        self.groups = groups;
    }

    /// A scratch buffer for this world's queries (allocate once, reuse).
    pub fn scratch(&self) -> WorldScratch {
        let n = self.colliders.len();
        let mut s = WorldScratch {
            frames: vec![Isometry3::identity(); self.robot.dof() + 1],
            poses: vec![Pose::IDENTITY; n],
            aabbs: vec![Aabb::new_invalid(); n],
            q: vec![0.0; self.robot.dof()],
        };
        for &i in &self.static_colliders {
            let c = &self.colliders[i];
            s.poses[i] = c.local;
            s.aabbs[i] = c.shape.compute_aabb(&c.local);
        }
        s
    }

    /// The robot this world was built for.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The grasp (part pose in the tip frame) the world attaches the part with.
    pub fn grasp(&self) -> &Isometry3<f64> {
        &self.grasp
    }

    /// The fixed part's pose in the world.
    pub fn fixed_pose(&self) -> &Isometry3<f64> {
        &self.fixed_pose
    }

    /// Moves the fixed part to `pose` (a new estimate or placement). Scratch buffers made
    /// before must be remade with [`CollisionWorld::scratch`].
    pub fn set_fixed_pose(&mut self, pose: &Isometry3<f64>) {
        self.fixed_pose = *pose;
        self.pair.set_fixed_pose(pose);
        let p = to_pose(pose);
        let fixed_obj = self
            .objects
            .iter()
            .position(|o| o.0 == ObjKind::Fixed)
            .unwrap_or(usize::MAX);
        for c in &mut self.colliders {
            if c.object == fixed_obj {
                c.local = p;
            }
        }
        self.place_table();
        self.build_groups();
    }

    /// The believed table top: the task's, lowered to the estimated fixed part's lowest point
    /// when the estimate sinks the part into the table. The real part stands on the table, so
    /// an estimate 2 mm too low means the robot believes the table 2 mm lower too; without
    /// this, a goal resting a few mm above the table (the U's arms) would be "in the table".
    fn place_table(&mut self) {
        let mut lowest = f64::INFINITY;
        for c in &self.colliders {
            if self.objects[c.object].0 == ObjKind::Fixed {
                lowest = lowest.min(c.shape.compute_aabb(&c.local).mins.z);
            }
        }
        let (top, th) = self.table_top;
        let z = top.min(lowest);
        for c in &mut self.colliders {
            if self.objects[c.object].0 == ObjKind::Table {
                c.local.translation.z = z - th;
            }
        }
    }

    /// The believed table top (m): see the module doc.
    pub fn table_top(&self) -> f64 {
        self.colliders
            .iter()
            .find(|c| self.objects[c.object].0 == ObjKind::Table)
            .map(|c| c.local.translation.z + self.table_top.1)
            .unwrap_or(self.table_top.0)
    }

    /// Object pairs disabled because they collided in every sampled configuration (names).
    pub fn always_colliding(&self) -> &[(String, String)] {
        &self.always_colliding
    }

    /// Every moving pair considered for self-collision with the fraction of the sampled
    /// configurations it collided in (1 means always: disabled).
    pub fn sample_fractions(&self) -> &[(String, String, f64)] {
        &self.sample_fractions
    }

    /// Bound of the distance from each joint's axis to any point it moves (m per rad, 1 for
    /// prismatic joints): no point moves more than `sum_i |dq_i| * lever[i]` for a straight
    /// joint-space motion by `dq`.
    pub fn levers(&self) -> &[f64] {
        &self.lever
    }

    /// Farthest point of the grasped part's collision geometry from the tip origin (m).
    pub fn part_radius(&self) -> f64 {
        self.part_radius
    }

    /// Upper bound of the motion of any grasped-part point for the joint-space motion `dq` (m).
    pub fn part_motion_bound(&self, dq: &[f64]) -> f64 {
        dq.iter()
            .zip(&self.lever_part)
            .map(|(d, l)| d.abs() * l)
            .sum()
    }

    /// The grasped part's pose in the world at `q` (with this world's grasp).
    pub fn part_pose(&self, q: &[f64]) -> Isometry3<f64> {
        self.robot.tip_pose(q) * self.grasp
    }

    /// Poses and AABBs of the moving colliders at `q`.
    fn update(&self, q: &[f64], s: &mut WorldScratch) {
        let dof = self.robot.dof();
        s.q.copy_from_slice(q);
        self.robot.forward(&s.q, &mut s.frames);
        let part = to_pose(&(s.frames[dof] * self.robot.tip_offset * self.grasp));
        for (i, c) in self.colliders.iter().enumerate() {
            let frame = if c.frame <= dof {
                to_pose(&s.frames[c.frame])
            } else if c.frame == dof + 1 {
                part
            } else {
                continue;
            };
            let p = frame * c.local;
            s.poses[i] = p;
            s.aabbs[i] = c.shape.compute_aabb(&p);
        }
    }

    fn pair_colliding(&self, p: &PairCheck, s: &WorldScratch) -> bool {
        let (a, b) = (p.a as usize, p.b as usize);
        if !s.aabbs[a].intersects(&s.aabbs[b]) {
            return false;
        }
        let (ca, cb) = (&self.colliders[a], &self.colliders[b]);
        let hit = query::intersection_test(&s.poses[a], &*ca.shape, &s.poses[b], &*cb.shape)
            .map(|r| r.intersecting)
            .unwrap_or(true);
        if !hit {
            return false;
        }
        if p.touch_ok {
            return self.penetration(p, s) > self.touch_tolerance;
        }
        true
    }

    /// Penetration depth of a pair (m, 0 when separated or touching).
    fn penetration(&self, p: &PairCheck, s: &WorldScratch) -> f64 {
        let (a, b) = (p.a as usize, p.b as usize);
        let (ca, cb) = (&self.colliders[a], &self.colliders[b]);
        match query::contact(&s.poses[a], &*ca.shape, &s.poses[b], &*cb.shape, 0.0) {
            Ok(Some(c)) => (-c.dist).max(0.0),
            Ok(None) => 0.0,
            Err(_) => f64::INFINITY,
        }
    }

    /// True when configuration `q` is free of collisions (resting contact of the part allowed):
    /// every group whose broad phase overlaps, every pair in it.
    pub fn is_free(&self, q: &[f64], s: &mut WorldScratch) -> bool {
        self.update(q, s);
        for g in &self.groups {
            if let Some(bb) = &g.static_aabb
                && !s.aabbs[g.a as usize].intersects(bb)
            {
                continue;
            }
            if self.pairs[g.start as usize..g.end as usize]
                .iter()
                .any(|p| self.pair_colliding(p, s))
            {
                return false;
            }
        }
        true
    }

    /// Names of the object pairs in collision at `q` (each pair once), for error messages.
    pub fn colliding_pairs(&self, q: &[f64], s: &mut WorldScratch) -> Vec<(String, String)> {
        self.update(q, s);
        let mut out: Vec<(String, String)> = Vec::new();
        for p in &self.pairs {
            if self.pair_colliding(p, s) {
                let na = &self.objects[self.colliders[p.a as usize].object].1;
                let nb = &self.objects[self.colliders[p.b as usize].object].1;
                if !out.iter().any(|(x, y)| x == na && y == nb) {
                    out.push((na.clone(), nb.clone()));
                }
            }
        }
        out
    }

    /// Minimum distance over the checked pairs at `q` (mm); 0 when touching, negative
    /// (minus the penetration depth, mm) when in collision.
    pub fn clearance_mm(&self, q: &[f64], s: &mut WorldScratch) -> f64 {
        self.update(q, s);
        let mut best = f64::INFINITY;
        for p in &self.pairs {
            let d = self.pair_distance(p, s, best.max(0.0));
            if d <= 0.0 && self.pair_colliding(p, s) {
                best = best.min(-self.penetration(p, s));
            } else {
                best = best.min(d.max(0.0));
            }
        }
        best * 1e3
    }

    fn pair_distance(&self, p: &PairCheck, s: &WorldScratch, cap: f64) -> f64 {
        let (a, b) = (p.a as usize, p.b as usize);
        let lb = aabb_distance(&s.aabbs[a], &s.aabbs[b]);
        if lb >= cap {
            return cap;
        }
        let (ca, cb) = (&self.colliders[a], &self.colliders[b]);
        query::distance(&s.poses[a], &*ca.shape, &s.poses[b], &*cb.shape)
            .map(|d| d.distance)
            .unwrap_or(0.0)
    }

    fn clearance_filtered(
        &self,
        q: &[f64],
        cap: f64,
        s: &mut WorldScratch,
        skip_part_fixed: bool,
    ) -> Option<Clearance> {
        self.update(q, s);
        let mut c = Clearance {
            env: cap,
            selfc: cap,
        };
        for g in &self.groups {
            let first = &self.pairs[g.start as usize];
            if skip_part_fixed && first.part_fixed {
                continue;
            }
            if let Some(bb) = &g.static_aabb {
                let cur = if first.self_pair { c.selfc } else { c.env };
                let lb = aabb_distance(&s.aabbs[g.a as usize], bb);
                if lb > 0.0 && lb >= cur {
                    continue;
                }
            }
            for p in &self.pairs[g.start as usize..g.end as usize] {
                let cur = if p.self_pair { c.selfc } else { c.env };
                let d = self.pair_distance(p, s, cur);
                // d = 0 is either a collision or an allowed resting contact.
                if d <= 0.0 && self.pair_colliding(p, s) {
                    return None;
                }
                let d = d.max(0.0);
                if p.self_pair {
                    c.selfc = c.selfc.min(d);
                } else {
                    c.env = c.env.min(d);
                }
            }
        }
        Some(c)
    }

    /// True when the straight joint-space motion from `qa` to `qb` is collision-free for the
    /// `pairs` asked, checked so that no point of any moving shape (grasped part included)
    /// travels more than `resolution` (m) between checks where the clearance is smaller than
    /// that; where the clearance `d` is larger, the check advances by the motion that `d`
    /// provably allows (conservative advancement: a point moves at most `sum_i |dq_i|
    /// lever_i`, and two moving shapes approach each other at most twice as fast).
    pub fn motion_free(
        &self,
        qa: &[f64],
        qb: &[f64],
        resolution: f64,
        pairs: Pairs,
        s: &mut WorldScratch,
        qbuf: &mut Vec<f64>,
    ) -> bool {
        let skip_part_fixed = pairs == Pairs::ExceptPartFixed;
        let n = qa.len();
        qbuf.resize(n, 0.0);
        // Motion bound over t in [0, 1] from the current t0 (see `step_bound`):
        // displacement(dt) <= a dt + b dt^2, with `a` from the current axis distances and
        // `b = (sum |dq|) (sum |dq_j| lever_j)` covering how those distances can grow.
        let mut sum_dq = 0.0;
        let mut m = 0.0;
        for i in 0..n {
            let d = (qb[i] - qa[i]).abs();
            sum_dq += d;
            m += d * self.lever[i];
        }
        let b = sum_dq * m;
        let mut t = 0.0f64;
        loop {
            for i in 0..n {
                qbuf[i] = qa[i] + (qb[i] - qa[i]) * t;
            }
            let remaining = m * (1.0 - t);
            let cap = (2.0 * remaining).max(resolution);
            let Some(c) = self.clearance_filtered(qbuf, cap, s, skip_part_fixed) else {
                return false;
            };
            if t >= 1.0 || m == 0.0 {
                return true;
            }
            let a = self.axis_bound(qa, qb, s);
            let solve = |d: f64| -> f64 {
                let disc = (a * a + 4.0 * b * d).sqrt();
                if a + disc > 0.0 {
                    2.0 * d / (a + disc)
                } else {
                    1.0
                }
            };
            let adv = c.env.min(0.5 * c.selfc).max(resolution);
            // Never step less than the global bound allows for `resolution`.
            let dt = solve(adv).max(resolution / m);
            t = (t + dt).min(1.0);
        }
    }

    /// Coefficients `(a, b)` of the bound `displacement(dt) <= a dt + b dt^2` of any point of
    /// the moving shapes when the straight motion `qa -> qb` advances from `t` to `t + dt`
    /// (t in [0, 1]): `a` from the axis distances at `q(t)`, `b = (sum |dq|)(sum |dq_j| lever_j)`.
    /// What [`CollisionWorld::motion_free`] steps by; public for tests.
    pub fn motion_bound_coefficients(
        &self,
        qa: &[f64],
        qb: &[f64],
        t: f64,
        s: &mut WorldScratch,
    ) -> (f64, f64) {
        let q: Vec<f64> = qa.iter().zip(qb).map(|(a, b)| a + (b - a) * t).collect();
        self.update(&q, s);
        let mut sum_dq = 0.0;
        let mut m = 0.0;
        for i in 0..qa.len() {
            let d = (qb[i] - qa[i]).abs();
            sum_dq += d;
            m += d * self.lever[i];
        }
        (self.axis_bound(qa, qb, s), sum_dq * m)
    }

    /// Speed bound `a` of the motion from the configuration last passed to `update` (frames in
    /// `s`) in the direction `qb - qa`: the largest over moving shapes of
    /// `sum_i |dq_i| (distance of the shape's bounding-sphere centre from joint i's axis +
    /// radius)` (1 per unit for prismatic joints).
    fn axis_bound(&self, qa: &[f64], qb: &[f64], s: &WorldScratch) -> f64 {
        let robot = &self.robot;
        let mut best = 0.0f64;
        for (body, ctr, r) in &self.spheres {
            let cw = s.frames[*body] * ctr;
            let mut sum = 0.0;
            for i in 0..*body {
                let d = (qb[i] - qa[i]).abs();
                if d == 0.0 {
                    continue;
                }
                let j = &robot.joints[i];
                let lever = match j.kind {
                    JointKind::Prismatic => 1.0,
                    _ => {
                        let f = &s.frames[i + 1];
                        let axis = f.rotation * j.axis.into_inner();
                        (cw - f.translation.vector).coords.cross(&axis).norm() + r
                    }
                };
                sum += d * lever;
            }
            best = best.max(sum);
        }
        best
    }

    /// Like [`CollisionWorld::motion_free`] but with plain discrete checks
    /// ([`CollisionWorld::is_free`]) every `resolution` (m) of the motion bound, no advancement
    /// by clearance: the brute-force check that verifies final paths. Returns the number of
    /// checks made, or `None` at the first colliding check.
    pub fn motion_free_discrete(
        &self,
        qa: &[f64],
        qb: &[f64],
        resolution: f64,
        s: &mut WorldScratch,
        qbuf: &mut Vec<f64>,
    ) -> Option<usize> {
        let n = qa.len();
        qbuf.resize(n, 0.0);
        let m: f64 = (0..n).map(|i| (qb[i] - qa[i]).abs() * self.lever[i]).sum();
        let steps = ((m / resolution).ceil() as usize).max(1);
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            for i in 0..n {
                qbuf[i] = qa[i] + (qb[i] - qa[i]) * t;
            }
            if !self.is_free(qbuf, s) {
                return None;
            }
        }
        Some(steps + 1)
    }

    /// The grasped part against the fixed part alone, the fixed part at its pose in this world.
    pub fn part_pair(&self) -> &PartPair {
        &self.pair
    }

    /// Distance between the grasped part at `part_world` and the fixed part (m), ignoring the
    /// arm, capped at `cap`; `None` when they penetrate deeper than the touch tolerance
    /// ([`PartPair::distance`]). Used by the disassembly search.
    pub fn part_fixed_distance(&self, part_world: &Isometry3<f64>, cap: f64) -> Option<f64> {
        self.pair.distance(part_world, cap)
    }

    /// The translation along `dir` (world, unit) after which the grasped part, starting at
    /// `part_world`, lies entirely beyond the fixed part ([`PartPair::slab_travel`], m).
    pub fn part_fixed_slab_travel(
        &self,
        part_world: &Isometry3<f64>,
        dir: &nalgebra::Unit<nalgebra::Vector3<f64>>,
    ) -> f64 {
        self.pair.slab_travel(part_world, dir)
    }

    /// First contact of the grasped part, translated from `part_world` along `dir` (world,
    /// unit) by up to `max_travel` (m), with the fixed part ([`PartPair::cast`]): the travel at
    /// impact, or `None` when the whole translation is free.
    pub fn part_fixed_cast(
        &self,
        part_world: &Isometry3<f64>,
        dir: &nalgebra::Unit<nalgebra::Vector3<f64>>,
        max_travel: f64,
    ) -> Option<f64> {
        self.pair.cast(part_world, dir, max_travel)
    }
}

impl super::TaskAssets {
    /// The collision world of these models in the cell of `spec` (its table, the parts'
    /// names) with the fixed part at `fixed_pose` (the estimate) and the grasped part held at
    /// `grasp` (the nominal grasp).
    pub fn world(
        &self,
        spec: &TaskSpec,
        fixed_pose: &Isometry3<f64>,
        grasp: &Isometry3<f64>,
        cfg: &WorldConfig,
    ) -> Result<CollisionWorld, SceneError> {
        CollisionWorld::new(
            self.robot.clone(),
            (&self.grasped, &spec.grasped.name),
            grasp,
            (&self.fixed, &spec.fixed.name),
            fixed_pose,
            &spec.table,
            cfg,
        )
    }
}
