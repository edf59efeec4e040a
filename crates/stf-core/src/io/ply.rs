//! PLY reader (ascii, binary little- and big-endian) and binary PLY writer.
//!
//! Reads the `vertex` element's `x, y, z` (any scalar type) and the `face` element's
//! `vertex_indices` / `vertex_index` list (any integer types); every other element and
//! property is skipped. Polygons are fan-triangulated. Hostile headers cannot make it
//! allocate more than the file holds: element counts are checked against the bytes left
//! before any buffer is reserved. Errors name the vertex or face that is cut short or bad.

use glam::Vec3;

use crate::error::{Element, Error, Result};
use crate::mesh::TriMesh;

const FMT: &str = "PLY";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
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
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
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
struct ElementDef {
    name: String,
    count: u64,
    props: Vec<Property>,
}

struct Header {
    encoding: Encoding,
    elements: Vec<ElementDef>,
    body_start: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header> {
    if !bytes.starts_with(b"ply") {
        return Err(Error::malformed(FMT, "missing 'ply' magic").with_element(Element::Line(1)));
    }
    // The header is lines up to one that is exactly `end_header` (a comment may contain
    // the word); the body starts after that line's newline ("\n" or "\r\n").
    let mut end = None;
    let mut line_start = 0;
    while let Some(k) = bytes[line_start..].iter().position(|&b| b == b'\n') {
        let line = &bytes[line_start..line_start + k];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.trim_ascii() == b"end_header" {
            end = Some((line_start, line_start + k + 1));
            break;
        }
        line_start += k + 1;
    }
    // A header whose last line has no newline ends the file: there is no body.
    if end.is_none() && bytes[line_start..].trim_ascii() == b"end_header" {
        end = Some((line_start, bytes.len()));
    }
    let (end, body_start) = end.ok_or_else(|| Error::truncated(FMT, "no 'end_header' line"))?;
    let text = std::str::from_utf8(&bytes[..end])
        .map_err(|_| Error::malformed(FMT, "header is not text"))?;
    let mut encoding = None;
    let mut elements: Vec<ElementDef> = Vec::new();
    for (ln, line) in text.lines().enumerate().skip(1) {
        let line_no = ln + 1;
        let w: Vec<&str> = line.split_whitespace().collect();
        let bad = |d: &str| {
            Error::malformed(FMT, format!("header: {d}: '{line}'"))
                .with_element(Element::Line(line_no))
        };
        match w.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                encoding = Some(match w.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLe,
                    Some("binary_big_endian") => Encoding::BinaryBe,
                    _ => return Err(bad("unknown format")),
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) = (w.get(1), w.get(2).and_then(|c| c.parse().ok()))
                else {
                    return Err(bad("bad element line"));
                };
                elements.push(ElementDef {
                    name: name.to_string(),
                    count,
                    props: vec![],
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before any element"))?;
                let p = if w.get(1) == Some(&"list") {
                    match (
                        w.get(2).and_then(|s| Scalar::parse(s)),
                        w.get(3).and_then(|s| Scalar::parse(s)),
                        w.get(4),
                    ) {
                        (Some(count), Some(item), Some(name)) if count.is_integer() => {
                            Property::List {
                                name: name.to_string(),
                                count,
                                item,
                            }
                        }
                        _ => return Err(bad("bad list property")),
                    }
                } else {
                    match (w.get(1).and_then(|s| Scalar::parse(s)), w.get(2)) {
                        (Some(ty), Some(name)) => Property::Scalar {
                            name: name.to_string(),
                            ty,
                        },
                        _ => return Err(bad("bad property")),
                    }
                };
                el.props.push(p);
            }
            Some(_) => return Err(bad("unknown header keyword")),
        }
    }
    let encoding = encoding.ok_or_else(|| Error::malformed(FMT, "header has no 'format' line"))?;
    Ok(Header {
        encoding,
        elements,
        body_start,
    })
}

/// How many times a file's size its polygons' triangles may take (24 bytes each while
/// read), like glTF's and USD's expansion limits. A polygon of n indices fans into n − 2
/// triangles, so 1-byte indices would give 24 bytes per byte of input; triangles and quads
/// as files store them take 1.8–3.4 times the file's size (6 with 1-byte indices, on
/// meshes far below the 16 MiB allowed on top).
const FAN_EXPANSION: usize = 8;

/// The most triangles the polygons of a `len`-byte file may fan into ([`FAN_EXPANSION`],
/// plus 16 MiB for small files).
fn fan_limit(len: usize) -> usize {
    len.saturating_mul(FAN_EXPANSION).saturating_add(16 << 20) / 24
}

/// A cursor over the body that reads scalars in the file's encoding.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    enc: Encoding,
}

impl Body<'_> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn token(&mut self) -> Option<&str> {
        let b = self.bytes;
        while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let s = self.pos;
        while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        (self.pos > s).then(|| std::str::from_utf8(&b[s..self.pos]).unwrap_or(""))
    }

    /// Reads one scalar as f64; `None` at end of data, `Err` on unparsable text.
    fn read(&mut self, ty: Scalar) -> std::result::Result<Option<f64>, String> {
        if self.enc == Encoding::Ascii {
            return match self.token() {
                None => Ok(None),
                Some(t) => t
                    .parse::<f64>()
                    .map(Some)
                    .map_err(|_| format!("'{t}' is not a number")),
            };
        }
        let n = ty.size();
        if self.remaining() < n {
            return Ok(None);
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        let le = self.enc == Encoding::BinaryLe;
        macro_rules! get {
            ($t:ty) => {{
                let a: [u8; std::mem::size_of::<$t>()] =
                    s.try_into().map_err(|_| "short read".to_string())?;
                (if le {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }) as f64
            }};
        }
        Ok(Some(match ty {
            Scalar::I8 => get!(i8),
            Scalar::U8 => get!(u8),
            Scalar::I16 => get!(i16),
            Scalar::U16 => get!(u16),
            Scalar::I32 => get!(i32),
            Scalar::U32 => get!(u32),
            Scalar::F32 => get!(f32),
            Scalar::F64 => get!(f64),
        }))
    }
}

/// Raw PLY contents: positions and triangles (indices unchecked).
pub fn parse(bytes: &[u8]) -> Result<(Vec<Vec3>, Vec<[i64; 3]>)> {
    parse_attributed(bytes).map(|(p, f, _)| (p, f))
}

