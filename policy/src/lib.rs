//! Policies trained on vfaug datasets (burn 0.22 on the flex CPU backend).
//!
//! Now: min-max normalization saved with the model, and an MLP behaviour-cloning policy
//! (observation → action, MSE, AdamW with a cosine schedule), with safetensors checkpoints and a
//! JSON sidecar that loading validates. The Diffusion Policy is the next step (see the issue).
//!
//! Flat layouts come from `vfaug-protocol` through the caller: this crate only sees rows of
//! `obs_dim` and `act_dim` floats, so it stays a leaf.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig, Relu};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};
use std::path::Path;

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

/// Behaviour-cloning samples: flat observation and action rows.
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
}

/// MLP architecture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpSpec {
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// Hidden width.
    pub hidden: usize,
    /// Hidden layers.
    pub layers: usize,
}

/// The MLP: `layers` hidden ReLU layers of width `hidden`, then a linear head.
#[derive(Module, Debug)]
pub struct Mlp {
    hidden: Vec<Linear>,
    head: Linear,
    act: Relu,
}

impl Mlp {
    /// A freshly initialised MLP on `device`.
    pub fn new(spec: &MlpSpec, device: &Device) -> Self {
        let mut hidden = Vec::new();
        let mut input = spec.obs_dim;
        for _ in 0..spec.layers {
            hidden.push(LinearConfig::new(input, spec.hidden).init(device));
            input = spec.hidden;
        }
        Self {
            hidden,
            head: LinearConfig::new(input, spec.act_dim).init(device),
            act: Relu::new(),
        }
    }

    /// Normalized observations `[batch, obs]` → normalized actions `[batch, act]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mut h = x;
        for l in &self.hidden {
            h = self.act.forward(l.forward(h));
        }
        self.head.forward(h)
    }
}

/// Training settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSpec {
    /// Passes over the data.
    pub epochs: usize,
    /// Samples per step.
    pub batch: usize,
    /// Peak learning rate (cosine-annealed to 1 % over the run).
    pub lr: f64,
    /// AdamW weight decay.
    pub weight_decay: f32,
    /// Seed of initialisation and shuffling.
    pub seed: u64,
}

impl Default for TrainSpec {
    fn default() -> Self {
        Self {
            epochs: 40,
            batch: 256,
            lr: 1e-3,
            weight_decay: 1e-4,
            seed: 0,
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
}

/// The JSON sidecar of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    /// [`CHECKPOINT_VERSION`].
    pub version: u32,
    /// Policy class ("mlp").
    pub policy: String,
    /// Architecture.
    pub mlp: MlpSpec,
    /// Observation normalization.
    pub obs_norm: MinMax,
    /// Action normalization.
    pub act_norm: MinMax,
    /// Training settings.
    pub train: TrainSpec,
    /// Training statistics.
    pub stats: TrainStats,
    /// SHA-256 of the dataset trained on.
    pub dataset_sha256: String,
    /// Layout version of the observations and actions.
    pub layout_version: u32,
}

/// A trained MLP policy, ready for inference on the flex CPU device.
#[derive(Debug)]
pub struct MlpPolicy {
    model: Mlp,
    device: Device,
    /// Its sidecar (normalization, provenance).
    pub sidecar: Sidecar,
}

/// Small deterministic shuffler (SplitMix64): training order from the seed alone.
fn shuffle(idx: &mut [usize], seed: u64, epoch: u64) {
    let mut x = seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut next = || {
        x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    for i in (1..idx.len()).rev() {
        let j = (next() % (i as u64 + 1)) as usize;
        idx.swap(i, j);
    }
}

fn gather(rows: &[f32], dim: usize, idx: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(idx.len() * dim);
    for &i in idx {
        out.extend_from_slice(&rows[i * dim..(i + 1) * dim]);
    }
    out
}

/// Trains an MLP on `data`; `on_epoch(epoch, mean loss)` reports progress.
pub fn train_mlp(
    data: &Samples,
    spec: MlpSpec,
    train: TrainSpec,
    dataset_sha256: &str,
    layout_version: u32,
    mut on_step: impl FnMut(usize, usize, f64),
) -> Result<MlpPolicy, PolicyError> {
    if data.is_empty() || spec.obs_dim != data.obs_dim || spec.act_dim != data.act_dim {
        return Err(PolicyError::Data(format!(
            "{} samples of {}→{} floats for an MLP of {}→{}",
            data.len(),
            data.obs_dim,
            data.act_dim,
            spec.obs_dim,
            spec.act_dim
        )));
    }
    let obs_norm = MinMax::fit(&data.obs, data.obs_dim);
    let act_norm = MinMax::fit(&data.act, data.act_dim);
    let mut obs = data.obs.clone();
    let mut act = data.act.clone();
    obs_norm.normalize(&mut obs);
    act_norm.normalize(&mut act);

    let device = Device::flex().autodiff();
    device.seed(train.seed);
    let mut model = Mlp::new(&spec, &device);
    let mut optim = AdamWConfig::new()
        .with_weight_decay(train.weight_decay)
        .init();
    let n = data.len();
    let batch = train.batch.clamp(1, n);
    let steps_per_epoch = n.div_ceil(batch);
    let total = (steps_per_epoch * train.epochs).max(1);
    let mut stats = TrainStats {
        samples: n,
        ..Default::default()
    };
    let mut idx: Vec<usize> = (0..n).collect();
    let mut step = 0usize;
    for epoch in 0..train.epochs {
        let t0 = std::time::Instant::now();
        shuffle(&mut idx, train.seed, epoch as u64);
        let mut sum = 0.0f64;
        for b in idx.chunks(batch) {
            let x = Tensor::<2>::from_data(
                TensorData::new(gather(&obs, data.obs_dim, b), [b.len(), data.obs_dim]),
                &device,
            );
            let y = Tensor::<2>::from_data(
                TensorData::new(gather(&act, data.act_dim, b), [b.len(), data.act_dim]),
                &device,
            );
            let pred = model.forward(x);
            let loss = (pred - y).powf_scalar(2.0).mean();
            let lval = scalar(&loss);
            sum += lval * b.len() as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            // Cosine from lr to lr/100.
            let u = step as f64 / total as f64;
            let lr = train.lr * (0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * u).cos()));
            model = optim.step(lr, model, grads);
            step += 1;
            on_step(epoch, step, lval);
        }
        stats.epoch_loss.push(sum / n as f64);
        stats.epoch_seconds.push(t0.elapsed().as_secs_f64());
    }
    let inference = Device::flex();
    let model = model.valid().to_device(&inference);
    Ok(MlpPolicy {
        model,
        device: inference,
        sidecar: Sidecar {
            version: CHECKPOINT_VERSION,
            policy: "mlp".into(),
            mlp: spec,
            obs_norm,
            act_norm,
            train,
            stats,
            dataset_sha256: dataset_sha256.to_string(),
            layout_version,
        },
    })
}

