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
use crate::io::{is_mesh_file, write_mesh, MeshFormat};

/// Canonical forms of the input paths (those that exist).
#[derive(Debug, Default, Clone)]
pub struct Inputs {
    canonical: HashSet<PathBuf>,
}

impl Inputs {
    pub fn new<P: AsRef<Path>>(paths: impl IntoIterator<Item = P>) -> Self {
        Self {
            canonical: paths
                .into_iter()
                .filter_map(|p| p.as_ref().canonicalize().ok())
                .collect(),
        }
    }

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

/// How the frames of an output sequence are named: `{prefix}{t:0digits}.{ext}`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameNaming {
    pub prefix: String,
    pub digits: usize,
}

impl Default for FrameNaming {
    fn default() -> Self {
        Self {
            prefix: "frame_".into(),
            digits: 4,
        }
    }
}

impl FrameNaming {
    pub fn file_name(&self, number: u64, format: MeshFormat) -> String {
        format!(
            "{}{number:0width$}.{}",
            self.prefix,
            format.extension(),
            width = self.digits
        )
    }

    /// Whether `name` is a frame of this naming, in any mesh format.
    fn matches(&self, name: &str) -> bool {
        let Some(rest) = name.strip_prefix(&self.prefix) else {
            return false;
        };
        let Some((digits, _)) = rest.split_once('.') else {
            return false;
        };
        !digits.is_empty()
            && digits.bytes().all(|b| b.is_ascii_digit())
            && is_mesh_file(Path::new(name))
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

/// Writes every frame of `source` into `dir` (prepared with [`prepare_output_dir`]), in
/// parallel, frame `t` as `naming.file_name(t)`. `progress` is called once per frame, from
/// worker threads. Afterwards frames of the same naming that this run did not write are
/// removed (they can only be there with `force`) and the directory is synced. Returns the
/// files written, in frame order.
pub fn write_frames(
    source: &dyn FrameSource,
    dir: &Path,
    format: MeshFormat,
    naming: &FrameNaming,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<PathBuf>> {
    use rayon::prelude::*;
    let names: Vec<String> = (0..source.frame_count())
        .map(|t| naming.file_name(t as u64, format))
        .collect();
    names.par_iter().enumerate().try_for_each(|(t, name)| {
        let (m, _) = source.load(t)?;
        write_mesh(&dir.join(name), &m, format).map_err(|e| e.with_frame(t))?;
        progress();
        Ok::<(), Error>(())
    })?;
    let written: HashSet<&str> = names.iter().map(String::as_str).collect();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if naming.matches(&name) && !written.contains(name.as_str()) {
            let p = entry.path();
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    sync_dir(dir)?;
    Ok(names.into_iter().map(|n| dir.join(n)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::icosphere;

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("stf-out-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_input_is_never_an_output_even_with_force() {
        let d = tmpdir("inputs");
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
    fn force_replaces_the_earlier_sequence_and_nothing_else() {
        let d = tmpdir("stale");
        let out = d.join("out");
        let frames: Vec<_> = (0..3).map(|k| icosphere(1.0 + k as f32, 0)).collect();
        let naming = FrameNaming::default();
        prepare_output_dir(&out, false, &Inputs::default()).unwrap();
        write_frames(&frames, &out, MeshFormat::Ply, &naming, &|| {}).unwrap();
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();
        std::fs::write(out.join("frame_0007.obj"), b"old").unwrap();
        std::fs::write(out.join("frame_x.ply"), b"not a frame name").unwrap();
        assert!(prepare_output_dir(&out, false, &Inputs::default()).is_err());
        prepare_output_dir(&out, true, &Inputs::default()).unwrap();
        write_frames(
            &frames[..2].to_vec(),
            &out,
            MeshFormat::Ply,
            &naming,
            &|| {},
        )
        .unwrap();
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
