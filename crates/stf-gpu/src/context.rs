//! One wgpu device and its pipelines, shared by every kernel and every thread.

use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use crate::detect::DetectSlot;
use crate::raster::RasterSlot;
use crate::GpuError;

/// Per-call work areas; several let frames from different threads overlap on the device.
const DETECT_SLOTS: usize = 3;

/// A device, its queue and the compiled pipelines. Buffers live in slots that grow to the
/// largest frame seen and are reused, not reallocated per frame.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub(crate) curvature: wgpu::ComputePipeline,
    pub(crate) diffuse: wgpu::ComputePipeline,
    pub(crate) threshold: wgpu::ComputePipeline,
    pub(crate) stamp: wgpu::RenderPipeline,
    /// The colour format of the stamp targets: `Rgba32Float` where the adapter can render
    /// to it, else `Rgba16Float` (the GL backend).
    pub stamp_format: wgpu::TextureFormat,
    pub(crate) detect_slots: Vec<Mutex<DetectSlot>>,
    pub(crate) raster_slot: Mutex<RasterSlot>,
    next_slot: std::sync::atomic::AtomicUsize,
    /// Bytes mapped back from the device since the context opened (all readbacks).
    read_back_bytes: std::sync::atomic::AtomicU64,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.info.name)
            .field("backend", &self.info.backend)
            .finish()
    }
}

pub const CURVATURE_WGSL: &str = include_str!("../shaders/curvature.wgsl");
pub const DIFFUSE_WGSL: &str = include_str!("../shaders/diffuse.wgsl");
pub const THRESHOLD_WGSL: &str = include_str!("../shaders/threshold.wgsl");
pub const STAMP_WGSL: &str = include_str!("../shaders/stamp.wgsl");

impl GpuContext {
    /// The relative rounding error of one value stored in the stamp targets: 2⁻²⁴ for
    /// 32-bit floats, 2⁻¹¹ for the 16-bit ones of the GL backend. Parity tolerances on
    /// stamp values are multiples of it (ARCHITECTURE.md D14).
    pub fn stamp_precision(&self) -> f32 {
        if self.stamp_format == wgpu::TextureFormat::Rgba16Float {
            2f32.powi(-11)
        } else {
            2f32.powi(-24)
        }
    }

    /// Opens the best adapter wgpu finds (`WGPU_BACKEND` and the other wgpu environment
    /// variables apply) and compiles the pipelines.
    pub fn new() -> Result<Self, GpuError> {
        pollster::block_on(Self::new_async())
    }

