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
//! form (`1e-05`, `-0`, `nan`, `inf`).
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

const FMT: &str = "USDA";

/// The deepest nesting of prims or of values read.
pub const MAX_DEPTH: usize = 64;
/// How many times the text's size the frames read may take, held samples included (plus
/// a fixed 256 MiB).
pub const MAX_EXPANSION: u64 = 16;

/// The stage's up axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxis {
    Y,
    Z,
}

/// Stage metadata and the name of the mesh prim.
#[derive(Debug, Clone, PartialEq)]
pub struct UsdStage {
    pub up_axis: UpAxis,
    pub meters_per_unit: f64,
    /// Also written as `framesPerSecond`.
    pub time_codes_per_second: f64,
    /// `startTimeCode` and `endTimeCode`.
    pub start: f64,
    pub end: f64,
    /// The mesh prim's name (written as the root prim and `defaultPrim`).
    pub prim_name: String,
}

/// One time sample of a mesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UsdFrame {
    /// The time code.
    pub time: f64,
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex normals.
    pub normals: Option<Vec<Vec3>>,
    /// Per-vertex velocities, in units per second.
    pub velocities: Option<Vec<Vec3>>,
}

impl UsdFrame {
    /// The triangles as [`crate::mesh::TriMesh::from_raw`] takes them.
    pub fn raw_faces(&self) -> Vec<[i64; 3]> {
        self.triangles
            .iter()
            .map(|t| [t[0] as i64, t[1] as i64, t[2] as i64])
            .collect()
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
    /// Converts every frame to Z-up metres ([`to_z_up`], [`scale_to_meters`]): positions
    /// and velocities are rotated and scaled, normals rotated; the stage then says Z and 1.
    pub fn to_z_up_meters(&mut self) {
        let (up, m) = (self.stage.up_axis, self.stage.meters_per_unit);
        for f in &mut self.frames {
            for p in f
                .positions
                .iter_mut()
                .chain(f.velocities.iter_mut().flatten())
            {
                *p = to_z_up(scale_to_meters(*p, m), up);
            }
            for n in f.normals.iter_mut().flatten() {
                *n = to_z_up(*n, up);
            }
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
        let at = |e: Error| e.with_frame(k);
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

// ---------------------------------------------------------------------------------------
// Parser

/// One attribute's opinions: its default and its time samples (`None`: blocked).
#[derive(Debug, Default)]
struct Attr<T> {
    default: Option<Option<T>>,
    samples: Vec<(f64, Option<T>)>,
    line: usize,
}

/// What one declaration of an attribute says.
enum Opinion<T> {
    Default(Option<T>),
    Samples(Vec<(f64, Option<T>)>),
}

impl<T> Attr<T> {
    fn add(&mut self, o: Opinion<T>, line: usize) {
        match o {
            Opinion::Default(v) => self.default = Some(v),
            Opinion::Samples(s) => self.samples.extend(s),
        }
        self.line = line;
    }

    fn authored(&self) -> bool {
        self.default.is_some() || !self.samples.is_empty()
    }

    /// Sorts the samples by time, the last of equal times winning.
    fn finish(&mut self) {
        self.samples.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut out: Vec<(f64, Option<T>)> = Vec::with_capacity(self.samples.len());
        for s in self.samples.drain(..) {
            match out.last_mut() {
                Some(last) if last.0 == s.0 => *last = s,
                _ => out.push(s),
            }
        }
        self.samples = out;
    }

    /// Where the value at `t` comes from: a sample index, or `None` for the default.
    fn source(&self, t: f64) -> Option<usize> {
        if self.samples.is_empty() {
            return None;
        }
        let k = self.samples.partition_point(|s| s.0 <= t);
        Some(k.saturating_sub(1))
    }

    fn value(&self, src: Option<usize>) -> Option<&T> {
        match src {
            Some(k) => self.samples.get(k).and_then(|s| s.1.as_ref()),
            None => self.default.as_ref().and_then(|d| d.as_ref()),
        }
    }
}

/// The attributes of the mesh prim being read.
#[derive(Debug, Default)]
struct MeshPrim {
    path: String,
    line: usize,
    points: Attr<Vec<Vec3>>,
    counts: Attr<Vec<i32>>,
    indices: Attr<Vec<i32>>,
    normals: Attr<Vec<Vec3>>,
    normals_interp: Option<String>,
    primvar_normals: Attr<Vec<Vec3>>,
    primvar_normals_interp: Option<String>,
    primvar_normals_indexed: bool,
    velocities: Attr<Vec<Vec3>>,
    left_handed: bool,
    transformed: bool,
    has_arcs: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Specifier {
    Def,
    Over,
    Class,
}

#[derive(Debug, Default)]
struct LayerMeta {
    up_axis: Option<UpAxis>,
    meters_per_unit: Option<f64>,
    tcps: Option<f64>,
    fps: Option<f64>,
    start: Option<f64>,
    end: Option<f64>,
}

/// Which mesh attribute a property is, and how its values are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Points,
    Counts,
    Indices,
    Normals,
    PrimvarNormals,
    Velocities,
}

struct Parser<'a> {
    lx: Lexer<'a>,
    mesh: Option<MeshPrim>,
    /// Whether the prim whose body is being read is the mesh.
    in_mesh: bool,
}

fn is_vec3_type(ty: &str) -> bool {
    matches!(
        ty,
        "point3f"
            | "point3d"
            | "point3h"
            | "normal3f"
            | "normal3d"
            | "normal3h"
            | "vector3f"
            | "vector3d"
            | "vector3h"
            | "float3"
            | "double3"
            | "half3"
    )
}

fn parse_f64(tok: Tok, line: usize) -> Result<f64> {
    let s = match tok {
        Tok::Number(s) | Tok::Ident(s) => s,
        other => {
            return Err(err_at(
                line,
                format!("expected a number, found {}", other.describe()),
            ))
        }
    };
    s.parse::<f64>().map_err(|_| {
        err_at(
            line,
            format!("'{}' is not a number", crate::error::one_line(s, 40)),
        )
    })
}

fn parse_f32(tok: Tok, line: usize) -> Result<f32> {
    let s = match tok {
        Tok::Number(s) | Tok::Ident(s) => s,
        other => {
            return Err(err_at(
                line,
                format!("expected a number, found {}", other.describe()),
            ))
        }
    };
    s.parse::<f32>().map_err(|_| {
        err_at(
            line,
            format!("'{}' is not a number", crate::error::one_line(s, 40)),
        )
    })
}

fn parse_i32(tok: Tok, line: usize) -> Result<i32> {
    let Tok::Number(s) = tok else {
        return Err(err_at(
            line,
            format!("expected an integer, found {}", tok.describe()),
        ));
    };
    let v: i64 = s.parse().map_err(|_| {
        err_at(
            line,
            format!("'{}' is not an integer", crate::error::one_line(s, 40)),
        )
    })?;
    i32::try_from(v).map_err(|_| err_at(line, format!("integer {v} is beyond 32 bits")))
}

impl<'a> Parser<'a> {
    fn expect(&mut self, c: u8) -> Result<usize> {
        let (t, line) = self.lx.next()?;
        if t != Tok::Punct(c) {
            return Err(err_at(
                line,
                format!("expected '{}', found {}", c as char, t.describe()),
            ));
        }
        Ok(line)
    }

    /// Skips one value of any shape without recursion; returns how many tokens it held.
    fn skip_value(&mut self) -> Result<usize> {
        let mut stack: Vec<u8> = Vec::new();
        let mut n = 0usize;
        loop {
            let (t, line) = self.lx.next()?;
            n += 1;
            match t {
                Tok::Punct(c @ (b'(' | b'[' | b'{')) => {
                    if stack.len() >= MAX_DEPTH {
                        return Err(err_at(
                            line,
                            format!("values nested deeper than {MAX_DEPTH}"),
                        ));
                    }
                    stack.push(match c {
                        b'(' => b')',
                        b'[' => b']',
                        _ => b'}',
                    });
                }
                Tok::Punct(c @ (b')' | b']' | b'}')) => {
                    let open = stack.pop();
                    if open != Some(c) {
                        return Err(err_at(line, format!("unbalanced '{}'", c as char)));
                    }
                }
                Tok::Eof => {
                    return Err(err_at(
                        line,
                        "the file ends inside a value (unbalanced brackets)",
                    ))
                }
                Tok::Punct(c) if stack.is_empty() => {
                    return Err(err_at(
                        line,
                        format!("expected a value, found '{}'", c as char),
                    ))
                }
                // A reference's asset path may be followed by its prim path.
                Tok::Asset if stack.is_empty() && self.lx.peek()?.0 == Tok::Path => {
                    self.lx.next()?;
                }
                _ => {}
            }
            if stack.is_empty() {
                return Ok(n);
            }
        }
    }

    /// Reads a metadata block after its `(`, through its `)`; `keep` is called with each
    /// top-level entry's key and first value token and returns whether it consumed the
    /// value (otherwise the value is skipped).
    fn metadata(
        &mut self,
        mut keep: impl FnMut(&str, Tok<'a>, usize) -> Result<bool>,
    ) -> Result<()> {
        loop {
            let (t, line) = self.lx.next()?;
            match t {
                Tok::Punct(b')') => return Ok(()),
                Tok::Punct(b';') | Tok::Str(_) => {}
                Tok::Ident(mut key) => {
                    if matches!(key, "prepend" | "append" | "add" | "delete" | "reorder") {
                        match self.lx.next()? {
                            (Tok::Ident(k), _) => key = k,
                            (o, l) => {
                                return Err(err_at(
                                    l,
                                    format!("expected a metadata name, found {}", o.describe()),
                                ))
                            }
                        }
                    }
                    self.expect(b'=')?;
                    let (v, vline) = self.lx.peek()?;
                    let scalar = matches!(v, Tok::Number(_) | Tok::Str(_) | Tok::Ident(_));
                    if scalar && keep(key, v, vline)? {
                        self.lx.next()?;
                    } else {
                        self.skip_value()?;
                    }
                }
                Tok::Eof => return Err(err_at(line, "the file ends inside a metadata block")),
                o => {
                    return Err(err_at(
                        line,
                        format!("expected metadata, found {}", o.describe()),
                    ))
                }
            }
        }
    }

    fn layer_metadata(&mut self, m: &mut LayerMeta) -> Result<()> {
        self.expect(b'(')?;
        self.metadata(|key, v, line| {
            let num = || parse_f64(v, line);
            match key {
                "upAxis" => {
                    m.up_axis = Some(match v {
                        Tok::Str("Y") => UpAxis::Y,
                        Tok::Str("Z") => UpAxis::Z,
                        _ => return Err(err_at(line, "upAxis must be \"Y\" or \"Z\"")),
                    })
                }
                "metersPerUnit" => m.meters_per_unit = Some(num()?),
                "timeCodesPerSecond" => m.tcps = Some(num()?),
                "framesPerSecond" => m.fps = Some(num()?),
                "startTimeCode" => m.start = Some(num()?),
                "endTimeCode" => m.end = Some(num()?),
                _ => return Ok(false),
            }
            Ok(true)
        })
    }

    /// Reads a prim after its specifier. Returns whether it holds the mesh.
    fn prim(&mut self, spec: Specifier, depth: usize, visible: bool, parent: &str) -> Result<bool> {
        let (mut t, mut line) = self.lx.next()?;
        if depth > MAX_DEPTH {
            return Err(err_at(
                line,
                format!("prims nested deeper than {MAX_DEPTH}"),
            ));
        }
        let mut type_name = "";
        if let Tok::Ident(ty) = t {
            type_name = ty;
            (t, line) = self.lx.next()?;
        }
        let Tok::Str(name) = t else {
            return Err(err_at(
                line,
                format!("expected a prim name, found {}", t.describe()),
            ));
        };
        let path = format!("{parent}/{}", unescape(name));
        let mut active = true;
        let mut arcs = false;
        if self.lx.peek()?.0 == Tok::Punct(b'(') {
            self.lx.next()?;
            self.metadata(|key, v, _| {
                match key {
                    "active" => active = !matches!(v, Tok::Ident("false") | Tok::Number("0")),
                    "references" | "payload" | "inherits" | "specializes" => arcs = true,
                    _ => {}
                }
                Ok(false)
            })?;
        }
        let visible = visible && active && spec == Specifier::Def;
        let is_mesh = visible && type_name == "Mesh" && self.mesh.is_none();
        if is_mesh {
            self.mesh = Some(MeshPrim {
                path: path.clone(),
                line,
                has_arcs: arcs,
                ..Default::default()
            });
        }
        self.expect(b'{')?;
        let mut holds_mesh = is_mesh;
        let mut transformed = false;
        loop {
            let (t, line) = self.lx.next()?;
            match t {
                Tok::Punct(b'}') => break,
                Tok::Punct(b';') => {}
                Tok::Eof => {
                    return Err(err_at(line, "the file ends inside a prim (unbalanced '{')"))
                }
                Tok::Ident("def" | "over" | "class") => {
                    let s = match t {
                        Tok::Ident("def") => Specifier::Def,
                        Tok::Ident("over") => Specifier::Over,
                        _ => Specifier::Class,
                    };
                    self.in_mesh = false;
                    holds_mesh |= self.prim(s, depth + 1, visible, &path)?;
                }
                Tok::Ident("variantSet") => {
                    self.lx.next()?;
                    self.expect(b'=')?;
                    self.skip_value()?;
                }
                Tok::Ident(first) => {
                    self.in_mesh = is_mesh;
                    transformed |= self.property(first, line)?;
                }
                o => {
                    return Err(err_at(
                        line,
                        format!("expected a property or a prim, found {}", o.describe()),
                    ))
                }
            }
        }
        self.in_mesh = false;
        if holds_mesh && transformed {
            if let Some(m) = &mut self.mesh {
                m.transformed = true;
            }
        }
        Ok(holds_mesh)
    }

    /// Reads a property from its first word. Returns whether it is a non-empty
    /// `xformOpOrder`.
    fn property(&mut self, first: &'a str, line: usize) -> Result<bool> {
        let mut word = first;
        let next_word = |p: &mut Self| -> Result<&'a str> {
            match p.lx.next()? {
                (Tok::Ident(s), _) => Ok(s),
                (o, l) => Err(err_at(
                    l,
                    format!("expected a property, found {}", o.describe()),
                )),
            }
        };
        if word == "reorder" {
            next_word(self)?;
            self.expect(b'=')?;
            self.skip_value()?;
            return Ok(false);
        }
        if matches!(word, "prepend" | "append" | "add" | "delete") {
            word = next_word(self)?;
        }
        if word == "custom" {
            word = next_word(self)?;
        }
        if matches!(word, "uniform" | "varying" | "config") {
            word = next_word(self)?;
        }
        let ty = word;
        let mut array = false;
        if ty != "rel" && self.lx.peek()?.0 == Tok::Punct(b'[') {
            self.lx.next()?;
            self.expect(b']')?;
            array = true;
        }
        let name = next_word(self)?;
        let (base, samples) = match name.strip_suffix(".timeSamples") {
            Some(b) => (b, true),
            None => (name, false),
        };
        let plain = !name.contains('.') || samples;
        let slot = match (self.in_mesh && plain && ty != "rel", base) {
            (true, "points") => Some(Slot::Points),
            (true, "faceVertexCounts") => Some(Slot::Counts),
            (true, "faceVertexIndices") => Some(Slot::Indices),
            (true, "normals") => Some(Slot::Normals),
            (true, "primvars:normals") => Some(Slot::PrimvarNormals),
            (true, "velocities") => Some(Slot::Velocities),
            _ => None,
        };
        if let Some(slot) = slot {
            let ok = match slot {
                Slot::Counts | Slot::Indices => ty == "int",
                _ => is_vec3_type(ty),
            };
            if !(ok && array) {
                return Err(err_at(line, format!("attribute '{base}' has type '{ty}'")));
            }
        }
        let mut transformed = false;
        if self.lx.peek()?.0 == Tok::Punct(b'=') {
            self.lx.next()?;
            match slot {
                Some(s) => self.mesh_attribute(s, samples, line)?,
                None if self.in_mesh && plain && base == "orientation" && ty == "token" => {
                    let (v, vline) = self.lx.next()?;
                    let Tok::Str(o) = v else {
                        return Err(err_at(vline, "orientation must be a string"));
                    };
                    if let Some(m) = &mut self.mesh {
                        m.left_handed = o == "leftHanded";
                    }
                }
                None => {
                    if self.in_mesh && plain && base == "primvars:normals:indices" {
                        if let Some(m) = &mut self.mesh {
                            m.primvar_normals_indexed = true;
                        }
                    }
                    let n = self.skip_value()?;
                    transformed = base == "xformOpOrder" && n > 2;
                }
            }
        }
        if self.lx.peek()?.0 == Tok::Punct(b'(') {
            self.lx.next()?;
            let mut interp = None;
            self.metadata(|key, v, _| {
                if key == "interpolation" {
                    if let Tok::Str(s) = v {
                        interp = Some(unescape(s));
                    }
                }
                Ok(false)
            })?;
            if let (Some(m), Some(i)) = (self.mesh.as_mut().filter(|_| self.in_mesh), interp) {
                match slot {
                    Some(Slot::Normals) => m.normals_interp = Some(i),
                    Some(Slot::PrimvarNormals) => m.primvar_normals_interp = Some(i),
                    _ => {}
                }
            }
        }
        Ok(transformed)
    }

    /// Reads the value after `=` of a mesh attribute into the mesh.
    fn mesh_attribute(&mut self, s: Slot, samples: bool, line: usize) -> Result<()> {
        let ints = |p: &mut Self| p.opinion(samples, Self::int_array);
        let vecs = |p: &mut Self| p.opinion(samples, Self::vec3_array);
        match s {
            Slot::Counts => {
                let o = ints(self)?;
                self.with_mesh(|m| m.counts.add(o, line));
            }
            Slot::Indices => {
                let o = ints(self)?;
                self.with_mesh(|m| m.indices.add(o, line));
            }
            Slot::Points => {
                let o = vecs(self)?;
                self.with_mesh(|m| m.points.add(o, line));
            }
            Slot::Normals => {
                let o = vecs(self)?;
                self.with_mesh(|m| m.normals.add(o, line));
            }
            Slot::PrimvarNormals => {
                let o = vecs(self)?;
                self.with_mesh(|m| m.primvar_normals.add(o, line));
            }
            Slot::Velocities => {
                let o = vecs(self)?;
                self.with_mesh(|m| m.velocities.add(o, line));
            }
        }
        Ok(())
    }

    fn with_mesh(&mut self, f: impl FnOnce(&mut MeshPrim)) {
        if let Some(m) = &mut self.mesh {
            f(m);
        }
    }

    /// A default value (`samples` false) or a `.timeSamples` dictionary of values read by
    /// `item`; `None` is a blocked value.
    fn opinion<T>(
        &mut self,
        samples: bool,
        item: fn(&mut Self) -> Result<T>,
    ) -> Result<Opinion<T>> {
        let value = |p: &mut Self| -> Result<Option<T>> {
            if p.lx.peek()?.0 == Tok::Ident("None") {
                p.lx.next()?;
                return Ok(None);
            }
            item(p).map(Some)
        };
        if !samples {
            return Ok(Opinion::Default(value(self)?));
        }
        self.expect(b'{')?;
        let mut out = Vec::new();
        loop {
            let (t, tline) = self.lx.next()?;
            if t == Tok::Punct(b'}') {
                break;
            }
            let time = parse_f64(t, tline)?;
            if !time.is_finite() {
                return Err(err_at(tline, format!("time code {time}")));
            }
            self.expect(b':')?;
            out.push((time, value(self)?));
            match self.lx.next()? {
                (Tok::Punct(b','), _) => {}
                (Tok::Punct(b'}'), _) => break,
                (o, l) => {
                    return Err(err_at(
                        l,
                        format!("expected ',' or '}}', found {}", o.describe()),
                    ))
                }
            }
        }
        Ok(Opinion::Samples(out))
    }

    fn int_array(&mut self) -> Result<Vec<i32>> {
        self.expect(b'[')?;
        let mut out = Vec::new();
        loop {
            let (t, line) = self.lx.next()?;
            if t == Tok::Punct(b']') {
                return Ok(out);
            }
            out.push(parse_i32(t, line)?);
            match self.lx.next()? {
                (Tok::Punct(b','), _) => {}
                (Tok::Punct(b']'), _) => return Ok(out),
                (o, l) => {
                    return Err(err_at(
                        l,
                        format!("expected ',' or ']', found {}", o.describe()),
                    ))
                }
            }
        }
    }

    fn vec3_array(&mut self) -> Result<Vec<Vec3>> {
        self.expect(b'[')?;
        let mut out = Vec::new();
        loop {
            let (t, line) = self.lx.next()?;
            match t {
                Tok::Punct(b']') => return Ok(out),
                Tok::Punct(b'(') => {}
                o => {
                    return Err(err_at(
                        line,
                        format!("expected '(', found {}", o.describe()),
                    ))
                }
            }
            let mut c = [0f32; 3];
            for (k, x) in c.iter_mut().enumerate() {
                let (t, line) = self.lx.next()?;
                *x = parse_f32(t, line)?;
                self.expect(if k < 2 { b',' } else { b')' })?;
            }
            out.push(Vec3::from_array(c));
            match self.lx.next()? {
                (Tok::Punct(b','), _) => {}
                (Tok::Punct(b']'), _) => return Ok(out),
                (o, l) => {
                    return Err(err_at(
                        l,
                        format!("expected ',' or ']', found {}", o.describe()),
                    ))
                }
            }
        }
    }
}

/// Parses a `.usda` layer: its stage metadata and the time samples of its first mesh.
pub fn parse_usda(text: &str) -> Result<UsdMeshSequence> {
    let budget = (text.len() as u64)
        .saturating_mul(MAX_EXPANSION)
        .saturating_add(256 << 20);
    parse_bounded(text, budget)
}

fn parse_bounded(text: &str, budget: u64) -> Result<UsdMeshSequence> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    if !text.starts_with("#usda ") {
        return Err(err_at(1, "missing the '#usda 1.0' header"));
    }
    let mut p = Parser {
        lx: Lexer::new(text),
        mesh: None,
        in_mesh: false,
    };
    let mut meta = LayerMeta::default();
    if p.lx.peek()?.0 == Tok::Punct(b'(') {
        p.layer_metadata(&mut meta)?;
    }
    loop {
        let spec = match p.lx.next()? {
            (Tok::Eof, _) => break,
            (Tok::Ident("def"), _) => Specifier::Def,
            (Tok::Ident("over"), _) => Specifier::Over,
            (Tok::Ident("class"), _) => Specifier::Class,
            (o, line) => {
                return Err(err_at(
                    line,
                    format!("expected a prim, found {}", o.describe()),
                ))
            }
        };
        p.prim(spec, 1, true, "")?;
    }
    let Some(mesh) = p.mesh else {
        return Err(Error::malformed(
            FMT,
            "no defined, active Mesh prim (sublayers, references and payloads are not followed)",
        ));
    };
    let positive = |v: Option<f64>, name: &str, fallback: f64| match v {
        None => Ok(fallback),
        Some(x) if x.is_finite() && x > 0.0 => Ok(x),
        Some(x) => Err(Error::malformed(FMT, format!("{name} {x} is not positive"))),
    };
    let fps = positive(meta.fps, "framesPerSecond", 24.0)?;
    let start = meta.start.unwrap_or(0.0);
    let stage = UsdStage {
        up_axis: meta.up_axis.unwrap_or(UpAxis::Y),
        meters_per_unit: positive(meta.meters_per_unit, "metersPerUnit", 0.01)?,
        time_codes_per_second: positive(meta.tcps, "timeCodesPerSecond", fps)?,
        start,
        end: meta.end.unwrap_or(0.0),
        prim_name: mesh.path.rsplit('/').next().unwrap_or("").to_string(),
    };
    let prim_path = mesh.path.clone();
    let transformed = mesh.transformed;
    let frames = build_frames(mesh, start, budget)?;
    Ok(UsdMeshSequence {
        stage,
        prim_path,
        transformed,
        frames,
    })
}

/// The value of `a` at each of `times`, moved out of `a` at its last use and cloned
/// before (only held samples are cloned).
fn resolve_all<T: Clone>(a: &mut Attr<T>, times: &[f64]) -> Vec<Option<T>> {
    let n = a.samples.len();
    let srcs: Vec<Option<usize>> = times.iter().map(|&t| a.source(t)).collect();
    let slot = |s: Option<usize>| s.unwrap_or(n);
    let mut uses = vec![0usize; n + 1];
    for &s in &srcs {
        if let Some(u) = uses.get_mut(slot(s)) {
            *u += 1;
        }
    }
    srcs.iter()
        .map(|&s| {
            let left = uses.get_mut(slot(s))?;
            *left -= 1;
            let cell = match s {
                Some(k) => &mut a.samples.get_mut(k)?.1,
                None => a.default.as_mut()?,
            };
            if *left == 0 {
                cell.take()
            } else {
                cell.clone()
            }
        })
        .collect()
}

/// Fan-triangulates the faces of one time, reversing left-handed windings.
fn triangulate(
    counts: &[i32],
    indices: &[i32],
    left_handed: bool,
    at: (f64, usize, usize),
) -> Result<Vec<[u32; 3]>> {
    let (time, counts_line, indices_line) = at;
    let total: i64 = counts.iter().map(|&c| c as i64).sum();
    if let Some((f, c)) = counts.iter().enumerate().find(|(_, &c)| c < 3) {
        return Err(err_at(
            counts_line,
            format!("face {f} has {c} vertices at time {time} (a face needs 3)"),
        ));
    }
    if total != indices.len() as i64 {
        return Err(err_at(
            indices_line,
            format!(
                "faceVertexCounts add up to {total} but faceVertexIndices has {} at time {time}",
                indices.len()
            ),
        ));
    }
    if let Some(i) = indices.iter().find(|&&i| i < 0) {
        return Err(err_at(
            indices_line,
            format!("negative vertex index {i} at time {time}"),
        ));
    }
    let mut out = Vec::with_capacity(indices.len().saturating_sub(2 * counts.len()));
    let mut rest = indices;
    for &c in counts {
        // The counts add up to the indices, so every face is there.
        let Some((face, tail)) = rest.split_at_checked(c as usize) else {
            break;
        };
        rest = tail;
        let v = |k: usize| face.get(k).map_or(0, |&i| i as u32);
        for k in 1..face.len().saturating_sub(1) {
            out.push(if left_handed {
                [v(0), v(k + 1), v(k)]
            } else {
                [v(0), v(k), v(k + 1)]
            });
        }
    }
    Ok(out)
}

fn build_frames(mut m: MeshPrim, start: f64, budget: u64) -> Result<Vec<UsdFrame>> {
    let arcs = if m.has_arcs {
        " (its references and payloads are not followed)"
    } else {
        ""
    };
    for (name, authored) in [
        ("points", m.points.authored()),
        ("faceVertexCounts", m.counts.authored()),
        ("faceVertexIndices", m.indices.authored()),
    ] {
        if !authored {
            return Err(err_at(
                m.line,
                format!("the mesh {} has no '{name}' attribute{arcs}", m.path),
            ));
        }
    }
    m.points.finish();
    m.counts.finish();
    m.indices.finish();
    m.normals.finish();
    m.primvar_normals.finish();
    m.velocities.finish();
    let mut times: Vec<f64> = (m.points.samples.iter().map(|x| x.0))
        .chain(m.counts.samples.iter().map(|x| x.0))
        .chain(m.indices.samples.iter().map(|x| x.0))
        .collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    if times.is_empty() {
        times.push(start);
    }
    // Normals: primvars:normals wins; only per-vertex, unindexed ones are read.
    let per_vertex = |i: &Option<String>| i.as_deref().is_none_or(|i| i == "vertex");
    let mut normals = if m.primvar_normals.authored() {
        let ok = per_vertex(&m.primvar_normals_interp) && !m.primvar_normals_indexed;
        ok.then_some(std::mem::take(&mut m.primvar_normals))
    } else {
        per_vertex(&m.normals_interp).then_some(std::mem::take(&mut m.normals))
    };
    // What the frames will take, held samples included, before any is built.
    let mut bytes = 0u64;
    for &t in &times {
        let len = |v: Option<usize>| v.unwrap_or(0) as u64;
        let np = len(m.points.value(m.points.source(t)).map(Vec::len));
        let ni = len(m.indices.value(m.indices.source(t)).map(Vec::len));
        bytes = bytes.saturating_add(36 * np + 12 * ni + 64);
    }
    if bytes > budget {
        return Err(Error::malformed(
            FMT,
            format!("held samples would expand to {bytes} bytes, more than the limit of {budget}"),
        ));
    }
    let points = resolve_all(&mut m.points, &times);
    let counts = resolve_all(&mut m.counts, &times);
    let indices = resolve_all(&mut m.indices, &times);
    let normals = normals.as_mut().map(|n| resolve_all(n, &times));
    let velocities = resolve_all(&mut m.velocities, &times);
    let blocked = |name: &str, line: usize, t: f64| {
        err_at(line, format!("'{name}' is blocked (None) at time {t}"))
    };
    let mut frames = Vec::with_capacity(times.len());
    let all = times
        .iter()
        .zip(points)
        .zip(counts)
        .zip(indices)
        .zip(velocities);
    for (k, ((((&t, p), c), i), vel)) in all.enumerate() {
        let positions = p.ok_or_else(|| blocked("points", m.points.line, t))?;
        let c = c.ok_or_else(|| blocked("faceVertexCounts", m.counts.line, t))?;
        let i = i.ok_or_else(|| blocked("faceVertexIndices", m.indices.line, t))?;
        let triangles = triangulate(&c, &i, m.left_handed, (t, m.counts.line, m.indices.line))?;
        let n = positions.len();
        let normals = normals
            .as_ref()
            .and_then(|v| v.get(k).cloned().flatten())
            .filter(|v| v.len() == n);
        frames.push(UsdFrame {
            time: t,
            positions,
            triangles,
            normals,
            velocities: vel.filter(|v| v.len() == n),
        });
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::TriMesh;
    use crate::synth::icosphere;

    fn fixture(name: &str) -> String {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/usd")
            .join(name);
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    }

    fn stage(name: &str) -> UsdStage {
        UsdStage {
            up_axis: UpAxis::Z,
            meters_per_unit: 1.0,
            time_codes_per_second: 30.0,
            start: 1.0,
            end: 3.0,
            prim_name: name.into(),
        }
    }

    fn frame(time: f64, m: &TriMesh) -> UsdFrame {
        UsdFrame {
            time,
            positions: m.positions.clone(),
            triangles: m.triangles.clone(),
            normals: None,
            velocities: None,
        }
    }

    /// Three frames of changing topology; normals on two, velocities on one.
    fn sequence() -> Vec<UsdFrame> {
        let mut a = frame(1.0, &icosphere(0.3, 1));
        a.normals = Some(a.positions.iter().map(|p| p.normalize()).collect());
        let mut b = frame(2.0, &icosphere(0.25, 2));
        b.velocities = Some(
            b.positions
                .iter()
                .map(|p| Vec3::new(0.0, 0.0, -p.z))
                .collect(),
        );
        let mut c = frame(3.5, &icosphere(1.0 / 3.0, 0));
        c.normals = Some(c.positions.iter().map(|p| p.normalize()).collect());
        vec![a, b, c]
    }

    #[test]
    fn write_then_parse_round_trips() {
        let frames = sequence();
        let text = write_usda(&frames, &stage("liquid")).unwrap();
        let s = parse_usda(&text).unwrap();
        assert_eq!(s.stage, stage("liquid"));
        assert_eq!(s.prim_path, "/liquid");
        assert!(!s.transformed);
        assert_eq!(s.frames.len(), 3);
        for (r, f) in s.frames.iter().zip(&frames) {
            assert_eq!(r.time, f.time);
            assert_eq!(r.triangles, f.triangles);
            assert_eq!(r.positions.len(), f.positions.len());
            for (a, b) in r.positions.iter().zip(&f.positions) {
                assert!((*a - *b).abs().max_element() <= 1e-6, "{a} {b}");
            }
            assert_eq!(r.normals, f.normals);
            assert_eq!(r.velocities, f.velocities);
            let (m, _) = TriMesh::from_raw(r.positions.clone(), r.raw_faces()).unwrap();
            assert_eq!(m.triangles.len(), f.triangles.len());
        }
        // The layout usd-core reads: interpolation declared before the samples, blocked
        // samples for frames without normals, uniform tokens.
        assert!(
            text.starts_with("#usda 1.0\n(\n    defaultPrim = \"liquid\"\n"),
            "{text}"
        );
        assert!(text.contains(
            "    normal3f[] normals (\n        interpolation = \"vertex\"\n    )\n    normal3f[] normals.timeSamples = {\n"
        ));
        assert!(text.contains("        2: None,\n"));
        assert!(text.contains("    uniform token subdivisionScheme = \"none\"\n"));
        assert!(text.contains("    uniform token orientation = \"rightHanded\"\n"));
        assert!(text.contains("    float3[] extent.timeSamples = {\n"));
        assert!(text.contains("framesPerSecond = 30\n"));
        // Streaming to a writer gives the same bytes.
        let mut streamed = Vec::new();
        write_usda_to(&mut streamed, &frames, &stage("liquid")).unwrap();
        assert_eq!(streamed, text.as_bytes());
    }

    #[test]
    fn numbers_read_back_bit_for_bit() {
        let xs = [
            0.1f32,
            1.0 / 3.0,
            -0.0,
            1e-30,
            f32::MIN_POSITIVE,
            1e-45,
            3.4e38,
            -123456.79,
            1e15,
            0.000123,
        ];
        let positions: Vec<Vec3> = xs.iter().map(|&x| Vec3::new(x, -x, 0.5 * x)).collect();
        let f = UsdFrame {
            time: 0.5,
            triangles: vec![[0, 1, 2]],
            positions: positions.clone(),
            ..Default::default()
        };
        let mut st = stage("x");
        st.start = 0.5;
        st.end = 0.5;
        let text = write_usda(&[f], &st).unwrap();
        let s = parse_usda(&text).unwrap();
        for (a, b) in s.frames[0].positions.iter().zip(&positions) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits(), "{} vs {}", a[k], b[k]);
            }
        }
        assert_eq!(s.frames[0].time, 0.5);
        assert!(text.contains("1e-30"), "{text}");
    }

