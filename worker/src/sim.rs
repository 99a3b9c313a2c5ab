//! The cube-lifting task in rapier3d: table, cube, and a parallel-jaw gripper.
//!
//! The palm is a kinematic body driven in world frame (position + yaw). Its target is interpolated
//! over every physics substep of a control step: setting it once per control step makes the palm
//! jump and the fingers slide off the cube. The fingers are dynamic bodies on prismatic
//! impulse joints with force-limited position motors, so the squeeze, and with it the friction
//! that holds the cube, is physical. Contact softness is stiffened (`task.contact_hz`: softer
//! contacts let the cube slip and sink into the fingers, docs/generation-speed.md, "The cost of
//! the physics") and contact recycling is off.
//!
//! Every episode builds a fresh world with its bodies inserted in a fixed order; runs are then
//! bit-identical. [`CubeLiftEnv::snapshot`] clones the whole physics state so a rollout can start
//! from a demonstration's state at any step.

use crate::math::{Fnv, clamp_norm, cos_sin, quat_yaw, yaw_of};
use rapier3d::parry::query;
use rapier3d::prelude::*;
use vfaug_protocol::{Action, Observation, Rng, TaskConfig};

/// Centre of the table's box (its top face is the plane z = 0).
pub const TABLE_CENTER: [f32; 3] = [0.0, 0.0, -0.05];
/// Half extents of the table's box (m).
pub const TABLE_HALF: [f32; 3] = [1.0, 1.0, 0.05];

/// Where an episode starts: the end-effector pose, the gripper and the cube.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialState {
    /// End-effector position (m).
    pub ee_pos: [f32; 3],
    /// End-effector yaw (rad).
    pub ee_yaw: f32,
    /// Initial finger opening (m).
    pub opening: f32,
    /// Cube centre x, y on the table (m).
    pub cube_xy: [f32; 2],
    /// Cube yaw (rad).
    pub cube_yaw: f32,
}

impl InitialState {
    /// Home pose, gripper open, cube drawn from the configured area.
    pub fn sample_home(cfg: &TaskConfig, rng: &mut Rng) -> Self {
        let (cube_xy, cube_yaw) = sample_cube_pose(cfg, rng);
        let w = &cfg.workspace;
        Self {
            ee_pos: w.home,
            ee_yaw: w.home_yaw_deg.to_radians(),
            opening: cfg.gripper.max_opening,
            cube_xy,
            cube_yaw,
        }
    }
}

impl InitialState {
    /// The end-effector start as a planner waypoint (x, y, z, yaw).
    pub fn start_waypoint(&self) -> [f64; 4] {
        [
            self.ee_pos[0] as f64,
            self.ee_pos[1] as f64,
            self.ee_pos[2] as f64,
            self.ee_yaw as f64,
        ]
    }
}

/// A cube pose drawn uniformly from the configured area and yaw range.
pub fn sample_cube_pose(cfg: &TaskConfig, rng: &mut Rng) -> ([f32; 2], f32) {
    let c = &cfg.cube;
    let x = rng.around(c.area_center[0], c.area_half[0]);
    let y = rng.around(c.area_center[1], c.area_half[1]);
    let yaw = rng.around(0.0, c.yaw_range_deg.to_radians());
    ([x, y], yaw)
}

/// The clonable part of a rapier world: everything but the pipeline's scratch space.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct Physics {
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd_solver: CCDSolver,
}

impl Physics {
    fn empty() -> Self {
        Self {
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd_solver: CCDSolver::new(),
        }
    }
}

/// Handles of the scene's bodies, colliders and joints.
#[derive(Debug, Clone, Copy)]
struct Handles {
    table: RigidBodyHandle,
    cube: RigidBodyHandle,
    cube_collider: ColliderHandle,
    palm: RigidBodyHandle,
    fingers: [RigidBodyHandle; 2],
    finger_colliders: [ColliderHandle; 2],
    joints: [ImpulseJointHandle; 2],
}

/// The commanded state of the robot, advanced by [`CubeLiftEnv::step`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Command {
    ee_pos: Vector,
    ee_yaw: f32,
    /// Current opening target of the finger motors (rate-limited toward the command).
    opening_target: f32,
    step: u32,
}

