//! URDF → [`RobotModel`]: the serial chain between two links, with fixed-joint links and side
//! branches merged into the moving bodies, their combined inertia, and their collision geometry.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::error::{RobotError, RobotWarning};
use super::model::{
    Body, CollisionGeom, Geometry, Inertial, Joint, JointKind, LinkMesh, RobotModel,
};

/// Resolves mesh filenames as written in a URDF (`package://NAME/rest`, `file:///abs`,
/// absolute or relative paths) to files on disk.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PackageResolver {
    /// Directory of the URDF file: relative filenames are resolved against it.
    pub urdf_dir: Option<PathBuf>,
    /// `package://NAME/...` → this directory joined with the rest.
    pub packages: BTreeMap<String, PathBuf>,
}

impl PackageResolver {
    /// The path a URDF filename refers to, or a message saying which package or directory is
    /// missing.
    pub fn resolve(&self, filename: &str) -> Result<PathBuf, String> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (name, path) = rest.split_once('/').unwrap_or((rest, ""));
            match self.packages.get(name) {
                Some(dir) => Ok(dir.join(path)),
                None => Err(format!(
                    "package '{name}' is not mapped (known: {}); add `{name} = \"DIR\"` to the robot's packages",
                    if self.packages.is_empty() {
                        "none".to_string()
                    } else {
                        self.packages.keys().cloned().collect::<Vec<_>>().join(", ")
                    }
                )),
            }
        } else if let Some(abs) = filename.strip_prefix("file://") {
            Ok(PathBuf::from(abs))
        } else {
            let p = Path::new(filename);
            if p.is_absolute() {
                Ok(p.to_path_buf())
            } else {
                match &self.urdf_dir {
                    Some(d) => Ok(d.join(p)),
                    None => Ok(p.to_path_buf()),
                }
            }
        }
    }

    /// Reads the file a URDF filename refers to; usable as the `files` argument of
    /// [`RobotModel::from_urdf_str`] (`&|f| resolver.read(f)`).
    pub fn read(&self, filename: &str) -> Result<Vec<u8>, String> {
        let path = self.resolve(filename)?;
        std::fs::read(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))
    }
}

/// Pose of a URDF `<origin>` as an isometry (xyz in m, rpy extrinsic X-Y-Z in rad).
fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

fn is_actuated(t: &urdf_rs::JointType) -> bool {
    matches!(
        t,
        urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic
    )
}

fn parse(xml: &str, source: &str) -> Result<urdf_rs::Robot, RobotError> {
    // serde-xml-rs can panic deep inside on some malformed inputs; never let that escape.
    let parsed = std::panic::catch_unwind(|| urdf_rs::read_from_string(xml));
    match parsed {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(RobotError::Xml {
            source_name: source.to_string(),
            message: e.to_string(),
        }),
        Err(_) => Err(RobotError::Xml {
            source_name: source.to_string(),
            message: "the XML parser gave up on this input".to_string(),
        }),
    }
}

