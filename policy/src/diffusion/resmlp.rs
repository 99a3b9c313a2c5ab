//! A cheaper denoiser: a residual MLP over the flattened action chunk, FiLM-conditioned.
//!
//! The noisy chunk `[batch, act, time]` is flattened and lifted to `width` features; each of
//! `blocks` residual blocks is LayerNorm → Linear → FiLM (per-feature `1 + scale` and bias from
//! the condition: the diffusion-step embedding concatenated with the flattened observations) →
//! Mish → Linear, added back to its input; a LayerNorm and a linear head give the predicted noise
//! in the chunk's shape. The low-dimensional denoiser of several diffusion-policy papers (IDQL,
//! Diffusion-QL, the MLP variants of Chi et al.'s ablations): every layer is one matrix product,
//! which this CPU does an order of magnitude faster per parameter than burn's 1-D convolutions.

use super::{DpSpec, mish2};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;

#[derive(Module, Debug)]
struct Block {
    norm: LayerNorm,
    l0: Linear,
    film: Linear,
    l1: Linear,
}

impl Block {
    fn new(width: usize, cond: usize, device: &Device) -> Self {
        Self {
            norm: LayerNormConfig::new(width).init(device),
            l0: LinearConfig::new(width, width).init(device),
            film: LinearConfig::new(cond, 2 * width).init(device),
            l1: LinearConfig::new(width, width).init(device),
        }
    }

    fn forward(&self, h: Tensor<2>, cond: Tensor<2>) -> Tensor<2> {
        let [b, w] = h.dims();
        let y = self.l0.forward(self.norm.forward(h.clone()));
        let f = self.film.forward(cond).reshape([b, 2, w]);
        let scale = f.clone().narrow(1, 0, 1).reshape([b, w]);
        let bias = f.narrow(1, 1, 1).reshape([b, w]);
        // 1 + scale: a freshly initialised block starts near the identity FiLM, not near zero.
        let y = mish2(y * (scale + 1.0) + bias);
        h + self.l1.forward(y)
    }
}

/// The residual-MLP denoiser: noisy action chunk `[batch, act, time]`, diffusion-step embedding
/// and flattened observations → predicted noise, same shape.
#[derive(Module, Debug)]
pub struct ResMlp {
    step0: Linear,
    step1: Linear,
    input: Linear,
    blocks: Vec<Block>,
    out_norm: LayerNorm,
    out: Linear,
}

impl ResMlp {
    /// A freshly initialised network on `device`.
    pub fn new(spec: &DpSpec, device: &Device) -> Self {
        let e = spec.step_embed;
        let chunk = spec.act_dim * spec.pred_horizon;
        let w = spec.width;
        Self {
            step0: LinearConfig::new(e, 4 * e).init(device),
            step1: LinearConfig::new(4 * e, e).init(device),
            input: LinearConfig::new(chunk, w).init(device),
            blocks: (0..spec.blocks)
                .map(|_| Block::new(w, spec.cond_dim(), device))
                .collect(),
            out_norm: LayerNormConfig::new(w).init(device),
            out: LinearConfig::new(w, chunk).init(device),
        }
    }

    /// Predicted noise of `x` at the embedded diffusion steps, given the observations.
    pub fn forward(&self, x: Tensor<3>, step_embedding: Tensor<2>, obs: Tensor<2>) -> Tensor<3> {
        let [b, a, t] = x.dims();
        let s = self
            .step1
            .forward(mish2(self.step0.forward(step_embedding)));
        // The condition passes through Mish once, shared by every block's FiLM.
        let cond = mish2(Tensor::cat(vec![s, obs], 1));
        let mut h = self.input.forward(x.reshape([b, a * t]));
        for blk in &self.blocks {
            h = blk.forward(h, cond.clone());
        }
        self.out
            .forward(mish2(self.out_norm.forward(h)))
            .reshape([b, a, t])
    }
}