/// A saved environment state; restore it with [`CubeLiftEnv::restore`].
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct Snapshot {
    physics: Physics,
    command: Command,
    max_penetration: f32,
}

impl Snapshot {
    /// The state as bytes (postcard), for another process of the same build.
    pub fn to_bytes(&self) -> Vec<u8> {
        postcard::to_allocvec(self).unwrap_or_default()
    }
    /// A state from [`Self::to_bytes`]; `None` if the bytes are not one.
    pub fn from_bytes(bytes: &[u8]) -> Option<Self> {
        postcard::from_bytes(bytes).ok()
    }
}

impl std::fmt::Debug for Snapshot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Snapshot")
            .field("step", &self.command.step)
            .finish_non_exhaustive()
    }
}

/// The cube-lifting environment.
pub struct CubeLiftEnv {
    cfg: TaskConfig,
    params: IntegrationParameters,
    gravity: Vector,
    pipeline: PhysicsPipeline,
    physics: Physics,
    h: Handles,
    command: Command,
    /// Deepest finger–cube interpenetration seen since reset (m).
    max_penetration: f32,
    /// Whether every control step queries the interpenetration (see
    /// [`Self::without_penetration_query`]).
    query_penetration: bool,
}

impl std::fmt::Debug for CubeLiftEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CubeLiftEnv")
            .field("step", &self.command.step)
            .finish_non_exhaustive()
    }
}

/// Finger geometry derived from the configuration.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FingerGeom {
    /// Half extents of a finger box.
    pub(crate) half: Vector,
    /// Finger centre height relative to the end-effector point.
    pub(crate) center_z: f32,
    /// Palm centre height relative to the end-effector point.
    pub(crate) palm_z: f32,
}

impl FingerGeom {
    pub(crate) fn of(cfg: &TaskConfig) -> Self {
        let g = &cfg.gripper;
        let half = Vector::new(g.finger_size[0], g.finger_size[1], g.finger_size[2]) * 0.5;
        let center_z = -g.tip_below_ee + half.z;
        let palm_z = -g.tip_below_ee + g.finger_size[2] + 0.5 * g.palm_size[2];
        Self {
            half,
            center_z,
            palm_z,
        }
    }

    /// Joint coordinate (finger centre offset from the palm axis) for an inner-face opening.
    pub(crate) fn coord(&self, opening: f32) -> f32 {
        0.5 * opening + self.half.x
    }
}

impl CubeLiftEnv {
    /// A new environment; call [`Self::reset`] before stepping (it starts in a default state).
    pub fn new(cfg: &TaskConfig) -> Self {
        let params = IntegrationParameters {
            dt: cfg.physics_dt(),
            num_solver_iterations: cfg.solver_iterations as usize,
            contact_recycling: false,
            contact_softness: SpringCoefficients::new(cfg.contact_hz, cfg.contact_damping),
            ..IntegrationParameters::default()
        };
        let w = &cfg.workspace;
        let init = InitialState {
            ee_pos: w.home,
            ee_yaw: w.home_yaw_deg.to_radians(),
            opening: cfg.gripper.max_opening,
            cube_xy: cfg.cube.area_center,
            cube_yaw: 0.0,
        };
        let (physics, h) = build_world(cfg, &init);
        Self {
            cfg: cfg.clone(),
            params,
            gravity: Vector::new(0.0, 0.0, -cfg.gravity),
            pipeline: PhysicsPipeline::new(),
            physics,
            h,
            command: Command::from_init(&init),
            max_penetration: 0.0,
            query_penetration: true,
        }
    }

    /// The environment without the interpenetration query at every control step (an exact
    /// shape query of each finger against the cube, 1.2 % of the main job's time): the
    /// generation jobs record no penetration, only `vfaug sim`'s grasp quality does.
    /// [`Self::max_penetration`] stays 0; the physics, and so every observation, is the same.
    pub fn without_penetration_query(mut self) -> Self {
        self.query_penetration = false;
        self
    }

    /// The task configuration.
    pub fn config(&self) -> &TaskConfig {
        &self.cfg
    }

