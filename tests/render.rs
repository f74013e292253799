//! Reference images: the renderer draws fixed scene states offscreen and the pixels are
//! compared with committed PNGs.
//!
//! Tolerance: a channel may differ by up to 8 levels, and up to 0.5% of pixels may differ
//! by more. Software and hardware rasterizers disagree on edge coverage and on the last bit
//! of blending, so exact equality would fail across adapters while a broken drawing (a
//! missing lander, wrong colours, a stretched world) changes far more than 0.5% of pixels.
//!
//! Re-mint after a deliberate change to the drawing: `MINT_REFERENCE=1 cargo test --test render`.
#![cfg(not(target_arch = "wasm32"))]

use std::path::PathBuf;

use sa_render::offscreen::Offscreen;
use sa_render::{Exhaust, draw};
use sa_sim::{Env, Lander, LanderConfig, Quadrotor, QuadrotorConfig};

const CHANNEL_TOLERANCE: u8 = 8;
const MAX_DIFFERENT_FRACTION: f64 = 0.005;

fn reference(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(format!("{name}.png"))
}

fn read_png(path: &PathBuf) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; mint it with MINT_REFERENCE=1 cargo test --test render",
            path.display()
        )
    });
    let mut dec = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![
        0;
        dec.output_buffer_size()
            .expect("a reference image fits in memory")
    ];
    let info = dec.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn write_png(path: &PathBuf, w: u32, h: u32, rgba: &[u8]) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().unwrap().write_image_data(rgba).unwrap();
}

fn check(name: &str, w: u32, h: u32, pixels: &[u8]) {
    let path = reference(name);
    if std::env::var_os("MINT_REFERENCE").is_some() {
        write_png(&path, w, h, pixels);
        eprintln!("minted {}", path.display());
        return;
    }
    let (rw, rh, want) = read_png(&path);
    assert_eq!((rw, rh), (w, h), "{name}: size");
    let differing = pixels
        .chunks_exact(4)
        .zip(want.chunks_exact(4))
        .filter(|(a, b)| {
            a.iter()
                .zip(*b)
                .any(|(x, y)| x.abs_diff(*y) > CHANNEL_TOLERANCE)
        })
        .count();
    let frac = differing as f64 / (w * h) as f64;
    if frac > MAX_DIFFERENT_FRACTION {
        let got = std::env::temp_dir().join(format!("{name}-got.png"));
        write_png(&got, w, h, pixels);
        panic!(
            "{name}: {:.2}% of pixels differ (limit {:.2}%); this run's image is {}; if the change is deliberate, re-mint with MINT_REFERENCE=1 cargo test --test render",
            frac * 100.0,
            MAX_DIFFERENT_FRACTION * 100.0,
            got.display()
        );
    }
}

