//! MLP behaviour cloning: the last `obs_horizon` observations (1: the current one only) → one
//! action; MSE, AdamW with a cosine schedule. A history of two lets the network tell "still
//! descending" from "arrived and holding" at the grasp pose; the history is padded at the
//! episode start by repeating the first observation, in training and at run time alike.

use crate::{
    CHECKPOINT_VERSION, MinMax, PolicyError, Samples, TrainSpec, TrainStats, bad_checkpoint,
    cosine_lr, gather, load_weights, read_sidecar, save_checkpoint, scalar, shuffle,
};
use burn::module::Module;
use burn::nn::{Linear, LinearConfig, Relu};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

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
    /// Observations fed to the network, oldest first (checkpoints without it have 1).
    #[serde(default = "one")]
    pub obs_horizon: usize,
}

fn one() -> usize {
    1
}

/// Rows of the `horizon` observations ending at each row, padded at episode starts.
pub(crate) fn history_rows(data: &Samples, horizon: usize) -> Vec<usize> {
    let mut rows = Vec::with_capacity(data.len() * horizon);
    for (start, end) in data.episodes() {
        for t in start..end {
            for j in 0..horizon {
                rows.push((t + j + 1).saturating_sub(horizon).max(start));
            }
        }
    }
    rows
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
        let mut input = spec.obs_dim * spec.obs_horizon.max(1);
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

/// The JSON sidecar of an MLP checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    /// [`crate::CHECKPOINT_VERSION`].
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

/// Trains an MLP on `data`; `on_epoch(epoch, mean loss)` reports progress.
pub fn train_mlp(
    data: &Samples,
    spec: MlpSpec,
    train: TrainSpec,
    dataset_sha256: &str,
    layout_version: u32,
    mut on_step: impl FnMut(usize, usize, f64),
) -> Result<MlpPolicy, PolicyError> {
    data.check()?;
    if spec.obs_dim != data.obs_dim || spec.act_dim != data.act_dim || spec.obs_horizon == 0 {
        return Err(PolicyError::Data(format!(
            "{} samples of {}→{} floats for an MLP of {}→{} (history {})",
            data.len(),
            data.obs_dim,
            data.act_dim,
            spec.obs_dim,
            spec.act_dim,
            spec.obs_horizon
        )));
    }
    let obs_norm = MinMax::fit(&data.obs, data.obs_dim);
    let act_norm = MinMax::fit(&data.act, data.act_dim);
    let mut obs = data.obs.clone();
    let mut act = data.act.clone();
    obs_norm.normalize(&mut obs);
    act_norm.normalize(&mut act);

    let device = Device::flex().autodiff();
    let mut model = {
        let _init = crate::INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        device.seed(train.seed);
        let m = Mlp::new(&spec, &device);
        crate::init_now(&m);
        m
    };
    let mut optim = AdamWConfig::new()
        .with_weight_decay(train.weight_decay)
        .init();
    let n = data.len();
    let batch = train.batch.clamp(1, n);
    let (total, epochs) = train.schedule(n);
    let mut stats = TrainStats {
        samples: n,
        ..Default::default()
    };
    let h = spec.obs_horizon;
    let hist = history_rows(data, h);
    let mut idx: Vec<usize> = (0..n).collect();
    let mut step = 0usize;
    for epoch in 0..epochs {
        let t0 = std::time::Instant::now();
        shuffle(&mut idx, train.seed, epoch as u64);
        let mut sum = 0.0f64;
        let mut seen = 0usize;
        for b in idx.chunks(batch).take(total - step) {
            seen += b.len();
            let rows: Vec<usize> = b
                .iter()
                .flat_map(|&i| hist[i * h..(i + 1) * h].iter().copied())
                .collect();
            let x = Tensor::<2>::from_data(
                TensorData::new(
                    gather(&obs, data.obs_dim, &rows),
                    [b.len(), h * data.obs_dim],
                ),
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
            let lr = cosine_lr(train.lr, step, total);
            model = optim.step(lr, model, grads);
            step += 1;
            on_step(epoch, step, lval);
        }
        stats.epoch_loss.push(sum / seen.max(1) as f64);
        stats.epoch_seconds.push(t0.elapsed().as_secs_f64());
    }
    stats.steps = step;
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

impl MlpPolicy {
    /// Actions for a batch of raw observation histories (`n × obs_horizon × obs_dim`, each
    /// history oldest first), raw units out.
    pub fn act_batch(&self, obs: &[f32]) -> Vec<f32> {
        let s = &self.sidecar.mlp;
        let w = s.obs_dim * s.obs_horizon.max(1);
        let n = obs.len() / w;
        let mut x = obs[..n * w].to_vec();
        // Per-dimension ranges apply to each observation of a history alike.
        self.sidecar.obs_norm.normalize(&mut x);
        let y = self.model.forward(Tensor::<2>::from_data(
            TensorData::new(x, [n, w]),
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
        save_checkpoint(dir, &self.model, &self.sidecar)
    }

    /// Loads a checkpoint, checking its version, layout and tensor shapes.
    pub fn load(dir: &Path, layout_version: u32) -> Result<Self, PolicyError> {
        let sidecar: Sidecar = read_sidecar(dir, "mlp", layout_version)?;
        let s = &sidecar.mlp;
        if sidecar.obs_norm.min.len() != s.obs_dim || sidecar.act_norm.min.len() != s.act_dim {
            return Err(bad_checkpoint(
                dir,
                "normalization does not match the architecture".into(),
            ));
        }
        let device = Device::flex();
        let mut model = Mlp::new(s, &device);
        load_weights(dir, &mut model)?;
        Ok(Self {
            model,
            device,
            sidecar,
        })
    }
}
