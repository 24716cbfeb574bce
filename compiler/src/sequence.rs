//! Checks that need the whole expanded sequence: constraints no decision variable can
//! influence given the objects' modes at their phase (and, among them, constant ones that can
//! never hold), waypoints out of a robot's reach ([`crate::feasibility`]), objects that start
//! sliding while attached, and DOFs no constraint uses. A function from the expanded program
//! ([`Checked`]) to diagnostics.

use secmpc_dsl::Span;
use secmpc_dsl::diag::Diagnostic;
use secmpc_runtime::eval::Kind;
use secmpc_runtime::program::{Mode, ModeTimeline, Op, mode_timeline};

use crate::feasibility;
use crate::typed::{Checked, TExpr, TKind};

/// Every check of the whole sequence; returns the diagnostics found.
pub fn check_sequence(c: &Checked) -> Vec<Diagnostic> {
    let mut diags = Vec::new();
    let timeline =
        mode_timeline(c.scene.objects.len(), c.phases.iter().map(|p| p.modes.iter().map(|&(o, m, _)| (o, m))));
    check_influence(c, &timeline, &mut diags);
    feasibility::check_reach(c, &timeline, &mut diags);
    check_unused_dofs(c, &mut diags);
    diags
}

/// Constraints that no decision variable can change, given the modes in force; a constant
/// one that is violated is reported as never holding.
fn check_influence(checked: &Checked, timeline: &ModeTimeline, diags: &mut Vec<Diagnostic>) {
    let objects = checked.scene.objects.len();
    let mut reported: Vec<Span> = Vec::new();
    for k in 0..checked.phases.len() {
        let before = |o: usize| k.checked_sub(1).and_then(|j| timeline.get(j, o).mode);
        for &(o, m, span) in &checked.phases[k].modes.clone() {
            if matches!(m, Mode::Sliding { .. }) && matches!(before(o), Some(Mode::Attached { .. })) {
                let name = checked.scene.objects[o].name.clone();
                diags.push(
                    Diagnostic::error(
                        "slide-while-attached",
                        format!("`{name}` cannot start sliding while it is attached"),
                        span,
                        "still attached",
                    )
                    .with_help(format!("release it first: `mode {name} released` in an earlier phase")),
                );
            }
        }
        // Whether decision variables move each object at this phase.
        let modes: Vec<bool> = (0..objects)
            .map(|o| {
                let state = timeline.get(k, o);
                let previous = state.since.and_then(|s| s.checked_sub(1)).and_then(|s| timeline.get(s, o).mode);
                state.moved_by_decisions(previous)
            })
            .collect();
        let phase = &checked.phases[k];
        let mut bad: Vec<(Span, String, &'static str, Option<Diagnostic>)> = Vec::new();
        for (c, kind, list) in phase
            .waypoint
            .iter()
            .map(|c| (c, Kind::Waypoint, "waypoint"))
            .chain(phase.running.iter().map(|c| (c, Kind::Running, "running")))
        {
            if !moves(checked, &c.lhs, &modes) && !moves(checked, &c.rhs, &modes) {
                let never = feasibility::never_holds(checked, c, kind, &phase.name);
                bad.push((c.span, c.name.clone(), list, never));
            }
        }
        for c in &phase.costs {
            if !moves(checked, &c.expr, &modes) {
                bad.push((c.span, c.name.clone(), "cost", None));
            }
        }
        for (span, name, kind, never) in bad {
            if reported.contains(&span) {
                continue;
            }
            reported.push(span);
            if let Some(never) = never {
                diags.push(never);
                continue;
            }
            let phase_name = checked.phases[k].name.clone();
            diags.push(
                Diagnostic::error(
                    "no-decision-variable",
                    format!("{kind} `{name}` of phase `{phase_name}` cannot be influenced by the controller"),
                    span,
                    "depends on no robot joint, dof or moving object",
                )
                .with_help("it only involves constants and sensed objects; name a robot frame, a dof, or an object that is attached or sliding"),
            );
        }
    }
}

/// Whether an expression depends on a decision variable, given which objects decisions move.
fn moves(checked: &Checked, e: &TExpr, moving: &[bool]) -> bool {
    let scene = &checked.scene;
    let frame_moves = |f: usize| scene.driven_by_joints(f) || scene.object_of(f).is_some_and(|o| moving[o]);
    let mut any = false;
    e.walk(&mut |n| {
        if let TKind::Node(op, _) = &n.kind {
            any |= match *op {
                Op::FramePos { frame } | Op::FrameRot { frame } | Op::FramePose { frame } | Op::FrameVel { frame } => {
                    frame_moves(frame)
                }
                Op::Distance { a, b } | Op::Clearance { a, b, .. } => frame_moves(a) || frame_moves(b),
                Op::Dof { .. } => true,
                _ => false,
            };
        }
    });
    any
}

fn check_unused_dofs(checked: &Checked, diags: &mut Vec<Diagnostic>) {
    let mut used = vec![false; checked.dofs.len()];
    let mut mark = |e: &TExpr| {
        e.walk(&mut |n| {
            if let TKind::Node(Op::Dof { dof }, _) = &n.kind
                && let Some(u) = used.get_mut(*dof)
            {
                *u = true;
            }
        });
    };
    for p in &checked.phases {
        for c in p.waypoint.iter().chain(&p.running) {
            mark(&c.lhs);
            mark(&c.rhs);
        }
        for c in &p.costs {
            mark(&c.expr);
        }
    }
    for (i, u) in used.iter().enumerate() {
        if !u {
            let d = &checked.dofs[i];
            diags.push(
                Diagnostic::warning(
                    "unused-dof",
                    format!("dof `{}` is not used by any constraint", d.name),
                    d.span,
                    "never used",
                )
                .with_help("remove it, or use it in a waypoint or running constraint"),
            );
        }
    }
}
