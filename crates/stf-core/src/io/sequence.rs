//! Mesh sequences on disk: a directory of numbered frames, a pattern, or one file.
//!
//! Frames are ordered by the number in their names (`frame_2` before `frame_10`), and keep
//! it: frame numbers (`fluid.1001.ply` is frame 1001) are what commands and projects name
//! frames by, and what outputs are named after. Patterns name the number's place in the
//! printf way (`%04d`, `%d`), Houdini's (`$F4`, `$F`) or with hashes (`####`, as Blender
//! and Nuke do); a width of 4 matches exactly four digits, `%d` and `$F` any number of
//! digits. A Mantaflow cache directory (with `mesh/` and `config/` inside) is read from its
//! `mesh/` folder. A gap in
//! the numbering is an error naming the missing file, since a silently skipped frame would
//! break every time-based edit, and so is an entry named like a frame that is not a
//! readable regular file (a dangling link, a directory, a FIFO), wherever it falls in the
//! numbering. Frames are read lazily, one [`Sequence::load`] at a time.

use std::path::{Path, PathBuf};

use crate::error::{Error, ErrorKind, Result};
use crate::mesh::{Repairs, TriMesh};

use super::{is_mesh_file, read_mesh, ReadOptions};

/// A sequence of frame files.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    /// One file per frame, in time order.
    pub frames: Vec<PathBuf>,
    /// The number in each file name, when the sequence is numbered.
    pub numbers: Vec<Option<u64>>,
}

/// A range of frame indices: `A..B` (B excluded), `A..=B`, `A..`, `..B` or `A`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameRange {
    /// First frame, included (0 when the text leaves it out, `..B`): a 0-based index for
    /// [`Sequence::select`], a frame number for [`Sequence::select_numbers`].
    pub start: usize,
    /// Exclusive end; `None` runs to the last frame.
    pub end: Option<usize>,
}

/// Written as [`FrameRange`]'s parser reads it (`A..B`, `A..`), so it round-trips.
impl std::fmt::Display for FrameRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.end {
            Some(e) => write!(f, "{}..{e}", self.start),
            None => write!(f, "{}..", self.start),
        }
    }
}

impl std::str::FromStr for FrameRange {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            Error::invalid_parameter(format!("frame range '{s}': expected A..B, A..=B, A.. or A"))
        };
        let num = |x: &str| -> Result<Option<usize>> {
            let x = x.trim();
            if x.is_empty() {
                Ok(None)
            } else {
                x.parse().map(Some).map_err(|_| bad())
            }
        };
        let r = if let Some((a, b)) = s.split_once("..=") {
            FrameRange {
                start: num(a)?.unwrap_or(0),
                end: Some(num(b)?.ok_or_else(bad)?.checked_add(1).ok_or_else(bad)?),
            }
        } else if let Some((a, b)) = s.split_once("..") {
            FrameRange {
                start: num(a)?.unwrap_or(0),
                end: num(b)?,
            }
        } else {
            let a = num(s)?.ok_or_else(bad)?;
            FrameRange {
                start: a,
                end: Some(a.checked_add(1).ok_or_else(bad)?),
            }
        };
        if r.end.is_some_and(|e| e <= r.start) {
            return Err(bad());
        }
        Ok(r)
    }
}

impl FrameRange {
    /// The indices of these frame numbers in frames `first..first + len` (an open end runs
    /// to the last one), or an error naming both ranges. The one conversion of frame
    /// numbers to indices: a sequence's `frames`, a USD file's and a farm chunk's.
    pub fn indices(&self, first: i64, len: usize) -> Result<std::ops::Range<usize>> {
        // In i128, where no frame number or count can overflow.
        let (first, n) = (i128::from(first), len as i128);
        let start = self.start as i128;
        let end = self.end.map_or(first + n, |e| e as i128);
        if start < first || end > first + n || start >= end {
            let last = first + n - 1;
            return Err(Error::invalid_parameter(format!(
                "frames {start}..{end} are outside the sequence's frames {first}..={last}"
            )));
        }
        Ok((start - first) as usize..(end - first) as usize)
    }

    /// This range with its end cut at frame number `last` (a farm's last chunk may run
    /// past the sequence's end).
    pub fn ending_by(self, last: i64) -> Self {
        let cap = usize::try_from(last.saturating_add(1)).unwrap_or(0);
        FrameRange {
            end: Some(self.end.map_or(cap, |e| e.min(cap))),
            ..self
        }
    }
}

