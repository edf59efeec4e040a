//! Where results are written, under one safety policy for every front end.
//!
//! Rules (ARCHITECTURE.md, decision D12):
//!
//! - an output is never an input: a file is compared with every input after links are
//!   resolved (its own link, or a linked directory above it), and a directory may neither be
//!   an input nor hold one. `--force` does not lift this rule;
//! - an existing output file or directory is replaced only with `force`;
//! - every file is written to a temporary name and renamed ([`super::write_atomic`]); after
//!   a sequence's last rename the directory is synced, so a finished run survives a crash;
//! - a frame sequence written with `force` into a directory left by an earlier run replaces
//!   that run's frames: files named like frames of the same prefix (any mesh extension) that
//!   this run did not write are removed after every frame is written, and nothing else in
//!   the directory is touched. An interrupted run leaves the frames it finished and, with
//!   `force`, the earlier run's frames it had not replaced yet.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use crate::error::{Error, ErrorKind, Result};
use crate::extract::FrameSource;
use crate::io::MeshFormat;

/// Canonical forms of the input paths (those that exist).
#[derive(Debug, Default, Clone)]
pub struct Inputs {
    canonical: HashSet<PathBuf>,
}

impl Inputs {
    /// The inputs `paths`, resolved; paths that do not exist are left out.
    pub fn new<P: AsRef<Path>>(paths: impl IntoIterator<Item = P>) -> Self {
        Self {
            canonical: paths
                .into_iter()
                .filter_map(|p| p.as_ref().canonicalize().ok())
                .collect(),
        }
    }

    /// Adds one input, resolved; nothing if it does not exist.
    pub fn add(&mut self, path: &Path) {
        if let Ok(c) = path.canonicalize() {
            self.canonical.insert(c);
        }
    }

    fn contains(&self, p: &Path) -> bool {
        self.canonical.contains(p)
    }

    fn any_under(&self, dir: &Path) -> bool {
        self.canonical.iter().any(|i| i.starts_with(dir))
    }
}

/// Where `path` would land once links are resolved: the file's own target if it exists,
/// else its resolved directory joined with its name.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(c) = path.canonicalize() {
        return Some(c);
    }
    let name = path.file_name()?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    Some(dir.canonicalize().ok()?.join(name))
}

fn refuse(path: &Path, why: String) -> Error {
    Error::new(ErrorKind::WouldOverwrite(why)).with_path(path)
}

/// Checks that `path` may be written: it is not an input, and it does not exist unless
/// `force`.
pub fn check_output_file(path: &Path, force: bool, inputs: &Inputs) -> Result<()> {
    if let Some(r) = resolved(path) {
        if inputs.contains(&r) {
            return Err(refuse(
                path,
                "it is an input; choose another output (--force does not allow this)".into(),
            ));
        }
    }
    if path.symlink_metadata().is_ok() && !force {
        return Err(refuse(
            path,
            "it already exists; pass --force to replace it".into(),
        ));
    }
    Ok(())
}

/// [`check_output_file`], then an atomic write.
pub fn write_output_file(path: &Path, bytes: &[u8], force: bool, inputs: &Inputs) -> Result<()> {
    check_output_file(path, force, inputs)?;
    super::write_atomic(path, bytes)
}

/// Checks an output directory without creating it: neither an input nor holding one, new
/// (or an empty directory, where nothing can be lost: what a file dialog's "new folder"
/// makes) unless `force` (and then a directory).
pub fn check_output_dir(dir: &Path, force: bool, inputs: &Inputs) -> Result<()> {
    if let Some(r) = resolved(dir) {
        if inputs.contains(&r) || inputs.any_under(&r) {
            return Err(refuse(
                dir,
                "it is (or holds) an input; choose another output directory".into(),
            ));
        }
    }
    if dir.symlink_metadata().is_ok() {
        let empty_dir = dir.is_dir()
            && std::fs::read_dir(dir)
                .map(|mut entries| entries.next().is_none())
                .unwrap_or(false);
        if !force && !empty_dir {
            return Err(refuse(
                dir,
                "it already exists; pass --force to write into it".into(),
            ));
        }
        if !dir.is_dir() {
            return Err(refuse(dir, "it exists and is not a directory".into()));
        }
    }
    Ok(())
}

