//! What `vfaug reproduce` is asked to run.

/// Options of `vfaug reproduce`.
#[derive(Debug, Clone)]
pub struct ReproduceOptions {
    /// Which study: the paper's Table I, or the sampling-strategy study (equal-budget table,
    /// data-efficiency curve, field ablations).
    pub study: Study,
    /// A small smoke version (small datasets, few epochs and episodes).
    pub quick: bool,
    /// Really-perturbed episodes wanted per cell: the training seeds of an arm hold them
    /// together (default 300 for MLP, 100 for DP; a single model's cell, as in the sampling
    /// study's curve, 300); 5 with --quick.
    pub min_perturbed: Option<u64>,
    /// Episodes per cell and training seed at most (default 600 for MLP, 300 for DP).
    pub max_episodes: Option<u64>,
    /// Sampling study: skip the field ablations.
    pub no_ablations: bool,
    /// Sampling study: the arms a Diffusion Policy is trained on (default: all of them).
    pub dp_arms: Option<Vec<String>>,
    /// Output directory (datasets, models, results.json, table1.png).
    pub out: std::path::PathBuf,
    /// Episodes per cell and training seed, exactly (Table I: instead of running each cell to
    /// its really-perturbed budget; DP curve: default 50, 4 with --quick).
    pub episodes: Option<u64>,
    /// MLP training epochs (default 40; 5 with --quick).
    pub epochs: Option<usize>,
    /// Diffusion Policy training epochs (default 15; 2 with --quick).
    pub dp_epochs: Option<usize>,
    /// MLP optimizer steps, the same for every dataset or arm.
    pub steps: Option<usize>,
    /// Diffusion Policy optimizer steps, the same for every dataset or arm.
    pub dp_steps: Option<usize>,
    /// Training seeds per policy and dataset or arm.
    pub seeds: Option<u64>,
    /// Diffusion Policy: network and training choices.
    pub dp: crate::train::DpChoice,
    /// Policy classes to train and evaluate (comma-separated).
    pub policies: Vec<crate::train::PolicyClass>,
    /// Table I: keep the checkpoints an earlier run left in `out` where they were trained as
    /// this run would train them ([`crate::train::reuse`]).
    pub reuse_models: bool,
    /// Worker pool options.
    pub pool: crate::exec::Placement,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

impl ReproduceOptions {
    /// The configuration of `--config`, with the small datasets of `--quick` (20 demos, 50
    /// recoveries, 70 random-start demos), validated.
    pub(crate) fn config(&self) -> crate::Result<vfaug_protocol::Config> {
        let mut cfg = self.run.cfg.clone();
        if self.quick {
            cfg.dataset.demos = 20;
            cfg.dataset.rollouts = 50;
            cfg.dataset.rnd_demos = 70;
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// A study's start, once its options are checked: `--out` created and the executor
    /// started for `cfg`.
    pub(crate) fn start(
        &self,
        cfg: &vfaug_protocol::Config,
    ) -> crate::Result<Box<dyn crate::exec::Executor>> {
        use crate::Context;
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        self.pool.executor(cfg)
    }
}

/// The studies `vfaug reproduce` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Study {
    /// The paper's Table I: w/o aug, w/ aug, rnd × MLP, DP at t = 0, 30, 70.
    Table1,
    /// Perturbation-sampling strategies at an equal budget, the data-efficiency curve and the
    /// field ablations, on really-perturbed episodes and event triggers.
    Sampling,
    /// Learning curves of the Diffusion Policy's denoisers, history jumps and action horizons.
    DpCurve,
}

pub(crate) use crate::train::Budget;
