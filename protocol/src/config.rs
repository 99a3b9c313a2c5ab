//! The one configuration type for the task and the run, read from TOML.
//!
//! Every field has a built-in default (`Config::default()`), so every command runs without a file;
//! a file only needs the fields it changes. Unknown fields are rejected, and [`Config::validate`]
//! checks every value against its accepted range, naming the field in the error.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {error}")]
    Read {
        /// The file named by the user.
        path: String,
        /// The I/O error (in the message, not a `source`: `{:#}` would print it twice).
        error: std::io::Error,
    },
    /// The text is not valid TOML for this type (syntax, wrong type, unknown field).
    #[error("invalid config {origin}: {message}")]
    Parse {
        /// File name, or `<inline>`.
        origin: String,
        /// The parser's message, which names the field and line.
        message: String,
    },
    /// A value is outside its accepted range.
    #[error("invalid config value `{field}` = {value}: expected {expected}")]
    Invalid {
        /// Dotted path of the field, e.g. `task.cube.mass`.
        field: String,
        /// The rejected value, as text.
        value: String,
        /// The accepted range or rule.
        expected: String,
    },
}

/// Top-level configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The simulated task.
    pub task: TaskConfig,
    /// The demonstration planner.
    pub planner: PlannerConfig,
    /// The corrective velocity field and its perturbed starts.
    pub field: FieldConfig,
    /// Dataset sizes of `vfaug generate`.
    pub dataset: DatasetConfig,
    /// Run-level settings.
    pub run: RunConfig,
}

/// An axis-aligned box obstacle on or above the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxObstacle {
    /// Centre (m).
    pub center: [f32; 3],
    /// Half extents (m).
    pub half_extents: [f32; 3],
}

/// The trajectory optimizer behind the demonstrations, and the demonstration timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Control step at which the gripper passes the pre-grasp pose above the cube.
    pub t_pregrasp: u32,
    /// Control step at which the gripper reaches the grasp pose; the planned trajectory ends
    /// there. What follows is driven by the state, not the clock (`demos::GraspLaw`): the
    /// gripper closes, and the lift starts once the fingers hold the cube.
    pub t_grasp: u32,
    /// Height of the pre-grasp pose above the grasp pose (m).
    pub pregrasp_above: f32,
    /// Height of the lift pose above the grasp pose (m).
    pub lift_above: f32,
    /// The grasp counts as made (and the lift starts) once the fingers rest on the cube and
    /// the commanded opening is this far inside the cube's width (m): the motors then squeeze.
    pub squeeze: f32,
    /// Lift speed at the grasp height as a fraction of the planned speed limit: the lift starts
    /// moving at once (a lift from rest is a fixed point a learned policy can stall in), ramps
    /// to full speed over 2 cm and slows down before the lift pose.
    pub lift_start_fraction: f32,
    /// Control steps the lifted cube is held before a demonstration ends.
    pub hold_steps: u32,
    /// Weight of Σ‖ẍ‖² (per control step², scaled coordinates).
    pub w_acc: f64,
    /// Weight of Σ‖ẋ‖².
    pub w_vel: f64,
    /// Weight of Σ‖x⃛‖².
    pub w_jerk: f64,
    /// Metres per radian of yaw in the smoothness metric.
    pub yaw_scale: f64,
    /// Clearance kept from the table, the cube (before the grasp) and obstacles (m).
    pub margin: f32,
    /// Planned speed limit as a fraction of the workspace speed limit.
    pub speed_fraction: f32,
    /// Penalty continuation rounds (the hinge weight grows 10× a round).
    pub penalty_rounds: u32,
    /// Gauss-Newton iterations per round at most.
    pub gn_iterations: u32,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        // The demonstrations' timing (docs/protocol.md): the approach spans most of the first
        // 60 steps and the grasp closes from step 74, so a re-placement at step 30 lands
        // mid-approach and one at step 70 at the pre-grasp/contact. The gripper starts closing
        // on arrival and the lift starts when the fingers hold the cube (about 5 steps later),
        // not at a clock step.
        Self {
            t_pregrasp: 58,
            t_grasp: 74,
            pregrasp_above: 0.08,
            lift_above: 0.15,
            squeeze: 0.01,
            lift_start_fraction: 0.5,
            hold_steps: 10,
            w_acc: 1.0,
            w_vel: 0.01,
            w_jerk: 0.1,
            yaw_scale: 0.05,
            margin: 0.005,
            speed_fraction: 0.9,
            penalty_rounds: 5,
            gn_iterations: 12,
        }
    }
}

