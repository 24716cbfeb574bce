//! URDF import: URDF text → a [`LinkTree`] (links become frames, joints configuration
//! coordinates).
//!
//! The XML is read with roxmltree and only what kinematics and collision need is looked at:
//! `<robot>`'s direct `<link>` and `<joint>` children; of a link its `<collision>` elements
//! (box, sphere, cylinder, capsule, and meshes as a [`MeshRef`] — file name, scale and origin —
//! that the robot declaration loads; other geometry is skipped with a warning); of a joint its `type`, `<origin xyz rpy>`, `<parent>`, `<child>`, `<axis>`,
//! `<limit>` and `<mimic>`. Everything else — `<visual>`, materials and textures,
//! `<inertial>`, `<gazebo>`, `<transmission>`, unknown elements — is ignored, so a description
//! that carries more than we use still loads.
//!
//! Revolute, continuous, prismatic, fixed and mimic joints are supported; defaults follow the
//! URDF specification (origin identity, axis `1 0 0`, mimic multiplier 1 and offset 0, a
//! missing `velocity` means no speed limit). Floating and planar joints, joint loops, missing
//! links, zero-length axes and malformed numbers are errors naming the element and its line.

use std::collections::HashMap;

use roxmltree::{Document, Node, ParsingOptions};
use secmpc_runtime::geom::{matrix_to_quat, rpy};
use secmpc_runtime::program::{Geometry, JointKind, Pose, Shape};

use crate::robot::{Link, LinkTree, MeshRef, TreeJoint, TreeMimic};

