//! The 3D view: an orbit camera, picking rays, and a wgpu renderer run from an egui paint
//! callback. The scene is drawn into an offscreen colour and depth target in `prepare`
//! (so it has its own depth buffer whatever egui's pass has), then blitted into egui's
//! pass in `paint`. The same code runs in the window and headless under egui_kittest.

use std::sync::Arc;

use eframe::egui;
use eframe::egui_wgpu::{self, wgpu};
use glam::{Mat4, Vec2, Vec3, Vec4};
use stf_gpu::pipeline::{attachment, render_pipeline, uniform_binding, PipelineSpec};

/// Orbit camera about `target`, z up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub target: Vec3,
    /// Radians about z, from +x.
    pub azimuth: f32,
    /// Radians above the xy plane.
    pub elevation: f32,
    pub distance: f32,
    pub fov_y: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            target: Vec3::ZERO,
            azimuth: -0.9,
            elevation: 0.45,
            distance: 3.0,
            fov_y: 35f32.to_radians(),
        }
    }
}

impl Camera {
    pub fn eye(&self) -> Vec3 {
        let (se, ce) = self.elevation.sin_cos();
        let (sa, ca) = self.azimuth.sin_cos();
        self.target + self.distance * Vec3::new(ce * ca, ce * sa, se)
    }

    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let near = (self.distance * 0.01).max(1e-4);
        perspective(self.fov_y, aspect.max(1e-3), near, self.distance * 100.0)
            * look_at(self.eye(), self.target, Vec3::Z)
    }

    /// Frames a box: looks at its centre from far enough to see all of it.
    pub fn frame_box(&mut self, min: Vec3, max: Vec3) {
        if !(min.is_finite() && max.is_finite()) {
            return;
        }
        self.target = 0.5 * (min + max);
        let r = 0.5 * (max - min).length().max(1e-3);
        self.distance = r / (0.5 * self.fov_y).sin() * 1.05;
    }

    pub fn orbit(&mut self, delta: egui::Vec2) {
        self.azimuth -= delta.x * 0.008;
        self.elevation = (self.elevation + delta.y * 0.008).clamp(-1.55, 1.55);
    }

    pub fn pan(&mut self, delta: egui::Vec2, viewport_height: f32) {
        let forward = (self.target - self.eye()).normalize_or_zero();
        let right = forward.cross(Vec3::Z).normalize_or_zero();
        let up = right.cross(forward);
        let scale = 2.0 * self.distance * (0.5 * self.fov_y).tan() / viewport_height.max(1.0);
        self.target += (-delta.x * right + delta.y * up) * scale;
    }

    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance = (self.distance / factor).clamp(1e-3, 1e4);
        }
    }

    /// The world ray under `pos` in a viewport `rect`.
    pub fn ray(&self, rect: egui::Rect, pos: egui::Pos2) -> (Vec3, Vec3) {
        let ndc = Vec2::new(
            2.0 * (pos.x - rect.min.x) / rect.width().max(1.0) - 1.0,
            1.0 - 2.0 * (pos.y - rect.min.y) / rect.height().max(1.0),
        );
        let inv = self.view_proj(rect.aspect_ratio()).inverse();
        let far = inv * Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
        let near = inv * Vec4::new(ndc.x, ndc.y, 0.0, 1.0);
        let (near, far) = (near.truncate() / near.w, far.truncate() / far.w);
        (near, (far - near).normalize_or_zero())
    }

    /// Screen position of a world point, or `None` behind the eye.
    pub fn project(&self, rect: egui::Rect, p: Vec3) -> Option<egui::Pos2> {
        let c = self.view_proj(rect.aspect_ratio()) * p.extend(1.0);
        if c.w <= 1e-6 {
            return None;
        }
        let n = c.truncate() / c.w;
        Some(egui::pos2(
            rect.min.x + (n.x + 1.0) * 0.5 * rect.width(),
            rect.min.y + (1.0 - n.y) * 0.5 * rect.height(),
        ))
    }

    /// The world displacement of a screen drag at the depth of `at`.
    pub fn drag_in_view_plane(&self, rect: egui::Rect, at: Vec3, delta: egui::Vec2) -> Vec3 {
        let forward = (self.target - self.eye()).normalize_or_zero();
        let right = forward.cross(Vec3::Z).normalize_or_zero();
        let up = right.cross(forward);
        let depth = (at - self.eye()).dot(forward).max(1e-4);
        let scale = 2.0 * depth * (0.5 * self.fov_y).tan() / rect.height().max(1.0);
        (delta.x * right - delta.y * up) * scale
    }
}

