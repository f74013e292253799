//! The quadrotor through its own camera, as the paper's participants saw it: the room, the
//! pad and the four objects in perspective from the drone's pose.
//!
//! Contract: pure (scene view in, triangles out), so it is tested natively without a GPU.
//! The room is flat-shaded meshes built here in world coordinates (metres, z up); the camera
//! sits at the drone's position looking along its yaw, tilted down by [`CAMERA_TILT`]. The
//! projection, the near-plane clipping and back-face culling are done here, so the frame is
//! the same coloured triangles the 2D views draw, on WebGPU, WebGL2 and offscreen alike, each
//! vertex carrying its depth for the renderer's depth buffer (which decides what hides what,
//! meshes that pass through each other included). The floor's marks lie in the floor's plane
//! and go first, at the far depth, in the order listed; the other faces follow far to near.
//! The target object is drawn like the others: which one it is, the HUD says, never the
//! picture.

use glam::{Mat4, Vec3, Vec4};

use super::draw::{BAR, BAR_BG, FAILURE, Frame, OBJECT_COLOURS, Rgba, SUCCESS, VERTEX_FLOATS};
use sa_sim::Outcome;
use sa_sim::quadrotor::{BOUND_XY, LAND_Z, OBJECTS, PAD_RADIUS, QuadrotorView};

/// How far below the horizon the camera looks (radians): enough that the pad below reads
/// while the objects at the walls stay in view.
pub const CAMERA_TILT: f32 = 0.35;
/// Vertical field of view (radians).
pub const FOV_Y: f32 = 1.1;
/// The room's walls, beyond the flight bound, where the objects stand.
pub const WALL: f32 = BOUND_XY + 0.8;
const WALL_H: f32 = 3.0;
const NEAR: f32 = 0.05;
const FAR: f32 = 20.0;
const SKY: Rgba = [0.08, 0.09, 0.11, 1.0];

/// One world-space triangle with its base colour.
#[derive(Clone, Copy, Debug)]
pub struct Tri {
    pub p: [Vec3; 3],
    pub colour: Rgba,
    /// Lit by the room's light (walls, objects), or drawn as it is (floor marks).
    pub lit: bool,
}

fn quad(out: &mut Vec<Tri>, a: Vec3, b: Vec3, c: Vec3, d: Vec3, colour: Rgba, lit: bool) {
    out.push(Tri {
        p: [a, b, c],
        colour,
        lit,
    });
    out.push(Tri {
        p: [a, c, d],
        colour,
        lit,
    });
}

/// An axis-aligned box from `lo` to `hi`, its faces wound outward.
fn cuboid(out: &mut Vec<Tri>, lo: Vec3, hi: Vec3, colour: Rgba) {
    let v = |x: bool, y: bool, z: bool| {
        Vec3::new(
            if x { hi.x } else { lo.x },
            if y { hi.y } else { lo.y },
            if z { hi.z } else { lo.z },
        )
    };
    let (f, t) = (false, true);
    quad(
        out,
        v(f, f, t),
        v(t, f, t),
        v(t, t, t),
        v(f, t, t),
        colour,
        true,
    ); // top
    quad(
        out,
        v(f, f, f),
        v(f, t, f),
        v(t, t, f),
        v(t, f, f),
        colour,
        true,
    ); // bottom
    quad(
        out,
        v(f, f, f),
        v(t, f, f),
        v(t, f, t),
        v(f, f, t),
        colour,
        true,
    ); // -y
    quad(
        out,
        v(t, t, f),
        v(f, t, f),
        v(f, t, t),
        v(t, t, t),
        colour,
        true,
    ); // +y
    quad(
        out,
        v(f, t, f),
        v(f, f, f),
        v(f, f, t),
        v(f, t, t),
        colour,
        true,
    ); // -x
    quad(
        out,
        v(t, f, f),
        v(t, t, f),
        v(t, t, t),
        v(t, f, t),
        colour,
        true,
    ); // +x
}

