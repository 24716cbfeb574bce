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
//!
//! A convex polytope (the hull of a collision mesh) is its own core with radius 0: its
//! support function `s(v) = argmax_k x_kᵀ v` climbs the hull's edge graph (built once) from
//! the best of six axis-extreme vertices, without allocating.
//! On a polytope GJK ends at the closest pair up to its tolerance (its simplex is a face of
//! the hull), so pairs with a polytope are not polished; hulls that intersect fall back to EPA. Every frame also has a
//! bounding sphere (centre `c` in the frame, radius `R`), so `|c_a − c_b| − R_a − R_b` is a
//! lower bound of the distance that [`Shapes::distance_within`] uses as a broad phase.

use nalgebra::{Matrix3, Vector3};
use parry3d_f64::math::{Pose as PPose, Vector as PVector};
use parry3d_f64::query::gjk::{self, CsoPoint, GJKResult, VoronoiSimplex};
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
    Convex(Hull),
}

/// A convex polytope as its vertices (in the core's coordinates) and the edges between them.
#[derive(Debug, Clone)]
struct Hull {
    vertices: Vec<PVector>,
    /// Neighbours of vertex k: `neighbours[first[k]..first[k + 1]]` (empty: no edge graph).
    first: Vec<usize>,
    neighbours: Vec<usize>,
    /// The vertices farthest along ±x, ±y, ±z, where a search starts.
    seeds: [usize; 6],
}

impl Hull {
    /// The hull of `points` with its edge graph (from parry's quickhull); a set that spans no
    /// volume keeps its points and no edges, so its support is a scan.
    fn new(points: &[[f64; 3]]) -> Self {
        let points: Vec<PVector> = points.iter().map(|v| PVector::new(v[0], v[1], v[2])).collect();
        let (vertices, faces) = parry3d_f64::transformation::try_convex_hull(&points).unwrap_or((points, Vec::new()));
        let mut edges: Vec<(usize, usize)> = faces
            .iter()
            .flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])])
            .flat_map(|(a, b)| [(a as usize, b as usize), (b as usize, a as usize)])
            .collect();
        edges.sort_unstable();
        edges.dedup();
        let mut first = vec![0; vertices.len() + 1];
        for &(a, _) in &edges {
            first[a + 1] += 1;
        }
        for k in 0..vertices.len() {
            first[k + 1] += first[k];
        }
        let neighbours = edges.iter().map(|&(_, b)| b).collect();
        let mut hull = Hull { vertices, first, neighbours, seeds: [0; 6] };
        let axes = [PVector::X, -PVector::X, PVector::Y, -PVector::Y, PVector::Z, -PVector::Z];
        for (seed, axis) in hull.seeds.iter_mut().zip(axes) {
            *seed = scan(&hull.vertices, axis);
        }
        if hull.neighbours.is_empty() {
            hull.first.clear();
        }
        hull
    }
}

/// The index of the point farthest along `dir` (the first of equals; 0 for none).
fn scan(points: &[PVector], dir: PVector) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (k, v) in points.iter().enumerate() {
        let d = v.dot(dir);
        if d > best.1 {
            best = (k, d);
        }
    }
    best.0
}

impl SupportMap for Hull {
    /// The vertex farthest along `dir`, `argmax_k x_kᵀ dir`: from the best seed, a climb to a
    /// neighbour farther along `dir` until none is (on a convex polytope a vertex no neighbour
    /// beats is the maximum, as in the simplex method); a scan without an edge graph. No
    /// allocation.
    fn local_support_point(&self, dir: PVector) -> PVector {
        if self.first.is_empty() {
            return self.vertices.get(scan(&self.vertices, dir)).copied().unwrap_or(PVector::ZERO);
        }
        let mut k = self.seeds[0];
        let mut best = self.vertices[k].dot(dir);
        for &s in &self.seeds[1..] {
            let d = self.vertices[s].dot(dir);
            if d > best {
                (k, best) = (s, d);
            }
        }
        loop {
            let mut moved = false;
            for &n in &self.neighbours[self.first[k]..self.first[k + 1]] {
                let d = self.vertices[n].dot(dir);
                if d > best {
                    (k, best, moved) = (n, d, true);
                }
            }
            if !moved {
                return self.vertices[k];
            }
        }
    }
}