    /// Starts a new episode in a fresh world.
    pub fn reset(&mut self, init: &InitialState) -> Observation {
        let (physics, h) = build_world(&self.cfg, init);
        self.physics = physics;
        self.h = h;
        self.pipeline = PhysicsPipeline::new();
        self.command = Command::from_init(init);
        self.max_penetration = 0.0;
        self.observe()
    }

    /// Control steps taken since reset.
    pub fn step_count(&self) -> u32 {
        self.command.step
    }

    /// Applies one action (clipped to the speed limits and the workspace) over one control step.
    pub fn step(&mut self, action: &Action) -> Observation {
        crate::pulse::tick();
        let w = &self.cfg.workspace;
        let prev = self.command;
        let d = clamp_norm(Vector::from(action.delta_pos), w.max_step);
        let d = if d.is_finite() { d } else { Vector::ZERO };
        let lo = Vector::from(w.min);
        let hi = Vector::from(w.max);
        let target = (prev.ee_pos + d).clamp(lo, hi);
        let max_dyaw = w.max_yaw_step_deg.to_radians();
        let dyaw = finite_or_zero(action.delta_yaw).clamp(-max_dyaw, max_dyaw);
        let ylim = w.yaw_limit_deg.to_radians();
        let target_yaw = (prev.ee_yaw + dyaw).clamp(-ylim, ylim);

        let g = &self.cfg.gripper;
        // A binary gripper (grip > 0 closes, otherwise it opens), as on most real parallel-jaw
        // grippers: a learned policy's grip output that drifts from −1 toward 0 would otherwise
        // half-close the jaws in mid-air, an opening no demonstration shows there. The rate limit
        // still makes the fingers close over several steps.
        let commanded_opening = if finite_or_zero(action.grip) > 0.0 {
            0.0
        } else {
            g.max_opening
        };
        let rate = g.opening_rate;
        let opening_target =
            prev.opening_target + (commanded_opening - prev.opening_target).clamp(-rate, rate);
        self.set_finger_targets(opening_target);

        let n = self.cfg.substeps;
        for i in 1..=n {
            let s = i as f32 / n as f32;
            let pos = prev.ee_pos + (target - prev.ee_pos) * s;
            let yaw = prev.ee_yaw + (target_yaw - prev.ee_yaw) * s;
            if let Some(palm) = self.physics.bodies.get_mut(self.h.palm) {
                palm.set_next_kinematic_position(Pose::from_parts(pos, quat_yaw(yaw)));
            }
            self.physics_step();
        }
        self.command = Command {
            ee_pos: target,
            ee_yaw: target_yaw,
            opening_target,
            step: prev.step + 1,
        };
        self.update_penetration();
        self.observe()
    }

    fn set_finger_targets(&mut self, opening: f32) {
        let geom = FingerGeom::of(&self.cfg);
        let g = &self.cfg.gripper;
        for j in self.h.joints {
            if let Some(joint) = self.physics.impulse_joints.get_mut(j, true) {
                joint.data.set_motor_position(
                    JointAxis::LinX,
                    geom.coord(opening),
                    g.stiffness,
                    g.damping,
                );
            }
        }
    }