/// Run-level settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Seed of every random draw of the run (combined with each item's id).
    pub seed: u64,
}

/// The cube-lifting task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Control steps per episode.
    pub horizon: u32,
    /// Control rate (Hz).
    pub control_hz: f32,
    /// Physics substeps per control step (physics rate = control_hz × substeps).
    pub substeps: u32,
    /// Solver iterations per physics step.
    pub solver_iterations: u32,
    /// Gravity magnitude (m/s², pointing −z).
    pub gravity: f32,
    /// Contact natural frequency (Hz): the contact softness, lower is softer (at 120 the scripted
    /// grasp slips and interpenetrates more than at 240: docs/generation-speed.md, "The cost of
    /// the physics").
    pub contact_hz: f32,
    /// Contact damping ratio.
    pub contact_damping: f32,
    /// The cube and its initial distribution.
    pub cube: CubeConfig,
    /// The parallel-jaw gripper.
    pub gripper: GripperConfig,
    /// The reachable area and speed limits.
    pub workspace: WorkspaceConfig,
    /// Cube lift (above the table) that counts as success (m).
    pub success_lift: f32,
    /// Box obstacles the planner avoids (also placed in the scene).
    pub obstacles: Vec<BoxObstacle>,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            horizon: 200,
            control_hz: 20.0,
            // 120 Hz physics: the cheapest setting that keeps the grasp as good as 240 Hz did
            // (docs/generation-speed.md; 240 Hz is deploy/configs/precise-physics.toml).
            substeps: 6,
            solver_iterations: 4,
            gravity: 9.81,
            contact_hz: 240.0,
            contact_damping: 1.0,
            cube: CubeConfig::default(),
            gripper: GripperConfig::default(),
            workspace: WorkspaceConfig::default(),
            success_lift: 0.10,
            obstacles: Vec::new(),
        }
    }
}

impl TaskConfig {
    /// Control period (s).
    pub fn control_dt(&self) -> f32 {
        1.0 / self.control_hz
    }
    /// Physics step (s).
    pub fn physics_dt(&self) -> f32 {
        1.0 / (self.control_hz * self.substeps as f32)
    }
}

/// The cube and its initial pose distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CubeConfig {
    /// Edge length (m).
    pub size: f32,
    /// Mass (kg).
    pub mass: f32,
    /// Friction coefficient.
    pub friction: f32,
    /// Initial x, y are uniform in centre ± this half-range (m).
    pub area_half: [f32; 2],
    /// Centre of the initial area (m).
    pub area_center: [f32; 2],
    /// Initial yaw uniform in ± this (degrees).
    pub yaw_range_deg: f32,
}

impl Default for CubeConfig {
    fn default() -> Self {
        Self {
            size: 0.05,
            mass: 0.1,
            friction: 1.0,
            area_half: [0.10, 0.10],
            area_center: [0.0, 0.0],
            yaw_range_deg: 45.0,
        }
    }
}

/// The parallel-jaw gripper: a kinematic palm and two motorised fingers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperConfig {
    /// Palm box full extents (m): across the jaws, across, vertical.
    pub palm_size: [f32; 3],
    /// Finger box full extents (m): thickness (along the jaw axis), width, length.
    pub finger_size: [f32; 3],
    /// Mass of each finger (kg).
    pub finger_mass: f32,
    /// Friction coefficient of the finger pads.
    pub friction: f32,
    /// Largest distance between the inner finger faces (m).
    pub max_opening: f32,
    /// Force limit of each finger motor (N).
    pub max_force: f32,
    /// Motor stiffness (N/m) and damping (N·s/m).
    pub stiffness: f32,
    /// Motor damping (N·s/m).
    pub damping: f32,
    /// Largest change of the opening target per control step (m).
    pub opening_rate: f32,
    /// Height of the fingertips below the end-effector point (m): the grasp centre sits this far
    /// above the tips.
    pub tip_below_ee: f32,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            palm_size: [0.12, 0.03, 0.02],
            finger_size: [0.012, 0.025, 0.07],
            finger_mass: 0.02,
            friction: 1.0,
            max_opening: 0.09,
            max_force: 10.0,
            stiffness: 2000.0,
            damping: 20.0,
            opening_rate: 0.012,
            tip_below_ee: 0.012,
        }
    }
}

