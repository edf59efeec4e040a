//! USD ASCII (`.usda`) for animated meshes whose topology changes every frame: a writer of
//! one time-sampled `Mesh` prim and a reader of the first `Mesh` prim of a layer.
//!
//! # What is written
//!
//! A `#usda 1.0` layer with the stage metadata `defaultPrim`, `endTimeCode`,
//! `framesPerSecond`, `metersPerUnit`, `startTimeCode`, `timeCodesPerSecond` and `upAxis`,
//! and one `def Mesh` prim whose `points` (`point3f[]`), `faceVertexCounts`,
//! `faceVertexIndices` (`int[]`), `extent` (`float3[]`) and, when the frames have them,
//! `normals` (`normal3f[]`, `interpolation = "vertex"` declared on its own line before the
//! samples, as usd-core reads it) and `velocities` (`vector3f[]`) are time-sampled, one
//! sample per frame; `orientation = "rightHanded"` and `subdivisionScheme = "none"` are
//! uniform. A frame without normals or velocities among frames with them gets a blocked
//! sample (`None`), so that nothing is held from another frame. Numbers are written in
//! the shortest form that reads back to the same `f32`; usda has no NaN or infinity, so
//! a non-finite value is an error, as is an index out of range. Memory beyond the frames
//! is a fixed buffer: [`write_usda_to`] streams attribute after attribute.
//!
//! # What is read
//!
//! [`parse_usda`] reads the subset of the text format (the `sdf/textFileFormat.yy`
//! grammar of OpenUSD) that layers of meshes use: layer metadata, `def`/`over`/`class`
//! prims nested to [`MAX_DEPTH`], attributes with `custom`, `uniform`/`varying`/`config`,
//! list-op prefixes (`prepend`, `append`, `add`, `delete`, `reorder`), default values,
//! `.timeSamples` dictionaries (trailing commas, blocked `None` samples), `.connect` and
//! `.spline` (skipped), relationships, `variantSet`s (skipped), metadata blocks with nested
//! dictionaries, lists and tuples, strings of all quote styles, asset paths, path
//! references, comments (`#` to the end of a line outside strings) and numbers in any
//! form (`1e-05`, `-0`, `nan`, `inf`). [`UsdLayer`] reads the same, but finds each time
//! sample's array by its brackets (an array of anything but numbers, names, commas,
//! brackets and comments is read at once) and reads it when its frame is asked for: the
//! same frames, bit for bit, and the same errors, an array's when its frame is read.
//!
//! The mesh is the first `Mesh` prim in file order that is defined (`def`, under `def`
//! ancestors only) and active. For every time in the union of the sample times of
//! `points`, `faceVertexCounts` and `faceVertexIndices` (or one frame at
//! `startTimeCode` when none is sampled) each attribute resolves as USD resolves it:
//! its sample at that time, else the sample before it held (and before its first sample,
//! the first), else its default. A required attribute with no value at all is an error
//! naming it. Where USD would interpolate `points` linearly between two samples of equal
//! length, this reader holds the earlier one: liquid meshes sample every attribute at
//! every frame, so the case does not arise in them. Polygons are fan-triangulated;
//! `orientation = "leftHanded"` faces are reversed so that every frame winds
//! counter-clockwise. `primvars:normals` wins over `normals`, as in UsdGeom; normals
//! whose interpolation is not `vertex` (Blender writes `faceVarying`), indexed normals, and
//! normals or velocities whose count is not the point count are left out (`None`).
//! Unauthored stage metadata takes USD's fallbacks: `upAxis` Y, `metersPerUnit` 0.01,
//! `timeCodesPerSecond` the `framesPerSecond` or else 24, start and end time 0.
//!
//! Not composed: sublayers, references, payloads, variants and inherits are not followed,
//! and transforms (`xformOp`s of the mesh or its ancestors) are not applied: positions are
//! in the mesh's own space and [`UsdMeshSequence::transformed`] says whether some
//! transform was authored. Binary crate files (`.usdc`) are not read.
//!
//! # Boundaries
//!
//! Errors name the line. Nesting (prims, lists, tuples, dictionaries) deeper than
//! [`MAX_DEPTH`] is refused without recursion past it; unbalanced brackets, unterminated
//! strings, integers beyond 32 bits, negative indices, faces of fewer than 3 vertices and
//! counts that do not add up to the index count are errors. Arrays grow only with the text
//! that holds them, and attributes held across frames may not expand the result past
//! [`MAX_EXPANSION`] times the text's size (plus 256 MiB).
//!
//! # References
//!
//! OpenUSD's text format grammar (`pxr/usd/sdf/textFileFormat.yy`) and its output
//! (`usd-core`); the UsdGeomMesh and UsdGeomPointBased schemas (`points`, `normals`,
//! `velocities`, `orientation`, primvar interpolation); UsdGeom stage metrics (`upAxis`,
//! `metersPerUnit` and their fallbacks); `UsdStage::GetTimeCodesPerSecond` (the
//! `framesPerSecond` fallback); Blender 5.0.1's USD exporter (the fixtures in
//! `tests/fixtures/usd`).

