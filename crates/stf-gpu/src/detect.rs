//! Eq. 1–3 on the device: curvature, β diffusion steps ping-ponging two storage buffers
//! over the CSR adjacency, and the threshold into a bit mask, in one submission per frame.

use bytemuck::{Pod, Zeroable};
use stf_core::detect::{DetectParams, Detection, FrameGeometry, Region, ThresholdMode};
use stf_core::TriMesh;

use crate::context::{workgroups, GpuContext};
use crate::GpuError;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    vertex_count: u32,
    lambda: f32,
    gamma: f32,
    mode: u32,
}

/// What a detection reads back from the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Readback {
    /// Eq. 1's and Eq. 2's fields and the mask: 8 bytes and 1 bit per vertex.
    Fields,
    /// The mask alone, 1 bit per vertex: all the extraction needs.
    Mask,
}

/// The buffers of one slot, sized for `vertices` and `entries` (adjacency entries).
pub(crate) struct DetectBuffers {
    vertices: usize,
    entries: usize,
    params: wgpu::Buffer,
    offsets: wgpu::Buffer,
    neighbors: wgpu::Buffer,
    weights: wgpu::Buffer,
    diffusion_weights: wgpu::Buffer,
    positions: wgpu::Buffer,
    normals: wgpu::Buffer,
    areas: wgpu::Buffer,
    /// The two ping-pong buffers of Eq. 2; Eq. 1 writes the first.
    fields: [wgpu::Buffer; 2],
    mask: wgpu::Buffer,
    /// raw curvature | diffused curvature | mask words ([`Readback::Fields`]), or the mask
    /// words alone at the start ([`Readback::Mask`]).
    readback: wgpu::Buffer,
    curvature_group: wgpu::BindGroup,
    /// `diffuse_groups[k]` reads `fields[k]` and writes the other.
    diffuse_groups: [wgpu::BindGroup; 2],
    /// `threshold_groups[k]` reads `fields[k]`.
    threshold_groups: [wgpu::BindGroup; 2],
}

#[derive(Default)]
pub(crate) struct DetectSlot {
    buffers: Option<DetectBuffers>,
}

fn mask_words(n: usize) -> usize {
    n.div_ceil(32)
}

impl DetectBuffers {
    fn new(ctx: &GpuContext, vertices: usize, entries: usize) -> Self {
        let d = &ctx.device;
        let storage = |label: &str, bytes: usize, extra: wgpu::BufferUsages| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.max(4)) as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra,
                mapped_at_creation: false,
            })
        };
        let none = wgpu::BufferUsages::empty();
        let src = wgpu::BufferUsages::COPY_SRC;
        let params = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("detect params"),
            size: std::mem::size_of::<Params>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let offsets = storage("offsets", 4 * (vertices + 1), none);
        let neighbors = storage("neighbors", 4 * entries, none);
        let weights = storage("weights", 4 * entries, none);
        let diffusion_weights = storage("diffusion weights", 4 * entries, none);
        let positions = storage("positions", 12 * vertices, none);
        let normals = storage("normals", 12 * vertices, none);
        let areas = storage("areas", 4 * vertices, none);
        let fields = [
            storage("field 0", 4 * vertices, src),
            storage("field 1", 4 * vertices, src),
        ];
        let mask = storage("mask", 4 * mask_words(vertices), src);
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("detect readback"),
            size: (4 * (2 * vertices + mask_words(vertices))).max(4) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = |pipeline: &wgpu::ComputePipeline, buffers: &[&wgpu::Buffer]| {
            let entries: Vec<wgpu::BindGroupEntry> = buffers
                .iter()
                .enumerate()
                .map(|(k, b)| wgpu::BindGroupEntry {
                    binding: k as u32,
                    resource: b.as_entire_binding(),
                })
                .collect();
            d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: None,
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            })
        };
        let curvature_group = group(
            &ctx.curvature,
            &[
                &params, &offsets, &neighbors, &weights, &positions, &normals, &areas, &fields[0],
            ],
        );
        let diffuse_group = |k: usize| {
            group(
                &ctx.diffuse,
                &[
                    &params,
                    &offsets,
                    &neighbors,
                    &diffusion_weights,
                    &fields[k],
                    &fields[1 - k],
                ],
            )
        };
        let threshold_group = |k: usize| group(&ctx.threshold, &[&params, &fields[k], &mask]);
        let diffuse_groups = [diffuse_group(0), diffuse_group(1)];
        let threshold_groups = [threshold_group(0), threshold_group(1)];
        Self {
            vertices,
            entries,
            params,
            offsets,
            neighbors,
            weights,
            diffusion_weights,
            positions,
            normals,
            areas,
            fields,
            mask,
            readback,
            curvature_group,
            diffuse_groups,
            threshold_groups,
        }
    }
}

