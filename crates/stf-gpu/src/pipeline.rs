//! One builder for stf's render pipelines, their uniform bindings and attachments (the stamp raster here, the editor's viewport):
//! what differs between them is named, the rest is fixed (one shader module, no culling,
//! one sample, depth written where there is a depth test).

/// What a render pipeline of stf sets.
#[derive(Debug, Clone)]
pub struct PipelineSpec<'a> {
    pub label: &'a str,
    pub module: &'a wgpu::ShaderModule,
    /// `None`: derived from the shaders.
    pub layout: Option<&'a wgpu::PipelineLayout>,
    pub vertex_entry: &'a str,
    /// The one vertex buffer, if any: its stride in bytes and its attributes, per vertex.
    pub vertex_buffer: Option<(usize, &'a [wgpu::VertexAttribute])>,
    pub fragment_entry: &'a str,
    pub topology: wgpu::PrimitiveTopology,
    /// The depth format and test, if any.
    pub depth: Option<(wgpu::TextureFormat, wgpu::CompareFunction)>,
    pub targets: &'a [Option<wgpu::ColorTargetState>],
}

/// The render pipeline `spec` describes.
pub fn render_pipeline(device: &wgpu::Device, spec: &PipelineSpec<'_>) -> wgpu::RenderPipeline {
    let buffers = [spec
        .vertex_buffer
        .map(|(stride, attributes)| wgpu::VertexBufferLayout {
            array_stride: stride as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes,
        })];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(spec.label),
        layout: spec.layout,
        vertex: wgpu::VertexState {
            module: spec.module,
            entry_point: Some(spec.vertex_entry),
            compilation_options: Default::default(),
            buffers: if spec.vertex_buffer.is_some() {
                &buffers
            } else {
                &[]
            },
        },
        primitive: wgpu::PrimitiveState {
            topology: spec.topology,
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: spec
            .depth
            .map(|(format, depth_compare)| wgpu::DepthStencilState {
                format,
                depth_write_enabled: Some(true),
                depth_compare: Some(depth_compare),
                stencil: Default::default(),
                bias: Default::default(),
            }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: spec.module,
            entry_point: Some(spec.fragment_entry),
            compilation_options: Default::default(),
            targets: spec.targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A uniform buffer of `size` bytes (written by copies) and the bind group of `layout`
/// that binds it at binding 0.
pub fn uniform_binding(
    device: &wgpu::Device,
    label: &str,
    size: usize,
    layout: &wgpu::BindGroupLayout,
) -> (wgpu::Buffer, wgpu::BindGroup) {
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: buffer.as_entire_binding(),
        }],
    });
    (buffer, group)
}

/// A 2D texture of `width × height` texels that a pipeline renders into, with `usage` as
/// well.
pub fn attachment(
    device: &wgpu::Device,
    label: &str,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | usage,
        view_formats: &[],
    })
}
