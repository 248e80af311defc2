//! STL and OBJ import: bytes in a declared unit become a [`Mesh`] in metres, checked.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::io::Cursor;
use std::path::Path;

use nalgebra::Point3;

use super::error::{CadError, MeshWarning};
use super::report::edge_balance;
use super::types::{Mesh, MeshGroup};
use crate::task::LengthUnit;

/// Smallest plausible bounding-box diagonal of a part (m).
pub const MIN_PLAUSIBLE_DIAGONAL_M: f64 = 1e-3;
/// Largest plausible bounding-box diagonal of a part (m).
pub const MAX_PLAUSIBLE_DIAGONAL_M: f64 = 5.0;

/// Size of a binary STL header plus its triangle count (bytes).
const STL_HEADER: usize = 84;
/// Size of one binary STL triangle record (bytes).
const STL_RECORD: usize = 50;

/// Read a mesh file (STL or OBJ by extension) written in `unit`; see [`load_mesh_bytes`].
pub fn load_mesh_file(path: &Path, unit: LengthUnit) -> Result<(Mesh, Vec<MeshWarning>), CadError> {
    let bytes = std::fs::read(path).map_err(|source| CadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    load_mesh_bytes(&bytes, &path.to_string_lossy(), unit)
}

/// Parse mesh bytes whose format is given by the extension of `name` (`.stl`, binary or
/// ASCII, or `.obj`, where each object or group becomes a [`MeshGroup`]), written in `unit`.
///
/// The result is in metres with exactly repeated vertices merged; triangles whose corners
/// merge into fewer than three vertices are dropped. Warnings report degenerate triangles, an
/// open surface and an implausible size for the declared unit. Never panics on any input.
pub fn load_mesh_bytes(
    bytes: &[u8],
    name: &str,
    unit: LengthUnit,
) -> Result<(Mesh, Vec<MeshWarning>), CadError> {
    let ext = Path::new(name)
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if ext != "stl" && ext != "obj" {
        return Err(CadError::UnknownExtension {
            name: name.to_string(),
            ext,
        });
    }
    if bytes.is_empty() {
        return Err(CadError::Empty {
            name: name.to_string(),
        });
    }
    let mut soup = Soup::default();
    if ext == "stl" {
        read_stl(bytes, name, &mut soup)?;
    } else {
        read_obj(bytes, name, &mut soup)?;
    }
    soup.finish(name, unit)
}

/// Triangles as they come from the file, in file units, grouped.
#[derive(Default)]
struct Soup {
    /// Corner coordinates, three per triangle (file units).
    corners: Vec<[f64; 3]>,
    /// (name, first triangle) of each group.
    groups: Vec<(String, usize)>,
}

impl Soup {
    fn triangle_count(&self) -> usize {
        self.corners.len() / 3
    }

    fn finish(self, name: &str, unit: LengthUnit) -> Result<(Mesh, Vec<MeshWarning>), CadError> {
        let tri_count = self.triangle_count();
        if tri_count == 0 {
            return Err(CadError::NoTriangles {
                name: name.to_string(),
            });
        }
        let scale = unit.to_metres();
        let mut index: HashMap<[u64; 3], u32> = HashMap::with_capacity(self.corners.len() / 2);
        let mut vertices: Vec<Point3<f64>> = Vec::new();
        let mut triangles: Vec<[u32; 3]> = Vec::with_capacity(tri_count);
        let mut groups: Vec<MeshGroup> = Vec::with_capacity(self.groups.len());
        let mut removed = 0usize;
        let mut group_iter = self.groups.iter().peekable();
        let mut current: Option<MeshGroup> = None;
        for t in 0..tri_count {
            while let Some((gname, start)) = group_iter.peek() {
                if *start > t {
                    break;
                }
                if let Some(g) = current.take().filter(|g| g.end > g.start) {
                    groups.push(g);
                }
                current = Some(MeshGroup {
                    name: gname.clone(),
                    start: triangles.len(),
                    end: triangles.len(),
                });
                group_iter.next();
            }
            let mut tri = [0u32; 3];
            for (k, slot) in tri.iter_mut().enumerate() {
                let c = self.corners[3 * t + k];
                for v in c {
                    if !v.is_finite() {
                        return Err(CadError::NonFinite {
                            name: name.to_string(),
                            vertex: 3 * t + k,
                            value: v,
                        });
                    }
                }
                // Normalise -0.0 so that it merges with +0.0.
                let key = c.map(|v| (v + 0.0).to_bits());
                *slot = match index.entry(key) {
                    Entry::Occupied(e) => *e.get(),
                    Entry::Vacant(e) => {
                        let i = vertices.len() as u32;
                        vertices.push(Point3::new(c[0] * scale, c[1] * scale, c[2] * scale));
                        *e.insert(i)
                    }
                };
            }
            if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
                removed += 1;
                continue;
            }
            triangles.push(tri);
            if let Some(g) = current.as_mut() {
                g.end = triangles.len();
            }
        }
        if let Some(g) = current.take().filter(|g| g.end > g.start) {
            groups.push(g);
        }
        if triangles.is_empty() {
            return Err(CadError::NoTriangles {
                name: name.to_string(),
            });
        }
        let mesh = Mesh {
            vertices,
            triangles,
            groups,
        };
        let warnings = check(&mesh, unit, removed);
        Ok((mesh, warnings))
    }
}