/// [`parse`], and the vertex element's other scalar properties as float columns (a
/// Blender PLY's `velocity_x/y/z`, any other per-vertex value); normals (`nx ny nz`) are
/// left out, stf recomputes them.
pub fn parse_attributed(
    bytes: &[u8],
) -> Result<(
    Vec<Vec3>,
    Vec<[i64; 3]>,
    crate::mesh::attributes::VertexAttributes,
)> {
    parse_as_stored(bytes).map(|(p, f, a)| (p, f.into_wide(), a))
}

/// A PLY's triangles as read (indices unchecked): 32-bit indices as the file stores them
/// when all faces are in the layout simulators write (`list uchar int` or `uint`), kept
/// narrow so that a million-vertex frame is not widened to `i64` (65 MB) and copied again
/// ([`crate::mesh::TriMesh::from_raw_u32`]); widened otherwise.
#[derive(Debug, PartialEq)]
pub enum FaceList {
    /// 32-bit indices as stored, `i32` when `signed`.
    Stored {
        /// The triangles.
        faces: Vec<[u32; 3]>,
        /// Whether the indices are `int` rather than `uint`.
        signed: bool,
    },
    /// Widened indices.
    Wide(Vec<[i64; 3]>),
}

impl FaceList {
    /// The indices widened to `i64`.
    pub fn into_wide(self) -> Vec<[i64; 3]> {
        match self {
            FaceList::Stored { faces, signed } => widen(&faces, signed),
            FaceList::Wide(w) => w,
        }
    }
}

/// The faces of a PLY as its elements are read: kept as stored while they all are, widened
/// from the first that is not (or the second face element).
#[derive(Debug, Default)]
struct Faces {
    stored: Vec<[u32; 3]>,
    signed: bool,
    wide: Vec<[i64; 3]>,
}

impl Faces {
    fn finish(self) -> FaceList {
        if self.wide.is_empty() {
            FaceList::Stored {
                faces: self.stored,
                signed: self.signed,
            }
        } else {
            FaceList::Wide(self.wide)
        }
    }

    /// The widened list, to append to (what was kept narrow is widened first).
    fn wide(&mut self) -> &mut Vec<[i64; 3]> {
        if !self.stored.is_empty() {
            let mut w = widen(&self.stored, self.signed);
            w.append(&mut self.wide);
            self.wide = w;
            self.stored = Vec::new();
        }
        &mut self.wide
    }

    fn is_empty(&self) -> bool {
        self.stored.is_empty() && self.wide.is_empty()
    }
}

fn widen(faces: &[[u32; 3]], signed: bool) -> Vec<[i64; 3]> {
    faces
        .iter()
        .map(|t| t.map(|v| if signed { (v as i32).into() } else { v.into() }))
        .collect()
}

/// Rejects an element whose declared count the `remaining` bytes of the file (from byte
/// `pos` on) cannot hold, at the smallest possible size of one record, before anything is
/// allocated for it.
fn check_count(el: &ElementDef, encoding: Encoding, remaining: usize, pos: usize) -> Result<()> {
    let min_record: usize = if encoding == Encoding::Ascii {
        // "x " per token; a face list has at least 4 tokens.
        2 * el.props.len().max(1) + if el.name == "face" { 6 } else { 0 }
    } else {
        el.props
            .iter()
            .map(|p| match p {
                Property::Scalar { ty, .. } => ty.size(),
                // A face list holds at least 3 indices; other lists may be empty.
                Property::List { count, item, name }
                    if name == "vertex_indices" || name == "vertex_index" =>
                {
                    count.size() + 3 * item.size()
                }
                Property::List { count, .. } => count.size(),
            })
            .sum::<usize>()
            .max(1)
    };
    if el.count.saturating_mul(min_record as u64) > remaining as u64 + 1 {
        return Err(Error::truncated(
            FMT,
            format!(
                "header declares {} {} records but only {} bytes follow",
                el.count, el.name, remaining
            ),
        )
        .with_element(match el.name.as_str() {
            // The first record that cannot fit.
            "face" => Element::Face(remaining / min_record),
            "vertex" => Element::Vertex(remaining / min_record),
            _ => Element::Byte(pos as u64),
        }));
    }
    Ok(())
}

/// The vertex element's x, y and z properties, and its other scalars (not normals), which
/// become attribute columns: their indices and names.
fn vertex_properties(el: &ElementDef) -> Result<([usize; 3], Vec<usize>, Vec<String>)> {
    let idx = |n: &str| {
        el.props
            .iter()
            .position(|p| matches!(p, Property::Scalar { name, .. } if name == n))
    };
    let (Some(ix), Some(iy), Some(iz)) = (idx("x"), idx("y"), idx("z")) else {
        return Err(Error::malformed(FMT, "vertex element lacks x, y or z"));
    };
    let mut names = Vec::new();
    let extra = el
        .props
        .iter()
        .enumerate()
        .filter_map(|(k, p)| match p {
            Property::Scalar { name, .. }
                if !["x", "y", "z", "nx", "ny", "nz"].contains(&name.as_str()) =>
            {
                names.push(name.clone());
                Some(k)
            }
            _ => None,
        })
        .collect();
    Ok(([ix, iy, iz], extra, names))
}

