//! Stanford PLY reader (ASCII, binary little- and big-endian) and writer.
//!
//! Objective: read the `vertex` and `face` elements of a PLY file into an indexed
//! triangle mesh, and write meshes as PLY.
//!
//! Reader input: a header `ply` / `format …` / `element …` / `property …` /
//! `end_header`, then the element data. Recognised `vertex` properties: `x y z` (any
//! scalar type), `nx ny nz`, texture coordinates `u v` / `s t` / `texture_u texture_v` /
//! `texture_s texture_t`, colours `red green blue [alpha]` (integer types are normalised
//! by their maximum, e.g. uchar / 255; float types are taken as is). The `face` element's
//! `vertex_indices` (or `vertex_index`) list gives polygons, fan-triangulated. Every
//! other element and property, scalar or list, is skipped. Units are the file's (see
//! [`crate::units`]).
//!
//! Robustness: nothing is allocated from a declared count before checking it against
//! the bytes that remain (each element needs at least its fixed size in binary, two
//! bytes per value in ASCII), so a header claiming 10¹² vertices in a tiny file fails
//! at once; all reads are bounds-checked; list lengths are checked before reading;
//! negative or too-large indices are errors naming the triangle.

use std::io::Write;
use std::path::Path;

use glam::{Vec2, Vec3, Vec4};

use super::{LoadOptions, ParsedMesh, check_limit, parse_error};
use crate::units::LengthUnit;
use crate::{MeshError, TriangleMesh};