/// Parses URDF text into a link tree.
///
/// # Errors
/// A message naming the offending joint or link and its line.
pub fn parse_urdf(text: &str) -> Result<LinkTree, String> {
    let options = ParsingOptions { allow_dtd: true, ..ParsingOptions::default() };
    let doc = Document::parse_with_options(text, options).map_err(|e| format!("not well-formed XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(format!("the root element is <{}>, not <robot>", root.tag_name().name()));
    }
    let at = |n: Node<'_, '_>| doc.text_pos_at(n.range().start).row;
    let link_nodes = children(root, "link").collect::<Vec<_>>();
    let mut names = Vec::with_capacity(link_nodes.len());
    for &l in &link_nodes {
        let name = l.attribute("name").ok_or_else(|| format!("a <link> on line {} has no name", at(l)))?;
        names.push(name);
    }
    let link_index: HashMap<&str, usize> = names.iter().enumerate().map(|(i, n)| (*n, i)).collect();
    if link_index.len() != names.len() {
        let dup = names.iter().enumerate().find(|(i, n)| link_index[*n] != *i).map_or("", |(_, n)| n);
        return Err(format!("two links are named `{dup}`"));
    }
    // Every joint, read; and the joint that has each link as its child.
    let mut joints = Vec::new();
    let mut parent_joint: Vec<Option<usize>> = vec![None; names.len()];
    for j in children(root, "joint") {
        let joint = read_joint(j, &link_index, at(j))?;
        if let Some(other) = parent_joint[joint.child] {
            let other: &JointXml = &joints[other];
            return Err(format!(
                "link `{}` is the child of two joints (`{}` and `{}`): a joint loop",
                names[joint.child], other.name, joint.name
            ));
        }
        parent_joint[joint.child] = Some(joints.len());
        joints.push(joint);
    }
    let roots: Vec<usize> = (0..names.len()).filter(|&l| parent_joint[l].is_none()).collect();
    let root_link = match roots.as_slice() {
        [r] => *r,
        [] if names.is_empty() => return Err("the robot has no links".into()),
        [] => return Err("the joints form a loop: no link is the root".into()),
        many => {
            let list: Vec<&str> = many.iter().map(|&l| names[l]).collect();
            return Err(format!("the URDF has {} root links ({}); it must be one tree", many.len(), list.join(", ")));
        }
    };
    // Breadth-first from the root, so parents precede children; links not reached are in a loop.
    let mut order = vec![root_link];
    let mut new_index = vec![usize::MAX; names.len()];
    new_index[root_link] = 0;
    let mut i = 0;
    while i < order.len() {
        let l = order[i];
        for (ji, j) in joints.iter().enumerate() {
            if j.parent == l && new_index[j.child] == usize::MAX && parent_joint[j.child] == Some(ji) {
                new_index[j.child] = order.len();
                order.push(j.child);
            }
        }
        i += 1;
    }
    if order.len() != names.len() {
        return Err("the joints form a loop".into());
    }
    let mut warnings = Vec::new();
    let mut links = Vec::with_capacity(order.len());
    for &l in &order {
        let (mut shapes, mut meshes) = (Vec::new(), Vec::new());
        for c in children(link_nodes[l], "collision") {
            let what = format!("link `{}` (line {})", names[l], at(c));
            match collision_shape(c, at(c)).map_err(|e| format!("{what}: {e}"))? {
                Collision::Shape(s) => shapes.push(s),
                Collision::Mesh(m) => meshes.push(m),
                Collision::Unknown(tag) => warnings.push(format!("{what}: collision geometry <{tag}> is not used")),
            }
        }
        let (parent, origin, joint) = match parent_joint[l] {
            None => (None, Pose::IDENTITY, None),
            Some(ji) => {
                let j = &joints[ji];
                (Some(new_index[j.parent]), j.origin, j.joint.clone())
            }
        };
        links.push(Link { name: names[l].to_string(), parent, origin, joint, shapes, meshes });
    }
    let xml_of_link: Vec<Option<&JointXml>> = order.iter().map(|&l| parent_joint[l].map(|ji| &joints[ji])).collect();
    warnings.extend(resolve_mimics(&mut links, &xml_of_link)?);
    let name = root.attribute("name").unwrap_or_default().to_string();
    Ok(LinkTree { name, links, warnings })
}

/// Resolves every movable joint's `<mimic>` to the configuration joint at the end of its chain
/// (`θ = m₁ θ₁ + o₁`, `θ₁ = m₂ θ₂ + o₂` give `θ = m₁m₂ θ₂ + (m₁o₂ + o₁)`) and folds the mimic's
/// own limits into its driver's: `lo ≤ m θ_d + o ≤ hi` bounds `θ_d` by `(lo − o)/m` and
/// `(hi − o)/m` (swapped for m < 0), and its speed limit gives `|θ̇_d| ≤ v_max/|m|`.
/// `xml_of_link[l]` is the joint that has link `l` as its child.
///
/// A `<mimic>` naming a joint that does not exist is ignored with a warning (returned): the
/// joint is then an independent joint, as ROS tools and Pinocchio read it.
fn resolve_mimics(links: &mut [Link], xml_of_link: &[Option<&JointXml>]) -> Result<Vec<String>, String> {
    let by_name: HashMap<&str, (usize, &JointXml)> =
        xml_of_link.iter().enumerate().filter_map(|(l, j)| j.map(|j| (j.name.as_str(), (l, j)))).collect();
    // The `<mimic>` of a joint as (driver link, driver joint, multiplier, offset), if it names
    // a joint that exists.
    let mimic_of = |x: &JointXml| {
        let (driver, m, o) = x.mimic.as_ref()?;
        by_name.get(driver.as_str()).map(|&(dl, dx)| (dl, dx, *m, *o))
    };
    let mut resolved = Vec::new();
    let mut warnings = Vec::new();
    for (l, xml) in xml_of_link.iter().enumerate() {
        let Some(xml) = xml.filter(|x| x.joint.is_some()) else { continue };
        let Some((mut dl, mut dx, mut multiplier, mut offset)) = mimic_of(xml) else {
            if let Some((driver, _, _)) = &xml.mimic {
                warnings.push(format!(
                    "mimic joint `{}` (line {}) follows `{driver}`, which is not a joint: it is read as an independent joint",
                    xml.name, xml.line
                ));
            }
            continue;
        };
        let what = format!("mimic joint `{}` (line {})", xml.name, xml.line);
        let mut steps = 0;
        let mimic = loop {
            if dx.joint.is_none() {
                return Err(format!("{what} follows `{}`, a fixed joint", dx.name));
            }
            match mimic_of(dx) {
                None => break TreeMimic { driver_link: dl, multiplier, offset },
                Some((next_l, next_x, m, o)) => {
                    (dl, dx, multiplier, offset) = (next_l, next_x, multiplier * m, multiplier * o + offset);
                }
            }
            steps += 1;
            if steps > xml_of_link.len() {
                return Err(format!("{what} is on a cycle of mimic joints"));
            }
        };
        resolved.push((l, mimic));
    }
    for (l, m) in resolved {
        let Some(j) = links[l].joint.as_mut() else { continue };
        j.mimic = Some(m);
        let (lo, hi, v, acc) = (j.lower, j.upper, j.max_velocity, j.max_acceleration);
        let name = j.name.clone();
        let Some(d) = links[m.driver_link].joint.as_mut() else { continue };
        if m.multiplier == 0.0 {
            if !(lo <= m.offset && m.offset <= hi) {
                return Err(format!("mimic joint `{name}` is held at {} outside its limits [{lo}, {hi}]", m.offset));
            }
            continue;
        }
        let (a, b) = ((lo - m.offset) / m.multiplier, (hi - m.offset) / m.multiplier);
        let (a, b) = if m.multiplier > 0.0 { (a, b) } else { (b, a) };
        d.lower = d.lower.max(a);
        d.upper = d.upper.min(b);
        d.max_velocity = d.max_velocity.min(v / m.multiplier.abs());
        d.max_acceleration = d.max_acceleration.min(acc / m.multiplier.abs());
        if !(d.lower <= d.upper) {
            return Err(format!("the limits of mimic joint `{name}` leave its driver `{}` no range", d.name));
        }
    }
    Ok(warnings)
}

/// A `<joint>` as read, with its links as indices.
#[derive(Debug)]
struct JointXml {
    name: String,
    line: u32,
    parent: usize,
    child: usize,
    origin: Pose,
    /// `None` for a fixed joint.
    joint: Option<TreeJoint>,
    /// `<mimic joint multiplier offset>`.
    mimic: Option<(String, f64, f64)>,
}

fn read_joint(j: Node<'_, '_>, link_index: &HashMap<&str, usize>, line: u32) -> Result<JointXml, String> {
    let name = j.attribute("name").ok_or_else(|| format!("a <joint> on line {line} has no name"))?;
    let err = |e: String| format!("joint `{name}` (line {line}): {e}");
    let element = |tag: &str| child(j, tag);
    let link_of = |tag: &str| -> Result<usize, String> {
        let l = element(tag).and_then(|e| e.attribute("link")).ok_or_else(|| err(format!("no <{tag} link=...>")))?;
        link_index.get(l).copied().ok_or_else(|| err(format!("its {tag} link `{l}` does not exist")))
    };
    let (parent, child) = (link_of("parent")?, link_of("child")?);
    let origin = element("origin").map_or(Ok(Pose::IDENTITY), origin).map_err(err)?;
    let ty = j.attribute("type").ok_or_else(|| err("no type".into()))?;
    let kind = match ty {
        "fixed" => None,
        "revolute" => Some(JointKind::Revolute),
        "continuous" => Some(JointKind::Continuous),
        "prismatic" => Some(JointKind::Prismatic),
        "floating" | "planar" | "spherical" => {
            return Err(format!("joint `{name}` (line {line}) has type {ty}, which is not supported"));
        }
        other => return Err(err(format!("unknown joint type `{other}`"))),
    };
    let mimic = match element("mimic") {
        None => None,
        Some(m) => {
            let driver = m.attribute("joint").ok_or_else(|| err("<mimic> has no joint".into()))?;
            let multiplier = number_attr(m, "multiplier", 1.0).map_err(err)?;
            let offset = number_attr(m, "offset", 0.0).map_err(err)?;
            Some((driver.to_string(), multiplier, offset))
        }
    };
    let joint = match kind {
        None => None,
        Some(kind) => {
            let a = match element("axis") {
                Some(a) => vec3(a, "xyz", [0.0; 3]).map_err(err)?,
                None => [1.0, 0.0, 0.0],
            };
            let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            if !(norm > 1e-9) {
                return Err(format!("joint `{name}` has a zero-length axis"));
            }
            let axis = [a[0] / norm, a[1] / norm, a[2] / norm];
            let limit = element("limit");
            let (lower, upper) = match (kind, limit) {
                (JointKind::Continuous, _) => (f64::NEG_INFINITY, f64::INFINITY),
                (_, None) => return Err(err(format!("a {ty} joint needs a <limit lower upper>"))),
                (_, Some(l)) => {
                    (number_attr(l, "lower", 0.0).map_err(err)?, number_attr(l, "upper", 0.0).map_err(err)?)
                }
            };
            if !(lower <= upper) {
                return Err(format!("joint `{name}` has limits [{lower}, {upper}] with lower > upper"));
            }
            let velocity = limit.map_or(Ok(0.0), |l| number_attr(l, "velocity", 0.0)).map_err(err)?;
            let max_velocity = if velocity > 0.0 { velocity } else { f64::INFINITY };
            // `acceleration` is secmpc's extension of `<limit>` (other readers ignore it).
            let acceleration = limit.map_or(Ok(0.0), |l| number_attr(l, "acceleration", 0.0)).map_err(err)?;
            if acceleration < 0.0 {
                return Err(err(format!("<limit acceleration> must be > 0, got {acceleration}")));
            }
            let max_acceleration = if acceleration > 0.0 { acceleration } else { f64::INFINITY };
            Some(TreeJoint {
                name: name.to_string(),
                kind,
                axis,
                lower,
                upper,
                max_velocity,
                max_acceleration,
                mimic: None,
            })
        }
    };
    Ok(JointXml { name: name.to_string(), line, parent, child, origin, joint, mimic })
}

/// The element children of `n` named `tag`.
fn children<'a, 'i>(n: Node<'a, 'i>, tag: &'static str) -> impl Iterator<Item = Node<'a, 'i>> {
    n.children().filter(move |c| c.is_element() && c.tag_name().name() == tag)
}

/// The first element child of `n` named `tag`.
fn child<'a, 'i>(n: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    n.children().find(|c| c.is_element() && c.tag_name().name() == tag)
}

/// A finite number attribute, or `default` when it is absent.
fn number_attr(n: Node<'_, '_>, attr: &str, default: f64) -> Result<f64, String> {
    let Some(text) = n.attribute(attr) else { return Ok(default) };
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("<{} {attr}=\"{text}\"> is not a finite number", n.tag_name().name())),
    }
}