/// Alternating-projection steps that polish GJK's closest pair.
const POLISH_STEPS: usize = 32;

impl Core {
    /// The point of the core closest to `p` (in the core's own coordinates; parry's cylinder
    /// is along y); `None` for a polytope, which has no closed-form projection (and needs none:
    /// GJK is exact on it).
    fn project(&self, p: PVector) -> Option<PVector> {
        Some(match self {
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
            Core::Convex(_) => return None,
        })
    }

    fn support(&self) -> &dyn SupportMap {
        const ORIGIN: Segment = Segment { a: PVector::ZERO, b: PVector::ZERO };
        match self {
            Core::Point => &ORIGIN,
            Core::Segment(s) => s,
            Core::Cuboid(c) => c,
            Core::Cylinder(c) => c,
            Core::Convex(h) => h,
        }
    }

    /// The centre (in the core's coordinates) and radius of a sphere around the core.
    fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        match self {
            Core::Point => (Vector3::zeros(), 0.0),
            Core::Segment(s) => (to_na((s.a + s.b) * 0.5), (s.b - s.a).length() * 0.5),
            Core::Cuboid(c) => (Vector3::zeros(), c.half_extents.length()),
            Core::Cylinder(c) => (Vector3::zeros(), c.radius.hypot(c.half_height)),
            Core::Convex(h) => {
                let n = h.vertices.len().max(1) as f64;
                let centre = h.vertices.iter().fold(PVector::ZERO, |acc, v| acc + *v) / n;
                (to_na(centre), h.vertices.iter().map(|v| (*v - centre).length()).fold(0.0, f64::max))
            }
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
    /// The core's bounding sphere: centre (in the core's coordinates) and radius [m].
    sphere: (Vector3<f64>, f64),
}

/// The collision shapes of every frame, ready for distance queries.
#[derive(Debug, Clone, Default)]
pub struct Shapes {
    shapes: Vec<CoreShape>,
    ranges: Vec<(usize, usize)>,
    /// Per frame, a sphere around all its shapes: centre in the frame [m] and radius [m].
    bounds: Vec<(Vector3<f64>, f64)>,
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
                    Geometry::Convex { ref vertices } => (Core::Convex(Hull::new(vertices)), 0.0, Matrix3::identity()),
                };
                let sphere = core.bounding_sphere();
                out.shapes.push(CoreShape { core, radius, t, r: r * extra, sphere });
            }
            out.ranges.push((start, out.shapes.len()));
            out.bounds.push(frame_bound(&out.shapes[start..]));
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
        self.distance_within(a, b, table, f64::INFINITY)
    }

    /// Frame f's bounding sphere at the pose in `table`: world centre and radius [m].
    fn world_bound(&self, f: usize, table: &FrameTable) -> (Vector3<f64>, f64) {
        let (c, r) = self.bounds[f];
        (table.pos(f) + table.rot(f) * c, r)
    }

    /// Whether the shapes of frames a and b come within `margin` [m] of each other (touch or
    /// overlap) at the poses in `table`: their bounding spheres, then GJK on each pair of
    /// cores up to `margin` plus the pair's radii. No penetration depth is computed, so it
    /// never falls back to EPA.
    ///
    /// # Real-time
    /// No allocation.
    pub fn within(&self, a: usize, b: usize, table: &FrameTable, margin: f64) -> bool {
        let (Some(&(sa, ea)), Some(&(sb, eb))) = (self.ranges.get(a), self.ranges.get(b)) else { return false };
        let ((ca, ra), (cb, rb)) = (self.world_bound(a, table), self.world_bound(b, table));
        if (cb - ca).norm() - ra - rb > margin {
            return false;
        }
        (sa..ea).any(|i| {
            let pa = world_pose(&self.shapes[i], table.pos(a), table.rot(a));
            (sb..eb).any(|j| {
                let pb = world_pose(&self.shapes[j], table.pos(b), table.rot(b));
                let (ga, gb) = (self.shapes[i].core.support(), self.shapes[j].core.support());
                let pos12 = pa.inv_mul(&pb);
                let dir = pos12.translation.try_normalize().unwrap_or(PVector::X);
                let mut simplex = VoronoiSimplex::new();
                simplex.reset(CsoPoint::from_shapes(&pos12, ga, gb, dir));
                let reach = margin + self.shapes[i].radius + self.shapes[j].radius;
                !matches!(gjk::closest_points(&pos12, ga, gb, reach, false, &mut simplex), GJKResult::NoIntersection(_))
            })
        })
    }

    /// As [`Shapes::distance`] where the frames may be within `reach` [m] of each other;
    /// beyond, the contact between their bounding spheres with `dist` a lower bound of the
    /// shapes' distance (so also `> reach`), which is all a caller that saturates at `reach`
    /// needs. The frames' bound is the larger of `|c_a − c_b| − R_a − R_b` and the distance
    /// from each frame's sphere centre to the other frame's shapes (closed-form projections
    /// onto the cores; a polytope counts as its bounding sphere) less that sphere's radius;
    /// then each pair of shapes is bounded along one separating axis ([`axis_bound`]) before
    /// GJK runs on it. A pair skipped has a true distance above `reach`, so the minimum over
    /// the pairs is exact whenever it is at most `reach`.
    ///
    /// # Real-time
    /// As [`Shapes::distance`]; a pair beyond reach costs a few flops.
    pub fn distance_within(&self, a: usize, b: usize, table: &FrameTable, reach: f64) -> Option<Contact> {
        let (sa, ea) = *self.ranges.get(a)?;
        let (sb, eb) = *self.ranges.get(b)?;
        if ea == sa || eb == sb {
            return None;
        }
        let ((ca, ra), (cb, rb)) = (self.world_bound(a, table), self.world_bound(b, table));
        let gap = cb - ca;
        let lower = if gap.norm() - ra - rb > reach {
            gap.norm() - ra - rb
        } else {
            (self.point_lower_bound(b, &ca, table) - ra).max(self.point_lower_bound(a, &cb, table) - rb)
        };
        if lower > reach {
            let normal = gap / gap.norm();
            return Some(Contact { dist: lower, point_a: ca + normal * ra, point_b: cb - normal * rb, normal });
        }
        let mut best: Option<Contact> = None;
        for i in sa..ea {
            let pa = world_pose(&self.shapes[i], table.pos(a), table.rot(a));
            for j in sb..eb {
                let pb = world_pose(&self.shapes[j], table.pos(b), table.rot(b));
                let bound =
                    if reach.is_finite() { axis_bound(&self.shapes[i], &pa, &self.shapes[j], &pb) } else { None };
                let c = match bound {
                    Some(c) if c.dist > reach => c,
                    _ => pair(&self.shapes[i], &pa, &self.shapes[j], &pb),
                };
                if best.is_none_or(|bc| c.dist < bc.dist) {
                    best = Some(c);
                }
            }
        }
        best
    }
}

