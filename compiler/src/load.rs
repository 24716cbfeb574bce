//! Loading: the root file and everything it imports, parsed, with import cycles detected.
//!
//! `import std.push` reads the stdlib module `push` (embedded in the binary, provided by the
//! [`Loader`]); `import "lib/common.seq"` reads a file relative to the importing file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use secmpc_dsl::ast::{File, Import, ItemKind};
use secmpc_dsl::{Diagnostic, FileId, SourceMap, Span, diag::did_you_mean, parse};

/// Where sources come from: the file system, plus the embedded standard library; where
/// `package://` URLs of robot descriptions point; and where derived data may be cached.
#[derive(Debug, Clone, Default)]
pub struct Loader {
    std_modules: Vec<(String, String)>,
    std_files: Vec<(String, String)>,
    overlay: HashMap<PathBuf, Vec<u8>>,
    package_path: Vec<PathBuf>,
    cache_dir: Option<PathBuf>,
}

/// The prefix of stdlib resources in paths: `urdf("std/robots/panda.urdf")`.
pub const STD_PREFIX: &str = "std/";

impl Loader {
    /// A loader that reads only the file system.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds the stdlib modules (`name`, source) and resource files (`robots/panda.urdf`, text).
    #[must_use]
    pub fn with_std(mut self, modules: &[(&str, &str)], files: &[(&str, &str)]) -> Self {
        self.std_modules = modules.iter().map(|(n, t)| ((*n).to_string(), (*t).to_string())).collect();
        self.std_files = files.iter().map(|(n, t)| ((*n).to_string(), (*t).to_string())).collect();
        self
    }

    /// Makes `path` read as `contents` instead of from disk (for tests and editors).
    #[must_use]
    pub fn with_file(mut self, path: impl Into<PathBuf>, contents: impl Into<Vec<u8>>) -> Self {
        self.overlay.insert(path.into(), contents.into());
        self
    }

    /// Drops the in-memory contents of `path`: it is read from disk again.
    #[must_use]
    pub fn without_file(mut self, path: &Path) -> Self {
        self.overlay.remove(path);
        self
    }

    /// Adds folders to search for `package://NAME/...` files (after those already given):
    /// `DIR/NAME/...`, or `DIR/...` when DIR itself is named NAME.
    #[must_use]
    pub fn with_package_path(mut self, dirs: impl IntoIterator<Item = PathBuf>) -> Self {
        self.package_path.extend(dirs);
        self
    }