/// The URDF's tree: parent joint of every link and child joints of every link.
struct Tree<'a> {
    robot: &'a urdf_rs::Robot,
    link_index: HashMap<&'a str, usize>,
    /// Joint index whose child is link i.
    parent_joint: Vec<Option<usize>>,
    /// Joint indices whose parent is link i.
    child_joints: Vec<Vec<usize>>,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot, source: &str) -> Result<Self, RobotError> {
        let mut link_index = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(RobotError::NotSerial {
                    source_name: source.to_string(),
                    reason: format!("link '{}' is defined twice", l.name),
                });
            }
        }
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut child_joints = vec![Vec::new(); robot.links.len()];
        for (j, joint) in robot.joints.iter().enumerate() {
            let missing = |name: &str| RobotError::NotSerial {
                source_name: source.to_string(),
                reason: format!("joint '{}' refers to undefined link '{name}'", joint.name),
            };
            let p = *link_index
                .get(joint.parent.link.as_str())
                .ok_or_else(|| missing(&joint.parent.link))?;
            let c = *link_index
                .get(joint.child.link.as_str())
                .ok_or_else(|| missing(&joint.child.link))?;
            if let Some(other) = parent_joint[c] {
                return Err(RobotError::NotSerial {
                    source_name: source.to_string(),
                    reason: format!(
                        "link '{}' is the child of two joints ('{}' and '{}'), so the URDF is not a tree",
                        joint.child.link, robot.joints[other].name, joint.name
                    ),
                });
            }
            parent_joint[c] = Some(j);
            child_joints[p].push(j);
        }
        let tree = Tree {
            robot,
            link_index,
            parent_joint,
            child_joints,
        };
        // Cycle check: every link's ancestor walk must end within links.len() steps.
        for i in 0..robot.links.len() {
            let mut cur = i;
            let mut steps = 0;
            while let Some(j) = tree.parent_joint[cur] {
                cur = tree.link_index[robot.joints[j].parent.link.as_str()];
                steps += 1;
                if steps > robot.links.len() {
                    return Err(RobotError::NotSerial {
                        source_name: source.to_string(),
                        reason: format!("link '{}' is on a cycle of joints", robot.links[i].name),
                    });
                }
            }
        }
        Ok(tree)
    }

    fn parent_link(&self, link: usize) -> Option<usize> {
        self.parent_joint[link].map(|j| self.link_index[self.robot.joints[j].parent.link.as_str()])
    }

    fn child_link(&self, joint: usize) -> usize {
        self.link_index[self.robot.joints[joint].child.link.as_str()]
    }

    fn find(&self, name: &str, role: &'static str, source: &str) -> Result<usize, RobotError> {
        self.link_index
            .get(name)
            .copied()
            .ok_or_else(|| RobotError::UnknownLink {
                source_name: source.to_string(),
                role,
                name: name.to_string(),
                candidates: closest_names(name, self.robot.links.iter().map(|l| l.name.as_str())),
            })
    }
}

/// Levenshtein distance (case-insensitive), for "did you mean" lists.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.to_lowercase().chars().collect();
    let b: Vec<char> = b.to_lowercase().chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for i in 1..=a.len() {
        cur[0] = i;
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// Up to five names closest to `name`: names containing it first, then by edit distance.
fn closest_names<'a>(name: &str, names: impl Iterator<Item = &'a str>) -> Vec<String> {
    let lower = name.to_lowercase();
    let mut scored: Vec<(usize, &str)> = names
        .map(|n| {
            let contains = n.to_lowercase().contains(&lower) && !lower.is_empty();
            (
                if contains {
                    0
                } else {
                    1 + edit_distance(name, n)
                },
                n,
            )
        })
        .collect();
    scored.sort();
    scored
        .into_iter()
        .take(5)
        .map(|(_, n)| n.to_string())
        .collect()
}

/// Accumulates mass properties in a body frame (parallel-axis theorem).
#[derive(Default)]
struct InertiaSum {
    mass: f64,
    first_moment: Vector3<f64>,
    /// Sum of rotated inertias about each link's own centre of mass plus m (|c|^2 I - c c^T)
    /// about the body origin.
    about_origin: Matrix3<f64>,
}

impl InertiaSum {
    fn add(&mut self, link_in_body: &Isometry3<f64>, inertial: &urdf_rs::Inertial) {
        let m = inertial.mass.value;
        if m <= 0.0 || !m.is_finite() {
            return;
        }
        let i = &inertial.inertia;
        let local = Matrix3::new(
            i.ixx, i.ixy, i.ixz, //
            i.ixy, i.iyy, i.iyz, //
            i.ixz, i.iyz, i.izz,
        );
        let frame = link_in_body * pose(&inertial.origin);
        let r = frame.rotation.to_rotation_matrix();
        let c = frame.translation.vector;
        self.mass += m;
        self.first_moment += m * c;
        self.about_origin += r.matrix() * local * r.matrix().transpose()
            + m * (Matrix3::identity() * c.norm_squared() - c * c.transpose());
    }

