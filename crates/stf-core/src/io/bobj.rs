//! Mantaflow's `.bobj.gz` mesh cache (Blender's liquid mesh cache) and the domain config
//! that maps it to world space.
//!
//! # The mesh file
//!
//! `cache/mesh/fluid_mesh_NNNN.bobj.gz` is one gzip stream (Mantaflow's `writeBobj`,
//! `source/fileio/iomeshes.cpp`), little-endian, without header or magic:
//!
//! | field | type |
//! | --- | --- |
//! | `nv` | `i32` |
//! | positions | `nv × f32[3]` |
//! | `nn` (equal to `nv`) | `i32` |
//! | normals | `nn × f32[3]` |
//! | `nt` | `i32` |
//! | triangles | `nt × i32[3]`, 0-based |
//!
//! and nothing after. Positions are in Mantaflow's unit cube: grid coordinates shifted by
//! half the grid and divided by its largest dimension. Blender ignores the stored normals
//! and recomputes them; [`parse`] returns them anyway.
//!
//! # The domain config
//!
//! `cache/config/config_NNNN.uni` (Blender's `MANTA::writeConfiguration`,
//! `intern/mantaflow/intern/MANTA_main.cpp`) is a gzip stream of a 204-byte little-endian
//! struct: `active_fields i32` at 0, `res i32[3]` at 4, `dx f32` at 16, `dt f32` at 20,
//! `p0 f32[3]` at 24, `p1 f32[3]` at 36, `dp0 f32[3]` at 48, `shift i32[3]` at 60,
//! `obj_shift_f f32[3]` at 72, `obmat f32[16]` (column-major) at 84, `base_res i32[3]` at
//! 148, `res_min i32[3]` at 160, `res_max i32[3]` at 172, `active_color f32[3]` at 184,
//! `time_total f32` at 196 and the cache id `"C01\0"` at 200. Blender's
//! `create_liquid_geometry` (`blenkernel/intern/fluid.cc`) maps a file position `V` with
//! it, and so does [`DomainConfig::to_world`]:
//!
//! ```text
//! S        = column norms of obmat's 3×3 (the object's scale)
//! size     = (p1 − p0) / base_res · S · (res_max − res_min)
//! local    = V · (max(size) / S) + (p0 + p1) / 2
//! world    = obmat · [local, 1]
//! ```
//!
//! # References
//!
//! Mantaflow's `writeBobj`/`readBobj` (`source/fileio/iomeshes.cpp`); Blender's
//! `MANTA::writeConfiguration` and `MANTA::readConfiguration`
//! (`intern/mantaflow/intern/MANTA_main.cpp`) and `create_liquid_geometry`
//! (`source/blender/blenkernel/intern/fluid.cc`). The test compares Blender 5.0.1's own
//! evaluation of a baked cache with this reader.
//!
//! # Boundaries
//!
//! Decompression stops at [`MAX_DECOMPRESSED_BYTES`] or [`MAX_EXPANSION`] times the
//! compressed size, whichever is smaller (a gzip bomb is an error, not an allocation).
//! Counts are checked against the bytes that follow before anything is reserved; a
//! negative count, a count larger than its data, `nn ≠ nv` and trailing bytes are errors
//! naming the byte offset in the decompressed stream. Vortex-sheet meshes, which append
//! tagged blocks after the triangles, are therefore refused; liquid meshes never have
//! them. Face indices are checked later, by [`crate::mesh::TriMesh::from_raw`].

use std::io::Read;
use std::path::{Path, PathBuf};

use flate2::read::MultiGzDecoder;
use glam::{DMat4, DVec3, Mat4, Vec3};

use crate::error::{Element, Error, ErrorKind, Result};

const FMT: &str = "bobj";
const CONFIG_FMT: &str = "Mantaflow config";

/// The largest decompressed mesh accepted (4 GiB).
pub const MAX_DECOMPRESSED_BYTES: u64 = 4 << 30;
/// How many times its compressed size a stream may expand to. Deflate cannot exceed about
/// 1032:1, and real meshes compress about 3:1.
pub const MAX_EXPANSION: u64 = 1000;
/// The size of the decompressed domain config.
const CONFIG_BYTES: usize = 204;
/// The largest config file read from disk.
const MAX_CONFIG_FILE_BYTES: u64 = 64 << 10;