/// The warnings of a freshly built mesh.
fn check(mesh: &Mesh, unit: LengthUnit, removed: usize) -> Vec<MeshWarning> {
    let mut warnings = Vec::new();
    let (lo, hi) = bbox(mesh);
    let diagonal = (hi - lo).norm();
    // Zero-area test relative to the part's size.
    let eps = (diagonal * 1e-9).powi(2).max(f64::MIN_POSITIVE);
    let zero_area = mesh
        .triangles
        .iter()
        .filter(|t| {
            let a = mesh.vertices[t[0] as usize];
            let b = mesh.vertices[t[1] as usize];
            let c = mesh.vertices[t[2] as usize];
            (b - a).cross(&(c - a)).norm_squared() <= eps
        })
        .count();
    if zero_area + removed > 0 {
        warnings.push(MeshWarning::DegenerateTriangles {
            count: zero_area + removed,
            removed,
        });
    }
    let boundary_edges = edge_balance(mesh);
    if boundary_edges > 0 {
        warnings.push(MeshWarning::OpenSurface { boundary_edges });
    }
    if !(MIN_PLAUSIBLE_DIAGONAL_M..=MAX_PLAUSIBLE_DIAGONAL_M).contains(&diagonal) {
        let raw = diagonal / unit.to_metres();
        let suggestion = [
            LengthUnit::Mm,
            LengthUnit::Cm,
            LengthUnit::M,
            LengthUnit::In,
        ]
        .into_iter()
        .filter(|u| *u != unit)
        .filter(|u| {
            (MIN_PLAUSIBLE_DIAGONAL_M..=MAX_PLAUSIBLE_DIAGONAL_M).contains(&(raw * u.to_metres()))
        })
        .min_by(|a, b| {
            let da = (raw * a.to_metres() / 0.1).log10().abs();
            let db = (raw * b.to_metres() / 0.1).log10().abs();
            da.total_cmp(&db)
        });
        warnings.push(MeshWarning::ImplausibleSize {
            diagonal_m: diagonal,
            unit,
            suggestion,
        });
    }
    warnings
}

/// Axis-aligned bounds of the mesh vertices (m).
pub(crate) fn bbox(mesh: &Mesh) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for v in &mesh.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    if mesh.vertices.is_empty() {
        return (Point3::origin(), Point3::origin());
    }
    (lo, hi)
}

/// Size in bytes of a binary STL with `n` triangles (`None` if it overflows).
fn binary_len(n: usize) -> Option<usize> {
    n.checked_mul(STL_RECORD)?.checked_add(STL_HEADER)
}

