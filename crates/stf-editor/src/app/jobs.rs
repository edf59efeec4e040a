//! Long work off the UI thread: each job runs one task of the edit session (or reads the
//! target's frames) on its own thread with progress and a cancel flag, and hands back one
//! result that the UI thread stores into the session.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, TryRecvError};
use std::sync::Arc;

use stf_core::clip::FeatureClip;
use stf_core::extract::{FeatureSet, FramesInMemory};
use stf_core::kernels::Kernels;
use stf_core::project::SequenceSpec;
use stf_core::session::{ClipTask, ExportTask, FeaturesTask};
use stf_core::Run;

use super::error::{EditorError, EditorResult};

/// Asks the window for another frame (a job's progress or result is ready).
pub type Repaint = Arc<dyn Fn() + Send + Sync>;

/// One piece of background work with progress, a cancel flag and one result.
pub struct Job<T> {
    pub label: String,
    done: Arc<AtomicUsize>,
    pub total: usize,
    cancel: Arc<AtomicBool>,
    result: Receiver<T>,
}

impl<T: Send + 'static> Job<T> {
    fn spawn(
        label: String,
        total: usize,
        kernels: Arc<dyn Kernels>,
        repaint: Repaint,
        work: impl FnOnce(&Run) -> T + Send + 'static,
    ) -> EditorResult<Self> {
        let done = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, rx) = channel();
        let (d, c) = (done.clone(), cancel.clone());
        std::thread::Builder::new()
            .name(format!("stf-editor: {label}"))
            .spawn(move || {
                let progress = || {
                    d.fetch_add(1, Ordering::Relaxed);
                    repaint();
                };
                let run = Run::on(kernels.as_ref())
                    .with_progress(&progress)
                    .cancelled_by(&c);
                let r = work(&run);
                let _ = tx.send(r);
                repaint();
            })
            .map_err(|e| EditorError::Job {
                job: label.clone(),
                reason: format!("cannot start a thread: {e}"),
            })?;
        Ok(Self {
            label,
            done,
            total,
            cancel,
            result: rx,
        })
    }
}

impl<T> Job<T> {
    /// How far it got, in [0, 1].
    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            0.0
        } else {
            (self.done.load(Ordering::Relaxed) as f32 / self.total as f32).min(1.0)
        }
    }

    /// Asks it to stop at its next frame (its result is then `ErrorKind::Cancelled`).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Its result once it is done; `Some(Err)` when its thread ended without one.
    pub fn poll(&self) -> Option<EditorResult<T>> {
        match self.result.try_recv() {
            Ok(r) => Some(Ok(r)),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err(EditorError::Job {
                job: self.label.clone(),
                reason: "it stopped without a result".into(),
            })),
        }
    }
}

/// Reads every frame of `spec` (relative paths against `base`) into memory, in parallel.
pub fn load(
    spec: &SequenceSpec,
    base: &std::path::Path,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<FramesInMemory>>> {
    use rayon::prelude::*;
    let source = spec.open(base)?;
    let total = source.frame_count();
    let name = spec.name();
    Job::spawn(
        format!("loading {name}"),
        total,
        kernels,
        repaint,
        move |run| {
            let frames = (0..total)
                .into_par_iter()
                .map(|t| {
                    run.check()?;
                    let (m, _, attrs) = source
                        .load_attributed(t)
                        .map_err(|e| e.with_frame(source.frame_number(t)))?;
                    (run.progress)();
                    Ok((m, attrs))
                })
                .collect::<stf_core::Result<Vec<_>>>()?;
            if frames.is_empty() {
                return Err(stf_core::Error::invalid_parameter(format!(
                    "{name}: no frames"
                )));
            }
            Ok(FramesInMemory::of_source(source.as_ref(), frames))
        },
    )
}

/// The features of a sequence.
pub fn extract(
    task: FeaturesTask,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<FeatureSet>>> {
    Job::spawn(
        "extracting features".into(),
        task.frame_count(),
        kernels,
        repaint,
        move |run| task.run(run),
    )
}

/// The result of a copy: the task (its key) and the clip with the features it extracted.
pub type Copied = (
    ClipTask,
    stf_core::Result<(FeatureClip, Option<FeatureSet>)>,
);

/// A clip.
pub fn copy(
    task: ClipTask,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<Copied>> {
    Job::spawn("copying the clip".into(), 0, kernels, repaint, move |run| {
        let r = task.run(run);
        (task, r)
    })
}

/// The edited frames, written as `stf apply` writes them (the same [`ExportTask::run`]).
pub fn export(
    task: ExportTask,
    kernels: Arc<dyn Kernels>,
    repaint: Repaint,
) -> EditorResult<Job<stf_core::Result<Vec<PathBuf>>>> {
    Job::spawn(
        format!("exporting to {}", task.output().dir.display()),
        task.frame_count(),
        kernels,
        repaint,
        move |run| task.run(run),
    )
}
