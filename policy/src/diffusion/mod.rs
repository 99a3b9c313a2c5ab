//! Diffusion Policy (Chi et al., 2023), low-dimensional variant, sized for a CPU.
//!
//! The policy denoises a chunk of `pred_horizon` future actions conditioned on the last
//! `obs_horizon` observations; the controller executes the first `action_horizon` of them and
//! plans again. Training is DDPM with ε-prediction over `diffusion_steps` steps of the
//! squared-cosine schedule; inference is deterministic DDIM (η = 0) over `inference_steps` evenly
//! spaced steps, with the predicted clean sample clipped to [−1, 1]. Evaluation uses an
//! exponential moving average of the weights (the warm-up schedule of Chi et al.: decay
//! 1 − (1 + step)^−power, capped).
//!
//! Windows at the episode edges are padded by repeating the first observation and the last
//! action, so every step of every episode is a training sample. The chunk starts at the current
//! step (the paper's chunk starts `obs_horizon − 1` steps earlier and skips those actions when
//! executing; the executed actions are the same).
//!
//! Two denoisers share that machinery ([`Denoiser`]): the paper's 1-D temporal U-Net
//! ([`unet`]) and a residual MLP with FiLM conditioning ([`resmlp`]); `docs/policies.md` has the
//! learning curves that chose between them.
//!
//! Every random draw (initialisation, batch order, noise, diffusion steps, the inference's
//! starting noise) comes from seeds, so training and sampling are reproducible.

use crate::{
    CHECKPOINT_VERSION, HistoryJump, MinMax, PolicyError, SplitMix, TrainSpec, TrainStats,
    bad_checkpoint, gather, load_weights, read_sidecar, save_checkpoint, scalar, shuffle, to_vec,
};
use crate::{Samples, cosine_lr};
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod resmlp;
pub mod unet;

pub use resmlp::ResMlp;
pub use unet::UNet1d;

/// Which network denoises the action chunk.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DenoiserKind {
    /// The paper's 1-D temporal convolution U-Net ([`DpSpec::channels`], `kernel`, `groups`).
    #[default]
    Unet,
    /// A residual MLP over the flattened chunk ([`DpSpec::width`], `blocks`).
    Resmlp,
}

impl DenoiserKind {
    /// Its name in specs and results ("unet", "resmlp").
    pub fn name(self) -> &'static str {
        match self {
            Self::Unet => "unet",
            Self::Resmlp => "resmlp",
        }
    }
}

/// The denoiser network of a Diffusion Policy.
#[derive(Module, Debug)]
pub enum Denoiser {
    /// [`UNet1d`].
    Unet(UNet1d),
    /// [`ResMlp`].
    Resmlp(ResMlp),
}

impl Denoiser {
    /// A freshly initialised network of `spec.denoiser` on `device`.
    pub fn new(spec: &DpSpec, device: &Device) -> Self {
        match spec.denoiser {
            DenoiserKind::Unet => Self::Unet(UNet1d::new(spec, device)),
            DenoiserKind::Resmlp => Self::Resmlp(ResMlp::new(spec, device)),
        }
    }

    /// Predicted noise of `x` `[batch, act, time]` at the embedded diffusion steps, given the
    /// flattened observations.
    pub fn forward(&self, x: Tensor<3>, step_embedding: Tensor<2>, obs: Tensor<2>) -> Tensor<3> {
        match self {
            Self::Unet(m) => m.forward(x, step_embedding, obs),
            Self::Resmlp(m) => m.forward(x, step_embedding, obs),
        }
    }
}

fn default_width() -> usize {
    256
}

fn default_blocks() -> usize {
    3
}