/// The index of frame `number` in frames `first..first + len`, or an error naming them.
pub fn index_of_number(number: i64, first: i64, len: usize) -> Result<usize> {
    let t = number.checked_sub(first).unwrap_or(-1);
    if t < 0 || t >= len as i64 {
        return Err(Error::invalid_parameter(format!(
            "frame {number} is not in the sequence, whose frames are {first}..={}",
            i128::from(first) + len as i128 - 1
        )));
    }
    Ok(t as usize)
}

/// Where the frame number goes in a file name: `prefix`, the number in `digits` digits
/// (zero-padded; 0: any number of digits, unpadded), `suffix` (the extension included).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramePattern {
    /// The file name's text before the number (no directory).
    pub prefix: String,
    /// The number's width: exactly this many digits, zero-padded; 0 for any number of
    /// digits, unpadded. At most 18.
    pub digits: usize,
    /// The file name's text after the number, the extension included.
    pub suffix: String,
}

impl FramePattern {
    /// The pattern in a file name: `%04d`, `%d`, `$F4`, `$F` or a run of `#` (one place
    /// per digit); `None` when the name has none, an error when it has two.
    pub fn parse(name: &str) -> Option<Result<Self>> {
        let bad = |why: &str| {
            Error::invalid_parameter(format!(
                "pattern '{name}': {why} (expected one %04d, %d, $F4, $F or #### in the file name)"
            ))
        };
        let found = if let Some(p) = name.find('%') {
            let rest = &name[p + 1..];
            let Some(d) = rest.find('d') else {
                return Some(Err(bad("% without d")));
            };
            let width = &rest[..d];
            if !width.chars().all(|c| c.is_ascii_digit()) {
                return Some(Err(bad("bad width")));
            }
            let digits = width.parse().unwrap_or(0);
            (p, p + 2 + d, digits)
        } else if let Some(p) = name.find("$F") {
            let rest = &name[p + 2..];
            let w = rest.len() - rest.trim_start_matches(|c: char| c.is_ascii_digit()).len();
            let digits = rest[..w].parse().unwrap_or(0);
            (p, p + 2 + w, digits)
        } else if let Some(p) = name.find('#') {
            let w = name[p..].len() - name[p..].trim_start_matches('#').len();
            (p, p + w, w)
        } else {
            return None;
        };
        let (start, end, digits) = found;
        let (prefix, suffix) = (&name[..start], &name[end..]);
        if suffix.contains(['%', '#']) || suffix.contains("$F") {
            return Some(Err(bad("two frame numbers")));
        }
        if digits > 18 {
            return Some(Err(bad("too many digits")));
        }
        Some(Ok(Self {
            prefix: prefix.to_string(),
            digits,
            suffix: suffix.to_string(),
        }))
    }

    /// The frame number in `name`, if the name is of this pattern.
    pub fn number_of(&self, name: &str) -> Option<u64> {
        let mid = name
            .strip_prefix(&self.prefix)?
            .strip_suffix(&self.suffix)?;
        let width_ok = if self.digits == 0 {
            !mid.is_empty()
        } else {
            mid.len() == self.digits
        };
        if !width_ok || !mid.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        mid.parse().ok()
    }

    /// The name of frame `number`.
    pub fn name(&self, number: u64) -> String {
        format!(
            "{}{number:0width$}{}",
            self.prefix,
            self.suffix,
            width = self.digits
        )
    }
}

/// The largest frame number stf takes, from a file name, a USD time code, a project or a
/// farm chunk: far above any cache's, and low enough that a number plus any frame count
/// or clip length fits an `i64`.
pub const FRAME_NUMBER_LIMIT: i64 = 1 << 40;

/// Splits a file name into (prefix, number, suffix) around its last run of digits.
fn split_number(name: &str) -> Option<(&str, u64, &str)> {
    let stem_end = name.rfind('.').unwrap_or(name.len());
    let stem = &name[..stem_end];
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    let n = stem[start..end].parse().ok()?;
    Some((&name[..start], n, &name[end..]))
}