/// The reachable area and the speed limits of the end effector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkspaceConfig {
    /// Lower corner of the end-effector box (m).
    pub min: [f32; 3],
    /// Upper corner of the end-effector box (m).
    pub max: [f32; 3],
    /// Yaw range ± (degrees).
    pub yaw_limit_deg: f32,
    /// Largest translation per control step (m).
    pub max_step: f32,
    /// Largest yaw change per control step (degrees).
    pub max_yaw_step_deg: f32,
    /// Home pose of the end effector (m).
    pub home: [f32; 3],
    /// Home yaw (degrees).
    pub home_yaw_deg: f32,
}

impl Default for WorkspaceConfig {
    fn default() -> Self {
        Self {
            // The floor sits 1 cm below the grasp height (0.025): a policy that overshoots
            // the grasp by a few mm is still inside the box, not frozen on its clip.
            min: [-0.25, -0.25, 0.015],
            max: [0.25, 0.25, 0.40],
            yaw_limit_deg: 90.0,
            max_step: 0.015,
            max_yaw_step_deg: 6.0,
            home: [0.0, 0.0, 0.25],
            home_yaw_deg: 0.0,
        }
    }
}

/// Dataset sizes of the paper's three datasets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    /// Successful planned demonstrations from the home pose ("w/o aug", and the base of "w/ aug").
    pub demos: u64,
    /// Successful field rollouts added for "w/ aug".
    pub rollouts: u64,
    /// Successful planned demonstrations from random starts ("rnd").
    pub rnd_demos: u64,
    /// Record the Foxglove 3D scene (`/vfaug/scene`, `/tf`) with every step of the MCAP file.
    pub scene: bool,
    /// Camera observations recorded with every step (off by default).
    pub cameras: CameraConfig,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            demos: 200,
            rollouts: 500,
            rnd_demos: 700,
            scene: true,
            cameras: CameraConfig::default(),
        }
    }
}

/// Camera observations: RGB (and depth) from a fixed scene camera and a wrist camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Render and record the cameras.
    pub enabled: bool,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Record a depth image (32-bit float, metres) with each RGB image.
    pub depth: bool,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            width: 96,
            height: 96,
            depth: true,
        }
    }
}

