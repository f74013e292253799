//! Scene state -> coloured triangles in clip space. Pure: no GPU, no clock, no platform.
//!
//! Contract: [`draw`] reads a [`SceneView`] (and the cosmetic [`Exhaust`]) and returns a
//! [`Frame`] of triangles, the world letterboxed into the target's aspect ratio so nothing is
//! stretched at any canvas size. Everything here is a pure function of its inputs, so the
//! same state draws the same pixels on every backend.

use sa_sim::lander::{H, HULL_POLY, LEG_HALF, LanderView, SCALE, W};
use sa_sim::quadrotor::{BOUND_XY, LAND_Z, OBJECTS, PAD_RADIUS, QuadrotorView, START_Z};
use sa_sim::rng::SimRng;
use sa_sim::{Outcome, SceneView};

/// Floats per vertex: x, y, depth (clip space), r, g, b, a. The flat views draw everything
/// at depth 0, in order (the depth test passes equal depths, so later triangles cover
/// earlier ones); the first-person view gives each vertex its own.
pub const VERTEX_FLOATS: usize = 7;

pub type Rgba = [f32; 4];

/// The lander's drawn world: Gymnasium's viewport and a strip of sky above it, because the
/// lander starts at the viewport's top edge (Gymnasium's spawn height `H`), so the top of its
/// hull, 17 px above its centre, would be cut off in the first frame. The strip holds the
/// hull through the initial push's whole rise too (the regression test below checks 200
/// seeds under both presets).
pub const LANDER_VIEW_H: f32 = H + 2.2;

/// The top share of every top-down view left to the page's banner (the task, why an episode
/// ended, the drone's instruments), so that it never covers the scene, its time bar or an
/// object: the world is drawn below it, sky above.
pub const BANNER_SHARE: f32 = 0.12;

/// The height of the lander's view: the world and its strip of sky, and the banner's share
/// on top. Fixed, so the terrain keeps its scale however high the lander flies (the view once
/// grew with the hull and the terrain shrank from 906 to 676 px wide as it climbed).
pub const LANDER_VIEW_TOTAL_H: f32 = LANDER_VIEW_H / (1.0 - BANNER_SHARE);

/// Where the lander's time bar runs: at the top of that strip, above the hull through its
/// spawn and first rise, and above all of Gymnasium's viewport.
const LANDER_TIME_BAR: [f32; 2] = [H + 1.9, H + 2.1];

/// What of the lander is drawn ends here, just under the time bar: a lander flying higher is
/// cut there and [`off_screen_marker`] shows where it is, so the bar never crosses it.
const LANDER_CEILING: f32 = LANDER_TIME_BAR[0] - 0.1;

pub const SKY: Rgba = [0.02, 0.02, 0.06, 1.0];
const TERRAIN: Rgba = [0.93, 0.93, 0.93, 1.0];
const HULL: Rgba = [0.50, 0.40, 0.90, 1.0];
const HULL_EDGE: Rgba = [0.30, 0.30, 0.50, 1.0];
const LEG: Rgba = [0.50, 0.40, 0.90, 1.0];
const LEG_TOUCH: Rgba = [0.35, 0.85, 0.35, 1.0];
const FLAG_POLE: Rgba = [0.9, 0.9, 0.9, 1.0];
const FLAG: Rgba = [0.8, 0.8, 0.0, 1.0];
/// A flag's cloth, metres from its pole.
const FLAG_CLOTH: f32 = 25.0 / SCALE;
const FLAME: Rgba = [1.0, 0.55, 0.1, 1.0];
pub(crate) const SUCCESS: Rgba = [0.2, 0.8, 0.3, 1.0];
pub(crate) const FAILURE: Rgba = [0.85, 0.2, 0.2, 1.0];
pub(crate) const BAR_BG: Rgba = [0.25, 0.25, 0.3, 1.0];
pub(crate) const BAR: Rgba = [0.6, 0.7, 0.95, 1.0];

/// The quadrotor's four objects as drawn (and as the page's task line shows the target):
/// red chair, gray chair, white boards, door, in `quadrotor::OBJECTS` order.
pub const OBJECT_COLOURS: [Rgba; 4] = [
    [0.85, 0.2, 0.2, 1.0],
    [0.55, 0.55, 0.58, 1.0],
    [0.95, 0.95, 0.95, 1.0],
    [0.55, 0.35, 0.2, 1.0],
];

/// Triangles ready for the GPU, plus the clear colour (the sky, tinted by the outcome).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub vertices: Vec<f32>,
    pub clear: Rgba,
}

impl Frame {
    pub fn vertex_count(&self) -> usize {
        self.vertices.len() / VERTEX_FLOATS
    }
}