/// Architecture and diffusion settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DpSpec {
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// Observations conditioned on (the current one and the ones before it).
    pub obs_horizon: usize,
    /// Actions predicted per chunk.
    pub pred_horizon: usize,
    /// Actions of a chunk executed before planning again.
    pub action_horizon: usize,
    /// The denoiser network (checkpoints from before the choice existed are U-Nets).
    #[serde(default)]
    pub denoiser: DenoiserKind,
    /// Residual MLP: hidden width.
    #[serde(default = "default_width")]
    pub width: usize,
    /// Residual MLP: residual blocks.
    #[serde(default = "default_blocks")]
    pub blocks: usize,
    /// U-Net: channels of the levels; the time axis halves between levels.
    pub channels: Vec<usize>,
    /// Convolution kernel size (odd).
    pub kernel: usize,
    /// GroupNorm groups (divides every channel count).
    pub groups: usize,
    /// Size of the diffusion-step embedding.
    pub step_embed: usize,
    /// DDPM training steps.
    pub diffusion_steps: usize,
    /// DDIM sampling steps at inference.
    pub inference_steps: usize,
    /// EMA warm-up power.
    pub ema_power: f64,
    /// EMA decay cap.
    pub ema_max_decay: f64,
    /// At inference, when the object moves this much more (m) in one step than the end
    /// effector does (it was re-placed, not carried or pushed), the queued actions and the
    /// observation history are dropped and the policy plans from the current observation alone,
    /// as at an episode's start. 0: never (the paper's receding horizon).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub replan_jump: f32,
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

impl DpSpec {
    /// The defaults of this project (the sizes are explained in `docs/policies.md`).
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            obs_horizon: 2,
            pred_horizon: 16,
            action_horizon: 8,
            denoiser: DenoiserKind::Unet,
            width: default_width(),
            blocks: default_blocks(),
            channels: vec![32, 64],
            kernel: 5,
            groups: 8,
            step_embed: 64,
            diffusion_steps: 100,
            inference_steps: 16,
            ema_power: 0.75,
            ema_max_decay: 0.9999,
            replan_jump: 0.0,
        }
    }

    /// Checks that the settings make a valid network and schedule.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let bad = |m: String| Err(PolicyError::Data(format!("diffusion policy spec: {m}")));
        if self.obs_dim == 0 || self.act_dim == 0 {
            return bad("obs_dim and act_dim must be positive".into());
        }
        if self.obs_horizon == 0 {
            return bad("obs_horizon must be at least 1".into());
        }
        if !(self.replan_jump.is_finite() && self.replan_jump >= 0.0) {
            return bad(format!(
                "replan_jump {}: expected a distance of at least 0 m",
                self.replan_jump
            ));
        }
        if self.channels.is_empty() || self.channels.len() > 4 {
            return bad(format!(
                "channels {:?}: expected 1 to 4 levels",
                self.channels
            ));
        }
        let div = 1usize << (self.channels.len() - 1);
        if self.pred_horizon == 0 || !self.pred_horizon.is_multiple_of(div) {
            return bad(format!(
                "pred_horizon {} must be a positive multiple of {div} for {} levels",
                self.pred_horizon,
                self.channels.len()
            ));
        }
        if self.action_horizon == 0 || self.action_horizon > self.pred_horizon {
            return bad(format!(
                "action_horizon {} must be in 1..={}",
                self.action_horizon, self.pred_horizon
            ));
        }
        if self.groups == 0
            || self
                .channels
                .iter()
                .any(|c| *c == 0 || !c.is_multiple_of(self.groups))
        {
            return bad(format!(
                "every channel count {:?} must be a positive multiple of groups {}",
                self.channels, self.groups
            ));
        }
        if self.denoiser == DenoiserKind::Resmlp && (self.width == 0 || self.blocks == 0) {
            return bad(format!(
                "width {} and blocks {} of the residual MLP must be positive",
                self.width, self.blocks
            ));
        }
        if self.kernel.is_multiple_of(2) {
            return bad(format!("kernel {} must be odd", self.kernel));
        }
        if self.step_embed < 4 || !self.step_embed.is_multiple_of(2) {
            return bad(format!(
                "step_embed {} must be even and at least 4",
                self.step_embed
            ));
        }
        if self.diffusion_steps < 2
            || self.inference_steps == 0
            || self.inference_steps > self.diffusion_steps
        {
            return bad(format!(
                "diffusion_steps {} and inference_steps {} must satisfy 1 ≤ inference ≤ diffusion, diffusion ≥ 2",
                self.diffusion_steps, self.inference_steps
            ));
        }
        if !(0.0..1.0).contains(&self.ema_max_decay) || self.ema_power <= 0.0 {
            return bad("ema_max_decay must be in [0, 1) and ema_power positive".into());
        }
        Ok(())
    }

    fn cond_dim(&self) -> usize {
        self.step_embed + self.obs_horizon * self.obs_dim
    }
}