    #[test]
    fn the_writer_refuses_what_usda_cannot_say() {
        let good = sequence();
        let st = stage("liquid");
        let mut f = good.clone();
        f[1].positions[5].y = f32::NAN;
        let e = write_usda(&f, &st).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::NonFinite), "{e}");
        assert_eq!((e.frame, e.element), (Some(1), Some(Element::Vertex(5))));
        let mut f = good.clone();
        f[0].normals.as_mut().unwrap()[3] = Vec3::INFINITY;
        assert!(matches!(
            write_usda(&f, &st).unwrap_err().kind,
            ErrorKind::NonFinite
        ));
        let mut f = good.clone();
        f[2].triangles[0][1] = 12;
        let e = write_usda(&f, &st).unwrap_err();
        assert!(
            matches!(e.kind, ErrorKind::IndexOutOfRange { index: 12, .. }),
            "{e}"
        );
        let mut f = good.clone();
        f[2].time = 2.0;
        assert!(write_usda(&f, &st).is_err());
        let mut f = good.clone();
        f[0].velocities = Some(vec![Vec3::ZERO; 2]);
        assert!(write_usda(&f, &st).is_err());
        assert!(write_usda(&good, &stage("has space")).is_err());
        assert!(write_usda(&good, &stage("9lives")).is_err());
        assert!(write_usda(&[], &st).is_err());
        let mut bad = st.clone();
        bad.meters_per_unit = 0.0;
        assert!(write_usda(&good, &bad).is_err());
    }

    /// (points, triangles) of each frame.
    fn counts(s: &UsdMeshSequence) -> Vec<(usize, usize)> {
        s.frames
            .iter()
            .map(|f| (f.positions.len(), f.triangles.len()))
            .collect()
    }

    #[test]
    fn fixtures_from_blender_usd_core_and_by_hand_parse() {
        // Blender 5.0.1's exporter: /root/Liquid/LiquidMesh, default values beside the
        // samples, faceVarying normals (left out), velocities.
        let s = parse_usda(&fixture("blender_export2.usda")).unwrap();
        assert_eq!(s.prim_path, "/root/Liquid/LiquidMesh");
        assert_eq!(s.stage.up_axis, UpAxis::Z);
        assert_eq!(
            (s.stage.meters_per_unit, s.stage.time_codes_per_second),
            (1.0, 24.0)
        );
        assert_eq!((s.stage.start, s.stage.end), (1.0, 3.0));
        assert_eq!(counts(&s), vec![(4, 2), (9, 8), (16, 18)]);
        assert!(s.frames.iter().all(|f| f.normals.is_none()));
        assert_eq!(
            s.frames[2].velocities.as_ref().unwrap()[15],
            Vec3::new(0.0, 0.0, -1.5)
        );
        assert_eq!(s.frames[2].positions[1], Vec3::new(-2.0, -0.16666667, 0.0));
        assert_eq!(s.frames[0].triangles, vec![[2, 1, 0], [1, 2, 3]]);
        for f in &s.frames {
            TriMesh::from_raw(f.positions.clone(), f.raw_faces()).unwrap();
        }
        // usd-core's Python API, Blender's hierarchy.
        let s = parse_usda(&fixture("api_blender_style.usda")).unwrap();
        assert_eq!(s.prim_path, "/root/Liquid/LiquidMesh");
        assert_eq!(counts(&s), vec![(3, 1), (4, 2)]);
        assert_eq!(s.frames[1].normals.as_ref().unwrap().len(), 4);
        assert_eq!(s.frames[1].triangles, vec![[0, 1, 2], [0, 2, 3]]);
        // usd-core, a root mesh; interpolation after the samples; no interpolation at all
        // (normals default to per-vertex).
        for name in [
            "minimal_final.usda",
            "metadata_after_samples.usda",
            "no_interpolation.usda",
        ] {
            let s = parse_usda(&fixture(name)).unwrap();
            assert_eq!(s.prim_path, "/liquid", "{name}");
            assert_eq!(s.stage.prim_name, "liquid");
            assert_eq!(counts(&s), vec![(3, 1), (4, 2)], "{name}");
            assert_eq!(
                s.frames[0].normals.as_deref(),
                Some(&[Vec3::Z; 3][..]),
                "{name}"
            );
            assert_eq!(
                s.frames[0].velocities.as_ref().unwrap()[0],
                Vec3::new(0.0, 0.0, -0.5)
            );
            assert_eq!(
                s.frames.iter().map(|f| f.time).collect::<Vec<_>>(),
                [1.0, 2.0]
            );
        }
        // Houdini style: Y-up, primvars:normals, left-handed faces (reversed on reading).
        let mut s = parse_usda(&fixture("houdini_style.usda")).unwrap();
        assert_eq!(s.stage.up_axis, UpAxis::Y);
        assert_eq!(s.prim_path, "/fluid/mesh_0");
        assert_eq!(counts(&s), vec![(3, 1), (4, 2)]);
        assert_eq!(s.frames[1].triangles, vec![[0, 2, 1], [2, 3, 1]]);
        assert_eq!(s.frames[0].normals.as_ref().unwrap().len(), 3);
        s.to_z_up_meters();
        assert_eq!(s.frames[0].positions[1], Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(
            s.frames[0].velocities.as_ref().unwrap()[0],
            Vec3::new(0.0, 0.0, -1.0)
        );
        assert_eq!(
            s.frames[0].normals.as_ref().unwrap()[0],
            Vec3::new(0.0, -1.0, 0.0)
        );
        assert_eq!(s.stage.up_axis, UpAxis::Z);
    }

    const VARIETY: &str = r#"#usda 1.0
(
    """A layer with everything a mesh layer may hold. # not a comment"""
    customLayerData = {
        string note = "braces } and ) in a string"
        dictionary nested = { int[] list = [1, 2, 3,] double3 t = (1, 2, 3) }
    }
    prepend subLayers = [ @./other.usda@ (offset = 10; scale = 2) ]
)

# upAxis and metersPerUnit are unauthored: Y and 0.01. Only framesPerSecond: 12.
class "_template" { def Mesh "nope" { point3f[] points = [(9, 9, 9)] } }
over "overridden" { def Mesh "nope" { point3f[] points = [(9, 9, 9)] } }
def Mesh "inactive" ( active = false ) { point3f[] points = [(9, 9, 9)] }

def Xform "world" (
    kind = "assembly"
    prepend references = @./asset.usda@</Asset>
    variants = { string look = "wet" }
    prepend variantSets = "look"
)
{
    double3 xformOp:translate = (0, 1e+1, -0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    rel proxyPrim = </world/proxy>
    variantSet "look" = {
        "wet" { def Mesh "in_variant" { } }
    }
    def Scope "geo"
    {
        custom string note = 'single # quoted'
        def Mesh "liquid" (
            prepend apiSchemas = ["MaterialBindingAPI"]
        )
        {
            int[] faceVertexCounts = [4, 3,]
            int[] faceVertexIndices = [0, 1, 2, 3, 0, 2, 4] # a quad and a triangle
            point3f[] points.timeSamples = {
                -1.5: [(0, 0, 0), (1e0, 0, 0), (1, 1, 0), (0, 1, 0), (5E-1, .5, -0),],
                4: [(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0), (nan, inf, -inf)],
            }
            normal3f[] normals = [(0, 0, 1), (0, 0, 1)] (
                interpolation = "uniform"
                customData = { dictionary d = { bool b = 1 } }
            )
            vector3f[] velocities = [(0, 0, -1), (0, 0, -1), (0, 0, -1), (0, 0, -1), (0, 0, -1)]
            float3[] extent.connect = </world/geo/liquid.other>
            uniform token subdivisionScheme = "none"
            rel material:binding = </mat>
            reorder properties = ["points"]
        }
        def Mesh "second" { point3f[] points = [(7, 7, 7)] }
    }
}
"#;

    #[test]
    fn syntax_variety_parses() {
        let text = VARIETY.replace("# upAxis", "(\n    framesPerSecond = 12\n)\n# upAxis");
        assert!(
            parse_usda(&text).is_err(),
            "a second layer metadata block is not a prim"
        );
        let s = parse_usda(VARIETY).unwrap();
        assert_eq!(s.prim_path, "/world/geo/liquid");
        assert!(s.transformed);
        assert_eq!(s.stage.up_axis, UpAxis::Y);
        assert_eq!(s.stage.meters_per_unit, 0.01);
        assert_eq!(s.stage.time_codes_per_second, 24.0);
        assert_eq!((s.stage.start, s.stage.end), (0.0, 0.0));
        assert_eq!(
            s.frames.iter().map(|f| f.time).collect::<Vec<_>>(),
            [-1.5, 4.0]
        );
        // Topology held from the defaults, the quad fanned.
        for f in &s.frames {
            assert_eq!(f.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 4]]);
            assert!(f.normals.is_none(), "uniform normals are left out");
            assert_eq!(f.velocities.as_ref().unwrap().len(), 5);
        }
        assert_eq!(s.frames[0].positions[4], Vec3::new(0.5, 0.5, 0.0));
        assert!(s.frames[0].positions[4].z.is_sign_negative());
        let p = s.frames[1].positions[4];
        assert!(p.x.is_nan() && p.y == f32::INFINITY && p.z == f32::NEG_INFINITY);
        // Non-finite coordinates are refused when the mesh is built.
        let f = &s.frames[1];
        assert!(TriMesh::from_raw(f.positions.clone(), f.raw_faces()).is_err());
        // Metadata alone: framesPerSecond stands in for timeCodesPerSecond.
        let text = VARIETY.replacen(
            "    prepend subLayers",
            "    framesPerSecond = 12\n    upAxis = \"Z\"\n    metersPerUnit = 1e-3\n    prepend subLayers",
            1,
        );
        let s = parse_usda(&text).unwrap();
        assert_eq!(s.stage.time_codes_per_second, 12.0);
        assert_eq!(
            (s.stage.up_axis, s.stage.meters_per_unit),
            (UpAxis::Z, 1e-3)
        );
    }

    fn mesh_layer(body: &str) -> String {
        format!("#usda 1.0\ndef Mesh \"m\"\n{{\n{body}\n}}\n")
    }

    #[test]
    fn attributes_are_held_between_their_samples() {
        let text = mesh_layer(
            "int[] faceVertexCounts.timeSamples = { 1: [3], 2: [3, 3], 3: [3] }
             int[] faceVertexIndices.timeSamples = { 1: [0, 1, 2], 2: [0, 1, 2, 0, 2, 3], 3: [1, 2, 3] }
             point3f[] points = [(9, 9, 9)]
             point3f[] points.timeSamples = { 0: [(0,0,0), (1,0,0), (0,1,0), (1,1,1)], 2.5: [(0,0,0), (2,0,0), (0,2,0), (2,2,2)] }
             normal3f[] normals.timeSamples = { 3: [(0, 0, 1), (0, 0, 1), (0, 0, 1), (0, 0, 1)] }",
        );
        let s = parse_usda(&text).unwrap();
        let times: Vec<f64> = s.frames.iter().map(|f| f.time).collect();
        assert_eq!(times, [0.0, 1.0, 2.0, 2.5, 3.0]);
        // Time 0 holds the first topology sample backwards; 2 holds the points of 0.
        assert_eq!(s.frames[0].triangles, vec![[0, 1, 2]]);
        assert_eq!(s.frames[2].positions[1], Vec3::X);
        assert_eq!(s.frames[2].triangles.len(), 2);
        assert_eq!(s.frames[3].positions[1], Vec3::new(2.0, 0.0, 0.0));
        assert_eq!(s.frames[4].triangles, vec![[1, 2, 3]]);
        // The only normal sample is held backwards too (USD holds the first sample).
        assert!(s
            .frames
            .iter()
            .all(|f| f.normals.as_ref().is_some_and(|n| n.len() == 4)));
        // Nothing sampled: one frame at the start time.
        let s = parse_usda(&format!(
            "#usda 1.0\n( startTimeCode = 7 )\n{}",
            mesh_layer("int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, 1, 2]\npoint3f[] points = [(0,0,0), (1,0,0), (0,1,0)]")
                .trim_start_matches("#usda 1.0\n")
        ))
        .unwrap();
        assert_eq!(s.frames.len(), 1);
        assert_eq!(s.frames[0].time, 7.0);
    }

    #[test]
    fn missing_and_blocked_attributes_are_named() {
        let e = parse_usda(&mesh_layer(
            "int[] faceVertexCounts = [3]\npoint3f[] points = [(0,0,0), (1,0,0), (0,1,0)]",
        ))
        .unwrap_err();
        assert!(e.to_string().contains("'faceVertexIndices'"), "{e}");
        assert_eq!(e.element, Some(Element::Line(2)));
        let e = parse_usda(&mesh_layer(
            "int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, 1, 2]\npoint3f[] points.timeSamples = { 1: [(0,0,0), (1,0,0), (0,1,0)], 2: None }",
        ))
        .unwrap_err();
        assert!(e.to_string().contains("'points' is blocked"), "{e}");
        assert_eq!(e.element, Some(Element::Line(6)));
        assert!(parse_usda("#usda 1.0\ndef Xform \"x\" {}\n").is_err());
    }

    #[test]
    fn hostile_input_is_an_error_with_its_line() {
        // The body starts on line 4.
        let cases: &[(&str, usize)] = &[
            ("int[] faceVertexCounts = [3\nint[] faceVertexIndices = [0, 1, 2]", 5),
            ("int[] faceVertexCounts = [3]]", 4),
            ("custom string s = \"unterminated\n", 4),
            ("int[] faceVertexCounts = [3000000000]", 4),
            ("int[] faceVertexCounts = [3]\nint[] faceVertexIndices = [0, -1, 2]\npoint3f[] points = [(0,0,0)]", 5),
            ("int[] faceVertexCounts = [2]\nint[] faceVertexIndices = [0, 1]\npoint3f[] points = [(0,0,0)]", 4),
            ("int[] faceVertexCounts = [3, 3]\nint[] faceVertexIndices = [0, 1, 2]\npoint3f[] points = [(0,0,0)]", 5),
            ("point3f[] points = [(0, 0)]", 4),
            ("point3f[] points = [(0, 0, zero)]", 4),
            ("float[] points = [1]", 4),
            ("int[] faceVertexCounts = [3] (", 5),
            ("custom double x = $", 4),
            ("double3 x = (1, 2, 3]", 4),
        ];
        for &(body, line) in cases {
            let e = parse_usda(&mesh_layer(body)).unwrap_err();
            assert!(matches!(e.kind, ErrorKind::Malformed { .. }), "{body}: {e}");
            assert_eq!(e.element, Some(Element::Line(line)), "{body}: {e}");
        }
        assert!(parse_usda("").is_err());
        assert!(parse_usda("#sdf 1.0\n").is_err());
        assert!(parse_usda("#usda 1.0\n( metersPerUnit = -1 )\n").is_err());
        // Deep nesting: values and prims, refused without deep recursion.
        let deep = format!(
            "custom double x = {}{}",
            "[".repeat(100_000),
            "]".repeat(100_000)
        );
        let e = parse_usda(&mesh_layer(&deep)).unwrap_err();
        assert!(e.to_string().contains("nested deeper"), "{e}");
        let prims = format!(
            "#usda 1.0\n{}{}",
            "def \"a\" {\n".repeat(10_000),
            "}\n".repeat(10_000)
        );
        let e = parse_usda(&prims).unwrap_err();
        assert!(e.to_string().contains("nested deeper"), "{e}");
        assert_eq!(e.element, Some(Element::Line(MAX_DEPTH + 2)));
        // Held samples may not blow up: a big default held over many tiny samples.
        let points = format!("point3f[] points = [{}]", "(0,0,0),".repeat(1000));
        let many: String = (0..2000).map(|t| format!("{t}: [0, 1, 2],")).collect();
        let text = mesh_layer(&format!(
            "{points}\nint[] faceVertexCounts = [3]\nint[] faceVertexIndices.timeSamples = {{ {many} }}"
        ));
        assert_eq!(parse_usda(&text).unwrap().frames.len(), 2000);
        let e = parse_bounded(&text, 16 * text.len() as u64).unwrap_err();
        assert!(e.to_string().contains("held samples"), "{e}");
    }

    #[test]
    fn every_prefix_and_garbage_never_panics() {
        let text = write_usda(&sequence()[..1], &stage("liquid")).unwrap();
        let mut ok = 0;
        // Only the final line end may go.
        for len in 0..text.len() - 1 {
            if let Some(prefix) = text.get(..len) {
                ok += parse_usda(prefix).is_ok() as usize;
            }
        }
        assert_eq!(ok, 0, "a cut file parsed");
        for name in ["blender_export2.usda", "houdini_style.usda"] {
            let t = fixture(name);
            for len in (0..t.len()).step_by(7) {
                let _ = parse_usda(&t[..len]);
            }
        }
        // Bytes shuffled by a fixed generator.
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let alphabet = b"()[]{},=:;<>@\"'#\n -.0123456789eEnaifdefMshpoints.timeSamples";
        for _ in 0..300 {
            let mut s = String::from("#usda 1.0\n");
            for _ in 0..200 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                s.push(alphabet[(x % alphabet.len() as u64) as usize] as char);
            }
            let _ = parse_usda(&s);
            let _ = parse_usda(&VARIETY.replacen("{", &s, 1));
        }
    }

    #[test]
    fn axis_and_unit_helpers() {
        let v = Vec3::new(1.0, 2.0, 3.0);
        assert_eq!(to_z_up(v, UpAxis::Y), Vec3::new(1.0, -3.0, 2.0));
        assert_eq!(to_z_up(v, UpAxis::Z), v);
        assert_eq!(scale_to_meters(v, 0.01), Vec3::new(0.01, 0.02, 0.03));
        // Y-up centimetres to Z-up metres keeps outward windings outward.
        let m = icosphere(100.0, 1);
        let yup: Vec<Vec3> = m
            .positions
            .iter()
            .map(|p| Vec3::new(p.x, p.z, -p.y))
            .collect();
        let mut s = UsdMeshSequence {
            stage: UsdStage {
                up_axis: UpAxis::Y,
                meters_per_unit: 0.01,
                ..stage("x")
            },
            prim_path: "/x".into(),
            transformed: false,
            frames: vec![UsdFrame {
                positions: yup,
                ..frame(0.0, &m)
            }],
        };
        s.to_z_up_meters();
        for (a, b) in s.frames[0].positions.iter().zip(&m.positions) {
            assert!((*a - *b * 0.01).length() < 1e-6, "{a} {b}");
        }
    }
}
