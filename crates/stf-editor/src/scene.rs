//! What the editor shows and computes: the target's frames in memory, the detection of
//! the current frame under the current parameters, the features of the whole sequence
//! (extracted in the background), clips, and the colours of the view.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver};
use std::sync::Arc;

use glam::Vec3;
use stf_core::clip::FeatureClip;
use stf_core::detect::{Detection, FrameGeometry};
use stf_core::extract::{extract, FeatureSet, FrameSource};
use stf_core::kernels::Kernels;
use stf_core::mesh::{Aabb, Repairs};
use stf_core::project::{ClipRef, Operation, PreparedProject, Project};
use stf_core::Run;
use stf_core::TriMesh;

use crate::viewport::{SceneData, SceneVertex};

/// Frames held in memory, shared with background jobs.
#[derive(Clone)]
pub struct SharedFrames(pub Arc<Vec<TriMesh>>);

impl FrameSource for SharedFrames {
    fn frame_count(&self) -> usize {
        self.0.len()
    }
    fn load(&self, t: usize) -> stf_core::Result<(TriMesh, Repairs)> {
        self.0
            .get(t)
            .cloned()
            .map(|m| (m, Repairs::default()))
            .ok_or_else(|| stf_core::Error::invalid_parameter(format!("no frame {t}")))
    }
}

/// The error of a job that was cancelled.
pub const CANCELLED: &str = "cancelled";

/// The key of everything extraction depends on, so results are matched to parameters.
pub fn extraction_key(p: &Project) -> String {
    serde_json::to_string(&(&p.extract, &p.paint)).unwrap_or_default()
}

/// The key of a clip: its reference and the extraction it was copied from.
pub fn clip_key(clip: &ClipRef, extraction: &str) -> String {
    format!(
        "{}|{extraction}",
        serde_json::to_string(clip).unwrap_or_default()
    )
}

/// Detection of one frame under the current parameters.
pub struct CurrentFrame {
    pub t: usize,
    pub key: String,
    pub geometry: FrameGeometry,
    pub detection: Detection,
}

/// Long work off the UI thread: progress, cancel, and one result.
pub struct Job {
    pub label: String,
    pub done: Arc<AtomicUsize>,
    pub total: usize,
    pub cancel: Arc<AtomicBool>,
    pub result: Receiver<JobResult>,
}

pub enum JobResult {
    Loaded(Result<(Vec<TriMesh>, String), String>),
    Extracted {
        key: String,
        result: Result<FeatureSet, String>,
    },
    Copied {
        key: String,
        result: Result<FeatureClip, String>,
    },
    Exported(Result<usize, String>),
}