/// Maps world coordinates (a `w x h` box with its lower-left corner at the origin) into clip
/// space, letterboxed into a `target_w x target_h` target.
#[derive(Clone, Copy, Debug)]
struct Mapper {
    sx: f32,
    sy: f32,
    w: f32,
    h: f32,
}

impl Mapper {
    fn new(w: f32, h: f32, target_w: u32, target_h: u32) -> Self {
        let (tw, th) = (target_w.max(1) as f32, target_h.max(1) as f32);
        let (world, target) = (w / h, tw / th);
        // Fraction of each clip axis the world covers.
        let (sx, sy) = if target > world {
            (world / target, 1.0)
        } else {
            (1.0, target / world)
        };
        Mapper { sx, sy, w, h }
    }

    fn map(&self, p: [f32; 2]) -> [f32; 2] {
        [
            (p[0] / self.w * 2.0 - 1.0) * self.sx,
            (p[1] / self.h * 2.0 - 1.0) * self.sy,
        ]
    }
}

struct Painter {
    m: Mapper,
    out: Vec<f32>,
    /// Nothing is drawn above this height (world units): the lander's [`LANDER_CEILING`].
    ceiling: f32,
}

impl Painter {
    fn new(m: Mapper, out: Vec<f32>) -> Self {
        Painter {
            m,
            out,
            ceiling: f32::INFINITY,
        }
    }

    fn tri(&mut self, a: [f32; 2], b: [f32; 2], c: [f32; 2], col: Rgba) {
        if a[1] <= self.ceiling && b[1] <= self.ceiling && c[1] <= self.ceiling {
            return self.emit([a, b, c], col);
        }
        // Cut at the ceiling (one edge of Sutherland-Hodgman): at most a quadrilateral
        // remains, drawn as two triangles.
        let mut kept: Vec<[f32; 2]> = Vec::with_capacity(4);
        let pts = [a, b, c];
        for k in 0..3 {
            let (p, q) = (pts[k], pts[(k + 1) % 3]);
            let (p_in, q_in) = (p[1] <= self.ceiling, q[1] <= self.ceiling);
            if p_in {
                kept.push(p);
            }
            if p_in != q_in {
                let t = (self.ceiling - p[1]) / (q[1] - p[1]);
                kept.push([p[0] + t * (q[0] - p[0]), self.ceiling]);
            }
        }
        for i in 1..kept.len().saturating_sub(1) {
            self.emit([kept[0], kept[i], kept[i + 1]], col);
        }
    }

    fn emit(&mut self, pts: [[f32; 2]; 3], col: Rgba) {
        for p in pts {
            let q = self.m.map(p);
            self.out
                .extend_from_slice(&[q[0], q[1], 0.0, col[0], col[1], col[2], col[3]]);
        }
    }

    /// A convex polygon as a fan.
    fn convex(&mut self, pts: &[[f32; 2]], col: Rgba) {
        for i in 1..pts.len().saturating_sub(1) {
            self.tri(pts[0], pts[i], pts[i + 1], col);
        }
    }

    fn rect(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, col: Rgba) {
        self.convex(&[[x0, y0], [x1, y0], [x1, y1], [x0, y1]], col);
    }

    /// A thick line segment.
    fn line(&mut self, a: [f32; 2], b: [f32; 2], width: f32, col: Rgba) {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt().max(1e-6);
        let (nx, ny) = (-dy / len * width / 2.0, dx / len * width / 2.0);
        self.convex(
            &[
                [a[0] + nx, a[1] + ny],
                [b[0] + nx, b[1] + ny],
                [b[0] - nx, b[1] - ny],
                [a[0] - nx, a[1] - ny],
            ],
            col,
        );
    }

    fn disc(&mut self, c: [f32; 2], r: f32, col: Rgba) {
        let n = 20;
        let pts: Vec<[f32; 2]> = (0..n)
            .map(|k| {
                let a = k as f32 / n as f32 * core::f32::consts::TAU;
                [c[0] + r * libm::cosf(a), c[1] + r * libm::sinf(a)]
            })
            .collect();
        self.convex(&pts, col);
    }
}

/// Cosmetic exhaust particles: born where an engine fires, drift and fade. Not part of the
/// simulation; the caller advances them once per drawn tick with [`Exhaust::update`].
#[derive(Clone, Debug)]
pub struct Exhaust {
    rng: SimRng,
    particles: Vec<Particle>,
}

#[derive(Clone, Copy, Debug)]
struct Particle {
    pos: [f32; 2],
    vel: [f32; 2],
    life: f32,
}