/// Three finite numbers separated by white space, or `default` when the attribute is absent.
fn vec3(n: Node<'_, '_>, attr: &str, default: [f64; 3]) -> Result<[f64; 3], String> {
    let Some(text) = n.attribute(attr) else { return Ok(default) };
    let v: Vec<f64> = text.split_whitespace().filter_map(|s| s.parse::<f64>().ok()).filter(|v| v.is_finite()).collect();
    match (v.as_slice(), text.split_whitespace().count()) {
        (&[x, y, z], 3) => Ok([x, y, z]),
        _ => Err(format!("<{} {attr}=\"{text}\"> is not three finite numbers", n.tag_name().name())),
    }
}

/// `<origin xyz rpy>` as a pose (rpy: fixed-axis roll, pitch, yaw [rad]).
fn origin(o: Node<'_, '_>) -> Result<Pose, String> {
    let t = vec3(o, "xyz", [0.0; 3])?;
    let r = vec3(o, "rpy", [0.0; 3])?;
    Ok(Pose { translation: t, rotation: matrix_to_quat(&rpy(r[0], r[1], r[2])) })
}

/// What a `<collision>` element holds.
#[derive(Debug)]
enum Collision {
    Shape(Shape),
    /// A mesh file, loaded by the robot declaration.
    Mesh(MeshRef),
    /// A geometry element of another name (skipped with a warning).
    Unknown(String),
}

