//! The lander's physics: rapier2d bodies and joints built like Gymnasium's Box2D lander,
//! the rigid free flight between the ground and the sky, and the choice of which carries a
//! tick (see the notes at the top of `lander/mod.rs`).

use rapier2d::prelude::*;

use super::engines::Push;
use super::*;
// Named, so rapier's prelude does not shadow it.
use super::Pose2;

/// What touched the ground on a tick.
pub(super) struct Contacts {
    pub hull: bool,
    pub legs: [bool; 2],
}

pub(super) struct Physics {
    pub(super) world: PhysicsWorld,
    pub(super) hull: RigidBodyHandle,
    pub(super) legs: [RigidBodyHandle; 2],
    pub(super) hull_collider: ColliderHandle,
    pub(super) leg_colliders: [ColliderHandle; 2],
    pub(super) ground: ColliderHandle,
    /// The impulse joints of the first tick; `None` once articulated.
    pub(super) snap_joints: Option<[ImpulseJointHandle; 2]>,
    pub(super) multibody: Option<MultibodyJointHandle>,
}

impl Lander {
    /// Steps the model that carries this tick and says what touches the ground: near the
    /// ground rapier with multibody legs and the full Gauss-Seidel count; just after reset
    /// rapier with impulse joints while the legs settle onto their limits; in between the
    /// lander as one rigid body in free fall.
    pub(super) fn advance(&mut self, push: &Push) -> Contacts {
        let pushes = push.impulses();
        let (wind_force, wind_torque) = (push.wind_force, push.wind_torque);
        let pos = self.hull_origin();
        // Which model carries this tick. Near the ground: rapier with multibody legs and the
        // full Gauss-Seidel count. Just after reset: rapier with impulse joints while the legs
        // settle onto their limits. In between: the lander is one rigid body in free fall.
        let (vel_now, _) = self.velocity();
        let reach = NEAR_GROUND + 2.0 * vel_now.y.abs() / FPS as f32;
        let near_ground = pos.y - self.terrain_top_near(pos.x) < reach;
        if near_ground {
            if let Some(flight) = self.flight.take() {
                flight.restore(&mut self.phys);
            }
        } else if self.flight.is_none() && self.steps > 0 && self.phys.multibody.is_none() {
            self.flight = Some(FreeFlight::capture(&self.phys));
        }

        let (hull, legs) = if let Some(flight) = &mut self.flight {
            flight.advance(pushes, wind_force, wind_torque);
            (false, [false, false])
        } else {
            let p = &mut self.phys;
            if near_ground {
                p.articulate();
            }
            p.world.integration_parameters.num_internal_pgs_iterations = if near_ground {
                self.cfg.pgs_iterations.max(1) as usize
            } else {
                FLIGHT_PGS_ITERATIONS
            };
            // Box2D applies engine impulses to the velocities before its step. rapier's
            // multibody links take their velocities from the articulation, not from impulses,
            // so each impulse is applied as a force over the one-substep tick: the velocity
            // change and the position update that follow are Box2D's.
            let inv_dt = FPS as f32;
            let hull = &mut p.world.bodies[p.hull];
            for &(impulse, at) in pushes {
                hull.add_force_at_point(impulse * inv_dt, at, true);
            }
            hull.add_force(wind_force, true);
            hull.add_torque(wind_torque, true);
            p.world.step();
            // Box2D clears applied forces after every step; rapier keeps them until told.
            let hull = &mut p.world.bodies[p.hull];
            hull.reset_forces(false);
            hull.reset_torques(false);
            (
                touching(&p.world, p.hull_collider, p.ground),
                [
                    touching(&p.world, p.leg_colliders[0], p.ground),
                    touching(&p.world, p.leg_colliders[1], p.ground),
                ],
            )
        };
        Contacts { hull, legs }
    }
}

pub(super) fn flat_terrain() -> Vec<[f32; 2]> {
    (0..CHUNKS)
        .map(|i| [W / (CHUNKS - 1) as f32 * i as f32, HELIPAD_Y])
        .collect()
}

