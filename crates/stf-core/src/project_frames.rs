//! The frame sources a [`SequenceSpec`] opens: files, a USD file's time samples, and
//! generated frames with their numbers (ARCHITECTURE.md D16).
use super::*;
use crate::fnv::{words_digest, Fnv1a};

impl SequenceFrames {
    /// Opens a spec of files, resolving a relative path against `base`.
    pub fn open(spec: &SequenceSpec, base: &Path) -> Result<Self> {
        let path = spec.resolved(base)?;
        let mut sequence = Sequence::open(&path)?;
        let unnumbered = sequence.numbers.first().is_some_and(Option::is_none);
        if let (Some(r), true) = (&spec.frames, spec.frames_by_index) {
            sequence = sequence
                .select(r.parse::<FrameRange>()?)
                .map_err(|e| e.with_path(&path))?;
        }
        if let Some(n) = spec.repeat {
            sequence = sequence.repeated(n).map_err(|e| e.with_path(&path))?;
        }
        if spec.repeat.is_some() || unnumbered {
            sequence = sequence.numbered_from(spec.start.unwrap_or(0));
        }
        if let (Some(r), false) = (&spec.frames, spec.frames_by_index) {
            sequence = sequence
                .select_numbers(r.parse::<FrameRange>()?)
                .map_err(|e| e.with_path(&path))?;
        }
        let weld = spec.weld.unwrap_or(0.0);
        if !(weld.is_finite() && weld >= 0.0) {
            return Err(Error::invalid_parameter(
                "weld must be a non-negative number",
            ));
        }
        Ok(Self {
            sequence,
            options: ReadOptions {
                weld_eps: weld,
                up: spec.up,
            },
        })
    }
}

impl FrameSource for SequenceFrames {
    fn frame_count(&self) -> usize {
        self.sequence.len()
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        self.sequence.load(t, &self.options)
    }
    fn load_into(&self, t: usize, spare: TriMesh) -> Result<(TriMesh, Repairs)> {
        self.sequence.load_into(t, &self.options, spare)
    }
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        self.sequence.load_attributed(t, &self.options)
    }
    fn frame_number(&self, t: usize) -> i64 {
        self.sequence.number(t)
    }
    fn naming(&self) -> Option<crate::io::output::FrameNaming> {
        self.sequence.naming()
    }
    /// The files' names, numbers and sizes (not their paths, so that farm nodes mounting
    /// the cache elsewhere agree), three windows of each file's bytes, the last file's
    /// bytes, and the weld and up axis they are read with: FNV-1a.
    fn fingerprint(&self) -> Option<u64> {
        let mut h = Fnv1a::default();
        for (t, path) in self.sequence.frames.iter().enumerate() {
            let name = path
                .file_name()
                .map(|n| n.as_encoded_bytes())
                .unwrap_or(&[]);
            h.write(name);
            h.write(&self.sequence.number(t).to_le_bytes());
            // Three windows of every frame too: a frame range cached again (a fix
            // re-baked over frames 40–50, say) keeps its sizes, but its positions differ
            // from the first vertices on.
            let (len, windows) = size_and_windows(path);
            h.write(&len.to_le_bytes());
            h.write_word(windows);
        }
        // The last frame's bytes too: frames simulated again with the same vertex counts
        // keep their sizes, and the last frame is the one a change of the simulation
        // reaches. One file read per chunk task, not the whole sequence.
        if let Some(last) = self.sequence.frames.last() {
            h.write(&content_digest(last).to_le_bytes());
        }
        h.write(&self.options.weld_eps.to_le_bytes());
        h.write(format!("{:?}", self.options.up).as_bytes());
        Some(h.0)
    }
    /// A frame read as it is (no welding; the format's own axes) is its file.
    fn unchanged_file(&self, t: usize) -> Option<(PathBuf, crate::io::MeshKind)> {
        let path = self.sequence.frames.get(t)?;
        let kind = crate::io::MeshKind::of(path)?;
        let as_is =
            self.options.weld_eps <= 0.0 && self.options.up.is_none_or(|u| u == kind.default_up());
        as_is.then(|| (path.clone(), kind))
    }
}