use std::io::Write;

use glam::Vec3;

use crate::error::{Element, Error, ErrorKind, Result};

mod parse;
#[cfg(test)]
mod tests;

pub use parse::{parse_usda, UsdLayer};

/// The first bytes of a binary USD ("crate") file.
const USDC_MAGIC: &[u8] = b"PXR-USDC";

/// A USD file as USDA text: its bytes themselves (kept, not copied) when they are text. A
/// binary crate file
/// (`.usdc`, or a binary `.usd`) is an error that says how to convert it: the pure-Rust
/// `openusd` 0.6 reader (the newest release that builds on Rust 1.95) reads Blender's and
/// usd-core's files, but a single flipped byte makes it ask for hundreds of terabytes and
/// abort the process, which no input may do to stf.
pub fn usd_text(bytes: Vec<u8>) -> Result<String> {
    if bytes.starts_with(USDC_MAGIC) {
        return Err(Error::new(ErrorKind::Unsupported(
            "binary USD (usdc); convert it to text first: usdcat IN.usdc -o OUT.usda".into(),
        )));
    }
    String::from_utf8(bytes)
        .map_err(|e| Error::malformed("USDA", format!("not UTF-8 text: {}", e.utf8_error())))
}

const FMT: &str = "USDA";

/// The deepest nesting of prims or of values read.
pub const MAX_DEPTH: usize = 64;
/// How many times the text's size the frames read may take, held samples included (plus
/// a fixed 256 MiB).
pub const MAX_EXPANSION: u64 = 16;

/// Which axis points up in a file (a USD stage's `upAxis`; stf's own frames are z up).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// y up (OBJ's and glTF's axes, USD's fallback); turned z up by `(x, y, z)` →
    /// `(x, −z, y)` ([`to_z_up`]).
    Y,
    /// z up: stf's own axes.
    Z,
}

impl std::str::FromStr for UpAxis {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "y" => Ok(UpAxis::Y),
            "z" => Ok(UpAxis::Z),
            _ => Err(Error::invalid_parameter(format!(
                "up axis '{s}': expected y or z"
            ))),
        }
    }
}

/// Stage metadata and the name of the mesh prim.
#[derive(Debug, Clone, PartialEq)]
pub struct UsdStage {
    /// The stage's `upAxis`.
    pub up_axis: UpAxis,
    /// The stage's `metersPerUnit`: the length of one unit of the positions, metres.
    pub meters_per_unit: f64,
    /// Also written as `framesPerSecond`.
    pub time_codes_per_second: f64,
    /// `startTimeCode` and `endTimeCode`.
    pub start: f64,
    /// `endTimeCode` (the last frame's time code when written).
    pub end: f64,
    /// The mesh prim's name (written as the root prim and `defaultPrim`).
    pub prim_name: String,
}

/// One time sample of a mesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UsdFrame {
    /// The time code.
    pub time: f64,
    /// Vertex positions, in the stage's axes and units (z-up metres once converted by
    /// [`UsdMeshSequence::to_z_up_meters`]).
    pub positions: Vec<Vec3>,
    /// Vertex indices of each triangle, counter-clockwise (polygons fan-triangulated).
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex normals.
    pub normals: Option<Vec<Vec3>>,
    /// Per-vertex velocities, in units per second.
    pub velocities: Option<Vec<Vec3>>,
}

impl UsdStage {
    /// What stf writes: metres, `up` as `upAxis`, `fps` time codes per second, frames
    /// `start..=end`, the prim named `liquid`.
    pub fn new(up: UpAxis, fps: f64, start: f64, end: f64) -> Self {
        Self {
            up_axis: up,
            meters_per_unit: 1.0,
            time_codes_per_second: fps,
            start,
            end,
            prim_name: "liquid".into(),
        }
    }
}

