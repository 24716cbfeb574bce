//! Robot declarations: `robot NAME = MODEL(...) [at ...] [home (...)] [limits [lo, hi]]
//! [max_acceleration (...)]`.
//!
//! Every model is first a [`LinkTree`] — links in tree order with the joint that moves each —
//! whether it comes from a URDF file ([`crate::urdf::parse_urdf`]) or is built in
//! ([`builtin`]: the point and quadrotor robots). One function then turns a tree into the
//! scene's frames and joints, so both kinds of robot name their frames and joints alike
//! (`NAME.link`, `NAME.joint`).

use std::path::PathBuf;

use secmpc_dsl::ast::{self, ClauseKind, member_path};
use secmpc_dsl::diag::did_you_mean;
use secmpc_dsl::{Diagnostic, FileId, Span};
use secmpc_runtime::program::{Geometry, Joint, JointKind, MimicJoint, Pose, RobotModel, Shape};

use crate::check::Checker;
use crate::index::Target;
use crate::typed::{FrameIr, RobotIr};
use crate::urdf::parse_urdf;

/// A robot model as a tree of links, parents first (`links[0]` is the root).
#[derive(Debug, Clone)]
pub struct LinkTree {
    pub name: String,
    pub links: Vec<Link>,
    /// Other parts of the description that were ignored, for warnings.
    pub warnings: Vec<String>,
}

/// One link: its name, the joint that connects it to its parent, and its shapes.
#[derive(Debug, Clone)]
pub struct Link {
    pub name: String,
    /// Index of the parent link (`None` for the root).
    pub parent: Option<usize>,
    /// Transform from the parent link to the joint frame.
    pub origin: Pose,
    /// The joint moving this link (`None`: fixed or root).
    pub joint: Option<TreeJoint>,
    pub shapes: Vec<Shape>,
    /// Collision meshes still to be read (they become [`Geometry::Convex`] shapes).
    pub meshes: Vec<MeshRef>,
}

/// A URDF `<collision>` mesh: `<mesh filename scale>` under an `<origin>`.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshRef {
    /// As written: relative to the URDF, `package://NAME/...` or `file://...`.
    pub filename: String,
    /// Per-axis scale of the mesh's coordinates (non-zero).
    pub scale: [f64; 3],
    /// Pose of the mesh in the link.
    pub origin: Pose,
    /// Line of the `<collision>` element.
    pub line: u32,
}

/// A movable joint of a [`LinkTree`].
#[derive(Debug, Clone)]
pub struct TreeJoint {
    pub name: String,
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: [f64; 3],
    /// Position limits [rad or m]; infinite for continuous joints.
    pub lower: f64,
    pub upper: f64,
    /// Speed limit [rad/s or m/s]; infinite when not given.
    pub max_velocity: f64,
    /// Acceleration limit [rad/s² or m/s²]; infinite when not given.
    pub max_acceleration: f64,
    /// `Some`: the joint follows another and is no configuration coordinate.
    pub mimic: Option<TreeMimic>,
}

/// A mimic joint's law `θ = multiplier · θ_driver + offset`, resolved through chains of
/// mimics so that the driver is never itself a mimic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TreeMimic {
    /// The link whose joint drives this one (an index into [`LinkTree::links`]).
    pub driver_link: usize,
    pub multiplier: f64,
    /// [rad or m]
    pub offset: f64,
}

/// The built-in robot models.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Builtin {
    /// A point on `dim` (1 to 3) prismatic joints along x, y, z; a sphere of radius 0.05 m.
    Point { dim: u8 },
    /// A point mass on three prismatic joints; a 0.30 × 0.30 × 0.06 m box.
    Quadrotor,
}

/// The quadrotor's acceleration limit [m/s²]: the norm of the acceleration the built-in
/// plant's vehicle can produce (`PlantConfig::drone_max_accel`). The plan limits each axis to
/// `8/√3 ≈ 4.62` m/s², so that the box of per-axis limits lies inside that ball.
pub const QUADROTOR_MAX_ACCELERATION: f64 = 8.0;