/// Mish, `x · tanh(softplus(x))`, in the one-exponential form `x · n / (n + 2)` with
/// `n = eˣ (eˣ + 2)`: the same function, but burn's `mish` (tanh ∘ log1p ∘ exp) took a third of
/// the training time here (perf). Above x = 20 the ratio is 1 to f32 precision; clamping the
/// exponent's argument there keeps `n` finite.
fn mish(x: Tensor<3>) -> Tensor<3> {
    let e = x.clone().clamp_max(20.0).exp();
    let n = e.clone() * (e + 2.0);
    x * n.clone() / (n + 2.0)
}

fn mish2(x: Tensor<2>) -> Tensor<2> {
    let [b, d] = x.dims();
    mish(x.reshape([b, 1, d])).reshape([b, d])
}

/// Sinusoidal embedding of diffusion steps (`dim` even): `[sin(k ω_i) …, cos(k ω_i) …]`.
fn step_embedding(ks: &[usize], dim: usize) -> Vec<f32> {
    let half = dim / 2;
    let scale = (10_000f64).ln() / (half as f64 - 1.0);
    let mut out = Vec::with_capacity(ks.len() * dim);
    for &k in ks {
        let freqs = (0..half).map(|i| k as f64 * (-(i as f64) * scale).exp());
        let f: Vec<f64> = freqs.collect();
        out.extend(f.iter().map(|v| v.sin() as f32));
        out.extend(f.iter().map(|v| v.cos() as f32));
    }
    out
}

/// ᾱ_k of the squared-cosine schedule (Nichol & Dhariwal), β capped at 0.999.
pub fn alphas_cumprod(steps: usize) -> Vec<f64> {
    let f = |t: f64| {
        ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
            .cos()
            .powi(2)
    };
    let mut acc = 1.0;
    (0..steps)
        .map(|i| {
            let t1 = i as f64 / steps as f64;
            let t2 = (i + 1) as f64 / steps as f64;
            let beta = (1.0 - f(t2) / f(t1)).min(0.999);
            acc *= 1.0 - beta;
            acc
        })
        .collect()
}

/// The DDIM timesteps, descending: `inference` evenly spaced steps of `steps`, "trailing" (Lin
/// et al. 2024): the first is the last training step, so sampling starts from pure noise as the
/// model was trained to denoise it. (Leading spacing, `i · steps / inference`, started at step 90
/// of 100 for 16 steps: a sample began at a noise level the model never saw at its start.)
fn ddim_timesteps(steps: usize, inference: usize) -> Vec<usize> {
    (0..inference)
        .map(|i| {
            let t = (steps as f64 * (inference - i) as f64 / inference as f64).round() as usize;
            t.clamp(1, steps) - 1
        })
        .collect()
}

/// The JSON sidecar of a Diffusion Policy checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DpSidecar {
    /// [`crate::CHECKPOINT_VERSION`].
    pub version: u32,
    /// Policy class ("dp").
    pub policy: String,
    /// Architecture and diffusion settings.
    pub dp: DpSpec,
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
    /// Parameters of the denoiser.
    pub parameters: usize,
}

/// A trained Diffusion Policy (EMA weights) on the flex CPU device.
#[derive(Debug, Clone)]
pub struct DpPolicy {
    model: Denoiser,
    device: Device,
    alphas: Vec<f64>,
    /// Its sidecar.
    pub sidecar: DpSidecar,
}

