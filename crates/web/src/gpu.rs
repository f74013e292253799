//! The page's graphics: the wgpu surface on the canvas (WebGPU, else WebGL2), presenting a
//! frame, and the offscreen readback the browser tests assert pixels with.
//!
//! Contract: [`Gpu::present`] draws one frame of triangles to the canvas or says why it
//! skipped it; nothing here knows the game.

use std::cell::RefCell;
use std::rc::Rc;

use super::error::PageError;
use sa_render::{Frame, Renderer};

pub struct Gpu {
    /// Kept for the page's lifetime, with the adapter, so nothing the device came from is
    /// released while it runs.
    _instance: wgpu::Instance,
    _adapter: wgpu::Adapter,
    pub surface: wgpu::Surface<'static>,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub config: wgpu::SurfaceConfiguration,
    pub renderer: Renderer,
    /// In words: WebGPU or WebGL2.
    pub backend: String,
}

pub async fn init(canvas: web_sys::HtmlCanvasElement) -> Result<Gpu, PageError> {
    let instance = wgpu::util::new_instance_with_webgpu_detection(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    })
    .await;
    let (w, h) = (canvas.width(), canvas.height());
    let surface = instance
        .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
        .map_err(|e| PageError::NoGraphics(e.to_string()))?;
    let adapter = instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            compatible_surface: Some(&surface),
            ..Default::default()
        })
        .await
        .map_err(|e| PageError::NoGraphics(e.to_string()))?;
    let info = adapter.get_info();
    let (device, queue) = adapter
        .request_device(&wgpu::DeviceDescriptor {
            label: Some("page"),
            required_limits: wgpu::Limits::downlevel_webgl2_defaults()
                .using_resolution(adapter.limits()),
            ..Default::default()
        })
        .await
        .map_err(|e| PageError::NoDevice(e.to_string()))?;
    let caps = surface.get_capabilities(&adapter);
    // Colours are authored for a plain (non-sRGB) target.
    // The browser's preferred canvas format is bgra8unorm; headless Chromium's compositor
    // shows a WebGPU canvas of another format as blank.
    let format = [wgpu::TextureFormat::Bgra8Unorm]
        .into_iter()
        .find(|f| caps.formats.contains(f))
        .or_else(|| caps.formats.iter().copied().find(|f| !f.is_srgb()))
        .or_else(|| caps.formats.first().copied())
        .ok_or(PageError::NoSurfaceFormat)?;
    let config = wgpu::SurfaceConfiguration {
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        format,
        width: w.max(1),
        height: h.max(1),
        present_mode: wgpu::PresentMode::Fifo,
        desired_maximum_frame_latency: 2,
        alpha_mode: caps.alpha_modes[0],
        view_formats: vec![],
        color_space: wgpu::SurfaceColorSpace::Auto,
    };
    surface.configure(&device, &config);
    let mut renderer = Renderer::new(&device, format);
    renderer.resize(config.width, config.height);
    Ok(Gpu {
        _instance: instance,
        _adapter: adapter,
        surface,
        device,
        queue,
        config,
        renderer,
        backend: backend_name(info.backend).into(),
    })
}

/// The backend as a person names it.
fn backend_name(b: wgpu::Backend) -> &'static str {
    match b {
        wgpu::Backend::BrowserWebGpu => "WebGPU",
        wgpu::Backend::Gl => "WebGL2",
        _ => "other",
    }
}

impl Gpu {
    /// Matches the surface to the canvas's displayed size (times the pixel ratio).
    pub fn fit(&mut self, canvas: &web_sys::HtmlCanvasElement) {
        let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
        let (cw, ch) = (
            (canvas.client_width() as f64 * ratio).round() as u32,
            (canvas.client_height() as f64 * ratio).round() as u32,
        );
        let limit = self.device.limits().max_texture_dimension_2d;
        let (cw, ch) = (cw.clamp(1, limit), ch.clamp(1, limit));
        if (cw, ch) != (self.config.width, self.config.height) {
            canvas.set_width(cw);
            canvas.set_height(ch);
            self.config.width = cw;
            self.config.height = ch;
            self.surface.configure(&self.device, &self.config);
            self.renderer.resize(cw, ch);
        }
    }