/// Bytes of each window of [`size_and_windows`].
const WINDOW: u64 = 4096;

/// The size of the file at `path` and FNV-1a of three windows of it: its first, middle
/// and last [`WINDOW`] bytes (the whole file when shorter). Three small reads a frame, so
/// that a chunk task of a long cache reads little. `u64::MAX` for what cannot be read.
fn size_and_windows(path: &Path) -> (u64, u64) {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return (u64::MAX, u64::MAX);
    };
    let Ok(len) = f.metadata().map(|m| m.len()) else {
        return (u64::MAX, u64::MAX);
    };
    let mut h = Fnv1a::default();
    let mut buf = Vec::with_capacity(WINDOW as usize);
    let mid = (len / 2).saturating_sub(WINDOW / 2);
    for start in [0, mid, len.saturating_sub(WINDOW)] {
        buf.clear();
        let read = f
            .seek(SeekFrom::Start(start))
            .and_then(|_| (&mut f).take(WINDOW).read_to_end(&mut buf));
        if read.is_err() {
            return (len, u64::MAX);
        }
        h.write(&buf);
        h.write_word(buf.len() as u64);
    }
    (len, h.0)
}

/// FNV-1a over the 64-bit little-endian words of a file's bytes (the last word padded
/// with zeros), read a mebibyte at a time; `u64::MAX` for a file that cannot be read.
fn content_digest(path: &Path) -> u64 {
    use std::io::Read;
    let Ok(mut f) = std::fs::File::open(path) else {
        return u64::MAX;
    };
    let mut h = Fnv1a::default();
    let mut buf = vec![0u8; 1 << 20];
    let mut filled = 0;
    loop {
        match f.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(k) => filled += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(_) => return u64::MAX,
        }
        // Whole words only, until the end: the remainder moves to the front.
        let rest = h.write_words(&buf[..filled]).len();
        buf.copy_within(filled - rest..filled, 0);
        filled = rest;
    }
    h.write_tail(&buf[..filled], f.metadata().map_or(0, |m| m.len()));
    h.0
}

/// A generated sequence numbered from `first`.
pub(super) struct Renumbered {
    pub(super) inner: Box<dyn FrameSource + Send + Sync>,
    pub(super) first: i64,
}

impl FrameSource for Renumbered {
    fn frame_count(&self) -> usize {
        self.inner.frame_count()
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        self.inner.load(t)
    }
    fn load_into(&self, t: usize, spare: TriMesh) -> Result<(TriMesh, Repairs)> {
        self.inner.load_into(t, spare)
    }
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        self.inner.load_attributed(t)
    }
    fn frame_number(&self, t: usize) -> i64 {
        self.first.saturating_add(t as i64)
    }
}

/// The mesh of a USD file, one frame per time sample, turned z up and scaled to metres
/// from the stage's `upAxis` and `metersPerUnit` (or the spec's `up`), numbered by the
/// samples' time codes. The file is read whole to find its frames, and each frame's arrays
/// are read from the file again when it is loaded ([`crate::io::usd::UsdLayer`]): memory is
/// the frames in flight, not every frame nor the text, and frames are read in parallel.
pub struct UsdFrames {
    layer: crate::io::usd::UsdLayer,
    /// The layer's frames that are this source's: `spec.frames`, or all.
    picked: std::ops::Range<usize>,
    first: i64,
    up: crate::io::usd::UpAxis,
    weld: f32,
    path: PathBuf,
    /// The file's bytes and the up axis and weld they are read with.
    fingerprint: u64,
}