/// Collects every float parameter, flattened, in module order.
struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

/// `ema ← decay · ema + (1 − decay) · current`, parameter by parameter in module order.
struct EmaMix {
    current: Vec<Tensor<1>>,
    next: usize,
    decay: f32,
}

impl ModuleMapper for EmaMix {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(cur) = self.current.get(self.next).cloned() else {
            return param;
        };
        self.next += 1;
        let d = self.decay;
        param.map(|t| {
            let shape = t.shape();
            t.mul_scalar(d) + cur.reshape(shape).mul_scalar(1.0 - d)
        })
    }
}

/// Normalized training windows of a dataset.
struct Windows<'a> {
    spec: &'a DpSpec,
    obs: Vec<f32>,
    act: Vec<f32>,
    /// `(row, episode start, episode end)` of every sample.
    rows: Vec<(usize, usize, usize)>,
    /// The `obs_horizon` observation rows of every sample ([`crate::mlp::history_rows`]).
    history: Vec<usize>,
    /// Re-placements in the history, with the unnormalized observations they are built from.
    jump: Option<(&'a HistoryJump, &'a [f32], &'a MinMax)>,
}

impl Windows<'_> {
    /// Observation windows `[b, obs_horizon · obs_dim]` and action chunks `[b, act, time]` of
    /// optimizer step `step`.
    fn batch(&self, idx: &[usize], seed: u64, step: usize) -> (Vec<f32>, Vec<f32>) {
        let s = self.spec;
        let (to, tp, od, ad) = (s.obs_horizon, s.pred_horizon, s.obs_dim, s.act_dim);
        let mut obs_rows = Vec::with_capacity(idx.len() * to);
        let mut chunk = vec![0f32; idx.len() * ad * tp];
        for (b, &i) in idx.iter().enumerate() {
            let (t, _, end) = self.rows[i];
            obs_rows.extend_from_slice(&self.history[i * to..(i + 1) * to]);
            for j in 0..tp {
                let r = (t + j).min(end - 1);
                for a in 0..ad {
                    chunk[(b * ad + a) * tp + j] = self.act[r * ad + a];
                }
            }
        }
        let mut obs = gather(&self.obs, od, &obs_rows);
        if let Some((jump, raw, norm)) = &self.jump {
            let rows = raw.len() / od;
            let mut rng = SplitMix::new(seed ^ 0x4A55_4D50, step as u64);
            for b in 0..idx.len() {
                if rng.unit() > jump.prob {
                    continue;
                }
                let o = (rng.next_u64() % rows as u64) as usize;
                let other = &raw[o * od..(o + 1) * od];
                for k in b * to..(b + 1) * to - 1 {
                    let r = obs_rows[k];
                    let mut row = raw[r * od..(r + 1) * od].to_vec();
                    for &d in &jump.take {
                        row[d] = other[d];
                    }
                    for &[dst, x, y] in &jump.relative {
                        row[dst] = other[x] - row[y];
                    }
                    norm.normalize(&mut row);
                    obs[k * od..(k + 1) * od].copy_from_slice(&row);
                }
            }
        }
        (obs, chunk)
    }
}

/// Checkpoints taken during one training: the EMA weights after each step of `at`.
pub struct Snapshots<'a> {
    /// Optimizer steps after which to take one (beyond the run's last: never).
    pub at: &'a [usize],
    /// Receives each snapshot, in step order.
    pub each: &'a mut dyn FnMut(DpPolicy) -> Result<(), PolicyError>,
}

impl std::fmt::Debug for Snapshots<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Snapshots").field("at", &self.at).finish()
    }
}

/// Trains a Diffusion Policy on `data`; `on_step(epoch, step, loss)` reports progress.
pub fn train_dp(
    data: &Samples,
    spec: DpSpec,
    train: TrainSpec,
    dataset_sha256: &str,
    layout_version: u32,
    on_step: impl FnMut(usize, usize, f64),
) -> Result<DpPolicy, PolicyError> {
    let mut none = |_: DpPolicy| Ok(());
    let snaps = Snapshots {
        at: &[],
        each: &mut none,
    };
    train_dp_snapshots(
        data,
        spec,
        train,
        dataset_sha256,
        layout_version,
        on_step,
        snaps,
    )
}