    fn finish(&self) -> Option<Inertial> {
        if self.mass <= 0.0 {
            return None;
        }
        let c = self.first_moment / self.mass;
        let about_com = self.about_origin
            - self.mass * (Matrix3::identity() * c.norm_squared() - c * c.transpose());
        Some(Inertial {
            mass: self.mass,
            com: Point3::from(c),
            inertia: 0.5 * (about_com + about_com.transpose()),
        })
    }
}

type MeshCache = HashMap<(String, [u64; 3]), Result<Arc<LinkMesh>, String>>;

fn load_mesh(
    filename: &str,
    scale: [f64; 3],
    files: &dyn Fn(&str) -> Result<Vec<u8>, String>,
) -> Result<Arc<LinkMesh>, String> {
    let lower = filename.to_lowercase();
    if !lower.ends_with(".stl") {
        return Err("only STL collision meshes are supported; convert it to STL".to_string());
    }
    let bytes = files(filename)?;
    let mut cursor = std::io::Cursor::new(bytes);
    let stl = stl_io::read_stl(&mut cursor).map_err(|e| format!("not a readable STL: {e}"))?;
    let vertices: Vec<Point3<f64>> = stl
        .vertices
        .iter()
        .map(|v| {
            Point3::new(
                f64::from(v[0]) * scale[0],
                f64::from(v[1]) * scale[1],
                f64::from(v[2]) * scale[2],
            )
        })
        .collect();
    let n = vertices.len();
    let mut triangles = Vec::with_capacity(stl.faces.len());
    for f in &stl.faces {
        let [a, b, c] = f.vertices;
        if a >= n || b >= n || c >= n {
            return Err("a triangle refers to a vertex that does not exist".to_string());
        }
        triangles.push([a as u32, b as u32, c as u32]);
    }
    if triangles.is_empty() {
        return Err("the STL has no triangles".to_string());
    }
    Ok(Arc::new(LinkMesh {
        source: filename.to_string(),
        vertices,
        triangles,
    }))
}

fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

/// The links below the base link `base_i` in pre-order; each one not on the chain joins the
/// body of its parent in `body_of` (its joints held at zero) at its pose in that body.
#[allow(clippy::type_complexity)]
fn join_side_branches(
    robot: &urdf_rs::Robot,
    tree: &Tree,
    base_i: usize,
    body_of: &mut [Option<(usize, Isometry3<f64>)>],
) -> Vec<usize> {
    let mut stack: Vec<usize> = vec![base_i];
    let mut order = Vec::new();
    while let Some(l) = stack.pop() {
        order.push(l);
        for &j in &tree.child_joints[l] {
            stack.push(tree.child_link(j));
        }
    }
    for &l in &order {
        if body_of[l].is_some() {
            continue;
        }
        // The parent was visited before (pre-order), so it has its body.
        let (Some(j), Some(p)) = (tree.parent_joint[l], tree.parent_link(l)) else {
            continue;
        };
        if let Some((b, t)) = body_of[p] {
            body_of[l] = Some((b, t * pose(&robot.joints[j].origin)));
        }
    }
    order
}

/// The joints (indices) from the base link `base_i` down to the tip link `tip_i` of the
/// URDF's tree, in order; an error naming the tip's ancestors when it is not below the base.
fn chain_path(
    robot: &urdf_rs::Robot,
    tree: &Tree,
    (base_i, tip_i): (usize, usize),
    (base, tip): (&str, &str),
    source: &str,
) -> Result<Vec<usize>, RobotError> {
    let mut path = Vec::new();
    let mut cur = tip_i;
    let mut ancestors = Vec::new();
    while cur != base_i {
        match tree.parent_joint[cur] {
            Some(j) => {
                path.push(j);
                cur = tree.link_index[robot.joints[j].parent.link.as_str()];
                ancestors.push(robot.links[cur].name.clone());
            }
            None => {
                return Err(RobotError::TipNotDownstream {
                    source_name: source.to_string(),
                    base: base.to_string(),
                    tip: tip.to_string(),
                    tip_ancestors: ancestors,
                });
            }
        }
    }
    path.reverse();
    Ok(path)
}