impl UsdFrame {
    /// A time sample of `mesh` at `time`, with its normals (and velocities).
    pub fn of_mesh(
        mesh: &crate::mesh::TriMesh,
        normals: Vec<Vec3>,
        velocities: Option<Vec<Vec3>>,
        time: f64,
    ) -> Self {
        Self {
            time,
            positions: mesh.positions.clone(),
            triangles: mesh.triangles.clone(),
            normals: (normals.len() == mesh.positions.len()).then_some(normals),
            velocities,
        }
    }

    /// The frame of a stage with `up` and `meters_per_unit` in Z-up metres ([`to_z_up`],
    /// [`scale_to_meters`]): positions and velocities rotated and scaled, normals rotated.
    pub fn to_z_up_meters(&mut self, up: UpAxis, meters_per_unit: f64) {
        for p in self
            .positions
            .iter_mut()
            .chain(self.velocities.iter_mut().flatten())
        {
            *p = to_z_up(scale_to_meters(*p, meters_per_unit), up);
        }
        for n in self.normals.iter_mut().flatten() {
            *n = to_z_up(*n, up);
        }
    }

    /// The frame as a checked mesh (as the USD frame source reads it): non-finite
    /// coordinates and indices out of range are errors, faces that repeat an index are
    /// dropped and counted (see [`crate::mesh::TriMesh::from_raw`]).
    pub fn to_mesh(&self) -> Result<(crate::mesh::TriMesh, crate::mesh::Repairs)> {
        crate::mesh::TriMesh::from_raw_u32(self.positions.clone(), self.triangles.clone(), false)
    }
}

/// What [`parse_usda`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct UsdMeshSequence {
    /// Stage metadata (USD's fallbacks where unauthored); `prim_name` is the mesh's name.
    pub stage: UsdStage,
    /// The mesh prim's path, such as `/root/Liquid/LiquidMesh`.
    pub prim_path: String,
    /// Whether the mesh or one of its ancestors authors a transform, which is not applied.
    pub transformed: bool,
    /// One frame per time code, in increasing time.
    pub frames: Vec<UsdFrame>,
}

impl UsdMeshSequence {
    /// Converts every frame to Z-up metres ([`UsdFrame::to_z_up_meters`]); the stage then
    /// says Z and 1.
    pub fn to_z_up_meters(&mut self) {
        let (up, m) = (self.stage.up_axis, self.stage.meters_per_unit);
        for f in &mut self.frames {
            f.to_z_up_meters(up, m);
        }
        self.stage.up_axis = UpAxis::Z;
        self.stage.meters_per_unit = 1.0;
    }
}

/// A vector of a Y-up stage in Z-up axes: `(x, y, z)` → `(x, −z, y)`, a rotation, so
/// windings are kept. Z-up vectors are returned as they are.
pub fn to_z_up(v: Vec3, up: UpAxis) -> Vec3 {
    match up {
        UpAxis::Y => Vec3::new(v.x, -v.z, v.y),
        UpAxis::Z => v,
    }
}

/// A length in stage units in metres.
pub fn scale_to_meters(v: Vec3, meters_per_unit: f64) -> Vec3 {
    (v.as_dvec3() * meters_per_unit).as_vec3()
}

// ---------------------------------------------------------------------------------------
// Writer