/// [`check_output_dir`], then creates it.
pub fn prepare_output_dir(dir: &Path, force: bool, inputs: &Inputs) -> Result<()> {
    check_output_dir(dir, force, inputs)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// How the frames of an output sequence are named: `{prefix}{number:0digits}{suffix}.{ext}`,
/// numbered with the frames' own numbers. The default is stf's `frame_0000.ply`; an output
/// of a file sequence keeps the input's naming (`fluid.1001.ply` stays `fluid.1001.ply`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameNaming {
    /// Text before the number (`frame_` by default, `fluid.` for `fluid.1001.ply`).
    pub prefix: String,
    /// Zero-padded width of the number (at least; 0: no padding).
    pub digits: usize,
    /// Text between the number and the extension (usually empty).
    pub suffix: String,
    /// Only files of the output's format are frames of this naming (an explicit pattern:
    /// `splash.####.obj` beside `splash.####.glb` is another sequence); otherwise its frames
    /// in any mesh format are (a directory that changed format is one sequence).
    pub format_only: bool,
}

impl Default for FrameNaming {
    fn default() -> Self {
        Self {
            prefix: "frame_".into(),
            digits: 4,
            suffix: String::new(),
            format_only: false,
        }
    }
}

impl FrameNaming {
    /// The naming a pattern such as `splash.####.ply` gives (its extension dropped: the
    /// format adds its own).
    pub fn of_pattern(p: &super::FramePattern) -> Self {
        let suffix = match p.suffix.rsplit_once('.') {
            Some((before, _)) => before.to_string(),
            None => p.suffix.clone(),
        };
        Self {
            prefix: p.prefix.clone(),
            digits: p.digits,
            suffix,
            format_only: true,
        }
    }

    /// The file name of frame `number`; negative numbers cannot name files.
    pub fn file_name(&self, number: i64, format: MeshFormat) -> Result<String> {
        let n = u64::try_from(number).map_err(|_| {
            Error::invalid_parameter(format!(
                "frame number {number} is negative and cannot name an output file"
            ))
        })?;
        Ok(format!(
            "{}{n:0width$}{}.{}",
            self.prefix,
            self.suffix,
            format.extension(),
            width = self.digits
        ))
    }

    /// This naming in lower case (to compare names as a case-insensitive file system
    /// does).
    fn lowercase(&self) -> Self {
        Self {
            prefix: self.prefix.to_lowercase(),
            suffix: self.suffix.to_lowercase(),
            ..self.clone()
        }
    }

    /// Whether `name` is a frame of this naming in an output of `format` (what `--force`
    /// replaces).
    fn matches(&self, name: &str, format: MeshFormat) -> bool {
        let Some(rest) = name.strip_prefix(&self.prefix) else {
            return false;
        };
        let digits = rest.len() - rest.trim_start_matches(|c: char| c.is_ascii_digit()).len();
        let Some(after) = rest[digits..].strip_prefix(&self.suffix) else {
            return false;
        };
        let ext = &after[after.len().min(1)..];
        digits > 0
            && digits >= self.digits
            && after.starts_with('.')
            && if self.format_only {
                ext.eq_ignore_ascii_case(format.extension())
            } else {
                // Exactly a mesh extension: `frame_0001.orig.ply` is not a frame.
                ["ply", "obj", "glb", "gltf", "usda"]
                    .iter()
                    .any(|e| ext.eq_ignore_ascii_case(e))
            }
    }
}