/// The corrective velocity field ẋ = −α∇d(x) + ḟ(s) and the perturbed starts it recovers from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FieldConfig {
    /// Attraction gain α (1/s): the share of the offset closed per second.
    pub alpha: f32,
    /// Metres per radian of yaw in the distance metric.
    pub yaw_scale: f32,
    /// Radius of the tube around the reference inside which the gripper may descend at full
    /// depth (m); outside it the target is raised (see `cone_slope`).
    pub tube: f32,
    /// Slope of the approach cone: outside the tube the target may be no lower than
    /// `cone_slope` × (lateral distance − `tube`) above the reference, so a gripper beside
    /// the cube rises, re-approaches from above and descends only once it is over the cube.
    pub cone_slope: f32,
    /// Largest attraction per control step (m).
    pub max_attraction: f32,
    /// Speed cap as a fraction of the workspace speed limit.
    pub speed_fraction: f32,
    /// The gripper may close only within this distance of the reference (m).
    pub capture_tol: f32,
    /// Before the grasp, motion that brings the gripper closer to the cube than this is removed
    /// (m).
    pub clearance: f32,
    /// ... and within this yaw error (degrees).
    pub capture_yaw_deg: f32,
    /// Perturbation radius range around the demonstration (m).
    pub radius: [f32; 2],
    /// Yaw perturbation range ± (degrees).
    pub yaw_perturb_deg: f32,
    /// Share of starts uniform in the workspace (the rest are around the demonstration).
    pub uniform_share: f32,
    /// Latest phase at which a start around the demonstration is taken, as steps before
    /// `planner.t_grasp`.
    pub phase_before_grasp: u32,
    /// Control steps a rollout may take at most.
    pub max_steps: u32,
    /// Control steps the lifted cube must be held before a rollout ends.
    pub hold_steps: u32,
    /// How the perturbed states the field recovers from are sampled. Always written, so a
    /// file from before `object` became the default (which left out `around`) is the only
    /// kind that reads differently.
    pub strategy: Strategy,
    /// `object`: latest demonstration step at which the cube is re-placed (0 = the lift start
    /// of each demonstration), so closing and closed grippers are included.
    #[serde(skip_serializing_if = "is_zero")]
    pub object_latest: u32,
    /// `object`: share of the rollouts whose re-placement step is drawn from the last
    /// [`OBJECT_LATE_WINDOW`] steps up to the latest (the closing gripper) instead of from all
    /// of them (0 = none: the uniform draw, whose 1 in 10 there left the Diffusion Policy
    /// forgetting its grasp recoveries past 10k steps; 0.5, the default, keeps them:
    /// `docs/policies.md`, "The data side").
    pub object_late_share: f32,
    /// `on-policy`: the DAgger rounds.
    #[serde(skip_serializing_if = "OnPolicyConfig::is_default")]
    pub on_policy: OnPolicyConfig,
}

/// Steps before the latest re-placement step that [`FieldConfig::object_late_share`] draws from.
pub const OBJECT_LATE_WINDOW: u32 = 8;

fn is_zero(v: &u32) -> bool {
    *v == 0
}

/// How perturbed states are sampled (all labelled by the same velocity field, all seeded per
/// (run seed, demonstration, k)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// The paper's: the end effector displaced around τ before the grasp (a share
    /// `uniform_share` uniform in the workspace instead).
    Around,
    /// The end effector uniform in the workspace.
    Uniform,
    /// The evaluation's own shift: at a demonstration step, the cube re-placed, the field
    /// re-anchored to it; the gripper as it was (open, closing or closed). The default: in the
    /// sampling study it beats every other strategy and `rnd` for both policy classes under
    /// every trigger (docs/sampling.md).
    #[default]
    Object,
    /// DAgger with the field as the expert: the current policy rolled out under the
    /// evaluation's perturbations, the states it visits labelled with the field's action.
    OnPolicy,
}

impl Strategy {
    /// All strategies, in the study's order.
    pub const ALL: [Strategy; 4] = [
        Strategy::Around,
        Strategy::Uniform,
        Strategy::Object,
        Strategy::OnPolicy,
    ];

    /// The name used in configs and reports.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Around => "around",
            Strategy::Uniform => "uniform",
            Strategy::Object => "object",
            Strategy::OnPolicy => "on-policy",
        }
    }

    /// From its name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|x| x.name() == s)
    }
}

/// The on-policy (DAgger) rounds: round r rolls out the MLP trained on everything so far under
/// the evaluation's perturbations, executing the field's action with probability `beta`^r.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnPolicyConfig {
    /// Rounds; the recoveries (`dataset.rollouts`) are split evenly over them.
    pub rounds: u32,
    /// Probability of executing the field's action in round 1 (β, decaying as β^r).
    pub beta: f32,
    /// Training epochs of the learner (an MLP) before each round.
    pub epochs: u32,
}

impl Default for OnPolicyConfig {
    fn default() -> Self {
        Self {
            rounds: 5,
            beta: 0.5,
            epochs: 40,
        }
    }
}

