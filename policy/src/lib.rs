//! Policies trained on vfaug datasets (burn 0.22 on the flex CPU backend).
//!
//! Two policy classes, as in the paper: an MLP behaviour-cloning policy ([`mlp`]) and a
//! low-dimensional Diffusion Policy ([`diffusion`]). Both normalize with min-max ranges fitted on
//! the training set and saved with the model, and both checkpoint as safetensors plus a JSON
//! sidecar that loading validates ([`Policy::load`] dispatches on the sidecar's `policy`).
//!
//! Flat layouts come from `vfaug-protocol` through the caller: this crate only sees rows of
//! `obs_dim` and `act_dim` floats, so it stays a leaf.

use burn::module::Module;
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore, SafetensorsStoreError};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod diffusion;
pub mod mlp;

pub use diffusion::{
    Denoiser, DenoiserKind, DpPolicy, DpSidecar, DpSpec, Snapshots, train_dp, train_dp_snapshots,
};
pub use mlp::{Mlp, MlpPolicy, MlpSpec, Sidecar, train_mlp};

/// Version of the checkpoint format (sidecar + tensor names).
pub const CHECKPOINT_VERSION: u32 = 1;

/// Errors of training and checkpoints.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A file could not be read or written.
    #[error("{path}: {detail}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        detail: String,
    },
    /// A checkpoint does not fit this build or its own sidecar.
    #[error("invalid checkpoint {path}: {detail}")]
    Checkpoint {
        /// The directory.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// The training data is unusable.
    #[error("training data: {0}")]
    Data(String),
}

/// Per-dimension min-max normalization to [−1, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MinMax {
    /// Minimum per dimension.
    pub min: Vec<f32>,
    /// Maximum per dimension.
    pub max: Vec<f32>,
}

impl MinMax {
    /// Fits the ranges of `rows` (each of `dim` floats).
    pub fn fit(rows: &[f32], dim: usize) -> Self {
        let mut min = vec![f32::INFINITY; dim];
        let mut max = vec![f32::NEG_INFINITY; dim];
        for r in rows.chunks_exact(dim) {
            for (d, v) in r.iter().enumerate() {
                min[d] = min[d].min(*v);
                max[d] = max[d].max(*v);
            }
        }
        Self { min, max }
    }

    fn scale(&self, d: usize) -> f32 {
        // A constant dimension maps to 0 instead of dividing by zero.
        let r = self.max[d] - self.min[d];
        if r > 1e-8 { r } else { 1.0 }
    }

    /// To [−1, 1].
    pub fn normalize(&self, rows: &mut [f32]) {
        let dim = self.min.len();
        for r in rows.chunks_exact_mut(dim) {
            for (d, v) in r.iter_mut().enumerate() {
                *v = 2.0 * (*v - self.min[d]) / self.scale(d) - 1.0;
            }
        }
    }

    /// Back from [−1, 1].
    pub fn denormalize(&self, rows: &mut [f32]) {
        let dim = self.min.len();
        for r in rows.chunks_exact_mut(dim) {
            for (d, v) in r.iter_mut().enumerate() {
                *v = (*v + 1.0) * 0.5 * self.scale(d) + self.min[d];
            }
        }
    }
}

/// Behaviour-cloning samples: flat observation and action rows, episode after episode.
#[derive(Debug, Clone, Default)]
pub struct Samples {
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// `n × obs_dim` floats.
    pub obs: Vec<f32>,
    /// `n × act_dim` floats.
    pub act: Vec<f32>,
    /// Exclusive end row of each episode, ascending; empty means one episode of all rows. The
    /// Diffusion Policy's windows never cross an episode edge (they are padded at it instead).
    pub episode_ends: Vec<usize>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.act.len() / self.act_dim.max(1)
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `(start, end)` row ranges of the episodes.
    pub fn episodes(&self) -> Vec<(usize, usize)> {
        if self.episode_ends.is_empty() {
            return vec![(0, self.len())];
        }
        let mut start = 0;
        let mut out = Vec::with_capacity(self.episode_ends.len());
        for &e in &self.episode_ends {
            out.push((start, e));
            start = e;
        }
        out
    }