const FORMAT: &str = "PLY";
/// The header must end within this many bytes.
const MAX_HEADER_BYTES: usize = 1 << 20;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
    fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
    /// Divisor that maps the type's range to [0, 1] for colours.
    fn colour_scale(self) -> f64 {
        match self {
            Self::I8 => 127.0,
            Self::U8 => 255.0,
            Self::I16 => 32767.0,
            Self::U16 => 65535.0,
            Self::I32 => 2147483647.0,
            Self::U32 => 4294967295.0,
            Self::F32 | Self::F64 => 1.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    X,
    Y,
    Z,
    Nx,
    Ny,
    Nz,
    U,
    V,
    Red,
    Green,
    Blue,
    Alpha,
    Ignore,
}

impl Role {
    fn of_vertex_property(name: &str) -> Self {
        match name {
            "x" => Self::X,
            "y" => Self::Y,
            "z" => Self::Z,
            "nx" => Self::Nx,
            "ny" => Self::Ny,
            "nz" => Self::Nz,
            "u" | "s" | "texture_u" | "texture_s" => Self::U,
            "v" | "t" | "texture_v" | "texture_t" => Self::V,
            "red" | "r" | "diffuse_red" => Self::Red,
            "green" | "g" | "diffuse_green" => Self::Green,
            "blue" | "b" | "diffuse_blue" => Self::Blue,
            "alpha" | "a" => Self::Alpha,
            _ => Self::Ignore,
        }
    }
    fn slot(self) -> Option<usize> {
        match self {
            Self::Ignore => None,
            r => Some(r as usize),
        }
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
}

impl Element {
    /// Minimum bytes one element occupies in binary (lists may be empty).
    fn min_binary_size(&self) -> u64 {
        self.properties
            .iter()
            .map(|p| match p {
                Property::Scalar { ty, .. } => ty.size() as u64,
                Property::List { count, .. } => count.size() as u64,
            })
            .sum()
    }
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body_start: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, MeshError> {
    if !(bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")) {
        return Err(parse_error(FORMAT, "the file does not start with \"ply\""));
    }
    let search = &bytes[..bytes.len().min(MAX_HEADER_BYTES)];
    let marker = b"end_header";
    let mut end = None;
    let mut line_start = 0;
    for (i, &b) in search.iter().enumerate() {
        if b == b'\n' {
            let line = &search[line_start..i];
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            if line.trim_ascii() == marker {
                end = Some((line_start, i + 1));
                break;
            }
            line_start = i + 1;
        }
    }
    let Some((header_end, body_start)) = end else {
        return Err(parse_error(
            FORMAT,
            "no \"end_header\" line (truncated or not a PLY file)",
        ));
    };
    let text = std::str::from_utf8(&bytes[..header_end])
        .map_err(|_| parse_error(FORMAT, "the header is not ASCII text"))?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let line_no = n + 1;
        let mut tokens = line.split_ascii_whitespace();
        match tokens.next() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                encoding = Some(match tokens.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLittleEndian,
                    Some("binary_big_endian") => Encoding::BinaryBigEndian,
                    other => {
                        return Err(parse_error(
                            FORMAT,
                            format!("header line {line_no}: unknown format {other:?}"),
                        ));
                    }
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) = (tokens.next(), tokens.next()) else {
                    return Err(parse_error(
                        FORMAT,
                        format!("header line {line_no}: \"element\" needs a name and a count"),
                    ));
                };
                let count: u64 = count.parse().map_err(|_| {
                    parse_error(
                        FORMAT,
                        format!("header line {line_no}: bad element count {count:?}"),
                    )
                })?;
                elements.push(Element {
                    name: name.to_owned(),
                    count,
                    properties: Vec::new(),
                });
            }
            Some("property") => {
                let Some(element) = elements.last_mut() else {
                    return Err(parse_error(
                        FORMAT,
                        format!("header line {line_no}: property before any element"),
                    ));
                };
                let bad = || {
                    parse_error(
                        FORMAT,
                        format!("header line {line_no}: malformed property {line:?}"),
                    )
                };
                let first = tokens.next().ok_or_else(bad)?;
                let property = if first == "list" {
                    let count = tokens.next().and_then(Scalar::parse).ok_or_else(bad)?;
                    let item = tokens.next().and_then(Scalar::parse).ok_or_else(bad)?;
                    if count.is_float() {
                        return Err(bad());
                    }
                    Property::List {
                        name: tokens.next().ok_or_else(bad)?.to_owned(),
                        count,
                        item,
                    }
                } else {
                    let ty = Scalar::parse(first).ok_or_else(bad)?;
                    Property::Scalar {
                        name: tokens.next().ok_or_else(bad)?.to_owned(),
                        ty,
                    }
                };
                element.properties.push(property);
            }
            Some(other) => {
                return Err(parse_error(
                    FORMAT,
                    format!("header line {line_no}: unknown keyword {other:?}"),
                ));
            }
        }
    }
    let encoding =
        encoding.ok_or_else(|| parse_error(FORMAT, "the header has no \"format\" line"))?;
    Ok(Header {
        encoding,
        elements,
        body_start,
    })
}

/// Reads values from the body, binary or ASCII.
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    encoding: Encoding,
}

