//! The stamp raster of §5.1 as a render pipeline: S' drawn orthographically down the stamp
//! normal into two float targets with a depth test, read back per texel.
//!
//! Differences from the CPU reference ([`stf_core::clip::raster::rasterize`]), measured by
//! the parity tests: the rasteriser snaps vertices to its sub-pixel grid and owns texel
//! centres on shared edges by the top-left rule, so a texel whose centre lies within about
//! 1/256 texel of a triangle edge may be covered on one side and not the other, and its
//! interpolated values move by that fraction of their per-texel change. Depth is quantised
//! to 32-bit float over the patch's depth range, so exact ties on folds resolve alike
//! (first triangle) but near-ties may not.

use bytemuck::{Pod, Zeroable};
use glam::Vec2;
use stf_core::clip::raster::{self, Grid};
use stf_core::kernels::{StampProjection, StampRaster, STAMP_ATTRIBUTES};

use crate::context::{lock, GpuContext};
use crate::pipeline::{attachment, render_pipeline, uniform_binding, PipelineSpec};
use crate::GpuError;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Frame {
    extent_min: [f32; 2],
    extent_size: [f32; 2],
    depth_min: f32,
    depth_scale: f32,
    _pad: [f32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    point: [f32; 2],
    depth: f32,
    attributes: [f32; STAMP_ATTRIBUTES],
}

const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

pub(crate) fn pipeline(device: &wgpu::Device, format: wgpu::TextureFormat) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("stamp"),
        source: wgpu::ShaderSource::Wgsl(crate::context::STAMP_WGSL.into()),
    });
    let attributes = wgpu::vertex_attr_array![
        0 => Float32x2, 1 => Float32, 2 => Float32x4, 3 => Float32x3
    ];
    let target = Some(wgpu::ColorTargetState {
        format,
        blend: None,
        write_mask: wgpu::ColorWrites::ALL,
    });
    render_pipeline(
        device,
        &PipelineSpec {
            label: "stamp",
            module: &module,
            layout: None,
            vertex_entry: "vs_main",
            vertex_buffer: Some((std::mem::size_of::<Vertex>(), &attributes)),
            fragment_entry: "fs_main",
            topology: wgpu::PrimitiveTopology::TriangleList,
            depth: Some((DEPTH_FORMAT, wgpu::CompareFunction::Greater)),
            targets: &[target.clone(), target],
        },
    )
}

/// Targets and buffers grown to the largest stamp seen.
pub(crate) struct RasterBuffers {
    width: u32,
    height: u32,
    vertices: usize,
    indices: usize,
    frame: wgpu::Buffer,
    group: wgpu::BindGroup,
    vertex: wgpu::Buffer,
    index: wgpu::Buffer,
    targets: [wgpu::Texture; 2],
    depth: wgpu::Texture,
    readback: wgpu::Buffer,
}

#[derive(Default)]
pub(crate) struct RasterSlot {
    buffers: Option<RasterBuffers>,
}

fn bytes_per_texel(format: wgpu::TextureFormat) -> u32 {
    match format {
        wgpu::TextureFormat::Rgba16Float => 8,
        _ => 16,
    }
}

fn padded_row(width: u32, format: wgpu::TextureFormat) -> u32 {
    (width * bytes_per_texel(format)).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
}

