//! The narrow phase's query dispatcher: parry's own, plus a cached separating axis.
//!
//! A part inside a bore lies within the bounding box of most of the bore's convex pieces, so
//! parry runs GJK every physics step for dozens of piece pairs that are millimetres apart, and
//! GJK on those separated pairs is most of the narrow phase in contact (`docs/decisions.md`,
//! "The narrow phase's separation cache"). When GJK finds a pair separated it stores the
//! separating direction in the pair's manifold (`local_n1`). [`SeparationCache`] tests that
//! direction first: two support points and a dot product. If the gap along it still exceeds
//! the prediction distance, the pair is provably farther apart than that (a separating axis
//! bounds the distance from below), so GJK would return "no contact" too, and the manifold is
//! left as it is: empty, with the cached direction. Otherwise parry's own code runs unchanged.
//! Contacts are therefore the ones parry computes; only the direction GJK starts from on a
//! later step can differ (the cached separating axis instead of the newest), which changes
//! nothing but rounding.

use rapier3d_f64::geometry::{ContactData, ContactManifoldData};
use rapier3d_f64::glamx::DVec3;
use rapier3d_f64::parry::math::{Pose, Real};
use rapier3d_f64::parry::query::details::{
    NormalConstraints, contact_manifolds_composite_shape_composite_shape,
    contact_manifolds_composite_shape_shape,
};
use rapier3d_f64::parry::query::{
    ClosestPoints, Contact, ContactManifold, ContactManifoldsWorkspace, DefaultQueryDispatcher,
    NonlinearRigidMotion, PersistentQueryDispatcher, QueryDispatcher, ShapeCastHit,
    ShapeCastOptions, ShapeDistance, ShapeIntersection, Unsupported,
};
use rapier3d_f64::parry::shape::{Shape, ShapeType};

/// parry's [`DefaultQueryDispatcher`] with a separating-axis test before GJK on convex pairs
/// that were apart at the last step (see the module doc).
#[derive(Debug, Clone, Copy, Default)]
pub struct SeparationCache;

type Manifold = ContactManifold<ContactManifoldData, ContactData>;

/// True when the pair is provably separated by more than `prediction` along the manifold's
/// cached separating direction (frame of shape 1, pointing from shape 1 to shape 2).
fn still_apart(
    pos12: &Pose,
    g1: &dyn Shape,
    g2: &dyn Shape,
    prediction: Real,
    manifold: &Manifold,
) -> bool {
    if !manifold.points.is_empty() {
        return false;
    }
    let dir: DVec3 = manifold.local_n1;
    let n2 = dir.length_squared();
    if !(n2 > 0.5 && n2 < 2.0) {
        return false;
    }
    let (Some(s1), Some(s2)) = (g1.as_support_map(), g2.as_support_map()) else {
        return false;
    };
    // Rounded shapes are support maps of their core plus a radius: leave them to parry.
    let r1 = g1.as_polygonal_feature_map().map(|(_, r)| r);
    let r2 = g2.as_polygonal_feature_map().map(|(_, r)| r);
    if r1 != Some(0.0) || r2 != Some(0.0) {
        return false;
    }
    let p1 = s1.local_support_point(dir);
    let d2 = pos12.rotation.inverse() * -dir;
    let p2 = *pos12 * s2.local_support_point(d2);
    let gap = dir.dot(p2) - dir.dot(p1);
    // Normalise by |dir| (GJK's direction is unit up to rounding).
    gap / n2.sqrt() > prediction
}

impl QueryDispatcher for SeparationCache {
    fn intersection_test(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
    ) -> Result<ShapeIntersection, Unsupported> {
        DefaultQueryDispatcher.intersection_test(pos12, g1, g2)
    }

    fn distance(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
    ) -> Result<ShapeDistance, Unsupported> {
        DefaultQueryDispatcher.distance(pos12, g1, g2)
    }

    fn contact(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
    ) -> Result<Option<Contact>, Unsupported> {
        DefaultQueryDispatcher.contact(pos12, g1, g2, prediction)
    }

    fn closest_points(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        max_dist: Real,
    ) -> Result<ClosestPoints, Unsupported> {
        DefaultQueryDispatcher.closest_points(pos12, g1, g2, max_dist)
    }

    fn cast_shapes(
        &self,
        pos12: &Pose,
        local_vel12: DVec3,
        g1: &dyn Shape,
        g2: &dyn Shape,
        options: ShapeCastOptions,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        DefaultQueryDispatcher.cast_shapes(pos12, local_vel12, g1, g2, options)
    }

    fn cast_shapes_nonlinear(
        &self,
        motion1: &NonlinearRigidMotion,
        g1: &dyn Shape,
        motion2: &NonlinearRigidMotion,
        g2: &dyn Shape,
        start_time: Real,
        end_time: Real,
        stop_at_penetration: bool,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        DefaultQueryDispatcher.cast_shapes_nonlinear(
            motion1,
            g1,
            motion2,
            g2,
            start_time,
            end_time,
            stop_at_penetration,
        )
    }
}

impl PersistentQueryDispatcher<ContactManifoldData, ContactData> for SeparationCache {
    fn contact_manifolds(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
        manifolds: &mut Vec<Manifold>,
        workspace: &mut Option<ContactManifoldsWorkspace>,
    ) -> Result<(), Unsupported> {
        // Compounds are walked here, with `self` as the dispatcher of their pieces, so every
        // piece pair passes through `contact_manifold_convex_convex` below. Everything else
        // (meshes, height fields, voxels, single convex pairs) is parry's own dispatch.
        let special = |t: ShapeType| {
            matches!(
                t,
                ShapeType::TriMesh | ShapeType::HeightField | ShapeType::Voxels
            )
        };
        if special(g1.shape_type()) || special(g2.shape_type()) {
            return DefaultQueryDispatcher
                .contact_manifolds(pos12, g1, g2, prediction, manifolds, workspace);
        }
        match (g1.as_composite_shape(), g2.as_composite_shape()) {
            (Some(c1), Some(c2)) => {
                contact_manifolds_composite_shape_composite_shape(
                    self, pos12, c1, c2, prediction, manifolds, workspace,
                );
                Ok(())
            }
            (Some(c1), None) => {
                contact_manifolds_composite_shape_shape(
                    self, pos12, c1, g2, prediction, manifolds, workspace, false,
                );
                Ok(())
            }
            (None, Some(c2)) => {
                contact_manifolds_composite_shape_shape(
                    self,
                    &pos12.inverse(),
                    c2,
                    g1,
                    prediction,
                    manifolds,
                    workspace,
                    true,
                );
                Ok(())
            }
            (None, None) => {
                if manifolds.is_empty() {
                    manifolds.push(ContactManifold::new());
                }
                self.contact_manifold_convex_convex(
                    pos12,
                    g1,
                    g2,
                    None,
                    None,
                    prediction,
                    &mut manifolds[0],
                )
            }
        }
    }

    fn contact_manifold_convex_convex(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        normal_constraints1: Option<&dyn NormalConstraints>,
        normal_constraints2: Option<&dyn NormalConstraints>,
        prediction: Real,
        manifold: &mut Manifold,
    ) -> Result<(), Unsupported> {
        if still_apart(pos12, g1, g2, prediction, manifold) {
            return Ok(());
        }
        DefaultQueryDispatcher.contact_manifold_convex_convex(
            pos12,
            g1,
            g2,
            normal_constraints1,
            normal_constraints2,
            prediction,
            manifold,
        )
    }
}