/// A `<collision>` element (on `line`) as a shape.
fn collision_shape(c: Node<'_, '_>, line: u32) -> Result<Collision, String> {
    let g = child(c, "geometry")
        .and_then(|g| g.children().find(Node::is_element))
        .ok_or("a <collision> has no <geometry>")?;
    let positive = |attr: &str| -> Result<f64, String> {
        let v = number_attr(g, attr, f64::NAN)?;
        if v > 0.0 { Ok(v) } else { Err(format!("<{}> needs a positive {attr}", g.tag_name().name())) }
    };
    let geometry = match g.tag_name().name() {
        "box" => {
            let s = vec3(g, "size", [f64::NAN; 3])?;
            if !s.iter().all(|v| *v > 0.0) {
                return Err("a collision shape has a non-positive size".into());
            }
            Geometry::Box { half_extents: [s[0] / 2.0, s[1] / 2.0, s[2] / 2.0] }
        }
        "sphere" => Geometry::Sphere { radius: positive("radius")? },
        "cylinder" => Geometry::Cylinder { radius: positive("radius")?, half_length: positive("length")? / 2.0 },
        "capsule" => Geometry::Capsule { radius: positive("radius")?, half_length: positive("length")? / 2.0 },
        "mesh" => {
            let filename = g.attribute("filename").ok_or("a <mesh> has no filename")?.to_string();
            let scale = vec3(g, "scale", [1.0; 3])?;
            if scale.contains(&0.0) {
                return Err(format!("<mesh scale=\"{}\"> flattens the mesh", g.attribute("scale").unwrap_or_default()));
            }
            let origin = child(c, "origin").map_or(Ok(Pose::IDENTITY), origin)?;
            return Ok(Collision::Mesh(MeshRef { filename, scale, origin, line }));
        }
        other => return Ok(Collision::Unknown(other.to_string())),
    };
    let origin = child(c, "origin").map_or(Ok(Pose::IDENTITY), origin)?;
    Ok(Collision::Shape(Shape { geometry, origin }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn urdf(joints: &str, links: &str) -> String {
        format!("<robot name=\"r\">{links}{joints}</robot>")
    }

    fn error(text: &str) -> String {
        parse_urdf(text).err().unwrap_or_default()
    }

    #[test]
    fn a_joint_loop_is_an_error() {
        let links = "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>";
        let joints = "<joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\
                      <joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"c\"/></joint>\
                      <joint name=\"j3\" type=\"fixed\"><parent link=\"c\"/><child link=\"b\"/></joint>";
        let e = error(&urdf(joints, links));
        assert!(e.contains("loop"), "{e}");
    }

    #[test]
    fn a_missing_parent_link_is_named() {
        let links = "<link name=\"a\"/><link name=\"b\"/>";
        let joints = "<joint name=\"j1\" type=\"fixed\"><parent link=\"zz\"/><child link=\"b\"/></joint>";
        let e = error(&urdf(joints, links));
        assert!(e.contains("joint `j1` (line 1): its parent link `zz` does not exist"), "{e}");
    }

    #[test]
    fn a_zero_axis_is_an_error() {
        let links = "<link name=\"a\"/><link name=\"b\"/>";
        let joints = "<joint name=\"j1\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 0\"/>\
                      <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>";
        let e = error(&urdf(joints, links));
        assert!(e.contains("zero-length axis"), "{e}");
    }

    /// A chain `j1 → j2 = 2 j1 + 0.1 → j3 = −0.5 j2 + 0.2` resolves to `j3 = −j1 + 0.15`, and
    /// the mimics' limits narrow the driver's range.
    #[test]
    fn mimic_chains_resolve_to_the_driver_and_narrow_its_limits() {
        let links = "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/><link name=\"d\"/>";
        let joint = |name: &str, child: &str, limit: &str, mimic: &str| {
            format!(
                "<joint name=\"{name}\" type=\"revolute\"><parent link=\"a\"/><child link=\"{child}\"/>\
                 <limit {limit} effort=\"1\" velocity=\"2\"/>{mimic}</joint>"
            )
        };
        let joints = [
            joint("j3", "d", "lower=\"-1\" upper=\"1\"", "<mimic joint=\"j2\" multiplier=\"-0.5\" offset=\"0.2\"/>"),
            joint("j1", "b", "lower=\"-3\" upper=\"3\"", ""),
            joint("j2", "c", "lower=\"-1.9\" upper=\"5\"", "<mimic joint=\"j1\" multiplier=\"2\" offset=\"0.1\"/>"),
        ]
        .concat();
        let tree = parse_urdf(&urdf(&joints, links)).unwrap_or_else(|e| panic!("{e}"));
        let by_name = |n: &str| tree.links.iter().find(|l| l.name == n).and_then(|l| l.joint.clone()).expect(n);
        let b = tree.links.iter().position(|l| l.name == "b").expect("b");
        let (j1, j2, j3) = (by_name("b"), by_name("c"), by_name("d"));
        assert_eq!(j1.mimic, None);
        assert_eq!(j2.mimic, Some(TreeMimic { driver_link: b, multiplier: 2.0, offset: 0.1 }));
        let m3 = j3.mimic.expect("j3 is a mimic");
        assert_eq!((m3.driver_link, m3.multiplier), (b, -1.0));
        assert!((m3.offset - 0.15).abs() < 1e-15);
        // j2 ∈ [−1.9, 5] ⇒ j1 ∈ [−1, 2.45]; j3 = −j1 + 0.15 ∈ [−1, 1] ⇒ j1 ∈ [−0.85, 1.15].
        assert!((j1.lower + 0.85).abs() < 1e-12 && (j1.upper - 1.15).abs() < 1e-12, "{j1:?}");
        // |j̇2| ≤ 2 ⇒ |j̇1| ≤ 1.
        assert_eq!(j1.max_velocity, 1.0);
    }

    #[test]
    fn broken_mimics_are_named() {
        let links = "<link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>";
        let joint = |name: &str, child: &str, mimic: &str| {
            format!(
                "<joint name=\"{name}\" type=\"prismatic\"><parent link=\"a\"/><child link=\"{child}\"/>\
                 <limit lower=\"0\" upper=\"1\" velocity=\"1\"/><mimic joint=\"{mimic}\"/></joint>"
            )
        };
        let tree = parse_urdf(&urdf(&joint("j1", "b", "j0"), "<link name=\"a\"/><link name=\"b\"/>")).expect("loads");
        assert!(tree.links[1].joint.as_ref().is_some_and(|j| j.mimic.is_none()), "independent");
        assert_eq!(tree.warnings.len(), 1);
        assert!(tree.warnings[0].contains("mimic joint `j1` (line 1) follows `j0`, which is not a joint"));
        let e = error(&urdf(&(joint("j1", "b", "j2") + &joint("j2", "c", "j1")), links));
        assert!(e.contains("cycle of mimic joints"), "{e}");
        let offset = "<joint name=\"j2\" type=\"prismatic\"><parent link=\"a\"/><child link=\"c\"/>\
                      <limit lower=\"0\" upper=\"1\"/><mimic joint=\"j1\" offset=\"5\"/></joint>";
        let j1 = "<joint name=\"j1\" type=\"prismatic\"><parent link=\"a\"/><child link=\"b\"/>\
                  <limit lower=\"0\" upper=\"1\"/></joint>";
        let e = error(&urdf(&format!("{j1}{offset}"), links));
        assert!(e.contains("the limits of mimic joint `j2` leave its driver `j1` no range"), "{e}");
    }

    /// Parts that kinematics do not use — visuals with materials and an empty texture,
    /// inertials, `<gazebo>`, `<transmission>`, unknown elements and attributes — are ignored.
    #[test]
    fn parts_we_do_not_use_do_not_stop_loading() {
        let text = r#"<?xml version="1.0"?>
            <robot name="r" xmlns:xacro="http://ros.org/wiki/xacro">
              <material name="grey"><color rgba="0.5 0.5 0.5 1"/><texture/></material>
              <link name="a">
                <visual><geometry><mesh filename="package://x/a.dae"/></geometry>
                  <material name="m"><texture /></material></visual>
                <inertial><mass value="1"/></inertial>
                <collision><origin xyz="0 0 0.1"/><geometry><sphere radius="0.2"/></geometry></collision>
                <collision><geometry><mesh filename="package://x/a.stl" scale="1 1 1"/></geometry></collision>
              </link>
              <link name="b"><sensor_thing foo="bar"/>
                <collision><geometry><heightmap size="1"/></geometry></collision></link>
              <joint name="j" type="revolute" unknown_attr="1">
                <parent link="a"/><child link="b"/><axis xyz="0 0 2"/>
                <limit lower="-1" upper="1" effort="10"/>
                <dynamics damping="0.1"/><safety_controller k_velocity="1"/><calibration rising="0"/>
              </joint>
              <gazebo reference="a"><material>Gazebo/Grey</material><mu1>0.2</mu1></gazebo>
              <transmission name="t"><type>transmission_interface/SimpleTransmission</type>
                <joint name="j"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
                <actuator name="m"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
              <xacro:property name="p" value="1"/>
            </robot>"#;
        let tree = parse_urdf(text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(tree.links.len(), 2);
        let mesh = MeshRef { filename: "package://x/a.stl".into(), scale: [1.0; 3], origin: Pose::IDENTITY, line: 9 };
        assert_eq!(tree.links[0].meshes, [mesh]);
        assert_eq!(tree.warnings.len(), 1);
        assert!(
            tree.warnings[0].contains("link `b` (line 12): collision geometry <heightmap> is not used"),
            "{:?}",
            tree.warnings
        );
        assert_eq!(tree.links[0].shapes.len(), 1);
        let j = tree.links[1].joint.as_ref().expect("joint");
        assert_eq!((j.axis, j.lower, j.upper, j.max_velocity), ([0.0, 0.0, 1.0], -1.0, 1.0, f64::INFINITY));
    }

    #[test]
    fn malformed_numbers_name_the_joint_and_line() {
        let links = "<link name=\"a\"/><link name=\"b\"/>";
        let joints =
            "<joint name=\"j1\" type=\"fixed\">\n<origin xyz=\"0 0\"/><parent link=\"a\"/><child link=\"b\"/></joint>";
        let e = error(&urdf(joints, links));
        assert!(e.contains("joint `j1` (line 1): <origin xyz=\"0 0\"> is not three finite numbers"), "{e}");
        let joints = "<joint name=\"j2\" type=\"prismatic\"><parent link=\"a\"/><child link=\"b\"/>\
                      <limit lower=\"zero\" upper=\"1\"/></joint>";
        let e = error(&urdf(joints, links));
        assert!(e.contains("joint `j2` (line 1): <limit lower=\"zero\"> is not a finite number"), "{e}");
    }

    #[test]
    fn broken_xml_and_unsupported_joints_are_errors() {
        assert!(error("<robot name=\"r\"><link name=\"a\"></robot>").contains("not well-formed XML"));
        assert!(error("<model/>").contains("not <robot>"));
        let links = "<link name=\"a\"/><link name=\"b\"/>";
        let joints = "<joint name=\"base\" type=\"floating\"><parent link=\"a\"/><child link=\"b\"/></joint>";
        let e = error(&urdf(joints, links));
        assert!(e.contains("joint `base` (line 1) has type floating, which is not supported"), "{e}");
        let joints = "<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/></joint>";
        assert!(error(&urdf(joints, links)).contains("needs a <limit"));
    }
}
