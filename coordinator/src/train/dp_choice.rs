//! How a Diffusion Policy is built and trained here: the choices behind its defaults, measured
//! by the learning curves (`vfaug reproduce --study dp-curve`, `docs/policies.md`).

use vfaug_policy::{DenoiserKind, DpSpec, HistoryJump};
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

/// How a Diffusion Policy is built and trained: the choices its learning curves measure
/// (`vfaug reproduce --study dp-curve`, `docs/policies.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DpChoice {
    /// The denoiser network.
    pub denoiser: DenoiserKind,
    /// Actions of a 16-action chunk executed before planning again.
    pub action_horizon: usize,
    /// Share of training windows whose history holds a cube re-placement (0: none).
    pub history_jump: f64,
    /// Re-plan from the current observation alone when the cube jumps by this much more than
    /// the end effector in one step (m; 0: never). An inference setting, kept in the sidecar.
    pub replan_jump: f32,
}

impl Default for DpChoice {
    /// The residual MLP with history jumps on a tenth of the windows, re-planning after every
    /// action: on this CPU it trains ~12× faster a step than the U-Net; without jumps the
    /// Diffusion Policy never recovers from a re-placement at the grasp (0/24 really perturbed,
    /// against 19/27 with them); horizon 4 recovers more than 8 on the same weights under every
    /// trigger, and horizon 1 more than 4 (on held-out episodes, Table I's weights: 596/598
    /// against 587/599 under the three triggers; `docs/policies.md`), at 4× the planning.
    fn default() -> Self {
        Self {
            denoiser: DenoiserKind::Resmlp,
            action_horizon: 1,
            history_jump: 0.1,
            replan_jump: 0.0,
        }
    }
}

impl DpChoice {
    /// As recorded in results files.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "denoiser": self.denoiser.name(),
            "action_horizon": self.action_horizon,
            "history_jump": self.history_jump,
            "replan_jump": self.replan_jump,
        })
    }

    /// The network of this choice for the task's observations and actions.
    pub fn spec(&self, obs_horizon: usize) -> DpSpec {
        DpSpec {
            obs_horizon,
            action_horizon: self.action_horizon,
            denoiser: self.denoiser,
            replan_jump: self.replan_jump,
            ..DpSpec::new(OBS_DIM, ACTION_DIM)
        }
    }

    /// The history jumps of this choice: the older observations see the cube's pose of another
    /// row, and the cube relative to their own end effector.
    pub fn jump(&self) -> Option<HistoryJump> {
        if self.history_jump <= 0.0 {
            return None;
        }
        let (cube, quat, rel, ee) = (
            obs_field("cube_pos"),
            obs_field("cube_quat"),
            obs_field("cube_rel_ee"),
            obs_field("ee_pos"),
        );
        Some(HistoryJump {
            prob: self.history_jump,
            take: cube.clone().chain(quat).collect(),
            relative: rel.zip(cube).zip(ee).map(|((d, c), e)| [d, c, e]).collect(),
        })
    }
}

/// The observation floats of the layout's field `name` (empty if there is none).
fn obs_field(name: &str) -> std::ops::Range<usize> {
    vfaug_protocol::layout::Observation::FIELDS
        .iter()
        .find(|f| f.0 == name)
        .map_or(0..0, |f| f.1..f.1 + f.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn history_jumps_move_the_cube_and_recompute_it_relative_to_the_end_effector() {
        let j = DpChoice {
            history_jump: 0.25,
            ..Default::default()
        }
        .jump()
        .expect("a jump");
        // Layout v2: ee_pos 0..3, cube_pos 6..9, cube_quat 9..13, cube_rel_ee 13..16.
        assert_eq!(j.take, (6..13).collect::<Vec<_>>());
        assert_eq!(j.relative, vec![[13, 6, 0], [14, 7, 1], [15, 8, 2]]);
        assert_eq!(j.prob, 0.25);
        j.validate(OBS_DIM).expect("inside the observation");
        let none = DpChoice {
            history_jump: 0.0,
            ..Default::default()
        };
        assert!(none.jump().is_none());
    }
}