/// The link tree of a built-in robot: `base`, then one stage per axis (`x_stage`,
/// `y_stage`, …), the last one named `body` and carrying the shape. Joints are named `x`,
/// `y`, `z` and share the position limits `[lo, hi]` [m]; the quadrotor's have the
/// acceleration limit [`QUADROTOR_MAX_ACCELERATION`]` / √3`, a point's none.
pub fn builtin(model: Builtin, (lo, hi): (f64, f64)) -> LinkTree {
    let (dim, max_acceleration) = match model {
        Builtin::Point { dim } => (dim as usize, f64::INFINITY),
        Builtin::Quadrotor => (3, QUADROTOR_MAX_ACCELERATION / 3.0_f64.sqrt()),
    };
    let mut links = vec![Link {
        name: "base".into(),
        parent: None,
        origin: Pose::IDENTITY,
        joint: None,
        shapes: Vec::new(),
        meshes: Vec::new(),
    }];
    for (k, axis_name) in ["x", "y", "z"].iter().enumerate().take(dim) {
        let mut axis = [0.0; 3];
        axis[k] = 1.0;
        let last = k + 1 == dim;
        let geometry = match model {
            Builtin::Quadrotor => Geometry::Box { half_extents: [0.15, 0.15, 0.03] },
            Builtin::Point { .. } => Geometry::Sphere { radius: 0.05 },
        };
        links.push(Link {
            name: if last { "body".to_string() } else { format!("{axis_name}_stage") },
            parent: Some(k),
            origin: Pose::IDENTITY,
            joint: Some(TreeJoint {
                name: (*axis_name).to_string(),
                kind: JointKind::Prismatic,
                axis,
                lower: lo,
                upper: hi,
                max_velocity: f64::INFINITY,
                max_acceleration,
                mimic: None,
            }),
            shapes: if last { vec![Shape { geometry, origin: Pose::IDENTITY }] } else { Vec::new() },
            meshes: Vec::new(),
        });
    }
    let name = match model {
        Builtin::Point { .. } => "point",
        Builtin::Quadrotor => "quadrotor",
    };
    LinkTree { name: name.into(), links, warnings: Vec::new() }
}

impl<'a> Checker<'a> {
    /// Declares a robot: reads its clauses and model, adds its frames and joints to the scene.
    pub(crate) fn robot(&mut self, r: &'a ast::Robot, file: FileId) -> Option<usize> {
        let mut base = Pose::IDENTITY;
        let mut home: Option<(Vec<f64>, Span)> = None;
        let mut limits: Option<(f64, f64)> = None;
        let mut max_acceleration: Option<(Vec<f64>, Span)> = None;
        for c in self.unique_clauses(&r.clauses, &["at", "home", "limits", "max_acceleration"], "a robot") {
            match &c.kind {
                ClauseKind::At { position, rotation } => base = self.placement(position, rotation.as_ref())?,
                ClauseKind::Home(values) => {
                    let mut v = Vec::new();
                    for e in values {
                        v.push(self.number(e, "a home joint position", false)?);
                    }
                    home = Some((v, c.span));
                }
                ClauseKind::MaxAcceleration(values) => {
                    let mut v = Vec::new();
                    for e in values {
                        let a = self.number(e, "an acceleration limit", false)?;
                        if !(a > 0.0) {
                            self.diags.push(Diagnostic::error(
                                "invalid-value",
                                format!("an acceleration limit must be > 0, got {a}"),
                                e.span,
                                "not a positive limit",
                            ));
                            return None;
                        }
                        v.push(a);
                    }
                    max_acceleration = Some((v, c.span));
                }
                ClauseKind::Limits(lo, hi) => {
                    let (l, h) = (self.number(lo, "a joint limit", false)?, self.number(hi, "a joint limit", false)?);
                    if !(l < h) {
                        self.diags.push(Diagnostic::error(
                            "invalid-value",
                            "joint limits must have lower < upper",
                            c.span,
                            "empty range",
                        ));
                        return None;
                    }
                    limits = Some((l, h));
                }
                ClauseKind::Shape(_) => {}
            }
        }
        let (tree, model) = self.robot_model(r, file, limits)?;
        let robot_index = self.out.scene.robots.len();
        let first_joint = self.out.scene.joints.len();
        let links = self.add_link_tree(&tree, &r.name.name, base, r.name.span);
        let joints: Vec<usize> = (first_joint..self.out.scene.joints.len()).collect();
        self.set_home(&joints, home, r);
        if let Some((values, span)) = max_acceleration {
            self.set_max_acceleration(&joints, &values, span, r);
        }
        let base_frame = links.first().map_or(0, |(_, f)| *f);
        let name = r.name.name.clone();
        self.out.scene.robots.push(RobotIr { name, model, base_frame, joints, links, span: r.name.span });
        Some(robot_index)
    }

