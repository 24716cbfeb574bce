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
//!   at 1.0 drift(green, velocity: (0, 0.05, 0), duration: 4)  // conveyor [m/s]
//!   at uniform(1, 3) move(green, to: uniform((0.6, 0.1, 0.03), (0.8, 0.3, 0.03)))
//!   when enter push.slide after normal(0.3, 0.1) shift(red, by: (0, 0, 0), yaw: uniform(-0.5, 0.5))
//! }
//! ```
//!
//! Every number or vector of a trigger or an action may be random, drawn once per run from
//! the run's seed: `uniform(LO, HI)` (componentwise for vectors, `LO ≤ HI`) or
//! `normal(MEAN, STD)` (`STD ≥ 0`). A random value is a whole argument or a component of a
//! vector argument; it cannot be part of a larger expression, a rotation or a joint number
//! (`random-not-allowed`). A fixed time, delay,
//! duration or sigma, and a uniform's lower bound, must be in range; a `normal` draw below
//! zero acts as 0 in the run.

use secmpc_dsl::Diagnostic;
use secmpc_dsl::ast::{self, Trigger as AstTrigger};
use secmpc_dsl::diag::did_you_mean;
use secmpc_runtime::program::{Action, Components, Placement, Scalar, Trigger, Value, Vector};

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
    ("drift", &["velocity", "duration"], &[]),
];

/// The random values a scenario argument may be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Random {
    /// `uniform(LO, HI)`
    Uniform,
    /// `normal(MEAN, STD)`
    Normal,
}

impl Random {
    /// The random value a function name calls, if any.
    pub fn of(name: &str) -> Option<Random> {
        match name {
            "uniform" => Some(Random::Uniform),
            "normal" => Some(Random::Normal),
            _ => None,
        }
    }

    /// The name as written.
    pub fn name(self) -> &'static str {
        match self {
            Random::Uniform => "uniform",
            Random::Normal => "normal",
        }
    }

    /// The names of the two parameters.
    fn params(self) -> [&'static str; 2] {
        match self {
            Random::Uniform => ["LO", "HI"],
            Random::Normal => ["MEAN", "STD"],
        }
    }

    /// The value with these parameters.
    fn value<T>(self, a: T, b: T) -> Value<T> {
        match self {
            Random::Uniform => Value::Uniform { lo: a, hi: b },
            Random::Normal => Value::Normal { mean: a, std: b },
        }
    }
}