/// The contents of one `.bobj.gz` file, in cache coordinates.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BobjMesh {
    /// Vertex positions in Mantaflow's unit cube (see the module docs); map them with
    /// [`DomainConfig::to_world`].
    pub positions: Vec<Vec3>,
    /// One per vertex, as Mantaflow wrote them (Blender recomputes its own).
    pub normals: Vec<Vec3>,
    /// Vertex indices as stored, unchecked.
    pub triangles: Vec<[i64; 3]>,
}

/// The fields of Blender's domain config that place the cache in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DomainConfig {
    /// The domain's lower corner in object space.
    pub p0: Vec3,
    /// The domain's upper corner in object space, above [`p0`](Self::p0) on every axis in a
    /// config accepted by [`parse_config`].
    pub p1: Vec3,
    /// The resolution of the whole domain.
    pub base_res: [i32; 3],
    /// The active (adaptive-domain) cell range: its first cell on each axis.
    pub res_min: [i32; 3],
    /// The end of the active cell range on each axis, excluded (`res_max − res_min` cells
    /// are active), above [`res_min`](Self::res_min) in a config accepted by
    /// [`parse_config`].
    pub res_max: [i32; 3],
    /// The domain object's world matrix.
    pub obmat: Mat4,
}

/// Decompresses a gzip stream (concatenated members allowed) of at most `limit` bytes.
fn gunzip_bounded(gz: &[u8], limit: u64, fmt: &'static str) -> Result<Vec<u8>> {
    if !gz.starts_with(&[0x1f, 0x8b]) {
        return Err(Error::malformed(fmt, "not a gzip stream (no 1f 8b magic)")
            .with_element(Element::Byte(0)));
    }
    let mut out = Vec::new();
    MultiGzDecoder::new(gz)
        .take(limit.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => {
                Error::truncated(fmt, format!("the gzip stream ends early: {e}"))
            }
            _ => Error::malformed(fmt, format!("bad gzip stream: {e}")),
        })?;
    if out.len() as u64 > limit {
        return Err(Error::malformed(
            fmt,
            format!(
                "{} compressed bytes expand to more than {limit} bytes: refused as a gzip bomb",
                gz.len()
            ),
        ));
    }
    Ok(out)
}

/// The decompression bound for a stream of `compressed` bytes.
fn expansion_limit(compressed: usize) -> u64 {
    (compressed as u64)
        .saturating_mul(MAX_EXPANSION)
        .min(MAX_DECOMPRESSED_BYTES)
}

/// A cursor over the decompressed mesh.
struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn i32(&mut self, what: &str) -> Result<i32> {
        let at = self.pos;
        let word = self
            .b
            .get(at..at + 4)
            .and_then(|s| <[u8; 4]>::try_from(s).ok())
            .ok_or_else(|| {
                Error::truncated(FMT, format!("the data ends before the {what}"))
                    .with_element(Element::Byte(at as u64))
            })?;
        self.pos += 4;
        Ok(i32::from_le_bytes(word))
    }

    /// Reads a count of 12-byte records and returns them, checked against the bytes left.
    fn records(&mut self, what: &str) -> Result<&[u8]> {
        let at = self.pos as u64;
        let n = self.i32(&format!("{what} count"))?;
        if n < 0 {
            return Err(Error::malformed(FMT, format!("negative {what} count {n}"))
                .with_element(Element::Byte(at)));
        }
        let need = (n as usize).saturating_mul(12);
        let left = self.b.len() - self.pos;
        if need > left {
            return Err(Error::truncated(
                FMT,
                format!("{n} {what}s need {need} bytes but {left} follow"),
            )
            .with_element(Element::Byte(at)));
        }
        let s = &self.b[self.pos..self.pos + need];
        self.pos += need;
        Ok(s)
    }
}