impl Shapes {
    /// A lower bound of the distance from the world point `p` to frame `f`'s shapes [m].
    fn point_lower_bound(&self, f: usize, p: &Vector3<f64>, table: &FrameTable) -> f64 {
        let (s, e) = self.ranges[f];
        let mut lower = f64::INFINITY;
        for shape in &self.shapes[s..e] {
            let pose = world_pose(shape, table.pos(f), table.rot(f));
            let local = pose.inverse_transform_point(PVector::new(p.x, p.y, p.z));
            let d = match shape.core.project(local) {
                Some(q) => (local - q).length(),
                None => {
                    let (c, r) = shape.sphere;
                    (to_na(local) - c).norm() - r
                }
            };
            lower = lower.min(d - shape.radius);
        }
        lower
    }
}

/// A lower bound of the distance between two shapes from one separating axis: with `n` the
/// unit vector from a's sphere centre towards the closest point of b's core (b's sphere
/// centre for a polytope),
///
/// ```text
/// d ≥ min_{y ∈ B} nᵀy − max_{x ∈ A} nᵀx = nᵀs_B(−n) − r_b − nᵀs_A(n) − r_a
/// ```
///
/// (`s` the cores' support points), exact for a hull above a flat table. Two support
/// queries; as a contact whose points are the supports (`None` if the centre is on b's core).
fn axis_bound(a: &CoreShape, pa: &PPose, b: &CoreShape, pb: &PPose) -> Option<Contact> {
    let (centre, _) = a.sphere;
    let ca = pa.transform_point(PVector::new(centre.x, centre.y, centre.z));
    let local = pb.inverse_transform_point(ca);
    let target = match b.core.project(local) {
        Some(q) => q,
        None => {
            let (c, _) = b.sphere;
            PVector::new(c.x, c.y, c.z)
        }
    };
    let n = (pb.transform_point(target) - ca).try_normalize()?;
    let (sa, sb) = (a.core.support().support_point(pa, n), b.core.support().support_point(pb, -n));
    let dist = (sb - sa).dot(n) - a.radius - b.radius;
    let normal = to_na(n);
    Some(Contact { dist, point_a: to_na(sa) + normal * a.radius, point_b: to_na(sb) - normal * b.radius, normal })
}

