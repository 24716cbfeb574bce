//! Signed distances between the collision shapes of two frames (parry3d-f64).
//!
//! Every shape is stored as a *core* plus a radius: a sphere is a point plus its radius, a
//! capsule a segment plus its radius, a box a smaller box plus a border radius (its edges are
//! rounded by that radius), a cylinder likewise. GJK on the cores gives the closest points
//! `c_a`, `c_b` and the unit normal n (from a to b); then
//!
//! ```text
//! d = |c_b − c_a| − r_a − r_b,   w_a = c_a + r_a n,   w_b = c_b − r_b n .
//! ```
//!
//! So shallow penetrations (up to the radii) are resolved by GJK alone, which does not
//! allocate; only cores that intersect fall back to EPA. GJK's witness points on a flat face
//! facing a curved core (a cylinder) can be off along the face by far more than its distance
//! tolerance, so the pair is polished by alternating closed-form projections between the
//! cores (each step cannot increase the distance). The Jacobian of d is
//! `nᵀ (J(w_b) − J(w_a))` (see `feature`), which needs the exact closest pair.

use nalgebra::{Matrix3, Vector3};
use parry3d_f64::math::{Pose as PPose, Vector as PVector};
use parry3d_f64::query::gjk::{GJKResult, VoronoiSimplex};
use parry3d_f64::shape::{Cuboid, Cylinder, Segment, SupportMap};

use crate::geom::pose_parts;
use crate::kin::{FrameTable, Scope};
use crate::program::{Geometry, Program};

/// Fraction of a box's smallest half extent used as its border radius.
const BOX_BORDER_FRACTION: f64 = 0.25;