impl Job {
    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            0.0
        } else {
            (self.done.load(Ordering::Relaxed) as f32 / self.total as f32).min(1.0)
        }
    }

    fn spawn(
        label: String,
        total: usize,
        repaint: impl Fn() + Send + 'static,
        work: impl FnOnce(&AtomicUsize, &AtomicBool) -> JobResult + Send + 'static,
    ) -> Self {
        let done = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, rx) = channel();
        let (d, c) = (done.clone(), cancel.clone());
        std::thread::spawn(move || {
            let r = work(&d, &c);
            let _ = tx.send(r);
            repaint();
        });
        Self {
            label,
            done,
            total,
            cancel,
            result: rx,
        }
    }

    /// Reads every frame of `target` (relative paths against `base`).
    pub fn load(
        target: stf_core::project::SequenceSpec,
        base: std::path::PathBuf,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> Self {
        let name = target.name();
        let total = target
            .open(&base)
            .map(|s| s.frame_count())
            .unwrap_or_default();
        let repaint = Arc::new(repaint);
        let r2 = repaint.clone();
        Self::spawn(
            format!("loading {name}"),
            total,
            move || r2(),
            move |done, cancel| {
                let run = || -> Result<(Vec<TriMesh>, String), String> {
                    let src = target.open(&base).map_err(|e| e.to_string())?;
                    let mut frames = Vec::with_capacity(src.frame_count());
                    for t in 0..src.frame_count() {
                        if cancel.load(Ordering::Relaxed) {
                            return Err("cancelled".into());
                        }
                        let (m, _) = src.load(t).map_err(|e| format!("frame {t}: {e}"))?;
                        frames.push(m);
                        done.fetch_add(1, Ordering::Relaxed);
                        repaint();
                    }
                    if frames.is_empty() {
                        return Err(format!("{name}: no frames"));
                    }
                    Ok((frames, name))
                };
                JobResult::Loaded(run())
            },
        )
    }

    /// Extracts the features of the whole sequence.
    pub fn extract(
        kernels: Arc<dyn Kernels>,
        frames: SharedFrames,
        name: String,
        project: &Project,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> Self {
        let key = extraction_key(project);
        let (params, paint) = (project.extract.clone(), project.paint.clone());
        let total = frames.0.len();
        let repaint = Arc::new(repaint);
        let r2 = repaint.clone();
        Self::spawn(
            "extracting features".into(),
            total,
            move || r2(),
            move |done, cancel| {
                // A cancelled extraction stops between frames, so it ends within one
                // frame's work per thread instead of finishing a sequence nobody wants.
                let progress = || {
                    done.fetch_add(1, Ordering::Relaxed);
                    repaint();
                };
                let run = Run::on(kernels.as_ref())
                    .painted(&paint)
                    .with_progress(&progress)
                    .cancelled_by(cancel);
                let result = extract(&frames, &name, &params, &run).map_err(|e| match e.kind {
                    stf_core::ErrorKind::Cancelled => CANCELLED.to_string(),
                    _ => e.to_string(),
                });
                JobResult::Extracted { key, result }
            },
        )
    }

    /// Copies the clip `clip` names: features of the target, of one of the project's
    /// sources (extracted with the project's parameters, as `stf apply` does), or a file.
    #[allow(clippy::too_many_arguments)]
    pub fn copy(
        kernels: Arc<dyn Kernels>,
        frames: SharedFrames,
        features: Arc<FeatureSet>,
        project: &Project,
        clip: ClipRef,
        key: String,
        base: std::path::PathBuf,
        repaint: impl Fn() + Send + 'static,
    ) -> Self {
        let sources = project.sources.clone();
        let params = project.extract.clone();
        Self::spawn("copying the clip".into(), 1, repaint, move |done, _| {
            let result = (|| -> Result<FeatureClip, String> {
                match &clip {
                    ClipRef::File(p) => {
                        let p = if p.is_absolute() {
                            p.clone()
                        } else {
                            base.join(p)
                        };
                        FeatureClip::read(&p).map_err(|e| e.to_string())
                    }
                    ClipRef::Features {
                        sequence: Some(name),
                        features: ids,
                        stamp,
                    } => {
                        let spec = sources
                            .get(name)
                            .ok_or_else(|| format!("no source named '{name}'"))?;
                        let src = spec.open(&base).map_err(|e| e.to_string())?;
                        let set = extract(
                            src.as_ref(),
                            &spec.name(),
                            &params,
                            &Run::on(kernels.as_ref()).painted(&spec.paint),
                        )
                        .map_err(|e| format!("source '{name}': {e}"))?;
                        let chosen =
                            ids.iter()
                                .map(|id| {
                                    set.features.iter().find(|f| f.id == *id).ok_or_else(|| {
                                        format!("source '{name}' has no feature {id}")
                                    })
                                })
                                .collect::<Result<Vec<_>, _>>()?;
                        FeatureClip::from_features(
                            &chosen,
                            &set.source.0,
                            set.characteristic_length,
                            stamp,
                            kernels.as_ref(),
                            |t| src.load(t).map(|(m, _)| m),
                        )
                        .map_err(|e| e.to_string())
                    }
                    ClipRef::Features {
                        sequence: None,
                        features: ids,
                        stamp,
                    } => {
                        let chosen = ids
                            .iter()
                            .map(|id| {
                                features
                                    .features
                                    .iter()
                                    .find(|f| f.id == *id)
                                    .ok_or_else(|| format!("no feature {id}"))
                            })
                            .collect::<Result<Vec<_>, _>>()?;
                        FeatureClip::from_features(
                            &chosen,
                            &features.source.0,
                            features.characteristic_length,
                            stamp,
                            kernels.as_ref(),
                            |t| frames.load(t).map(|(m, _)| m),
                        )
                        .map_err(|e| e.to_string())
                    }
                }
            })();
            done.fetch_add(1, Ordering::Relaxed);
            JobResult::Copied { key, result }
        })
    }

    /// Writes every edited frame to `dir` (which must be new or empty) as `stf apply` does.
    pub fn export(
        prepared: PreparedProject,
        dir: std::path::PathBuf,
        repaint: impl Fn() + Send + Sync + 'static,
    ) -> Self {
        let total = prepared.frame_count();
        let repaint = Arc::new(repaint);
        let r2 = repaint.clone();
        Self::spawn(
            format!("exporting to {}", dir.display()),
            total,
            move || r2(),
            move |done, cancel| {
                let run = || -> Result<usize, String> {
                    if dir.exists()
                        && std::fs::read_dir(&dir)
                            .map_err(|e| e.to_string())?
                            .next()
                            .is_some()
                    {
                        return Err(format!("{}: not empty; choose a new folder", dir.display()));
                    }
                    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                    let format = prepared.project.format();
                    for t in 0..prepared.frame_count() {
                        if cancel.load(Ordering::Relaxed) {
                            return Err(format!("cancelled after {t} frames"));
                        }
                        let (m, _) = prepared.load(t).map_err(|e| e.to_string())?;
                        let path = dir.join(crate::frame_file_name(t, format));
                        stf_core::io::write_mesh(&path, &m, format).map_err(|e| e.to_string())?;
                        done.fetch_add(1, Ordering::Relaxed);
                        repaint();
                    }
                    Ok(prepared.frame_count())
                };
                JobResult::Exported(run())
            },
        )
    }
}

/// The clips the project's paste operations need, in order, if every one is ready.
pub fn clips_for(
    project: &Project,
    extraction: &str,
    cache: &HashMap<String, Arc<FeatureClip>>,
) -> Option<Vec<FeatureClip>> {
    project
        .operations
        .iter()
        .filter_map(|op| match op {
            Operation::Paste { clip, .. } => Some(clip),
            Operation::Cut { .. } => None,
        })
        .map(|c| cache.get(&clip_key(c, extraction)).map(|a| (**a).clone()))
        .collect()
}

/// Whether the project's operations need the target's features.
pub fn needs_features(project: &Project) -> bool {
    project.operations.iter().any(|op| match op {
        Operation::Cut { .. } => true,
        Operation::Paste { clip, .. } => matches!(clip, ClipRef::Features { sequence: None, .. }),
    })
}

/// How the source frame is coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColorMode {
    /// Diffused curvature, diverging map over ±2γ.
    #[default]
    Curvature,
    /// The region R (after morphology and painting).
    Region,
    /// Frame features in distinct colours.
    Features,
}