    /// Checks the sizes and episode ends against the rows.
    pub fn check(&self) -> Result<(), PolicyError> {
        let n = self.len();
        if self.obs_dim == 0 || self.act_dim == 0 || n == 0 || self.obs.len() != n * self.obs_dim {
            return Err(PolicyError::Data(format!(
                "{} observation floats and {} action floats do not make rows of {}→{}",
                self.obs.len(),
                self.act.len(),
                self.obs_dim,
                self.act_dim
            )));
        }
        let mut prev = 0;
        for &e in &self.episode_ends {
            if e <= prev || e > n {
                return Err(PolicyError::Data(format!(
                    "episode end {e} after {prev} is out of order or past the {n} rows"
                )));
            }
            prev = e;
        }
        if !self.episode_ends.is_empty() && prev != n {
            return Err(PolicyError::Data(format!(
                "the last episode ends at {prev}, not at the last row ({n})"
            )));
        }
        Ok(())
    }
}

/// Training settings (both policy classes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSpec {
    /// Passes over the data (ignored when `steps` is set).
    pub epochs: usize,
    /// Optimizer steps in all, if set: the budget arms of one comparison share, whatever their
    /// data size (the last pass over the data is cut short).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<usize>,
    /// Samples per step.
    pub batch: usize,
    /// Peak learning rate (cosine-annealed to 1 % over the run).
    pub lr: f64,
    /// AdamW weight decay.
    pub weight_decay: f32,
    /// Seed of initialisation and shuffling.
    pub seed: u64,
    /// Diffusion Policy: windows whose history holds an object re-placement.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history_jump: Option<HistoryJump>,
}

/// Training windows whose observation history holds a jump of the object, as an evaluation's
/// re-placement produces: with probability `prob` a window's older observations (all but the
/// current one) see the object where a random other row of the data has it. The action labels
/// stay those of the current state, which already shows the object at its new place; so the
/// policy learns to act on where the object is, not on where it was.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryJump {
    /// Fraction of windows that get a jump.
    pub prob: f64,
    /// Observation dimensions taken from the other row (the object's pose).
    pub take: Vec<usize>,
    /// `[dst, a, b]`: dimension `dst` recomputed as `other[a] − own[b]` (the object relative to
    /// the end effector, with the jumped object and the window's own end effector).
    pub relative: Vec<[usize; 3]>,
}

impl HistoryJump {
    /// Checks the probability and that every dimension is below `obs_dim`.
    pub fn validate(&self, obs_dim: usize) -> Result<(), PolicyError> {
        if !(0.0..=1.0).contains(&self.prob) {
            return Err(PolicyError::Data(format!(
                "history_jump.prob {} must be in [0, 1]",
                self.prob
            )));
        }
        let dims = self.take.iter().chain(self.relative.iter().flatten());
        if let Some(d) = dims.into_iter().find(|d| **d >= obs_dim) {
            return Err(PolicyError::Data(format!(
                "history_jump dimension {d} is outside the {obs_dim}-float observation"
            )));
        }
        Ok(())
    }
}

impl TrainSpec {
    /// Optimizer steps and passes over `n` samples this spec runs: `steps` if set (the last
    /// pass cut short), else `epochs` full passes.
    pub fn schedule(&self, n: usize) -> (usize, usize) {
        let per_epoch = n.div_ceil(self.batch.clamp(1, n.max(1))).max(1);
        match self.steps {
            Some(s) => (s.max(1), s.max(1).div_ceil(per_epoch)),
            None => ((per_epoch * self.epochs).max(1), self.epochs),
        }
    }
}

impl Default for TrainSpec {
    fn default() -> Self {
        Self {
            epochs: 40,
            steps: None,
            batch: 256,
            lr: 1e-3,
            weight_decay: 1e-4,
            seed: 0,
            history_jump: None,
        }
    }
}

/// What training reported.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainStats {
    /// Mean training loss per epoch.
    pub epoch_loss: Vec<f64>,
    /// Seconds per epoch.
    pub epoch_seconds: Vec<f64>,
    /// Samples trained on.
    pub samples: usize,
    /// Optimizer steps run.
    #[serde(default)]
    pub steps: usize,
}

/// burn's seed is one global generator: concurrent trainings must seed and initialise under this
/// lock, or their initial weights would depend on thread timing. Nothing after initialisation
/// draws from it (batch order and diffusion noise come from [`SplitMix`]).
pub(crate) static INIT_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Draws every parameter of `m` now. burn initialises a parameter lazily, at its first use: left
/// to the first forward pass, the draw would happen outside [`INIT_LOCK`], from a generator that
/// a concurrent training may have re-seeded (this made Diffusion Policies trained beside other
/// trainings differ from run to run).
pub(crate) fn init_now<M: Module>(m: &M) {
    struct Touch;
    impl burn::module::ModuleVisitor for Touch {
        fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
            let _ = p.val();
        }
    }
    m.visit(&mut Touch);
}