/// [`train_dp`], handing the EMA weights after the steps of `snaps.at` to `snaps.each`: the
/// points of a learning curve from one run (each a policy as it stood mid-schedule, its
/// learning rate not yet annealed).
pub fn train_dp_snapshots(
    data: &Samples,
    spec: DpSpec,
    train: TrainSpec,
    dataset_sha256: &str,
    layout_version: u32,
    mut on_step: impl FnMut(usize, usize, f64),
    snaps: Snapshots<'_>,
) -> Result<DpPolicy, PolicyError> {
    data.check()?;
    spec.validate()?;
    if spec.obs_dim != data.obs_dim || spec.act_dim != data.act_dim {
        return Err(PolicyError::Data(format!(
            "rows of {}→{} floats for a diffusion policy of {}→{}",
            data.obs_dim, data.act_dim, spec.obs_dim, spec.act_dim
        )));
    }
    if let Some(j) = &train.history_jump {
        j.validate(spec.obs_dim)?;
    }
    let obs_norm = MinMax::fit(&data.obs, spec.obs_dim);
    let act_norm = MinMax::fit(&data.act, data.act_dim);
    let mut w = Windows {
        spec: &spec,
        obs: data.obs.clone(),
        act: data.act.clone(),
        rows: Vec::with_capacity(data.len()),
        history: crate::mlp::history_rows(data, spec.obs_horizon),
        jump: train
            .history_jump
            .as_ref()
            .filter(|j| j.prob > 0.0 && spec.obs_horizon > 1)
            .map(|j| (j, &data.obs[..], &obs_norm)),
    };
    obs_norm.normalize(&mut w.obs);
    act_norm.normalize(&mut w.act);
    for (s, e) in data.episodes() {
        w.rows.extend((s..e).map(|t| (t, s, e)));
    }
    let alphas = alphas_cumprod(spec.diffusion_steps);

    let device = Device::flex().autodiff();
    let mut model = {
        let _init = crate::INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        device.seed(train.seed);
        let m = Denoiser::new(&spec, &device);
        crate::init_now(&m);
        m
    };
    let mut ema = model.valid();
    let parameters = model.num_params();
    let mut optim = AdamWConfig::new()
        .with_weight_decay(train.weight_decay)
        .init();
    let n = w.rows.len();
    let batch = train.batch.clamp(1, n);
    let (total, epochs) = train.schedule(n);
    let warmup = (total / 20).min(500);
    let (ad, tp) = (spec.act_dim, spec.pred_horizon);
    let cond_len = spec.obs_horizon * spec.obs_dim;
    let mut stats = TrainStats {
        samples: n,
        ..Default::default()
    };
    let inference = Device::flex();
    let policy = |ema: &Denoiser, stats: TrainStats| DpPolicy {
        model: ema.clone().to_device(&inference),
        device: inference.clone(),
        alphas: alphas.clone(),
        sidecar: DpSidecar {
            version: CHECKPOINT_VERSION,
            policy: "dp".into(),
            dp: spec.clone(),
            obs_norm: obs_norm.clone(),
            act_norm: act_norm.clone(),
            train: train.clone(),
            stats,
            dataset_sha256: dataset_sha256.to_string(),
            layout_version,
            parameters,
        },
    };
    let mut idx: Vec<usize> = (0..n).collect();
    let mut step = 0usize;
    for epoch in 0..epochs {
        let t0 = std::time::Instant::now();
        shuffle(&mut idx, train.seed, epoch as u64);
        let mut sum = 0.0f64;
        let mut seen = 0usize;
        for b in idx.chunks(batch).take(total - step) {
            seen += b.len();
            let (obs, x0) = w.batch(b, train.seed, step);
            // Noise and diffusion steps of this batch: a stream per optimizer step.
            let mut rng = SplitMix::new(train.seed ^ 0xD1FF_0510, step as u64);
            let ks: Vec<usize> = (0..b.len())
                .map(|_| (rng.next_u64() % spec.diffusion_steps as u64) as usize)
                .collect();
            let eps: Vec<f32> = (0..x0.len()).map(|_| rng.normal()).collect();
            let per = ad * tp;
            let mut xk = x0;
            for (i, k) in ks.iter().enumerate() {
                let (sa, sb) = (alphas[*k].sqrt() as f32, (1.0 - alphas[*k]).sqrt() as f32);
                for j in i * per..(i + 1) * per {
                    xk[j] = sa * xk[j] + sb * eps[j];
                }
            }
            let bl = b.len();
            let x = Tensor::<3>::from_data(TensorData::new(xk, [bl, ad, tp]), &device);
            let e = Tensor::<3>::from_data(TensorData::new(eps, [bl, ad, tp]), &device);
            let emb = Tensor::<2>::from_data(
                TensorData::new(step_embedding(&ks, spec.step_embed), [bl, spec.step_embed]),
                &device,
            );
            let o = Tensor::<2>::from_data(TensorData::new(obs, [bl, cond_len]), &device);
            let loss = (model.forward(x, emb, o) - e).powf_scalar(2.0).mean();
            let lval = scalar(&loss);
            sum += lval * bl as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            let lr = if step < warmup {
                train.lr * (step + 1) as f64 / warmup as f64
            } else {
                cosine_lr(train.lr, step - warmup, total - warmup)
            };
            model = optim.step(lr, model, grads);
            let decay = (1.0 - (1.0 + step as f64).powf(-spec.ema_power))
                .clamp(0.0, spec.ema_max_decay) as f32;
            let mut cur = Collect(Vec::new());
            model.valid().visit(&mut cur);
            ema = ema.map(&mut EmaMix {
                current: cur.0,
                next: 0,
                decay,
            });
            step += 1;
            on_step(epoch, step, lval);
            if step < total && snaps.at.contains(&step) {
                let mut s = stats.clone();
                s.steps = step;
                (snaps.each)(policy(&ema, s))?;
            }
        }
        stats.epoch_loss.push(sum / seen.max(1) as f64);
        stats.epoch_seconds.push(t0.elapsed().as_secs_f64());
    }
    stats.steps = step;
    let last = policy(&ema, stats);
    if snaps.at.contains(&step) {
        (snaps.each)(last.clone())?;
    }
    Ok(last)
}

