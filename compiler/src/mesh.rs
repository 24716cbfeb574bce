//! Collision meshes: a URDF `<mesh>` file → the convex hull of its scaled vertices, as a
//! [`Geometry::Convex`] shape.
//!
//! The file is found relative to the URDF, through `file://`, or as `package://NAME/...` over
//! the loader's package path ([`Loader::resolve_package`]); it is read with `mesh-loader`
//! (STL binary and ASCII, Wavefront OBJ, COLLADA with its node transforms and `<unit>`), by
//! its extension. Every vertex of every mesh in the file is scaled per axis (`x' = s ⊙ x`) and
//! the convex hull of all of them (parry's quickhull) is the link's collision shape.
//!
//! One hull per `<collision>` element, never a convex decomposition: a hull over-approximates
//! (a gripper's open jaws become solid), which for clearance is the safe side, and real
//! descriptions model a gripper's fingers as links of their own, each with its own hull.
//!
//! Hulls are cached (when the loader has a cache folder) under `hulls/`, as the vertices'
//! exact f64 values, keyed by the FNV-1a hash of the file's bytes and the scale, so a description loads without parsing its
//! meshes again. A file over [`MAX_MESH_BYTES`] or with more than [`MAX_MESH_VERTICES`]
//! vertices is refused before (or instead of) building anything from it.

use std::path::{Path, PathBuf};

use parry3d_f64::math::Vector;
use parry3d_f64::transformation::try_convex_hull;
use secmpc_runtime::program::{Geometry, Shape};

use crate::load::Loader;
use crate::lower::{FNV_OFFSET, fnv1a};
use crate::robot::MeshRef;

/// The largest mesh file read [bytes].
pub const MAX_MESH_BYTES: u64 = 64 << 20;
/// The most vertices a mesh file may have.
pub const MAX_MESH_VERTICES: usize = 1 << 20;
/// Version of the cache's entries (part of the key).
const CACHE_VERSION: u8 = 1;
/// The smallest hull volume accepted [m³] (a 0.1 mm cube).
const MIN_VOLUME: f64 = 1e-12;

/// The convex shape of a collision mesh of the URDF at `urdf`.
///
/// # Errors
/// Why the mesh cannot be used: not found, unreadable, too large, not a mesh, or flat.
pub fn shape(loader: &Loader, urdf: &Path, m: &MeshRef) -> Result<Shape, String> {
    let path = resolve(loader, urdf, &m.filename)?;
    let bytes =
        loader.read_at_most(&path, MAX_MESH_BYTES).map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let vertices = hull(loader, &path, &bytes, m.scale)?;
    Ok(Shape { geometry: Geometry::Convex { vertices }, origin: m.origin })
}

/// The file a mesh's `filename` names.
fn resolve(loader: &Loader, urdf: &Path, filename: &str) -> Result<PathBuf, String> {
    if filename.starts_with("package://") {
        return loader.resolve_package(filename, urdf);
    }
    let path = match filename.strip_prefix("file://") {
        Some(absolute) => PathBuf::from(absolute),
        None => urdf.parent().unwrap_or(Path::new("")).join(filename),
    };
    if loader.exists(&path) { Ok(path) } else { Err(format!("`{}` does not exist", path.display())) }
}

/// The hull's vertices of the mesh in `bytes` (read from `path`) scaled by `scale`: from the
/// cache, or built and then cached.
fn hull(loader: &Loader, path: &Path, bytes: &[u8], scale: [f64; 3]) -> Result<Vec<[f64; 3]>, String> {
    let key = fnv1a(
        fnv1a(FNV_OFFSET, bytes.iter().copied()),
        scale.iter().flat_map(|s| s.to_le_bytes()).chain([CACHE_VERSION]),
    );
    let entry = loader.cache_dir().map(|d| d.join("hulls").join(format!("{key:016x}.bin")));
    if let Some(cached) = entry.as_ref().and_then(|e| std::fs::read(e).ok()).and_then(|b| decode(&b)) {
        return Ok(cached);
    }
    let points = vertices(path, bytes, scale)?;
    let (hull, faces) = try_convex_hull(&points).map_err(|e| format!("its vertices span no volume ({e:?})"))?;
    // V = Σ_faces x₀ · (x₁ × x₂) / 6 over the outward-wound triangles.
    let volume: f64 =
        faces.iter().map(|f| hull[f[0] as usize].dot(hull[f[1] as usize].cross(hull[f[2] as usize])) / 6.0).sum();
    if hull.len() < 4 || !(volume.abs() > MIN_VOLUME) {
        return Err(format!("its vertices span no volume (the hull has {} m³)", volume.abs()));
    }
    let hull: Vec<[f64; 3]> = hull.iter().map(|v| [v.x, v.y, v.z]).collect();
    if let Some(e) = entry {
        store(&e, &hull);
    }
    Ok(hull)
}

