//! URDF import: links become frames, joints become configuration coordinates.
//!
//! Revolute, continuous, prismatic and fixed joints are supported; origins with rpy; collision
//! boxes, spheres, cylinders and capsules become shapes (meshes are skipped with a warning:
//! kinematics do not need them). Mimic, floating and planar joints, joint loops, missing links
//! and zero-length axes are reported as errors naming the joint.

use std::collections::HashMap;

use secmpc_runtime::geom::{matrix_to_quat, rpy};
use secmpc_runtime::program::{Geometry, JointKind, Pose, Shape};

use crate::robot::{Link, LinkTree, TreeJoint};

/// Parses URDF text into a model.
///
/// # Errors
/// A message naming the offending joint or link.
pub fn parse_urdf(text: &str) -> Result<LinkTree, String> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| {
        let msg = e.to_string();
        if msg.contains("velocity") { format!("{msg} (every <limit> needs a velocity attribute)") } else { msg }
    })?;
    let link_index: HashMap<&str, usize> = robot.links.iter().enumerate().map(|(i, l)| (l.name.as_str(), i)).collect();
    if link_index.len() != robot.links.len() {
        return Err("two links have the same name".into());
    }
    // The joint that has each link as its child.
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    for (ji, j) in robot.joints.iter().enumerate() {
        let Some(&child) = link_index.get(j.child.link.as_str()) else {
            return Err(format!("joint `{}` has a child link `{}` that does not exist", j.name, j.child.link));
        };
        if !link_index.contains_key(j.parent.link.as_str()) {
            return Err(format!("joint `{}` has a parent link `{}` that does not exist", j.name, j.parent.link));
        }
        if let Some(other) = parent_joint[child] {
            return Err(format!(
                "link `{}` is the child of two joints (`{}` and `{}`): a joint loop",
                j.child.link, robot.joints[other].name, j.name
            ));
        }
        parent_joint[child] = Some(ji);
    }
    let roots: Vec<usize> = (0..robot.links.len()).filter(|&l| parent_joint[l].is_none()).collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => return Err("the joints form a loop: no link is the root".into()),
        many => {
            let names: Vec<&str> = many.iter().map(|&l| robot.links[l].name.as_str()).collect();
            return Err(format!("the URDF has {} root links ({}); it must be one tree", many.len(), names.join(", ")));
        }
    };
    // Breadth-first from the root, so parents precede children; links not reached are in a loop.
    let mut order = vec![root];
    let mut new_index = vec![usize::MAX; robot.links.len()];
    new_index[root] = 0;
    let mut i = 0;
    while i < order.len() {
        let l = order[i];
        for (ji, j) in robot.joints.iter().enumerate() {
            if link_index.get(j.parent.link.as_str()) == Some(&l) {
                let c = link_index[j.child.link.as_str()];
                if new_index[c] == usize::MAX && parent_joint[c] == Some(ji) {
                    new_index[c] = order.len();
                    order.push(c);
                }
            }
        }
        i += 1;
    }
    if order.len() != robot.links.len() {
        return Err("the joints form a loop".into());
    }
    let mut skipped = 0;
    let mut links = Vec::with_capacity(order.len());
    for &l in &order {
        let link = &robot.links[l];
        let mut shapes = Vec::new();
        for c in &link.collision {
            match collision_shape(c) {
                Some(Ok(s)) => shapes.push(s),
                Some(Err(e)) => return Err(format!("link `{}`: {e}", link.name)),
                None => skipped += 1,
            }
        }
        let (parent, origin, joint) = match parent_joint[l] {
            None => (None, Pose::IDENTITY, None),
            Some(ji) => {
                let j = &robot.joints[ji];
                let parent = new_index[link_index[j.parent.link.as_str()]];
                (Some(parent), pose(&j.origin)?, joint(j)?)
            }
        };
        links.push(Link { name: link.name.clone(), parent, origin, joint, shapes });
    }
    Ok(LinkTree { name: robot.name.clone(), links, skipped_meshes: skipped })
}

fn pose(p: &urdf_rs::Pose) -> Result<Pose, String> {
    let (t, r) = (*p.xyz, *p.rpy);
    if t.iter().chain(&r).any(|v| !v.is_finite()) {
        return Err("an origin has a non-finite value".into());
    }
    Ok(Pose { translation: t, rotation: matrix_to_quat(&rpy(r[0], r[1], r[2])) })
}