    /// Draws `frame` to the canvas; `Err` names why no frame was presented.
    pub fn present(&mut self, frame: &Frame) -> Result<(), &'static str> {
        let texture = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.device, &self.config);
                return Err("outdated or lost");
            }
            wgpu::CurrentSurfaceTexture::Timeout => return Err("timeout"),
            wgpu::CurrentSurfaceTexture::Occluded => return Err("occluded"),
            _ => return Err("validation"),
        };
        let target = texture.texture.create_view(&Default::default());
        self.renderer
            .render(&self.device, &self.queue, &target, frame);
        self.queue.present(texture);
        Ok(())
    }

    /// The renderer's size in pixels.
    pub fn size(&self) -> (u32, u32) {
        self.renderer.size()
    }
}

/// Draws the current frame with the page's device into an offscreen texture and reads it
/// back: the fraction of lit pixels, as JSON. (Headless Chromium shows a SwiftShader WebGPU
/// canvas as blank to screenshots and `toDataURL`, and rejects this readback's `mapAsync` with
/// "A valid external Instance reference no longer exists"; on WebGL2, and on WebGPU with a
/// real GPU, it reads the renderer's pixels.)
/// Starts drawing now (while the caller holds the GPU) and returns the readback to await,
/// which holds nothing of the caller's.
pub fn pixel_check(
    gpu: &Gpu,
    frame_for: impl FnOnce(u32, u32) -> Frame,
) -> impl std::future::Future<Output = Result<String, PageError>> + 'static {
    let (device, target, scope) = {
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (w, h) = (gpu.config.width.min(480), gpu.config.height.min(320));
        let mut renderer = Renderer::new(&gpu.device, gpu.config.format);
        renderer.resize(w, h);
        let target = sa_render::gpu::Readback::new(&gpu.device, gpu.config.format, w, h);
        target.draw(&mut renderer, &gpu.device, &gpu.queue, &frame_for(w, h));
        (gpu.device.clone(), target, scope)
    };
    async move {
        let done: Rc<RefCell<Option<Result<(), wgpu::BufferAsyncError>>>> = Rc::default();
        let d = done.clone();
        target
            .buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| *d.borrow_mut() = Some(r));
        if let Some(e) = scope.pop().await {
            return Err(PageError::Readback {
                stage: "drawing the readback frame",
                detail: e.to_string(),
            });
        }
        for _ in 0..500 {
            let _ = device.poll(wgpu::PollType::Poll);
            if done.borrow().is_some() {
                break;
            }
            super::dom::sleep_ms(10).await;
        }
        let result = done.borrow_mut().take();
        match result {
            Some(Ok(())) => {}
            Some(Err(e)) => {
                return Err(PageError::Readback {
                    stage: "mapping the readback failed",
                    detail: e.to_string(),
                });
            }
            None => {
                return Err(PageError::Readback {
                    stage: "the readback",
                    detail: "it did not complete in 5 s".into(),
                });
            }
        }
        let pixels =
            {
                let data = target.buffer.slice(..).get_mapped_range().map_err(|e| {
                    PageError::Readback {
                        stage: "reading the mapped readback",
                        detail: e.to_string(),
                    }
                })?;
                target.unpad(&data)
            };
        target.buffer.unmap();
        let lit = pixels
            .chunks_exact(4)
            .filter(|p| u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2]) > 120)
            .count();
        Ok(serde_json::json!({
            "width": target.width,
            "height": target.height,
            "lit_fraction": lit as f64 / (pixels.len() / 4).max(1) as f64,
        })
        .to_string())
    }
}
