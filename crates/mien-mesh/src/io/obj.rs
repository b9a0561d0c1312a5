//! Wavefront OBJ reader and writer.
//!
//! Objective: read the geometry of an OBJ file into one indexed triangle mesh (all
//! objects and groups merged), and write a mesh back as OBJ.
//!
//! Reader input: OBJ text with `v x y z [w]` or `v x y z r g b` (colours in [0, 1]),
//! `vt u [v [w]]`, `vn x y z` and `f` lines with `v`, `v/t`, `v//n` or `v/t/n` corners,
//! 1-based or negative (relative) indices. Polygons with more than three corners are
//! fan-triangulated (exact for convex polygons, which is what face scans contain);
//! points and lines are skipped. Materials, groups, smoothing groups and free-form
//! geometry are ignored. Units are whatever the file uses (see [`crate::units`]).
//!
//! Seams: a corner is the triple (position, uv, normal). Vertex `i` of the result is `v`
//! line `i` of the file, carrying the attributes of its first corner; every further
//! distinct triple of the same position is appended as a new vertex (what tobj calls
//! `single_index`), with `source_vertex` mapping it back. This keeps the file's vertex
//! order, which blendshape data such as the ICT FaceKit depends on. (tobj is not used for
//! reading: it renumbers vertices per object, losing that order.)
//!
//! Robustness: malformed numbers give [`MeshError::Parse`] with the line number, a corner
//! referring to a missing position gives [`MeshError::IndexOutOfRange`] naming the
//! triangle, index arithmetic is overflow-checked, and the limits of
//! [`super::LoadOptions`] are enforced while reading.

use std::borrow::Cow;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use glam::{Vec2, Vec3, Vec4};

use super::{LoadOptions, ParsedMesh, check_limit, parse_error};
use crate::normals::compute_vertex_normals;
use crate::units::LengthUnit;
use crate::{MeshError, TriangleMesh};

const FORMAT: &str = "OBJ";
const MISSING: u32 = u32::MAX;

/// A triangle corner: 0-based position, uv and normal indices (`MISSING` if absent).
type Corner = [u32; 3];

fn parse_f32(token: &str, line: usize, what: &str) -> Result<f32, MeshError> {
    token.parse::<f32>().map_err(|_| {
        parse_error(
            FORMAT,
            format!("line {line}: cannot read {what} value {token:?}"),
        )
    })
}

/// Resolves one OBJ index (1-based, or negative = relative to the current count).
fn resolve_index(token: &str, count: usize, line: usize, what: &str) -> Result<u32, MeshError> {
    let raw: i64 = token.parse().map_err(|_| {
        parse_error(
            FORMAT,
            format!("line {line}: cannot read {what} index {token:?}"),
        )
    })?;
    let resolved = if raw > 0 {
        raw - 1
    } else if raw < 0 {
        (count as i64).checked_add(raw).unwrap_or(-1)
    } else {
        return Err(parse_error(
            FORMAT,
            format!("line {line}: {what} index 0 is not valid (OBJ indices start at 1)"),
        ));
    };
    if resolved < 0 {
        return Err(parse_error(
            FORMAT,
            format!("line {line}: relative {what} index {raw} points before the first {what}"),
        ));
    }
    u32::try_from(resolved)
        .ok()
        .filter(|&v| v != MISSING)
        .ok_or_else(|| {
            parse_error(
                FORMAT,
                format!("line {line}: {what} index {raw} is too large"),
            )
        })
}

fn parse_corner(token: &str, counts: [usize; 3], line: usize) -> Result<Corner, MeshError> {
    let mut parts = token.split('/');
    let mut corner = [MISSING; 3];
    let names = ["vertex", "texture", "normal"];
    for k in 0..3 {
        match parts.next() {
            Some("") if k > 0 => {}
            Some(t) => corner[k] = resolve_index(t, counts[k], line, names[k])?,
            None => break,
        }
    }
    if parts.next().is_some() {
        return Err(parse_error(
            FORMAT,
            format!("line {line}: face corner {token:?} has more than three indices"),
        ));
    }
    Ok(corner)
}

