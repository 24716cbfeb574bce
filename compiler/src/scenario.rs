//! Scenario blocks: scripted perturbations for the built-in plant.
//!
//! ```text
//! scenario target_moved {
//!   at 2.0 move(green, to: (0.75, 0.20, 0.03))          // teleport (optional rot: rpy(..))
//!   when enter push.slide after 0.3 shift(green, by: (0, 0.1, 0), yaw: 0.2)
//!   at 1.0 remove(red)                                   // no longer sensed or simulated
//!   at 3.0 restore(red, to: (0.5, -0.1, 0.03))
//!   at 1.5 shove(panda, speed: 0.8, joint: 2)           // joint-velocity impulse (all joints without `joint`)
//!   at 2.0 hold(panda, duration: 0.5)                    // the robot is held still
//!   at 0.0 wander(green, sigma: 0.01, duration: 5)       // random walk [m/√s]
//! }
//! ```

use secmpc_dsl::Diagnostic;
use secmpc_dsl::ast::{self, Trigger as AstTrigger};
use secmpc_dsl::diag::did_you_mean;
use secmpc_runtime::program::{Action, Pose, Trigger};

use crate::check::{Binding, Checker};
use crate::index::Target;
use crate::typed::{ScenarioIr, Ty};

/// The scenario actions: name, then the required and the optional named arguments that follow
/// what the action acts on (`move(green, to: (..), rot: rpy(..))`).
pub const ACTIONS: &[(&str, &[&str], &[&str])] = &[
    ("move", &["to"], &["rot"]),
    ("shift", &["by"], &["yaw"]),
    ("remove", &[], &[]),
    ("restore", &["to"], &["rot"]),
    ("shove", &["speed"], &["joint"]),
    ("hold", &["duration"], &[]),
    ("wander", &["sigma", "duration"], &[]),
];