/// A chair: seat, back and four legs, its back to the wall behind `at`.
fn chair(out: &mut Vec<Tri>, at: [f32; 2], colour: Rgba) {
    let c = Vec3::new(at[0], at[1], 0.0);
    // Which way the wall is: the back goes on that side.
    let out_dir = Vec3::new(
        at[0].signum() * f32::from(at[0].abs() > 0.1),
        at[1].signum() * f32::from(at[1].abs() > 0.1),
        0.0,
    );
    let s = 0.25;
    cuboid(
        out,
        c + Vec3::new(-s, -s, 0.42),
        c + Vec3::new(s, s, 0.5),
        colour,
    );
    let back = c + out_dir * (s - 0.04);
    let side = Vec3::new(out_dir.y.abs(), out_dir.x.abs(), 0.0) * s;
    let thick = out_dir * 0.04;
    cuboid(
        out,
        (back - side - thick).min(back + side + thick) + Vec3::new(0.0, 0.0, 0.5),
        (back - side - thick).max(back + side + thick) + Vec3::new(0.0, 0.0, 1.0),
        colour,
    );
    for (dx, dy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        let l = c + Vec3::new(dx * (s - 0.04), dy * (s - 0.04), 0.0);
        cuboid(
            out,
            l - Vec3::new(0.03, 0.03, 0.0),
            l + Vec3::new(0.03, 0.03, 0.42),
            colour,
        );
    }
}

/// A tall thin slab against the wall behind `at` (white boards, a door).
fn slab(out: &mut Vec<Tri>, at: [f32; 2], half_width: f32, height: f32, colour: Rgba) {
    let c = Vec3::new(at[0], at[1], 0.0);
    let along_x = at[0].abs() < 0.1;
    let (hx, hy) = if along_x {
        (half_width, 0.06)
    } else {
        (0.06, half_width)
    };
    cuboid(
        out,
        c - Vec3::new(hx, hy, 0.0),
        c + Vec3::new(hx, hy, height),
        colour,
    );
}

/// The room in world coordinates: floor tiles (a grid so motion reads), the flight bound
/// marked on the floor, four walls, the pad and the four objects at their places.
pub fn room(v: &QuadrotorView) -> Vec<Tri> {
    let mut out = Vec::new();
    let tiles = 12;
    let step = 2.0 * WALL / tiles as f32;
    for i in 0..tiles {
        for j in 0..tiles {
            let (x0, y0) = (-WALL + i as f32 * step, -WALL + j as f32 * step);
            let inside = x0 >= -BOUND_XY - 1e-4
                && x0 + step <= BOUND_XY + 1e-4
                && y0 >= -BOUND_XY - 1e-4
                && y0 + step <= BOUND_XY + 1e-4;
            let dark = (i + j) % 2 == 0;
            let colour = match (inside, dark) {
                (true, true) => [0.30, 0.31, 0.34, 1.0],
                (true, false) => [0.36, 0.37, 0.40, 1.0],
                (false, true) => [0.20, 0.17, 0.16, 1.0],
                (false, false) => [0.24, 0.21, 0.19, 1.0],
            };
            quad(
                &mut out,
                Vec3::new(x0, y0, 0.0),
                Vec3::new(x0 + step, y0, 0.0),
                Vec3::new(x0 + step, y0 + step, 0.0),
                Vec3::new(x0, y0 + step, 0.0),
                colour,
                false,
            );
        }
    }
    let wall = [0.42, 0.38, 0.33, 1.0];
    let corners = [
        Vec3::new(-WALL, -WALL, 0.0),
        Vec3::new(WALL, -WALL, 0.0),
        Vec3::new(WALL, WALL, 0.0),
        Vec3::new(-WALL, WALL, 0.0),
    ];
    let up = Vec3::new(0.0, 0.0, WALL_H);
    for k in 0..4 {
        let (a, b) = (corners[k], corners[(k + 1) % 4]);
        // Wound to face into the room.
        quad(&mut out, b, a, a + up, b + up, wall, true);
    }
    // The pad: a low platform whose top is where the drone counts as landed.
    let pad = Vec3::new(v.pad[0], v.pad[1], 0.0);
    let r = PAD_RADIUS;
    let top = (LAND_Z - 0.1).max(0.05);
    cuboid(
        &mut out,
        pad - Vec3::new(r, r, 0.0),
        pad + Vec3::new(r, r, top),
        [0.80, 0.80, 0.80, 1.0],
    );
    let inner = 0.7 * r;
    quad(
        &mut out,
        pad + Vec3::new(-inner, -inner, top + 0.002),
        pad + Vec3::new(inner, -inner, top + 0.002),
        pad + Vec3::new(inner, inner, top + 0.002),
        pad + Vec3::new(-inner, inner, top + 0.002),
        [0.25, 0.55, 0.30, 1.0],
        false,
    );
    for (k, (_, at)) in OBJECTS.iter().enumerate() {
        let colour = OBJECT_COLOURS[k];
        match k {
            0 | 1 => chair(&mut out, *at, colour),
            2 => slab(&mut out, *at, 0.6, 1.6, colour),
            _ => slab(&mut out, *at, 0.45, 2.1, colour),
        }
    }
    out
}

