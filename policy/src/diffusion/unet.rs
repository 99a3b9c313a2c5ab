//! The paper's denoiser: a conditional 1-D temporal convolution U-Net (Chi et al., 2023).
//!
//! Residual blocks of two conv–GroupNorm–Mish layers, each modulated by FiLM (per-channel scale
//! and bias) from the condition (the diffusion-step embedding concatenated with the flattened
//! observations); a stride-2 conv halves the time axis between levels, a transposed conv doubles
//! it on the way up, with skip connections.

use super::{DpSpec, mish, mish2};
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{GroupNorm, GroupNormConfig, Linear, LinearConfig, PaddingConfig1d};
use burn::prelude::*;

/// conv → GroupNorm → Mish.
#[derive(Module, Debug)]
struct ConvBlock {
    conv: Conv1d,
    norm: GroupNorm,
}

impl ConvBlock {
    fn new(cin: usize, cout: usize, spec: &DpSpec, device: &Device) -> Self {
        let p = spec.kernel / 2;
        Self {
            conv: Conv1dConfig::new(cin, cout, spec.kernel)
                .with_padding(PaddingConfig1d::Explicit(p, p))
                .init(device),
            norm: GroupNormConfig::new(spec.groups, cout).init(device),
        }
    }

    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        mish(self.norm.forward(self.conv.forward(x)))
    }
}

/// Two conv blocks with FiLM from the condition between them, plus a residual path.
#[derive(Module, Debug)]
struct ResBlock {
    b0: ConvBlock,
    b1: ConvBlock,
    film: Linear,
    skip: Option<Conv1d>,
}

impl ResBlock {
    fn new(cin: usize, cout: usize, spec: &DpSpec, device: &Device) -> Self {
        Self {
            b0: ConvBlock::new(cin, cout, spec, device),
            b1: ConvBlock::new(cout, cout, spec, device),
            film: LinearConfig::new(spec.cond_dim(), 2 * cout).init(device),
            skip: (cin != cout).then(|| Conv1dConfig::new(cin, cout, 1).init(device)),
        }
    }

    fn forward(&self, x: Tensor<3>, cond: Tensor<2>) -> Tensor<3> {
        let h = self.b0.forward(x.clone());
        let [b, c, _] = h.dims();
        let f = self.film.forward(mish2(cond)).reshape([b, 2, c]);
        let scale = f.clone().narrow(1, 0, 1).reshape([b, c, 1]);
        let bias = f.narrow(1, 1, 1).reshape([b, c, 1]);
        let h = self.b1.forward(h * scale + bias);
        let r = match &self.skip {
            Some(s) => s.forward(x),
            None => x,
        };
        h + r
    }
}

#[derive(Module, Debug)]
struct DownLevel {
    r0: ResBlock,
    r1: ResBlock,
    down: Option<Conv1d>,
}

#[derive(Module, Debug)]
struct UpLevel {
    r0: ResBlock,
    r1: ResBlock,
    up: ConvTranspose1d,
}

/// The conditional 1-D U-Net denoiser: noisy action chunk `[batch, act, time]`, diffusion-step
/// embedding and flattened observations → predicted noise, same shape.
#[derive(Module, Debug)]
pub struct UNet1d {
    step0: Linear,
    step1: Linear,
    down: Vec<DownLevel>,
    mid: Vec<ResBlock>,
    up: Vec<UpLevel>,
    out_block: ConvBlock,
    out_conv: Conv1d,
}

impl UNet1d {
    /// A freshly initialised network on `device`.
    pub fn new(spec: &DpSpec, device: &Device) -> Self {
        let e = spec.step_embed;
        let ch = &spec.channels;
        let mut down = Vec::new();
        let mut cin = spec.act_dim;
        for (i, &c) in ch.iter().enumerate() {
            let last = i + 1 == ch.len();
            down.push(DownLevel {
                r0: ResBlock::new(cin, c, spec, device),
                r1: ResBlock::new(c, c, spec, device),
                down: (!last).then(|| {
                    Conv1dConfig::new(c, c, 3)
                        .with_stride(2)
                        .with_padding(PaddingConfig1d::Explicit(1, 1))
                        .init(device)
                }),
            });
            cin = c;
        }
        let top = ch[ch.len() - 1];
        let mid = vec![
            ResBlock::new(top, top, spec, device),
            ResBlock::new(top, top, spec, device),
        ];
        // Up levels mirror the down levels above the first; each joins the skip of its level.
        let mut up = Vec::new();
        for i in (1..ch.len()).rev() {
            let (lo, hi) = (ch[i - 1], ch[i]);
            up.push(UpLevel {
                r0: ResBlock::new(2 * hi, lo, spec, device),
                r1: ResBlock::new(lo, lo, spec, device),
                up: ConvTranspose1dConfig::new([lo, lo], 4)
                    .with_stride(2)
                    .with_padding(1)
                    .init(device),
            });
        }
        Self {
            step0: LinearConfig::new(e, 4 * e).init(device),
            step1: LinearConfig::new(4 * e, e).init(device),
            down,
            mid,
            up,
            out_block: ConvBlock::new(ch[0], ch[0], spec, device),
            out_conv: Conv1dConfig::new(ch[0], spec.act_dim, 1).init(device),
        }
    }

    /// Predicted noise of `x` at the embedded diffusion steps, given the observations.
    pub fn forward(&self, x: Tensor<3>, step_embedding: Tensor<2>, obs: Tensor<2>) -> Tensor<3> {
        let s = self
            .step1
            .forward(mish2(self.step0.forward(step_embedding)));
        let cond = Tensor::cat(vec![s, obs], 1);
        let mut h = x;
        let mut skips = Vec::new();
        for l in &self.down {
            h = l.r0.forward(h, cond.clone());
            h = l.r1.forward(h, cond.clone());
            skips.push(h.clone());
            if let Some(d) = &l.down {
                h = d.forward(h);
            }
        }
        for m in &self.mid {
            h = m.forward(h, cond.clone());
        }
        for l in &self.up {
            let skip = skips.pop().unwrap_or_else(|| h.clone());
            h = Tensor::cat(vec![h, skip], 1);
            h = l.r0.forward(h, cond.clone());
            h = l.r1.forward(h, cond.clone());
            h = l.up.forward(h);
        }
        self.out_conv.forward(self.out_block.forward(h))
    }
}