impl RasterBuffers {
    fn new(ctx: &GpuContext, width: u32, height: u32, vertices: usize, indices: usize) -> Self {
        let d = &ctx.device;
        let (frame, group) = uniform_binding(
            d,
            "stamp frame",
            std::mem::size_of::<Frame>(),
            &ctx.stamp.get_bind_group_layout(0),
        );
        let buffer = |label: &str, bytes: usize, usage: wgpu::BufferUsages| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(4) as u64,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let vertex = buffer(
            "stamp vertices",
            vertices * std::mem::size_of::<Vertex>(),
            wgpu::BufferUsages::VERTEX,
        );
        let index = buffer("stamp indices", indices * 4, wgpu::BufferUsages::INDEX);
        let texture = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            attachment(d, label, (width, height), format, usage)
        };
        let targets = [
            texture(
                "stamp target 0",
                ctx.stamp_format,
                wgpu::TextureUsages::COPY_SRC,
            ),
            texture(
                "stamp target 1",
                ctx.stamp_format,
                wgpu::TextureUsages::COPY_SRC,
            ),
        ];
        let depth = texture("stamp depth", DEPTH_FORMAT, wgpu::TextureUsages::empty());
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("stamp readback"),
            size: 2 * padded_row(width, ctx.stamp_format) as u64 * height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            width,
            height,
            vertices,
            indices,
            frame,
            group,
            vertex,
            index,
            targets,
            depth,
            readback,
        }
    }
}

/// The indices of the triangles the CPU reference draws (so the device never sees a sliver
/// the CPU would skip).
fn drawable(points: &[Vec2], triangles: &[[u32; 3]]) -> Vec<u32> {
    triangles
        .iter()
        .filter(|t| raster::drawable(points, t))
        .flatten()
        .copied()
        .collect()
}