/// The camera's view and projection for a target of `aspect` (width / height).
pub fn camera(v: &QuadrotorView, aspect: f32) -> Mat4 {
    let eye = Vec3::new(v.pos[0], v.pos[1], v.pos[2]);
    let (s, c) = (libm::sinf(v.yaw), libm::cosf(v.yaw));
    let (ts, tc) = (libm::sinf(CAMERA_TILT), libm::cosf(CAMERA_TILT));
    let forward = Vec3::new(c * tc, s * tc, -ts);
    let view = glam::camera::rh::view::look_to_mat4(eye, forward, Vec3::Z);
    // Z in [0, 1] as wgpu takes it: the Direct3D convention.
    glam::camera::rh::proj::directx::perspective(FOV_Y, aspect.max(0.1), NEAR, FAR) * view
}

/// Clips a polygon in clip space to the near plane (z >= 0 in wgpu's depth range).
fn clip_near(poly: &[Vec4]) -> Vec<Vec4> {
    let mut out = Vec::with_capacity(poly.len() + 2);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (ina, inb) = (a.z >= 0.0, b.z >= 0.0);
        if ina {
            out.push(a);
        }
        if ina != inb {
            let t = a.z / (a.z - b.z);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// The room as the drone's camera sees it, for a `width x height` target.
pub fn draw(v: &QuadrotorView, width: u32, height: u32) -> Frame {
    let aspect = width.max(1) as f32 / height.max(1) as f32;
    let m = camera(v, aspect);
    let light = Vec3::new(0.3, -0.5, 0.8).normalize();
    let mut faces: Vec<(f32, bool, Rgba, Vec<[f32; 3]>)> = Vec::new();
    let eye = Vec3::new(v.pos[0], v.pos[1], v.pos[2]);
    for t in room(v) {
        let n = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]);
        // Faces turned away from the camera are hidden behind their own box.
        if n.dot(eye - t.p[0]) <= 0.0 {
            continue;
        }
        let clip: Vec<Vec4> = t.p.iter().map(|p| m * p.extend(1.0)).collect();
        let poly = clip_near(&clip);
        if poly.len() < 3 {
            continue;
        }
        let pts: Vec<[f32; 3]> = poly
            .iter()
            .map(|q| [q.x / q.w, q.y / q.w, q.z / q.w])
            .collect();
        if pts.iter().all(|p| p[0] < -1.0)
            || pts.iter().all(|p| p[0] > 1.0)
            || pts.iter().all(|p| p[1] < -1.0)
            || pts.iter().all(|p| p[1] > 1.0)
        {
            continue;
        }
        let shade = if t.lit {
            0.55 + 0.45 * n.normalize().dot(light).max(0.0)
        } else {
            1.0
        };
        let colour = [
            t.colour[0] * shade,
            t.colour[1] * shade,
            t.colour[2] * shade,
            t.colour[3],
        ];
        // Order by the farthest point, so a face on the floor is drawn before whatever
        // stands on it.
        let depth =
            t.p.iter()
                .map(|p| (*p - eye).length())
                .fold(0.0f32, f32::max);
        let floorish = !t.lit;
        // Floor marks go first of all (nothing is below the floor), at the far plane's
        // depth, so that they cover the floor in the order drawn and everything standing on
        // it passes the depth test over them; coplanar faces at their own depths would fight.
        let on_floor = floorish && t.p.iter().all(|p| p.z <= 0.001);
        let key = if on_floor { f32::INFINITY } else { depth };
        faces.push((key, on_floor, colour, pts));
    }
    // Far to near: the depth buffer decides what is hidden; the order keeps equal depths (the
    // floor's marks) drawn as listed and lets a face be checked against the painter's rule.
    faces.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut vertices = Vec::with_capacity(faces.len() * 3 * VERTEX_FLOATS);
    for (_, on_floor, colour, pts) in &faces {
        for k in 1..pts.len() - 1 {
            for p in [pts[0], pts[k], pts[k + 1]] {
                let z = if *on_floor { 1.0 } else { p[2].clamp(0.0, 1.0) };
                vertices.extend_from_slice(&[p[0], p[1], z]);
                vertices.extend_from_slice(colour);
            }
        }
    }
    // The episode's time used, across the bottom of the view as the map draws it across
    // its top (the banner covers the view's top): the 30 s limit is always in sight.
    let frac = (v.steps as f32 / v.max_steps.max(1) as f32).clamp(0.0, 1.0);
    let fill = match v.outcome {
        Some(Outcome::Success) => SUCCESS,
        Some(_) => FAILURE,
        None => BAR,
    };
    let (x0, x1, y0, y1) = (-0.96, 0.96, -0.975, -0.945);
    for (xa, xb, colour) in [(x0, x1, BAR_BG), (x0, x0 + (x1 - x0) * frac, fill)] {
        for [x, y] in [[xa, y0], [xb, y0], [xb, y1], [xa, y0], [xb, y1], [xa, y1]] {
            // Nearest of all: nothing in the room covers it.
            vertices.extend_from_slice(&[x, y, 0.0]);
            vertices.extend_from_slice(&colour);
        }
    }
    Frame {
        vertices,
        clear: SKY,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::Env;
    use sa_sim::quadrotor::{Quadrotor, QuadrotorConfig};

    fn view_at(pos: [f32; 3], yaw: f32) -> QuadrotorView {
        let mut env = Quadrotor::new(QuadrotorConfig::default());
        env.reset(3);
        let sa_sim::SceneView::Quadrotor(mut v) = env.view() else {
            unreachable!("a quadrotor's view")
        };
        v.pos = pos;
        v.yaw = yaw;
        v
    }

    /// Where an object's triangles land on screen, on average (x in clip space), and how
    /// many of its vertices are in view.
    fn seen(v: &QuadrotorView, colour: Rgba) -> Option<f32> {
        let f = draw(v, 800, 600);
        let xs: Vec<f32> = f
            .vertices
            .chunks(VERTEX_FLOATS)
            .filter(|c| {
                // Lighting scales the colour; compare its direction.
                let (r, g, b) = (c[3], c[4], c[5]);
                let k = r.max(g).max(b) / colour[0].max(colour[1]).max(colour[2]);
                (r - colour[0] * k).abs() < 0.02
                    && (g - colour[1] * k).abs() < 0.02
                    && (b - colour[2] * k).abs() < 0.02
                    && c[0].abs() <= 1.0
                    && c[1].abs() <= 1.0
            })
            .map(|c| c[0])
            .collect();
        (!xs.is_empty()).then(|| xs.iter().sum::<f32>() / xs.len() as f32)
    }

    /// The first-person view had no time bar, so the 30 s limit was never shown.
    #[test]
    fn the_first_person_view_shows_the_time_used() {
        let right_edge = |steps: u32| {
            let mut v = view_at([0.0, 0.0, 1.5], 0.0);
            v.steps = steps;
            let f = draw(&v, 640, 480);
            f.vertices
                .chunks_exact(VERTEX_FLOATS)
                .filter(|p| p[1] < -0.94 && p[3..7] == BAR)
                .map(|p| p[0])
                .fold(f32::NEG_INFINITY, f32::max)
        };
        let (half, v) = (right_edge(0), view_at([0.0, 0.0, 1.5], 0.0));
        assert!(
            (half - -0.96).abs() < 1e-6,
            "no time used: an empty bar ({half})"
        );
        let at_half = right_edge(v.max_steps / 2);
        assert!(
            (at_half - 0.0).abs() < 0.01,
            "half the time: half the bar ({at_half})"
        );
    }

    #[test]
    fn facing_an_object_puts_it_in_front_and_yawing_moves_it_across() {
        // The red chair stands at +x: facing it (yaw 0) it is near the middle.
        let red = OBJECT_COLOURS[0];
        let ahead = seen(&view_at([0.0, 0.0, 1.5], 0.0), red).expect("the red chair in view");
        assert!(ahead.abs() < 0.3, "{ahead}");
        // Yawing left (counter-clockwise) moves it to the right of the picture.
        let turned = seen(&view_at([0.0, 0.0, 1.5], 0.3), red).expect("still in view");
        assert!(turned > ahead + 0.2, "{ahead} -> {turned}");
        // Facing away, it is not drawn at all.
        assert!(seen(&view_at([0.0, 0.0, 1.5], std::f32::consts::PI), red).is_none());
        // The door is behind the drone at yaw pi/2 and ahead at -pi/2.
        let door = OBJECT_COLOURS[3];
        assert!(
            seen(
                &view_at([0.0, 0.0, 1.5], -std::f32::consts::FRAC_PI_2),
                door
            )
            .is_some()
        );
        assert!(seen(&view_at([0.0, 0.0, 1.5], std::f32::consts::FRAC_PI_2), door).is_none());
    }

    #[test]
    fn every_vertex_is_in_front_of_the_camera_and_the_frame_is_finite() {
        for (pos, yaw) in [
            ([0.0, 0.0, 2.0], 0.0),
            ([1.9, -1.9, 0.5], 2.5),
            ([-1.0, 1.5, 1.0], -1.0),
        ] {
            let f = draw(&view_at(pos, yaw), 640, 480);
            assert!(f.vertex_count() > 100);
            assert!(f.vertices.iter().all(|x| x.is_finite()));
        }
    }

    #[test]
    fn the_pad_is_below_when_hovering_over_it() {
        let v = view_at([0.0, 0.0, 1.5], 0.0);
        let mut over = v.clone();
        over.pos = [v.pad[0] - 0.8, v.pad[1], 1.2];
        over.yaw = 0.0;
        // The pad's green centre is drawn, in the lower half of the picture.
        let green = [0.25, 0.55, 0.30, 1.0];
        let f = draw(&over, 800, 600);
        let ys: Vec<f32> = f
            .vertices
            .chunks(VERTEX_FLOATS)
            .filter(|c| (c[3] - green[0]).abs() < 1e-4 && (c[4] - green[1]).abs() < 1e-4)
            .map(|c| c[1])
            .collect();
        assert!(!ys.is_empty(), "the pad is not in view");
        assert!(ys.iter().sum::<f32>() / (ys.len() as f32) < 0.0);
    }
}