impl DpPolicy {
    /// The settings.
    pub fn spec(&self) -> &DpSpec {
        &self.sidecar.dp
    }

    /// Denoises an action chunk for the raw observation history `obs` (`obs_horizon` rows,
    /// oldest first) from the starting noise of `noise_seed`; returns `pred_horizon` raw
    /// actions (`pred_horizon × act_dim` floats). The caller executes the first
    /// `action_horizon`.
    pub fn plan(&self, obs: &[f32], noise_seed: u64) -> Vec<f32> {
        let s = &self.sidecar.dp;
        let (ad, tp) = (s.act_dim, s.pred_horizon);
        let mut o = obs.to_vec();
        o.resize(s.obs_horizon * s.obs_dim, 0.0);
        self.sidecar.obs_norm.normalize(&mut o);
        let cond = Tensor::<2>::from_data(
            TensorData::new(o, [1, s.obs_horizon * s.obs_dim]),
            &self.device,
        );
        let mut rng = SplitMix::new(noise_seed, 0xD1FF);
        let mut x: Vec<f32> = (0..ad * tp).map(|_| rng.normal()).collect();
        let ts = ddim_timesteps(s.diffusion_steps, s.inference_steps);
        for (j, &t) in ts.iter().enumerate() {
            let emb = Tensor::<2>::from_data(
                TensorData::new(step_embedding(&[t], s.step_embed), [1, s.step_embed]),
                &self.device,
            );
            let xt = Tensor::<3>::from_data(TensorData::new(x.clone(), [1, ad, tp]), &self.device);
            let eps = to_vec(self.model.forward(xt, emb, cond.clone()));
            let at = self.alphas[t];
            // The next timestep's ᾱ; past the last one ᾱ is 1: the clean sample itself.
            let prev = ts.get(j + 1).map_or(1.0, |&p| self.alphas[p]);
            let (sa, sb) = (at.sqrt(), (1.0 - at).sqrt());
            for (xi, ei) in x.iter_mut().zip(&eps) {
                let x0 = ((*xi as f64 - sb * *ei as f64) / sa).clamp(-1.0, 1.0);
                // ε re-derived from the clipped x0, so the step stays on its trajectory.
                let e = (*xi as f64 - sa * x0) / sb;
                *xi = (prev.sqrt() * x0 + (1.0 - prev).sqrt() * e) as f32;
            }
        }
        // [act, time] → time-major rows.
        let mut out = vec![0f32; tp * ad];
        for a in 0..ad {
            for j in 0..tp {
                out[j * ad + a] = x[a * tp + j];
            }
        }
        self.sidecar.act_norm.denormalize(&mut out);
        out
    }