    fn physics_step(&mut self) {
        let p = &mut self.physics;
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut p.islands,
            &mut p.broad_phase,
            &mut p.narrow_phase,
            &mut p.bodies,
            &mut p.colliders,
            &mut p.impulse_joints,
            &mut p.multibody_joints,
            &mut p.soft_bodies,
            &mut p.ccd_solver,
            &(),
            &(),
        );
    }

    /// Deepest current finger–cube interpenetration (m), from an exact shape query.
    pub fn penetration(&self) -> f32 {
        let c = &self.physics.colliders;
        let Some(cube) = c.get(self.h.cube_collider) else {
            return 0.0;
        };
        let mut deepest = 0.0f32;
        for fc in self.h.finger_colliders {
            let Some(f) = c.get(fc) else { continue };
            if let Ok(Some(contact)) =
                query::contact(cube.position(), cube.shape(), f.position(), f.shape(), 0.0)
            {
                deepest = deepest.max(-contact.dist);
            }
        }
        deepest
    }

    fn update_penetration(&mut self) {
        if self.query_penetration {
            self.max_penetration = self.max_penetration.max(self.penetration());
        }
    }

    /// Deepest finger–cube interpenetration seen at a control step since reset (m); 0 for an
    /// environment [`Self::without_penetration_query`].
    pub fn max_penetration(&self) -> f32 {
        self.max_penetration
    }

    /// The current observation.
    pub fn observe(&self) -> Observation {
        let ee = self.ee_pos();
        let cube = self.cube_pose();
        let q = cube.rotation;
        let cp = cube.translation;
        Observation {
            ee_pos: ee.to_array(),
            ee_yaw_cos_sin: cos_sin(self.command.ee_yaw),
            gripper_opening: self.opening(),
            cube_pos: cp.to_array(),
            cube_quat: crate::math::canonical_cube_quat([q.x, q.y, q.z, q.w]),
            cube_rel_ee: (cp - ee).to_array(),
            gripper_target: self.command.opening_target,
        }
    }

    /// End-effector position (the palm is kinematic, so this is where it was commanded).
    pub fn ee_pos(&self) -> Vector {
        self.physics
            .bodies
            .get(self.h.palm)
            .map_or(self.command.ee_pos, |b| b.translation())
    }

    /// End-effector yaw (rad).
    pub fn ee_yaw(&self) -> f32 {
        self.command.ee_yaw
    }

    /// The palm pose (end-effector point and yaw).
    pub fn palm_pose(&self) -> Pose {
        self.physics
            .bodies
            .get(self.h.palm)
            .map_or(Pose::IDENTITY, |b| *b.position())
    }

    /// Cube pose in the world.
    pub fn cube_pose(&self) -> Pose {
        self.physics
            .bodies
            .get(self.h.cube)
            .map_or(Pose::IDENTITY, |b| *b.position())
    }

    /// World poses of the two finger bodies (−x finger first).
    pub fn finger_poses(&self) -> [Pose; 2] {
        self.h.fingers.map(|f| {
            self.physics
                .bodies
                .get(f)
                .map_or(Pose::IDENTITY, |b| *b.position())
        })
    }

    /// Cube yaw (rad).
    /// (Modulo its quarter-turn symmetry; see [`crate::math::cube_yaw_of`]: a cube knocked
    /// onto another face is measured by its horizontal y axis.)
    pub fn cube_yaw(&self) -> f32 {
        let q = self.cube_pose().rotation;
        let (ax, ay) = (q * Vector::X, q * Vector::Y);
        if ax.z.abs() > 0.5 && ay.z.abs() < ax.z.abs() {
            libm::atan2f(ay.y, ay.x)
        } else {
            yaw_of(q)
        }
    }

    /// Measured distance between the inner finger faces (m).
    pub fn opening(&self) -> f32 {
        let palm = self.palm_pose();
        let b = &self.physics.bodies;
        let mut x = [0.0f32; 2];
        for (i, f) in self.h.fingers.iter().enumerate() {
            if let Some(body) = b.get(*f) {
                x[i] = palm.inverse_transform_point(body.translation()).x;
            }
        }
        let half_t = FingerGeom::of(&self.cfg).half.x;
        (x[1] - x[0]) - 2.0 * half_t
    }

    /// Cube lift above its resting height (m).
    pub fn cube_lift(&self) -> f32 {
        self.cube_pose().translation.z - 0.5 * self.cfg.cube.size
    }

    /// The cube is lifted at least `success_lift` above the table.
    pub fn success(&self) -> bool {
        self.cube_lift() >= self.cfg.success_lift
    }

    /// Teleports the cube to a new resting pose on the table, at rest.
    pub fn teleport_cube(&mut self, xy: [f32; 2], yaw: f32) {
        let z = 0.5 * self.cfg.cube.size;
        if let Some(cube) = self.physics.bodies.get_mut(self.h.cube) {
            cube.set_position(
                Pose::from_parts(Vector::new(xy[0], xy[1], z), quat_yaw(yaw)),
                true,
            );
            cube.set_linvel(Vector::ZERO, true);
            cube.set_angvel(Vector::ZERO, true);
        }
    }

    /// Saves the whole state (physics and commands).
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            physics: self.physics.clone(),
            command: self.command,
            max_penetration: self.max_penetration,
        }
    }

    /// Restores a state saved by [`Self::snapshot`] of an environment with the same config.
    pub fn restore(&mut self, s: &Snapshot) {
        self.restore_owned(s.clone());
    }

    /// [`Self::restore`] from a snapshot that is not needed again (one decoded for this
    /// restore): its world is moved in, not copied.
    pub fn restore_owned(&mut self, s: Snapshot) {
        self.physics = s.physics;
        self.command = s.command;
        self.max_penetration = s.max_penetration;
        // The pipeline holds only scratch buffers; a fresh one continues bit-identically
        // (checked by the snapshot determinism test).
        self.pipeline = PhysicsPipeline::new();
    }

    /// Moves the commanded end effector to a new pose at once (for perturbed starts): the palm
    /// is kinematic, so this is a teleport of the robot, fingers included.
    pub fn teleport_ee(&mut self, pos: [f32; 3], yaw: f32) {
        let w = &self.cfg.workspace;
        let p = Vector::from(pos).clamp(Vector::from(w.min), Vector::from(w.max));
        let ylim = w.yaw_limit_deg.to_radians();
        let yaw = yaw.clamp(-ylim, ylim);
        let old = self.palm_pose();
        let new = Pose::from_parts(p, quat_yaw(yaw));
        let b = &mut self.physics.bodies;
        for f in self.h.fingers {
            if let Some(body) = b.get_mut(f) {
                let local = old.inverse_transform_point(body.translation());
                body.set_position(
                    Pose::from_parts(new.transform_point(local), new.rotation),
                    true,
                );
                body.set_linvel(Vector::ZERO, true);
            }
        }
        if let Some(palm) = b.get_mut(self.h.palm) {
            palm.set_position(new, true);
        }
        self.command.ee_pos = p;
        self.command.ee_yaw = yaw;
    }

    /// Hash of the exact bits of every body's pose and velocity, and of the commands.
    pub fn state_hash(&self) -> u64 {
        let mut h = Fnv::default();
        for handle in [
            self.h.table,
            self.h.cube,
            self.h.palm,
            self.h.fingers[0],
            self.h.fingers[1],
        ] {
            if let Some(b) = self.physics.bodies.get(handle) {
                let p = b.position();
                h.vec(p.translation);
                let q = p.rotation;
                for v in [q.x, q.y, q.z, q.w] {
                    h.f32(v);
                }
                h.vec(b.linvel());
                h.vec(b.angvel());
            }
        }
        h.vec(self.command.ee_pos);
        h.f32(self.command.ee_yaw);
        h.f32(self.command.opening_target);
        h.u32(self.command.step);
        h.0
    }

    /// Number of physics substeps per control step.
    pub fn substeps(&self) -> u32 {
        self.cfg.substeps
    }

    /// The current finger-motor opening target (m).
    pub fn opening_target(&self) -> f32 {
        self.command.opening_target
    }

    /// Bare physics: sets the finger targets, then for each palm pose sets the kinematic target
    /// and runs one `PhysicsPipeline::step`, nothing else. The benchmark replays a recorded
    /// episode through this to compare the environment's overhead against rapier alone.
    pub fn bare_control_step(&mut self, palm: &[Pose], opening_target: f32) {
        self.set_finger_targets(opening_target);
        for p in palm {
            if let Some(b) = self.physics.bodies.get_mut(self.h.palm) {
                b.set_next_kinematic_position(*p);
            }
            self.physics_step();
        }
    }

    /// The palm targets [`Self::step`] interpolates over the substeps of a move `from` → `to`.
    pub fn substep_poses(&self, from: Pose, to: Pose) -> Vec<Pose> {
        let n = self.cfg.substeps;
        let (y0, y1) = (yaw_of(from.rotation), yaw_of(to.rotation));
        (1..=n)
            .map(|i| {
                let s = i as f32 / n as f32;
                let pos = from.translation + (to.translation - from.translation) * s;
                Pose::from_parts(pos, quat_yaw(y0 + (y1 - y0) * s))
            })
            .collect()
    }
}

