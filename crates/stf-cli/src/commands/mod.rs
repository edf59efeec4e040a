//! The subcommands, by kind: [`mod@inspect`] (info, extract), [`mod@demo`] (the demo, built-in
//! sequences, subdivision) and [`mod@edit`] (copy, clip-info, cut, paste, apply: projects run
//! through one `stf_core::session::EditSession`).

mod demo;
mod edit;
mod inspect;

pub use demo::*;
pub use edit::*;
pub use inspect::*;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use std::sync::Arc;
use stf_core::detect::Region;

use stf_core::extract::{FeatureSet, FrameSource};
use stf_core::io::output::{write_frames, Inputs};
use stf_core::io::{MeshFormat, ReadOptions};
use stf_core::mesh::subdivide::subdivide_midpoint;
use stf_core::project::{ClipRef, Operation, Project, SequenceSpec};
use stf_core::segment::frame_features;
use stf_core::session::{EditSession, FramesOutput, SequenceId, SharedSource};
use stf_core::synth::{demo_drop_sequence, DemoDrop};
use stf_core::FeatureId;
use stf_core::TriMesh;

use crate::params::{ExtractOptions, SequenceArgs};

pub(crate) fn progress(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>10} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// The output directory, checked and created under the one output policy of
/// `stf_core::io::output`: never an input, new unless `force`.
pub(crate) fn prepare_out_dir(dir: &Path, force: bool, inputs: &Inputs) -> Result<()> {
    stf_core::io::output::prepare_output_dir(dir, force, inputs)?;
    Ok(())
}

/// One output file under the same policy, written atomically.
pub(crate) fn write_file(path: &Path, bytes: &[u8], force: bool, inputs: &Inputs) -> Result<()> {
    stf_core::io::output::write_output_file(path, bytes, force, inputs)?;
    Ok(())
}

/// `--max-output-gb`: the output size a command may write before it refuses to start.
#[derive(Args, Clone, Copy)]
pub struct OutputLimit {
    /// Refuse to start when the output is estimated above this many gigabytes.
    #[arg(long, value_name = "GB", default_value_t = 100.0)]
    max_output_gb: f64,
}

impl OutputLimit {
    fn limits(&self) -> Result<stf_core::project::WorkLimits> {
        if !(self.max_output_gb.is_finite() && self.max_output_gb > 0.0) {
            bail!("--max-output-gb must be a positive number");
        }
        Ok(stf_core::project::WorkLimits {
            max_output_bytes: (self.max_output_gb * 1e9).min(u64::MAX as f64) as u64,
        })
    }

    /// Checks a project's output in `format`, estimated from the target's generator or its
    /// first file's size.
    fn check_project(&self, project: &Project, base: &Path, format: MeshFormat) -> Result<()> {
        project
            .validate()
            .and_then(|()| project.target.estimate(base, format))?
            .check(&self.limits()?)?;
        Ok(())
    }
}