impl OnPolicyConfig {
    fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl Default for FieldConfig {
    fn default() -> Self {
        Self {
            alpha: 6.0,
            yaw_scale: 0.05,
            tube: 0.006,
            cone_slope: 2.0,
            max_attraction: 0.01,
            speed_fraction: 1.0,
            capture_tol: 0.008,
            clearance: 0.01,
            capture_yaw_deg: 5.0,
            radius: [0.01, 0.10],
            yaw_perturb_deg: 30.0,
            uniform_share: 0.0,
            phase_before_grasp: 5,
            max_steps: 200,
            hold_steps: 10,
            strategy: Strategy::Object,
            object_latest: 0,
            object_late_share: 0.5,
            on_policy: OnPolicyConfig::default(),
        }
    }
}

/// Accumulates the first failed check, so validation code reads as a list of rules; it also
/// records every rule it checks, which is where the configuration reference's accepted values
/// come from (`Config::rules`), so the reference cannot drift from the validation.
#[derive(Default)]
struct Checker {
    err: Option<ConfigError>,
    rules: Vec<(String, String)>,
}

impl Checker {
    fn fail(&mut self, field: &str, value: String, expected: impl Into<String>) {
        if self.err.is_none() {
            self.err = Some(ConfigError::Invalid {
                field: field.to_string(),
                value,
                expected: expected.into(),
            });
        }
    }

    /// A rule on `field`: recorded, and a failure with `value` unless `ok`.
    fn rule(&mut self, field: &str, ok: bool, value: impl FnOnce() -> String, expected: String) {
        if !ok {
            self.fail(field, value(), expected.clone());
        }
        self.rules.push((field.to_string(), expected));
    }

    /// `lo < v <= hi` (`lo` exclusive) or `lo <= v <= hi`, and finite.
    fn range(&mut self, field: &str, v: f32, lo: f32, hi: f32, lo_exclusive: bool) {
        let ok = v.is_finite() && if lo_exclusive { v > lo } else { v >= lo } && v <= hi;
        let open = if lo_exclusive { "(" } else { "[" };
        let expected = format!("a finite number in {open}{lo}, {hi}]");
        self.rule(field, ok, || format!("{v}"), expected);
    }

    fn positive(&mut self, field: &str, v: f32, hi: f32) {
        self.range(field, v, 0.0, hi, true);
    }

    fn int_range(&mut self, field: &str, v: u32, lo: u32, hi: u32) {
        self.u64_range(field, v.into(), lo.into(), hi.into());
    }

    fn u64_range(&mut self, field: &str, v: u64, lo: u64, hi: u64) {
        let expected = format!("an integer in [{lo}, {hi}]");
        self.rule(field, (lo..=hi).contains(&v), || v.to_string(), expected);
    }
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// The parser's message (position, the offending line, what was expected), followed by the
/// dotted path of the field (a wrong type) or of its table (an unknown field): toml only
/// prints that path when it has no input to quote, so it is taken from a copy without one.
fn parse_message(e: &toml::de::Error) -> String {
    let mut message = e.to_string().trim_end().to_string();
    let mut bare = e.clone();
    bare.set_input(None);
    let path = bare.to_string().lines().find_map(|l| {
        l.strip_prefix("in `")?
            .strip_suffix('`')
            .map(str::to_string)
    });
    if let Some(path) = path.filter(|p| !p.is_empty()) {
        message.push_str(&format!(" (in `{path}`)"));
    }
    message
}

impl Config {
    /// Parses TOML text; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: parse_message(&e),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.display().to_string(),
            error,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The built-in default, or the file if one is given.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::load(p),
            None => Ok(Self::default()),
        }
    }