impl Exhaust {
    pub fn new(seed: u64) -> Self {
        Exhaust {
            rng: SimRng::new(seed),
            particles: Vec::new(),
        }
    }

    pub fn clear(&mut self) {
        self.particles.clear();
    }

    pub fn len(&self) -> usize {
        self.particles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// Advances by `dt` seconds and spawns particles for the engines `view` says fired.
    pub fn update(&mut self, view: &SceneView, dt: f32) {
        for p in &mut self.particles {
            p.pos[0] += p.vel[0] * dt;
            p.pos[1] += p.vel[1] * dt;
            p.vel[1] -= 2.0 * dt;
            p.life -= dt / 0.6;
        }
        self.particles.retain(|p| p.life > 0.0);
        let SceneView::Lander(v) = view else { return };
        if v.outcome.is_some() {
            return;
        }
        let (s, c) = (libm::sinf(v.hull.angle), libm::cosf(v.hull.angle));
        // Hull-frame offset -> world.
        let at = |dx: f32, dy: f32| [v.hull.x + c * dx - s * dy, v.hull.y + s * dx + c * dy];
        let dir = |dx: f32, dy: f32| [c * dx - s * dy, s * dx + c * dy];
        if v.main_power > 0.0 {
            for _ in 0..3 {
                let spread = self.rng.uniform(-0.8, 0.8);
                let d = dir(spread, -4.0 - self.rng.unit() * 2.0);
                self.particles.push(Particle {
                    pos: at(0.0, -0.5),
                    vel: d,
                    life: 1.0,
                });
            }
        }
        if v.side_dir != 0 {
            let side = f32::from(v.side_dir);
            let d = dir(-side * 4.0, self.rng.uniform(-0.6, 0.6));
            self.particles.push(Particle {
                pos: at(side * 0.45, 0.2),
                vel: d,
                life: 0.7,
            });
        }
        // A bound, so a held key can never grow the buffer without limit.
        let excess = self.particles.len().saturating_sub(400);
        self.particles.drain(..excess);
    }
}

/// Draws a scene into a target of `width x height` pixels.
pub fn draw(view: &SceneView, exhaust: Option<&Exhaust>, width: u32, height: u32) -> Frame {
    match view {
        SceneView::Lander(v) => lander(v, exhaust, width, height),
        SceneView::Quadrotor(v) => quadrotor(v, width, height),
    }
}

/// The copilot's belief about the goal, for the researcher's eye: one faint marker on the
/// terrain at each candidate pad (the goal slot's normalised x), as opaque as it is
/// probable. Drawn over a frame already made by [`draw`]; the lander only (the quadrotor's
/// goal has no candidate set), so other views are left as they are.
pub fn draw_belief(
    frame: &mut Frame,
    view: &SceneView,
    belief: &[(f32, f64)],
    width: u32,
    height: u32,
) {
    let SceneView::Lander(v) = view else { return };
    let mut p = Painter::new(
        Mapper::new(W, LANDER_VIEW_TOTAL_H, width, height),
        std::mem::take(&mut frame.vertices),
    );
    for &(goal, prob) in belief {
        let x = (goal + 1.0) * W / 2.0;
        let y = terrain_height(&v.terrain, x);
        let a = (prob as f32).clamp(0.0, 1.0);
        if a < 0.02 {
            continue;
        }
        let (hw, top) = (12.0 / SCALE, y + 36.0 / SCALE);
        p.convex(
            &[[x - hw, top], [x + hw, top], [x, y + 4.0 / SCALE]],
            [BELIEF[0], BELIEF[1], BELIEF[2], 0.15 + 0.6 * a],
        );
    }
    frame.vertices = p.out;
}

const BELIEF: Rgba = [0.3, 0.9, 1.0, 1.0];

/// The authors' human game's outcome colours: the lander green on a success, red on any
/// other end (a crash, a timeout, out of bounds, a landing off the pad).
pub const SUCCESS_GREEN: Rgba = [0.15, 0.80, 0.25, 1.0];
pub const FAILURE_RED: Rgba = [0.90, 0.15, 0.15, 1.0];

/// Paints the ended lander's hull in its outcome's colour (a study's `outcome_colors`);
/// nothing while the episode runs.
pub fn draw_outcome_color(frame: &mut Frame, view: &SceneView, width: u32, height: u32) {
    let SceneView::Lander(v) = view else { return };
    let Some(outcome) = v.outcome else { return };
    let color = match outcome {
        Outcome::Success => SUCCESS_GREEN,
        _ => FAILURE_RED,
    };
    let mut p = Painter::new(
        Mapper::new(W, LANDER_VIEW_TOTAL_H, width, height),
        std::mem::take(&mut frame.vertices),
    );
    p.ceiling = LANDER_CEILING;
    let (s, c) = (libm::sinf(v.hull.angle), libm::cosf(v.hull.angle));
    let hull: Vec<[f32; 2]> = HULL_POLY
        .iter()
        .map(|&[dx, dy]| {
            let (dx, dy) = (dx / SCALE, dy / SCALE);
            [v.hull.x + c * dx - s * dy, v.hull.y + s * dx + c * dy]
        })
        .collect();
    p.convex(&hull, color);
    // The legs take the hull's colour: green legs beside a red hull read as a landing.
    for leg in &v.legs {
        p.convex(&leg_corners(leg), color);
    }
    frame.vertices = p.out;
}

/// A leg's rectangle at its simulated pose.
fn leg_corners(leg: &sa_sim::lander::Pose2) -> [[f32; 2]; 4] {
    let (s, c) = (libm::sinf(leg.angle), libm::cosf(leg.angle));
    let (hx, hy) = (LEG_HALF[0], LEG_HALF[1]);
    let corner = |dx: f32, dy: f32| [leg.x + c * dx - s * dy, leg.y + s * dx + c * dy];
    [
        corner(-hx, -hy),
        corner(hx, -hy),
        corner(hx, hy),
        corner(-hx, hy),
    ]
}

/// The terrain's height at `x`, between its surface points.
fn terrain_height(terrain: &[[f32; 2]], x: f32) -> f32 {
    for seg in terrain.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        if x >= a[0] && x <= b[0] {
            let t = if b[0] > a[0] {
                (x - a[0]) / (b[0] - a[0])
            } else {
                0.0
            };
            return a[1] + t * (b[1] - a[1]);
        }
    }
    terrain.last().map_or(0.0, |q| q[1])
}