fn gpu(w: u32, h: u32) -> Offscreen {
    Offscreen::new(w, h).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn lander_in_flight_with_flames_matches_its_reference() {
    let mut env = Lander::new(LanderConfig::default());
    env.reset(1);
    let mut ex = Exhaust::new(1);
    for t in 0..40 {
        // Main engine with a little steering, so both flames and particles show.
        env.step(if t % 4 == 0 { 5 } else { 4 });
        ex.update(&env.view(), 0.02);
    }
    let (w, h) = (600, 400);
    let px = gpu(w, h).draw(&draw(&env.view(), Some(&ex), w, h)).unwrap();
    check("lander-flight", w, h, &px);
}

/// Climbing above the view: the terrain keeps its scale, the lander is cut under the time
/// bar and a marker at the top says where it is.
#[test]
fn lander_above_the_view_is_marked_at_its_top() {
    let mut env = Lander::new(LanderConfig::default());
    env.reset(0);
    let mut ex = Exhaust::new(0);
    for _ in 0..90 {
        env.step(4);
        ex.update(&env.view(), 0.02);
    }
    let (w, h) = (600, 400);
    let px = gpu(w, h).draw(&draw(&env.view(), Some(&ex), w, h)).unwrap();
    check("lander-above-view", w, h, &px);
}

#[test]
fn crashed_lander_in_a_wide_canvas_is_letterboxed_red() {
    let mut env = Lander::new(LanderConfig::default());
    env.reset(2);
    while env.step(1).outcome.is_none() {}
    let (w, h) = (640, 300);
    let px = gpu(w, h).draw(&draw(&env.view(), None, w, h)).unwrap();
    // The letterbox bars are the clear colour, the world's sky is red-tinted.
    let at = |x: u32, y: u32| &px[((y * w + x) * 4) as usize..((y * w + x) * 4 + 3) as usize];
    assert!(at(w / 2, 20)[0] > at(w / 2, 20)[2], "sky not tinted red");
    assert!(at(2, 20)[0] < 20, "letterbox bar not dark");
    check("lander-crash-wide", w, h, &px);
}

#[test]
fn quadrotor_from_above_matches_its_reference() {
    let mut env = Quadrotor::new(QuadrotorConfig::default());
    env.reset(5);
    for _ in 0..20 {
        env.step(2);
    }
    let (w, h) = (400, 400);
    let px = gpu(w, h).draw(&draw(&env.view(), None, w, h)).unwrap();
    check("quadrotor", w, h, &px);
}

/// The drone's own camera at three fixed poses: high in the middle facing the red chair,
/// low in a corner looking across the room, and just above the pad looking down at it.
#[test]
fn quadrotor_first_person_views_match_their_references() {
    use sa_render::fpv;
    use sa_sim::SceneView;
    let mut env = Quadrotor::new(QuadrotorConfig::default());
    env.reset(5);
    let SceneView::Quadrotor(base) = env.view() else {
        unreachable!("a quadrotor's view")
    };
    let (w, h) = (480, 320);
    let poses = [
        ("quadrotor-fpv-centre", [0.0, 0.0, 2.0], 0.0),
        ("quadrotor-fpv-corner", [-1.8, -1.8, 0.8], 0.8),
        (
            "quadrotor-fpv-over-pad",
            [base.pad[0] - 0.9, base.pad[1], 1.0],
            0.0,
        ),
    ];
    let mut off = gpu(w, h);
    for (name, pos, yaw) in poses {
        let mut v = base.clone();
        v.pos = pos;
        v.yaw = yaw;
        let px = off.draw(&fpv::draw(&v, w, h)).unwrap();
        check(name, w, h, &px);
    }
}

/// The depth buffer, not the drawing order, decides what is hidden: a near red triangle
/// drawn first stays in front of a far blue one drawn over it; at equal depths (the flat
/// views) the later one covers the earlier.
#[test]
fn a_nearer_triangle_drawn_first_stays_in_front() {
    use sa_render::Frame;
    let tri = |z: f32, rgba: [f32; 4]| -> Vec<f32> {
        [[-0.8f32, -0.8], [0.8, -0.8], [0.0, 0.8]]
            .iter()
            .flat_map(|p| [p[0], p[1], z, rgba[0], rgba[1], rgba[2], rgba[3]])
            .collect()
    };
    let (red, blue) = ([1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]);
    let centre = |px: &[u8]| {
        let i = ((32 * 64 + 32) * 4) as usize;
        [px[i], px[i + 1], px[i + 2]]
    };
    let mut off = gpu(64, 64);
    let frame = |near_first: bool, z_red: f32, z_blue: f32| Frame {
        vertices: if near_first {
            [tri(z_red, red), tri(z_blue, blue)].concat()
        } else {
            [tri(z_blue, blue), tri(z_red, red)].concat()
        },
        clear: [0.0, 0.0, 0.0, 1.0],
    };
    assert_eq!(
        centre(&off.draw(&frame(true, 0.2, 0.8)).unwrap()),
        [255, 0, 0]
    );
    assert_eq!(
        centre(&off.draw(&frame(false, 0.2, 0.8)).unwrap()),
        [255, 0, 0]
    );
    assert_eq!(
        centre(&off.draw(&frame(true, 0.0, 0.0)).unwrap()),
        [0, 0, 255]
    );
}