/// [`parse_attributed`] with the faces as the file stores them ([`FaceList`]).
pub fn parse_as_stored(bytes: &[u8]) -> Result<Parsed> {
    let h = parse_header(bytes)?;
    let mut attrs = crate::mesh::attributes::VertexAttributes::default();
    let mut body = Body {
        bytes,
        pos: h.body_start,
        enc: h.encoding,
    };
    let mut positions: Vec<Vec3> = Vec::new();
    let mut faces = Faces::default();
    let mut saw_vertex = false;
    for el in &h.elements {
        check_count(el, h.encoding, body.remaining(), body.pos)?;
        let count = el.count as usize;
        match el.name.as_str() {
            "vertex" => {
                saw_vertex = true;
                let ([ix, iy, iz], extra, names) = vertex_properties(el)?;
                // Only the last vertex element's properties (a file may repeat it).
                attrs.names = names;
                attrs.columns = (0..extra.len())
                    .map(|_| Vec::with_capacity(count))
                    .collect();
                positions.reserve_exact(count);
                let fast = h.encoding == Encoding::BinaryLe
                    && el
                        .props
                        .iter()
                        .all(|p| matches!(p, Property::Scalar { .. }));
                if fast {
                    read_vertices_le(
                        &mut body,
                        el,
                        [ix, iy, iz],
                        count,
                        &mut positions,
                        (&extra, &mut attrs.columns),
                    )?;
                } else {
                    let mut vals = vec![0f64; el.props.len()];
                    for v in 0..count {
                        for (k, p) in el.props.iter().enumerate() {
                            vals[k] = read_prop(&mut body, p, Element::Vertex(v))?.unwrap_or(0.0);
                        }
                        positions.push(Vec3::new(
                            vals[ix] as f32,
                            vals[iy] as f32,
                            vals[iz] as f32,
                        ));
                        for (c, &k) in attrs.columns.iter_mut().zip(&extra) {
                            c.push(vals[k] as f32);
                        }
                    }
                }
            }
            "face" => {
                let li = el.props.iter().position(|p| {
                    matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index")
                });
                let Some(li) = li else {
                    return Err(Error::malformed(
                        FMT,
                        "face element lacks a vertex_indices list",
                    ));
                };
                // Fast path: the layout simulators write (binary LE, one `list uchar int`).
                if h.encoding == Encoding::BinaryLe && el.props.len() == 1 {
                    if let Property::List {
                        count: Scalar::U8,
                        item: Scalar::I32 | Scalar::U32,
                        ..
                    } = el.props[0]
                    {
                        let signed = matches!(
                            el.props[0],
                            Property::List {
                                item: Scalar::I32,
                                ..
                            }
                        );
                        let mut read = Vec::with_capacity(count);
                        read_faces_le(&mut body, count, &mut read)?;
                        if faces.is_empty() {
                            faces = Faces {
                                stored: read,
                                signed,
                                wide: Vec::new(),
                            };
                        } else {
                            faces.wide().extend(widen(&read, signed));
                        }
                        continue;
                    }
                }
                let faces = faces.wide();
                faces.reserve(count);
                let most = fan_limit(bytes.len());
                let mut poly: Vec<i64> = Vec::with_capacity(8);
                for f in 0..count {
                    for (k, p) in el.props.iter().enumerate() {
                        if k != li {
                            read_prop(&mut body, p, Element::Face(f))?;
                            continue;
                        }
                        let Property::List {
                            count: cty, item, ..
                        } = p
                        else {
                            continue;
                        };
                        let n = read_scalar(&mut body, *cty, Element::Face(f))?;
                        if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                            return Err(Error::malformed(FMT, format!("bad polygon size {n}"))
                                .with_element(Element::Face(f)));
                        }
                        if n < 3.0 {
                            return Err(Error::malformed(
                                FMT,
                                format!("a face needs 3 vertices, it has {n}"),
                            )
                            .with_element(Element::Face(f)));
                        }
                        poly.clear();
                        for _ in 0..n as usize {
                            let x = read_scalar(&mut body, *item, Element::Face(f))?;
                            if x.fract() != 0.0 {
                                return Err(Error::malformed(
                                    FMT,
                                    format!("vertex index {x} is not an integer"),
                                )
                                .with_element(Element::Face(f)));
                            }
                            poly.push(x as i64);
                        }
                        if faces.len() + poly.len() - 2 > most {
                            return Err(Error::malformed(
                                FMT,
                                format!(
                                    "the polygons fan into more than {most} triangles, \
                                     {FAN_EXPANSION} times the file's size"
                                ),
                            )
                            .with_element(Element::Face(f)));
                        }
                        for k in 1..poly.len() - 1 {
                            faces.push([poly[0], poly[k], poly[k + 1]]);
                        }
                    }
                }
            }
            _ => {
                for _ in 0..count {
                    for p in &el.props {
                        let at = Element::Byte(body.pos as u64);
                        read_prop(&mut body, p, at)?;
                    }
                }
            }
        }
    }
    if !saw_vertex {
        return Err(Error::malformed(FMT, "no vertex element"));
    }
    Ok((positions, faces.finish(), attrs))
}

fn read_scalar(body: &mut Body, ty: Scalar, at: Element) -> Result<f64> {
    match body.read(ty) {
        Ok(Some(v)) => Ok(v),
        Ok(None) => Err(Error::truncated(FMT, "data ends early").with_element(at)),
        Err(d) => Err(Error::malformed(FMT, d).with_element(at)),
    }
}

fn read_prop(body: &mut Body, p: &Property, at: Element) -> Result<Option<f64>> {
    match p {
        Property::Scalar { ty, .. } => read_scalar(body, *ty, at).map(Some),
        Property::List { count, item, .. } => {
            let n = read_scalar(body, *count, at)?;
            if !(0.0..=1e6).contains(&n) {
                return Err(Error::malformed(FMT, format!("bad list length {n}")).with_element(at));
            }
            for _ in 0..n as usize {
                read_scalar(body, *item, at)?;
            }
            Ok(None)
        }
    }
}

/// Bytes a streamed read takes from the file at a time ([`read_streamed`]).
pub const STREAM_CHUNK: usize = 1 << 20;

/// The most header bytes a streamed read looks through for `end_header`.
const STREAM_HEADER_MAX: usize = 1 << 20;

/// What a PLY parse gives: positions, faces and the vertex attributes.
type Parsed = (
    Vec<Vec3>,
    FaceList,
    crate::mesh::attributes::VertexAttributes,
);

/// Reads a PLY of `size` bytes from `file` a chunk of `chunk` bytes at a time, when it has
/// the layout simulators write (binary little-endian, a vertex element of scalars, then one
/// face element of a `list uchar int` or `uint`), into what [`parse_as_stored`] gives for
/// its bytes, errors included, without holding the file (66 MB at a million vertices).
/// `Ok(None)` for any other layout, or a file that ends in its header: read it whole. The
/// outer error is the file's (it could not be read, or it is shorter than `size`).
pub fn read_streamed(
    file: &mut impl std::io::Read,
    size: u64,
    chunk: usize,
) -> std::io::Result<Option<Result<Parsed>>> {
    read_streamed_into(file, size, chunk, TriMesh::default())
}

