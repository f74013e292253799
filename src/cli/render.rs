//! `sa render`: one episode drawn by the page's renderer into PNG frames, offscreen.
//!
//! Contract: frames go to `OUT/frame-NNNNN.png` every `--every` ticks plus the last one; the
//! pilot is one of the simulated pilots, optionally assisted by a saved copilot.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use sa_agent::sharing::check_alpha;
use sa_episode::episode::{Assist, Episode};
use sa_episode::pilots::PilotKind;
use sa_render::offscreen::Offscreen;
use sa_render::{Camera, Exhaust, draw_through};
use sa_sim::{EnvConfig, SceneKind};

#[derive(clap::Args)]
pub struct RenderArgs {
    #[arg(long, default_value = "lander")]
    scene: SceneKind,
    /// none, sensor, goal-signal, laggy, noisy, optimal or heuristic.
    #[arg(long, default_value = "optimal")]
    pilot: PilotKind,
    /// A saved copilot (PATH.safetensors and PATH.json) that assists the pilot.
    #[arg(long)]
    copilot: Option<PathBuf>,
    /// The alpha the copilot shares control at (default: the pilot's, as in Table 1).
    #[arg(long)]
    alpha: Option<f32>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value_t = 5)]
    every: u32,
    #[arg(long, default_value_t = 600)]
    width: u32,
    #[arg(long, default_value_t = 400)]
    height: u32,
    #[arg(long, default_value = "out/frames")]
    out: PathBuf,
    /// top (the map) or fpv (the quadrotor's own camera); default: the scene's (fpv for
    /// the quadrotor, as the paper's participants saw it).
    #[arg(long)]
    view: Option<Camera>,
}

pub fn render(a: RenderArgs) -> Result<()> {
    if a.every == 0 || a.width == 0 || a.height == 0 || a.width > 4096 || a.height > 4096 {
        bail!("--every must be positive and the size within 1..=4096 pixels");
    }
    let mut env = EnvConfig::new(a.scene)
        .build()
        .expect("a scene's defaults build");
    let mut pilot = a.pilot.make(a.scene)?;
    let mut copilot = match &a.copilot {
        Some(path) => Some(super::train::read_copilot(path, a.scene)?),
        None => None,
    };
    let alpha = a.alpha.unwrap_or(a.pilot.paper_alpha());
    check_alpha(alpha).context("--alpha")?;
    let camera = a.view.unwrap_or(Camera::default_for(a.scene));
    if !camera.fits(a.scene) {
        bail!(
            "--view {}: the {} has no such camera",
            camera.name(),
            a.scene.name()
        );
    }
    let mut gpu = Offscreen::new(a.width, a.height)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut exhaust = Exhaust::new(a.seed);
    let mut episode = Episode::begin(env.as_mut(), 0, a.seed);
    pilot.reset(a.seed);
    let dt = 1.0 / env.fps() as f32;
    let mut written = 0;
    loop {
        let p = pilot.act(episode.obs(), &env.goal(), env.action_space());
        let assist = copilot.as_mut().map(|copilot| Assist {
            copilot,
            alpha,
            learn: false,
            shown: None,
        });
        let step = episode.step(env.as_mut(), p, assist).step;
        let view = env.view();
        exhaust.update(&view, dt);
        let last = step.outcome.is_some();
        if env.steps().is_multiple_of(a.every) || last {
            let pixels = gpu.draw(&draw_through(
                camera,
                &view,
                Some(&exhaust),
                a.width,
                a.height,
            ))?;
            save_png(
                &a.out.join(format!("frame-{:05}.png", env.steps())),
                a.width,
                a.height,
                &pixels,
            )?;
            written += 1;
        }
        if let Some(o) = step.outcome {
            println!(
                "{} frames of {} ticks ({o:?}) on {} -> {}",
                written,
                env.steps(),
                gpu.adapter_name,
                a.out.display()
            );
            return Ok(());
        }
    }
}

pub fn save_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(rgba)?;
    Ok(())
}