    /// The link tree of `urdf("path")`, `point(dim)` or `quadrotor()`, with the arguments
    /// checked. `limits` are the built-in robots' joint limits (infinite when not given).
    fn robot_model(
        &mut self,
        r: &ast::Robot,
        file: FileId,
        limits: Option<(f64, f64)>,
    ) -> Option<(LinkTree, RobotModel)> {
        let call = &r.model;
        let wrong_arguments = |message: &str, label: &str| {
            Diagnostic::error("wrong-arguments", message.to_string(), call.span, label.to_string())
        };
        let limits = limits.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        match call.func.name.as_str() {
            "urdf" => {
                let (path, full, text) = self.read_description(call, file)?;
                let mut tree = match parse_urdf(&text) {
                    Ok(t) => t,
                    Err(e) => {
                        self.diags.push(Diagnostic::error(
                            "bad-urdf",
                            format!("cannot load `{path}`: {e}"),
                            call.span,
                            "malformed URDF",
                        ));
                        return None;
                    }
                };
                for w in &tree.warnings {
                    self.diags.push(Diagnostic::warning(
                        "urdf-ignored",
                        format!("in `{path}`: {w}"),
                        call.span,
                        "part of the description ignored",
                    ));
                }
                let mut broken = false;
                for link in &mut tree.links {
                    for m in std::mem::take(&mut link.meshes) {
                        match crate::mesh::shape(self.loader, &full, &m) {
                            Ok(s) => link.shapes.push(s),
                            Err(e) => {
                                broken = true;
                                self.diags.push(Diagnostic::error(
                                    "bad-mesh",
                                    format!(
                                        "in `{path}`: link `{}` (line {}): collision mesh `{}`: {e}",
                                        link.name, m.line, m.filename
                                    ),
                                    call.span,
                                    "a collision mesh that cannot be used",
                                ));
                            }
                        }
                    }
                }
                if broken {
                    return None;
                }
                Some((tree, RobotModel::Urdf { path }))
            }
            "point" => {
                let [arg] = call.args.as_slice() else {
                    self.diags.push(wrong_arguments(
                        "`point` takes its dimension",
                        "expected point(1), point(2) or point(3)",
                    ));
                    return None;
                };
                let d = self.number(&arg.value, "the dimension of a point robot", true)?;
                if ![1.0, 2.0, 3.0].contains(&d) {
                    self.diags.push(Diagnostic::error(
                        "invalid-value",
                        format!("a point robot has 1, 2 or 3 dimensions, not {d}"),
                        arg.span,
                        "expected 1, 2 or 3",
                    ));
                    return None;
                }
                let dim = d as u8;
                Some((builtin(Builtin::Point { dim }, limits), RobotModel::Point { dim }))
            }
            "quadrotor" => {
                if !call.args.is_empty() {
                    self.diags.push(wrong_arguments("`quadrotor` takes no arguments", "expected quadrotor()"));
                    return None;
                }
                Some((builtin(Builtin::Quadrotor, limits), RobotModel::Quadrotor))
            }
            other => {
                let mut d = Diagnostic::error(
                    "unknown-robot-model",
                    format!("unknown robot model `{other}`"),
                    call.func.span,
                    "not a robot model",
                );
                d = match did_you_mean(other, ["urdf", "point", "quadrotor"]) {
                    Some(s) => d.with_help(format!("did you mean `{s}`?")),
                    None => d.with_help("robots are urdf(\"path\"), point(1|2|3) or quadrotor()"),
                };
                self.diags.push(d);
                None
            }
        }
    }