/// Parses OBJ bytes (see the module documentation).
pub(crate) fn parse_obj(bytes: &[u8], options: &LoadOptions) -> Result<ParsedMesh, MeshError> {
    let mut positions: Vec<Vec3> = Vec::new();
    let mut colors: Vec<Vec4> = Vec::new();
    let mut texcoords: Vec<Vec2> = Vec::new();
    let mut normals: Vec<Vec3> = Vec::new();
    let mut corners: Vec<[Corner; 3]> = Vec::new();
    let mut polygon: Vec<Corner> = Vec::new();
    let mut skipped_points_lines = 0usize;
    let mut color_mismatch = false;

    for (line_index, raw_line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = line_index + 1;
        let text = match std::str::from_utf8(raw_line) {
            Ok(t) => t,
            // Non-UTF-8 text only matters in the lines we read.
            Err(_) => {
                let start = raw_line
                    .iter()
                    .position(|b| !b.is_ascii_whitespace())
                    .unwrap_or(raw_line.len());
                match raw_line.get(start..start + 2) {
                    Some(b"v ") | Some(b"vt") | Some(b"vn") | Some(b"f ") => {
                        return Err(parse_error(
                            FORMAT,
                            format!("line {line} is not valid UTF-8 text"),
                        ));
                    }
                    _ => continue,
                }
            }
        };
        let mut tokens = text.split_ascii_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "v" => {
                let mut vals = [0.0f32; 7];
                let mut n = 0;
                for t in tokens {
                    if n == 7 {
                        return Err(parse_error(
                            FORMAT,
                            format!("line {line}: too many values on a vertex line"),
                        ));
                    }
                    vals[n] = parse_f32(t, line, "vertex")?;
                    n += 1;
                }
                if n < 3 {
                    return Err(parse_error(
                        FORMAT,
                        format!("line {line}: a vertex needs three coordinates"),
                    ));
                }
                check_limit("vertices", positions.len() as u64 + 1, options.max_vertices)?;
                positions.push(Vec3::new(vals[0], vals[1], vals[2]));
                // `v x y z r g b` (6) or `v x y z w r g b` (7) carry colours.
                let color = match n {
                    6 => Some(Vec4::new(vals[3], vals[4], vals[5], 1.0)),
                    7 => Some(Vec4::new(vals[4], vals[5], vals[6], 1.0)),
                    _ => None,
                };
                match color {
                    Some(c) => {
                        if colors.len() + 1 != positions.len() {
                            color_mismatch = true;
                            colors.resize(positions.len() - 1, Vec4::ONE);
                        }
                        colors.push(c);
                    }
                    None if !colors.is_empty() => {
                        color_mismatch = true;
                        colors.push(Vec4::ONE);
                    }
                    None => {}
                }
            }
            "vt" => {
                let u = tokens
                    .next()
                    .map(|t| parse_f32(t, line, "texture"))
                    .transpose()?;
                let v = tokens
                    .next()
                    .map(|t| parse_f32(t, line, "texture"))
                    .transpose()?;
                let Some(u) = u else {
                    return Err(parse_error(
                        FORMAT,
                        format!("line {line}: a texture coordinate needs a value"),
                    ));
                };
                check_limit(
                    "texture coordinates",
                    texcoords.len() as u64 + 1,
                    options.max_vertices,
                )?;
                texcoords.push(Vec2::new(u, v.unwrap_or(0.0)));
            }
            "vn" => {
                let mut vals = [0.0f32; 3];
                for slot in &mut vals {
                    let t = tokens.next().ok_or_else(|| {
                        parse_error(FORMAT, format!("line {line}: a normal needs three values"))
                    })?;
                    *slot = parse_f32(t, line, "normal")?;
                }
                check_limit("normals", normals.len() as u64 + 1, options.max_vertices)?;
                normals.push(Vec3::from_array(vals));
            }
            "f" | "fo" => {
                polygon.clear();
                let counts = [positions.len(), texcoords.len(), normals.len()];
                for t in tokens {
                    polygon.push(parse_corner(t, counts, line)?);
                }
                if polygon.len() < 3 {
                    skipped_points_lines += 1;
                    continue;
                }
                check_limit(
                    "triangles",
                    (corners.len() + polygon.len() - 2) as u64,
                    options.max_triangles,
                )?;
                for k in 1..polygon.len() - 1 {
                    corners.push([polygon[0], polygon[k], polygon[k + 1]]);
                }
            }
            "p" | "l" => skipped_points_lines += 1,
            _ => {} // o, g, s, usemtl, mtllib, comments, free-form geometry: not geometry we use
        }
    }

    let mut parsed = build_mesh(positions, colors, texcoords, normals, &corners)?;
    if skipped_points_lines > 0 {
        parsed.warnings.push(format!(
            "{skipped_points_lines} point/line element(s) were skipped"
        ));
    }
    if color_mismatch {
        parsed
            .warnings
            .push("only some vertices have colours; the others are white".into());
    }
    Ok(parsed)
}