/// [`read_streamed`] into the arrays of `spare`, a mesh no longer needed (whatever its
/// size): frames read one after another reuse memory already mapped (ARCHITECTURE.md
/// D24). The same result.
pub fn read_streamed_into(
    file: &mut impl std::io::Read,
    size: u64,
    chunk: usize,
    spare: TriMesh,
) -> std::io::Result<Option<Result<Parsed>>> {
    let chunk = chunk.clamp(1, 64 << 20);
    let size = usize::try_from(size).unwrap_or(usize::MAX);
    // The header, and whatever of the body came with it (4 KiB at least at a time, so a
    // long header is not parsed again after every byte).
    let mut buf: Vec<u8> = Vec::new();
    let h = loop {
        let got = fill(file, &mut buf, chunk.clamp(4 << 10, 64 << 10))?;
        // Complete when the `end_header` line's newline is in: a prefix ending inside that
        // line, or a file ending there, is read whole.
        if let Ok(h) = parse_header(&buf) {
            if h.body_start > 0 && buf.get(h.body_start - 1) == Some(&b'\n') {
                break h;
            }
        }
        if got == 0 || buf.len() >= STREAM_HEADER_MAX {
            return Ok(None);
        }
    };
    let ([vertex, face], Encoding::BinaryLe) = (&h.elements[..], h.encoding) else {
        return Ok(None);
    };
    let signed = match &face.props[..] {
        [Property::List {
            count: Scalar::U8,
            item: item @ (Scalar::I32 | Scalar::U32),
            name,
        }] if name == "vertex_indices" || name == "vertex_index" => *item == Scalar::I32,
        _ => return Ok(None),
    };
    let simple = |p: &Property| matches!(p, Property::Scalar { .. });
    if vertex.name != "vertex" || face.name != "face" || !vertex.props.iter().all(simple) {
        return Ok(None);
    }
    buf.drain(..h.body_start);
    let mut stream = Stream {
        file,
        buf,
        pos: h.body_start,
        size,
        chunk,
        eof: false,
    };
    let vertices = match stream.vertices(vertex, spare.positions)? {
        Ok(v) => v,
        Err(e) => return Ok(Some(Err(e))),
    };
    let (positions, attrs) = vertices;
    Ok(Some(stream.faces(face, spare.triangles)?.map(|faces| {
        (positions, FaceList::Stored { faces, signed }, attrs)
    })))
}

/// A PLY body read a chunk at a time: `buf` holds the file's bytes from `pos` on. Counts
/// are checked against `size`, the file's length when it was opened; its end is where
/// reading ends (`eof`), should it have changed since.
struct Stream<'a, R> {
    file: &'a mut R,
    buf: Vec<u8>,
    pos: usize,
    size: usize,
    chunk: usize,
    eof: bool,
}

/// Arrays are reserved for at most this many records ahead of reading them: a header's
/// count is checked against the file's size only, and a sparse file can be large.
const RESERVE_MAX: usize = 1 << 24;

impl<R: std::io::Read> Stream<'_, R> {
    fn remaining(&self) -> usize {
        self.size.saturating_sub(self.pos)
    }

    /// Reads up to `want` more bytes into `buf`; whether the file had any.
    fn more(&mut self, want: usize) -> std::io::Result<bool> {
        let got = fill(self.file, &mut self.buf, want)?;
        self.eof |= got == 0;
        Ok(got > 0)
    }

    fn consume(&mut self, n: usize) {
        self.buf.drain(..n);
        self.pos += n;
    }

    /// The vertex element (all scalars), as [`parse_as_stored`] reads it, its positions in
    /// the array of `spare`.
    fn vertices(
        &mut self,
        el: &ElementDef,
        spare: Vec<Vec3>,
    ) -> std::io::Result<Result<(Vec<Vec3>, crate::mesh::attributes::VertexAttributes)>> {
        if let Err(e) = check_count(el, Encoding::BinaryLe, self.remaining(), self.pos) {
            return Ok(Err(e));
        }
        let count = el.count as usize;
        let (xyz, extra, names) = match vertex_properties(el) {
            Ok(v) => v,
            Err(e) => return Ok(Err(e)),
        };
        let ahead = count.min(RESERVE_MAX);
        let mut attrs = crate::mesh::attributes::VertexAttributes {
            names,
            // One column of room each; `vec![…; k]` made the room once (and freed it
            // unused where there are no columns: a 5 MB mapping at 1.35M vertices) and
            // gave the clones none.
            columns: (0..extra.len())
                .map(|_| Vec::with_capacity(ahead))
                .collect(),
        };
        let mut positions = spare;
        positions.clear();
        positions.reserve(ahead);
        let stride: usize = el
            .props
            .iter()
            .map(|p| match p {
                Property::Scalar { ty, .. } => ty.size(),
                Property::List { .. } => 0,
            })
            .sum();
        if self.remaining() < stride * count {
            let v = self.remaining() / stride.max(1);
            return Ok(Err(
                Error::truncated(FMT, "vertex data ends early").with_element(Element::Vertex(v))
            ));
        }
        let per_chunk = (self.chunk / stride.max(1)).max(1);
        let mut done = 0;
        while done < count {
            let k = per_chunk.min(count - done);
            while self.buf.len() < k * stride {
                if !self.more(k * stride - self.buf.len())? {
                    // Shorter than when it was opened.
                    let v = done + self.buf.len() / stride.max(1);
                    return Ok(Err(Error::truncated(FMT, "vertex data ends early")
                        .with_element(Element::Vertex(v))));
                }
            }
            let mut body = Body {
                bytes: &self.buf[..k * stride],
                pos: 0,
                enc: Encoding::BinaryLe,
            };
            let columns = (&extra[..], &mut attrs.columns[..]);
            if let Err(e) = read_vertices_le(&mut body, el, xyz, k, &mut positions, columns) {
                return Ok(Err(e));
            }
            self.consume(k * stride);
            done += k;
        }
        Ok(Ok((positions, attrs)))
    }

    /// The face element (one `list uchar int` or `uint`), as [`parse_as_stored`] reads
    /// it, in the array of `spare`.
    fn faces(
        &mut self,
        el: &ElementDef,
        spare: Vec<[u32; 3]>,
    ) -> std::io::Result<Result<Vec<[u32; 3]>>> {
        if let Err(e) = check_count(el, Encoding::BinaryLe, self.remaining(), self.pos) {
            return Ok(Err(e));
        }
        let count = el.count as usize;
        let mut faces = spare;
        faces.clear();
        faces.reserve(count.min(RESERVE_MAX));
        let mut done = 0;
        while done < count {
            if self.buf.len() < self.chunk && !self.eof {
                self.more(self.chunk)?;
            }
            // Until the file's end is seen, a record `buf` does not hold whole is read on.
            let (used, n) =
                match decode_faces_le(&self.buf, done, count - done, self.eof, &mut faces) {
                    Ok(v) => v,
                    Err(e) => return Ok(Err(e)),
                };
            self.consume(used);
            done += n;
            if n == 0 && done < count {
                self.more(self.chunk)?;
            }
        }
        Ok(Ok(faces))
    }
}

/// Appends up to `want` more bytes of `file` to `buf`; the count read (0 at its end).
fn fill(file: &mut impl std::io::Read, buf: &mut Vec<u8>, want: usize) -> std::io::Result<usize> {
    use std::io::Read;
    // Into the vector's spare room, which `read_to_end` does not zero again.
    buf.reserve(want);
    file.take(want as u64).read_to_end(buf)
}