    /// Lets the compiler keep derived data (the convex hulls of meshes) under `dir`.
    #[must_use]
    pub fn with_cache_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.cache_dir = Some(dir.into());
        self
    }

    /// The cache folder, if one was given.
    pub fn cache_dir(&self) -> Option<&Path> {
        self.cache_dir.as_deref()
    }

    /// The file a `package://NAME/REST` URL names: the first existing `DIR/NAME/REST` (or
    /// `DIR/REST` for a DIR named NAME) over the package path, then over the folders that
    /// contain `near` (a description usually lives inside its own package).
    ///
    /// # Errors
    /// A message listing where it looked.
    pub fn resolve_package(&self, url: &str, near: &Path) -> Result<PathBuf, String> {
        // `package:///NAME/...` (an empty authority, as some descriptions write it) is the same.
        let rest = url.strip_prefix("package://").unwrap_or(url).trim_start_matches('/');
        let (name, rest) = rest.split_once('/').unwrap_or((rest, ""));
        let in_dir = |dir: &Path| {
            let candidates = [dir.join(name).join(rest), dir.join(rest)];
            let named = dir.file_name().is_some_and(|n| n == name);
            candidates.into_iter().enumerate().find(|(k, p)| (*k == 0 || named) && self.exists(p)).map(|(_, p)| p)
        };
        let ancestors = near.ancestors().skip(1).filter(|d| d.file_name().is_some_and(|n| n == name));
        if let Some(p) = self.package_path.iter().map(PathBuf::as_path).chain(ancestors).find_map(in_dir) {
            return Ok(p);
        }
        let path: Vec<String> = self.package_path.iter().map(|d| d.display().to_string()).collect();
        Err(format!(
            "package `{name}` has no `{rest}` on the package path ({}) or above the description",
            if path.is_empty() { "empty".to_string() } else { path.join(", ") }
        ))
    }

    /// Whether a file exists: in the overlay or on disk.
    pub fn exists(&self, path: &Path) -> bool {
        self.overlay.contains_key(path) || path.is_file()
    }

    /// Reads a file as [`Loader::read`] does, refusing one larger than `max_bytes` before
    /// reading it.
    ///
    /// # Errors
    /// The I/O error, or the size, as text.
    pub fn read_at_most(&self, path: &Path, max_bytes: u64) -> Result<Vec<u8>, String> {
        if !self.overlay.contains_key(path)
            && let Ok(m) = std::fs::metadata(path)
            && m.len() > max_bytes
        {
            return Err(format!("it has {} bytes, more than the {max_bytes} read", m.len()));
        }
        let bytes = self.read(path)?;
        if bytes.len() as u64 > max_bytes {
            return Err(format!("it has {} bytes, more than the {max_bytes} read", bytes.len()));
        }
        Ok(bytes)
    }

    /// Reads a file: the overlay, a `std/` resource, or the file system.
    ///
    /// # Errors
    /// The I/O error, as text.
    pub fn read(&self, path: &Path) -> Result<Vec<u8>, String> {
        if let Some(b) = self.overlay.get(path) {
            return Ok(b.clone());
        }
        if let Some(rest) = path.to_str().and_then(|p| p.strip_prefix(STD_PREFIX)) {
            return self
                .std_files
                .iter()
                .find(|(n, _)| n == rest)
                .map(|(_, t)| t.clone().into_bytes())
                .ok_or_else(|| format!("the standard library has no file `{rest}`"));
        }
        std::fs::read(path).map_err(|e| e.to_string())
    }

    fn std_module(&self, name: &str) -> Option<&str> {
        self.std_modules.iter().find(|(n, _)| n == name).map(|(_, t)| t.as_str())
    }
}

/// The parsed root file and its imports.
#[derive(Debug, Default)]
pub struct Loaded {
    pub sources: SourceMap,
    /// Parsed files in load order: imports before the files that import them, root last.
    pub files: Vec<(FileId, File)>,
    /// The directory of each loaded file (for relative paths), by file id.
    pub dirs: HashMap<FileId, PathBuf>,
    pub root: Option<FileId>,
}

/// Loads `root` and, transitively, its imports.
pub fn load(root: &Path, loader: &Loader, diags: &mut Vec<Diagnostic>) -> Loaded {
    let mut l = Loading { loader, out: Loaded::default(), stack: Vec::new(), done: HashMap::new() };
    let display = root.display().to_string();
    match loader.read(root) {
        Ok(bytes) => {
            let id = l.parse_file(display, &bytes, root.parent().unwrap_or(Path::new("")).to_path_buf(), diags);
            l.out.root = id;
        }
        Err(e) => {
            let id = l.out.sources.add(display.clone(), "");
            diags.push(Diagnostic::error(
                "missing-file",
                format!("cannot read `{display}`: {e}"),
                Span::new(id, 0, 0),
                "",
            ));
        }
    }
    l.out
}

struct Loading<'a> {
    loader: &'a Loader,
    out: Loaded,
    /// Keys of the files being loaded (for cycle detection), with display names.
    stack: Vec<(String, String)>,
    /// Files already loaded, by key.
    done: HashMap<String, FileId>,
}