/// A cache entry: `MAGIC`, then every coordinate as a little-endian f64 (exact, unlike text).
const MAGIC: &[u8; 8] = b"secmpcH1";

/// The vertices of a cache entry, if it is one.
fn decode(bytes: &[u8]) -> Option<Vec<[f64; 3]>> {
    let body = bytes.strip_prefix(MAGIC)?;
    if body.len() % 24 != 0 || body.len() < 4 * 24 {
        return None;
    }
    let value = |c: &[u8]| c.try_into().ok().map(f64::from_le_bytes);
    body.chunks_exact(24)
        .map(|v| Some([value(&v[..8])?, value(&v[8..16])?, value(&v[16..])?]))
        .collect::<Option<Vec<_>>>()
        .filter(|v| v.iter().flatten().all(|x| x.is_finite()))
}

/// Writes a cache entry through a temporary file, so a reader never sees half of one; a cache
/// that cannot be written is only slower.
fn store(entry: &Path, hull: &[[f64; 3]]) {
    let Some(dir) = entry.parent() else { return };
    let mut bytes = MAGIC.to_vec();
    bytes.extend(hull.iter().flatten().flat_map(|x| x.to_le_bytes()));
    let tmp = entry.with_extension(format!("tmp{}", std::process::id()));
    if std::fs::create_dir_all(dir).is_ok()
        && std::fs::write(&tmp, bytes).is_ok()
        && std::fs::rename(&tmp, entry).is_err()
    {
        let _ = std::fs::remove_file(&tmp);
    }
}

/// Whether `bytes` have the layout of a binary STL: an 80-byte header, a triangle count n,
/// and n records of 50 bytes.
fn is_binary_stl(bytes: &[u8]) -> bool {
    let Some(count) = bytes.get(80..84).and_then(|c| c.try_into().ok()).map(u32::from_le_bytes) else { return false };
    bytes.len() as u64 == 84 + 50 * u64::from(count)
}

/// Every vertex of every mesh in the file, scaled.
fn vertices(path: &Path, bytes: &[u8], scale: [f64; 3]) -> Result<Vec<Vector>, String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
    let loader = mesh_loader::Loader::default();
    let scene = match ext.as_str() {
        "stl" if is_binary_stl(bytes) && bytes.starts_with(b"solid") => {
            // A binary STL whose free-form header starts with `solid` (many exporters write
            // one) would be read as ASCII: blank the header's first bytes.
            let mut copy = bytes.to_vec();
            copy[..5].fill(b' ');
            loader.load_stl_from_slice(&copy, path)
        }
        "stl" => loader.load_stl_from_slice(bytes, path),
        // Materials (`mtllib`) are not needed: every referenced file reads as empty.
        "obj" => loader.load_obj_from_slice_with_reader(bytes, path, |_| Ok(Vec::new())),
        "dae" => loader.load_collada_from_slice(bytes, path),
        _ => return Err(format!("`.{ext}` is not a mesh format read here (STL, OBJ or DAE)")),
    }
    .map_err(|e| format!("not a valid {} file: {e}", ext.to_ascii_uppercase()))?;
    let count: usize = scene.meshes.iter().map(|m| m.vertices.len()).sum();
    if count > MAX_MESH_VERTICES {
        return Err(format!("it has {count} vertices, more than the {MAX_MESH_VERTICES} read"));
    }
    let mut points = Vec::with_capacity(count);
    for v in scene.meshes.iter().flat_map(|m| &m.vertices) {
        let p = Vector::new(f64::from(v[0]) * scale[0], f64::from(v[1]) * scale[1], f64::from(v[2]) * scale[2]);
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err("it has a vertex that is not a finite number".into());
        }
        points.push(p);
    }
    if points.is_empty() {
        return Err("it has no vertices".into());
    }
    Ok(points)
}
