//! The GPU: an adapter, its device and queue, and the errors the device reports.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::{AdapterSummary, RenderError};

/// A device ready for compute work, with its errors captured instead of panicking.
#[derive(Debug)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub limits: wgpu::Limits,
    pub adapter: AdapterSummary,
    errors: Arc<Mutex<Vec<String>>>,
    lost: Arc<Mutex<Option<String>>>,
    /// How long a batch may take before the device is declared hung.
    pub timeout: Duration,
}

impl GpuContext {
    /// Opens the first adapter wgpu offers (honouring `WGPU_BACKEND`, and
    /// `WGPU_ADAPTER_NAME`, a substring of the adapter's name), with the adapter's own
    /// limits so that large artwork fits where the hardware allows it.
    pub fn new() -> Result<Self, RenderError> {
        pollster::block_on(Self::new_async())
    }

    async fn new_async() -> Result<Self, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = match std::env::var("WGPU_ADAPTER_NAME") {
            Ok(wanted) => {
                let adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
                let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
                adapters
                    .into_iter()
                    .find(|a| {
                        a.get_info()
                            .name
                            .to_lowercase()
                            .contains(&wanted.to_lowercase())
                    })
                    .ok_or_else(|| RenderError::NoAdapter {
                        why: format!(
                            "WGPU_ADAPTER_NAME={wanted} matches none of the adapters found ({})",
                            if names.is_empty() {
                                "none".to_string()
                            } else {
                                names.join(", ")
                            }
                        ),
                        wanted: Some(wanted.clone()),
                        found: names.clone(),
                    })?
            }
            Err(_) => instance
                .request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    ..Default::default()
                })
                .await
                .map_err(|e| RenderError::NoAdapter {
                    wanted: None,
                    found: Vec::new(),
                    why: e.to_string(),
                })?,
        };
        let info = adapter.get_info();
        let summary = AdapterSummary {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: format!("{} {}", info.driver, info.driver_info)
                .trim()
                .to_string(),
        };
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("coincide"),
                required_features: wgpu::Features::empty(),
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| RenderError::NoAdapter {
                wanted: None,
                found: vec![summary.name.clone()],
                why: format!("{}: {e}", summary.name),
            })?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let lost = Arc::new(Mutex::new(None));
        let lost_sink = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut l) = lost_sink.lock() {
                *l = Some(format!("{reason:?}: {message}"));
            }
        });
        Ok(Self {
            device,
            queue,
            limits,
            adapter: summary,
            errors,
            lost,
            timeout: Duration::from_secs(60),
        })
    }

    /// The device-lost message, if the device has been lost.
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|l| l.clone())
    }

    /// Errors the device reported outside any error scope since the last call.
    pub fn take_errors(&self) -> Vec<String> {
        self.errors
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default()
    }

    /// Fails if the device is lost or has reported an error.
    /// Compiles a compute pipeline from `wgsl` (entry point `entry`) with one bind group
    /// of `bindings`; a shader or validation error is returned, not panicked, naming
    /// `name` (`flux`, `edge flux`).
    pub fn compute_pipeline(
        &self,
        name: &str,
        wgsl: &str,
        entry: &str,
        bindings: &[wgpu::BindGroupLayoutEntry],
    ) -> Result<(wgpu::ComputePipeline, wgpu::BindGroupLayout), RenderError> {
        let device = &self.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(name),
            source: wgpu::ShaderSource::Wgsl(wgsl.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(name),
            entries: bindings,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(name),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(name),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Shader {
                message: e.to_string(),
            });
        }
        self.check(&format!("compiling the {name} shader"))?;
        Ok((pipeline, layout))
    }

    pub fn check(&self, during: &str) -> Result<(), RenderError> {
        if let Some(why) = self.lost() {
            return Err(RenderError::DeviceLost {
                during: during.to_owned(),
                why,
            });
        }
        let errors = self.take_errors();
        if errors.is_empty() {
            Ok(())
        } else {
            Err(RenderError::Gpu {
                during: during.to_owned(),
                message: errors.join("; "),
            })
        }
    }
}