impl Sequence {
    /// Opens a directory, a pattern ([`FramePattern`]), or a single mesh file.
    pub fn open(spec: &Path) -> Result<Self> {
        let name = spec
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if let Some(pattern) = FramePattern::parse(&name) {
            return Self::open_pattern(spec, &pattern?);
        }
        let meta = std::fs::metadata(spec).map_err(|e| Error::io(spec, e))?;
        // A Mantaflow cache: its meshes are in `mesh/`, next to the `config/` they need.
        if meta.is_dir() && spec.join("mesh").is_dir() && spec.join("config").is_dir() {
            return Self::open(&spec.join("mesh"));
        }
        if meta.is_file() {
            return Ok(Sequence {
                frames: vec![spec.to_path_buf()],
                numbers: vec![None],
            });
        }
        let mut files: Vec<(String, Option<u64>, String, PathBuf)> = Vec::new();
        for entry in std::fs::read_dir(spec).map_err(|e| Error::io(spec, e))? {
            let entry = entry.map_err(|e| Error::io(spec, e))?;
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().into_owned();
            // Every entry named like a frame counts, whatever it is: a dangling link or a
            // directory where a frame should be is an error, not a shorter sequence.
            if name.starts_with('.') || !is_mesh_file(&path) {
                continue;
            }
            match split_number(&name) {
                Some((pre, n, suf)) => {
                    files.push((pre.to_string(), Some(n), suf.to_string(), path))
                }
                None => files.push((name.clone(), None, String::new(), path)),
            }
        }
        if files.is_empty() {
            return Err(Error::new(ErrorKind::NoFrames).with_path(spec));
        }
        let first = (&files[0].0, &files[0].2);
        if files.len() > 1 && files.iter().any(|f| f.1.is_none() || (&f.0, &f.2) != first) {
            let mut names: Vec<String> = files
                .iter()
                .map(|f| {
                    f.3.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned()
                })
                .collect();
            names.sort();
            names.truncate(4);
            return Err(Error::new(ErrorKind::Unsupported(format!(
                "the directory mixes differently named files ({}, ...); pass a pattern such as frame_%04d.ply",
                names.join(", ")
            )))
            .with_path(spec));
        }
        files.sort_by_key(|f| f.1);
        Self::from_numbered(files.into_iter().map(|f| (f.1, f.3)).collect(), spec)
    }