/// The geometry of one URDF collision element, a mesh read through `files` once per file
/// and scale (`cache`); a mesh that cannot be read is `Err((file, why))`.
fn collision_geometry(
    geometry: &urdf_rs::Geometry,
    cache: &mut MeshCache,
    files: &dyn Fn(&str) -> Result<Vec<u8>, String>,
) -> Result<Geometry, (String, String)> {
    Ok(match geometry {
        urdf_rs::Geometry::Box { size } => Geometry::Box {
            half_extents: Vector3::new(size[0], size[1], size[2]) * 0.5,
        },
        urdf_rs::Geometry::Cylinder { radius, length } => Geometry::Cylinder {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Geometry::Capsule {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Sphere { radius } => Geometry::Sphere { radius: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let s = scale.map(|s| s.0).unwrap_or([1.0; 3]);
            let key = (filename.clone(), s.map(f64::to_bits));
            let loaded = cache
                .entry(key)
                .or_insert_with(|| load_mesh(filename, s, files))
                .clone();
            match loaded {
                Ok(m) => Geometry::Mesh(m),
                Err(reason) => return Err((filename.clone(), reason)),
            }
        }
    })
}

impl RobotModel {
    /// Builds the serial chain from `base` to `tip` of the URDF text `xml` (`source` names it in
    /// messages). `files` reads a mesh filename as written in the URDF (see
    /// [`PackageResolver::read`]). Collision meshes that cannot be read are skipped with a
    /// [`RobotWarning::MissingMesh`]; everything else that is wrong is a [`RobotError`].
    pub fn from_urdf_str(
        xml: &str,
        source: &str,
        base: &str,
        tip: &str,
        files: &dyn Fn(&str) -> Result<Vec<u8>, String>,
    ) -> Result<(RobotModel, Vec<RobotWarning>), RobotError> {
        let robot = parse(xml, source)?;
        let tree = Tree::new(&robot, source)?;
        let base_i = tree.find(base, "base", source)?;
        let tip_i = tree.find(tip, "tip", source)?;
        let src = || source.to_string();

        let path = chain_path(&robot, &tree, (base_i, tip_i), (base, tip), source)?;

        // Which body each link of the base's subtree belongs to, and its pose in that body.
        let mut body_of: Vec<Option<(usize, Isometry3<f64>)>> = vec![None; robot.links.len()];
        body_of[base_i] = Some((0, Isometry3::identity()));
        let mut joints = Vec::new();
        let mut body_links: Vec<usize> = vec![base_i];
        let mut pending = Isometry3::identity(); // fixed transforms since the last body frame
        for &j in &path {
            let uj = &robot.joints[j];
            let child = tree.child_link(j);
            match uj.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending *= pose(&uj.origin);
                    body_of[child] = Some((body_links.len() - 1, pending));
                }
                urdf_rs::JointType::Revolute
                | urdf_rs::JointType::Continuous
                | urdf_rs::JointType::Prismatic => {
                    if let Some(m) = &uj.mimic {
                        return Err(RobotError::MimicInChain {
                            source_name: src(),
                            joint: uj.name.clone(),
                            mimicked: m.joint.clone(),
                        });
                    }
                    joints.push(convert_joint(uj, pending * pose(&uj.origin), source)?);
                    pending = Isometry3::identity();
                    body_of[child] = Some((body_links.len(), Isometry3::identity()));
                    body_links.push(child);
                }
                ref other => {
                    return Err(RobotError::NotSerial {
                        source_name: src(),
                        reason: format!(
                            "joint '{}' is of type {other:?}, which fitbench cannot actuate",
                            uj.name
                        ),
                    });
                }
            }
        }
        if joints.is_empty() {
            return Err(RobotError::ZeroDof {
                source_name: src(),
                base: base.to_string(),
                tip: tip.to_string(),
            });
        }
        let tip_offset = pending;

        // Side branches: every other link below the base joins the body of its chain ancestor,
        // with its joints held at zero.
        let order = join_side_branches(&robot, &tree, base_i, &mut body_of);

        // Bodies: merged inertia and collision geometry.
        let mut sums: Vec<InertiaSum> = (0..body_links.len())
            .map(|_| InertiaSum::default())
            .collect();
        let mut members: Vec<Vec<String>> = vec![Vec::new(); body_links.len()];
        let mut collisions: Vec<Vec<CollisionGeom>> = vec![Vec::new(); body_links.len()];
        let mut warnings = Vec::new();
        let mut cache: MeshCache = HashMap::new();
        for &l in &order {
            let Some((b, t)) = body_of[l] else { continue };
            let link = &robot.links[l];
            members[b].push(link.name.clone());
            sums[b].add(&t, &link.inertial);
            for c in &link.collision {
                let origin = t * pose(&c.origin);
                let geometry = match collision_geometry(&c.geometry, &mut cache, files) {
                    Ok(g) => g,
                    Err((file, reason)) => {
                        warnings.push(RobotWarning::MissingMesh {
                            link: link.name.clone(),
                            file,
                            reason,
                        });
                        continue;
                    }
                };
                collisions[b].push(CollisionGeom {
                    link: link.name.clone(),
                    origin,
                    geometry,
                });
            }
        }
        let mut bodies = Vec::with_capacity(body_links.len());
        for (b, ((sum, links), cols)) in sums.iter().zip(members).zip(collisions).enumerate() {
            let inertial = sum.finish();
            if b > 0 && inertial.is_none() {
                let name = robot.links[body_links[b]].name.clone();
                return Err(RobotError::NoInertial {
                    source_name: src(),
                    joint: joints[b - 1].name.clone(),
                    link: name,
                    links,
                    mass: sum.mass,
                });
            }
            bodies.push(Body {
                name: robot.links[body_links[b]].name.clone(),
                links,
                inertial,
                collisions: cols,
            });
        }
        let disabled_collisions = (0..bodies.len() - 1).map(|i| (i, i + 1)).collect();
        Ok((
            RobotModel {
                name: robot.name.clone(),
                base_link: base.to_string(),
                tip_link: tip.to_string(),
                joints,
                bodies,
                tip_offset,
                disabled_collisions,
            },
            warnings,
        ))
    }

    /// Reads a URDF file and builds the chain from `base` to `tip`, resolving relative mesh
    /// paths against the file's directory and `package://NAME` through `packages`.
    pub fn from_urdf_file(
        path: &Path,
        base: &str,
        tip: &str,
        packages: &BTreeMap<String, PathBuf>,
    ) -> Result<(RobotModel, Vec<RobotWarning>), RobotError> {
        let source = path.display().to_string();
        let xml = std::fs::read_to_string(path).map_err(|e| RobotError::Xml {
            source_name: source.clone(),
            message: format!("cannot read the file: {e}"),
        })?;
        let resolver = PackageResolver {
            urdf_dir: path.parent().map(Path::to_path_buf),
            packages: packages.clone(),
        };
        Self::from_urdf_str(&xml, &source, base, tip, &|f| resolver.read(f))
    }
}

