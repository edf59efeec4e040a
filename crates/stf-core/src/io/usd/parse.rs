//! The reader: layer metadata and prims parsed from the tokens, the first defined mesh
//! resolved at each sample time, triangulated (see the module above for what is read).

use super::*;
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------------------
// Parser

/// One attribute's opinions: its default and its time samples (`None`: blocked).
#[derive(Debug, Default)]
struct Attr<T> {
    default: Option<Option<T>>,
    samples: Vec<(f64, Sample<T>)>,
    line: usize,
}

/// One time sample's value: read (`None`: blocked), or found and left to be read when a
/// frame needs it ([`UsdLayer`]).
#[derive(Debug)]
enum Sample<T> {
    Read(Option<T>),
    Deferred(Span),
}

/// Where a deferred value lies in the text: from `start` (on line `line`) to `end`, and
/// (for a layer read back from its file) the digest of its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Span {
    start: usize,
    end: usize,
    line: usize,
    digest: u64,
}

/// What one declaration of an attribute says.
enum Opinion<T> {
    Default(Option<T>),
    Samples(Vec<(f64, Sample<T>)>),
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
        let mut out: Vec<(f64, Sample<T>)> = Vec::with_capacity(self.samples.len());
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

    /// The value from `src` (none for a deferred one: see [`value_at`]).
    fn value(&self, src: Option<usize>) -> Option<&T> {
        match src {
            Some(k) => match self.samples.get(k).map(|s| &s.1) {
                Some(Sample::Read(v)) => v.as_ref(),
                _ => None,
            },
            None => self.default.as_ref().and_then(|d| d.as_ref()),
        }
    }
}

/// Reads the deferred value whose text (from its `[`) is `text`, on line `line` on, with
/// `item`; it must end where its text does.
fn read_deferred<'t, T>(
    text: &'t str,
    line: usize,
    item: impl Fn(&mut Parser<'t>) -> Result<T>,
) -> Result<T> {
    let mut p = Parser {
        lx: Lexer {
            text,
            pos: 0,
            line,
            peeked: None,
        },
        mesh: None,
        in_mesh: false,
        defer: false,
    };
    let v = item(&mut p)?;
    if p.lx.peeked.is_some() || p.lx.pos != text.len() {
        return Err(err_at(line, "the array ends where its brackets do not"));
    }
    Ok(v)
}

/// The end of the array that starts at `text[start]` (a `[`), found by its brackets
/// without reading its numbers, and the line ends within it; `None` when it holds
/// anything but numbers, names, commas, brackets, blanks and comments (strings, asset
/// paths, dictionaries), or when its brackets do not match: such a value is read at once,
/// so that the tokens found after it are the lexer's.
fn array_end(text: &str, start: usize) -> Option<(usize, usize)> {
    let b = text.as_bytes();
    let mut stack: Vec<u8> = Vec::new();
    let mut lines = 0usize;
    let mut i = start;
    loop {
        // The bytes of numbers and names and their separators, skipped a run at a time.
        while b.get(i).is_some_and(|&c| PLAIN[c as usize]) {
            i += 1;
        }
        let &c = b.get(i)?;
        match c {
            b'[' | b'(' => {
                if stack.len() >= MAX_DEPTH {
                    return None;
                }
                stack.push(if c == b'[' { b']' } else { b')' });
            }
            b']' | b')' => {
                if stack.pop() != Some(c) {
                    return None;
                }
                if stack.is_empty() {
                    return Some((i + 1, lines));
                }
            }
            b'\n' => lines += 1,
            b'#' => {
                let rest = &b[i..];
                i += rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
                continue;
            }
            _ => return None,
        }
        i += 1;
    }
}

/// The bytes [`array_end`] passes over: ASCII letters and digits, blanks (not line ends),
/// `,`, `.`, `+`, `-` and `_`.
const PLAIN: [bool; 256] = {
    let mut t = [false; 256];
    let mut c = 0;
    while c < 256 {
        let b = c as u8;
        t[c] = b.is_ascii_alphanumeric()
            || matches!(b, b' ' | b'\t' | b'\r' | b',' | b'.' | b'+' | b'-' | b'_');
        c += 1;
    }
    t
};