fn finite_or_zero(x: f32) -> f32 {
    if x.is_finite() { x } else { 0.0 }
}

impl Command {
    fn from_init(init: &InitialState) -> Self {
        Self {
            ee_pos: Vector::from(init.ee_pos),
            ee_yaw: init.ee_yaw,
            opening_target: init.opening,
            step: 0,
        }
    }
}

/// Builds the scene, always inserting bodies in the same order (table, cube, palm, fingers,
/// obstacles).
fn build_world(cfg: &TaskConfig, init: &InitialState) -> (Physics, Handles) {
    let mut p = Physics::empty();
    let g = &cfg.gripper;
    let geom = FingerGeom::of(cfg);

    let table = p
        .bodies
        .insert(RigidBodyBuilder::fixed().translation(Vector::from(TABLE_CENTER)));
    let [tx, ty, tz] = TABLE_HALF;
    p.colliders.insert_with_parent(
        ColliderBuilder::cuboid(tx, ty, tz).friction(cfg.cube.friction),
        table,
        &mut p.bodies,
    );

    let half = 0.5 * cfg.cube.size;
    let cube = p.bodies.insert(
        RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(
                Vector::new(init.cube_xy[0], init.cube_xy[1], half),
                quat_yaw(init.cube_yaw),
            ))
            .can_sleep(false),
    );
    let cube_collider = p.colliders.insert_with_parent(
        ColliderBuilder::cuboid(half, half, half)
            .mass(cfg.cube.mass)
            .friction(cfg.cube.friction),
        cube,
        &mut p.bodies,
    );

    let palm_pose = Pose::from_parts(Vector::from(init.ee_pos), quat_yaw(init.ee_yaw));
    let palm = p.bodies.insert(
        RigidBodyBuilder::kinematic_position_based()
            .pose(palm_pose)
            .can_sleep(false),
    );
    p.colliders.insert_with_parent(
        ColliderBuilder::cuboid(
            0.5 * g.palm_size[0],
            0.5 * g.palm_size[1],
            0.5 * g.palm_size[2],
        )
        .translation(Vector::new(0.0, 0.0, geom.palm_z))
        .friction(g.friction),
        palm,
        &mut p.bodies,
    );

    let coord = geom.coord(init.opening);
    let mut fingers = [palm; 2];
    let mut finger_colliders = [cube_collider; 2];
    let mut joints = Vec::with_capacity(2);
    // Left finger (−x side) slides along −x so both joint coordinates are positive openings.
    for (i, side) in [-1.0f32, 1.0].into_iter().enumerate() {
        let local = Vector::new(side * coord, 0.0, geom.center_z);
        let body = p.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from_parts(
                    palm_pose.transform_point(local),
                    palm_pose.rotation,
                ))
                .can_sleep(false),
        );
        finger_colliders[i] = p.colliders.insert_with_parent(
            ColliderBuilder::cuboid(geom.half.x, geom.half.y, geom.half.z)
                .mass(g.finger_mass)
                .friction(g.friction),
            body,
            &mut p.bodies,
        );
        let axis = Vector::new(side, 0.0, 0.0);
        let joint = PrismaticJointBuilder::new(axis)
            .local_anchor1(Vector::new(0.0, 0.0, geom.center_z))
            .local_anchor2(Vector::ZERO)
            .limits([geom.coord(0.002), geom.coord(g.max_opening)])
            .motor_model(MotorModel::ForceBased)
            .motor_position(coord, g.stiffness, g.damping)
            .motor_max_force(g.max_force)
            .contacts_enabled(false);
        joints.push(p.impulse_joints.insert(palm, body, joint, true));
        fingers[i] = body;
    }
    // Configured obstacles are fixed boxes, inserted last so the core scene's order never changes.
    for o in &cfg.obstacles {
        let body = p
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::from(o.center)));
        let [hx, hy, hz] = o.half_extents;
        p.colliders
            .insert_with_parent(ColliderBuilder::cuboid(hx, hy, hz), body, &mut p.bodies);
    }
    let h = Handles {
        table,
        cube,
        cube_collider,
        palm,
        fingers,
        finger_colliders,
        joints: [joints[0], joints[1]],
    };
    (p, h)
}
