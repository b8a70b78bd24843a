//! The rapier2d world: static wall rectangles, kinematic moving walls and people, dynamic robot
//! discs. Zero gravity (top-down). glam `Vec2` at the rapier boundary, `[f64; 2]` outside.
//!
//! Robots are dynamic balls with their own mass, CCD on, no friction. Each step the world sets
//! their velocity from the (already limited) command, and rapier's contact solver stops them at
//! walls and other bodies. At 50 Hz a 0.4 m/s robot moves 8 mm per step, far less than the
//! thinnest wall (one 75 mm pixel), and CCD guards faster robots.

use rapier2d::prelude::*;

use crate::scan::BeamTable;
use crate::walls::Rect;

/// Handles of everything the world moves.
pub struct Physics {
    pub world: PhysicsWorld,
    pub robots: Vec<RigidBodyHandle>,
    pub moving_walls: Vec<RigidBodyHandle>,
    pub people: Vec<RigidBodyHandle>,
}

/// Collision group of static walls (for the oracle filter and diagnostics).
const WALLS: Group = Group::GROUP_1;
const MOVERS: Group = Group::GROUP_2;

impl Physics {
    pub fn new(dt: f32, static_walls: &[Rect]) -> Physics {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = dt;
        let ground = world.insert_body(RigidBodyBuilder::fixed());
        for r in static_walls {
            let [hx, hy] = r.half_extents();
            let c = r.centre();
            let collider = ColliderBuilder::cuboid(hx, hy)
                .translation(Vec2::new(c[0], c[1]))
                .friction(0.0)
                .collision_groups(InteractionGroups::new(WALLS, Group::ALL, InteractionTestMode::And));
            world.insert_collider(collider, Some(ground));
        }
        Physics { world, robots: Vec::new(), moving_walls: Vec::new(), people: Vec::new() }
    }

    pub fn add_robot(&mut self, pos: [f64; 2], heading: f64, radius: f64, mass: f64) -> RigidBodyHandle {
        let body = RigidBodyBuilder::dynamic()
            .translation(Vec2::new(pos[0] as f32, pos[1] as f32))
            .rotation(heading as f32)
            .ccd_enabled(true)
            .can_sleep(false);
        let collider = ColliderBuilder::ball(radius as f32)
            .mass(mass as f32)
            .friction(0.0)
            .restitution(0.0)
            .collision_groups(InteractionGroups::new(MOVERS, Group::ALL, InteractionTestMode::And));
        let (h, _) = self.world.insert(body, collider);
        self.robots.push(h);
        h
    }

    pub fn add_moving_wall(&mut self, rect: Rect) -> RigidBodyHandle {
        let [hx, hy] = rect.half_extents();
        let c = rect.centre();
        let body = RigidBodyBuilder::kinematic_position_based().translation(Vec2::new(c[0], c[1]));
        let collider = ColliderBuilder::cuboid(hx, hy)
            .friction(0.0)
            .collision_groups(InteractionGroups::new(MOVERS, Group::ALL, InteractionTestMode::And));
        let (h, _) = self.world.insert(body, collider);
        self.moving_walls.push(h);
        h
    }

    pub fn add_person(&mut self, pos: [f64; 2], radius: f64) -> RigidBodyHandle {
        let body =
            RigidBodyBuilder::kinematic_position_based().translation(Vec2::new(pos[0] as f32, pos[1] as f32));
        let collider = ColliderBuilder::ball(radius as f32)
            .friction(0.0)
            .collision_groups(InteractionGroups::new(MOVERS, Group::ALL, InteractionTestMode::And));
        let (h, _) = self.world.insert(body, collider);
        self.people.push(h);
        h
    }

    /// Set a robot's velocity for the next step (forward speed along its heading, turn rate).
    pub fn drive(&mut self, robot: usize, forward: f64, turn: f64) {
        let body = &mut self.world.bodies[self.robots[robot]];
        let heading = body.rotation().angle();
        let (s, c) = heading.sin_cos();
        body.set_linvel(Vec2::new(c * forward as f32, s * forward as f32), true);
        body.set_angvel(turn as f32, true);
    }

    pub fn set_kinematic_target(&mut self, handle: RigidBodyHandle, pos: [f64; 2]) {
        self.world.bodies[handle].set_next_kinematic_translation(Vec2::new(pos[0] as f32, pos[1] as f32));
    }

    /// Teleport a kinematic body (used when a person re-enters the building).
    pub fn place(&mut self, handle: RigidBodyHandle, pos: [f64; 2]) {
        self.world.bodies[handle].set_translation(Vec2::new(pos[0] as f32, pos[1] as f32), true);
    }

    pub fn set_enabled(&mut self, handle: RigidBodyHandle, enabled: bool) {
        self.world.bodies[handle].set_enabled(enabled);
    }

    pub fn step(&mut self) {
        self.world.step();
    }

    /// Position (m) and heading (rad) of a body.
    pub fn pose(&self, handle: RigidBodyHandle) -> ([f64; 2], f64) {
        let b = &self.world.bodies[handle];
        let t = b.translation();
        ([t.x as f64, t.y as f64], b.rotation().angle() as f64)
    }

    /// Linear velocity (m/s) and turn rate (rad/s) of a body.
    pub fn velocity(&self, handle: RigidBodyHandle) -> ([f64; 2], f64) {
        let b = &self.world.bodies[handle];
        let v = b.linvel();
        ([v.x as f64, v.y as f64], b.angvel() as f64)
    }

    /// The correctness oracle for scans: one rapier ray cast per beam, from the robot's centre,
    /// ignoring the robot's own body. Beams that hit nothing read `beams.range`.
    pub fn oracle_scan(&self, robot: usize, beams: &BeamTable, out: &mut [f32]) {
        let handle = self.robots[robot];
        let body = &self.world.bodies[handle];
        let origin = body.translation();
        let heading = body.rotation().angle();
        let filter = QueryFilter::default().exclude_rigid_body(handle);
        let query = self.world.query_pipeline_with_filter(filter);
        for (i, o) in out.iter_mut().enumerate().take(beams.beams) {
            let [dx, dy] = beams.direction(i, heading);
            let ray = Ray::new(origin, Vec2::new(dx, dy));
            *o = query.cast_ray(&ray, beams.range, true).map_or(beams.range, |(_, toi)| toi.min(beams.range));
        }
    }

    /// One oracle ray from the robot's centre at absolute angle `angle` (rad).
    pub fn oracle_ray(&self, robot: usize, angle: f32, range: f32) -> f32 {
        let handle = self.robots[robot];
        let origin = self.world.bodies[handle].translation();
        let filter = QueryFilter::default().exclude_rigid_body(handle);
        let ray = Ray::new(origin, Vec2::new(angle.cos(), angle.sin()));
        self.world
            .query_pipeline_with_filter(filter)
            .cast_ray(&ray, range, true)
            .map_or(range, |(_, t)| t.min(range))
    }
}