    fn open_pattern(spec: &Path, pattern: &FramePattern) -> Result<Self> {
        let dir = spec
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let mut files = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
            let entry = entry.map_err(|e| Error::io(dir, e))?;
            let n = entry.file_name().to_string_lossy().into_owned();
            if let Some(k) = pattern.number_of(&n) {
                files.push((Some(k), entry.path()));
            }
        }
        if files.is_empty() {
            return Err(Error::new(ErrorKind::NoFrames).with_path(spec));
        }
        files.sort();
        Self::from_numbered(files, spec)
    }

    fn from_numbered(files: Vec<(Option<u64>, PathBuf)>, spec: &Path) -> Result<Self> {
        for (_, p) in &files {
            super::file::regular_file_size(p)?;
        }
        // Sorted: the last number is the largest.
        if let Some((Some(n), p)) = files.last() {
            if *n > FRAME_NUMBER_LIMIT as u64 {
                return Err(Error::new(ErrorKind::Unsupported(format!(
                    "frame number {n} is above 2^40 and not a frame number"
                )))
                .with_path(p));
            }
        }
        for w in files.windows(2) {
            if let (Some(a), Some(b)) = (w[0].0, w[1].0) {
                if b == a {
                    return Err(Error::new(ErrorKind::Unsupported(format!(
                        "two files carry frame number {a}: {} and {}",
                        w[0].1.display(),
                        w[1].1.display()
                    )))
                    .with_path(spec));
                }
                if b != a + 1 {
                    let name = w[0]
                        .1
                        .file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned();
                    let expected = match split_number(&name) {
                        Some((pre, n, suf)) => {
                            let digits = name.len() - pre.len() - suf.len();
                            let _ = n;
                            format!("{pre}{:0width$}{suf}", a + 1, width = digits)
                        }
                        None => format!("frame {}", a + 1),
                    };
                    return Err(Error::new(ErrorKind::MissingFrame {
                        number: a + 1,
                        expected,
                    })
                    .with_path(spec));
                }
            }
        }
        let (numbers, frames) = files.into_iter().unzip();
        Ok(Sequence { frames, numbers })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the sequence has no frames.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The number of the first frame (0 for an unnumbered file).
    pub fn first_number(&self) -> i64 {
        self.numbers
            .first()
            .copied()
            .flatten()
            .map_or(0, |n| i64::try_from(n).unwrap_or(i64::MAX))
    }

    /// The number of frame `t` (frames are numbered without gaps).
    pub fn number(&self, t: usize) -> i64 {
        // Numbers from files are at most `FRAME_NUMBER_LIMIT`; `numbered_from` saturates.
        self.first_number().saturating_add(t as i64)
    }

    /// The index of frame `number`; an error naming the sequence's numbers when it has
    /// no such frame.
    pub fn index_of(&self, number: i64) -> Result<usize> {
        index_of_number(number, self.first_number(), self.len())
    }

    /// How the files are named, to name outputs after them: the first file's name with
    /// its number and extension taken out (`None` for an unnumbered file).
    pub fn naming(&self) -> Option<super::output::FrameNaming> {
        let path = self.frames.first()?;
        self.numbers.first().copied().flatten()?;
        let name = path.file_name()?.to_str()?;
        let stem = &name[..name.len() - super::MeshKind::of(path)?.extension_len(name)];
        let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
        let start = stem[..end]
            .rfind(|c: char| !c.is_ascii_digit())
            .map_or(0, |i| i + 1);
        Some(super::output::FrameNaming {
            prefix: stem[..start].to_string(),
            digits: end - start,
            suffix: stem[end..].to_string(),
            format_only: false,
        })
    }

    /// The frames numbered from `start` (a static mesh repeated, an unnumbered file).
    pub fn numbered_from(mut self, start: u64) -> Self {
        // Saturating: a start near u64::MAX is refused when numbers become i64.
        self.numbers = (0..self.len() as u64)
            .map(|k| Some(start.saturating_add(k)))
            .collect();
        self
    }

    /// The sub-sequence of the frames whose numbers are in `range`.
    pub fn select_numbers(&self, range: FrameRange) -> Result<Self> {
        let r = range.indices(self.first_number(), self.len())?;
        self.select(FrameRange {
            start: r.start,
            end: Some(r.end),
        })
    }

    /// The sub-sequence of a frame range (indices into this sequence).
    pub fn select(&self, range: FrameRange) -> Result<Self> {
        let end = range.end.unwrap_or(self.len());
        if range.start >= self.len() || end > self.len() {
            return Err(Error::invalid_parameter(format!(
                "frame range {}..{} is outside the sequence of {} frames",
                range.start,
                end,
                self.len()
            )));
        }
        Ok(Sequence {
            frames: self.frames[range.start..end].to_vec(),
            numbers: self.numbers[range.start..end].to_vec(),
        })
    }

    /// A one-file sequence (a static mesh) shown for `n` frames.
    pub fn repeated(&self, n: usize) -> Result<Self> {
        if self.len() != 1 || n == 0 || n > 100_000 {
            return Err(Error::invalid_parameter(format!(
                "repeat needs a one-file sequence (this one has {} frames) and 1..=100000 frames",
                self.len()
            )));
        }
        Ok(Sequence {
            frames: vec![self.frames[0].clone(); n],
            numbers: (0..n as u64).map(Some).collect(),
        })
    }

    /// Reads frame `t` (a 0-based index, not a frame number) with `opts`, turned z up, and
    /// returns it with what reading repaired (see [`read_mesh`]).
    ///
    /// Errors name the file and the frame's number; a `t` past the last frame is an
    /// invalid-parameter error.
    pub fn load(&self, t: usize, opts: &ReadOptions) -> Result<(TriMesh, Repairs)> {
        let path = self.frames.get(t).ok_or_else(|| {
            Error::invalid_parameter(format!("frame {t} is past the end ({} frames)", self.len()))
        })?;
        read_mesh(path, opts).map_err(|e| e.with_path(path).with_frame(self.number(t)))
    }

    /// [`Sequence::load`] into the arrays of `spare`, a mesh no longer needed
    /// ([`super::read_mesh_into`]).
    pub fn load_into(
        &self,
        t: usize,
        opts: &ReadOptions,
        spare: TriMesh,
    ) -> Result<(TriMesh, Repairs)> {
        let path = self.frames.get(t).ok_or_else(|| {
            Error::invalid_parameter(format!("frame {t} is past the end ({} frames)", self.len()))
        })?;
        super::read_mesh_into(path, opts, spare)
            .map_err(|e| e.with_path(path).with_frame(self.number(t)))
    }

    /// [`Sequence::load`] with the frame's per-vertex attributes
    /// ([`super::read_mesh_attributed`]).
    pub fn load_attributed(
        &self,
        t: usize,
        opts: &ReadOptions,
    ) -> Result<(TriMesh, Repairs, crate::mesh::attributes::VertexAttributes)> {
        let path = self.frames.get(t).ok_or_else(|| {
            Error::invalid_parameter(format!("frame {t} is past the end ({} frames)", self.len()))
        })?;
        super::read_mesh_attributed(path, opts)
            .map_err(|e| e.with_path(path).with_frame(self.number(t)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::write::{write_mesh, MeshFormat};
    use crate::scratch::scratch_dir;
    use crate::synth::icosphere;

    /// A file numbered beyond 2^40 is refused, named, instead of overflowing the
    /// numbers of the frames after it.
    #[test]
    fn frame_numbers_beyond_2_pow_40_are_refused() {
        let d = scratch_dir("seq-huge-number");
        let m = icosphere(1.0, 0);
        for n in [9223372036854775807u64, 9223372036854775806] {
            write_mesh(&d.join(format!("f_{n}.ply")), &m, MeshFormat::Ply).unwrap();
        }
        let e = Sequence::open(&d).unwrap_err();
        assert!(e.to_string().contains("above 2^40"), "{e}");
        assert!(e.to_string().contains("f_9223372036854775807.ply"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
        let d = scratch_dir("seq-limit-number");
        write_mesh(&d.join("f_1099511627776.ply"), &m, MeshFormat::Ply).unwrap();
        assert_eq!(Sequence::open(&d).unwrap().first_number(), 1 << 40);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn natural_order_and_patterns() {
        let d = scratch_dir("seq-order");
        let m = icosphere(1.0, 0);
        for i in [8, 9, 10, 11] {
            write_mesh(&d.join(format!("f{i}.ply")), &m, MeshFormat::Ply).unwrap();
        }
        let s = Sequence::open(&d).unwrap();
        assert_eq!(s.numbers, vec![Some(8), Some(9), Some(10), Some(11)]);
        let p = Sequence::open(&d.join("f%d.ply")).unwrap();
        assert_eq!(p.frames, s.frames);
        let r = s.select("1..=2".parse().unwrap()).unwrap();
        assert_eq!(r.numbers, vec![Some(9), Some(10)]);
        assert!(s.select("3..9".parse().unwrap()).is_err());
        assert_eq!(s.load(2, &ReadOptions::default()).unwrap().0, m);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn missing_frame_is_named() {
        let d = scratch_dir("seq-gap");
        let m = icosphere(1.0, 0);
        for i in [0, 1, 3] {
            write_mesh(&d.join(format!("frame_{i:04}.ply")), &m, MeshFormat::Ply).unwrap();
        }
        let e = Sequence::open(&d).unwrap_err();
        assert!(
            matches!(e.kind, ErrorKind::MissingFrame { number: 2, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("frame_0002.ply"), "{e}");
        let e = Sequence::open(&d.join("frame_%04d.ply")).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::MissingFrame { number: 2, .. }));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn bad_frame_error_names_file_and_frame() {
        let d = scratch_dir("seq-bad");
        let m = icosphere(1.0, 0);
        write_mesh(&d.join("a_0.ply"), &m, MeshFormat::Ply).unwrap();
        std::fs::write(d.join("a_1.ply"), b"").unwrap();
        let s = Sequence::open(&d).unwrap();
        let e = s.load(1, &ReadOptions::default()).unwrap_err();
        assert_eq!(e.frame, Some(1));
        assert!(e.to_string().contains("a_1.ply"), "{e}");
        assert!(Sequence::open(&d.join("nothing")).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_bad_entry_named_like_a_frame_is_an_error_wherever_it_is() {
        let m = icosphere(1.0, 0);
        type Make = fn(&Path);
        let makers: [(&str, Make); 4] = [
            ("dangling link", |p| {
                std::os::unix::fs::symlink("/nonexistent-stf", p).unwrap()
            }),
            ("link loop", |p| std::os::unix::fs::symlink(p, p).unwrap()),
            ("directory", |p| std::fs::create_dir(p).unwrap()),
            ("fifo", |p| {
                let _ = std::process::Command::new("mkfifo").arg(p).status();
            }),
        ];
        for (what, make) in makers {
            for bad in [1, 3] {
                let d = scratch_dir(&format!("seq-badentry-{}-{bad}", what.replace(' ', "-")));
                for i in 0..4 {
                    let p = d.join(format!("frame_{i:04}.ply"));
                    if i == bad {
                        make(&p);
                    } else {
                        write_mesh(&p, &m, MeshFormat::Ply).unwrap();
                    }
                }
                if d.join(format!("frame_{bad:04}.ply"))
                    .symlink_metadata()
                    .is_err()
                {
                    continue; // mkfifo is missing
                }
                for spec in [d.clone(), d.join("frame_%04d.ply")] {
                    let e = Sequence::open(&spec).unwrap_err();
                    assert!(
                        e.to_string().contains(&format!("frame_{bad:04}.ply")),
                        "{what} at {bad}: {e}"
                    );
                }
                std::fs::remove_dir_all(&d).unwrap();
            }
        }
    }

    #[test]
    fn frame_numbers_become_indices_or_an_error_naming_both_ranges() {
        let r = |t: &str| t.parse::<FrameRange>().unwrap();
        // Frames 1001..=1010.
        assert_eq!(r("1001..1011").indices(1001, 10).unwrap(), 0..10);
        assert_eq!(r("1003..=1004").indices(1001, 10).unwrap(), 2..4);
        assert_eq!(r("1005..").indices(1001, 10).unwrap(), 4..10);
        assert_eq!(r("1010").indices(1001, 10).unwrap(), 9..10);
        for bad in ["1000..1005", "1005..1012", "1011..", "0..3"] {
            let e = r(bad).indices(1001, 10).unwrap_err().to_string();
            assert!(e.contains("1001..=1010"), "{bad}: {e}");
        }
        // A farm's last chunk runs past the end; its start must still be a frame.
        assert_eq!(
            r("1008..1020").ending_by(1010).indices(1001, 10).unwrap(),
            7..10
        );
        assert_eq!(r("1008..").ending_by(1010).end, Some(1011));
        assert_eq!(r("1002..1004").ending_by(1010), r("1002..1004"));
        assert!(r("1011..1020").ending_by(1010).indices(1001, 10).is_err());
        assert_eq!(r("0..5").ending_by(-3).end, Some(0));
        // Negative numbers (a sequence numbered from below zero) stay in range, and numbers
        // at the ends of the integers neither overflow nor wrap.
        assert_eq!(r("0..2").indices(-2, 5).unwrap(), 2..4);
        let top = FrameRange {
            start: i64::MAX as usize,
            end: None,
        };
        assert_eq!(top.indices(i64::MAX, 1).unwrap(), 0..1);
        assert!(top.indices(i64::MAX - 1, 1).is_err());
        let huge = FrameRange {
            start: usize::MAX,
            end: None,
        };
        assert!(huge.indices(-2, 5).is_err());
        assert!(index_of_number(0, i64::MAX, 3).is_err());
    }

    #[test]
    fn frame_range_syntax() {
        let r: FrameRange = "3..7".parse().unwrap();
        assert_eq!(
            r,
            FrameRange {
                start: 3,
                end: Some(7)
            }
        );
        assert_eq!("3..=7".parse::<FrameRange>().unwrap().end, Some(8));
        for text in ["3..7", "0..", "12..13"] {
            let r: FrameRange = text.parse().unwrap();
            assert_eq!(r.to_string().parse::<FrameRange>().unwrap(), r);
        }
        assert_eq!("5..".parse::<FrameRange>().unwrap().end, None);
        assert_eq!(
            "4".parse::<FrameRange>().unwrap(),
            FrameRange {
                start: 4,
                end: Some(5)
            }
        );
        assert!("7..3".parse::<FrameRange>().is_err());
        assert!("x..3".parse::<FrameRange>().is_err());
        assert!("..=18446744073709551615".parse::<FrameRange>().is_err());
    }
}