/// Unifies (position, uv, normal) corners into per-vertex attributes, keeping the file's
/// vertex order for the first occurrence of each position.
fn build_mesh(
    positions: Vec<Vec3>,
    colors: Vec<Vec4>,
    texcoords: Vec<Vec2>,
    file_normals: Vec<Vec3>,
    corners: &[[Corner; 3]],
) -> Result<ParsedMesh, MeshError> {
    let n = positions.len();
    let has_uv = corners.iter().flatten().any(|c| c[1] != MISSING);
    let has_normal = corners.iter().flatten().any(|c| c[2] != MISSING);
    let mut first_key: Vec<Option<(u32, u32)>> = vec![None; n];
    let mut extra: HashMap<Corner, u32> = HashMap::new();
    let mut extra_corners: Vec<Corner> = Vec::new();
    let mut triangles = Vec::with_capacity(corners.len());
    let mut missing_uv = 0usize;
    let mut missing_normal = 0usize;
    for (t, tri) in corners.iter().enumerate() {
        let mut out = [0u32; 3];
        for (slot, c) in out.iter_mut().zip(tri) {
            let v = c[0] as usize;
            if v >= n {
                return Err(MeshError::IndexOutOfRange {
                    triangle: t,
                    index: u64::from(c[0]),
                    vertex_count: n,
                });
            }
            if c[1] != MISSING && c[1] as usize >= texcoords.len() {
                return Err(parse_error(
                    FORMAT,
                    format!(
                        "triangle {t} refers to texture coordinate {} of {}",
                        c[1] + 1,
                        texcoords.len()
                    ),
                ));
            }
            if c[2] != MISSING && c[2] as usize >= file_normals.len() {
                return Err(parse_error(
                    FORMAT,
                    format!(
                        "triangle {t} refers to normal {} of {}",
                        c[2] + 1,
                        file_normals.len()
                    ),
                ));
            }
            missing_uv += usize::from(has_uv && c[1] == MISSING);
            missing_normal += usize::from(has_normal && c[2] == MISSING);
            let key = (c[1], c[2]);
            *slot = match first_key[v] {
                None => {
                    first_key[v] = Some(key);
                    c[0]
                }
                Some(k) if k == key => c[0],
                Some(_) => match extra.get(c) {
                    Some(&e) => e,
                    None => {
                        let index = u32::try_from(n + extra_corners.len()).map_err(|_| {
                            MeshError::TooLarge {
                                what: "vertices",
                                count: (n + extra_corners.len()) as u64,
                                limit: u64::from(u32::MAX),
                            }
                        })?;
                        extra.insert(*c, index);
                        extra_corners.push(*c);
                        index
                    }
                },
            };
        }
        triangles.push(out);
    }

    let total = n + extra_corners.len();
    let mut source_vertex: Vec<u32> = (0..n as u32).collect();
    source_vertex.extend(extra_corners.iter().map(|c| c[0]));
    let mut all_positions = positions;
    all_positions.reserve(extra_corners.len());
    for c in &extra_corners {
        all_positions.push(all_positions[c[0] as usize]);
    }
    let attribute_of =
        |key_of: &dyn Fn(usize) -> u32| -> Vec<u32> { (0..total).map(key_of).collect() };
    let key_of_vertex = |v: usize, k: usize| -> u32 {
        if v < n {
            first_key[v].map_or(MISSING, |(t, nrm)| if k == 1 { t } else { nrm })
        } else {
            extra_corners[v - n][k]
        }
    };
    let uvs = has_uv.then(|| {
        attribute_of(&|v| key_of_vertex(v, 1))
            .into_iter()
            .map(|i| texcoords.get(i as usize).copied().unwrap_or(Vec2::ZERO))
            .collect::<Vec<_>>()
    });
    let normals = if has_normal {
        let ids = attribute_of(&|v| key_of_vertex(v, 2));
        let mut out: Vec<Vec3> = ids
            .iter()
            .map(|&i| {
                file_normals
                    .get(i as usize)
                    .map_or(Vec3::ZERO, |nrm| nrm.normalize_or_zero())
            })
            .collect();
        if out.contains(&Vec3::ZERO) {
            // Fill the gaps (corners without `vn`, unused vertices) with computed normals.
            let mut computed = vec![Vec3::ZERO; total];
            compute_vertex_normals(&all_positions, &triangles, &mut computed)?;
            for (o, c) in out.iter_mut().zip(computed) {
                if *o == Vec3::ZERO {
                    *o = c;
                }
            }
        }
        Some(out)
    } else {
        None
    };
    let colors = (!colors.is_empty()).then(|| {
        source_vertex
            .iter()
            .map(|&v| colors.get(v as usize).copied().unwrap_or(Vec4::ONE))
            .collect()
    });
    let mut warnings = Vec::new();
    if missing_uv > 0 {
        warnings.push(format!(
            "{missing_uv} face corner(s) have no texture coordinate; they get (0, 0)"
        ));
    }
    if missing_normal > 0 {
        warnings.push(format!(
            "{missing_normal} face corner(s) have no normal; computed normals are used there"
        ));
    }
    Ok(ParsedMesh {
        mesh: TriangleMesh {
            positions: all_positions,
            triangles,
            uvs,
            normals,
            tangents: None,
            colors,
        },
        source_vertex,
        source_vertex_count: n,
        declared_unit: None,
        warnings,
    })
}