impl<'a> Reader<'a> {
    fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    fn truncated(&self) -> MeshError {
        parse_error(
            FORMAT,
            format!(
                "unexpected end of data at byte {} (file truncated?)",
                self.pos
            ),
        )
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], MeshError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| self.truncated())?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn token(&mut self) -> Result<&'a [u8], MeshError> {
        while self.pos < self.data.len() && self.data[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.data.len() && !self.data[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            Err(self.truncated())
        } else {
            Ok(&self.data[start..self.pos])
        }
    }

    fn binary<const N: usize>(&mut self) -> Result<[u8; N], MeshError> {
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.encoding == Encoding::BinaryBigEndian {
            a.reverse();
        }
        Ok(a)
    }

    /// Reads one value as f64.
    fn real(&mut self, ty: Scalar) -> Result<f64, MeshError> {
        if self.encoding == Encoding::Ascii {
            let t = self.token()?;
            let s = std::str::from_utf8(t).map_err(|_| parse_error(FORMAT, "non-ASCII number"))?;
            return s.parse::<f64>().map_err(|_| {
                parse_error(
                    FORMAT,
                    format!("cannot read number {s:?} at byte {}", self.pos),
                )
            });
        }
        Ok(match ty {
            Scalar::I8 => f64::from(i8::from_le_bytes(self.binary::<1>()?)),
            Scalar::U8 => f64::from(u8::from_le_bytes(self.binary::<1>()?)),
            Scalar::I16 => f64::from(i16::from_le_bytes(self.binary::<2>()?)),
            Scalar::U16 => f64::from(u16::from_le_bytes(self.binary::<2>()?)),
            Scalar::I32 => f64::from(i32::from_le_bytes(self.binary::<4>()?)),
            Scalar::U32 => f64::from(u32::from_le_bytes(self.binary::<4>()?)),
            Scalar::F32 => f64::from(f32::from_le_bytes(self.binary::<4>()?)),
            Scalar::F64 => f64::from_le_bytes(self.binary::<8>()?),
        })
    }

    /// Reads one integer value (list counts and indices).
    fn integer(&mut self, ty: Scalar) -> Result<i64, MeshError> {
        if self.encoding == Encoding::Ascii {
            let t = self.token()?;
            let s = std::str::from_utf8(t).map_err(|_| parse_error(FORMAT, "non-ASCII number"))?;
            if let Ok(v) = s.parse::<i64>() {
                return Ok(v);
            }
            let f = s
                .parse::<f64>()
                .map_err(|_| parse_error(FORMAT, format!("cannot read integer {s:?}")))?;
            if f.fract() != 0.0 || !f.is_finite() || f.abs() > 9.0e18 {
                return Err(parse_error(
                    FORMAT,
                    format!("expected an integer, found {s:?}"),
                ));
            }
            return Ok(f as i64);
        }
        Ok(match ty {
            Scalar::I8 => i64::from(i8::from_le_bytes(self.binary::<1>()?)),
            Scalar::U8 => i64::from(u8::from_le_bytes(self.binary::<1>()?)),
            Scalar::I16 => i64::from(i16::from_le_bytes(self.binary::<2>()?)),
            Scalar::U16 => i64::from(u16::from_le_bytes(self.binary::<2>()?)),
            Scalar::I32 => i64::from(i32::from_le_bytes(self.binary::<4>()?)),
            Scalar::U32 => i64::from(u32::from_le_bytes(self.binary::<4>()?)),
            Scalar::F32 | Scalar::F64 => {
                let f = self.real(ty)?;
                if f.fract() != 0.0 || !f.is_finite() || f.abs() > 9.0e18 {
                    return Err(parse_error(
                        FORMAT,
                        "a list count or index is not an integer",
                    ));
                }
                f as i64
            }
        })
    }

    /// Minimum bytes `count` values of `ty` occupy.
    fn min_bytes(&self, count: u64, ty: Scalar) -> u64 {
        if self.encoding == Encoding::Ascii {
            count.saturating_mul(2).saturating_sub(1)
        } else {
            count.saturating_mul(ty.size() as u64)
        }
    }

    /// Reads a list length and checks the list can fit in the remaining data.
    fn list_len(&mut self, count_ty: Scalar, item: Scalar) -> Result<usize, MeshError> {
        let len = self.integer(count_ty)?;
        if len < 0 {
            return Err(parse_error(FORMAT, format!("negative list length {len}")));
        }
        let len = len as u64;
        if len > 0 && self.min_bytes(len, item) > self.remaining() as u64 + 1 {
            return Err(parse_error(
                FORMAT,
                format!(
                    "a list claims {len} entries but only {} bytes remain",
                    self.remaining()
                ),
            ));
        }
        usize::try_from(len).map_err(|_| self.truncated())
    }

    fn skip_property(&mut self, p: &Property) -> Result<(), MeshError> {
        match p {
            Property::Scalar { ty, .. } => {
                if self.encoding == Encoding::Ascii {
                    self.token()?;
                } else {
                    self.take(ty.size())?;
                }
            }
            Property::List { count, item, .. } => {
                let len = self.list_len(*count, *item)?;
                if self.encoding == Encoding::Ascii {
                    for _ in 0..len {
                        self.token()?;
                    }
                } else {
                    self.take(
                        len.checked_mul(item.size())
                            .ok_or_else(|| self.truncated())?,
                    )?;
                }
            }
        }
        Ok(())
    }

    /// Checks that `element.count` elements can fit in the remaining data.
    fn check_fits(&self, element: &Element) -> Result<(), MeshError> {
        let per = if self.encoding == Encoding::Ascii {
            2 * element.properties.len() as u64
        } else {
            element.min_binary_size()
        };
        let needed = element.count.saturating_mul(per);
        let available = self.remaining() as u64 + 1;
        if needed > available {
            return Err(parse_error(
                FORMAT,
                format!(
                    "the header declares {} \"{}\" elements needing at least {needed} bytes, but only {} bytes remain (truncated or corrupt file)",
                    element.count,
                    element.name,
                    self.remaining()
                ),
            ));
        }
        Ok(())
    }
}