fn convert_joint(
    uj: &urdf_rs::Joint,
    origin: Isometry3<f64>,
    source: &str,
) -> Result<Joint, RobotError> {
    let bad = |field: &'static str, value: String, fix: &'static str| RobotError::BadJoint {
        source_name: source.to_string(),
        joint: uj.name.clone(),
        field,
        value,
        fix,
    };
    let a = Vector3::new(uj.axis.xyz[0], uj.axis.xyz[1], uj.axis.xyz[2]);
    let axis = Unit::try_new(a, 1e-9).ok_or_else(|| {
        bad(
            "axis",
            format!("{:?}", uj.axis.xyz.0),
            "give the joint a non-zero <axis xyz>",
        )
    })?;
    let kind = match uj.joint_type {
        urdf_rs::JointType::Revolute => JointKind::Revolute,
        urdf_rs::JointType::Continuous => JointKind::Continuous,
        _ => JointKind::Prismatic,
    };
    let l = &uj.limit;
    let (lower, upper) = if kind == JointKind::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
            return Err(bad(
                "limit.lower/upper",
                format!("{} / {}", l.lower, l.upper),
                "give <limit lower=.. upper=..> with lower < upper",
            ));
        }
        (l.lower, l.upper)
    };
    if !positive(l.effort) {
        return Err(bad(
            "limit.effort",
            l.effort.to_string(),
            "give <limit effort=..> > 0 (N m or N): fitbench drives the joint by torque",
        ));
    }
    if !positive(l.velocity) {
        return Err(bad(
            "limit.velocity",
            l.velocity.to_string(),
            "give <limit velocity=..> > 0 (rad/s or m/s)",
        ));
    }
    let (damping, friction) = uj
        .dynamics
        .as_ref()
        .map(|d| (d.damping, d.friction))
        .unwrap_or((0.0, 0.0));
    if !(damping.is_finite() && damping >= 0.0 && friction.is_finite() && friction >= 0.0) {
        return Err(bad(
            "dynamics",
            format!("damping {damping}, friction {friction}"),
            "damping and friction must be finite and >= 0",
        ));
    }
    Ok(Joint {
        name: uj.name.clone(),
        kind,
        origin,
        axis,
        lower,
        upper,
        effort: l.effort,
        velocity: l.velocity,
        damping,
        friction,
    })
}