/// Which normals [`write_obj`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObjNormals {
    /// The mesh's normals when it has them, no `vn` lines otherwise (default).
    #[default]
    AsGiven,
    /// The mesh's normals, or area-weighted ones computed when it has none (what an
    /// export to other tools wants).
    ComputeMissing,
    /// No `vn` lines.
    Omit,
}

/// Options of [`write_obj`] / [`save_obj`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjWriteOptions {
    /// Unit to write the coordinates in (the mesh is in mm). Default: millimetres.
    pub units: LengthUnit,
    /// Write `vt` lines when the mesh has UVs (default true).
    pub uvs: bool,
    /// Which normals to write (default: the mesh's, if any).
    pub normals: ObjNormals,
}

impl Default for ObjWriteOptions {
    fn default() -> Self {
        ObjWriteOptions {
            units: LengthUnit::Millimetre,
            uvs: true,
            normals: ObjNormals::AsGiven,
        }
    }
}

/// Writes `mesh` as OBJ text: a header comment naming the unit, `v` (with colours when
/// present), `vt`, `vn` and one `f` line per triangle, every attribute sharing the
/// vertex index (`f a/a/a`).
///
/// The mesh is validated first ([`TriangleMesh::validate`]: an empty mesh, a NaN or
/// infinity, an index out of range or a wrong attribute length is refused before a
/// byte is written). Positions are divided by the unit's size in mm; UVs keep the OBJ
/// convention (origin bottom-left) and are written unchanged. Numbers use Rust's
/// shortest round-trip formatting, so reading the file back gives the same `f32`
/// values (in that unit).
pub fn write_obj(
    writer: &mut impl Write,
    mesh: &TriangleMesh,
    options: &ObjWriteOptions,
) -> Result<(), MeshError> {
    mesh.validate()?;
    let mut mesh = Cow::Borrowed(mesh);
    if !options.uvs && mesh.uvs.is_some() {
        mesh.to_mut().uvs = None;
    }
    match options.normals {
        ObjNormals::AsGiven => {}
        ObjNormals::Omit if mesh.normals.is_some() => mesh.to_mut().normals = None,
        ObjNormals::Omit => {}
        ObjNormals::ComputeMissing if mesh.normals.is_none() => {
            mesh.to_mut().recompute_normals()?
        }
        ObjNormals::ComputeMissing => {}
    }
    write_text(writer, &mesh, options.units)
}