fn vec3s(records: &[u8]) -> Vec<Vec3> {
    records
        .chunks_exact(12)
        .map(|r| {
            let f = |k: usize| f32::from_le_bytes([r[k], r[k + 1], r[k + 2], r[k + 3]]);
            Vec3::new(f(0), f(4), f(8))
        })
        .collect()
}

/// Parses a `.bobj.gz` file (the gzip stream as stored on disk).
pub fn parse(gz_bytes: &[u8]) -> Result<BobjMesh> {
    let data = gunzip_bounded(gz_bytes, expansion_limit(gz_bytes.len()), FMT)?;
    parse_decompressed(&data)
}

/// Parses the decompressed mesh layout.
fn parse_decompressed(data: &[u8]) -> Result<BobjMesh> {
    let mut r = Reader { b: data, pos: 0 };
    let positions = vec3s(r.records("vertex")?);
    let normals_at = r.pos as u64;
    let normals = vec3s(r.records("normal")?);
    if normals.len() != positions.len() {
        return Err(Error::malformed(
            FMT,
            format!(
                "{} normals for {} vertices (Mantaflow writes one per vertex)",
                normals.len(),
                positions.len()
            ),
        )
        .with_element(Element::Byte(normals_at)));
    }
    let triangles = r
        .records("triangle")?
        .chunks_exact(12)
        .map(|t| {
            let i = |k: usize| i32::from_le_bytes([t[k], t[k + 1], t[k + 2], t[k + 3]]) as i64;
            [i(0), i(4), i(8)]
        })
        .collect();
    if r.pos != data.len() {
        return Err(Error::malformed(
            FMT,
            format!(
                "{} bytes follow the triangles (a liquid mesh ends there)",
                data.len() - r.pos
            ),
        )
        .with_element(Element::Byte(r.pos as u64)));
    }
    Ok(BobjMesh {
        positions,
        normals,
        triangles,
    })
}

/// Parses a domain config (`config_NNNN.uni`, the gzip stream as stored on disk).
pub fn parse_config(gz_bytes: &[u8]) -> Result<DomainConfig> {
    let b = gunzip_bounded(gz_bytes, CONFIG_BYTES as u64 * 4, CONFIG_FMT)?;
    if b.len() != CONFIG_BYTES {
        return Err(Error::malformed(
            CONFIG_FMT,
            format!("{} bytes, expected {CONFIG_BYTES}", b.len()),
        ));
    }
    let id = &b[200..204];
    if id != b"C01\0" && id != [0; 4] {
        return Err(Error::new(ErrorKind::Unsupported(format!(
            "Mantaflow config cache id '{}' (expected C01)",
            crate::error::one_line(&String::from_utf8_lossy(id), 8)
        ))));
    }
    let word = |o: usize| [b[o], b[o + 1], b[o + 2], b[o + 3]];
    let f = |o: usize| f32::from_le_bytes(word(o));
    let i = |o: usize| i32::from_le_bytes(word(o));
    let v3 = |o: usize| Vec3::new(f(o), f(o + 4), f(o + 8));
    let i3 = |o: usize| [i(o), i(o + 4), i(o + 8)];
    let mut m = [0f32; 16];
    for (k, x) in m.iter_mut().enumerate() {
        *x = f(84 + 4 * k);
    }
    let cfg = DomainConfig {
        p0: v3(24),
        p1: v3(36),
        base_res: i3(148),
        res_min: i3(160),
        res_max: i3(172),
        obmat: Mat4::from_cols_array(&m),
    };
    let bad = |field: &str, at: u64| {
        Error::malformed(CONFIG_FMT, format!("bad {field}")).with_element(Element::Byte(at))
    };
    if !cfg.p0.is_finite() {
        return Err(bad("domain corner p0 (not finite)", 24));
    }
    if !cfg.p1.is_finite() || cfg.p1.cmple(cfg.p0).any() {
        return Err(bad("domain corner p1 (not finite or not above p0)", 36));
    }
    if !cfg.obmat.is_finite() {
        return Err(bad("object matrix (not finite)", 84));
    }
    if cfg.base_res.iter().any(|&r| r <= 0) {
        return Err(bad("base resolution (not positive)", 148));
    }
    if (0..3).any(|k| cfg.res_max[k] <= cfg.res_min[k]) {
        return Err(bad("active range (res_max not above res_min)", 172));
    }
    let map = cfg.world_map();
    if !(map.scale.is_finite() && map.scale.cmpgt(DVec3::ZERO).all() && map.offset.is_finite()) {
        return Err(bad("object matrix (a zero or infinite scale)", 84));
    }
    Ok(cfg)
}