/// Parses PLY bytes (see the module documentation).
pub(crate) fn parse_ply(bytes: &[u8], options: &LoadOptions) -> Result<ParsedMesh, MeshError> {
    let header = parse_header(bytes)?;
    let mut reader = Reader {
        data: bytes,
        pos: header.body_start,
        encoding: header.encoding,
    };
    let mut warnings = Vec::new();
    let mut positions: Vec<Vec3> = Vec::new();
    let mut normals: Option<Vec<Vec3>> = None;
    let mut uvs: Option<Vec<Vec2>> = None;
    let mut colors: Option<Vec<Vec4>> = None;
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut seen_vertex = false;
    let mut seen_face = false;
    let mut skipped_polygons = 0usize;
    let mut polygon: Vec<u32> = Vec::new();

    for element in &header.elements {
        if element.count > 0 && element.properties.is_empty() {
            // Takes no bytes in any encoding; nothing to read.
            continue;
        }
        reader.check_fits(element)?;
        match element.name.as_str() {
            "vertex" if !seen_vertex => {
                seen_vertex = true;
                check_limit(
                    "vertices",
                    element.count,
                    options.max_vertices.min(u64::from(u32::MAX)),
                )?;
                let count = element.count as usize;
                let roles: Vec<Role> = element
                    .properties
                    .iter()
                    .map(|p| match p {
                        Property::Scalar { name, .. } => Role::of_vertex_property(name),
                        Property::List { .. } => Role::Ignore,
                    })
                    .collect();
                let has = |r: Role| roles.contains(&r);
                if !(has(Role::X) && has(Role::Y) && has(Role::Z)) {
                    return Err(parse_error(FORMAT, "the vertex element lacks x, y or z"));
                }
                let with_normals = has(Role::Nx) && has(Role::Ny) && has(Role::Nz);
                let with_uvs = has(Role::U) && has(Role::V);
                let with_colors = has(Role::Red) && has(Role::Green) && has(Role::Blue);
                positions.reserve_exact(count);
                let mut n_buf = Vec::with_capacity(if with_normals { count } else { 0 });
                let mut uv_buf = Vec::with_capacity(if with_uvs { count } else { 0 });
                let mut c_buf = Vec::with_capacity(if with_colors { count } else { 0 });
                let mut values = [0.0f64; Role::Ignore as usize];
                values[Role::Alpha as usize] = 1.0;
                for _ in 0..count {
                    for (p, &role) in element.properties.iter().zip(&roles) {
                        match (p, role.slot()) {
                            (Property::Scalar { ty, .. }, Some(slot)) => {
                                let mut v = reader.real(*ty)?;
                                if slot >= Role::Red as usize {
                                    v /= ty.colour_scale();
                                }
                                values[slot] = v;
                            }
                            _ => reader.skip_property(p)?,
                        }
                    }
                    let v = |r: Role| values[r as usize] as f32;
                    positions.push(Vec3::new(v(Role::X), v(Role::Y), v(Role::Z)));
                    if with_normals {
                        n_buf.push(
                            Vec3::new(v(Role::Nx), v(Role::Ny), v(Role::Nz)).normalize_or_zero(),
                        );
                    }
                    if with_uvs {
                        uv_buf.push(Vec2::new(v(Role::U), v(Role::V)));
                    }
                    if with_colors {
                        c_buf.push(Vec4::new(
                            v(Role::Red),
                            v(Role::Green),
                            v(Role::Blue),
                            v(Role::Alpha),
                        ));
                    }
                }
                normals = with_normals.then_some(n_buf);
                uvs = with_uvs.then_some(uv_buf);
                colors = with_colors.then_some(c_buf);
            }
            "face" if !seen_face => {
                seen_face = true;
                check_limit("faces", element.count, options.max_triangles)?;
                let index_property = element.properties.iter().position(|p| {
                    matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index")
                });
                let Some(index_property) = index_property else {
                    return Err(parse_error(
                        FORMAT,
                        "the face element has no vertex_indices list",
                    ));
                };
                triangles.reserve(element.count as usize);
                for _ in 0..element.count {
                    for (k, p) in element.properties.iter().enumerate() {
                        let Property::List { count, item, .. } = p else {
                            reader.skip_property(p)?;
                            continue;
                        };
                        if k != index_property {
                            reader.skip_property(p)?;
                            continue;
                        }
                        let len = reader.list_len(*count, *item)?;
                        polygon.clear();
                        for _ in 0..len {
                            let index = reader.integer(*item)?;
                            if index < 0 {
                                return Err(parse_error(
                                    FORMAT,
                                    format!(
                                        "face {} has a negative vertex index {index}",
                                        triangles.len()
                                    ),
                                ));
                            }
                            let index = u32::try_from(index)
                                .ok()
                                .filter(|&i| i != u32::MAX)
                                .ok_or_else(|| MeshError::IndexOutOfRange {
                                    triangle: triangles.len(),
                                    index: index as u64,
                                    vertex_count: element_count(&header, "vertex"),
                                })?;
                            polygon.push(index);
                        }
                        if polygon.len() < 3 {
                            skipped_polygons += 1;
                            continue;
                        }
                        check_limit(
                            "triangles",
                            (triangles.len() + polygon.len() - 2) as u64,
                            options.max_triangles,
                        )?;
                        for i in 1..polygon.len() - 1 {
                            triangles.push([polygon[0], polygon[i], polygon[i + 1]]);
                        }
                    }
                }
            }
            _ => {
                if element.name == "vertex" || element.name == "face" {
                    warnings.push(format!("a second \"{}\" element was skipped", element.name));
                }
                let fixed = element
                    .properties
                    .iter()
                    .all(|p| matches!(p, Property::Scalar { .. }));
                if fixed && reader.encoding != Encoding::Ascii {
                    let bytes = element.count.saturating_mul(element.min_binary_size());
                    reader.take(usize::try_from(bytes).map_err(|_| reader.truncated())?)?;
                } else {
                    for _ in 0..element.count {
                        for p in &element.properties {
                            reader.skip_property(p)?;
                        }
                    }
                }
            }
        }
    }
    if !seen_vertex {
        return Err(parse_error(FORMAT, "the file has no vertex element"));
    }
    if skipped_polygons > 0 {
        warnings.push(format!(
            "{skipped_polygons} face(s) with fewer than three vertices were skipped"
        ));
    }
    let count = positions.len();
    Ok(ParsedMesh {
        mesh: TriangleMesh {
            positions,
            triangles,
            uvs,
            normals,
            tangents: None,
            colors,
        },
        source_vertex: Vec::new(),
        source_vertex_count: count,
        declared_unit: None,
        warnings,
    })
}