fn outcome_tint(outcome: Option<Outcome>) -> Rgba {
    match outcome {
        Some(Outcome::Success) => [0.04, 0.18, 0.06, 1.0],
        Some(_) => [0.22, 0.03, 0.03, 1.0],
        None => SKY,
    }
}

/// The episode's time used, as a thin bar across the world from `y0` to `y1`.
fn time_bar(
    p: &mut Painter,
    steps: u32,
    max_steps: u32,
    w: f32,
    [y0, y1]: [f32; 2],
    outcome: Option<Outcome>,
) {
    let frac = (steps as f32 / max_steps.max(1) as f32).clamp(0.0, 1.0);
    let (x0, x1) = (0.02 * w, 0.98 * w);
    p.rect(x0, y0, x1, y1, BAR_BG);
    let col = match outcome {
        Some(Outcome::Success) => SUCCESS,
        Some(_) => FAILURE,
        None => BAR,
    };
    p.rect(x0, y0, x0 + (x1 - x0) * frac, y1, col);
}

fn lander(v: &LanderView, exhaust: Option<&Exhaust>, width: u32, height: u32) -> Frame {
    let mut p = Painter::new(
        Mapper::new(W, LANDER_VIEW_TOTAL_H, width, height),
        Vec::new(),
    );
    // The sky fills the letterbox; this quad marks the world's own box.
    p.rect(0.0, 0.0, W, LANDER_VIEW_TOTAL_H, outcome_tint(v.outcome));
    // Terrain: a strip from each surface segment down to the bottom.
    for seg in v.terrain.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        p.convex(&[[a[0], 0.0], [b[0], 0.0], b, a], TERRAIN);
    }
    // Flags at the pad's edges.
    for &x in &v.pad_x {
        let (y0, y1) = (v.pad_y, v.pad_y + 50.0 / SCALE);
        p.line([x, y0], [x, y1], 2.0 / SCALE, FLAG_POLE);
        // The cloth flies away from the nearer edge, so a pad at the edge shows its flag.
        let dir = if x + FLAG_CLOTH > W { -1.0 } else { 1.0 };
        p.convex(
            &[
                [x, y1],
                [x, y1 - 10.0 / SCALE],
                [x + dir * FLAG_CLOTH, y1 - 5.0 / SCALE],
            ],
            FLAG,
        );
    }
    // The lander and its flames, cut under the time bar.
    p.ceiling = LANDER_CEILING;
    if let Some(ex) = exhaust {
        for q in &ex.particles {
            let a = q.life.clamp(0.0, 1.0);
            let col = [FLAME[0], FLAME[1] * a + 0.2 * (1.0 - a), FLAME[2], a];
            let r = 0.06 + 0.1 * (1.0 - a);
            p.rect(q.pos[0] - r, q.pos[1] - r, q.pos[0] + r, q.pos[1] + r, col);
        }
    }
    // Legs at their simulated poses.
    for (leg, touch) in v.legs.iter().zip(v.leg_contact) {
        p.convex(&leg_corners(leg), if touch { LEG_TOUCH } else { LEG });
    }
    // Main flame (cosmetic): a triangle under the hull while the engine fires.
    let (s, c) = (libm::sinf(v.hull.angle), libm::cosf(v.hull.angle));
    let hull_pt = |q: [f32; 2]| {
        let (dx, dy) = (q[0] / SCALE, q[1] / SCALE);
        [v.hull.x + c * dx - s * dy, v.hull.y + s * dx + c * dy]
    };
    if v.main_power > 0.0 && v.outcome.is_none() {
        p.convex(
            &[
                hull_pt([-6.0, -10.0]),
                hull_pt([6.0, -10.0]),
                hull_pt([0.0, -26.0]),
            ],
            FLAME,
        );
    }
    if v.side_dir != 0 && v.outcome.is_none() {
        let sd = f32::from(v.side_dir);
        p.convex(
            &[
                hull_pt([sd * 14.0, 2.0]),
                hull_pt([sd * 14.0, 8.0]),
                hull_pt([sd * 24.0, 5.0]),
            ],
            FLAME,
        );
    }
    let hull: Vec<[f32; 2]> = HULL_POLY.iter().map(|&q| hull_pt(q)).collect();
    p.convex(&hull, HULL);
    for k in 0..hull.len() {
        p.line(hull[k], hull[(k + 1) % hull.len()], 1.5 / SCALE, HULL_EDGE);
    }
    p.ceiling = f32::INFINITY;
    off_screen_marker(&mut p, v);
    time_bar(&mut p, v.steps, v.max_steps, W, LANDER_TIME_BAR, v.outcome);
    Frame {
        vertices: p.out,
        clear: SKY,
    }
}