/// The faces of a `list uchar int` (or `uint`) face element, their indices as stored.
fn read_faces_le(body: &mut Body, count: usize, out: &mut Vec<[u32; 3]>) -> Result<()> {
    let (used, _) = decode_faces_le(&body.bytes[body.pos..], 0, count, true, out)?;
    body.pos += used;
    Ok(())
}

/// Decodes faces `first..first + max` of a `list uchar int` (or `uint`) face element from
/// `b`, their indices as stored. It stops before a record that `b` does not hold whole,
/// unless `b` ends the file (`at_end`), where that record is the truncation error. Returns
/// the bytes and the faces it used.
fn decode_faces_le(
    b: &[u8],
    first: usize,
    max: usize,
    at_end: bool,
    out: &mut Vec<[u32; 3]>,
) -> Result<(usize, usize)> {
    let word = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let early = |f: usize| Error::truncated(FMT, "data ends early").with_element(Element::Face(f));
    // The run of triangles at the start (nearly every face a simulation writes): found
    // first, then decoded in records of 13 bytes cut from the bytes at once, an exact
    // count that `extend` writes without a check per face. The loop below, with its paths
    // for polygons and errors, kept its counters on the stack (31 instructions a face
    // against 11).
    let whole = b[..13 * max.min(b.len() / 13)].chunks_exact(13);
    let done = whole.take_while(|r| r[0] == 3).count();
    out.extend(b[..13 * done].chunks_exact(13).map(|r| {
        let w = |o: usize| u32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]]);
        [w(1), w(5), w(9)]
    }));
    let mut pos = 13 * done;
    for k in done..max {
        let f = first + k;
        // A triangle: one bounds check.
        if let Some(r) = b
            .get(pos..pos + 13)
            .and_then(|r| <&[u8; 13]>::try_from(r).ok())
        {
            if r[0] == 3 {
                let w = |o: usize| u32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]]);
                out.push([w(1), w(5), w(9)]);
                pos += 13;
                continue;
            }
        }
        let Some(&n) = b.get(pos) else {
            return if at_end { Err(early(f)) } else { Ok((pos, k)) };
        };
        let n = n as usize;
        if n < 3 {
            return Err(
                Error::malformed(FMT, format!("a face needs 3 vertices, it has {n}"))
                    .with_element(Element::Face(f)),
            );
        }
        if pos + 1 + 4 * n > b.len() {
            return if at_end { Err(early(f)) } else { Ok((pos, k)) };
        }
        // A polygon, fanned from its first corner.
        let first = word(pos + 1);
        for k in 1..n - 1 {
            out.push([first, word(pos + 1 + 4 * k), word(pos + 5 + 4 * k)]);
        }
        pos += 1 + 4 * n;
    }
    Ok((pos, max))
}

fn read_vertices_le(
    body: &mut Body,
    el: &ElementDef,
    xyz: [usize; 3],
    count: usize,
    out: &mut Vec<Vec3>,
    (extra, columns): (&[usize], &mut [Vec<f32>]),
) -> Result<()> {
    let mut offsets = Vec::with_capacity(el.props.len());
    let mut stride = 0;
    let mut types = Vec::new();
    for p in &el.props {
        if let Property::Scalar { ty, .. } = p {
            offsets.push(stride);
            types.push(*ty);
            stride += ty.size();
        }
    }
    let need = stride * count;
    if body.remaining() < need {
        let v = body.remaining() / stride.max(1);
        return Err(
            Error::truncated(FMT, "vertex data ends early").with_element(Element::Vertex(v))
        );
    }
    let data = &body.bytes[body.pos..body.pos + need];
    let records = || data.chunks_exact(stride);
    let scalar = |rec: &[u8], k: usize| -> f32 {
        let mut b = Body {
            bytes: rec,
            pos: offsets[k],
            enc: Encoding::BinaryLe,
        };
        b.read(types[k]).ok().flatten().unwrap_or(0.0) as f32
    };
    if xyz.iter().all(|&k| types[k] == Scalar::F32) {
        // The common layout: three fixed offsets, no per-property dispatch.
        let [ox, oy, oz] = xyz.map(|k| offsets[k]);
        if oy == ox + 4 && oz == ox + 8 {
            // x, y, z side by side (most writers): one bounds check per record, not twelve
            // (it never fails: a record is the stride, which covers every property).
            let xyz = |r: &[u8]| -> Option<Vec3> {
                let b: &[u8; 12] = r.get(ox..ox + 12)?.try_into().ok()?;
                let f = |k: usize| f32::from_le_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]);
                Some(Vec3::new(f(0), f(4), f(8)))
            };
            out.extend(records().map(|r| xyz(r).unwrap_or(Vec3::ZERO)));
        } else {
            let f = |r: &[u8], o: usize| f32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]]);
            out.extend(records().map(|r| Vec3::new(f(r, ox), f(r, oy), f(r, oz))));
        }
    } else {
        out.extend(
            records().map(|r| Vec3::new(scalar(r, xyz[0]), scalar(r, xyz[1]), scalar(r, xyz[2]))),
        );
    }
    for (c, &k) in columns.iter_mut().zip(extra) {
        c.extend(records().map(|r| scalar(r, k)));
    }
    body.pos += need;
    Ok(())
}

