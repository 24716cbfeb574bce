//! The name index: what each name in the sources refers to, the names that are defined, and
//! the type of each expression — recorded by the checker where it binds and looks names up,
//! so that tools (the language server) do not re-implement scoping.
//!
//! A macro body is checked once per call, so names in a macro that is never called are not
//! indexed, and a parameter used in several calls keeps the first call's target.

use std::path::PathBuf;

use secmpc_dsl::{FileId, Span};

use crate::check::Binding;
use crate::typed::Ty;

/// What a name stands for.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A frame of the scene (a declared frame, an object, a robot link), by index.
    Frame(usize),
    /// A robot, by index into the scene's robots.
    Robot(usize),
    /// A macro (its definition is at the use's `def`).
    Macro,
    /// A value (a `let`, a DOF, a value parameter) of this type.
    Value(Ty),
    /// A macro parameter named in a call (`push(tool: tip)`); `def` is the parameter.
    Param,
    /// A phase, by index into the typed phases.
    Phase(usize),
    /// A host-defined event kind.
    Event,
    /// A file named by the source: the URDF of a robot (as the loader reads it).
    File(PathBuf),
}

impl Target {
    /// The target of a binding.
    pub(crate) fn of(b: &Binding) -> Target {
        match b {
            Binding::Value(e) => Target::Value(e.ty),
            Binding::Frame(f) => Target::Frame(*f),
            Binding::Robot(r) => Target::Robot(*r),
            Binding::Macro(_) => Target::Macro,
        }
    }
}

/// One use (or definition) of a name.
#[derive(Debug, Clone, PartialEq)]
pub struct Use {
    /// Where the name is written.
    pub span: Span,
    /// Where what it names is defined (for a [`Target::File`], the path as written).
    pub def: Span,
    pub target: Target,
}

/// A defined name, for completion.
#[derive(Debug, Clone, PartialEq)]
pub struct Name {
    pub name: String,
    /// Where it is defined.
    pub def: Span,
    pub target: Target,
    /// Global (visible everywhere) or local (in its macro, skeleton block or phase).
    pub global: bool,
}

/// The index of one compilation.
#[derive(Debug, Clone, Default)]
pub struct NameIndex {
    /// Uses and definitions of names, sorted by span, one per span.
    pub uses: Vec<Use>,
    /// Every defined name, one per definition.
    pub names: Vec<Name>,
    /// Typed expressions: span and type, sorted by span, one per span.
    pub types: Vec<(Span, Ty)>,
}

impl NameIndex {
    /// Records a use of a name.
    pub(crate) fn use_(&mut self, span: Span, def: Span, target: Target) {
        if span != Span::default() {
            self.uses.push(Use { span, def, target });
        }
    }

    /// Records a definition: the name also "uses" itself, so hovering it works.
    pub(crate) fn define(&mut self, name: &str, def: Span, target: Target, global: bool) {
        self.use_(def, def, target.clone());
        self.names.push(Name { name: name.to_string(), def, target, global });
    }

    /// Sorts and de-duplicates (a macro body is checked once per call).
    pub(crate) fn finish(&mut self) {
        let key = |s: &Span| (s.file, s.start, s.end);
        self.uses.sort_by_key(|u| key(&u.span));
        self.uses.dedup_by_key(|u| key(&u.span));
        self.types.retain(|(_, t)| *t != Ty::Error);
        self.types.sort_by_key(|(s, _)| key(s));
        self.types.dedup_by_key(|(s, _)| key(s));
        self.names.sort_by_key(|n| key(&n.def));
        self.names.dedup_by_key(|n| key(&n.def));
    }

    /// The innermost use whose span contains byte `offset` of `file` (ends included, so the
    /// cursor just after a name finds it).
    pub fn use_at(&self, file: FileId, offset: u32) -> Option<&Use> {
        innermost(self.uses.iter(), |u| u.span, file, offset)
    }

    /// The innermost typed expression containing byte `offset` of `file`.
    pub fn type_at(&self, file: FileId, offset: u32) -> Option<(Span, Ty)> {
        innermost(self.types.iter(), |(s, _)| *s, file, offset).copied()
    }
}

fn innermost<'a, T>(
    items: impl Iterator<Item = &'a T>,
    span: impl Fn(&T) -> Span,
    file: FileId,
    offset: u32,
) -> Option<&'a T> {
    items
        .filter(|t| {
            let s = span(t);
            s.file == file && s.start <= offset && offset <= s.end
        })
        .min_by_key(|t| span(t).len())
}