/// An attribute of arrays of vectors.
type Vec3Attr = Attr<Vec<Vec3>>;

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
    /// Whether the mesh's sampled arrays are found and left to be read ([`UsdLayer`]).
    defer: bool,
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

/// A number token read straight as `T` (an `f32` is rounded once, not through `f64`).
fn parse_float<T: std::str::FromStr>(tok: Tok, line: usize) -> Result<T> {
    let s = match tok {
        Tok::Number(s) | Tok::Ident(s) => s,
        other => {
            return Err(err_at(
                line,
                format!("expected a number, found {}", other.describe()),
            ))
        }
    };
    s.parse::<T>().map_err(|_| {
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
            let num = || parse_float::<f64>(v, line);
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
        let (ints, vecs) = (Self::int_array, Self::vec3_array);
        match s {
            Slot::Counts => self.add_opinion(samples, line, ints, |m| &mut m.counts),
            Slot::Indices => self.add_opinion(samples, line, ints, |m| &mut m.indices),
            Slot::Points => self.add_opinion(samples, line, vecs, |m| &mut m.points),
            Slot::Normals => self.add_opinion(samples, line, vecs, |m| &mut m.normals),
            Slot::PrimvarNormals => {
                self.add_opinion(samples, line, vecs, |m| &mut m.primvar_normals)
            }
            Slot::Velocities => self.add_opinion(samples, line, vecs, |m| &mut m.velocities),
        }
    }

    /// Reads one opinion with `item` into the mesh attribute that `attr` picks.
    fn add_opinion<T>(
        &mut self,
        samples: bool,
        line: usize,
        item: fn(&mut Self) -> Result<T>,
        attr: fn(&mut MeshPrim) -> &mut Attr<T>,
    ) -> Result<()> {
        let o = self.opinion(samples, item)?;
        self.with_mesh(|m| attr(m).add(o, line));
        Ok(())
    }

    fn with_mesh(&mut self, f: impl FnOnce(&mut MeshPrim)) {
        if let Some(m) = &mut self.mesh {
            f(m);
        }
    }

    /// A default value (`samples` false) or a `.timeSamples` dictionary of values read by
    /// `item`; `None` is a blocked value. With `defer`, sampled arrays are found, not read.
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
            let time: f64 = parse_float(t, tline)?;
            if !time_code_in_range(time) {
                return Err(err_at(tline, format!("time code {time}")));
            }
            self.expect(b':')?;
            let sample = match self.deferred() {
                Some(span) => Sample::Deferred(span),
                None => Sample::Read(value(self)?),
            };
            out.push((time, sample));
            if self.list_closed(b'}')? {
                break;
            }
        }
        Ok(Opinion::Samples(out))
    }

    /// With `defer`, the span of the array that comes next, the lexer moved past it.
    fn deferred(&mut self) -> Option<Span> {
        if !self.defer || self.lx.peeked.is_some() {
            return None;
        }
        self.lx.skip_space();
        let start = self.lx.pos;
        if self.lx.byte(0) != Some(b'[') {
            return None;
        }
        let (end, lines) = array_end(self.lx.text, start)?;
        let span = Span {
            start,
            end,
            line: self.lx.line,
            digest: 0,
        };
        self.lx.pos = end;
        self.lx.line += lines;
        Some(span)
    }

    /// Reads what follows a list item: `,` (false) or the list's `close` (true).
    fn list_closed(&mut self, close: u8) -> Result<bool> {
        match self.lx.next()? {
            (Tok::Punct(b','), _) => Ok(false),
            (Tok::Punct(c), _) if c == close => Ok(true),
            (o, l) => Err(err_at(
                l,
                format!(
                    "expected ',' or '{}', found {}",
                    close as char,
                    o.describe()
                ),
            )),
        }
    }

    fn int_array(&mut self) -> Result<Vec<i32>> {
        self.array(|_, t, line| parse_i32(t, line))
    }

    fn vec3_array(&mut self) -> Result<Vec<Vec3>> {
        self.array(|p, t, line| {
            if t != Tok::Punct(b'(') {
                return Err(err_at(
                    line,
                    format!("expected '(', found {}", t.describe()),
                ));
            }
            let mut c = [0f32; 3];
            for (k, x) in c.iter_mut().enumerate() {
                let (t, line) = p.lx.next()?;
                *x = parse_float::<f32>(t, line)?;
                p.expect(if k < 2 { b',' } else { b')' })?;
            }
            Ok(Vec3::from_array(c))
        })
    }

    /// A `[...]` list whose items `item` reads from their first token on.
    fn array<T>(&mut self, item: fn(&mut Self, Tok<'a>, usize) -> Result<T>) -> Result<Vec<T>> {
        self.expect(b'[')?;
        let mut out = Vec::new();
        loop {
            let (t, line) = self.lx.next()?;
            if t == Tok::Punct(b']') {
                return Ok(out);
            }
            out.push(item(self, t, line)?);
            if self.list_closed(b']')? {
                return Ok(out);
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

pub(super) fn parse_bounded(text: &str, budget: u64) -> Result<UsdMeshSequence> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let (stage, mut mesh) = parse_structure(text, false)?;
    let (times, normals) = prepare(&mut mesh, stage.start)?;
    let prim_path = mesh.path.clone();
    let transformed = mesh.transformed;
    let frames = build_frames(mesh, &times, normals, budget)?;
    Ok(UsdMeshSequence {
        stage,
        prim_path,
        transformed,
        frames,
    })
}

/// A `.usda` layer whose mesh's sampled arrays are found by their brackets and not read:
/// each frame is read when it is asked for ([`UsdLayer::frame`]), from the text it keeps
/// ([`UsdLayer::parse`]) or from its file ([`UsdLayer::parse_file`]). A frame source
/// then holds neither every frame nor the text, and reads frames in parallel; a farm task
/// converts only its own frames' numbers. A malformed array is an error when its frame is
/// read.
#[derive(Debug)]
pub struct UsdLayer {
    text: LayerText,
    /// Stage metadata (USD's fallbacks where unauthored); `prim_name` is the mesh's name.
    pub stage: UsdStage,
    /// The mesh prim's path.
    pub prim_path: String,
    /// Whether the mesh or one of its ancestors authors a transform, which is not applied.
    pub transformed: bool,
    times: Vec<f64>,
    mesh: MeshPrim,
    normals: Option<Vec3Attr>,
}

/// Where a layer's deferred arrays are read from.
#[derive(Debug)]
enum LayerText {
    /// The text itself (after any byte order mark).
    Held(String),
    /// The file the text was read from: `skip` bytes (a byte order mark) before the text
    /// the spans count in, `len` bytes in all when it was parsed.
    File { path: PathBuf, skip: u64, len: u64 },
}

/// What a layer's text gives before it is settled where its deferred arrays are read from.
struct LayerParts {
    stage: UsdStage,
    mesh: MeshPrim,
    times: Vec<f64>,
    normals: Option<Vec3Attr>,
}

impl LayerParts {
    fn parse(text: &str) -> Result<Self> {
        let (stage, mut mesh) = parse_structure(text, true)?;
        let (times, normals) = prepare(&mut mesh, stage.start)?;
        Ok(Self {
            stage,
            mesh,
            times,
            normals,
        })
    }

    /// The layer, its deferred arrays read from `text`.
    fn reading_from(self, text: LayerText) -> UsdLayer {
        UsdLayer {
            prim_path: self.mesh.path.clone(),
            transformed: self.mesh.transformed,
            text,
            stage: self.stage,
            times: self.times,
            mesh: self.mesh,
            normals: self.normals,
        }
    }
}

impl UsdLayer {
    /// Parses `text` (see the module docs for what is read), leaving the sampled arrays,
    /// and keeps it to read them from.
    pub fn parse(text: String) -> Result<Self> {
        let (text, _) = without_bom(text);
        let parts = LayerParts::parse(&text)?;
        Ok(parts.reading_from(LayerText::Held(text)))
    }

    /// [`UsdLayer::parse`] of `text`, the contents of the file at `path`, which is not
    /// kept: frames read their arrays from the file. A file whose size, or the bytes of an
    /// array a frame reads, changed since is an error.
    pub fn parse_file(path: &Path, text: String) -> Result<Self> {
        let len = text.len() as u64;
        let (text, skip) = without_bom(text);
        let mut parts = LayerParts::parse(&text)?;
        // Each array's bytes are checked against what was parsed when they are read back.
        let bytes = text.as_bytes();
        let m = &mut parts.mesh;
        for a in [&mut m.points, &mut m.velocities]
            .into_iter()
            .chain(parts.normals.as_mut())
        {
            digest_spans(&mut a.samples, bytes);
        }
        for a in [&mut m.counts, &mut m.indices] {
            digest_spans(&mut a.samples, bytes);
        }
        Ok(parts.reading_from(LayerText::File {
            path: path.to_path_buf(),
            skip,
            len,
        }))
    }

    /// The frames' time codes, increasing: one frame each.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Every frame, in order (as [`parse_usda`] gives them), read now; an error once they
    /// hold more than [`parse_usda`]'s limit (a sample held over many times is copied into
    /// each).
    pub fn frames(&self) -> Result<Vec<UsdFrame>> {
        let text_len = match &self.text {
            LayerText::Held(t) => t.len() as u64,
            LayerText::File { len, .. } => *len,
        };
        let budget = text_len
            .saturating_mul(MAX_EXPANSION)
            .saturating_add(256 << 20);
        let mut bytes = 0u64;
        let mut out = Vec::with_capacity(self.times.len());
        for k in 0..self.times.len() {
            let f = self.frame(k)?;
            let vec3s = |v: &Option<Vec<Vec3>>| v.as_ref().map_or(0, Vec::len) as u64;
            bytes = bytes.saturating_add(
                12 * (f.positions.len() as u64
                    + f.triangles.len() as u64
                    + vec3s(&f.normals)
                    + vec3s(&f.velocities)),
            );
            if bytes > budget {
                return Err(Error::malformed(
                    FMT,
                    format!(
                        "held samples would expand to more than the limit of {budget} bytes (at time {})",
                        f.time
                    ),
                ));
            }
            out.push(f);
        }
        Ok(out)
    }

    /// Frame `k` (as [`parse_usda`] gives it), its arrays read now.
    pub fn frame(&self, k: usize) -> Result<UsdFrame> {
        let Some(&t) = self.times.get(k) else {
            return Err(Error::invalid_parameter(format!(
                "frame {k} is past the end ({} frames)",
                self.times.len()
            )));
        };
        let mut file = None;
        let mut at = |a: &Vec3Attr| self.value_at(a, t, &mut file, |p| p.vec3_array());
        let points = at(&self.mesh.points)?;
        let velocities = at(&self.mesh.velocities)?;
        let normals = match &self.normals {
            Some(n) => at(n)?,
            None => None,
        };
        let m = &self.mesh;
        let counts = self.value_at(&m.counts, t, &mut file, |p| p.int_array())?;
        let indices = self.value_at(&m.indices, t, &mut file, |p| p.int_array())?;
        assemble(m, t, points, counts, indices, normals, velocities)
    }

    /// The value of `a` at time `t`: a deferred sample read by `item` (from the file
    /// opened into `file` at the first such read), a read one cloned.
    fn value_at<T: Clone>(
        &self,
        a: &Attr<T>,
        t: f64,
        file: &mut Option<std::fs::File>,
        item: impl for<'x> Fn(&mut Parser<'x>) -> Result<T>,
    ) -> Result<Option<T>> {
        let span = match a.source(t) {
            Some(k) => match a.samples.get(k).map(|s| &s.1) {
                Some(Sample::Read(v)) => return Ok(v.clone()),
                Some(Sample::Deferred(span)) => *span,
                None => return Ok(None),
            },
            None => return Ok(a.default.clone().flatten()),
        };
        match &self.text {
            LayerText::Held(text) => {
                let s = text.get(span.start..span.end).unwrap_or("");
                read_deferred(s, span.line, item).map(Some)
            }
            LayerText::File { path, skip, len } => {
                let s = read_span(path, *skip, *len, span, file)?;
                read_deferred(&s, span.line, item).map(Some)
            }
        }
    }
}

/// `text` without its byte order mark, if any, and the mark's length.
fn without_bom(mut text: String) -> (String, u64) {
    let bom = '\u{feff}';
    if text.starts_with(bom) {
        text.drain(..bom.len_utf8());
        return (text, bom.len_utf8() as u64);
    }
    (text, 0)
}

/// The text of `span` in the file at `path` (`skip` bytes before the text, `len` in all),
/// opened into `file` on the first read.
fn read_span(
    path: &Path,
    skip: u64,
    len: u64,
    span: Span,
    file: &mut Option<std::fs::File>,
) -> Result<String> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |e: std::io::Error| Error::io(path, e);
    let f = match file {
        Some(f) => f,
        None => {
            let f = std::fs::File::open(path).map_err(io)?;
            let now = f.metadata().map_err(io)?.len();
            if now != len {
                return Err(Error::malformed(
                    FMT,
                    format!("the file changed since it was opened ({len} bytes, now {now})"),
                )
                .with_path(path));
            }
            file.insert(f)
        }
    };
    f.seek(SeekFrom::Start(skip + span.start as u64))
        .map_err(io)?;
    let mut bytes = vec![0u8; span.end.saturating_sub(span.start)];
    f.read_exact(&mut bytes).map_err(io)?;
    let changed = || {
        Error::malformed(FMT, "the file changed since it was opened")
            .with_element(Element::Line(span.line))
            .with_path(path)
    };
    if crate::fnv::words_digest(&bytes) != span.digest {
        return Err(changed());
    }
    String::from_utf8(bytes).map_err(|_| changed())
}

/// Each deferred sample's digest of its bytes in `text`.
fn digest_spans<T>(samples: &mut [(f64, Sample<T>)], text: &[u8]) {
    for (_, s) in samples.iter_mut() {
        if let Sample::Deferred(span) = s {
            let bytes = text.get(span.start..span.end).unwrap_or(&[]);
            span.digest = crate::fnv::words_digest(bytes);
        }
    }
}

/// The layer metadata and the mesh prim of `text` (after any byte order mark); with
/// `defer`, the mesh's sampled arrays are found, not read.
fn parse_structure(text: &str, defer: bool) -> Result<(UsdStage, MeshPrim)> {
    if !text.starts_with("#usda ") {
        return Err(err_at(1, "missing the '#usda 1.0' header"));
    }
    let mut p = Parser {
        lx: Lexer::new(text),
        mesh: None,
        in_mesh: false,
        defer,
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
    let code = |v: Option<f64>, name: &str| match v {
        None => Ok(0.0),
        Some(x) if time_code_in_range(x) => Ok(x),
        Some(x) => Err(Error::malformed(
            FMT,
            format!("{name} {x} is not a time code"),
        )),
    };
    let stage = UsdStage {
        up_axis: meta.up_axis.unwrap_or(UpAxis::Y),
        meters_per_unit: positive(meta.meters_per_unit, "metersPerUnit", 0.01)?,
        time_codes_per_second: positive(meta.tcps, "timeCodesPerSecond", fps)?,
        start: code(meta.start, "startTimeCode")?,
        end: code(meta.end, "endTimeCode")?,
        prim_name: mesh.path.rsplit('/').next().unwrap_or("").to_string(),
    };
    Ok((stage, mesh))
}

/// Whether `t` can be a time code: finite, and rounded a frame number
/// ([`crate::io::sequence::FRAME_NUMBER_LIMIT`]).
fn time_code_in_range(t: f64) -> bool {
    t.abs() <= crate::io::sequence::FRAME_NUMBER_LIMIT as f64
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
                Some(k) => match &mut a.samples.get_mut(k)?.1 {
                    Sample::Read(v) => v,
                    Sample::Deferred(_) => return None,
                },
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

/// The mesh's attributes checked and sorted by time; the frames' times (the union of the
/// sample times of `points`, `faceVertexCounts` and `faceVertexIndices`, or `start`) and
/// the normals that are read (`primvars:normals` wins; only per-vertex, unindexed ones).
fn prepare(m: &mut MeshPrim, start: f64) -> Result<(Vec<f64>, Option<Vec3Attr>)> {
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
    // Both taken out of the mesh: the one left out is never read.
    let per_vertex = |i: &Option<String>| i.as_deref().is_none_or(|i| i == "vertex");
    let (primvar, plain) = (
        std::mem::take(&mut m.primvar_normals),
        std::mem::take(&mut m.normals),
    );
    let normals = if primvar.authored() {
        let ok = per_vertex(&m.primvar_normals_interp) && !m.primvar_normals_indexed;
        ok.then_some(primvar)
    } else {
        per_vertex(&m.normals_interp).then_some(plain)
    };
    Ok((times, normals))
}

/// Every frame of `times`, each attribute's values moved out of `m` at their last use.
fn build_frames(
    mut m: MeshPrim,
    times: &[f64],
    mut normals: Option<Vec3Attr>,
    budget: u64,
) -> Result<Vec<UsdFrame>> {
    // What the frames will take, held samples included, before any is built.
    let mut bytes = 0u64;
    for &t in times {
        let len = |v: Option<usize>| v.unwrap_or(0) as u64;
        let np = len(m.points.value(m.points.source(t)).map(Vec::len));
        let ni = len(m.indices.value(m.indices.source(t)).map(Vec::len));
        // Counts, velocities and normals are cloned per time before their lengths are
        // checked against the points, so they count as they are.
        let nc = len(m.counts.value(m.counts.source(t)).map(Vec::len));
        let nv = len(m.velocities.value(m.velocities.source(t)).map(Vec::len));
        let nn = len(normals
            .as_ref()
            .and_then(|n| n.value(n.source(t)))
            .map(Vec::len));
        bytes = bytes
            .saturating_add((36 * np + 12 * ni + 64).saturating_add(4 * nc + 12 * nv + 12 * nn));
    }
    if bytes > budget {
        return Err(Error::malformed(
            FMT,
            format!("held samples would expand to {bytes} bytes, more than the limit of {budget}"),
        ));
    }
    let points = resolve_all(&mut m.points, times);
    let counts = resolve_all(&mut m.counts, times);
    let indices = resolve_all(&mut m.indices, times);
    let normals = normals.as_mut().map(|n| resolve_all(n, times));
    let velocities = resolve_all(&mut m.velocities, times);
    let all = times
        .iter()
        .zip(points)
        .zip(counts)
        .zip(indices)
        .zip(velocities);
    all.enumerate()
        .map(|(k, ((((&t, p), c), i), vel))| {
            let n = normals.as_ref().and_then(|v| v.get(k).cloned().flatten());
            assemble(&m, t, p, c, i, n, vel)
        })
        .collect()
}

/// The frame at time `t` from its attributes' values there (`None`: blocked or none).
fn assemble(
    m: &MeshPrim,
    t: f64,
    points: Option<Vec<Vec3>>,
    counts: Option<Vec<i32>>,
    indices: Option<Vec<i32>>,
    normals: Option<Vec<Vec3>>,
    velocities: Option<Vec<Vec3>>,
) -> Result<UsdFrame> {
    let blocked =
        |name: &str, line: usize| err_at(line, format!("'{name}' is blocked (None) at time {t}"));
    let positions = points.ok_or_else(|| blocked("points", m.points.line))?;
    let c = counts.ok_or_else(|| blocked("faceVertexCounts", m.counts.line))?;
    let i = indices.ok_or_else(|| blocked("faceVertexIndices", m.indices.line))?;
    let triangles = triangulate(&c, &i, m.left_handed, (t, m.counts.line, m.indices.line))?;
    let n = positions.len();
    Ok(UsdFrame {
        time: t,
        positions,
        triangles,
        normals: normals.filter(|v| v.len() == n),
        velocities: velocities.filter(|v| v.len() == n),
    })
}