/// [`DomainConfig::to_world`] with its constants computed once, in f64.
struct WorldMap {
    scale: DVec3,
    offset: DVec3,
    obmat: DMat4,
}

impl WorldMap {
    fn apply(&self, v: Vec3) -> Vec3 {
        let local = v.as_dvec3() * self.scale + self.offset;
        self.obmat.transform_point3(local).as_vec3()
    }
}

impl DomainConfig {
    fn world_map(&self) -> WorldMap {
        let obmat = self.obmat.as_dmat4();
        let s = DVec3::new(
            obmat.x_axis.truncate().length(),
            obmat.y_axis.truncate().length(),
            obmat.z_axis.truncate().length(),
        );
        let as_d = |r: [i32; 3]| DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64);
        let (p0, p1) = (self.p0.as_dvec3(), self.p1.as_dvec3());
        let cell = (p1 - p0) / as_d(self.base_res);
        let size = cell * s * (as_d(self.res_max) - as_d(self.res_min));
        WorldMap {
            scale: DVec3::splat(size.max_element()) / s,
            offset: 0.5 * (p0 + p1),
            obmat,
        }
    }

    /// Maps a position from cache coordinates to world space, as Blender does.
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.world_map().apply(v)
    }
}

/// The config that belongs to a mesh file: `.../cache/mesh/fluid_mesh_0001.bobj.gz` has
/// `.../cache/config/config_0001.uni`. `None` when the name has no frame number or the
/// file does not exist.
pub fn config_for(mesh_path: &Path) -> Option<PathBuf> {
    let name = mesh_path.file_name()?.to_str()?;
    let stem = name.strip_suffix(".bobj.gz")?;
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    if digits == 0 {
        return None;
    }
    let number = &stem[stem.len() - digits..];
    let cache = mesh_path.parent()?.parent()?;
    let p = cache.join("config").join(format!("config_{number}.uni"));
    p.is_file().then_some(p)
}

/// Reads a `.bobj.gz` file and maps it to world space with its config when one is found
/// ([`config_for`]). Returns positions, triangles and whether they were mapped; unmapped
/// positions stay in cache coordinates.
pub fn read_world(path: &Path) -> Result<(Vec<Vec3>, Vec<[i64; 3]>, bool)> {
    let bytes = super::file::read_bounded(path, super::file::MAX_MESH_BYTES, "the mesh file")?;
    parse_world_mapped(&bytes, path)
}

/// [`parse`] of the bytes of the file `path`, mapped to world space with its config when
/// one is found ([`config_for`]): positions and triangles.
pub fn parse_world(gz_bytes: &[u8], path: &Path) -> Result<(Vec<Vec3>, Vec<[i64; 3]>)> {
    parse_world_mapped(gz_bytes, path).map(|(p, t, _)| (p, t))
}