const GROUND_GROUP: Group = Group::GROUP_1;
const HULL_GROUP: Group = Group::GROUP_2;
const LEG_GROUP: Group = Group::GROUP_3;

pub(super) fn build_physics(terrain: &[[f32; 2]], cfg: &LanderConfig) -> Physics {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, cfg.gravity);
    let ip = &mut world.integration_parameters;
    ip.dt = 1.0 / FPS as f32;
    ip.num_solver_iterations = cfg.solver_iterations.max(1) as usize;
    ip.num_internal_pgs_iterations = cfg.pgs_iterations.max(1) as usize;
    // Contacts must exist by the time shapes are within Box2D's skin distance.
    ip.normalized_prediction_distance = 2.0 * TOUCH_DISTANCE;
    // Recycled contacts may carry distances up to 5 cm stale; leg flags need fresh ones.
    ip.contact_recycling = false;

    let friction = CoefficientCombineRule::GeometricMean;
    let groups = |member: Group, filter: Group| {
        InteractionGroups::new(member, filter, InteractionTestMode::And)
    };

    // Ground: the surface polyline and the flat bottom edge, on one fixed body.
    let ground_body = world.insert_body(RigidBodyBuilder::fixed());
    let mut verts = vec![Vector::new(0.0, 0.0), Vector::new(W, 0.0)];
    let mut idx = vec![[0u32, 1u32]];
    for (i, p) in terrain.iter().enumerate() {
        verts.push(Vector::new(p[0], p[1]));
        if i + 1 < terrain.len() {
            idx.push([2 + i as u32, 3 + i as u32]);
        }
    }
    let ground = world.insert_collider(
        ColliderBuilder::polyline(verts, Some(idx))
            .friction(0.1)
            .friction_combine_rule(friction)
            .restitution(0.0)
            .collision_groups(groups(GROUND_GROUP, Group::ALL)),
        Some(ground_body),
    );

    let init = Vector::new(W / 2.0, H);
    let hull_body = RigidBodyBuilder::dynamic()
        .translation(init)
        .can_sleep(false)
        .build();
    let hull = world.insert_body(hull_body);
    let hull_pts: Vec<Vector> = HULL_POLY
        .iter()
        .map(|p| Vector::new(p[0] / SCALE, p[1] / SCALE))
        .collect();
    let hull_collider = world.insert_collider(
        ColliderBuilder::convex_polyline(hull_pts)
            .expect("the hull outline is convex")
            .density(5.0)
            .friction(0.1)
            .friction_combine_rule(friction)
            .restitution(0.0)
            .collision_groups(groups(HULL_GROUP, GROUND_GROUP)),
        Some(hull),
    );

    let mut legs = [hull; 2];
    let mut snap_joints = [ImpulseJointHandle::invalid(); 2];
    let mut leg_colliders = [hull_collider; 2];
    for (n, i) in [-1.0f32, 1.0].into_iter().enumerate() {
        // Gymnasium's start: beside the hull, off its joint by LEG_DOWN; the joint pulls the
        // leg into place on the first tick, and the hull takes the reaction.
        let angle = 0.05 * i;
        let leg = world.insert_body(
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .translation(Vector::new(init.x - i * LEG_AWAY / SCALE, init.y))
                .rotation(angle)
                .build(),
        );
        leg_colliders[n] = world.insert_collider(
            ColliderBuilder::cuboid(LEG_HALF[0], LEG_HALF[1])
                .density(1.0)
                .friction(0.2)
                .friction_combine_rule(friction)
                .restitution(0.0)
                .collision_groups(groups(LEG_GROUP, GROUND_GROUP)),
            Some(leg),
        );
        snap_joints[n] = world.insert_impulse_joint(hull, leg, leg_joint(i));
        legs[n] = leg;
    }
    Physics {
        world,
        hull,
        legs,
        hull_collider,
        leg_colliders,
        ground,
        snap_joints: Some(snap_joints),
        multibody: None,
    }
}