/// Guesses the chain of a URDF: the base is its root link; the tip is the end of the longest
/// chain of actuated (non-mimic) joints, extended through a unique run of fixed joints (a palm
/// or tool frame). Errors when there is not exactly one root or the longest chain is not unique.
pub fn guess_chain(xml: &str) -> Result<(String, String), RobotError> {
    let source = "URDF";
    let robot = parse(xml, source)?;
    let tree = Tree::new(&robot, source)?;
    let roots: Vec<usize> = (0..robot.links.len())
        .filter(|&i| tree.parent_joint[i].is_none())
        .collect();
    if roots.len() != 1 {
        return Err(RobotError::AmbiguousChain {
            source_name: source.to_string(),
            reason: format!("the URDF has {} root links, not one", roots.len()),
            candidates: roots.iter().map(|&i| robot.links[i].name.clone()).collect(),
        });
    }
    let root = roots[0];
    // Depth in actuated joints; the chain may not pass through a mimic joint.
    let mut depth = vec![None::<usize>; robot.links.len()];
    depth[root] = Some(0);
    let mut stack = vec![root];
    let mut best = 0;
    let mut ends: Vec<usize> = Vec::new();
    while let Some(l) = stack.pop() {
        let d = depth[l].unwrap_or(0);
        for &j in &tree.child_joints[l] {
            let uj = &robot.joints[j];
            if uj.mimic.is_some() {
                continue;
            }
            let c = tree.child_link(j);
            let dc = d + usize::from(is_actuated(&uj.joint_type));
            depth[c] = Some(dc);
            if is_actuated(&uj.joint_type) {
                if dc > best {
                    best = dc;
                    ends.clear();
                }
                if dc == best {
                    ends.push(c);
                }
            }
            stack.push(c);
        }
    }
    if best == 0 {
        return Err(RobotError::AmbiguousChain {
            source_name: source.to_string(),
            reason: "the URDF has no actuated joint".to_string(),
            candidates: vec![],
        });
    }
    // Extend each end through a unique run of fixed joints.
    let mut tips: Vec<usize> = ends
        .iter()
        .map(|&e| {
            let mut cur = e;
            loop {
                let kids = &tree.child_joints[cur];
                if kids.len() == 1 && robot.joints[kids[0]].joint_type == urdf_rs::JointType::Fixed
                {
                    cur = tree.child_link(kids[0]);
                } else {
                    break cur;
                }
            }
        })
        .collect();
    tips.sort();
    tips.dedup();
    if tips.len() != 1 {
        let mut names: Vec<String> = tips.iter().map(|&i| robot.links[i].name.clone()).collect();
        names.sort();
        return Err(RobotError::AmbiguousChain {
            source_name: source.to_string(),
            reason: format!(
                "{} chains have the most actuated joints ({best})",
                names.len()
            ),
            candidates: names,
        });
    }
    Ok((
        robot.links[root].name.clone(),
        robot.links[tips[0]].name.clone(),
    ))
}