/// Small deterministic generator (SplitMix64): shuffling and diffusion noise from seeds alone.
#[derive(Debug, Clone)]
pub(crate) struct SplitMix(u64);

impl SplitMix {
    pub(crate) fn new(seed: u64, stream: u64) -> Self {
        Self(seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15))
    }
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in (0, 1].
    pub(crate) fn unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }
    /// Standard normal (Box–Muller; one of the pair is dropped to keep the stream simple).
    pub(crate) fn normal(&mut self) -> f32 {
        let (u, v) = (self.unit(), self.unit());
        ((-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()) as f32
    }
}

/// Training order of an epoch, from the seed alone.
pub(crate) fn shuffle(idx: &mut [usize], seed: u64, epoch: u64) {
    let mut r = SplitMix::new(seed, epoch);
    for i in (1..idx.len()).rev() {
        let j = (r.next_u64() % (i as u64 + 1)) as usize;
        idx.swap(i, j);
    }
}

pub(crate) fn gather(rows: &[f32], dim: usize, idx: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * dim);
    for &i in idx {
        out.extend_from_slice(&rows[i * dim..(i + 1) * dim]);
    }
    out
}

/// Cosine schedule from `lr` to `lr / 100` over `total` steps.
pub(crate) fn cosine_lr(lr: f64, step: usize, total: usize) -> f64 {
    let u = step as f64 / total.max(1) as f64;
    lr * (0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * u).cos()))
}

pub(crate) fn scalar(t: &Tensor<1>) -> f64 {
    t.to_data()
        .as_slice::<f32>()
        .ok()
        .and_then(|s| s.first().copied())
        .unwrap_or(f32::NAN) as f64
}

pub(crate) fn to_vec(t: Tensor<3>) -> Vec<f32> {
    t.into_data()
        .as_slice::<f32>()
        .map(|v| v.to_vec())
        .unwrap_or_default()
}

fn io_err(p: &Path, e: &dyn std::fmt::Display) -> PolicyError {
    PolicyError::Io {
        path: p.display().to_string(),
        detail: e.to_string(),
    }
}

/// Writes `dir/model.safetensors` and `dir/policy.json` (temporary names, then renamed).
pub(crate) fn save_checkpoint<M: Module + ModuleSnapshot, S: Serialize>(
    dir: &Path,
    model: &M,
    sidecar: &S,
) -> Result<(), PolicyError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, &e))?;
    let tmp = dir.join(".model.safetensors.tmp");
    let side_tmp = dir.join(".policy.json.tmp");
    let r = (|| {
        // One metadata entry: burn keeps its default three in a HashMap, whose order changed
        // from save to save, so the same weights gave files with different hashes.
        let mut store = SafetensorsStore::from_file(&tmp)
            .clear_metadata()
            .metadata("producer", "burn 0.22.1 (vfaug-policy)");
        model
            .save_into(&mut store)
            .map_err(|e| io_err(&dir.join("model.safetensors"), &format!("writing: {e}")))?;
        let json = serde_json::to_string_pretty(sidecar).map_err(|e| io_err(dir, &e))?;
        std::fs::write(&side_tmp, json).map_err(|e| io_err(&side_tmp, &e))?;
        std::fs::rename(&tmp, dir.join("model.safetensors")).map_err(|e| io_err(&tmp, &e))?;
        std::fs::rename(&side_tmp, dir.join("policy.json")).map_err(|e| io_err(&side_tmp, &e))
    })();
    if r.is_err() {
        // A failed save (a full disk, say) leaves no partial temporary behind.
        let _ = std::fs::remove_file(&tmp);
        let _ = std::fs::remove_file(&side_tmp);
    }
    r
}

pub(crate) fn bad_checkpoint(dir: &Path, detail: String) -> PolicyError {
    PolicyError::Checkpoint {
        path: dir.display().to_string(),
        detail,
    }
}