/// Right-handed view matrix looking from `eye` at `target`.
fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Mat4 {
    let f = (target - eye).normalize_or(Vec3::NEG_Z);
    let s = f.cross(up).normalize_or(Vec3::X);
    let u = s.cross(f);
    Mat4::from_cols(
        Vec4::new(s.x, u.x, -f.x, 0.0),
        Vec4::new(s.y, u.y, -f.y, 0.0),
        Vec4::new(s.z, u.z, -f.z, 0.0),
        Vec4::new(-s.dot(eye), -u.dot(eye), f.dot(eye), 1.0),
    )
}

/// Right-handed perspective projection onto wgpu's depth range [0, 1].
fn perspective(fov_y: f32, aspect: f32, near: f32, far: f32) -> Mat4 {
    let h = 1.0 / (0.5 * fov_y).tan();
    let r = far / (near - far);
    Mat4::from_cols(
        Vec4::new(h / aspect, 0.0, 0.0, 0.0),
        Vec4::new(0.0, h, 0.0, 0.0),
        Vec4::new(0.0, 0.0, r, -1.0),
        Vec4::new(0.0, 0.0, r * near, 0.0),
    )
}

/// One vertex of the scene: position, normal (zero: unlit) and colour.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SceneVertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub color: [f32; 4],
}

/// What the view draws; `version` changes whenever the data does, so the upload happens
/// only then.
#[derive(Debug, Clone, Default)]
pub struct SceneData {
    pub version: u64,
    pub vertices: Vec<SceneVertex>,
    pub triangles: Vec<u32>,
    pub lines: Vec<SceneVertex>,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CameraUniform {
    view_proj: [[f32; 4]; 4],
    eye_dir: [f32; 4],
}

const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const COLOR: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.12,
    g: 0.13,
    b: 0.15,
    a: 1.0,
};

struct Target {
    size: [u32; 2],
    color: wgpu::TextureView,
    depth: wgpu::TextureView,
    blit_group: wgpu::BindGroup,
}

struct GpuBuffer {
    buffer: wgpu::Buffer,
    capacity: u64,
}

impl GpuBuffer {
    fn write(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        usage: wgpu::BufferUsages,
        bytes: &[u8],
    ) {
        let need = (bytes.len() as u64).max(16);
        if need > self.capacity {
            self.capacity = need.next_power_of_two();
            self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("stf-editor scene"),
                size: self.capacity,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
        }
        if !bytes.is_empty() {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
    }

    fn new(device: &wgpu::Device, usage: wgpu::BufferUsages) -> Self {
        Self {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("stf-editor scene"),
                size: 16,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            capacity: 16,
        }
    }
}

/// Pipelines and buffers, kept in egui-wgpu's callback resources.
pub struct ViewportResources {
    triangles: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    blit: wgpu::RenderPipeline,
    blit_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    camera: wgpu::Buffer,
    camera_group: wgpu::BindGroup,
    vertices: GpuBuffer,
    indices: GpuBuffer,
    line_vertices: GpuBuffer,
    counts: (u32, u32),
    version: Option<u64>,
    target: Option<Target>,
}

pub const VIEWPORT_WGSL: &str = include_str!("../shaders/viewport.wgsl");

impl ViewportResources {
    pub fn new(device: &wgpu::Device, egui_format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("viewport"),
            source: wgpu::ShaderSource::Wgsl(VIEWPORT_WGSL.into()),
        });
        let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let scene_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&camera_layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
        let scene = |topology| {
            render_pipeline(
                device,
                &PipelineSpec {
                    label: "scene",
                    module: &module,
                    layout: Some(&scene_layout),
                    vertex_entry: "vs_scene",
                    vertex_buffer: Some((std::mem::size_of::<SceneVertex>(), &attributes)),
                    fragment_entry: "fs_scene",
                    topology,
                    depth: Some((DEPTH, wgpu::CompareFunction::LessEqual)),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR,
                        blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                },
            )
        };
        let triangles = scene(wgpu::PrimitiveTopology::TriangleList);
        let lines = scene(wgpu::PrimitiveTopology::LineList);
        let blit_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let blit_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("blit"),
            bind_group_layouts: &[Some(&blit_layout)],
            immediate_size: 0,
        });
        let blit = render_pipeline(
            device,
            &PipelineSpec {
                label: "blit",
                module: &module,
                layout: Some(&blit_pipeline_layout),
                vertex_entry: "vs_blit",
                vertex_buffer: None,
                fragment_entry: "fs_blit",
                topology: wgpu::PrimitiveTopology::TriangleList,
                depth: None,
                targets: &[Some(wgpu::ColorTargetState {
                    format: egui_format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            },
        );
        let (camera, camera_group) = uniform_binding(
            device,
            "camera",
            std::mem::size_of::<CameraUniform>(),
            &camera_layout,
        );
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("blit"),
            mag_filter: wgpu::FilterMode::Nearest,
            min_filter: wgpu::FilterMode::Nearest,
            ..Default::default()
        });
        Self {
            triangles,
            lines,
            blit,
            blit_layout,
            sampler,
            camera,
            camera_group,
            vertices: GpuBuffer::new(device, wgpu::BufferUsages::VERTEX),
            indices: GpuBuffer::new(device, wgpu::BufferUsages::INDEX),
            line_vertices: GpuBuffer::new(device, wgpu::BufferUsages::VERTEX),
            counts: (0, 0),
            version: None,
            target: None,
        }
    }

    fn ensure_target(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        let size = [size[0].max(1), size[1].max(1)];
        if self.target.as_ref().is_none_or(|t| t.size != size) {
            let texture = |format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
                attachment(device, "viewport", (size[0], size[1]), format, usage)
                    .create_view(&Default::default())
            };
            let color = texture(COLOR, wgpu::TextureUsages::TEXTURE_BINDING);
            let depth = texture(DEPTH, wgpu::TextureUsages::empty());
            let blit_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("blit"),
                layout: &self.blit_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&color),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&self.sampler),
                    },
                ],
            });
            self.target = Some(Target {
                size,
                color,
                depth,
                blit_group,
            });
        }
    }
}