/// The hull-leg revolute joint: pinned at the hull's origin, limited, with Box2D's motor (a
/// velocity target of 0.3 rad/s toward the folded limit, capped at LEG_SPRING_TORQUE).
fn leg_joint(i: f32) -> RevoluteJointBuilder {
    let limits = if i < 0.0 { [0.4, 0.9] } else { [-0.9, -0.4] };
    RevoluteJointBuilder::new()
        .local_anchor1(Vector::new(0.0, 0.0))
        .local_anchor2(Vector::new(i * LEG_AWAY / SCALE, LEG_DOWN / SCALE))
        .contacts_enabled(false)
        .limits(limits)
        // Force-based with a large damping is a velocity constraint capped at the max torque,
        // like Box2D's; rapier's acceleration-based default barely pushes.
        .motor_model(MotorModel::ForceBased)
        .motor_velocity(0.3 * i, 1.0e4)
        .motor_max_force(LEG_SPRING_TORQUE)
}

impl Physics {
    /// The hull's centre-of-mass velocity and angular velocity.
    pub(super) fn hull_velocity(&self) -> (Vector, f32) {
        if let Some(h) = self.multibody
            && let Some((mb, _)) = self.world.multibody_joints.get(h)
        {
            let gv = mb.generalized_velocity();
            return (Vector::new(gv[0], gv[1]), gv[2]);
        }
        let hull = &self.world.bodies[self.hull];
        (hull.linvel(), hull.angvel())
    }

    /// After the first tick, replace the impulse joints by multibody (reduced-coordinate)
    /// joints. The legs weigh 1.5% of the hull each; with impulse joints rapier's solver
    /// cannot carry the hull's weight through them to the ground at any iteration count we
    /// can afford (the legs splay until the hull touches down), while Box2D needs its 180
    /// velocity iterations for the same. The first tick keeps impulse joints so that the legs
    /// snap into place from Gymnasium's start pose, with the reaction on the hull that
    /// Gymnasium's first observation shows.
    pub(super) fn articulate(&mut self) {
        let Some(snap) = self.snap_joints.take() else {
            return;
        };
        let hull = &self.world.bodies[self.hull];
        let (v, w) = (hull.linvel(), hull.angvel());
        let mut handle = None;
        for (n, i) in [-1.0f32, 1.0].into_iter().enumerate() {
            self.world.remove_impulse_joint(snap[n]);
            handle = self
                .world
                .insert_multibody_joint(self.hull, self.legs[n], leg_joint(i));
        }
        // A new multibody starts at rest; carry the hull's velocity over to the root's three
        // degrees of freedom.
        let handle = handle.expect("hull and legs form a tree");
        self.multibody = Some(handle);
        if let Some((mb, _)) = self.world.multibody_joints.get_mut(handle) {
            // rapier 0.36 sets a new free root's pose but not its angle coordinate, which the
            // next integration turns back into the pose (the hull snapped to angle ~0); set the
            // coordinate to the hull's angle.
            let angle = self.world.bodies[self.hull].rotation().angle();
            mb.forward_kinematics(&self.world.bodies, true);
            let mut disp = vec![0.0; mb.ndofs()];
            disp[2] = angle - mb.root().joint().coords()[2];
            // The same holds for the legs' joint angles.
            for link in mb.links().skip(1) {
                let leg = &self.world.bodies[link.rigid_body_handle()];
                let rel = leg.rotation().angle() - angle;
                let rel = wrap_angle(rel);
                disp[link.assembly_id()] = rel - link.joint().coords()[2];
            }
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&self.world.bodies, false);
            mb.update_rigid_bodies(&mut self.world.bodies, false);
            let mut gv = mb.generalized_velocity_mut();
            gv[0] = v.x;
            gv[1] = v.y;
            gv[2] = w;
            // The snap leaves the legs spinning from the position correction; in Box2D the
            // legs come out of it nearly at rest relative to the hull.
            gv[3] = 0.0;
            gv[4] = 0.0;
        }
    }
}