fn element_count(header: &Header, name: &str) -> usize {
    header
        .elements
        .iter()
        .find(|e| e.name == name)
        .map_or(0, |e| e.count.min(usize::MAX as u64) as usize)
}

/// Encoding of a written PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyEncoding {
    Ascii,
    #[default]
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// Options of [`write_ply`] / [`save_ply`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlyWriteOptions {
    pub encoding: PlyEncoding,
    /// Unit to write the coordinates in (the mesh is in mm). Default: millimetres.
    pub units: LengthUnit,
}

/// Writes `mesh` as PLY: `x y z` float, `nx ny nz` float, `s t` float and
/// `red green blue alpha` uchar when present, faces as `list uchar int vertex_indices`.
pub fn write_ply(
    writer: &mut impl Write,
    mesh: &TriangleMesh,
    options: &PlyWriteOptions,
) -> Result<(), MeshError> {
    let io = |source| MeshError::Io {
        path: "<PLY writer>".into(),
        source,
    };
    let format = match options.encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        PlyEncoding::BinaryBigEndian => "binary_big_endian",
    };
    let mut header = format!(
        "ply\nformat {format} 1.0\ncomment written by mien-mesh; units: {}\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        options.units,
        mesh.positions.len()
    );
    if mesh.normals.is_some() {
        header.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if mesh.uvs.is_some() {
        header.push_str("property float s\nproperty float t\n");
    }
    if mesh.colors.is_some() {
        header.push_str(
            "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n",
        );
    }
    header.push_str(&format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.triangles.len()
    ));
    writer.write_all(header.as_bytes()).map_err(io)?;
    let inv = 1.0 / options.units.mm_per_unit();
    let to_u8 = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
    let mut buf: Vec<u8> = Vec::with_capacity(64);
    let big = options.encoding == PlyEncoding::BinaryBigEndian;
    let put_f32 = |buf: &mut Vec<u8>, v: f32| {
        buf.extend_from_slice(&if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        });
    };
    for i in 0..mesh.positions.len() {
        buf.clear();
        let mut floats: [f32; 8] = [0.0; 8];
        let mut nf = 0;
        let p = mesh.positions[i] * inv;
        for v in [p.x, p.y, p.z] {
            floats[nf] = v;
            nf += 1;
        }
        if let Some(n) = mesh.normals.as_ref().and_then(|a| a.get(i)) {
            for v in [n.x, n.y, n.z] {
                floats[nf] = v;
                nf += 1;
            }
        }
        if let Some(t) = mesh.uvs.as_ref().and_then(|a| a.get(i)) {
            for v in [t.x, t.y] {
                floats[nf] = v;
                nf += 1;
            }
        }
        let color = mesh
            .colors
            .as_ref()
            .map(|a| a.get(i).copied().unwrap_or(Vec4::ONE));
        if options.encoding == PlyEncoding::Ascii {
            let mut line = floats[..nf]
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(" ");
            if let Some(c) = color {
                line.push_str(&format!(
                    " {} {} {} {}",
                    to_u8(c.x),
                    to_u8(c.y),
                    to_u8(c.z),
                    to_u8(c.w)
                ));
            }
            line.push('\n');
            writer.write_all(line.as_bytes()).map_err(io)?;
        } else {
            for &v in &floats[..nf] {
                put_f32(&mut buf, v);
            }
            if let Some(c) = color {
                buf.extend_from_slice(&[to_u8(c.x), to_u8(c.y), to_u8(c.z), to_u8(c.w)]);
            }
            writer.write_all(&buf).map_err(io)?;
        }
    }
    for tri in &mesh.triangles {
        if options.encoding == PlyEncoding::Ascii {
            writeln!(writer, "3 {} {} {}", tri[0], tri[1], tri[2]).map_err(io)?;
        } else {
            buf.clear();
            buf.push(3);
            for &v in tri {
                let v = v as i32;
                buf.extend_from_slice(&if big {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                });
            }
            writer.write_all(&buf).map_err(io)?;
        }
    }
    Ok(())
}

/// Writes `mesh` to a PLY file (see [`write_ply`]).
pub fn save_ply(
    path: impl AsRef<Path>,
    mesh: &TriangleMesh,
    options: &PlyWriteOptions,
) -> Result<(), MeshError> {
    let path = path.as_ref();
    let io = |source| MeshError::Io {
        path: path.display().to_string(),
        source,
    };
    // Written to a temporary file and renamed: a failure never truncates the user's file.
    super::write_atomically(path, |mut w| write_ply(&mut w, mesh, options)).map_err(|e| match e {
        super::AtomicWriteError::Io(source) => io(source),
        super::AtomicWriteError::Content(err) => err,
    })
}