    /// The path as written, the path read and the text of `urdf("path")`'s file: `std/...`
    /// paths are the stdlib's resources, `package://NAME/...` is found over the package path
    /// ([`crate::Loader::resolve_package`]), others are relative to the declaring file's
    /// directory.
    fn read_description(&mut self, call: &ast::Call, file: FileId) -> Option<(String, PathBuf, String)> {
        let [arg] = call.args.as_slice() else {
            self.diags.push(Diagnostic::error(
                "wrong-arguments",
                "`urdf` takes one path",
                call.span,
                "expected urdf(\"path\")",
            ));
            return None;
        };
        let ast::ExprKind::Str(path) = &arg.value.kind else {
            self.diags.push(Diagnostic::error(
                "type-mismatch",
                "`urdf` takes a path in quotes",
                arg.span,
                "expected a string",
            ));
            return None;
        };
        let dir = self.dirs.get(&file).cloned().unwrap_or_default();
        let full = if path.value.starts_with(crate::load::STD_PREFIX) {
            PathBuf::from(&path.value)
        } else if path.value.starts_with("package://") {
            match self.loader.resolve_package(&path.value, &dir.join("robot.urdf")) {
                Ok(p) => p,
                Err(e) => {
                    let d = Diagnostic::error(
                        "missing-file",
                        format!("cannot find `{}`: {e}", path.value),
                        call.span,
                        "URDF file",
                    )
                    .with_help("add the folder that holds the package with --package-path DIR or SECMPC_PACKAGE_PATH");
                    self.diags.push(d);
                    return None;
                }
            }
        } else {
            dir.join(&path.value)
        };
        self.index.use_(path.span, path.span, Target::File(full.clone()));
        match self.loader.read(&full) {
            Ok(b) => Some((path.value.clone(), full, String::from_utf8_lossy(&b).into_owned())),
            Err(e) => {
                self.diags.push(Diagnostic::error(
                    "missing-file",
                    format!("cannot read `{}`: {e}", path.value),
                    call.span,
                    "URDF file",
                ));
                None
            }
        }
    }