/// Diverging blue–white–red over [−1, 1].
pub fn diverging(x: f32) -> [f32; 3] {
    let x = if x.is_finite() {
        x.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let (lo, mid, hi) = ([0.23, 0.30, 0.75], [0.87, 0.87, 0.87], [0.71, 0.02, 0.15]);
    let (a, b, s) = if x < 0.0 { (mid, lo, -x) } else { (mid, hi, x) };
    [
        a[0] + (b[0] - a[0]) * s,
        a[1] + (b[1] - a[1]) * s,
        a[2] + (b[2] - a[2]) * s,
    ]
}

/// A distinct colour per feature id (golden-ratio hues).
pub fn feature_color(id: stf_core::FeatureId) -> [f32; 3] {
    let id = id.0;
    let h = (id as f32 * 0.618_034).fract();
    let k = |n: f32| {
        let k = (n + h * 6.0) % 6.0;
        0.85 - 0.6 * (k.min(4.0 - k).clamp(0.0, 1.0))
    };
    [k(5.0), k(3.0), k(1.0)]
}

pub const HIGHLIGHT: [f32; 3] = [1.0, 0.85, 0.1];
const NEUTRAL: [f32; 3] = [0.62, 0.68, 0.76];

/// Colours of the source frame's vertices.
pub fn source_colors(
    mesh: &TriMesh,
    t: usize,
    mode: ColorMode,
    detection: Option<&Detection>,
    gamma: f32,
    features: Option<&FeatureSet>,
    selected: &[stf_core::FeatureId],
) -> Vec<[f32; 3]> {
    let n = mesh.vertex_count();
    let mut c = match (mode, detection) {
        (ColorMode::Curvature, Some(d)) if d.diffused.len() == n => {
            let scale = 1.0 / (2.0 * gamma.abs()).max(1e-6);
            d.diffused.iter().map(|&k| diverging(k * scale)).collect()
        }
        (ColorMode::Region, Some(d)) if d.region.vertex_count() == n => d
            .region
            .mask()
            .iter()
            .map(|&r| if r { [0.95, 0.45, 0.15] } else { NEUTRAL })
            .collect(),
        _ => vec![NEUTRAL; n],
    };
    if let Some(set) = features {
        for f in &set.features {
            let Some(ff) = f.at(t) else { continue };
            let color = if selected.contains(&f.id) {
                Some(HIGHLIGHT)
            } else if mode == ColorMode::Features {
                Some(feature_color(f.id))
            } else {
                None
            };
            if let Some(color) = color {
                for &v in &ff.vertices {
                    if let Some(x) = c.get_mut(v as usize) {
                        *x = color;
                    }
                }
            }
        }
    }
    c
}

/// The triangles and lines of the view: `mesh` coloured per vertex, the ground grid and
/// the axes under `bbox`.
pub fn scene_data(
    version: u64,
    mesh: &TriMesh,
    normals: &[Vec3],
    colors: &[[f32; 3]],
    bbox: Aabb,
) -> SceneData {
    let vertices = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| SceneVertex {
            position: p.to_array(),
            normal: normals.get(i).copied().unwrap_or(Vec3::Z).to_array(),
            color: {
                let c = colors.get(i).copied().unwrap_or(NEUTRAL);
                [c[0], c[1], c[2], 1.0]
            },
        })
        .collect();
    let triangles = mesh.triangles.iter().flatten().copied().collect();
    let mut lines = Vec::new();
    if bbox.min.is_finite() && bbox.max.is_finite() {
        let line = |lines: &mut Vec<SceneVertex>, a: Vec3, b: Vec3, color: [f32; 4]| {
            for p in [a, b] {
                lines.push(SceneVertex {
                    position: p.to_array(),
                    normal: [0.0; 3],
                    color,
                });
            }
        };
        let c = 0.5 * (bbox.min + bbox.max);
        let half = 0.75 * (bbox.max - bbox.min).truncate().max_element().max(1e-3);
        let z = bbox.min.z;
        let n = 10;
        let grid = [0.35, 0.37, 0.40, 1.0];
        for k in 0..=n {
            let s = -half + 2.0 * half * k as f32 / n as f32;
            line(
                &mut lines,
                Vec3::new(c.x + s, c.y - half, z),
                Vec3::new(c.x + s, c.y + half, z),
                grid,
            );
            line(
                &mut lines,
                Vec3::new(c.x - half, c.y + s, z),
                Vec3::new(c.x + half, c.y + s, z),
                grid,
            );
        }
        let o = Vec3::new(c.x - half, c.y - half, z);
        let l = 0.4 * half;
        line(&mut lines, o, o + Vec3::X * l, [0.9, 0.2, 0.2, 1.0]);
        line(&mut lines, o, o + Vec3::Y * l, [0.2, 0.8, 0.2, 1.0]);
        line(&mut lines, o, o + Vec3::Z * l, [0.3, 0.4, 1.0, 1.0]);
    }
    SceneData {
        version,
        vertices,
        triangles,
        lines,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_maps_stay_in_range_and_distinguish_features() {
        for x in [-5.0, -1.0, -0.3, 0.0, 0.4, 1.0, 9.0, f32::NAN] {
            assert!(diverging(x).iter().all(|c| (0.0..=1.0).contains(c)));
        }
        assert_eq!(diverging(0.0), [0.87, 0.87, 0.87]);
        let a = feature_color(stf_core::FeatureId(1));
        let b = feature_color(stf_core::FeatureId(2));
        assert!(a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f32>() > 0.2);
    }
}