fn write_text(
    writer: &mut impl Write,
    mesh: &TriangleMesh,
    units: LengthUnit,
) -> Result<(), MeshError> {
    let io = |source| MeshError::Io {
        path: "<OBJ writer>".into(),
        source,
    };
    let inv = 1.0 / units.mm_per_unit();
    writeln!(writer, "# written by mien-mesh; units: {units}").map_err(io)?;
    for (i, p) in mesh.positions.iter().enumerate() {
        let p = *p * inv;
        match mesh.colors.as_ref().and_then(|c| c.get(i)) {
            Some(c) => writeln!(writer, "v {} {} {} {} {} {}", p.x, p.y, p.z, c.x, c.y, c.z),
            None => writeln!(writer, "v {} {} {}", p.x, p.y, p.z),
        }
        .map_err(io)?;
    }
    if let Some(uvs) = &mesh.uvs {
        for t in uvs {
            writeln!(writer, "vt {} {}", t.x, t.y).map_err(io)?;
        }
    }
    if let Some(normals) = &mesh.normals {
        for nrm in normals {
            writeln!(writer, "vn {} {} {}", nrm.x, nrm.y, nrm.z).map_err(io)?;
        }
    }
    let (has_uv, has_n) = (mesh.uvs.is_some(), mesh.normals.is_some());
    for tri in &mesh.triangles {
        let [a, b, c] = tri.map(|v| v + 1);
        match (has_uv, has_n) {
            (true, true) => writeln!(writer, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}"),
            (true, false) => writeln!(writer, "f {a}/{a} {b}/{b} {c}/{c}"),
            (false, true) => writeln!(writer, "f {a}//{a} {b}//{b} {c}//{c}"),
            (false, false) => writeln!(writer, "f {a} {b} {c}"),
        }
        .map_err(io)?;
    }
    Ok(())
}

/// Writes `mesh` to an OBJ file (see [`write_obj`]), atomically: on any error the file at
/// `path` is left as it was.
pub fn save_obj(
    path: impl AsRef<Path>,
    mesh: &TriangleMesh,
    options: &ObjWriteOptions,
) -> Result<(), MeshError> {
    let path = path.as_ref();
    let io = |source| MeshError::Io {
        path: path.display().to_string(),
        source,
    };
    // Written to a temporary file and renamed: a failure never truncates the user's file.
    super::write_atomically(path, |mut w| write_obj(&mut w, mesh, options)).map_err(|e| match e {
        super::AtomicWriteError::Io(source) => io(source),
        super::AtomicWriteError::Content(err) => err,
    })
}