/// What a scenario number must satisfy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sign {
    /// Any value.
    Any,
    /// ≥ 0 (times, delays).
    NonNegative,
    /// > 0 (durations, sigmas).
    Positive,
}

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
                    AstTrigger::At(t) => {
                        self.scalar(t, "a trigger time", Sign::NonNegative).map(|t| Trigger::Time { t })
                    }
                    AstTrigger::Enter { phase, after } => {
                        let dotted = phase.dotted();
                        let delay = match after {
                            Some(d) => self.scalar(d, "a delay", Sign::NonNegative),
                            None => Some(Value::Fixed(0.0)),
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

    /// A scenario scalar: a constant, or `uniform(LO, HI)` / `normal(MEAN, STD)` of constants.
    /// A fixed value and a uniform's bounds must satisfy `sign`; a normal's draw below zero
    /// acts as 0 at run time instead.
    fn scalar(&mut self, e: &ast::Expr, what: &str, sign: Sign) -> Option<Scalar> {
        let v = self.random_or_constant(e, Ty::SCALAR, what, |v| v[0])?;
        let lowest = match v {
            Value::Fixed(x) | Value::Uniform { lo: x, .. } => x,
            Value::Normal { .. } => return Some(v),
        };
        let problem = match sign {
            Sign::Any => None,
            Sign::NonNegative => (lowest < 0.0).then_some("cannot be negative"),
            Sign::Positive => (!(lowest > 0.0)).then_some("must be positive"),
        };
        if let Some(problem) = problem {
            let lower = if v.is_random() { " (its lower bound)" } else { "" };
            self.diags.push(Diagnostic::error(
                "invalid-value",
                format!("{what} {problem}, found {lowest}{lower}"),
                e.span,
                "out of range",
            ));
            return None;
        }
        Some(v)
    }

    /// A scenario 3-vector: a constant, a random vector drawn componentwise
    /// (`uniform((..), (..))`), or a tuple with random components (`(uniform(0.6, 0.8), 0.1,
    /// 0.03)`).
    fn vector(&mut self, e: &ast::Expr, what: &str) -> Option<Vector> {
        let is_random = |x: &ast::Expr| matches!(&x.kind, ast::ExprKind::Call(c) if Random::of(&c.func.name).is_some());
        match &e.kind {
            ast::ExprKind::Tuple(items) if items.len() == 3 && items.iter().any(is_random) => {
                self.random_components(e, items, what)
            }
            _ => self.random_or_constant(e, Ty::VEC3, what, |v| [v[0], v[1], v[2]]),
        }
    }

    /// A vector of three scalars, some random, all of the random ones of one kind: a fixed
    /// component `x` becomes `uniform(x, x)` or `normal(x, 0)`.
    fn random_components(&mut self, e: &ast::Expr, items: &[ast::Expr], what: &str) -> Option<Vector> {
        let mut parts = [Value::Fixed(0.0); 3];
        let mut ok = true;
        for (k, item) in items.iter().enumerate() {
            match self.random_or_constant(item, Ty::SCALAR, &format!("component {} of {what}", k + 1), |v| v[0]) {
                Some(v) => parts[k] = v,
                None => ok = false,
            }
        }
        if !ok {
            return None;
        }
        let kind = |v: &Scalar| match v {
            Value::Uniform { .. } => Some(Random::Uniform),
            Value::Normal { .. } => Some(Random::Normal),
            Value::Fixed(_) => None,
        };
        let kinds: Vec<Random> = parts.iter().filter_map(kind).collect();
        let random = *kinds.first()?;
        if kinds.iter().any(|&k| k != random) {
            self.diags.push(
                Diagnostic::error(
                    "invalid-random",
                    format!("the random components of {what} mix `uniform` and `normal`"),
                    e.span,
                    "mixed kinds",
                )
                .with_help("draw every random component of one vector the same way"),
            );
            return None;
        }
        let (a, b): (Vec<f64>, Vec<f64>) = parts
            .iter()
            .map(|p| match (*p, random) {
                (Value::Uniform { lo, hi }, _) => (lo, hi),
                (Value::Normal { mean, std }, _) => (mean, std),
                (Value::Fixed(x), Random::Uniform) => (x, x),
                (Value::Fixed(x), Random::Normal) => (x, 0.0),
            })
            .unzip();
        Some(random.value([a[0], a[1], a[2]], [b[0], b[1], b[2]]))
    }

    /// A constant of type `ty`, or a call of a [`Random`] value whose two arguments are
    /// constants of type `ty`, checked (`LO ≤ HI`, `STD ≥ 0`).
    fn random_or_constant<T: Components>(
        &mut self,
        e: &ast::Expr,
        ty: Ty,
        what: &str,
        of: impl Fn(&[f64]) -> T,
    ) -> Option<Value<T>> {
        let random = match &e.kind {
            ast::ExprKind::Call(c) => Random::of(&c.func.name).map(|r| (c, r)),
            _ => None,
        };
        let Some((c, random)) = random else {
            return self.constant(e, ty, what).map(|v| Value::Fixed(of(&v)));
        };
        let (name, params) = (random.name(), random.params());
        if c.args.len() != 2 || c.args.iter().any(|a| a.name.is_some()) {
            self.diags.push(
                Diagnostic::error(
                    "invalid-random",
                    format!("`{name}` takes two positional arguments, {} and {}", params[0], params[1]),
                    c.span,
                    format!("{} argument{}", c.args.len(), if c.args.len() == 1 { "" } else { "s" }),
                )
                .with_help(format!("e.g. `{name}(0.1, 0.5)`; for a vector argument, two vectors")),
            );
            return None;
        }
        let a = self.constant(&c.args[0].value, ty, &format!("{} of {what}", params[0]));
        let b = self.constant(&c.args[1].value, ty, &format!("{} of {what}", params[1]));
        let (a, b) = (of(&a?), of(&b?));
        let v = random.value(a, b);
        if let Some(why) = v.invalid() {
            self.diags.push(Diagnostic::error(
                "invalid-random",
                format!("{what}: {why}"),
                c.span,
                match random {
                    Random::Uniform => "empty range",
                    Random::Normal => "negative deviation",
                },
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
                    .and_then(|e| self.scalar(e, "a duration", Sign::Positive))
                    .map(|duration| Action::Hold { duration }),
                _ => {
                    let speed = self.scalar(get("speed")?, "a speed", Sign::Any)?;
                    let joints = self.out.scene.robots[robot].joints.clone();
                    let mut velocity = vec![Value::Fixed(0.0); self.out.scene.joints.len()];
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
                let by = self.vector(get("by")?, "a displacement")?;
                let yaw = match get("yaw") {
                    Some(e) => self.scalar(e, "a yaw angle", Sign::Any)?,
                    None => Value::Fixed(0.0),
                };
                Action::Shift { object, by, yaw }
            }
            "wander" => Action::Wander {
                object,
                sigma: self.scalar(get("sigma")?, "a random-walk sigma", Sign::Positive)?,
                duration: self.scalar(get("duration")?, "a duration", Sign::Positive)?,
            },
            "drift" => Action::Drift {
                object,
                velocity: self.vector(get("velocity")?, "a velocity")?,
                duration: self.scalar(get("duration")?, "a duration", Sign::Positive)?,
            },
            _ => {
                let translation = self.vector(get("to")?, "a position")?;
                let rotation = match get("rot") {
                    Some(e) => Checker::rotation_quat(&self.constant(e, Ty::Rot, "a rotation")?),
                    None => self.out.scene.objects[object].pose.rotation,
                };
                let pose = Placement { translation, rotation };
                if name == "move" { Action::Move { object, pose } } else { Action::Restore { object, pose } }
            }
        })
    }
}
