//! Lowering: the typed program → the runtime's [`Program`].
//!
//! Each constraint becomes one feature graph computing its residual: `lhs − rhs` for `==` and
//! `<=`, `rhs − lhs` for `>=` (so the runtime only sees `r = 0` and `r ≤ 0`); rotations and
//! poses compare through the chordal difference. Identical subexpressions share a node.

use std::collections::HashMap;

use secmpc_dsl::{SourceMap, Span};
use secmpc_runtime::program::{
    Constraint, Cost, Dof, Event, FORMAT_VERSION, FeatureGraph, Frame, ModeChange, Node, Object, Op, Phase, Program,
    Robot, Scenario, ScenarioEvent, Scene, SourceInfo, SourceLoc,
};

use crate::typed::{Checked, ConstraintIr, Residual, TExpr, TKind};

/// Lowers a checked program. `root` is the root file's display name.
pub fn lower(c: &Checked, sources: &SourceMap, root: &str) -> Program {
    let loc = |s: Span| source_loc(sources, s);
    let frames = c
        .scene
        .frames
        .iter()
        .map(|f| Frame {
            name: f.name.clone(),
            parent: f.parent,
            origin: f.origin,
            joint: f.joint,
            object: f.object,
            shapes: f.shapes.clone(),
        })
        .collect();
    let robots = c
        .scene
        .robots
        .iter()
        .map(|r| Robot {
            name: r.name.clone(),
            model: r.model.clone(),
            base_frame: r.base_frame,
            joints: r.joints.clone(),
        })
        .collect();
    let objects =
        c.scene.objects.iter().map(|o| Object { name: o.name.clone(), frame: o.frame, initial_pose: o.pose }).collect();
    let dofs = c
        .dofs
        .iter()
        .map(|d| Dof {
            name: d.name.clone(),
            kind: d.kind,
            lower: d.lower.clone(),
            upper: d.upper.clone(),
            init: d.init.as_ref().map(graph_of),
            at: loc(d.span),
        })
        .collect();
    let phases = c
        .phases
        .iter()
        .map(|p| Phase {
            name: p.name.clone(),
            at: loc(p.span),
            waypoint: p.waypoint.iter().map(|k| constraint(k, sources)).collect(),
            running: p.running.iter().map(|k| constraint(k, sources)).collect(),
            costs: p
                .costs
                .iter()
                .map(|k| Cost { name: k.name.clone(), at: loc(k.span), graph: graph_of(&k.expr), weight: k.weight })
                .collect(),
            modes: p.modes.iter().map(|(o, m, _)| ModeChange { object: *o, mode: *m }).collect(),
            events: p.events.iter().map(|(k, f)| Event { kind: k.clone(), frames: f.clone() }).collect(),
            restart: p.restart,
        })
        .collect();
    let scenarios = c
        .scenarios
        .iter()
        .map(|s| Scenario {
            name: s.name.clone(),
            events: s
                .events
                .iter()
                .map(|(t, a, span)| ScenarioEvent { trigger: *t, action: a.clone(), at: loc(*span) })
                .collect(),
        })
        .collect();
    Program {
        format_version: FORMAT_VERSION,
        source: SourceInfo { root: root.to_string(), hash: source_hash(sources) },
        scene: Scene { frames },
        robots,
        joints: c.scene.joints.clone(),
        mimics: c.scene.mimics.clone(),
        dofs,
        objects,
        phases,
        repeat_from: c.repeat_from,
        options: c.options,
        scenarios,
    }
}

fn source_loc(sources: &SourceMap, s: Span) -> SourceLoc {
    match sources.get(s.file) {
        Some(f) => {
            let (line, column) = f.line_col(s.start);
            SourceLoc { file: f.name.clone(), line: line as u32, column: column as u32 }
        }
        None => SourceLoc { file: String::new(), line: 0, column: 0 },
    }
}

/// FNV-1a (64 bit) over every source file's name and text, as hex.
fn source_hash(sources: &SourceMap) -> String {
    let mut h = FNV_OFFSET;
    for (_, f) in sources.files() {
        h = fnv1a(h, f.name.bytes().chain([0u8]).chain(f.text.bytes()));
    }
    format!("{h:016x}")
}

/// The FNV-1a (64 bit) hash of no bytes.
pub(crate) const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a (64 bit): the hash `h` continued over `bytes`.
pub(crate) fn fnv1a(mut h: u64, bytes: impl IntoIterator<Item = u8>) -> u64 {
    for b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn constraint(k: &ConstraintIr, sources: &SourceMap) -> Constraint {
    let text = sources
        .get(k.span.file)
        .map(|f| f.slice(k.span).split_whitespace().collect::<Vec<_>>().join(" "))
        .unwrap_or_default();
    let mut g = GraphBuilder::default();
    let out = match k.residual() {
        Residual::Side(e) => g.add(e),
        Residual::Op(op, args) => g.op(op, &args),
    };
    Constraint {
        name: k.name.clone(),
        at: source_loc(sources, k.span),
        text,
        kind: k.kind(),
        graph: FeatureGraph { nodes: g.nodes, output: out },
        scale: k.scale,
        tolerance: k.tol,
    }
}

/// The graph computing one expression.
fn graph_of(e: &TExpr) -> FeatureGraph {
    let mut g = GraphBuilder::default();
    let output = g.add(e);
    FeatureGraph { nodes: g.nodes, output }
}

/// Builds a graph with common subexpressions shared.
#[derive(Default)]
struct GraphBuilder {
    nodes: Vec<Node>,
    memo: HashMap<String, usize>,
}

impl GraphBuilder {
    fn push(&mut self, op: Op, args: Vec<usize>) -> usize {
        let key = format!("{op:?}{args:?}");
        if let Some(&i) = self.memo.get(&key) {
            return i;
        }
        self.nodes.push(Node { op, args });
        let i = self.nodes.len() - 1;
        self.memo.insert(key, i);
        i
    }

    fn add(&mut self, e: &TExpr) -> usize {
        match &e.kind {
            TKind::Const(v) => {
                let ty = e.ty.value_type().unwrap_or(secmpc_runtime::program::ValueType::Vec(1));
                self.push(Op::Const { ty, value: v.clone() }, Vec::new())
            }
            TKind::Node(op, args) => {
                let a: Vec<usize> = args.iter().map(|x| self.add(x)).collect();
                self.push(op.clone(), a)
            }
            // Frames, strings and errors never reach lowering (the checker rejects them).
            TKind::Frame(_) | TKind::Str(_) | TKind::Error => {
                self.push(Op::Const { ty: secmpc_runtime::program::ValueType::Vec(1), value: vec![0.0] }, Vec::new())
            }
        }
    }

    fn op(&mut self, op: Op, args: &[&TExpr]) -> usize {
        let a: Vec<usize> = args.iter().map(|x| self.add(x)).collect();
        self.push(op, a)
    }
}
