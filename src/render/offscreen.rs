//! Native offscreen rendering (lavapipe or any other adapter): the page's renderer drawing
//! into a texture that is read back as RGBA8 pixels, for PNG frames and reference images.
//!
//! Contract: [`Offscreen::new`] finds an adapter (software ones included) or says why not;
//! [`Offscreen::draw`] returns `width * height * 4` bytes, rows top to bottom.

use thiserror::Error;

use super::draw::Frame;
use super::gpu::Renderer;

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
    texture: wgpu::Texture,
    buffer: wgpu::Buffer,
    width: u32,
    height: u32,
    padded_row: u32,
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
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen target"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let padded_row = (width * 4).div_ceil(256) * 256;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row * height) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut renderer = Renderer::new(&device, FORMAT);
        renderer.resize(width, height);
        Ok(Offscreen {
            device,
            queue,
            renderer,
            texture,
            buffer,
            width,
            height,
            padded_row,
            adapter_name,
        })
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Draws the frame and reads it back.
    pub fn draw(&mut self, frame: &Frame) -> Result<Vec<u8>, OffscreenError> {
        let view = self.texture.create_view(&Default::default());
        self.renderer
            .render(&self.device, &self.queue, &view, frame);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);
        let slice = self.buffer.slice(..);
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
        let mut pixels = Vec::with_capacity((self.width * self.height * 4) as usize);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| OffscreenError::Readback(e.to_string()))?;
            for row in 0..self.height {
                let start = (row * self.padded_row) as usize;
                pixels.extend_from_slice(&data[start..start + (self.width * 4) as usize]);
            }
        }
        self.buffer.unmap();
        Ok(pixels)
    }
}
