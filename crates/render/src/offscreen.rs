//! Native offscreen rendering (lavapipe or any other adapter): the page's renderer drawing
//! into a texture that is read back as RGBA8 pixels, for PNG frames and reference images.
//!
//! Contract: [`Offscreen::new`] finds an adapter (software ones included) or says why not;
//! [`Offscreen::draw`] returns `width * height * 4` bytes, rows top to bottom.

use thiserror::Error;

use super::draw::Frame;
use super::gpu::{Readback, Renderer};

#[derive(Debug, Error)]
pub enum OffscreenError {
    #[error(
        "no graphics adapter: {0} (on Debian, `apt-get install mesa-vulkan-drivers` gives the lavapipe software adapter)"
    )]
    NoAdapter(String),
    #[error("no device: {0}")]
    NoDevice(String),
    #[error("reading the frame back failed: {0}")]
    Readback(String),
}

pub struct Offscreen {
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: Renderer,
    target: Readback,
    pub adapter_name: String,
}

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

impl Offscreen {
    pub fn new(width: u32, height: u32) -> Result<Self, OffscreenError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::all(),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::LowPower,
            ..Default::default()
        }))
        .map_err(|e| OffscreenError::NoAdapter(e.to_string()))?;
        let adapter_name = adapter.get_info().name;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("offscreen"),
            required_limits:
                wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| OffscreenError::NoDevice(e.to_string()))?;
        let target = Readback::new(&device, FORMAT, width, height);
        let mut renderer = Renderer::new(&device, FORMAT);
        renderer.resize(width, height);
        Ok(Offscreen {
            device,
            queue,
            renderer,
            target,
            adapter_name,
        })
    }

    pub fn size(&self) -> (u32, u32) {
        (self.target.width, self.target.height)
    }

    /// Draws the frame and reads it back.
    pub fn draw(&mut self, frame: &Frame) -> Result<Vec<u8>, OffscreenError> {
        self.target
            .draw(&mut self.renderer, &self.device, &self.queue, frame);
        let slice = self.target.buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| OffscreenError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| OffscreenError::Readback(e.to_string()))?
            .map_err(|e| OffscreenError::Readback(e.to_string()))?;
        let pixels = {
            let data = slice
                .get_mapped_range()
                .map_err(|e| OffscreenError::Readback(e.to_string()))?;
            self.target.unpad(&data)
        };
        self.target.buffer.unmap();
        Ok(pixels)
    }
}