/// An `f32` in the shortest form that reads back to it; exponent form for the very small
/// and the very large.
struct Num(f32);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a != 0.0 && !(1e-4..1e15).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && c.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn validate(frames: &[UsdFrame], meta: &UsdStage) -> Result<()> {
    let bad = |d: String| Err(Error::invalid_parameter(d));
    if !is_identifier(&meta.prim_name) {
        return bad(format!(
            "USD prim name '{}' is not an identifier (letters, digits, '_')",
            crate::error::one_line(&meta.prim_name, 60)
        ));
    }
    if !(meta.meters_per_unit.is_finite() && meta.meters_per_unit > 0.0) {
        return bad(format!("metersPerUnit {}", meta.meters_per_unit));
    }
    if !(meta.time_codes_per_second.is_finite() && meta.time_codes_per_second > 0.0) {
        return bad(format!("timeCodesPerSecond {}", meta.time_codes_per_second));
    }
    if !(meta.start.is_finite() && meta.end.is_finite() && meta.start <= meta.end) {
        return bad(format!("time range {} to {}", meta.start, meta.end));
    }
    if frames.is_empty() {
        return bad("no frames to write".into());
    }
    let mut last = f64::NEG_INFINITY;
    for (k, f) in frames.iter().enumerate() {
        let at = |e: Error| e.with_frame(k as i64);
        if !f.time.is_finite() || f.time <= last {
            return Err(at(Error::invalid_parameter(format!(
                "time code {} is not finite or not after the previous frame's",
                f.time
            ))));
        }
        last = f.time;
        let n = f.positions.len();
        if n > i32::MAX as usize || f.triangles.len() > (i32::MAX / 3) as usize {
            return Err(at(Error::invalid_parameter(
                "the frame exceeds USD's 32-bit int arrays",
            )));
        }
        for (name, v) in [("normals", &f.normals), ("velocities", &f.velocities)] {
            if let Some(v) = v {
                if v.len() != n {
                    return Err(at(Error::invalid_parameter(format!(
                        "{} {name} for {n} points",
                        v.len()
                    ))));
                }
            }
        }
        let attrs = [
            Some(&f.positions),
            f.normals.as_ref(),
            f.velocities.as_ref(),
        ];
        for v in attrs.into_iter().flatten() {
            if let Some(i) = v.iter().position(|p| !p.is_finite()) {
                return Err(at(
                    Error::new(ErrorKind::NonFinite).with_element(Element::Vertex(i))
                ));
            }
        }
        for (fi, t) in f.triangles.iter().enumerate() {
            if let Some(&i) = t.iter().find(|&&i| i as usize >= n) {
                return Err(at(Error::new(ErrorKind::IndexOutOfRange {
                    index: i as i64,
                    vertices: n,
                })
                .with_element(Element::Face(fi))));
            }
        }
    }
    Ok(())
}

fn write_vec3s(w: &mut impl Write, v: &[Vec3]) -> std::io::Result<()> {
    w.write_all(b"[")?;
    for (i, p) in v.iter().enumerate() {
        if i > 0 {
            w.write_all(b", ")?;
        }
        write!(w, "({}, {}, {})", Num(p.x), Num(p.y), Num(p.z))?;
    }
    w.write_all(b"]")
}

fn write_ints(w: &mut impl Write, v: impl Iterator<Item = u32>) -> std::io::Result<()> {
    w.write_all(b"[")?;
    for (i, x) in v.enumerate() {
        if i > 0 {
            w.write_all(b", ")?;
        }
        write!(w, "{x}")?;
    }
    w.write_all(b"]")
}

/// Writes `decl.timeSamples = { time: value, ... }` with one sample per frame.
fn write_samples<W: Write>(
    w: &mut W,
    decl: &str,
    frames: &[UsdFrame],
    mut value: impl FnMut(&mut W, &UsdFrame) -> std::io::Result<()>,
) -> std::io::Result<()> {
    writeln!(w, "    {decl}.timeSamples = {{")?;
    for f in frames {
        write!(w, "        {}: ", f.time)?;
        value(w, f)?;
        w.write_all(b",\n")?;
    }
    w.write_all(b"    }\n")
}

fn write_body<W: Write>(w: &mut W, frames: &[UsdFrame], meta: &UsdStage) -> std::io::Result<()> {
    let up = match meta.up_axis {
        UpAxis::Y => "Y",
        UpAxis::Z => "Z",
    };
    let name = &meta.prim_name;
    write!(
        w,
        "#usda 1.0\n(\n    defaultPrim = \"{name}\"\n    endTimeCode = {}\n    framesPerSecond = {}\n    metersPerUnit = {}\n    startTimeCode = {}\n    timeCodesPerSecond = {}\n    upAxis = \"{up}\"\n)\n\ndef Mesh \"{name}\"\n{{\n",
        meta.end,
        meta.time_codes_per_second,
        meta.meters_per_unit,
        meta.start,
        meta.time_codes_per_second,
    )?;
    write_samples(w, "float3[] extent", frames, |w, f| {
        let b = crate::mesh::Aabb::from_points(&f.positions);
        let (lo, hi) = if b.is_empty() {
            (Vec3::ZERO, Vec3::ZERO)
        } else {
            (b.min, b.max)
        };
        write_vec3s(w, &[lo, hi])
    })?;
    write_samples(w, "int[] faceVertexCounts", frames, |w, f| {
        write_ints(w, f.triangles.iter().map(|_| 3))
    })?;
    write_samples(w, "int[] faceVertexIndices", frames, |w, f| {
        write_ints(w, f.triangles.iter().flatten().copied())
    })?;
    let optional = |w: &mut W, v: Option<&Vec<Vec3>>| match v {
        Some(v) => write_vec3s(w, v),
        None => w.write_all(b"None"),
    };
    if frames.iter().any(|f| f.normals.is_some()) {
        w.write_all(b"    normal3f[] normals (\n        interpolation = \"vertex\"\n    )\n")?;
        write_samples(w, "normal3f[] normals", frames, |w, f| {
            optional(w, f.normals.as_ref())
        })?;
    }
    w.write_all(b"    uniform token orientation = \"rightHanded\"\n")?;
    write_samples(w, "point3f[] points", frames, |w, f| {
        write_vec3s(w, &f.positions)
    })?;
    w.write_all(b"    uniform token subdivisionScheme = \"none\"\n")?;
    if frames.iter().any(|f| f.velocities.is_some()) {
        write_samples(w, "vector3f[] velocities", frames, |w, f| {
            optional(w, f.velocities.as_ref())
        })?;
    }
    w.write_all(b"}\n")
}