#[derive(Debug, Clone)]
enum Core {
    Point,
    Segment(Segment),
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

/// Alternating-projection steps that polish GJK's closest pair.
const POLISH_STEPS: usize = 32;

impl Core {
    /// The point of the core closest to `p` (in the core's own coordinates; parry's cylinder
    /// is along y).
    fn project(&self, p: PVector) -> PVector {
        match self {
            Core::Point => PVector::ZERO,
            Core::Segment(s) => {
                let ab = s.b - s.a;
                let len2 = ab.dot(ab);
                let t = if len2 > 0.0 { ((p - s.a).dot(ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
                s.a + ab * t
            }
            Core::Cuboid(c) => p.clamp(-c.half_extents, c.half_extents),
            Core::Cylinder(c) => {
                let radial = (p.x * p.x + p.z * p.z).sqrt();
                let k = if radial > c.radius { c.radius / radial } else { 1.0 };
                PVector::new(p.x * k, p.y.clamp(-c.half_height, c.half_height), p.z * k)
            }
        }
    }

    fn support(&self) -> &dyn SupportMap {
        const ORIGIN: Segment = Segment { a: PVector::ZERO, b: PVector::ZERO };
        match self {
            Core::Point => &ORIGIN,
            Core::Segment(s) => s,
            Core::Cuboid(c) => c,
            Core::Cylinder(c) => c,
        }
    }
}

#[derive(Debug, Clone)]
struct CoreShape {
    core: Core,
    radius: f64,
    /// Pose of the core in its frame.
    t: Vector3<f64>,
    r: Matrix3<f64>,
}

/// The collision shapes of every frame, ready for distance queries.
#[derive(Debug, Clone, Default)]
pub struct Shapes {
    shapes: Vec<CoreShape>,
    ranges: Vec<(usize, usize)>,
}

/// The closest points between two frames' shapes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Signed distance [m]; negative when the shapes overlap.
    pub dist: f64,
    /// Witness point on frame a's shape (world) [m].
    pub point_a: Vector3<f64>,
    /// Witness point on frame b's shape (world) [m].
    pub point_b: Vector3<f64>,
    /// Unit normal from a towards b (world).
    pub normal: Vector3<f64>,
}

impl Shapes {
    /// The shapes of a program's scene.
    pub fn new(program: &Program) -> Self {
        Self::scoped(program, &Scope::all(program))
    }

    /// The shapes of a scope's frames, by local frame index.
    pub fn scoped(program: &Program, scope: &Scope) -> Self {
        let mut out = Shapes::default();
        for f in scope.frames().iter().map(|&f| &program.scene.frames[f]) {
            let start = out.shapes.len();
            for s in &f.shapes {
                let (t, r) = pose_parts(&s.origin);
                let (core, radius, extra) = match s.geometry {
                    Geometry::Sphere { radius } => (Core::Point, radius, Matrix3::identity()),
                    Geometry::Capsule { radius, half_length } => (
                        Core::Segment(Segment::new(
                            PVector::new(0.0, 0.0, -half_length),
                            PVector::new(0.0, 0.0, half_length),
                        )),
                        radius,
                        Matrix3::identity(),
                    ),
                    Geometry::Box { half_extents: h } => {
                        let b = BOX_BORDER_FRACTION * h[0].min(h[1]).min(h[2]);
                        (Core::Cuboid(Cuboid::new(PVector::new(h[0] - b, h[1] - b, h[2] - b))), b, Matrix3::identity())
                    }
                    Geometry::Cylinder { radius, half_length } => {
                        let b = BOX_BORDER_FRACTION * radius.min(half_length.max(1e-9));
                        // parry's cylinder lies along y; ours along z.
                        let to_z = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
                        (Core::Cylinder(Cylinder::new((half_length - b).max(0.0), radius - b)), b, to_z)
                    }
                };
                out.shapes.push(CoreShape { core, radius, t, r: r * extra });
            }
            out.ranges.push((start, out.shapes.len()));
        }
        out
    }

    /// Whether a frame has at least one shape.
    pub fn has_shape(&self, frame: usize) -> bool {
        self.ranges.get(frame).is_some_and(|(s, e)| e > s)
    }

    /// The closest pair of points between the shapes of frames a and b at the poses in
    /// `table`, or `None` if either frame has no shape.
    ///
    /// # Real-time
    /// No allocation unless two shape cores intersect (deep penetration: EPA).
    pub fn distance(&self, a: usize, b: usize, table: &FrameTable) -> Option<Contact> {
        let (sa, ea) = *self.ranges.get(a)?;
        let (sb, eb) = *self.ranges.get(b)?;
        let mut best: Option<Contact> = None;
        for i in sa..ea {
            let pa = world_pose(&self.shapes[i], table.pos(a), table.rot(a));
            for j in sb..eb {
                let pb = world_pose(&self.shapes[j], table.pos(b), table.rot(b));
                let c = pair(&self.shapes[i], &pa, &self.shapes[j], &pb);
                if best.is_none_or(|bc| c.dist < bc.dist) {
                    best = Some(c);
                }
            }
        }
        best
    }
}

fn world_pose(s: &CoreShape, pos: &Vector3<f64>, rot: &Matrix3<f64>) -> PPose {
    let t = pos + rot * s.t;
    let r = rot * s.r;
    let m = parry3d_f64::math::Matrix::from_cols_slice(r.as_slice());
    PPose::from_parts(PVector::new(t.x, t.y, t.z), parry3d_f64::math::Rotation::from_mat3(&m))
}

fn to_na(v: PVector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// Signed distance between two shapes at world poses.
fn pair(a: &CoreShape, pa: &PPose, b: &CoreShape, pb: &PPose) -> Contact {
    let pos12 = pa.inv_mul(pb);
    let mut simplex = VoronoiSimplex::new();
    let result = parry3d_f64::query::details::contact_support_map_support_map_with_params(
        &pos12,
        a.core.support(),
        b.core.support(),
        f64::MAX,
        &mut simplex,
        None,
    );
    let separated = matches!(result, GJKResult::ClosestPoints(p1, p2, n1) if (p2 - p1).dot(n1) > 0.0);
    let (ca, cb, n) = match result {
        GJKResult::ClosestPoints(p1, p2, n1) => {
            (to_na(pa.transform_point(p1)), to_na(pa.transform_point(p2)), to_na(pa.rotation * n1))
        }
        _ => {
            // Degenerate (coincident cores): separate along the line between the centres.
            let (ta, tb) = (to_na(pa.translation), to_na(pb.translation));
            let d = tb - ta;
            let n = if d.norm() > 1e-12 { d.normalize() } else { Vector3::z() };
            (ta, tb, n)
        }
    };
    let (ca, cb) = if separated { polish(a, pa, b, pb, ca, cb) } else { (ca, cb) };
    // GJK's normal is its last search direction; with the cores apart, the line between the
    // witness points is the exact normal (and the distance's gradient needs the exact one).
    let gap = cb - ca;
    let n = if gap.norm() > 1e-9 { gap.normalize() } else { n };
    let core_dist = gap.dot(&n);
    Contact { dist: core_dist - a.radius - b.radius, point_a: ca + n * a.radius, point_b: cb - n * b.radius, normal: n }
}

/// Alternating projections from GJK's pair: `c_b ← P_b(c_a)`, `c_a ← P_a(c_b)`; each step
/// keeps or lowers |c_b − c_a|, and they converge to a closest pair of the two convex cores.
fn polish(
    a: &CoreShape,
    pa: &PPose,
    b: &CoreShape,
    pb: &PPose,
    mut ca: Vector3<f64>,
    mut cb: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let to_p = |v: &Vector3<f64>| PVector::new(v.x, v.y, v.z);
    for _ in 0..POLISH_STEPS {
        let nb = to_na(pb.transform_point(b.core.project(pb.inverse_transform_point(to_p(&ca)))));
        let na = to_na(pa.transform_point(a.core.project(pa.inverse_transform_point(to_p(&nb)))));
        let moved = (nb - cb).norm() + (na - ca).norm();
        if (nb - na).norm() <= (cb - ca).norm() {
            cb = nb;
            ca = na;
        }
        if moved < 1e-14 {
            break;
        }
    }
    (ca, cb)
}