fn rotate(v: Vector, angle: f32) -> Vector {
    let (s, c) = (libm::sinf(angle), libm::cosf(angle));
    Vector::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// The velocity of a point at offset `r` from a centre moving at `v` and turning at `w`.
fn point_velocity(v: Vector, w: f32, r: Vector) -> Vector {
    Vector::new(v.x - w * r.y, v.y + w * r.x)
}

/// The lander in free flight, as one rigid body: hull and legs with the legs resting on
/// their limits, which is what the motors hold them to whenever nothing touches the ground
/// (the inertial torques of flight are two orders of magnitude below the motors' cap). It is
/// integrated exactly as Box2D integrates each body: impulses, then forces and gravity into
/// the velocity, then the velocity into the pose. Handing the rigid system to rapier's
/// solver every tick would cost a dozen microseconds for nothing; rapier takes over again
/// (`restore`) before anything can touch the ground.
#[derive(Clone, Debug)]
pub(super) struct FreeFlight {
    /// Hull, left leg, right leg: masses and inertias about their own centres.
    pub(super) masses: [f32; 3],
    pub(super) own_inertia: [f32; 3],
    pub(super) mass: f32,
    pub(super) inertia: f32,
    /// The system's centre of mass (world) and its velocity.
    pub(super) com: Vector,
    pub(super) vel: Vector,
    pub(super) omega: f32,
    /// The hull's angle, unwrapped.
    pub(super) angle: f32,
    /// In the hull's frame, relative to its origin: the system's centre of mass, the hull's
    /// centre of mass, and each leg's origin and angle.
    pub(super) com_in_hull: Vector,
    pub(super) hull_com_in_hull: Vector,
    pub(super) legs_in_hull: [(Vector, f32); 2],
    /// The world's gravity (m/s^2, downward negative).
    pub(super) gravity: f32,
}

impl FreeFlight {
    /// Takes the lander over from rapier.
    pub(super) fn capture(p: &Physics) -> Self {
        let w = &p.world;
        let hull = &w.bodies[p.hull];
        let angle = hull.rotation().angle();
        let origin = hull.translation();
        let legs_in_hull = p.legs.map(|h| {
            let leg = &w.bodies[h];
            let rel = leg.rotation().angle() - angle;
            let rel = wrap_angle(rel);
            (rotate(leg.translation() - origin, -angle), rel)
        });
        let bodies = [p.hull, p.legs[0], p.legs[1]].map(|h| &w.bodies[h]);
        let mass: f32 = bodies.iter().map(|b| b.mass()).sum();
        let com = bodies
            .iter()
            .fold(Vector::ZERO, |acc, b| acc + b.center_of_mass() * b.mass())
            / mass;
        let vel = bodies
            .iter()
            .fold(Vector::ZERO, |acc, b| acc + b.linvel() * b.mass())
            / mass;
        let mut inertia = 0.0;
        let mut momentum = 0.0;
        for b in bodies {
            let own = 1.0 / b.mass_properties().effective_world_inv_inertia;
            let r = b.center_of_mass() - com;
            inertia += own + b.mass() * r.length_squared();
            momentum += own * b.angvel() + b.mass() * r.perp_dot(b.linvel() - vel);
        }
        let own_inertia = bodies.map(|b| 1.0 / b.mass_properties().effective_world_inv_inertia);
        FreeFlight {
            masses: bodies.map(|b| b.mass()),
            own_inertia,
            mass,
            inertia,
            com,
            vel,
            omega: momentum / inertia,
            angle,
            com_in_hull: rotate(com - origin, -angle),
            hull_com_in_hull: hull.local_center_of_mass(),
            legs_in_hull,
            gravity: w.gravity.y,
        }
    }

    pub(super) fn hull_origin(&self) -> Vector {
        self.com - rotate(self.com_in_hull, self.angle)
    }

    pub(super) fn hull_com_velocity(&self) -> Vector {
        let r = rotate(self.hull_com_in_hull - self.com_in_hull, self.angle);
        point_velocity(self.vel, self.omega, r)
    }

    pub(super) fn advance(&mut self, impulses: &[(Vector, Vector)], force: Vector, torque: f32) {
        let dt = 1.0 / FPS as f32;
        for &(j, at) in impulses {
            self.vel += j / self.mass;
            self.omega += (at - self.com).perp_dot(j) / self.inertia;
        }
        // Wind acts at the hull's centre of mass, turbulence as a torque.
        let r = rotate(self.hull_com_in_hull - self.com_in_hull, self.angle);
        self.vel += (force / self.mass + Vector::new(0.0, self.gravity)) * dt;
        self.omega += (r.perp_dot(force) + torque) / self.inertia * dt;
        self.com += self.vel * dt;
        self.angle += self.omega * dt;
        self.settle_legs(dt);
    }

    /// Just after reset the legs are still folding onto their limits, driven by the motors at
    /// 0.3 rad/s. They fold symmetrically, so they exert no net torque on the hull; what moves
    /// is the system's mass distribution: the centre of mass stays put (the hull shifts
    /// against the legs) and the angular momentum is kept.
    pub(super) fn settle_legs(&mut self, dt: f32) {
        let mut moved = false;
        for (n, (i, limit)) in [(-1.0f32, 0.4f32), (1.0, -0.4)].into_iter().enumerate() {
            let (at, rel) = self.legs_in_hull[n];
            // The motor turns the leg at 0.3 rad/s toward its limit and stops there.
            let target = if i < 0.0 && rel > limit {
                (rel - 0.3 * dt).max(limit)
            } else if i > 0.0 && rel < limit {
                (rel + 0.3 * dt).min(limit)
            } else {
                rel
            };
            if target == rel {
                continue;
            }
            // The leg turns about its pin at the hull's origin.
            self.legs_in_hull[n] = (rotate(at, target - rel), target);
            moved = true;
        }
        if !moved {
            return;
        }
        let momentum = self.inertia * self.omega;
        let local = [
            self.hull_com_in_hull,
            self.legs_in_hull[0].0,
            self.legs_in_hull[1].0,
        ];
        let com_local = local
            .iter()
            .zip(self.masses)
            .fold(Vector::ZERO, |acc, (r, m)| acc + *r * m)
            / self.mass;
        self.inertia = local
            .iter()
            .zip(self.masses)
            .zip(self.own_inertia)
            .map(|((r, m), own)| own + m * (*r - com_local).length_squared())
            .sum();
        self.omega = momentum / self.inertia;
        // The system's centre of mass stays where it was; the hull's origin moves instead.
        self.com_in_hull = com_local;
    }

    pub(super) fn poses(&self) -> (Pose2, [Pose2; 2]) {
        let o = self.hull_origin();
        let leg = |n: usize| {
            let (at, rel) = self.legs_in_hull[n];
            let p = o + rotate(at, self.angle);
            Pose2 {
                x: p.x,
                y: p.y,
                angle: self.angle + rel,
            }
        };
        (
            Pose2 {
                x: o.x,
                y: o.y,
                angle: self.angle,
            },
            [leg(0), leg(1)],
        )
    }

    /// Hands the lander back to rapier at this pose and velocity.
    pub(super) fn restore(&self, p: &mut Physics) {
        let (hull_pose, legs) = self.poses();
        let set = |b: &mut RigidBody, pose: Pose2, com: Vector| {
            b.set_translation(Vector::new(pose.x, pose.y), true);
            b.set_rotation(Rotation::new(pose.angle), true);
            b.set_linvel(point_velocity(self.vel, self.omega, com - self.com), true);
            b.set_angvel(self.omega, true);
        };
        let hull_com = self.hull_origin() + rotate(self.hull_com_in_hull, self.angle);
        set(&mut p.world.bodies[p.hull], hull_pose, hull_com);
        for (n, pose) in legs.into_iter().enumerate() {
            set(
                &mut p.world.bodies[p.legs[n]],
                pose,
                Vector::new(pose.x, pose.y),
            );
        }
    }
}

/// Whether two colliders are within Box2D's touching distance.
fn touching(world: &PhysicsWorld, a: ColliderHandle, b: ColliderHandle) -> bool {
    world
        .narrow_phase
        .contact_pair(a, b)
        .and_then(|pair| pair.find_deepest_contact())
        .is_some_and(|(_, c)| c.dist <= TOUCH_DISTANCE)
}

pub(super) fn pose_of(body: &RigidBody) -> Pose2 {
    let t = body.translation();
    Pose2 {
        x: t.x,
        y: t.y,
        angle: body.rotation().angle(),
    }
}