    /// Adds a tree's links as frames (`prefix.link`, the root at `base` in the world), its
    /// joints as configuration joints and its mimic joints as mimics (`prefix.joint`).
    /// Returns link name → frame.
    fn add_link_tree(&mut self, tree: &LinkTree, prefix: &str, base: Pose, span: Span) -> Vec<(String, usize)> {
        let mut links = Vec::with_capacity(tree.links.len());
        let mut frame_of_link: Vec<usize> = Vec::with_capacity(tree.links.len());
        let mut joint_of_link: Vec<Option<usize>> = Vec::with_capacity(tree.links.len());
        for link in &tree.links {
            let (parent, origin) = match link.parent {
                None => (0, base),
                Some(p) => (frame_of_link[p], link.origin),
            };
            let joint = link.joint.as_ref().filter(|j| j.mimic.is_none()).map(|j| {
                self.out.scene.joints.push(Joint {
                    name: format!("{prefix}.{}", j.name),
                    kind: j.kind,
                    axis: j.axis,
                    lower: j.lower,
                    upper: j.upper,
                    max_velocity: j.max_velocity,
                    max_acceleration: j.max_acceleration,
                    home: 0.0,
                    frame: 0,
                });
                self.out.scene.joints.len() - 1
            });
            self.out.scene.frames.push(FrameIr {
                name: format!("{prefix}.{}", link.name),
                parent: Some(parent),
                origin,
                joint,
                object: None,
                shapes: link.shapes.clone(),
                span,
            });
            let f = self.out.scene.frames.len() - 1;
            if let Some(j) = joint {
                self.out.scene.joints[j].frame = f;
            }
            frame_of_link.push(f);
            joint_of_link.push(joint);
            links.push((link.name.clone(), f));
        }
        for (l, link) in tree.links.iter().enumerate() {
            let Some((j, m)) = link.joint.as_ref().and_then(|j| j.mimic.map(|m| (j, m))) else { continue };
            // The tree resolves mimics to a driver with a configuration joint.
            let Some(driver) = joint_of_link[m.driver_link] else { continue };
            self.out.scene.mimics.push(MimicJoint {
                name: format!("{prefix}.{}", j.name),
                kind: j.kind,
                axis: j.axis,
                driver,
                multiplier: m.multiplier,
                offset: m.offset,
                frame: frame_of_link[l],
            });
        }
        links
    }

    /// Acceleration limits from `max_acceleration (...)` [rad/s² or m/s²]: one value for every
    /// joint, or one per joint in order (replacing the description's).
    fn set_max_acceleration(&mut self, joints: &[usize], values: &[f64], span: Span, r: &ast::Robot) {
        if values.len() != 1 && values.len() != joints.len() {
            let d = Diagnostic::error(
                "wrong-arity",
                format!(
                    "`{}` has {} joints but `max_acceleration` gives {} values",
                    r.name.name,
                    joints.len(),
                    values.len()
                ),
                span,
                format!("expected 1 or {} values", joints.len()),
            )
            .with_help(self.joint_order(joints));
            self.diags.push(d);
            return;
        }
        for (k, &j) in joints.iter().enumerate() {
            self.out.scene.joints[j].max_acceleration = values[k.min(values.len() - 1)];
        }
    }

    /// "joints in order: a, b, …", the help of a clause with one value per joint.
    fn joint_order(&self, joints: &[usize]) -> String {
        format!(
            "joints in order: {}",
            joints.iter().map(|&j| member_path(&self.out.scene.joints[j].name)).collect::<Vec<_>>().join(", ")
        )
    }

    /// Home positions: given (checked against count and limits), or 0 clamped into the limits.
    fn set_home(&mut self, joints: &[usize], home: Option<(Vec<f64>, Span)>, r: &ast::Robot) {
        match home {
            Some((values, span)) => {
                if values.len() != joints.len() {
                    self.diags.push(
                        Diagnostic::error(
                            "wrong-arity",
                            format!(
                                "`{}` has {} joints but `home` gives {} values",
                                r.name.name,
                                joints.len(),
                                values.len()
                            ),
                            span,
                            format!("expected {} values", joints.len()),
                        )
                        .with_help(self.joint_order(joints)),
                    );
                    return;
                }
                for (&j, v) in joints.iter().zip(values) {
                    let jt = &mut self.out.scene.joints[j];
                    if v < jt.lower || v > jt.upper {
                        let msg = format!(
                            "home position {v} of `{}` is outside its limits [{}, {}]",
                            jt.name, jt.lower, jt.upper
                        );
                        self.diags.push(Diagnostic::error("invalid-value", msg, span, "outside the joint limits"));
                    }
                    jt.home = v;
                }
            }
            None => {
                for &j in joints {
                    let jt = &mut self.out.scene.joints[j];
                    jt.home = 0.0_f64.clamp(jt.lower, jt.upper);
                }
            }
        }
    }
}