/// A sphere around a frame's shapes: the centroid of their bounding spheres' centres, and the
/// radius that covers every one (centre and radius in the frame) [m].
fn frame_bound(shapes: &[CoreShape]) -> (Vector3<f64>, f64) {
    let spheres: Vec<(Vector3<f64>, f64)> = shapes
        .iter()
        .map(|s| {
            let (c, r) = s.sphere;
            (s.t + s.r * c, r + s.radius)
        })
        .collect();
    let n = spheres.len().max(1) as f64;
    let centre = spheres.iter().fold(Vector3::zeros(), |acc, (c, _)| acc + c) / n;
    (centre, spheres.iter().map(|(c, r)| (c - centre).norm() + r).fold(0.0, f64::max))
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
    // In penetration (EPA) the witness points are the other way round: keep EPA's normal, so
    // the distance comes out negative.
    let gap = cb - ca;
    let n = if separated && gap.norm() > 1e-9 { gap.normalize() } else { n };
    let core_dist = gap.dot(&n);
    Contact { dist: core_dist - a.radius - b.radius, point_a: ca + n * a.radius, point_b: cb - n * b.radius, normal: n }
}

/// Alternating projections from GJK's pair: `c_b ← P_b(c_a)`, `c_a ← P_a(c_b)`; each step
/// keeps or lowers |c_b − c_a|, and they converge to a closest pair of the two convex cores.
/// A pair with a polytope keeps GJK's pair (exact there).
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
        let Some(nb) = b.core.project(pb.inverse_transform_point(to_p(&ca))) else { break };
        let nb = to_na(pb.transform_point(nb));
        let Some(na) = a.core.project(pa.inverse_transform_point(to_p(&nb))) else { break };
        let na = to_na(pa.transform_point(na));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic point cloud: `n` points on a squashed, noisy sphere.
    fn cloud(n: usize) -> Vec<[f64; 3]> {
        let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        (0..n).map(|_| [0.3 * next(), 0.1 * next(), 0.2 * next() + 0.05]).collect()
    }

    /// The climb on the edge graph finds the vertex a full scan finds, in every direction.
    #[test]
    fn the_hull_support_climb_equals_a_scan() {
        let hull = Hull::new(&cloud(2000));
        assert!(!hull.first.is_empty() && hull.vertices.len() > 20, "{} vertices", hull.vertices.len());
        let dirs = cloud(5000);
        for d in &dirs {
            let dir = PVector::new(d[0], d[1], d[2]);
            let climbed = hull.local_support_point(dir).dot(dir);
            let scanned = hull.vertices[scan(&hull.vertices, dir)].dot(dir);
            assert!((climbed - scanned).abs() <= 1e-15, "{climbed} vs {scanned} along {dir:?}");
        }
        // A flat set (which the compiler refuses, but a hand-written program may hold) too.
        let flat = Hull::new(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.5, 0.5, 0.0]]);
        for d in &dirs {
            let dir = PVector::new(d[0], d[1], d[2]);
            let best = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
                .iter()
                .map(|p| p[0] * dir.x + p[1] * dir.y)
                .fold(f64::MIN, f64::max);
            assert!((flat.local_support_point(dir).dot(dir) - best).abs() <= 1e-15, "along {dir:?}");
        }
    }
}