/// A frame submitted to the device whose results are not read yet. It holds its slot, so
/// at most as many frames as there are slots are in flight.
pub struct PendingDetection<'a> {
    ctx: &'a GpuContext,
    slot: Option<std::sync::MutexGuard<'a, DetectSlot>>,
    vertices: usize,
    readback: Readback,
    submission: Option<wgpu::SubmissionIndex>,
}

impl GpuContext {
    /// Uploads one frame and queues Eq. 1–3 on the device; returns at once. The caller's
    /// thread blocks only when every slot is busy, until one is free. `readback` says what
    /// comes back: with [`Readback::Mask`] the result's two fields are empty.
    pub fn submit_detection(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
        readback: Readback,
    ) -> Result<PendingDetection<'_>, GpuError> {
        params
            .validate()
            .map_err(|e| GpuError::Input(e.to_string()))?;
        let lap = &geometry.laplacian;
        let n = mesh.positions.len();
        let entries = lap.adjacency.neighbors.len();
        if lap.adjacency.offsets.len() != n + 1
            || lap.weights.len() != entries
            || lap.diffusion_weights.len() != entries
            || lap.areas.len() != n
            || geometry.normals.len() != n
        {
            return Err(GpuError::Input(format!(
                "the frame geometry does not belong to this mesh ({n} vertices)"
            )));
        }
        if n == 0 {
            return Ok(PendingDetection {
                ctx: self,
                slot: None,
                vertices: 0,
                readback,
                submission: None,
            });
        }
        let limits = self.device.limits();
        let largest = (12 * n).max(4 * entries) as u64;
        if largest > limits.max_storage_buffer_binding_size || largest > limits.max_buffer_size {
            return Err(GpuError::TooLarge(format!(
                "{n} vertices and {entries} adjacency entries need {largest} B bindings; \
                 the device allows {} B",
                limits
                    .max_storage_buffer_binding_size
                    .min(limits.max_buffer_size as _)
            )));
        }

        let mut slot = self.detect_slot();
        let fits = matches!(&slot.buffers, Some(b) if b.vertices >= n && b.entries >= entries);
        if !fits {
            // Grow by half again, so a sequence whose frames grow slowly reallocates rarely.
            let (v, e) = match &slot.buffers {
                Some(b) => (
                    b.vertices.max(n + n / 2),
                    b.entries.max(entries + entries / 2),
                ),
                None => (n, entries),
            };
            slot.buffers = Some(DetectBuffers::new(self, v.max(n), e.max(entries)));
        }
        let Some(b) = slot.buffers.as_ref() else {
            return Err(GpuError::Device("slot without buffers".into()));
        };

        let q = &self.queue;
        let p = Params {
            vertex_count: n as u32,
            lambda: params.lambda,
            gamma: params.gamma,
            mode: match params.mode {
                ThresholdMode::Signed => 0,
                ThresholdMode::Magnitude => 1,
            },
        };
        // A non-finite area means "no area" on the CPU too; send 0 so the shader needs no
        // NaN test on it.
        let areas: Vec<f32> = lap
            .areas
            .iter()
            .map(|&a| if a.is_finite() { a } else { 0.0 })
            .collect();
        q.write_buffer(&b.params, 0, bytemuck::bytes_of(&p));
        q.write_buffer(&b.offsets, 0, bytemuck::cast_slice(&lap.adjacency.offsets));
        if entries > 0 {
            q.write_buffer(
                &b.neighbors,
                0,
                bytemuck::cast_slice(&lap.adjacency.neighbors),
            );
            q.write_buffer(&b.weights, 0, bytemuck::cast_slice(&lap.weights));
            q.write_buffer(
                &b.diffusion_weights,
                0,
                bytemuck::cast_slice(&lap.diffusion_weights),
            );
        }
        q.write_buffer(&b.positions, 0, bytemuck::cast_slice(&mesh.positions));
        q.write_buffer(&b.normals, 0, bytemuck::cast_slice(&geometry.normals));
        q.write_buffer(&b.areas, 0, bytemuck::cast_slice(&areas));