/// Binary little-endian PLY: `float x, y, z` and `list uchar int vertex_indices`, the layout
/// of the real data.
/// Binary little-endian PLY: `x y z` and, when `normals` has one per vertex, `nx ny nz`
/// (Blender's importer then shades smooth), and triangles as `list uchar int`.
/// Columns of `attrs` with one value per vertex follow as `float` properties of their
/// names (names that are not one PLY token, or that are a position or normal, are left
/// out).
pub fn write_binary(
    mesh: &crate::mesh::TriMesh,
    normals: &[glam::Vec3],
    attrs: &crate::mesh::attributes::VertexAttributes,
) -> Vec<u8> {
    let with_normals = !normals.is_empty() && normals.len() == mesh.positions.len();
    let columns: Vec<(&str, &[f32])> = attrs
        .names
        .iter()
        .zip(&attrs.columns)
        .filter(|(n, c)| {
            c.len() == mesh.positions.len()
                && !n.is_empty()
                && n.bytes().all(|b| b.is_ascii_graphic())
                && !["x", "y", "z", "nx", "ny", "nz"].contains(&n.as_str())
        })
        .map(|(n, c)| (n.as_str(), c.as_slice()))
        .collect();
    let extra: String = columns
        .iter()
        .map(|(n, _)| format!("property float {n}\n"))
        .collect();
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by stf\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n{}{extra}element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        if with_normals {
            "property float nx\nproperty float ny\nproperty float nz\n"
        } else {
            ""
        },
        mesh.triangles.len()
    );
    let per_vertex = if with_normals { 24 } else { 12 } + 4 * columns.len();
    let mut out = Vec::with_capacity(
        header.len() + mesh.positions.len() * per_vertex + mesh.triangles.len() * 13,
    );
    out.extend_from_slice(header.as_bytes());
    for (i, p) in mesh.positions.iter().enumerate() {
        for c in p.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
        if with_normals {
            for c in normals[i].to_array() {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        for (_, c) in &columns {
            out.extend_from_slice(&c[i].to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for &i in t {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

/// ASCII PLY (for tests and hand inspection).
pub fn write_ascii(mesh: &crate::mesh::TriMesh) -> Vec<u8> {
    use std::fmt::Write;
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    for p in &mesh.positions {
        let _ = writeln!(s, "{} {} {}", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
    s.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::TriMesh;
    use crate::synth::icosphere;

    fn round_trip(m: &TriMesh, bytes: &[u8]) {
        let (p, f) = parse(bytes).unwrap();
        let (r, _) = TriMesh::from_raw(p, f).unwrap();
        assert_eq!(&r, m);
    }

    #[test]
    fn binary_and_ascii_round_trip() {
        let m = icosphere(0.3, 2);
        round_trip(&m, &write_binary(&m, &[], &Default::default()));
        round_trip(&m, &write_ascii(&m));
    }

    #[test]
    fn big_endian_double_with_extra_properties_and_quads() {
        let mut b = b"ply\r\nformat binary_big_endian 1.0\r\nelement vertex 4\r\nproperty double x\r\nproperty double y\r\nproperty double z\r\nproperty uchar red\r\nelement face 1\r\nproperty uchar flags\r\nproperty list ushort uint vertex_index\r\nelement extra 1\r\nproperty list uchar float stuff\r\nend_header\r\n".to_vec();
        for p in [
            [0.0f64, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ] {
            for c in p {
                b.extend_from_slice(&c.to_be_bytes());
            }
            b.push(255);
        }
        b.push(7);
        b.extend_from_slice(&4u16.to_be_bytes());
        for i in [0u32, 1, 2, 3] {
            b.extend_from_slice(&i.to_be_bytes());
        }
        b.push(1);
        b.extend_from_slice(&1.5f32.to_be_bytes());
        let (p, f) = parse(&b).unwrap();
        assert_eq!(p.len(), 4);
        assert_eq!(p[2], Vec3::new(1.0, 1.0, 0.0));
        assert_eq!(f, vec![[0, 1, 2], [0, 2, 3]]);
        // The extra vertex property is an attribute column.
        let (_, _, a) = parse_attributed(&b).unwrap();
        assert_eq!(a.names, ["red"]);
        assert_eq!(a.columns, [vec![255.0; 4]]);
    }

    #[test]
    fn float_coordinates_at_any_offset_and_in_any_order() {
        // x, y, z side by side after another property (the one-check path), and in
        // another order (the path per coordinate); a quad between two triangles.
        let points = [
            [0.5f32, -1.0, 2.0],
            [3.0, 4.5, -6.0],
            [7.0, 8.0, 9.25],
            [1.0, 2.0, 3.0],
        ];
        for (names, order) in [
            (["nx", "x", "y", "z"], [1, 2, 3]),
            (["x", "y", "z", "nx"], [0, 1, 2]),
            (["y", "nx", "z", "x"], [3, 0, 2]),
        ] {
            let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\n".to_vec();
            for name in names {
                b.extend_from_slice(format!("property float {name}\n").as_bytes());
            }
            b.extend_from_slice(
                b"element face 3\nproperty list uchar int vertex_indices\nend_header\n",
            );
            for p in points {
                let mut record = [-9.0f32; 4];
                for (axis, &slot) in order.iter().enumerate() {
                    record[slot] = p[axis];
                }
                for c in record {
                    b.extend_from_slice(&c.to_le_bytes());
                }
            }
            for face in [&[0u32, 1, 2][..], &[0, 1, 2, 3], &[3, 2, 1]] {
                b.push(face.len() as u8);
                for i in face {
                    b.extend_from_slice(&i.to_le_bytes());
                }
            }
            let (p, f) = parse(&b).unwrap();
            let expected: Vec<Vec3> = points.iter().map(|&p| Vec3::from_array(p)).collect();
            assert_eq!(p, expected, "{names:?}");
            assert_eq!(
                f,
                vec![[0, 1, 2], [0, 1, 2], [0, 2, 3], [3, 2, 1]],
                "{names:?}"
            );
        }
    }

    #[test]
    fn faces_kept_as_stored_are_the_widened_ones() {
        // Binary LE `list uchar int` faces (a triangle, a quad, a negative index) in one
        // element, then in two (the second widens the first): the stored list is the
        // widened one, bit for bit.
        let face = |b: &mut Vec<u8>, idx: &[i32]| {
            b.push(idx.len() as u8);
            for i in idx {
                b.extend_from_slice(&i.to_le_bytes());
            }
        };
        for (elements, ty) in [(1, "int"), (2, "int"), (1, "uint")] {
            let mut b = String::from("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n");
            let counts: &[usize] = if elements == 1 { &[3] } else { &[1, 2] };
            for c in counts {
                b += &format!("element face {c}\nproperty list uchar {ty} vertex_indices\n");
            }
            b += "end_header\n";
            let mut b = b.into_bytes();
            for k in 0..12 {
                b.extend_from_slice(&(k as f32).to_le_bytes());
            }
            face(&mut b, &[0, 1, 2]);
            face(&mut b, &[0, 1, 2, 3]);
            face(&mut b, &[3, -1, 0]);
            let (_, stored, _) = parse_as_stored(&b).unwrap();
            let wide = parse(&b).unwrap().1;
            let signed = ty == "int";
            let last = if signed { -1 } else { u32::MAX as i64 };
            assert_eq!(wide, vec![[0, 1, 2], [0, 1, 2], [0, 2, 3], [3, last, 0]]);
            match stored {
                FaceList::Stored { faces, signed: s } => {
                    assert_eq!(elements, 1);
                    assert_eq!(s, signed);
                    assert_eq!(widen(&faces, s), wide);
                }
                FaceList::Wide(w) => {
                    assert_eq!(elements, 2);
                    assert_eq!(w, wide);
                }
            }
        }
    }

    /// [`read_streamed`] of `bytes` in chunks of `chunk` bytes.
    fn streamed(bytes: &[u8], chunk: usize) -> Option<Result<Parsed>> {
        read_streamed(&mut &bytes[..], bytes.len() as u64, chunk).unwrap()
    }

    /// Whether two parses give the same arrays, or errors of the same kind and element.
    fn same(a: &Result<Parsed>, b: &Result<Parsed>) -> bool {
        let bits = |p: &[Vec3]| {
            p.iter()
                .map(|v| v.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        match (a, b) {
            (Ok((pa, fa, aa)), Ok((pb, fb, ab))) => bits(pa) == bits(pb) && fa == fb && aa == ab,
            (Err(ea), Err(eb)) => {
                format!("{:?}", ea.kind) == format!("{:?}", eb.kind) && ea.element == eb.element
            }
            _ => false,
        }
    }

    #[test]
    fn a_streamed_read_gives_what_the_whole_file_gives() {
        // A sphere with velocities and normals, a quad and a triangle with `uint`
        // indices, in chunks from one byte (every record split) to more than the file.
        let m = icosphere(0.3, 2);
        let n = m.positions.len();
        let attrs = crate::mesh::attributes::VertexAttributes {
            names: vec![
                "velocity_x".into(),
                "velocity_y".into(),
                "velocity_z".into(),
            ],
            columns: (0..3)
                .map(|c| (0..n).map(|i| (i * 3 + c) as f32 * 0.5).collect())
                .collect(),
        };
        let normals = m
            .positions
            .iter()
            .map(|p| p.normalize())
            .collect::<Vec<_>>();
        let sphere = write_binary(&m, &normals, &attrs);
        let mut quad = b"ply\r\nformat binary_little_endian 1.0\r\nelement vertex 4\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\nelement face 2\r\nproperty list uchar uint vertex_indices\r\nend_header\r\n".to_vec();
        for k in 0..12 {
            quad.extend_from_slice(&(k as f32).to_le_bytes());
        }
        quad.push(4);
        for i in [0u32, 1, 2, 3] {
            quad.extend_from_slice(&i.to_le_bytes());
        }
        quad.push(3);
        for i in [3u32, 2, 1] {
            quad.extend_from_slice(&i.to_le_bytes());
        }
        for bytes in [&sphere, &quad] {
            let whole = parse_as_stored(bytes);
            assert!(whole.is_ok());
            for chunk in [1, 5, 13, 64, 4096, 1 << 20] {
                let s = streamed(bytes, chunk).expect("the simulators' layout");
                assert!(same(&s, &whole), "chunk {chunk}");
            }
        }
        // Other layouts are left to the whole read.
        assert!(streamed(&write_ascii(&m), 64).is_none());
    }

    #[test]
    fn reading_into_another_meshs_arrays_gives_the_same_arrays() {
        let big = icosphere(1.0, 4);
        let small = icosphere(0.5, 1);
        let (b, s) = (
            write_binary(&big, &[], &Default::default()),
            write_binary(&small, &[], &Default::default()),
        );
        // Small into large arrays, large into small ones, and a cut file's error.
        for (bytes, spare) in [(&s, &big), (&b, &small), (&b, &big)] {
            let spare = spare.clone();
            let room = spare.triangles.capacity();
            for chunk in [64, 1 << 20] {
                let into =
                    read_streamed_into(&mut &bytes[..], bytes.len() as u64, chunk, spare.clone());
                let into = into.unwrap().unwrap();
                assert!(same(&into, &parse_as_stored(bytes)), "chunk {chunk}");
                if let Ok((_, FaceList::Stored { faces, .. }, _)) = &into {
                    assert!(faces.capacity() >= room);
                }
            }
            let cut = &bytes[..bytes.len() - 5];
            let into = read_streamed_into(&mut &cut[..], cut.len() as u64, 64, spare);
            assert!(same(&into.unwrap().unwrap(), &parse_as_stored(cut)));
        }
    }

    #[test]
    fn every_truncation_streamed_is_the_whole_read_s_error() {
        let m = icosphere(0.3, 1);
        let bytes = write_binary(&m, &[], &Default::default());
        let mut checked = 0;
        for len in 0..bytes.len() {
            let cut = &bytes[..len];
            for chunk in [7, 100] {
                if let Some(s) = streamed(cut, chunk) {
                    assert!(
                        same(&s, &parse_as_stored(cut)),
                        "{len} bytes, chunk {chunk}"
                    );
                    assert!(s.is_err(), "{len} bytes");
                    checked += 1;
                }
            }
        }
        // A file shorter than its size when opened (cut while read) ends in the same
        // truncation errors, not in a read error.
        for len in [bytes.len() - 1, bytes.len() / 2] {
            let cut = &bytes[..len];
            let s = read_streamed(&mut &cut[..], bytes.len() as u64, 64).unwrap();
            let truncated = |e: &Error| matches!(e.kind, crate::error::ErrorKind::Truncated { .. });
            assert!(
                matches!(&s, Some(Err(e)) if truncated(e)),
                "{len} bytes: {s:?}"
            );
        }
        // Every cut past the header is streamed.
        let header = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        assert_eq!(checked, 2 * (bytes.len() - header));
    }

    #[test]
    fn a_repeated_vertex_element_keeps_names_and_columns_aligned() {
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty float a\nproperty float b\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty float vx\nproperty float vy\nproperty float vz\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 1 2\n0 0 0 1 1 1\n1 0 0 2 2 2\n0 1 0 3 3 3\n3 1 2 3\n";
        if let Ok((_, _, a)) = parse_attributed(text.as_bytes()) {
            assert_eq!(a.names.len(), a.columns.len());
            let _ = a.velocities();
        }
    }

    #[test]
    fn vertex_attributes_round_trip_bit_for_bit_in_both_paths() {
        use crate::mesh::attributes::VertexAttributes;
        let m = icosphere(1.0, 1);
        let n = m.positions.len();
        let attrs = VertexAttributes {
            names: ["velocity_x", "velocity_y", "velocity_z", "age"]
                .map(String::from)
                .to_vec(),
            columns: vec![
                m.positions.iter().map(|p| p.x * 0.1).collect(),
                m.positions.iter().map(|p| p.y / 3.0).collect(),
                vec![-9.81; n],
                (0..n).map(|i| i as f32 + 0.5).collect(),
            ],
        };
        let normals = vec![Vec3::Z; n];
        // Binary LE, all scalars: the fast path.
        let bytes = write_binary(&m, &normals, &attrs);
        let (p, _, back) = parse_attributed(&bytes).unwrap();
        assert_eq!(p, m.positions);
        assert_eq!(
            back, attrs,
            "normals are not attributes; the rest comes back exactly"
        );
        // The same file in ASCII: the general path.
        let text = String::from_utf8(write_ascii(&m)).unwrap();
        let header_end = text.find("end_header\n").unwrap();
        let mut ascii = text[..header_end].replace(
            "property float z\n",
            "property float z\nproperty float velocity_x\nproperty float velocity_y\nproperty float velocity_z\nproperty float age\n",
        );
        ascii.push_str("end_header\n");
        let body: Vec<&str> = text[header_end + 11..].lines().collect();
        for (i, line) in body.iter().enumerate() {
            ascii.push_str(line);
            if i < n {
                for c in &attrs.columns {
                    ascii.push_str(&format!(" {:?}", c[i]));
                }
            }
            ascii.push('\n');
        }
        let (_, _, back) = parse_attributed(ascii.as_bytes()).unwrap();
        assert_eq!(back, attrs);
    }

    /// Velocities are checked as positions are where they are read to be carried, by both
    /// readers (the file streamed and held whole), and not where they are dropped; other
    /// columns are the file's own values and are carried as they are.
    #[test]
    fn velocities_that_are_not_finite_or_far_are_refused_where_the_file_is_read() {
        use crate::mesh::attributes::VertexAttributes;
        let m = icosphere(1.0, 1);
        let n = m.positions.len();
        let attrs = |vy: f32, age: f32| VertexAttributes {
            names: ["velocity_x", "velocity_y", "velocity_z", "age"]
                .map(String::from)
                .to_vec(),
            columns: vec![
                vec![0.5; n],
                (0..n).map(|i| if i == 7 { vy } else { 1.0 }).collect(),
                vec![-9.81; n],
                (0..n).map(|i| if i == 3 { age } else { 0.0 }).collect(),
            ],
        };
        let dir = std::env::temp_dir().join(format!("stf-ply-velocities-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("frame_0012.ply");
        let opts = crate::io::ReadOptions::default();
        for bad in [f32::NAN, f32::INFINITY, -1e30, 2e9] {
            let bytes = write_binary(&m, &[], &attrs(bad, 0.0));
            std::fs::write(&path, &bytes).unwrap();
            let streamed = crate::io::read_mesh_attributed(&path, &opts).unwrap_err();
            let whole = crate::io::parse_mesh_attributed(&bytes, &path, &opts).unwrap_err();
            for e in [streamed, whole] {
                let s = e.to_string();
                assert!(
                    s.contains("frame_0012.ply")
                        && s.contains("vertex 7")
                        && s.contains("velocity"),
                    "{s}"
                );
            }
            // A read that drops the attributes (extraction, welding) does not look at them.
            assert!(crate::io::read_mesh(&path, &opts).is_ok());
            let welded = crate::io::ReadOptions {
                weld_eps: 1e-6,
                ..opts
            };
            assert!(crate::io::read_mesh_attributed(&path, &welded).is_ok());
        }
        // A NaN age and the largest velocity accepted are read as they are.
        let good = attrs(1e9, f32::NAN);
        std::fs::write(&path, write_binary(&m, &[], &good)).unwrap();
        let (_, _, back) = crate::io::read_mesh_attributed(&path, &opts).unwrap();
        assert_eq!(back.columns[1][7], 1e9);
        assert!(back.columns[3][3].is_nan());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let m = icosphere(1.0, 0);
        let bytes = write_binary(&m, &[], &Default::default());
        for len in 0..bytes.len() {
            let r = parse(&bytes[..len]).and_then(|(p, f)| TriMesh::from_raw(p, f));
            assert!(r.is_err(), "prefix of {len} bytes was accepted");
        }
        // A text file cut inside its last number can still be a valid file; it must
        // never panic.
        let text = write_ascii(&m);
        for len in 0..text.len() {
            let _ = parse(&text[..len]).and_then(|(p, f)| TriMesh::from_raw(p, f));
        }
    }

    #[test]
    fn truncated_binary_names_the_face() {
        let m = icosphere(1.0, 1);
        let b = write_binary(&m, &[], &Default::default());
        let e = parse(&b[..b.len() - 20]).unwrap_err();
        assert!(
            matches!(e.kind, crate::error::ErrorKind::Truncated { .. }),
            "{e}"
        );
        assert!(matches!(e.element, Some(Element::Face(_))), "{e}");
    }

    #[test]
    fn hostile_counts_are_rejected_before_allocation() {
        let b = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        assert!(parse(b).is_err());
        let b = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0\xff\xff\xff\xff";
        assert!(parse(b).is_err());
    }

    #[test]
    fn the_header_ends_at_the_end_header_line_only() {
        let m = icosphere(0.3, 1);
        let b = write_binary(&m, &[], &Default::default());
        let mut tricky =
            b"ply\ncomment end_header is in this comment\nobj_info xend_header\n".to_vec();
        tricky.extend_from_slice(&b[4..]);
        round_trip(&m, &tricky);
        // CRLF line ends and trailing blanks on the end line.
        let text = String::from_utf8(write_ascii(&m)).unwrap();
        let crlf = text.replacen("end_header\n", "end_header  \r\n", 1);
        round_trip(&m, crlf.as_bytes());
    }

    #[test]
    fn malformed_headers() {
        assert!(parse(b"").is_err());
        assert!(parse(b"obj\n").is_err());
        assert!(parse(
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n"
        )
        .is_err());
        assert!(parse(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 nope 0\n").is_err());
    }

    /// Polygons of 1-byte indices fan into 24 bytes of triangles per byte of file: beyond
    /// 8 times the file's size (and 16 MiB) they are refused, naming the face.
    #[test]
    fn polygons_fanning_into_far_more_than_the_file_are_refused() {
        let n: u32 = 1_000_000;
        let file = |faces: usize| {
            let mut b = format!(
                "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
                 property float y\nproperty float z\nelement face {faces}\n\
                 property list uint uchar vertex_indices\nend_header\n"
            )
            .into_bytes();
            for c in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
                b.extend_from_slice(&c.to_le_bytes());
            }
            for _ in 0..faces {
                b.extend_from_slice(&n.to_le_bytes());
                b.extend((0..n).map(|k| (k % 3) as u8));
            }
            b
        };
        let e = parse_as_stored(&file(3)).unwrap_err();
        assert!(e.to_string().contains("fan into"), "{e}");
        assert_eq!(e.element, Some(Element::Face(1)), "{e}");
        // One such polygon is within the bound.
        assert!(parse_as_stored(&file(1)).is_ok());
    }
}