/// Once the hull's centre is above [`LANDER_CEILING`], a chevron under the ceiling at the
/// hull's x says where the lander is, smaller the higher it flies (down to half size at
/// 10 m above), in the hull's colour.
fn off_screen_marker(p: &mut Painter, v: &LanderView) {
    let above = v.hull.y - LANDER_CEILING;
    if above <= 0.0 {
        return;
    }
    let size = 0.6 * (1.0 - 0.05 * above.min(10.0));
    let x = v.hull.x.clamp(size, W - size);
    let tip = LANDER_CEILING - 0.05;
    let base = tip - 1.2 * size;
    p.convex(&[[x, tip], [x - size, base], [x, base + 0.4 * size]], HULL);
    p.convex(&[[x, tip], [x, base + 0.4 * size], [x + size, base]], HULL);
}

fn quadrotor(v: &QuadrotorView, width: u32, height: u32) -> Frame {
    // Seen from above: the room is [-B, B]^2, shifted so its corner is the origin.
    let side = 2.0 * BOUND_XY;
    let mut p = Painter::new(
        Mapper::new(side, side / (1.0 - BANNER_SHARE), width, height),
        Vec::new(),
    );
    let w = |x: f32, y: f32| [x + BOUND_XY, y + BOUND_XY];
    p.rect(0.0, 0.0, side, side, [0.16, 0.16, 0.18, 1.0]);
    let floor = match v.outcome {
        Some(Outcome::Success) => [0.10, 0.28, 0.12, 1.0],
        Some(_) => [0.32, 0.10, 0.10, 1.0],
        None => [0.22, 0.22, 0.25, 1.0],
    };
    p.rect(0.05, 0.05, side - 0.05, side - 0.05, floor);
    p.disc(w(v.pad[0], v.pad[1]), PAD_RADIUS, [0.85, 0.85, 0.85, 1.0]);
    p.disc(
        w(v.pad[0], v.pad[1]),
        PAD_RADIUS * 0.8,
        [0.3, 0.3, 0.34, 1.0],
    );
    let colours = OBJECT_COLOURS;
    for (k, (_, pos)) in OBJECTS.iter().enumerate() {
        // The objects sit at the walls; clamp them into view.
        let (x, y) = (pos[0].clamp(-1.9, 1.9), pos[1].clamp(-1.9, 1.9));
        p.rect(
            x + BOUND_XY - 0.1,
            y + BOUND_XY - 0.1,
            x + BOUND_XY + 0.1,
            y + BOUND_XY + 0.1,
            colours[k],
        );
    }
    // The drone: its size shrinks with height so descending reads at a glance.
    let scale = 0.12 + 0.1 * ((v.pos[2] - LAND_Z) / (START_Z - LAND_Z)).clamp(0.0, 1.5);
    let (s, c) = (libm::sinf(v.yaw), libm::cosf(v.yaw));
    let at = |dx: f32, dy: f32| w(v.pos[0] + c * dx - s * dy, v.pos[1] + s * dx + c * dy);
    p.disc(
        w(v.pos[0] + 0.05, v.pos[1] - 0.05),
        scale * 0.9,
        [0.08, 0.08, 0.08, 0.6],
    );
    p.convex(
        &[
            at(scale * 1.4, 0.0),
            at(-scale, scale),
            at(-scale * 0.5, 0.0),
            at(-scale, -scale),
        ],
        [0.4, 0.75, 1.0, 1.0],
    );
    // Where the camera looks.
    p.line(
        at(scale * 1.4, 0.0),
        at(scale * 1.4 + 0.5, 0.0),
        0.02,
        [1.0, 1.0, 0.4, 0.8],
    );
    time_bar(
        &mut p,
        v.steps,
        v.max_steps,
        side,
        [0.965 * side, 0.985 * side],
        v.outcome,
    );
    Frame {
        vertices: p.out,
        clear: SKY,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::{Env, Lander, LanderConfig, Quadrotor, QuadrotorConfig};

    fn clip_points(f: &Frame) -> impl Iterator<Item = [f32; 2]> + '_ {
        f.vertices.chunks_exact(VERTEX_FLOATS).map(|v| [v[0], v[1]])
    }

    /// The authors' human game turned the lander green on a success and red otherwise; a
    /// study's `outcome_colors` paints the ended hull so, and nothing while it flies.
    #[test]
    fn an_ended_lander_is_painted_green_or_red() {
        let mut env = Lander::new(LanderConfig::default());
        env.reset(0);
        let SceneView::Lander(running) = env.view() else {
            unreachable!()
        };
        for (outcome, color) in [
            (None, None),
            (Some(Outcome::Success), Some(SUCCESS_GREEN)),
            (Some(Outcome::Crash), Some(FAILURE_RED)),
            (Some(Outcome::Timeout), Some(FAILURE_RED)),
        ] {
            let mut v = running.clone();
            v.outcome = outcome;
            let view = SceneView::Lander(v);
            let mut f = draw(&view, None, 600, 400);
            let before = f.vertices.len();
            draw_outcome_color(&mut f, &view, 600, 400);
            let added = &f.vertices[before..];
            match color {
                None => assert!(added.is_empty()),
                Some(c) => {
                    // The hull and both legs (a crash once showed green legs by a red hull).
                    let triangles = HULL_POLY.len() - 2 + 2 * 2;
                    assert_eq!(added.len(), triangles * 3 * VERTEX_FLOATS, "{outcome:?}");
                    for vtx in added.chunks_exact(VERTEX_FLOATS) {
                        assert_eq!(vtx[VERTEX_FLOATS - 4..], c, "{outcome:?}");
                    }
                }
            }
        }
    }

    /// Where the banner's share starts, in clip space, for a view of this height.
    fn banner_bottom(view_w: f32, view_h: f32, width: u32, height: u32) -> f32 {
        let m = Mapper::new(view_w, view_h, width, height);
        m.map([0.0, view_h * (1.0 - BANNER_SHARE)])[1]
    }

    /// A lander that rose out of the top of the view once hid behind the banner, and a
    /// copilot hovering high was not drawn for a quarter of its ticks: the view grows with
    /// it, and everything but the sky stays below the banner's share.
    #[test]
    fn the_lander_stays_in_view_and_below_the_banner() {
        let (width, height) = (1000, 560);
        for seed in 0..5 {
            let mut env = Lander::new(LanderConfig::default());
            env.reset(seed);
            for tick in 0..400 {
                // Main engine on (and a side engine now and then): it climbs far above H.
                let a = if tick % 7 == 0 { 5 } else { 4 };
                let done = env.step(a).outcome.is_some();
                let view = env.view();
                let SceneView::Lander(v) = &view else {
                    unreachable!()
                };
                let f = draw(&view, None, width, height);
                let top = banner_bottom(W, LANDER_VIEW_TOTAL_H, width, height);
                let sky = outcome_tint(v.outcome);
                for vtx in f.vertices.chunks_exact(VERTEX_FLOATS) {
                    assert!(vtx[0].abs() <= 1.0 + 1e-5 && vtx[1].abs() <= 1.0 + 1e-5);
                    if vtx[1] > top + 1e-4 {
                        assert_eq!(
                            vtx[3..7],
                            sky,
                            "seed {seed} tick {tick}: drawn under the banner at {}",
                            vtx[1]
                        );
                    }
                }
                if done {
                    break;
                }
            }
            let SceneView::Lander(v) = env.view() else {
                unreachable!()
            };
            assert!(
                seed > 0 || v.hull.y > LANDER_VIEW_H,
                "the test flies above the old view ({})",
                v.hull.y
            );
        }
    }

    /// The view once grew with the climbing hull, so the terrain shrank (906 to 676 px wide)
    /// and the time bar ended up across the lander: the scale is fixed, the lander is cut
    /// under the bar, and a marker at the top says where it is.
    #[test]
    fn regression_the_terrain_keeps_its_scale_and_the_time_bar_its_place_as_the_lander_climbs() {
        let (width, height) = (1000, 560);
        let m = Mapper::new(W, LANDER_VIEW_TOTAL_H, width, height);
        let ceiling = m.map([0.0, LANDER_CEILING])[1];
        let lander_colours = [HULL, HULL_EDGE, LEG, LEG_TOUCH, FLAME];
        let mut env = Lander::new(LanderConfig::default());
        env.reset(0);
        let mut terrain_first = None;
        let mut marked = 0;
        for tick in 0..400 {
            let done = env
                .step(if tick % 7 == 0 { 5 } else { 4 })
                .outcome
                .is_some();
            let view = env.view();
            let SceneView::Lander(v) = &view else {
                unreachable!()
            };
            let f = draw(&view, None, width, height);
            // The terrain's first triangle (after the world's box) is where it always was.
            let first: Vec<f32> = f.vertices[6 * VERTEX_FLOATS..7 * VERTEX_FLOATS].to_vec();
            assert_eq!(first[3..7], TERRAIN);
            assert_eq!(
                *terrain_first.get_or_insert(first.clone()),
                first,
                "tick {tick}"
            );
            for vtx in f.vertices.chunks_exact(VERTEX_FLOATS) {
                if lander_colours.iter().any(|c| vtx[3..7] == *c) {
                    assert!(
                        vtx[1] <= ceiling + 1e-5,
                        "tick {tick}: lander above the bar"
                    );
                }
            }
            if v.hull.y > LANDER_CEILING {
                let x = m.map([v.hull.x.clamp(0.6, W - 0.6), 0.0])[0];
                let marker = f.vertices.chunks_exact(VERTEX_FLOATS).any(|vtx| {
                    vtx[3..7] == HULL && (vtx[0] - x).abs() < 0.05 && vtx[1] > ceiling - 0.01
                });
                assert!(marker, "tick {tick}: no marker at the hull's x");
                marked += 1;
            }
            if done {
                break;
            }
        }
        assert!(
            marked > 20,
            "the test flies above the view ({marked} ticks)"
        );
    }

    /// A flag at the view's right edge was cut off: its cloth now flies inward.
    #[test]
    fn a_flag_at_the_edge_is_drawn_whole() {
        let mut env = Lander::new(LanderConfig::default());
        env.reset(0);
        let SceneView::Lander(mut v) = env.view() else {
            unreachable!()
        };
        let y = v.pad_y;
        v.pad_x = [W - 4.0, W - 0.05];
        let f = lander(&v, None, 800, 500);
        let m = Mapper::new(W, LANDER_VIEW_TOTAL_H, 800, 500);
        let right = m.map([W, 0.0])[0];
        let flag = f
            .vertices
            .chunks_exact(VERTEX_FLOATS)
            .filter(|vtx| vtx[3..7] == FLAG)
            .map(|vtx| vtx[0])
            .collect::<Vec<_>>();
        assert_eq!(flag.len(), 6, "two flags");
        assert!(
            flag.iter().all(|&x| x <= right + 1e-5),
            "{flag:?} past {right}"
        );
        let _ = y;
    }

    /// The banner once covered the quadrotor's time bar and the gray chair in the top view.
    #[test]
    fn nothing_of_the_room_is_under_the_banner() {
        let mut env = Quadrotor::new(QuadrotorConfig::default());
        for seed in 0..4 {
            env.reset(seed);
            let view = env.view();
            let f = draw(&view, None, 1000, 560);
            let side = 2.0 * BOUND_XY;
            let top = banner_bottom(side, side / (1.0 - BANNER_SHARE), 1000, 560);
            assert!(clip_points(&f).all(|p| p[1] <= top + 1e-4), "seed {seed}");
        }
    }

    #[test]
    fn the_world_is_letterboxed_not_stretched() {
        let mut env = Lander::new(LanderConfig::default());
        env.reset(1);
        let view = env.view();
        // A square target: the world (W wide, its view's height high, the banner's share
        // included) covers the full width and its aspect ratio's share of the height. The
        // first quad is the world's own box.
        let f = draw(&view, None, 600, 600);
        let world: Vec<[f32; 2]> = clip_points(&f).take(6).collect();
        let max_y = world.iter().map(|p| p[1].abs()).fold(0.0, f32::max);
        assert!((max_y - LANDER_VIEW_TOTAL_H / W).abs() < 1e-4, "{max_y}");
        let max_x = world.iter().map(|p| p[0].abs()).fold(0.0, f32::max);
        assert!((max_x - 1.0).abs() < 1e-4);
    }

    /// The bug: the lander spawns at the viewport's top edge, so the first frame showed only
    /// its legs under the top of the drawn world, with the time bar across them.
    #[test]
    fn regression_the_whole_hull_is_in_the_drawn_world_in_an_episodes_first_frames() {
        use sa_sim::Env;
        for preset in sa_sim::Preset::ALL {
            let mut env = Lander::new(LanderConfig::for_preset(preset));
            for seed in 0..200 {
                env.reset(seed);
                // The spawn, and the initial push's whole rise with the engines off.
                for tick in 0..60 {
                    let SceneView::Lander(v) = env.view() else {
                        unreachable!()
                    };
                    let (s, c) = (libm::sinf(v.hull.angle), libm::cosf(v.hull.angle));
                    for [px, py] in HULL_POLY {
                        let (dx, dy) = (px / SCALE, py / SCALE);
                        let (x, y) = (v.hull.x + c * dx - s * dy, v.hull.y + s * dx + c * dy);
                        assert!(
                            (0.0..=W).contains(&x) && (0.0..LANDER_TIME_BAR[0]).contains(&y),
                            "{preset:?} seed {seed} tick {tick}: hull corner ({x}, {y}) is outside \
                             the drawn world below the time bar"
                        );
                    }
                    env.step(env.noop_action());
                }
            }
        }
    }

    #[test]
    fn belief_markers_sit_on_the_terrain_and_fade_with_probability() {
        let mut env = Lander::new(LanderConfig::default());
        env.reset(3);
        let view = env.view();
        let base = draw(&view, None, 600, 400);
        let mut f = base.clone();
        // One likely pad, one unlikely, one too unlikely to draw.
        draw_belief(
            &mut f,
            &view,
            &[(0.0, 0.9), (0.4, 0.1), (-0.8, 0.001)],
            600,
            400,
        );
        assert_eq!(&f.vertices[..base.vertices.len()], &base.vertices[..]);
        let added: Vec<&[f32]> = f.vertices[base.vertices.len()..]
            .chunks_exact(VERTEX_FLOATS)
            .collect();
        assert_eq!(added.len(), 6, "two triangles");
        let (likely, unlikely) = (added[0][6], added[3][6]);
        assert!(likely > unlikely, "{likely} {unlikely}");
        // The quadrotor has no candidate set: nothing is drawn.
        let mut q = Quadrotor::new(QuadrotorConfig::default());
        q.reset(3);
        let qv = q.view();
        let mut qf = draw(&qv, None, 400, 400);
        let n = qf.vertices.len();
        draw_belief(&mut qf, &qv, &[(0.0, 1.0)], 400, 400);
        assert_eq!(qf.vertices.len(), n);
    }

    #[test]
    fn outcome_tints_the_sky_green_or_red() {
        let mut env = Lander::new(LanderConfig::default());
        env.reset(2);
        while env.step(1).outcome.is_none() {}
        let SceneView::Lander(mut v) = env.view() else {
            unreachable!()
        };
        let first = |v: &LanderView| lander(v, None, 600, 400).vertices[3..6].to_vec();
        v.outcome = Some(Outcome::Success);
        let green = first(&v);
        v.outcome = Some(Outcome::Crash);
        let red = first(&v);
        assert!(green[1] > green[0] && red[0] > red[1], "{green:?} {red:?}");
    }

    #[test]
    fn firing_engines_adds_flames_and_bounded_particles() {
        let mut env = Lander::new(LanderConfig::default());
        env.reset(3);
        let quiet = draw(&env.view(), None, 600, 400).vertex_count();
        env.step(4); // main engine on, no steering
        let view = env.view();
        let mut ex = Exhaust::new(0);
        for _ in 0..1000 {
            ex.update(&view, 0.02);
        }
        assert!(ex.len() <= 400);
        assert!(draw(&view, Some(&ex), 600, 400).vertex_count() > quiet);
    }

    #[test]
    fn quadrotor_draws_inside_clip_space() {
        let mut env = Quadrotor::new(QuadrotorConfig::default());
        env.reset(4);
        let f = draw(&env.view(), None, 800, 450);
        assert!(f.vertex_count() > 0);
        assert!(clip_points(&f).all(|p| p[0].abs() <= 1.0 + 1e-5 && p[1].abs() <= 1.0 + 1e-5));
    }
}