fn parse_world_mapped(gz_bytes: &[u8], path: &Path) -> Result<(Vec<Vec3>, Vec<[i64; 3]>, bool)> {
    let mesh = parse(gz_bytes).map_err(|e| e.with_path(path))?;
    let Some(cfg_path) = config_for(path) else {
        return Ok((mesh.positions, mesh.triangles, false));
    };
    let cfg_bytes = super::file::read_bounded(&cfg_path, MAX_CONFIG_FILE_BYTES, "the config")?;
    let map = parse_config(&cfg_bytes)
        .map_err(|e| e.with_path(&cfg_path))?
        .world_map();
    let mut positions = mesh.positions;
    for p in &mut positions {
        *p = map.apply(*p);
    }
    Ok((positions, mesh.triangles, true))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::TriMesh;
    use flate2::write::GzEncoder;
    use std::io::Write;

    fn gz(raw: &[u8]) -> Vec<u8> {
        let mut e = GzEncoder::new(Vec::new(), flate2::Compression::default());
        e.write_all(raw).unwrap();
        e.finish().unwrap()
    }

    /// The decompressed bobj layout of the given arrays.
    fn raw_bobj(v: &[[f32; 3]], n: &[[f32; 3]], t: &[[i32; 3]]) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&(v.len() as i32).to_le_bytes());
        v.iter()
            .flatten()
            .for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
        b.extend_from_slice(&(n.len() as i32).to_le_bytes());
        n.iter()
            .flatten()
            .for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
        b.extend_from_slice(&(t.len() as i32).to_le_bytes());
        t.iter()
            .flatten()
            .for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
        b
    }

    const TET_V: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [0.25, 0.0, 0.0],
        [0.0, 0.25, 0.0],
        [0.0, 0.0, -0.25],
    ];
    const TET_T: [[i32; 3]; 4] = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];

    fn tet() -> Vec<u8> {
        raw_bobj(&TET_V, &TET_V, &TET_T)
    }

    /// The real-data folder (see `tests/common/mod.rs`), or `None` with a message.
    fn mantaflow_cache() -> Option<PathBuf> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let (data, required) = match std::env::var_os("STF_DATA") {
            Some(p) => (root.join(p), true),
            None => (root.join("../shared/data"), false),
        };
        let dir = data.join("mantaflow_cache");
        if dir.is_dir() {
            return Some(dir);
        }
        assert!(!required, "STF_DATA is set but {} is absent", dir.display());
        eprintln!(
            "skipping: {} not found and STF_DATA is unset",
            dir.display()
        );
        None
    }

    #[test]
    fn synthetic_mesh_parses() {
        let m = parse(&gz(&tet())).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.normals.len(), 4);
        assert_eq!(m.positions[3], Vec3::new(0.0, 0.0, -0.25));
        assert_eq!(m.triangles[3], [1, 2, 3]);
        let (tm, _) = TriMesh::from_raw(m.positions, m.triangles).unwrap();
        assert_eq!(tm.triangles.len(), 4);
        // An empty frame (no liquid) is a valid file with nothing in it.
        let empty = parse(&gz(&raw_bobj(&[], &[], &[]))).unwrap();
        assert!(empty.positions.is_empty() && empty.triangles.is_empty());
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let raw = tet();
        for len in 0..raw.len() {
            let e = parse(&gz(&raw[..len])).unwrap_err();
            assert!(matches!(e.kind, ErrorKind::Truncated { .. }), "{len}: {e}");
            assert!(matches!(e.element, Some(Element::Byte(_))), "{len}: {e}");
        }
        // Cutting the gzip stream itself, header, deflate data or trailer.
        let z = gz(&raw);
        for len in 0..z.len() {
            assert!(
                parse(&z[..len]).is_err(),
                "gzip prefix of {len} bytes accepted"
            );
        }
    }

    #[test]
    fn bad_counts_name_the_byte() {
        // A vertex count larger than its data.
        let mut raw = tet();
        raw[..4].copy_from_slice(&5i32.to_le_bytes());
        let e = parse(&gz(&raw)).unwrap_err();
        assert!(matches!(e.element, Some(Element::Byte(_))), "{e}");
        // A header claiming 2^31 − 1 vertices: an error before any allocation.
        raw[..4].copy_from_slice(&i32::MAX.to_le_bytes());
        let e = parse(&gz(&raw)).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Truncated { .. }), "{e}");
        assert_eq!(e.element, Some(Element::Byte(0)));
        // A negative count.
        raw[..4].copy_from_slice(&(-4i32).to_le_bytes());
        let e = parse(&gz(&raw)).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Malformed { .. }), "{e}");
        // Fewer normals than vertices.
        let e = parse(&gz(&raw_bobj(&TET_V, &TET_V[..3], &TET_T))).unwrap_err();
        assert!(e.to_string().contains("3 normals for 4 vertices"), "{e}");
        assert_eq!(e.element, Some(Element::Byte(52)));
        // A negative triangle count at its offset.
        let mut raw = tet();
        let at = 4 + 48 + 4 + 48;
        raw[at..at + 4].copy_from_slice(&(-1i32).to_le_bytes());
        let e = parse(&gz(&raw)).unwrap_err();
        assert_eq!(e.element, Some(Element::Byte(at as u64)), "{e}");
        // Trailing bytes.
        let mut raw = tet();
        raw.extend_from_slice(&[0, 0, 0, 0]);
        let e = parse(&gz(&raw)).unwrap_err();
        assert_eq!(e.element, Some(Element::Byte(tet().len() as u64)), "{e}");
    }

    #[test]
    fn not_gzip_and_bombs_are_refused() {
        assert!(parse(b"").is_err());
        assert!(parse(&tet()).is_err());
        assert!(parse(b"\x1f\x8b garbage that is not deflate").is_err());
        // Out-of-range indices parse and are refused when the mesh is built.
        let m = parse(&gz(&raw_bobj(&TET_V, &TET_V, &[[0, 1, 4]]))).unwrap();
        assert!(TriMesh::from_raw(m.positions, m.triangles).is_err());
        // The expansion bound: a stream that decompresses past the limit.
        let z = gz(&vec![0u8; 1 << 20]);
        assert!(z.len() < 4096, "{}", z.len());
        let e = gunzip_bounded(&z, 100 * z.len() as u64, FMT).unwrap_err();
        assert!(e.to_string().contains("gzip bomb"), "{e}");
        assert_eq!(gunzip_bounded(&z, 1 << 20, FMT).unwrap().len(), 1 << 20);
        assert_eq!(expansion_limit(1 << 30), MAX_DECOMPRESSED_BYTES);
    }

    fn raw_config(p0: Vec3, p1: Vec3, res: [i32; 3], obmat: Mat4) -> Vec<u8> {
        let mut b = vec![0u8; CONFIG_BYTES];
        let mut put = |o: usize, w: [u8; 4]| b[o..o + 4].copy_from_slice(&w);
        for k in 0..3 {
            put(24 + 4 * k, p0[k].to_le_bytes());
            put(36 + 4 * k, p1[k].to_le_bytes());
            put(148 + 4 * k, res[k].to_le_bytes());
            put(172 + 4 * k, res[k].to_le_bytes());
        }
        for (k, x) in obmat.to_cols_array().iter().enumerate() {
            put(84 + 4 * k, x.to_le_bytes());
        }
        put(200, *b"C01\0");
        b
    }

    #[test]
    fn config_maps_the_unit_cube_to_the_domain() {
        // A 2 × 1 × 1 domain at z ≥ 0, scaled by 3 and moved: the cache's unit cube spans
        // the longest side.
        let obmat =
            Mat4::from_translation(Vec3::new(10.0, 0.0, 0.0)) * Mat4::from_scale(Vec3::splat(3.0));
        let raw = raw_config(
            Vec3::new(-1.0, -0.5, 0.0),
            Vec3::new(1.0, 0.5, 1.0),
            [64, 32, 32],
            obmat,
        );
        let cfg = parse_config(&gz(&raw)).unwrap();
        assert_eq!(cfg.base_res, [64, 32, 32]);
        assert_eq!(cfg.res_min, [0; 3]);
        let c = cfg.to_world(Vec3::ZERO);
        assert!((c - Vec3::new(10.0, 0.0, 1.5)).length() < 1e-6, "{c}");
        let x = cfg.to_world(Vec3::new(0.5, 0.0, 0.0));
        assert!((x - Vec3::new(13.0, 0.0, 1.5)).length() < 1e-6, "{x}");
        // Bad configs.
        assert!(parse_config(&gz(&raw[..200])).is_err());
        assert!(parse_config(&raw).is_err());
        let mut bad = raw.clone();
        bad[200..204].copy_from_slice(b"C99\0");
        assert!(matches!(
            parse_config(&gz(&bad)).unwrap_err().kind,
            ErrorKind::Unsupported(_)
        ));
        let mut bad = raw.clone();
        bad[24..28].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(
            parse_config(&gz(&bad)).unwrap_err().element,
            Some(Element::Byte(24))
        );
        let flat = raw_config(
            Vec3::ZERO,
            Vec3::ONE,
            [8; 3],
            Mat4::from_scale(Vec3::new(1.0, 0.0, 1.0)),
        );
        assert!(parse_config(&gz(&flat)).is_err());
        let zero_res = raw_config(Vec3::ZERO, Vec3::ONE, [0; 3], Mat4::IDENTITY);
        assert!(parse_config(&gz(&zero_res)).is_err());
    }

    #[test]
    fn config_is_found_next_to_the_mesh_folder() {
        let d = std::env::temp_dir().join(format!("stf-bobj-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("cache/mesh")).unwrap();
        std::fs::create_dir_all(d.join("cache/config")).unwrap();
        let mesh = d.join("cache/mesh/fluid_mesh_0012.bobj.gz");
        std::fs::write(&mesh, gz(&tet())).unwrap();
        assert_eq!(config_for(&mesh), None);
        let (p, _, mapped) = read_world(&mesh).unwrap();
        assert!(!mapped);
        assert_eq!(p[1], Vec3::new(0.25, 0.0, 0.0));
        let cfg = d.join("cache/config/config_0012.uni");
        let obmat = Mat4::from_translation(Vec3::new(0.0, 0.0, 0.4));
        let raw = raw_config(Vec3::splat(-0.5), Vec3::splat(0.5), [16; 3], obmat);
        std::fs::write(&cfg, gz(&raw)).unwrap();
        assert_eq!(config_for(&mesh).as_deref(), Some(cfg.as_path()));
        let (p, t, mapped) = read_world(&mesh).unwrap();
        assert!(mapped);
        assert_eq!(t.len(), 4);
        assert!(
            (p[1] - Vec3::new(0.25, 0.0, 0.4)).length() < 1e-6,
            "{}",
            p[1]
        );
        // A broken config is an error naming the config, not a silent fallback.
        std::fs::write(&cfg, gz(&raw[..100])).unwrap();
        let e = read_world(&mesh).unwrap_err();
        assert_eq!(e.path.as_deref(), Some(cfg.as_path()), "{e}");
        // Names without a frame number have no config.
        assert_eq!(config_for(Path::new("cache/mesh/fluid_mesh.bobj.gz")), None);
        assert_eq!(config_for(Path::new("0001.bobj.gz")), None);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn real_cache_matches_blenders_world_space_mesh() {
        let Some(dir) = mantaflow_cache() else {
            return;
        };
        let mut worst = 0f32;
        for frame in 1..=30 {
            let path = dir.join(format!("cache/mesh/fluid_mesh_{frame:04}.bobj.gz"));
            let (p, t, mapped) = read_world(&path).unwrap();
            assert!(mapped, "{}", path.display());
            let (mesh, _) = TriMesh::from_raw(p.clone(), t.clone()).unwrap();
            assert!(mesh.triangles.len() > 10_000, "frame {frame}");
            // The mapping is not the identity: this domain sits 0.4 above the origin.
            let raw = parse(&std::fs::read(&path).unwrap()).unwrap();
            assert!((p[0] - raw.positions[0]).length() > 0.1, "frame {frame}");
            let ply = match frame {
                1 => "frame_0000.ply",
                16 => "frame_0015.ply",
                30 => "frame_0029.ply",
                _ => continue,
            };
            let bytes = std::fs::read(dir.join("blender_world").join(ply)).unwrap();
            let (bp, bt) = crate::io::ply::parse(&bytes).unwrap();
            assert_eq!(bp.len(), p.len(), "frame {frame}");
            assert_eq!(bt, t, "frame {frame}");
            let d = p
                .iter()
                .zip(&bp)
                .map(|(a, b)| (*a - *b).abs().max_element())
                .fold(0f32, f32::max);
            assert!(d < 1e-4, "frame {frame}: max difference {d}");
            worst = worst.max(d);
        }
        eprintln!("bobj vs Blender: max coordinate difference {worst:e}");
    }
}