impl GpuContext {
    /// The stamp raster over `grid` (the semantics of the CPU reference, within the
    /// differences the module docs list). Blocks until the texels are back.
    pub fn rasterize_stamp(
        &self,
        grid: &Grid,
        mesh: &StampProjection<'_>,
    ) -> Result<StampRaster, GpuError> {
        let (points, depth, attributes) = (mesh.points, mesh.depth, mesh.attributes);
        let texels = grid.nx * grid.ny;
        let ts = grid.texel_size();
        if points.len() != depth.len() || points.len() != attributes.len() {
            return Err(GpuError::Input(format!(
                "{} points, {} depths and {} attribute rows",
                points.len(),
                depth.len(),
                attributes.len()
            )));
        }
        let indices = drawable(points, mesh.triangles);
        if texels == 0 || indices.is_empty() || !(ts.x > 0.0 && ts.y > 0.0) {
            return Ok((vec![[0.0; STAMP_ATTRIBUTES]; texels], vec![false; texels]));
        }
        let max = self.device.limits().max_texture_dimension_2d as usize;
        if grid.nx > max || grid.ny > max {
            return Err(GpuError::TooLarge(format!(
                "a {} × {} stamp; the device allows {max} texels per axis",
                grid.nx, grid.ny
            )));
        }
        let (w, h) = (grid.nx as u32, grid.ny as u32);

        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for &d in depth {
            lo = lo.min(d);
            hi = hi.max(d);
        }
        let range = hi - lo;
        let frame = Frame {
            extent_min: grid.min.to_array(),
            extent_size: (grid.max - grid.min).to_array(),
            depth_min: if lo.is_finite() { lo } else { 0.0 },
            depth_scale: if range > 0.0 && range.is_finite() {
                1.0 / range
            } else {
                0.0
            },
            _pad: [0.0; 2],
        };
        let vertices: Vec<Vertex> = (0..points.len())
            .map(|i| Vertex {
                point: points[i].to_array(),
                depth: depth[i],
                attributes: attributes[i],
            })
            .collect();

        let mut slot = lock(&self.raster_slot);
        let fits = matches!(&slot.buffers, Some(b)
            if b.width >= w && b.height >= h && b.vertices >= vertices.len() && b.indices >= indices.len());
        if !fits {
            let (bw, bh, bv, bi) = match &slot.buffers {
                Some(b) => (b.width, b.height, b.vertices, b.indices),
                None => (0, 0, 0, 0),
            };
            slot.buffers = Some(RasterBuffers::new(
                self,
                bw.max(w),
                bh.max(h),
                bv.max(vertices.len() + vertices.len() / 2),
                bi.max(indices.len() + indices.len() / 2),
            ));
        }
        let Some(b) = slot.buffers.as_ref() else {
            return Err(GpuError::Device("raster slot without buffers".into()));
        };
        let q = &self.queue;
        q.write_buffer(&b.frame, 0, bytemuck::bytes_of(&frame));
        q.write_buffer(&b.vertex, 0, bytemuck::cast_slice(&vertices));
        q.write_buffer(&b.index, 0, bytemuck::cast_slice(&indices));

        let row = padded_row(w, self.stamp_format);
        let plane = row as u64 * h as u64;
        let submission = self.submit_checked("stamp raster", |enc| {
            let views = [
                b.targets[0].create_view(&Default::default()),
                b.targets[1].create_view(&Default::default()),
            ];
            let depth_view = b.depth.create_view(&Default::default());
            {
                let attachment = |view| {
                    Some(wgpu::RenderPassColorAttachment {
                        view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: wgpu::StoreOp::Store,
                        },
                    })
                };
                let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("stamp"),
                    color_attachments: &[attachment(&views[0]), attachment(&views[1])],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &depth_view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                // The grid occupies the top-left w × h texels of targets that may be larger.
                pass.set_viewport(0.0, 0.0, w as f32, h as f32, 0.0, 1.0);
                pass.set_scissor_rect(0, 0, w, h);
                pass.set_pipeline(&self.stamp);
                pass.set_bind_group(0, &b.group, &[]);
                pass.set_vertex_buffer(0, b.vertex.slice(..));
                pass.set_index_buffer(b.index.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..indices.len() as u32, 0, 0..1);
            }
            for (k, t) in b.targets.iter().enumerate() {
                enc.copy_texture_to_buffer(
                    wgpu::TexelCopyTextureInfo {
                        texture: t,
                        mip_level: 0,
                        origin: wgpu::Origin3d::ZERO,
                        aspect: wgpu::TextureAspect::All,
                    },
                    wgpu::TexelCopyBufferInfo {
                        buffer: &b.readback,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: k as u64 * plane,
                            bytes_per_row: Some(row),
                            rows_per_image: Some(h),
                        },
                    },
                    wgpu::Extent3d {
                        width: w,
                        height: h,
                        depth_or_array_layers: 1,
                    },
                );
            }
        })?;
        let half = self.stamp_format == wgpu::TextureFormat::Rgba16Float;
        self.read_back(&b.readback, 2 * plane, submission, |bytes| {
            let texel = |k: usize, i: usize, j: usize| -> [f32; 4] {
                let at = k * plane as usize + j * row as usize;
                if half {
                    let s: &[u16] = bytemuck::cast_slice(&bytes[at..at + 8 * w as usize]);
                    std::array::from_fn(|c| f16_to_f32(s[4 * i + c]))
                } else {
                    let s: &[f32] = bytemuck::cast_slice(&bytes[at..at + 16 * w as usize]);
                    std::array::from_fn(|c| s[4 * i + c])
                }
            };
            let mut values = Vec::with_capacity(texels);
            let mut covered = Vec::with_capacity(texels);
            for j in 0..grid.ny {
                for i in 0..grid.nx {
                    let (a, b) = (texel(0, i, j), texel(1, i, j));
                    let hit = b[3] > 0.5;
                    covered.push(hit);
                    values.push(if hit {
                        [a[0], a[1], a[2], a[3], b[0], b[1], b[2]]
                    } else {
                        [0.0; STAMP_ATTRIBUTES]
                    });
                }
            }
            (values, covered)
        })
    }
}

/// IEEE 754 half to single precision.
fn f16_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let frac = (h & 0x3ff) as u32;
    let bits = match (exp, frac) {
        (0, 0) => sign,
        (0, f) => {
            // Subnormal: f · 2^-24.
            let v = f as f32 * 2f32.powi(-24);
            return if sign != 0 { -v } else { v };
        }
        (0x1f, 0) => sign | 0x7f80_0000,
        (0x1f, f) => sign | 0x7f80_0000 | (f << 13),
        (e, f) => sign | ((e + 112) << 23) | (f << 13),
    };
    f32::from_bits(bits)
}