/// The sidecar of `dir`, with its version, policy class and layout checked.
pub(crate) fn read_sidecar<S: serde::de::DeserializeOwned>(
    dir: &Path,
    policy: &str,
    layout_version: u32,
) -> Result<S, PolicyError> {
    let side = dir.join("policy.json");
    let text = std::fs::read_to_string(&side).map_err(|e| io_err(&side, &e))?;
    let head: SidecarHead = serde_json::from_str(&text)
        .map_err(|e| bad_checkpoint(dir, format!("policy.json: {e}")))?;
    if head.version != CHECKPOINT_VERSION {
        return Err(bad_checkpoint(
            dir,
            format!(
                "checkpoint version {}, this build reads {CHECKPOINT_VERSION}",
                head.version
            ),
        ));
    }
    if head.layout_version != layout_version {
        return Err(bad_checkpoint(
            dir,
            format!(
                "observation/action layout v{}, this build has v{layout_version}",
                head.layout_version
            ),
        ));
    }
    if head.policy != policy {
        return Err(bad_checkpoint(
            dir,
            format!("policy {:?} is not {policy:?}", head.policy),
        ));
    }
    serde_json::from_str(&text).map_err(|e| bad_checkpoint(dir, format!("policy.json: {e}")))
}

/// Loads `dir/model.safetensors` into `model`, requiring every tensor to match.
pub(crate) fn load_weights<M: Module + ModuleSnapshot>(
    dir: &Path,
    model: &mut M,
) -> Result<(), PolicyError> {
    let weights = dir.join("model.safetensors");
    if !weights.exists() {
        return Err(bad_checkpoint(dir, "model.safetensors is missing".into()));
    }
    let mut store = SafetensorsStore::from_file(&weights);
    let r = model.load_from(&mut store).map_err(|e| {
        // burn lists every mismatching tensor; the first few say what is wrong.
        let mut d = e.to_string();
        if d.len() > 400 {
            let cut = (0..=400)
                .rev()
                .find(|i| d.is_char_boundary(*i))
                .unwrap_or(0);
            d.truncate(cut);
            d.push_str(" …");
        }
        let what = match e {
            // The file itself does not parse: cut short or damaged, not a shape mismatch.
            SafetensorsStoreError::Safetensors(_) | SafetensorsStoreError::Io(_) => {
                "model.safetensors is not a readable safetensors file (truncated or corrupted)"
            }
            _ => "model.safetensors does not match the architecture",
        };
        bad_checkpoint(dir, format!("{what}: {d}"))
    })?;
    if !r.errors.is_empty() || !r.missing.is_empty() {
        return Err(bad_checkpoint(
            dir,
            format!(
                "model.safetensors does not match the architecture: {:?} {:?}",
                r.errors, r.missing
            ),
        ));
    }
    Ok(())
}

/// The fields every sidecar starts with.
#[derive(Debug, Deserialize)]
struct SidecarHead {
    version: u32,
    policy: String,
    layout_version: u32,
}

/// A trained policy of either class.
#[derive(Debug)]
pub enum Policy {
    /// The MLP.
    Mlp(Box<MlpPolicy>),
    /// The Diffusion Policy.
    Dp(Box<DpPolicy>),
}

impl Policy {
    /// Loads the checkpoint in `dir`, whichever class its sidecar names.
    pub fn load(dir: &Path, layout_version: u32) -> Result<Self, PolicyError> {
        let side = dir.join("policy.json");
        let text = std::fs::read_to_string(&side).map_err(|e| io_err(&side, &e))?;
        let head: SidecarHead = serde_json::from_str(&text)
            .map_err(|e| bad_checkpoint(dir, format!("policy.json: {e}")))?;
        match head.policy.as_str() {
            "mlp" => Ok(Self::Mlp(Box::new(MlpPolicy::load(dir, layout_version)?))),
            "dp" => Ok(Self::Dp(Box::new(DpPolicy::load(dir, layout_version)?))),
            other => Err(bad_checkpoint(
                dir,
                format!("policy {other:?}: expected \"mlp\" or \"dp\""),
            )),
        }
    }

    /// `(observation, action)` sizes it was trained on.
    pub fn dims(&self) -> (usize, usize) {
        match self {
            Self::Mlp(m) => (m.sidecar.mlp.obs_dim, m.sidecar.mlp.act_dim),
            Self::Dp(d) => (d.sidecar.dp.obs_dim, d.sidecar.dp.act_dim),
        }
    }

    /// The class name ("mlp" or "dp").
    pub fn class(&self) -> &'static str {
        match self {
            Self::Mlp(_) => "mlp",
            Self::Dp(_) => "dp",
        }
    }
}