        let submission = self.submit_checked("detection", |enc| {
            let max = limits.max_compute_workgroups_per_dimension;
            let (gx, gy) = workgroups(n, max);
            let f32s = 4 * n as u64;
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("curvature"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.curvature);
                pass.set_bind_group(0, &b.curvature_group, &[]);
                pass.dispatch_workgroups(gx, gy, 1);
            }
            if readback == Readback::Fields {
                enc.copy_buffer_to_buffer(&b.fields[0], 0, &b.readback, 0, f32s);
            }
            let result = params.beta % 2;
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("diffuse and threshold"),
                    timestamp_writes: None,
                });
                // wgpu orders the dispatches of a pass: each step reads the previous one.
                pass.set_pipeline(&self.diffuse);
                for step in 0..params.beta {
                    pass.set_bind_group(0, &b.diffuse_groups[step % 2], &[]);
                    pass.dispatch_workgroups(gx, gy, 1);
                }
                pass.set_pipeline(&self.threshold);
                pass.set_bind_group(0, &b.threshold_groups[result], &[]);
                let (tx, ty) = workgroups(mask_words(n), max);
                pass.dispatch_workgroups(tx, ty, 1);
            }
            let words = 4 * mask_words(n) as u64;
            match readback {
                Readback::Fields => {
                    enc.copy_buffer_to_buffer(&b.fields[result], 0, &b.readback, f32s, f32s);
                    enc.copy_buffer_to_buffer(&b.mask, 0, &b.readback, 2 * f32s, words);
                }
                Readback::Mask => enc.copy_buffer_to_buffer(&b.mask, 0, &b.readback, 0, words),
            }
        })?;
        Ok(PendingDetection {
            ctx: self,
            slot: Some(slot),
            vertices: n,
            readback,
            submission: Some(submission),
        })
    }

    /// Eq. 1–3 for one frame, blocking until the results are back.
    pub fn detect_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Detection, GpuError> {
        self.submit_detection(mesh, geometry, params, Readback::Fields)?
            .wait()
    }

    /// The region of Eq. 3 alone: one bit per vertex comes back, not the two fields.
    pub fn select_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Region, GpuError> {
        Ok(self
            .submit_detection(mesh, geometry, params, Readback::Mask)?
            .wait()?
            .region)
    }

    /// Eq. 1–3 for a batch of frames on one thread: frame k + 1 is uploaded and queued
    /// before frame k is read back, so upload, compute and readback overlap.
    pub fn detect_regions(
        &self,
        frames: &[(&TriMesh, &FrameGeometry)],
        params: &DetectParams,
    ) -> Result<Vec<Detection>, GpuError> {
        let mut out = Vec::with_capacity(frames.len());
        let mut in_flight: std::collections::VecDeque<PendingDetection<'_>> = Default::default();
        let depth = self.detect_slots.len().saturating_sub(1).max(1);
        for (mesh, geometry) in frames {
            if in_flight.len() >= depth {
                if let Some(p) = in_flight.pop_front() {
                    out.push(p.wait()?);
                }
            }
            in_flight.push_back(self.submit_detection(mesh, geometry, params, Readback::Fields)?);
        }
        for p in in_flight {
            out.push(p.wait()?);
        }
        Ok(out)
    }
}

impl PendingDetection<'_> {
    /// Blocks until the frame's results are back.
    pub fn wait(mut self) -> Result<Detection, GpuError> {
        let n = self.vertices;
        let (Some(slot), Some(submission)) = (self.slot.take(), self.submission.take()) else {
            return Ok(Detection {
                curvature: Vec::new(),
                diffused: Vec::new(),
                region: Region::empty(0),
            });
        };
        let Some(b) = slot.buffers.as_ref() else {
            return Err(GpuError::Device("slot without buffers".into()));
        };
        let words = mask_words(n);
        let (size, mask_at) = match self.readback {
            Readback::Fields => (4 * (2 * n + words) as u64, 2 * n),
            Readback::Mask => (4 * words as u64, 0),
        };
        let fields = self.readback == Readback::Fields;
        let (curvature, diffused, mask) =
            self.ctx.read_back(&b.readback, size, submission, |bytes| {
                let words: &[u32] = bytemuck::cast_slice(bytes);
                let (raw, diffused) = if fields {
                    (
                        bytemuck::cast_slice(&words[..n]).to_vec(),
                        bytemuck::cast_slice(&words[n..2 * n]).to_vec(),
                    )
                } else {
                    (Vec::new(), Vec::new())
                };
                let mask: Vec<bool> = (0..n)
                    .map(|i| words[mask_at + i / 32] >> (i % 32) & 1 == 1)
                    .collect();
                (raw, diffused, mask)
            })?;
        drop(slot);
        Ok(Detection {
            curvature,
            diffused,
            region: Region::from_mask(mask),
        })
    }
}