    /// Writes `dir/model.safetensors` (the EMA weights) and `dir/policy.json`.
    pub fn save(&self, dir: &Path) -> Result<(), PolicyError> {
        save_checkpoint(dir, &self.model, &self.sidecar)
    }

    /// Loads a checkpoint, checking its version, layout, settings and tensor shapes.
    pub fn load(dir: &Path, layout_version: u32) -> Result<Self, PolicyError> {
        let sidecar: DpSidecar = read_sidecar(dir, "dp", layout_version)?;
        let s = &sidecar.dp;
        s.validate()
            .map_err(|e| bad_checkpoint(dir, format!("policy.json: {e}")))?;
        if sidecar.obs_norm.min.len() != s.obs_dim || sidecar.act_norm.min.len() != s.act_dim {
            return Err(bad_checkpoint(
                dir,
                "normalization does not match the architecture".into(),
            ));
        }
        let device = Device::flex();
        let mut model = Denoiser::new(s, &device);
        load_weights(dir, &mut model)?;
        Ok(Self {
            model,
            device,
            alphas: alphas_cumprod(s.diffusion_steps),
            sidecar,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mish_matches_its_definition() {
        let xs: Vec<f32> = (-60..=60).map(|i| i as f32 * 0.5).collect();
        let t = Tensor::<3>::from_data(
            TensorData::new(xs.clone(), [1, 1, xs.len()]),
            &Device::flex(),
        );
        let y = to_vec(mish(t));
        for (x, y) in xs.iter().zip(&y) {
            let want = (*x as f64) * ((*x as f64).exp().ln_1p()).tanh();
            assert!(
                (*y as f64 - want).abs() < 1e-5 * want.abs().max(1.0),
                "mish({x}) = {y}, want {want}"
            );
        }
    }

    #[test]
    fn squared_cosine_schedule_decreases_to_near_zero() {
        let a = alphas_cumprod(100);
        assert!(a.windows(2).all(|w| w[1] < w[0]));
        assert!(a[0] > 0.999 && a[99] < 1e-3, "{} {}", a[0], a[99]);
    }

    #[test]
    fn ddim_steps_start_at_the_last_training_step_and_descend() {
        assert_eq!(
            ddim_timesteps(100, 10),
            vec![99, 89, 79, 69, 59, 49, 39, 29, 19, 9]
        );
        for (steps, inference) in [(100, 16), (100, 100), (50, 7), (2, 1)] {
            let ts = ddim_timesteps(steps, inference);
            assert_eq!(ts.len(), inference);
            assert_eq!(ts[0], steps - 1, "{steps} {inference}");
            assert!(ts.windows(2).all(|w| w[0] > w[1]), "{ts:?}");
        }
        assert_eq!(ddim_timesteps(100, 100).last(), Some(&0));
    }
}