fn joint(j: &urdf_rs::Joint) -> Result<Option<TreeJoint>, String> {
    use urdf_rs::JointType as T;
    if j.mimic.is_some() {
        return Err(format!("joint `{}` is a mimic joint, which is not supported (make it fixed)", j.name));
    }
    let kind = match j.joint_type {
        T::Fixed => return Ok(None),
        T::Revolute => JointKind::Revolute,
        T::Continuous => JointKind::Continuous,
        T::Prismatic => JointKind::Prismatic,
        T::Floating | T::Planar | T::Spherical => {
            return Err(format!("joint `{}` has type {:?}, which is not supported", j.name, j.joint_type));
        }
    };
    let a = *j.axis.xyz;
    let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if !(norm > 1e-9) || !norm.is_finite() {
        return Err(format!("joint `{}` has a zero-length axis", j.name));
    }
    let axis = [a[0] / norm, a[1] / norm, a[2] / norm];
    let (lower, upper) = match kind {
        JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        _ => (j.limit.lower, j.limit.upper),
    };
    if kind != JointKind::Continuous && !(lower <= upper) {
        return Err(format!("joint `{}` has limits [{lower}, {upper}] with lower > upper", j.name));
    }
    let max_velocity = if j.limit.velocity > 0.0 { j.limit.velocity } else { f64::INFINITY };
    Ok(Some(TreeJoint { name: j.name.clone(), kind, axis, lower, upper, max_velocity }))
}

/// A collision element as a shape; `None` for meshes.
fn collision_shape(c: &urdf_rs::Collision) -> Option<Result<Shape, String>> {
    use urdf_rs::Geometry as G;
    let geometry = match &c.geometry {
        G::Box { size } => Geometry::Box { half_extents: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0] },
        G::Sphere { radius } => Geometry::Sphere { radius: *radius },
        G::Cylinder { radius, length } => Geometry::Cylinder { radius: *radius, half_length: length / 2.0 },
        G::Capsule { radius, length } => Geometry::Capsule { radius: *radius, half_length: length / 2.0 },
        G::Mesh { .. } => return None,
    };
    let valid = match geometry {
        Geometry::Box { half_extents: h } => h.iter().all(|v| *v > 0.0 && v.is_finite()),
        Geometry::Sphere { radius } => radius > 0.0 && radius.is_finite(),
        Geometry::Cylinder { radius, half_length } | Geometry::Capsule { radius, half_length } => {
            radius > 0.0 && half_length >= 0.0 && radius.is_finite() && half_length.is_finite()
        }
    };
    if !valid {
        return Some(Err("a collision shape has a non-positive size".into()));
    }
    Some(pose(&c.origin).map(|origin| Shape { geometry, origin }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn urdf(joints: &str, links: &str) -> String {
        format!("<robot name=\"r\">{links}{joints}</robot>")
    }

    #[test]
    fn a_joint_loop_is_an_error() {
        let links = "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>";
        let joints = "<joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\
                      <joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/></joint>\
                      <joint name=\"j3\" type=\"fixed\"><parent link=\"c\"/><child link=\"b\"/></joint>";
        let e = parse_urdf(&urdf(joints, links)).err().unwrap_or_default();
        assert!(e.contains("loop"), "{e}");
    }

    #[test]
    fn a_missing_parent_link_is_named() {
        let links = "<link name=\"a\"/><link name=\"b\"/>";
        let joints = "<joint name=\"j1\" type=\"fixed\"><parent link=\"zz\"/><child link=\"b\"/></joint>";
        let e = parse_urdf(&urdf(joints, links)).err().unwrap_or_default();
        assert!(e.contains("parent link `zz`"), "{e}");
    }

    #[test]
    fn a_zero_axis_is_an_error() {
        let links = "<link name=\"a\"/><link name=\"b\"/>";
        let joints = "<joint name=\"j1\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 0\"/>\
                      <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>";
        let e = parse_urdf(&urdf(joints, links)).err().unwrap_or_default();
        assert!(e.contains("zero-length axis"), "{e}");
    }

    #[test]
    fn mimic_joints_are_rejected() {
        let links = "<link name=\"a\"/><link name=\"b\"/>";
        let joints = "<joint name=\"j1\" type=\"prismatic\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 1 0\"/>\
                      <limit lower=\"0\" upper=\"1\" effort=\"1\" velocity=\"1\"/><mimic joint=\"j0\"/></joint>";
        let e = parse_urdf(&urdf(joints, links)).err().unwrap_or_default();
        assert!(e.contains("mimic"), "{e}");
    }
}