/// True when the bytes look like an ASCII STL (start with `solid` and mention `facet`, or
/// cannot be a binary file of their length).
fn looks_ascii(bytes: &[u8]) -> bool {
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    let rest = &bytes[start..];
    if !rest.starts_with(b"solid") {
        return false;
    }
    if bytes.len() >= STL_HEADER {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if binary_len(n) == Some(bytes.len()) {
            return false;
        }
    }
    true
}

fn read_stl(bytes: &[u8], name: &str, soup: &mut Soup) -> Result<(), CadError> {
    soup.groups.push((String::new(), 0));
    if looks_ascii(bytes) {
        return read_stl_ascii(bytes, name, soup);
    }
    let truncated = |detail: String| CadError::Truncated {
        name: name.to_string(),
        detail,
    };
    if bytes.len() < STL_HEADER {
        return Err(truncated(format!(
            "a binary STL needs an {STL_HEADER}-byte header, the file has {} bytes",
            bytes.len()
        )));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    let expected = binary_len(n).unwrap_or(usize::MAX);
    if bytes.len() < expected {
        return Err(truncated(format!(
            "the header announces {n} triangles ({expected} bytes), the file has {} bytes",
            bytes.len()
        )));
    }
    soup.corners.reserve(3 * n);
    let f = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    for t in 0..n {
        let base = STL_HEADER + t * STL_RECORD + 12;
        for k in 0..3 {
            let o = base + 12 * k;
            soup.corners
                .push([f(o) as f64, f(o + 4) as f64, f(o + 8) as f64]);
        }
    }
    Ok(())
}

fn read_stl_ascii(bytes: &[u8], name: &str, soup: &mut Soup) -> Result<(), CadError> {
    let mut cursor = Cursor::new(bytes);
    let unparsable = |e: std::io::Error| CadError::Unparsable {
        name: name.to_string(),
        format: "ASCII STL",
        detail: e.to_string(),
    };
    let reader = stl_io::create_stl_reader(&mut cursor).map_err(unparsable)?;
    for tri in reader {
        let tri = match tri {
            Ok(t) => t,
            Err(e) => {
                let text = String::from_utf8_lossy(bytes);
                if !text.contains("endsolid") {
                    return Err(CadError::Truncated {
                        name: name.to_string(),
                        detail: format!(
                            "the ASCII STL ends without `endsolid` after {} triangles ({e})",
                            soup.triangle_count()
                        ),
                    });
                }
                return Err(unparsable(e));
            }
        };
        for v in tri.vertices {
            soup.corners.push([v[0] as f64, v[1] as f64, v[2] as f64]);
        }
    }
    Ok(())
}

fn read_obj(bytes: &[u8], name: &str, soup: &mut Soup) -> Result<(), CadError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = Cursor::new(bytes);
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &options, |_| Ok(Default::default())).map_err(|e| {
            CadError::Unparsable {
                name: name.to_string(),
                format: "OBJ",
                detail: e.to_string(),
            }
        })?;
    let mut vertex_offset = 0usize;
    for model in &models {
        let m = &model.mesh;
        let count = m.positions.len() / 3;
        soup.groups
            .push((model.name.clone(), soup.triangle_count()));
        if m.indices.len() % 3 != 0 {
            return Err(CadError::Unparsable {
                name: name.to_string(),
                format: "OBJ",
                detail: format!(
                    "object {:?} has {} face indices, not a multiple of 3",
                    model.name,
                    m.indices.len()
                ),
            });
        }
        for &i in &m.indices {
            let i = i as usize;
            if i >= count {
                return Err(CadError::BadIndex {
                    name: name.to_string(),
                    index: i,
                    count,
                });
            }
            let p = [
                m.positions[3 * i] as f64,
                m.positions[3 * i + 1] as f64,
                m.positions[3 * i + 2] as f64,
            ];
            if let Some(bad) = p.iter().find(|v| !v.is_finite()) {
                return Err(CadError::NonFinite {
                    name: name.to_string(),
                    vertex: vertex_offset + i,
                    value: *bad,
                });
            }
            soup.corners.push(p);
        }
        vertex_offset += count;
    }
    Ok(())
}