/// Syncs a directory so that the renames into it are durable (a no-op where directories
/// cannot be opened, as on Windows).
pub fn sync_dir(dir: &Path) -> Result<()> {
    #[cfg(unix)]
    {
        let f = std::fs::File::open(dir).map_err(|e| Error::io(dir, e))?;
        f.sync_all().map_err(|e| Error::io(dir, e))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// The frame rate of an output that names none (USD's timeCodesPerSecond, and the rate
/// of velocities).
pub const DEFAULT_FPS: f64 = 24.0;

/// Where and how edited frames are written.
#[derive(Debug, Clone, PartialEq)]
pub struct FramesOutput {
    /// The directory of the frames; for a one-file format ([`MeshFormat::is_one_file`]),
    /// the file.
    pub dir: PathBuf,
    /// The format of the files (and the extension of the frames).
    pub format: MeshFormat,
    /// How frames are named; `None`: as the source's files are, else `frame_0000`.
    pub naming: Option<FrameNaming>,
    /// Write into an existing directory (its earlier frames of this naming are replaced).
    pub force: bool,
    /// The up axis of the files; `None`: the format's ([`MeshFormat::default_up`]).
    pub up: Option<super::UpAxis>,
    /// Frames per second, for formats that keep time (USD's `timeCodesPerSecond`).
    pub fps: f64,
    /// Give frames without velocities ones from their neighbours in time
    /// ([`crate::mesh::attributes::surface_velocities`]); frames are then never copied.
    pub velocities: bool,
}

impl FramesOutput {
    /// Frames named after the source's, in a new directory `dir`, in `format`'s axes, at
    /// 24 frames per second.
    pub fn new(dir: impl Into<PathBuf>, format: MeshFormat) -> Self {
        Self {
            dir: dir.into(),
            format,
            naming: None,
            force: false,
            up: None,
            fps: DEFAULT_FPS,
            velocities: false,
        }
    }

    fn up(&self) -> super::UpAxis {
        self.up.unwrap_or(self.format.default_up())
    }
}

/// Checks `output` without writing: its directory ([`check_output_dir`]) or, for a
/// one-file format, its file ([`check_output_file`]).
/// With an explicit naming (an output pattern such as `out/splash.####.ply`) the directory
/// may exist and hold other files: only frames of that naming count, and they may not be
/// inputs.
pub fn check_output(output: &FramesOutput, inputs: &Inputs) -> Result<()> {
    if output.format.is_one_file() {
        return check_output_file(&output.dir, output.force, inputs);
    }
    let Some(naming) = &output.naming else {
        return check_output_dir(&output.dir, output.force, inputs);
    };
    let dir = &output.dir;
    if dir.symlink_metadata().is_err() {
        return Ok(());
    }
    if !dir.is_dir() {
        return Err(refuse(dir, "it exists and is not a directory".into()));
    }
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        // An input is protected however its name's case differs: on a case-insensitive
        // file system `Fluid.1001.ply` is `fluid.1001.ply`.
        let exact = naming.matches(&name, output.format);
        if !exact
            && !naming
                .lowercase()
                .matches(&name.to_lowercase(), output.format)
        {
            continue;
        }
        let path = entry.path();
        if resolved(&path).is_some_and(|r| inputs.contains(&r)) {
            return Err(refuse(
                &path,
                "it is an input and a frame of the output's naming; choose another \
                 pattern (--force does not allow this)"
                    .into(),
            ));
        }
        if exact && !output.force {
            return Err(refuse(
                &path,
                "frames of this naming exist; pass --force to replace them".into(),
            ));
        }
    }
    if naming.suffix.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(Error::invalid_parameter(format!(
            "output pattern '{}#{}': digits right after the frame number make its frames' \
             names ambiguous",
            naming.prefix, naming.suffix
        )));
    }
    Ok(())
}