impl Checker<'_> {
    /// Checks every scenario block (after the skeleton, so phases can be named).
    pub(crate) fn check_scenarios(&mut self) {
        let mut seen: Vec<(String, secmpc_dsl::Span)> = Vec::new();
        for s in self.scenarios.clone() {
            if let Some((_, prev)) = seen.iter().find(|(n, _)| *n == s.name.name) {
                let prev = *prev;
                self.diags.push(
                    Diagnostic::error(
                        "duplicate-name",
                        format!("scenario `{}` is defined twice", s.name.name),
                        s.name.span,
                        "second definition",
                    )
                    .with_label(prev, "first defined here"),
                );
                continue;
            }
            if s.name.name == "none" {
                self.diags.push(Diagnostic::error(
                    "duplicate-name",
                    "`none` is the built-in empty scenario",
                    s.name.span,
                    "reserved name",
                ));
                continue;
            }
            seen.push((s.name.name.clone(), s.name.span));
            let mut events = Vec::new();
            for ev in &s.events {
                let trigger = match &ev.trigger {
                    AstTrigger::At(t) => self.nonnegative(t, "a trigger time").map(|t| Trigger::Time { t }),
                    AstTrigger::Enter { phase, after } => {
                        let dotted = phase.dotted();
                        let delay = match after {
                            Some(d) => self.nonnegative(d, "a delay"),
                            None => Some(0.0),
                        };
                        match self.out.phases.iter().position(|p| p.name == dotted) {
                            Some(p) => {
                                self.index.use_(phase.span, self.out.phases[p].span, Target::Phase(p));
                                delay.map(|delay| Trigger::Enter { phase: p, delay })
                            }
                            None => {
                                let names: Vec<&str> = self.out.phases.iter().map(|p| p.name.as_str()).collect();
                                let mut d = Diagnostic::error(
                                    "unknown-name",
                                    format!("no phase `{dotted}`"),
                                    phase.span,
                                    "unknown phase",
                                );
                                if let Some(h) = did_you_mean(&dotted, names.iter().copied()) {
                                    d = d.with_help(format!("did you mean `{h}`?"));
                                }
                                self.diags.push(d);
                                None
                            }
                        }
                    }
                };
                let action = self.action(&ev.action);
                if let (Some(t), Some(a)) = (trigger, action) {
                    events.push((t, a, ev.span));
                }
            }
            self.out.scenarios.push(ScenarioIr { name: s.name.name.clone(), events });
        }
    }

    fn nonnegative(&mut self, e: &ast::Expr, what: &str) -> Option<f64> {
        let v = self.number(e, what, false)?;
        if v < 0.0 {
            self.diags.push(Diagnostic::error(
                "invalid-value",
                format!("{what} cannot be negative"),
                e.span,
                "negative",
            ));
            return None;
        }
        Some(v)
    }

    fn action(&mut self, c: &ast::Call) -> Option<Action> {
        let name = c.func.name.as_str();
        let Some(&(_, required, optional)) = ACTIONS.iter().find(|a| a.0 == name) else {
            let mut d = Diagnostic::error(
                "unknown-action",
                format!("unknown scenario action `{name}`"),
                c.func.span,
                "not an action",
            );
            let names = ACTIONS.iter().map(|a| a.0);
            d = match did_you_mean(name, names.clone()) {
                Some(s) => d.with_help(format!("did you mean `{s}`?")),
                None => d.with_help(format!("actions: {}", names.collect::<Vec<_>>().join(", "))),
            };
            self.diags.push(d);
            return None;
        };
        let Some((target, rest)) = c.args.split_first().filter(|(t, _)| t.name.is_none()) else {
            self.diags.push(Diagnostic::error(
                "missing-argument",
                format!("`{name}` needs what it acts on first"),
                c.span,
                "e.g. move(red, to: (..))",
            ));
            return None;
        };
        let mut values: Vec<(&str, &ast::Expr)> = Vec::new();
        for a in rest {
            let Some(n) = &a.name else {
                self.diags.push(Diagnostic::error(
                    "unnamed-argument",
                    format!("`{name}` takes named arguments after the first"),
                    a.span,
                    "name it",
                ));
                return None;
            };
            if !required.contains(&n.name.as_str()) && !optional.contains(&n.name.as_str()) {
                let all: Vec<&str> = required.iter().chain(optional).copied().collect();
                self.diags.push(
                    Diagnostic::error(
                        "unknown-argument",
                        format!("`{name}` has no argument `{}`", n.name),
                        n.span,
                        "unknown argument",
                    )
                    .with_help(if all.is_empty() {
                        "it takes no further arguments".to_string()
                    } else {
                        format!("arguments: {}", all.join(", "))
                    }),
                );
                return None;
            }
            values.push((n.name.as_str(), &a.value));
        }
        for r in required {
            if !values.iter().any(|(n, _)| n == r) {
                self.diags.push(Diagnostic::error(
                    "missing-argument",
                    format!("`{name}` needs `{r}:`"),
                    c.span,
                    "missing argument",
                ));
                return None;
            }
        }
        let get = |k: &str| values.iter().find(|(n, _)| *n == k).map(|(_, e)| *e);
        let is_robot = matches!(name, "shove" | "hold");
        if is_robot {
            let robot = match &target.value.kind {
                ast::ExprKind::Path(p) if p.segments.len() == 1 => match self.lookup_ident(&p.segments[0]) {
                    Some(Binding::Robot(r)) => Some(r),
                    _ => None,
                },
                _ => None,
            };
            let Some(robot) = robot else {
                self.diags.push(Diagnostic::error(
                    "type-mismatch",
                    format!("`{name}` acts on a robot"),
                    target.span,
                    "not a robot",
                ));
                return None;
            };
            return match name {
                "hold" => get("duration")
                    .and_then(|e| self.number(e, "a duration", true))
                    .map(|duration| Action::Hold { duration }),
                _ => {
                    let speed = self.number(get("speed")?, "a speed", false)?;
                    let joints = self.out.scene.robots[robot].joints.clone();
                    let mut velocity = vec![0.0; self.out.scene.joints.len()];
                    match get("joint") {
                        Some(e) => {
                            let k = self.number(e, "a joint number", true)?;
                            if k.fract() != 0.0 || k as usize > joints.len() {
                                self.diags.push(Diagnostic::error(
                                    "invalid-value",
                                    format!("the robot has joints 1 to {}", joints.len()),
                                    e.span,
                                    "no such joint",
                                ));
                                return None;
                            }
                            velocity[joints[k as usize - 1]] = speed;
                        }
                        None => {
                            for j in joints {
                                velocity[j] = speed;
                            }
                        }
                    }
                    Some(Action::Shove { velocity })
                }
            };
        }
        let ast::ExprKind::Path(p) = &target.value.kind else {
            self.diags.push(Diagnostic::error(
                "type-mismatch",
                format!("`{name}` acts on an object"),
                target.span,
                "not an object",
            ));
            return None;
        };
        let frame = self.frame_path(p)?;
        let Some(object) = self.out.scene.frames[frame].object else {
            self.diags.push(Diagnostic::error(
                "not-an-object",
                format!("`{}` is not an object", p.dotted()),
                p.span,
                "only objects can be moved",
            ));
            return None;
        };
        Some(match name {
            "remove" => Action::Remove { object },
            "shift" => {
                let by = self.constant(get("by")?, Ty::VEC3, "a displacement")?;
                let yaw = match get("yaw") {
                    Some(e) => self.number(e, "a yaw angle", false)?,
                    None => 0.0,
                };
                Action::Shift { object, by: [by[0], by[1], by[2]], yaw }
            }
            "wander" => Action::Wander {
                object,
                sigma: self.number(get("sigma")?, "a random-walk sigma", true)?,
                duration: self.number(get("duration")?, "a duration", true)?,
            },
            _ => {
                let to = self.constant(get("to")?, Ty::VEC3, "a position")?;
                let rotation = match get("rot") {
                    Some(e) => Checker::rotation_quat(&self.constant(e, Ty::Rot, "a rotation")?),
                    None => self.out.scene.objects[object].pose.rotation,
                };
                let pose = Pose { translation: [to[0], to[1], to[2]], rotation };
                if name == "move" { Action::Move { object, pose } } else { Action::Restore { object, pose } }
            }
        })
    }
}