impl UsdFrames {
    /// Reads the file and parses its structure (see [`crate::io::usd`] for what is read);
    /// frames are read by [`FrameSource::load`].
    pub fn open(spec: &SequenceSpec, base: &Path) -> Result<Self> {
        let path = spec.resolved(base)?;
        if spec.repeat.is_some() {
            return Err(
                Error::invalid_parameter("repeat needs one mesh file, not a USD sequence")
                    .with_path(&path),
            );
        }
        let weld = spec.weld.unwrap_or(0.0);
        if !(weld.is_finite() && weld >= 0.0) {
            return Err(Error::invalid_parameter(
                "weld must be a non-negative number",
            ));
        }
        let bytes =
            crate::io::file::read_bounded(&path, crate::io::file::MAX_MESH_BYTES, "the USD file")?;
        let fingerprint = {
            let mut h = Fnv1a::default();
            h.write_word(words_digest(&bytes));
            h.write(&weld.to_le_bytes());
            h.write(format!("{:?}", spec.up).as_bytes());
            h.0
        };
        let text = crate::io::usd::usd_text(bytes).map_err(|e| e.with_path(&path))?;
        let layer =
            crate::io::usd::UsdLayer::parse_file(&path, text).map_err(|e| e.with_path(&path))?;
        if layer.transformed {
            log::warn!(
                "{}: {} has transforms (xformOps), which are not applied",
                path.display(),
                layer.prim_path
            );
        }
        // Frames are numbered by their index from the first sample's time.
        let times = layer.times();
        let first = first_frame_number(times, &path);
        let picked = match &spec.frames {
            Some(r) => r
                .parse::<FrameRange>()?
                .indices(first, times.len())
                .map_err(|e| e.with_path(&path))?,
            None => 0..times.len(),
        };
        if picked.is_empty() {
            return Err(Error::new(crate::error::ErrorKind::NoFrames).with_path(&path));
        }
        Ok(Self {
            up: spec.up.unwrap_or(layer.stage.up_axis),
            first: first.saturating_add(picked.start as i64),
            layer,
            picked,
            weld,
            path,
            fingerprint,
        })
    }

    /// Frame `t` read from the file: z up in metres, checked and welded as the spec asks
    /// (as files are: [`crate::io::mesh_of`]), with its velocities when not welded.
    fn read(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        let k = self
            .picked
            .start
            .checked_add(t)
            .filter(|k| *k < self.picked.end)
            .ok_or_else(|| {
                Error::invalid_parameter(format!(
                    "frame {t} is past the end ({} frames)",
                    self.picked.len()
                ))
            })?;
        let named = |e: Error| e.with_path(&self.path).with_frame(self.frame_number(t));
        let mut f = self.layer.frame(k).map_err(named)?;
        // In metres here, turned z up with the velocities by `mesh_of`.
        f.to_z_up_meters(crate::io::UpAxis::Z, self.layer.stage.meters_per_unit);
        let mut attrs = VertexAttributes::default();
        if let Some(v) = &f.velocities {
            attrs.push_velocities(v);
        }
        let faces = crate::io::ply::FaceList::Stored {
            faces: f.triangles,
            signed: false,
        };
        crate::io::mesh_of(f.positions, faces, attrs, &self.path, self.up, self.weld).map_err(named)
    }
}

/// The number of a USD file's first frame, its first sample's time rounded (with a
/// warning when the samples are not one per frame from there).
fn first_frame_number(times: &[f64], path: &Path) -> i64 {
    let first = times.first().map_or(0, |t| t.round() as i64);
    if times
        .iter()
        .enumerate()
        .any(|(k, &t)| t != first.saturating_add(k as i64) as f64)
    {
        log::warn!(
            "{}: the time samples are not one per frame from {first}; frames are numbered from {first} in sample order",
            path.display()
        );
    }
    first
}