fn scalar(t: &Tensor<1>) -> f64 {
    t.to_data()
        .as_slice::<f32>()
        .ok()
        .and_then(|s| s.first().copied())
        .unwrap_or(f32::NAN) as f64
}

impl MlpPolicy {
    /// Actions for a batch of raw observations (`n × obs_dim`), raw units out.
    pub fn act_batch(&self, obs: &[f32]) -> Vec<f32> {
        let s = &self.sidecar.mlp;
        let n = obs.len() / s.obs_dim;
        let mut x = obs.to_vec();
        self.sidecar.obs_norm.normalize(&mut x);
        let y = self.model.forward(Tensor::<2>::from_data(
            TensorData::new(x, [n, s.obs_dim]),
            &self.device,
        ));
        let mut out = y
            .into_data()
            .as_slice::<f32>()
            .map(|v| v.to_vec())
            .unwrap_or_else(|_| vec![0.0; n * s.act_dim]);
        self.sidecar.act_norm.denormalize(&mut out);
        out
    }

    /// Writes `dir/model.safetensors` and `dir/policy.json` (temporary names, then renamed).
    pub fn save(&self, dir: &Path) -> Result<(), PolicyError> {
        let io = |p: &Path, e: &dyn std::fmt::Display| PolicyError::Io {
            path: p.display().to_string(),
            detail: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, &e))?;
        let tmp = dir.join(".model.safetensors.tmp");
        let mut store = SafetensorsStore::from_file(&tmp);
        self.model
            .save_into(&mut store)
            .map_err(|e| io(&tmp, &format!("{e:?}")))?;
        let json = serde_json::to_string_pretty(&self.sidecar).map_err(|e| io(dir, &e))?;
        let side_tmp = dir.join(".policy.json.tmp");
        std::fs::write(&side_tmp, json).map_err(|e| io(&side_tmp, &e))?;
        std::fs::rename(&tmp, dir.join("model.safetensors")).map_err(|e| io(&tmp, &e))?;
        std::fs::rename(&side_tmp, dir.join("policy.json")).map_err(|e| io(&side_tmp, &e))?;
        Ok(())
    }

    /// Loads a checkpoint, checking its version, layout and tensor shapes.
    pub fn load(dir: &Path, layout_version: u32) -> Result<Self, PolicyError> {
        let bad = |detail: String| PolicyError::Checkpoint {
            path: dir.display().to_string(),
            detail,
        };
        let side = dir.join("policy.json");
        let text = std::fs::read_to_string(&side).map_err(|e| PolicyError::Io {
            path: side.display().to_string(),
            detail: e.to_string(),
        })?;
        let sidecar: Sidecar =
            serde_json::from_str(&text).map_err(|e| bad(format!("policy.json: {e}")))?;
        if sidecar.version != CHECKPOINT_VERSION {
            return Err(bad(format!(
                "checkpoint version {}, this build reads {CHECKPOINT_VERSION}",
                sidecar.version
            )));
        }
        if sidecar.layout_version != layout_version {
            return Err(bad(format!(
                "observation/action layout v{}, this build has v{layout_version}",
                sidecar.layout_version
            )));
        }
        if sidecar.policy != "mlp" {
            return Err(bad(format!("policy {:?} is not an MLP", sidecar.policy)));
        }
        let s = &sidecar.mlp;
        if sidecar.obs_norm.min.len() != s.obs_dim || sidecar.act_norm.min.len() != s.act_dim {
            return Err(bad("normalization does not match the architecture".into()));
        }
        let device = Device::flex();
        let mut model = Mlp::new(s, &device);
        let weights = dir.join("model.safetensors");
        if !weights.exists() {
            return Err(bad("model.safetensors is missing".into()));
        }
        let mut store = SafetensorsStore::from_file(&weights);
        let r = model
            .load_from(&mut store)
            .map_err(|e| bad(format!("model.safetensors: {e:?}")))?;
        if !r.errors.is_empty() || !r.missing.is_empty() {
            return Err(bad(format!(
                "model.safetensors does not match the architecture: {:?} {:?}",
                r.errors, r.missing
            )));
        }
        Ok(Self {
            model,
            device,
            sidecar,
        })
    }
}