/// One frame of the view: the camera, the pixel size and the scene to draw.
pub struct ViewportCallback {
    pub view_proj: Mat4,
    pub eye_dir: Vec3,
    pub size_px: [u32; 2],
    pub scene: Arc<SceneData>,
}

impl egui_wgpu::CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(r) = resources.get_mut::<ViewportResources>() else {
            return Vec::new();
        };
        let cam = CameraUniform {
            view_proj: self.view_proj.to_cols_array_2d(),
            eye_dir: self.eye_dir.extend(0.0).to_array(),
        };
        queue.write_buffer(&r.camera, 0, bytemuck::bytes_of(&cam));
        if r.version != Some(self.scene.version) {
            let s = &self.scene;
            r.vertices.write(
                device,
                queue,
                wgpu::BufferUsages::VERTEX,
                bytemuck::cast_slice(&s.vertices),
            );
            r.indices.write(
                device,
                queue,
                wgpu::BufferUsages::INDEX,
                bytemuck::cast_slice(&s.triangles),
            );
            r.line_vertices.write(
                device,
                queue,
                wgpu::BufferUsages::VERTEX,
                bytemuck::cast_slice(&s.lines),
            );
            r.counts = (s.triangles.len() as u32, s.lines.len() as u32);
            r.version = Some(s.version);
        }
        r.ensure_target(device, self.size_px);
        let Some(target) = r.target.as_ref() else {
            return Vec::new();
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("viewport scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.color,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(BACKGROUND),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &r.camera_group, &[]);
        if r.counts.0 > 0 {
            pass.set_pipeline(&r.triangles);
            pass.set_vertex_buffer(0, r.vertices.buffer.slice(..));
            pass.set_index_buffer(r.indices.buffer.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..r.counts.0, 0, 0..1);
        }
        if r.counts.1 > 0 {
            pass.set_pipeline(&r.lines);
            pass.set_vertex_buffer(0, r.line_vertices.buffer.slice(..));
            pass.draw(0..r.counts.1, 0..1);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(r) = resources.get::<ViewportResources>() else {
            return;
        };
        let Some(target) = r.target.as_ref() else {
            return;
        };
        pass.set_pipeline(&r.blit);
        pass.set_bind_group(0, &target.blit_group, &[]);
        pass.draw(0..3, 0..1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_viewport_shader_validates_with_naga() {
        let module = naga::front::wgsl::parse_str(VIEWPORT_WGSL).expect("parse");
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .expect("validate");
    }

    #[test]
    fn a_projected_point_casts_a_ray_through_itself() {
        let mut c = Camera::default();
        c.frame_box(Vec3::ZERO, Vec3::ONE);
        let rect = egui::Rect::from_min_size(egui::pos2(10.0, 20.0), egui::vec2(640.0, 480.0));
        let p = Vec3::new(0.3, 0.7, 0.2);
        let s = c.project(rect, p).unwrap();
        let (o, d) = c.ray(rect, s);
        let closest = o + d * (p - o).dot(d);
        assert!((closest - p).length() < 1e-4, "{closest} vs {p}");
    }
}