impl Loading<'_> {
    /// Parses a file (recovering per item from syntax errors) and its imports; returns its id.
    fn parse_file(&mut self, name: String, bytes: &[u8], dir: PathBuf, diags: &mut Vec<Diagnostic>) -> Option<FileId> {
        let text = String::from_utf8_lossy(bytes).into_owned();
        let id = self.out.sources.add(name.clone(), text);
        self.out.dirs.insert(id, dir.clone());
        let (file, syntax) = parse::parse_bytes_recovering(id, bytes);
        diags.extend(syntax);
        self.stack.push((key_of(&name), name.clone()));
        for item in &file.items {
            if let ItemKind::Import(imp) = &item.kind {
                self.import(imp, item.span, &dir, diags);
            }
        }
        self.stack.pop();
        self.done.insert(key_of(&name), id);
        self.out.files.push((id, file));
        Some(id)
    }

    fn import(&mut self, imp: &Import, span: Span, dir: &Path, diags: &mut Vec<Diagnostic>) {
        let (key, name, bytes, next_dir) = match imp {
            Import::Module(path) => {
                let segs: Vec<&str> = path.segments.iter().map(|s| s.name.as_str()).collect();
                if segs.first() != Some(&"std") || segs.len() != 2 {
                    diags.push(
                        Diagnostic::error(
                            "unknown-import",
                            format!("unknown module `{}`", path.dotted()),
                            path.span,
                            "not a stdlib module",
                        )
                        .with_help(
                            "stdlib modules are imported as `import std.NAME`; files as `import \"path/file.seq\"`",
                        ),
                    );
                    return;
                }
                let module = segs[1];
                let Some(text) = self.loader.std_module(module) else {
                    let names: Vec<&str> = self.loader.std_modules.iter().map(|(n, _)| n.as_str()).collect();
                    let mut d = Diagnostic::error(
                        "unknown-import",
                        format!("the standard library has no module `{module}`"),
                        path.span,
                        "unknown module",
                    );
                    d = match did_you_mean(module, names.iter().copied()) {
                        Some(s) => d.with_help(format!("did you mean `std.{s}`?")),
                        None => d.with_help(format!(
                            "available: {}",
                            names.iter().map(|n| format!("std.{n}")).collect::<Vec<_>>().join(", ")
                        )),
                    };
                    diags.push(d);
                    return;
                };
                let name = format!("std/{module}.seq");
                (key_of(&name), name, text.as_bytes().to_vec(), PathBuf::from("std"))
            }
            Import::File(s) => {
                let path = dir.join(&s.value);
                let name = path.display().to_string();
                let key = key_of(&name);
                if self.is_active_or_done(&key, span, diags) {
                    return;
                }
                match self.loader.read(&path) {
                    Ok(b) => (key, name, b, path.parent().unwrap_or(Path::new("")).to_path_buf()),
                    Err(e) => {
                        diags.push(Diagnostic::error(
                            "missing-file",
                            format!("cannot import `{}`: {e}", s.value),
                            s.span,
                            "imported here",
                        ));
                        return;
                    }
                }
            }
        };
        if self.is_active_or_done(&key, span, diags) {
            return;
        }
        self.parse_file(name, &bytes, next_dir, diags);
    }

    /// Whether a file is already loaded (fine) or being loaded (a cycle: reported).
    fn is_active_or_done(&self, key: &str, span: Span, diags: &mut Vec<Diagnostic>) -> bool {
        if let Some(pos) = self.stack.iter().position(|(k, _)| k == key) {
            let mut chain: Vec<&str> = self.stack[pos..].iter().map(|(_, n)| n.as_str()).collect();
            chain.push(&self.stack[pos].1);
            diags.push(
                Diagnostic::error("import-cycle", "import cycle", span, "this import closes the cycle")
                    .with_help(format!("the files import each other: {}", chain.join(" → "))),
            );
            return true;
        }
        self.done.contains_key(key)
    }
}

/// A normalised key for a file name (so `a/./b.seq` and `a/b.seq` are the same file).
fn key_of(name: &str) -> String {
    let mut parts: Vec<&str> = Vec::new();
    for p in name.split(['/', '\\']) {
        match p {
            "" | "." => {}
            ".." if parts.last().is_some_and(|l| *l != "..") => {
                parts.pop();
            }
            _ => parts.push(p),
        }
    }
    parts.join("/")
}