    /// Canonical TOML text of this configuration (used for hashing and for provenance).
    pub fn to_toml_string(&self) -> String {
        // Serializing plain structs of numbers and arrays cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// Checks every value against its accepted range; the first failure names its field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self.check().err {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Every rule [`Self::validate`] checks, as (dotted field, what it accepts), in checking
    /// order; the numbers in a rule that depends on other fields are this configuration's.
    pub fn rules(&self) -> Vec<(String, String)> {
        self.check().rules
    }

    fn check(&self) -> Checker {
        let mut c = Checker::default();
        let t = &self.task;
        c.int_range("task.horizon", t.horizon, 1, 100_000);
        c.range("task.control_hz", t.control_hz, 1.0, 1000.0, false);
        c.int_range("task.substeps", t.substeps, 1, 100);
        c.int_range("task.solver_iterations", t.solver_iterations, 1, 64);
        c.range("task.gravity", t.gravity, 0.0, 100.0, false);
        c.positive("task.contact_hz", t.contact_hz, 10_000.0);
        c.positive("task.contact_damping", t.contact_damping, 100.0);
        c.positive("task.success_lift", t.success_lift, 1.0);

        let cube = &t.cube;
        c.positive("task.cube.size", cube.size, 0.5);
        c.positive("task.cube.mass", cube.mass, 100.0);
        c.range("task.cube.friction", cube.friction, 0.0, 10.0, false);
        for i in 0..2 {
            c.range(
                &format!("task.cube.area_half[{i}]"),
                cube.area_half[i],
                0.0,
                10.0,
                false,
            );
            c.range(
                &format!("task.cube.area_center[{i}]"),
                cube.area_center[i],
                -10.0,
                10.0,
                false,
            );
        }
        c.range(
            "task.cube.yaw_range_deg",
            cube.yaw_range_deg,
            0.0,
            180.0,
            false,
        );

        let g = &t.gripper;
        for i in 0..3 {
            c.positive(&format!("task.gripper.palm_size[{i}]"), g.palm_size[i], 1.0);
            c.positive(
                &format!("task.gripper.finger_size[{i}]"),
                g.finger_size[i],
                1.0,
            );
        }
        c.positive("task.gripper.finger_mass", g.finger_mass, 10.0);
        c.range("task.gripper.friction", g.friction, 0.0, 10.0, false);
        c.positive("task.gripper.max_opening", g.max_opening, 1.0);
        c.positive("task.gripper.max_force", g.max_force, 10_000.0);
        c.positive("task.gripper.stiffness", g.stiffness, 1e7);
        c.range("task.gripper.damping", g.damping, 0.0, 1e5, false);
        c.positive("task.gripper.opening_rate", g.opening_rate, 1.0);
        c.range(
            "task.gripper.tip_below_ee",
            g.tip_below_ee,
            0.0,
            g.finger_size[2].max(0.0),
            false,
        );
        c.rule(
            "task.gripper.max_opening",
            !(g.max_opening.is_finite() && cube.size.is_finite() && g.max_opening <= cube.size),
            || format!("{}", g.max_opening),
            format!("more than task.cube.size ({}) so the cube fits", cube.size),
        );

        let w = &t.workspace;
        for (i, axis) in AXES.iter().enumerate() {
            let (lo, hi) = (w.min[i], w.max[i]);
            c.range(&format!("task.workspace.min[{i}]"), lo, -10.0, 10.0, false);
            c.range(&format!("task.workspace.max[{i}]"), hi, -10.0, 10.0, false);
            c.rule(
                &format!("task.workspace.max[{i}]"),
                !(lo.is_finite() && hi.is_finite() && lo >= hi),
                || format!("{hi}"),
                format!(
                    "more than task.workspace.min[{i}] ({lo}): the workspace is empty along {axis}"
                ),
            );
            let h = w.home[i];
            c.rule(
                &format!("task.workspace.home[{i}]"),
                h.is_finite() && h >= lo && h <= hi,
                || format!("{h}"),
                format!("a finite number inside the workspace [{lo}, {hi}]"),
            );
        }
        c.range(
            "task.workspace.yaw_limit_deg",
            w.yaw_limit_deg,
            0.0,
            180.0,
            true,
        );
        c.positive("task.workspace.max_step", w.max_step, 1.0);
        c.positive("task.workspace.max_yaw_step_deg", w.max_yaw_step_deg, 180.0);
        c.range(
            "task.workspace.home_yaw_deg",
            w.home_yaw_deg,
            -w.yaw_limit_deg.abs(),
            w.yaw_limit_deg.abs(),
            false,
        );
        // The cube area must lie inside the reachable area, or the task is unsolvable by design.
        for (i, axis) in AXES.iter().take(2).enumerate() {
            let lo = cube.area_center[i] - cube.area_half[i];
            let hi = cube.area_center[i] + cube.area_half[i];
            c.rule(
                &format!("task.cube.area_half[{i}]"),
                !(lo.is_finite() && hi.is_finite() && (lo < w.min[i] || hi > w.max[i])),
                || format!("{}", cube.area_half[i]),
                format!(
                    "a cube area [{lo}, {hi}] along {axis} inside the workspace [{}, {}]",
                    w.min[i], w.max[i]
                ),
            );
        }
        for (i, o) in t.obstacles.iter().enumerate() {
            for k in 0..3 {
                c.range(
                    &format!("task.obstacles[{i}].center[{k}]"),
                    o.center[k],
                    -10.0,
                    10.0,
                    false,
                );
                c.positive(
                    &format!("task.obstacles[{i}].half_extents[{k}]"),
                    o.half_extents[k],
                    10.0,
                );
            }
        }

        let p = &self.planner;
        let order = [
            ("planner.t_pregrasp", p.t_pregrasp),
            ("planner.t_grasp", p.t_grasp),
        ];
        let mut prev = ("the start (step 0)", 0u32);
        for (name, v) in order {
            c.rule(
                name,
                v > prev.1,
                || v.to_string(),
                format!("a step after {} ({})", prev.0, prev.1),
            );
            prev = (name, v);
        }
        // Closing, lifting and holding take some 40 steps after the grasp pose is reached.
        let fit = p.t_grasp.saturating_add(p.hold_steps).saturating_add(40);
        c.rule(
            "planner.t_grasp",
            fit <= t.horizon,
            || p.t_grasp.to_string(),
            format!(
                "t_grasp + hold_steps + 40 ({fit}) within task.horizon ({}): the grasp, lift and \
                 hold must fit",
                t.horizon
            ),
        );
        c.positive("planner.pregrasp_above", p.pregrasp_above, 1.0);
        c.positive("planner.lift_above", p.lift_above, 1.0);
        c.range("planner.squeeze", p.squeeze, 0.0, cube.size, true);
        c.positive("planner.lift_start_fraction", p.lift_start_fraction, 1.0);
        c.range("planner.w_acc", p.w_acc as f32, 0.0, 1e6, true);
        c.range("planner.w_vel", p.w_vel as f32, 0.0, 1e6, false);
        c.range("planner.w_jerk", p.w_jerk as f32, 0.0, 1e6, false);
        c.positive("planner.yaw_scale", p.yaw_scale as f32, 10.0);
        c.range("planner.margin", p.margin, 0.0, 0.1, false);
        c.positive("planner.speed_fraction", p.speed_fraction, 1.0);
        c.int_range("planner.penalty_rounds", p.penalty_rounds, 1, 20);
        c.int_range("planner.gn_iterations", p.gn_iterations, 1, 200);

        let f = &self.field;
        c.range("field.alpha", f.alpha, 0.0, 1000.0, true);
        c.rule(
            "field.alpha",
            !(f.alpha.is_finite() && f.alpha * t.control_dt() > 1.0),
            || format!("{}", f.alpha),
            format!(
                "at most task.control_hz ({}) so a step never overshoots",
                t.control_hz
            ),
        );
        c.positive("field.yaw_scale", f.yaw_scale, 10.0);
        c.range("field.tube", f.tube, 0.0, 0.5, false);
        c.range("field.cone_slope", f.cone_slope, 0.0, 100.0, false);
        c.positive("field.max_attraction", f.max_attraction, 1.0);
        c.positive("field.speed_fraction", f.speed_fraction, 1.0);
        c.positive("field.capture_tol", f.capture_tol, 1.0);
        c.range("field.clearance", f.clearance, 0.0, 0.1, false);
        c.positive("field.capture_yaw_deg", f.capture_yaw_deg, 180.0);
        c.range("field.radius[0]", f.radius[0], 0.0, 1.0, false);
        c.range(
            "field.radius[1]",
            f.radius[1],
            f.radius[0].max(0.0),
            1.0,
            false,
        );
        c.range(
            "field.yaw_perturb_deg",
            f.yaw_perturb_deg,
            0.0,
            180.0,
            false,
        );
        c.range("field.uniform_share", f.uniform_share, 0.0, 1.0, false);
        c.int_range(
            "field.phase_before_grasp",
            f.phase_before_grasp,
            1,
            self.planner.t_grasp.max(1),
        );
        c.int_range("field.max_steps", f.max_steps, 1, 100_000);
        c.int_range("field.hold_steps", f.hold_steps, 0, 10_000);
        let latest = format!("0 (the lift start) or an integer in [1, {}]", t.horizon);
        let ok = f.object_latest == 0 || (1..=t.horizon).contains(&f.object_latest);
        c.rule(
            "field.object_latest",
            ok,
            || f.object_latest.to_string(),
            latest,
        );
        c.range(
            "field.object_late_share",
            f.object_late_share,
            0.0,
            1.0,
            false,
        );
        c.int_range("field.on_policy.rounds", f.on_policy.rounds, 1, 100);
        c.range("field.on_policy.beta", f.on_policy.beta, 0.0, 1.0, false);
        c.int_range("field.on_policy.epochs", f.on_policy.epochs, 1, 10_000);
        let d = &self.dataset;
        c.u64_range("dataset.demos", d.demos, 1, 1_000_000);
        c.u64_range("dataset.rollouts", d.rollouts, 0, 10_000_000);
        c.u64_range("dataset.rnd_demos", d.rnd_demos, 1, 1_000_000);
        c.int_range("dataset.cameras.width", d.cameras.width, 8, 1024);
        c.int_range("dataset.cameras.height", d.cameras.height, 8, 1024);
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(text: &str) -> String {
        match Config::from_toml_str(text, "<test>") {
            Err(ConfigError::Invalid { field, .. }) => field,
            other => panic!("expected Invalid, got {other:?}"),
        }
    }

    #[test]
    fn default_is_valid_and_round_trips() {
        let d = Config::default();
        d.validate().expect("default valid");
        let back = Config::from_toml_str(&d.to_toml_string(), "<rt>").expect("round trip");
        assert_eq!(back, d);
        assert_eq!(Config::from_toml_str("", "<empty>").expect("empty"), d);
    }

    /// A dataset's recorded config is read back (augment, shard manifests, serve): a share of 0
    /// set against the default of 0.5 must survive the trip, so it is never left out as "zero".
    #[test]
    fn object_late_share_zero_round_trips_against_a_nonzero_default() {
        assert!(Config::default().field.object_late_share > 0.0);
        let c = Config::from_toml_str("[field]\nobject_late_share = 0.0\n", "<t>").expect("parse");
        assert_eq!(c.field.object_late_share, 0.0);
        let back = Config::from_toml_str(&c.to_toml_string(), "<rt>").expect("round trip");
        assert_eq!(back.field.object_late_share, 0.0);
    }

    #[test]
    fn each_bad_value_names_its_field() {
        assert_eq!(field_of("[task.cube]\nmass = -1.0"), "task.cube.mass");
        assert_eq!(field_of("[task.cube]\nsize = 0.0"), "task.cube.size");
        assert_eq!(field_of("[task.cube]\nmass = nan"), "task.cube.mass");
        assert_eq!(
            field_of("[task.gripper]\nmax_force = inf"),
            "task.gripper.max_force"
        );
        assert_eq!(field_of("[task]\ncontrol_hz = 0.0"), "task.control_hz");
        assert_eq!(
            field_of("[task.workspace]\nmin = [0.3, -0.25, 0.02]"),
            "task.workspace.max[0]"
        );
        assert_eq!(
            field_of("[task.cube]\narea_half = [0.5, 0.1]"),
            "task.cube.area_half[0]"
        );
    }

    #[test]
    fn unknown_and_mistyped_fields_are_parse_errors() {
        for text in ["[task]\nbogus = 1", "[task]\nhorizon = \"long\"", "[task"] {
            assert!(matches!(
                Config::from_toml_str(text, "<t>"),
                Err(ConfigError::Parse { .. })
            ));
        }
        let msg = Config::from_toml_str("[task.cube]\nmas = 1.0", "<t>")
            .expect_err("unknown")
            .to_string();
        assert!(msg.contains("mas"), "{msg}");
        let msg = Config::from_toml_str("[task.cube]\nmass = \"heavy\"", "<t>")
            .expect_err("wrong type")
            .to_string();
        assert!(
            msg.contains("invalid type") && msg.contains("(in `task.cube.mass`)"),
            "{msg}"
        );
    }
}