/// [`check_output`], then creates the directory (for one file, its parent directory).
pub fn prepare_output(output: &FramesOutput, inputs: &Inputs) -> Result<()> {
    check_output(output, inputs)?;
    let dir = if output.format.is_one_file() {
        match output.dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            Some(p) => p,
            None => return Ok(()),
        }
    } else {
        &output.dir
    };
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// Writes every frame of `source` as `output` says, in parallel: into its directory
/// (checked and prepared with [`prepare_output`], which keeps inputs out of its way) one file per frame named by the frame's number,
/// or, for USD, one file of time samples. A frame the source says is an unchanged input
/// file of the output's format and axes is copied byte for byte. `progress` is called once
/// per frame, from worker threads. Afterwards frames of the same naming that this run did
/// not write are removed (they can only be there with `force`) and the directory is
/// synced. Returns the files written, in frame order.
pub fn write_frames(
    source: &dyn FrameSource,
    output: &FramesOutput,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<PathBuf>> {
    use rayon::prelude::*;
    if output.format.is_one_file() {
        return write_usd(source, output, progress);
    }
    let (dir, format) = (&output.dir, output.format);
    let naming = output
        .naming
        .clone()
        .or_else(|| source.naming())
        .unwrap_or_default();
    let names: Vec<String> = (0..source.frame_count())
        .map(|t| naming.file_name(source.frame_number(t), format))
        .collect::<Result<_>>()?;
    let up = output.up();
    names.par_iter().enumerate().try_for_each(|(t, name)| {
        let path = dir.join(name);
        let unchanged = (!output.velocities)
            .then(|| source.unchanged_file(t))
            .flatten()
            .filter(|(from, kind)| {
                // The same format by its own name: a .gltf is not a .glb.
                let ext = from.extension().and_then(|e| e.to_str()).unwrap_or("");
                kind.format() == Some(format)
                    && ext.eq_ignore_ascii_case(format.extension())
                    && kind.default_up() == up
            });
        match unchanged {
            Some((from, _)) => {
                let bytes =
                    super::file::read_bounded(&from, super::file::MAX_MESH_BYTES, "the mesh file")?;
                super::write_atomic(&path, &bytes)
                    .map_err(|e| e.with_frame(source.frame_number(t)))?;
            }
            None => {
                let (m, attrs) = frame_with_velocities(source, t, output)?;
                write_mesh_up(&path, &m, &attrs, format, up)
                    .map_err(|e| e.with_frame(source.frame_number(t)))?;
            }
        }
        progress();
        Ok::<(), Error>(())
    })?;
    let written: HashSet<&str> = names.iter().map(String::as_str).collect();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if naming.matches(&name, format) && !written.contains(name.as_str()) {
            let p = entry.path();
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    sync_dir(dir)?;
    Ok(names.into_iter().map(|n| dir.join(n)).collect())
}

/// Writes a mesh atomically in `format` with `up` as its up axis (see [`write_mesh`]).
fn write_mesh_up(
    path: &Path,
    mesh: &crate::TriMesh,
    attrs: &crate::mesh::attributes::VertexAttributes,
    format: MeshFormat,
    up: super::UpAxis,
) -> Result<()> {
    check_writable(path, mesh)?;
    super::write_atomic(
        path,
        &format
            .encode_attributed(mesh, attrs, up)
            .map_err(|e| e.with_path(path))?,
    )
}

/// Frame `t` of `source` with its attributes; with `output.velocities` and none in the
/// frame, velocities from frames `t - 1` and `t + 1` (reach: a tenth of the frame's box
/// diagonal per frame).
fn frame_with_velocities(
    source: &dyn FrameSource,
    t: usize,
    output: &FramesOutput,
) -> Result<(crate::TriMesh, crate::mesh::attributes::VertexAttributes)> {
    let (m, _, mut attrs) = source.load_attributed(t)?;
    if !output.velocities || attrs.velocity_columns().is_some() {
        return Ok((m, attrs));
    }
    let neighbour = |k: Option<usize>| -> Result<Option<crate::TriMesh>> {
        match k.filter(|&k| k < source.frame_count()) {
            Some(k) => Ok(Some(source.load(k)?.0)),
            None => Ok(None),
        }
    };
    let prev = neighbour(t.checked_sub(1))?;
    let next = neighbour(Some(t + 1))?;
    let reach = 0.1 * m.bounding_box().diagonal();
    let v = crate::mesh::attributes::surface_velocities(
        prev.as_ref(),
        &m,
        next.as_ref(),
        output.fps as f32,
        reach,
    );
    attrs.push_velocities(&v);
    Ok((m, attrs))
}

/// A mesh stf could not read back is refused before anything is written.
fn check_writable(path: &Path, mesh: &crate::TriMesh) -> Result<()> {
    if mesh.triangles.is_empty() {
        return Err(Error::new(crate::error::ErrorKind::Empty(
            "the frame has no triangles left, and stf does not write frames it cannot read",
        ))
        .with_path(path));
    }
    mesh.validate().map_err(|e| e.with_path(path))
}

/// The whole sequence as one USD file: one time sample per frame at its frame number,
/// with normals; `startTimeCode` and `endTimeCode` the first and last numbers.
fn write_usd(
    source: &dyn FrameSource,
    output: &FramesOutput,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<PathBuf>> {
    use rayon::prelude::*;
    let path = &output.dir;
    let n = source.frame_count();
    if n == 0 {
        return Err(Error::new(crate::error::ErrorKind::NoFrames).with_path(path));
    }
    let up = output.up();
    let frames = (0..n)
        .into_par_iter()
        .map(|t| {
            let (m, mut attrs) = frame_with_velocities(source, t, output)?;
            check_writable(path, &m).map_err(|e| e.with_frame(source.frame_number(t)))?;
            let (m, normals) = super::write::oriented_with_normals(&m, up);
            attrs.map_velocities(|v| super::write::from_z_up(v, up));
            let velocities = attrs.velocities().filter(|v| v.len() == m.positions.len());
            progress();
            Ok(super::usd::UsdFrame::of_mesh(
                &m,
                normals,
                velocities,
                source.frame_number(t) as f64,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let stage = super::usd::UsdStage::new(
        up,
        output.fps,
        source.frame_number(0) as f64,
        source.frame_number(n - 1) as f64,
    );
    let tmp = temp_name(path);
    let file = std::fs::File::create(&tmp).map_err(|e| Error::io(path, e))?;
    let result = super::usd::write_usda_to(&file, &frames, &stage)
        .and_then(|()| file.sync_all().map_err(|e| Error::io(path, e)))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    Ok(vec![path.clone()])
}

/// The temporary name a file is written under before it is renamed into place.
fn temp_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scratch::scratch_dir;
    use crate::synth::icosphere;

    #[test]
    fn an_input_is_never_an_output_even_with_force() {
        let d = scratch_dir("out-inputs");
        let seq = d.join("seq");
        std::fs::create_dir_all(&seq).unwrap();
        let frame = seq.join("frame_0001.ply");
        std::fs::write(&frame, b"x").unwrap();
        let inputs = Inputs::new([&frame]);
        for force in [false, true] {
            assert!(check_output_file(&frame, force, &inputs).is_err());
            assert!(prepare_output_dir(&seq, force, &inputs).is_err());
            assert!(prepare_output_dir(&d, force, &inputs).is_err());
        }
        #[cfg(unix)]
        {
            // Through a linked directory and through a link to the file.
            let link_dir = d.join("link");
            std::os::unix::fs::symlink(&seq, &link_dir).unwrap();
            let e = check_output_file(&link_dir.join("frame_0001.ply"), true, &inputs);
            assert!(e.is_err());
            let link = d.join("alias.ply");
            std::os::unix::fs::symlink(&frame, &link).unwrap();
            assert!(check_output_file(&link, true, &inputs).is_err());
        }
        // An existing empty directory is as good as a new one; a non-empty one is not.
        let empty = d.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        assert!(check_output_dir(&empty, false, &inputs).is_ok());
        std::fs::write(empty.join("x"), b"x").unwrap();
        assert!(check_output_dir(&empty, false, &inputs).is_err());
        // Other files: refused when they exist, unless forced.
        let other = d.join("out.stf");
        assert!(check_output_file(&other, false, &inputs).is_ok());
        std::fs::write(&other, b"y").unwrap();
        assert!(check_output_file(&other, false, &inputs).is_err());
        assert!(check_output_file(&other, true, &inputs).is_ok());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_pattern_writes_beside_other_files_but_never_over_inputs() {
        let d = scratch_dir("out-pattern");
        let input = d.join("fluid.1001.ply");
        std::fs::write(&input, b"x").unwrap();
        std::fs::write(d.join("notes.txt"), b"x").unwrap();
        let inputs = Inputs::new([&input]);
        let pattern = |p: &str, force| FramesOutput {
            naming: Some(FrameNaming::of_pattern(
                &crate::io::FramePattern::parse(p).unwrap().unwrap(),
            )),
            force,
            ..FramesOutput::new(&d, MeshFormat::Ply)
        };
        // Another naming in the input's own folder is fine; the input's naming is not.
        assert!(check_output(&pattern("edit.####.ply", false), &inputs).is_ok());
        for force in [false, true] {
            let e = check_output(&pattern("fluid.####.ply", force), &inputs).unwrap_err();
            assert!(e.to_string().contains("is an input"), "{e}");
        }
        // An input whose name differs only in case (one file on macOS and Windows).
        let e = check_output(&pattern("FLUID.####.ply", true), &inputs).unwrap_err();
        assert!(e.to_string().contains("is an input"), "{e}");
        // Digits right after the number would make names ambiguous.
        assert!(check_output(&pattern("edit.####2.ply", false), &inputs).is_err());
        // Frames of the naming from an earlier run: only with force.
        std::fs::write(d.join("edit.0001.ply"), b"old").unwrap();
        assert!(check_output(&pattern("edit.####.ply", false), &inputs).is_err());
        assert!(check_output(&pattern("edit.####.ply", true), &inputs).is_ok());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn force_replaces_the_earlier_sequence_and_nothing_else() {
        let d = scratch_dir("out-stale");
        let out = d.join("out");
        let frames: Vec<_> = (0..3).map(|k| icosphere(1.0 + k as f32, 0)).collect();
        let output = FramesOutput::new(&out, MeshFormat::Ply);
        prepare_output_dir(&out, false, &Inputs::default()).unwrap();
        write_frames(&frames, &output, &|| {}).unwrap();
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();
        std::fs::write(out.join("frame_0007.obj"), b"old").unwrap();
        std::fs::write(out.join("frame_x.ply"), b"not a frame name").unwrap();
        assert!(prepare_output_dir(&out, false, &Inputs::default()).is_err());
        prepare_output_dir(&out, true, &Inputs::default()).unwrap();
        write_frames(&frames[..2].to_vec(), &output, &|| {}).unwrap();
        let mut left: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                "frame_0000.ply",
                "frame_0001.ply",
                "frame_x.ply",
                "notes.txt"
            ]
        );
        let seq = crate::io::Sequence::open(&out.join("frame_%04d.ply")).unwrap();
        assert_eq!(seq.len(), 2);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