    async fn new_async() -> Result<Self, GpuError> {
        // Vulkan, Metal or DX12 first; the GL backend only where none of them has an
        // adapter (probing GL first prints EGL noise on headless machines). WGPU_BACKEND
        // overrides the order.
        let orders: Vec<wgpu::Backends> = match wgpu::Backends::from_env() {
            Some(b) => vec![b],
            None => vec![wgpu::Backends::PRIMARY, wgpu::Backends::SECONDARY],
        };
        let mut failures = Vec::new();
        let mut found = None;
        for backends in orders {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            desc.backends = backends;
            let instance = wgpu::Instance::new(desc);
            match instance
                .request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    force_fallback_adapter: false,
                    compatible_surface: None,
                    apply_limit_buckets: false,
                })
                .await
            {
                Ok(a) => {
                    found = Some(a);
                    break;
                }
                Err(e) => failures.push(format!("{backends:?}: {e}")),
            }
        }
        let Some(adapter) = found else {
            return Err(GpuError::NoAdapter(failures.join("; ")));
        };
        let info = adapter.get_info();
        let downlevel = adapter.get_downlevel_capabilities();
        if !downlevel
            .flags
            .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        {
            return Err(GpuError::NoAdapter(format!(
                "adapter '{}' ({:?}) has no compute shaders",
                info.name, info.backend
            )));
        }
        let renderable = |f: wgpu::TextureFormat| {
            adapter
                .get_texture_format_features(f)
                .allowed_usages
                .contains(wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC)
        };
        let stamp_format = [
            wgpu::TextureFormat::Rgba32Float,
            wgpu::TextureFormat::Rgba16Float,
        ]
        .into_iter()
        .find(|&f| renderable(f))
        .ok_or_else(|| {
            GpuError::NoAdapter(format!(
                "adapter '{}' cannot render to a float texture",
                info.name
            ))
        })?;
        // Ask for everything the adapter offers: large frames need large storage bindings.
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("stf"),
                required_features: wgpu::Features::empty(),
                required_limits: adapter.limits(),
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| GpuError::NoAdapter(format!("{}: {e}", info.name)))?;
        // Errors are caught by scopes around each call; anything else is reported, not a
        // panic (wgpu's default).
        device.on_uncaptured_error(Arc::new(|e| log::error!("uncaptured wgpu error: {e}")));

        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let compute = |label: &str, source: &str| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let curvature = compute("curvature", CURVATURE_WGSL);
        let diffuse = compute("diffuse", DIFFUSE_WGSL);
        let threshold = compute("threshold", THRESHOLD_WGSL);
        let stamp = crate::raster::pipeline(&device, stamp_format);
        if let Some(e) = scope.pop().await {
            return Err(GpuError::Device(format!("building the pipelines: {e}")));
        }
        Ok(Self {
            device,
            queue,
            info,
            curvature,
            diffuse,
            threshold,
            stamp,
            stamp_format,
            detect_slots: (0..DETECT_SLOTS)
                .map(|_| Mutex::new(DetectSlot::default()))
                .collect(),
            raster_slot: Mutex::new(RasterSlot::default()),
            next_slot: Default::default(),
            read_back_bytes: Default::default(),
        })
    }

    /// The process-wide context, created on first use. A failure is remembered, so a
    /// machine without an adapter is probed once.
    pub fn shared() -> Result<Arc<GpuContext>, GpuError> {
        static SHARED: OnceLock<Result<Arc<GpuContext>, GpuError>> = OnceLock::new();
        SHARED
            .get_or_init(|| GpuContext::new().map(Arc::new))
            .clone()
    }

    /// "name (backend, device type)", for logs and benchmark reports.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?}, driver {} {})",
            self.info.name,
            self.info.backend,
            self.info.device_type,
            self.info.driver,
            self.info.driver_info
        )
    }

    /// A free detection slot if there is one, else waits for the next in turn.
    pub(crate) fn detect_slot(&self) -> MutexGuard<'_, DetectSlot> {
        let start = self
            .next_slot
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let n = self.detect_slots.len();
        for k in 0..n {
            if let Ok(g) = self.detect_slots[(start + k) % n].try_lock() {
                return g;
            }
        }
        lock(&self.detect_slots[start % n])
    }

    /// Records the commands of `record` in one encoder and submits them, inside a
    /// validation error scope: an error the device reports becomes [`GpuError::Device`]
    /// naming `what`.
    pub(crate) fn submit_checked(
        &self,
        what: &'static str,
        record: impl FnOnce(&mut wgpu::CommandEncoder),
    ) -> Result<wgpu::SubmissionIndex, GpuError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(what) });
        record(&mut enc);
        let submission = self.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device(format!("{what}: {e}")));
        }
        Ok(submission)
    }

    /// Waits for `submission` and for `slice`'s mapping, then hands the mapped bytes to
    /// `read`.
    /// Bytes read back from the device since the context opened: what a detection or a
    /// stamp raster costs on the bus back, for benchmarks and the mask-only test.
    pub fn bytes_read_back(&self) -> u64 {
        self.read_back_bytes
            .load(std::sync::atomic::Ordering::Relaxed)
    }

    pub(crate) fn read_back<T>(
        &self,
        buffer: &wgpu::Buffer,
        size: u64,
        submission: wgpu::SubmissionIndex,
        read: impl FnOnce(&[u8]) -> T,
    ) -> Result<T, GpuError> {
        let (tx, rx) = std::sync::mpsc::channel();
        buffer
            .slice(..size)
            .map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(|e| GpuError::Device(format!("waiting for the device: {e}")))?;
        // Another thread's poll may be the one that runs our callback: wait for it.
        rx.recv()
            .map_err(|_| GpuError::Device("the readback was dropped".into()))?
            .map_err(|e| GpuError::Device(format!("mapping the readback: {e}")))?;
        let out = {
            let view = buffer
                .get_mapped_range(..size)
                .map_err(|e| GpuError::Device(format!("reading the readback: {e}")))?;
            read(&view)
        };
        buffer.unmap();
        self.read_back_bytes
            .fetch_add(size, std::sync::atomic::Ordering::Relaxed);
        Ok(out)
    }
}

/// A poisoned slot only means another thread panicked mid-call; its buffers are rewritten
/// before every use, so the slot is still good.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// (x, y) workgroup counts covering `items` with 256-wide groups within the per-dimension
/// limit.
pub(crate) fn workgroups(items: usize, max_per_dimension: u32) -> (u32, u32) {
    let groups = items.div_ceil(256).max(1) as u64;
    let max = max_per_dimension.max(1) as u64;
    if groups <= max {
        (groups as u32, 1)
    } else {
        (max as u32, groups.div_ceil(max) as u32)
    }
}