/// Writes the frames as one time-sampled mesh prim to `out`, attribute after attribute
/// through a fixed buffer. Everything is checked before the first byte is written.
pub fn write_usda_to(out: impl Write, frames: &[UsdFrame], meta: &UsdStage) -> Result<()> {
    validate(frames, meta)?;
    let mut w = std::io::BufWriter::with_capacity(1 << 16, out);
    write_body(&mut w, frames, meta)
        .and_then(|_| w.flush())
        .map_err(|e| Error::new(ErrorKind::Io(e)))
}

/// The frames as the text of a `.usda` layer (see [`write_usda_to`]).
pub fn write_usda(frames: &[UsdFrame], meta: &UsdStage) -> Result<String> {
    let mut out = Vec::new();
    write_usda_to(&mut out, frames, meta)?;
    String::from_utf8(out).map_err(|_| Error::invalid_parameter("USD text is not UTF-8"))
}

// ---------------------------------------------------------------------------------------
// Lexer

#[derive(Debug, Clone, Copy, PartialEq)]
enum Tok<'a> {
    /// One of `( ) [ ] { } , = : ;`.
    Punct(u8),
    /// A keyword, type or (namespaced, dotted) name: `def`, `point3f`, `points.timeSamples`.
    Ident(&'a str),
    Number(&'a str),
    /// A string's contents between its quotes, escapes unprocessed.
    Str(&'a str),
    /// `@asset@` or `@@@asset@@@`.
    Asset,
    /// `</path>`.
    Path,
    Eof,
}

impl Tok<'_> {
    fn describe(&self) -> String {
        match self {
            Tok::Punct(c) => format!("'{}'", *c as char),
            Tok::Ident(s) => format!("'{}'", crate::error::one_line(s, 40)),
            Tok::Number(s) => format!("number {}", crate::error::one_line(s, 40)),
            Tok::Str(_) => "a string".into(),
            Tok::Asset => "an asset path".into(),
            Tok::Path => "a path".into(),
            Tok::Eof => "the end of the file".into(),
        }
    }
}

struct Lexer<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
    peeked: Option<(Tok<'a>, usize)>,
}

fn err_at(line: usize, detail: impl Into<String>) -> Error {
    Error::malformed(FMT, detail).with_element(Element::Line(line))
}

fn is_ident_start(b: u8) -> bool {
    b.is_ascii_alphabetic() || b == b'_' || b >= 0x80
}

fn is_ident_char(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_' || b >= 0x80
}

impl<'a> Lexer<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            text,
            pos: 0,
            line: 1,
            peeked: None,
        }
    }

    fn byte(&self, k: usize) -> Option<u8> {
        self.text.as_bytes().get(self.pos + k).copied()
    }

    /// Skips blanks, line ends and comments.
    fn skip_space(&mut self) {
        while let Some(b) = self.byte(0) {
            match b {
                b'\n' => {
                    self.line += 1;
                    self.pos += 1;
                }
                b' ' | b'\t' | b'\r' => self.pos += 1,
                b'#' => {
                    let rest = &self.text.as_bytes()[self.pos..];
                    self.pos += rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
                }
                _ => break,
            }
        }
    }

    fn slice(&self, a: usize, b: usize) -> &'a str {
        self.text.get(a..b).unwrap_or("")
    }

    fn peek(&mut self) -> Result<(Tok<'a>, usize)> {
        if let Some(t) = self.peeked {
            return Ok(t);
        }
        let t = self.lex()?;
        self.peeked = Some(t);
        Ok(t)
    }

    fn next(&mut self) -> Result<(Tok<'a>, usize)> {
        match self.peeked.take() {
            Some(t) => Ok(t),
            None => self.lex(),
        }
    }

    fn lex(&mut self) -> Result<(Tok<'a>, usize)> {
        self.skip_space();
        let line = self.line;
        let Some(b) = self.byte(0) else {
            return Ok((Tok::Eof, line));
        };
        let start = self.pos;
        let tok = match b {
            b'(' | b')' | b'[' | b']' | b'{' | b'}' | b',' | b'=' | b':' | b';' => {
                self.pos += 1;
                Tok::Punct(b)
            }
            b'"' | b'\'' => self.string(b, line)?,
            b'@' => {
                let triple = self.text.as_bytes()[start..].starts_with(b"@@@");
                let (open, close): (usize, &[u8]) = if triple { (3, b"@@@") } else { (1, b"@") };
                let rest = &self.text.as_bytes()[start + open..];
                let end = rest
                    .windows(close.len())
                    .position(|w| w == close)
                    .filter(|&k| !rest[..k].contains(&b'\n'))
                    .ok_or_else(|| err_at(line, "unterminated asset path"))?;
                self.pos = start + open + end + close.len();
                Tok::Asset
            }
            b'<' => {
                let rest = &self.text.as_bytes()[start..];
                let end = rest
                    .iter()
                    .position(|&c| c == b'>' || c == b'\n')
                    .filter(|&k| rest[k] == b'>')
                    .ok_or_else(|| err_at(line, "unterminated path reference"))?;
                self.pos = start + end + 1;
                Tok::Path
            }
            b'0'..=b'9' | b'-' | b'+' | b'.' => {
                self.pos += 1;
                while self.byte(0).is_some_and(|c| {
                    c.is_ascii_alphanumeric() || matches!(c, b'.' | b'+' | b'-' | b'_')
                }) {
                    self.pos += 1;
                }
                Tok::Number(self.slice(start, self.pos))
            }
            c if is_ident_start(c) => {
                self.pos += 1;
                loop {
                    while self.byte(0).is_some_and(is_ident_char) {
                        self.pos += 1;
                    }
                    // Namespaces and property suffixes: `primvars:normals`, `x.timeSamples`.
                    if matches!(self.byte(0), Some(b':' | b'.'))
                        && self.byte(1).is_some_and(is_ident_start)
                    {
                        self.pos += 1;
                        continue;
                    }
                    break;
                }
                Tok::Ident(self.slice(start, self.pos))
            }
            c => {
                return Err(err_at(
                    line,
                    format!(
                        "unexpected character {:?}",
                        crate::error::one_line(&(c as char).to_string(), 4)
                    ),
                ))
            }
        };
        Ok((tok, line))
    }

    /// A string in single, double or triple quotes; the opening quote is at `pos`.
    fn string(&mut self, q: u8, line: usize) -> Result<Tok<'a>> {
        let b = self.text.as_bytes();
        let triple = b[self.pos..].starts_with(&[q, q, q]);
        let open = if triple { 3 } else { 1 };
        let mut i = self.pos + open;
        let content_start = i;
        loop {
            let Some(&c) = b.get(i) else {
                return Err(err_at(line, "unterminated string"));
            };
            match c {
                b'\\' => {
                    if b.get(i + 1) == Some(&b'\n') {
                        self.line += 1;
                    }
                    i += 2;
                }
                b'\n' if !triple => return Err(err_at(line, "unterminated string")),
                b'\n' => {
                    self.line += 1;
                    i += 1;
                }
                c if c == q && (!triple || b[i..].starts_with(&[q, q, q])) => {
                    self.pos = i + open;
                    return Ok(Tok::Str(self.slice(content_start, i)));
                }
                _ => i += 1,
            }
        }
    }
}

/// A string's value with the common escapes undone.
fn unescape(s: &str) -> String {
    if !s.contains('\\') {
        return s.to_string();
    }
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars();
    while let Some(c) = it.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match it.next() {
            Some('n') => out.push('\n'),
            Some('t') => out.push('\t'),
            Some(o) => out.push(o),
            None => {}
        }
    }
    out
}