impl FrameSource for UsdFrames {
    fn frame_count(&self) -> usize {
        self.picked.len()
    }
    /// The whole file's bytes (it is read whole to be parsed), the up axis and the weld.
    fn fingerprint(&self) -> Option<u64> {
        Some(self.fingerprint)
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        let (m, r, _) = self.read(t)?;
        Ok((m, r))
    }
    /// The sample's velocities as `velocity_x/y/z` columns, checked
    /// ([`crate::io::check_velocities`]).
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        let read = self.read(t)?;
        crate::io::check_velocities(&read.2, &self.path)
            .map_err(|e| e.with_frame(self.frame_number(t)))?;
        Ok(read)
    }
    fn frame_number(&self, t: usize) -> i64 {
        self.first.saturating_add(t as i64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A directory of three "frames" (the fingerprint reads bytes, it parses nothing).
    fn frames(dir: &Path, last: &[u8]) {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join("frame_0001.obj"), b"v 0 0 0\n").unwrap();
        std::fs::write(dir.join("frame_0002.obj"), b"v 1 0 0\n").unwrap();
        std::fs::write(dir.join("frame_0003.obj"), last).unwrap();
    }

    fn fingerprint(dir: &Path) -> Option<u64> {
        let spec = SequenceSpec {
            path: Some(dir.to_path_buf()),
            ..Default::default()
        };
        SequenceFrames::open(&spec, dir).unwrap().fingerprint()
    }

    #[test]
    fn the_digest_of_bytes_is_the_digest_of_their_file() {
        let dir = std::env::temp_dir().join(format!("stf-digest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for n in [0usize, 5, 8, 17, 4096] {
            let bytes: Vec<u8> = (0..n).map(|k| (k * 37 % 251) as u8).collect();
            let f = dir.join(format!("{n}.bin"));
            std::fs::write(&f, &bytes).unwrap();
            assert_eq!(words_digest(&bytes), content_digest(&f), "{n} bytes");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A USD cache's identity is its whole file (read whole to be parsed): the same file
    /// elsewhere is the same sequence, one vertex moved in its middle frame or another up
    /// axis is another.
    #[test]
    fn a_usd_cache_changed_in_its_middle_frame_has_another_fingerprint() {
        use crate::io::usd::{write_usda, UsdFrame, UsdStage};
        let base = std::env::temp_dir().join(format!("stf-usd-fingerprint-{}", std::process::id()));
        let write = |name: &str, dz: f32| {
            let frames: Vec<UsdFrame> = (0..3)
                .map(|t| {
                    let mut m = crate::synth::icosphere(1.0, 1);
                    if t == 1 {
                        m.positions[5].z += dz;
                    }
                    UsdFrame::of_mesh(&m, Vec::new(), None, f64::from(t + 1))
                })
                .collect();
            let dir = base.join(name);
            std::fs::create_dir_all(&dir).unwrap();
            let file = dir.join("cache.usda");
            let stage = UsdStage::new(crate::io::UpAxis::Z, 24.0, 1.0, 3.0);
            std::fs::write(&file, write_usda(&frames, &stage).unwrap()).unwrap();
            file
        };
        let open = |file: &Path, up: Option<crate::io::UpAxis>| {
            let spec = SequenceSpec {
                path: Some(file.to_path_buf()),
                up,
                ..Default::default()
            };
            UsdFrames::open(&spec, Path::new("")).unwrap().fingerprint()
        };
        let (a, b, c) = (write("a", 0.0), write("b", 0.0), write("c", 0.25));
        assert!(open(&a, None).is_some());
        assert_eq!(open(&a, None), open(&b, None));
        assert_ne!(open(&a, None), open(&c, None));
        assert_ne!(open(&a, None), open(&a, Some(crate::io::UpAxis::Y)));
        let _ = std::fs::remove_dir_all(&base);
    }

    /// A USD cache's velocities are checked where they are carried (`load_attributed`),
    /// naming the file, frame and vertex, and not where they are dropped (`load`).
    #[test]
    fn usd_velocities_that_are_not_finite_are_refused_where_they_are_carried() {
        use crate::io::usd::{write_usda, UsdFrame, UsdStage};
        let dir = std::env::temp_dir().join(format!("stf-usd-nan-v-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = crate::synth::icosphere(1.0, 0);
        let frames: Vec<UsdFrame> = (0..2)
            .map(|t| {
                let v = vec![glam::Vec3::splat(0.25 + t as f32); m.positions.len()];
                UsdFrame::of_mesh(&m, Vec::new(), Some(v), f64::from(t + 1))
            })
            .collect();
        let stage = UsdStage::new(crate::io::UpAxis::Z, 24.0, 1.0, 2.0);
        let text = write_usda(&frames, &stage).unwrap();
        // The second frame's first velocity made NaN, the first frame's left alone.
        let text = text.replacen("(1.25, 1.25, 1.25)", "(nan, 1.25, 1.25)", 1);
        assert!(text.contains("nan"));
        let file = dir.join("cache.usda");
        std::fs::write(&file, text).unwrap();
        let spec = SequenceSpec {
            path: Some(file.clone()),
            ..Default::default()
        };
        let usd = UsdFrames::open(&spec, Path::new("")).unwrap();
        assert!(usd.load_attributed(0).is_ok());
        assert!(usd.load(1).is_ok());
        let e = usd.load_attributed(1).unwrap_err().to_string();
        assert!(
            e.contains("cache.usda") && e.contains("frame 2") && e.contains("vertex 0"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A USD cache's frames are read when loaded: a frame range gives the whole file's
    /// frames (numbers, meshes, velocities) with the same identity, and a frame that
    /// cannot be made a mesh is an error of that frame, not of the others.
    #[test]
    fn usd_frames_are_read_when_loaded_and_a_range_gives_the_whole_s_frames() {
        use crate::io::usd::{write_usda, UsdFrame, UsdStage};
        let dir = std::env::temp_dir().join(format!("stf-usd-lazy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let frames: Vec<UsdFrame> = (0..5)
            .map(|t| {
                let m = crate::synth::icosphere(1.0 + t as f32 * 0.1, (t % 3) as u32);
                let v = m.positions.iter().map(|p| *p * t as f32).collect();
                UsdFrame::of_mesh(&m, Vec::new(), Some(v), f64::from(t + 1001))
            })
            .collect();
        let file = dir.join("cache.usda");
        // Y-up centimetres: every frame is turned and scaled when it is read.
        let stage = UsdStage {
            meters_per_unit: 0.01,
            ..UsdStage::new(crate::io::UpAxis::Y, 24.0, 1001.0, 1005.0)
        };
        std::fs::write(&file, write_usda(&frames, &stage).unwrap()).unwrap();
        let open = |frames: Option<&str>| {
            let spec = SequenceSpec {
                path: Some(file.clone()),
                frames: frames.map(String::from),
                ..Default::default()
            };
            UsdFrames::open(&spec, Path::new(""))
        };
        let whole = open(None).unwrap();
        assert_eq!(whole.frame_count(), 5);
        let part = open(Some("1002..=1003")).unwrap();
        assert_eq!(part.frame_count(), 2);
        assert_eq!(part.fingerprint(), whole.fingerprint());
        for t in 0..2 {
            assert_eq!(part.frame_number(t), whole.frame_number(t + 1));
            let (a, ra, va) = part.load_attributed(t).unwrap();
            let (b, rb, vb) = whole.load_attributed(t + 1).unwrap();
            assert_eq!((a, ra, va), (b, rb, vb));
        }
        let (m, _) = whole.load(1).unwrap();
        let src = frames[1].positions[0];
        let y_up = crate::io::UpAxis::Y;
        let want = crate::io::usd::to_z_up(crate::io::usd::scale_to_meters(src, 0.01), y_up);
        assert_eq!(m.positions[0], want);
        assert!(part.load(2).is_err(), "past the range's end");
        assert!(open(Some("1004..1009")).is_err());
        // Frame 1004's indices out of range: only that frame fails, named.
        let text = std::fs::read_to_string(&file).unwrap();
        let n = frames[3].positions.len();
        let needle = format!("1004: [{}", frames[3].triangles[0][0]);
        assert!(text.contains(&needle), "{needle}");
        let bad = text.replacen(&needle, &format!("1004: [{n}"), 1);
        std::fs::write(&file, bad).unwrap();
        let broken = open(None).unwrap();
        assert!(broken.load(2).is_ok());
        let e = broken.load(3).unwrap_err().to_string();
        assert!(e.contains("1004") && e.contains("cache.usda"), "{e}");
        // Frames are read from the file when loaded: one that changed size since is
        // refused, not misread.
        let mut grown = std::fs::read(&file).unwrap();
        grown.extend_from_slice(b"\n# appended\n");
        std::fs::write(&file, grown).unwrap();
        let e = broken.load(2).unwrap_err().to_string();
        assert!(e.contains("changed since it was opened"), "{e}");
        // Nor one rewritten at the same size: one digit of frame 1002's points changed.
        let text = std::fs::read_to_string(&file).unwrap();
        let points = text.find("points.timeSamples").unwrap();
        let at = points + text[points..].find("1002: [(").unwrap() + "1002: [(".len();
        let digit = text[at..].find(|c: char| c.is_ascii_digit()).unwrap() + at;
        let mut same_size = text.into_bytes();
        same_size[digit] = if same_size[digit] == b'7' { b'8' } else { b'7' };
        let opened = open(None).unwrap();
        std::fs::write(&file, same_size).unwrap();
        let e = opened.load(1).unwrap_err().to_string();
        assert!(e.contains("changed since it was opened"), "{e}");
        assert!(
            opened.load(0).is_ok(),
            "frame 1001's arrays are as they were"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_middle_frame_cached_again_at_the_same_size_changes_the_fingerprint() {
        let base = std::env::temp_dir().join(format!("stf-fingerprint-mid-{}", std::process::id()));
        let write = |dir: &Path, middle: &str| {
            std::fs::create_dir_all(dir).unwrap();
            for (k, text) in [
                (1, "v 0 0 0\n".to_string()),
                (2, middle.to_string()),
                (3, "v 2 0 0\n".to_string()),
            ] {
                std::fs::write(dir.join(format!("frame_{k:04}.obj")), text).unwrap();
            }
        };
        // A frame of 40 kB: one vertex changed near its start, in its middle, near its end.
        let lines: Vec<String> = (0..4000).map(|k| format!("v {k} 0 0\n")).collect();
        let frame = |changed: Option<usize>| {
            let mut l = lines.clone();
            if let Some(k) = changed {
                l[k] = l[k].replacen("0 0", "9 0", 1);
            }
            l.concat()
        };
        let (a, b) = (base.join("a"), base.join("b"));
        write(&a, &frame(None));
        write(&b, &frame(None));
        assert_eq!(fingerprint(&a), fingerprint(&b));
        for k in [3, 2000, 3998] {
            let c = base.join(format!("c{k}"));
            write(&c, &frame(Some(k)));
            assert_eq!(
                std::fs::metadata(c.join("frame_0002.obj")).unwrap().len(),
                std::fs::metadata(a.join("frame_0002.obj")).unwrap().len()
            );
            assert_ne!(fingerprint(&a), fingerprint(&c), "vertex {k} changed");
        }
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn a_last_frame_of_the_same_size_but_other_bytes_changes_the_fingerprint() {
        let base = std::env::temp_dir().join(format!("stf-fingerprint-{}", std::process::id()));
        let (a, b, c) = (base.join("a"), base.join("b"), base.join("c"));
        frames(&a, b"v 0 0 2\nv 0 1 2\n");
        // The same files elsewhere: the same sequence.
        frames(&b, b"v 0 0 2\nv 0 1 2\n");
        // One byte of the last frame changed, its size kept: another sequence.
        frames(&c, b"v 0 0 3\nv 0 1 2\n");
        assert!(fingerprint(&a).is_some());
        assert_eq!(fingerprint(&a), fingerprint(&b));
        assert_ne!(fingerprint(&a), fingerprint(&c));
        // Words and their padding: a file one zero byte longer differs too.
        let d = base.join("d");
        frames(&d, b"v 0 0 2\nv 0 1 2\n\0");
        assert_ne!(fingerprint(&a), fingerprint(&d));
        let _ = std::fs::remove_dir_all(&base);
    }
}
