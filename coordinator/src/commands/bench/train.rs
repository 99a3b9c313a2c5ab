//! `vfaug bench train`: training time per epoch and inference time of both policy classes.

use serde_json::json;
use std::time::Instant;

/// Options of `vfaug bench train`.
#[derive(Debug, Clone)]
pub struct BenchTrainOptions {
    /// Dataset to train on (default: the "w/ aug" dataset of the config, generated in-process).
    pub dataset: Option<std::path::PathBuf>,
    /// Epochs timed per policy class (the median is reported).
    pub epochs: usize,
    /// Inference calls timed per policy class (the median is reported).
    pub calls: usize,
    /// Policy classes measured (comma-separated).
    pub policies: Vec<crate::train::PolicyClass>,
    /// Diffusion Policy: network and training choices.
    pub dp: crate::train::DpChoice,
    /// The configuration, seed and progress mode, resolved once.
    pub run: crate::util::Run,
}

/// `vfaug bench train`: seconds per training epoch and per inference call of each policy class,
/// on one dataset in one run. An epoch is one pass over every transition at the class's batch
/// size (MLP 256, DP 256 windows); a DP inference call is one chunk plan (DDIM), an MLP call one
/// action.
pub fn run(
    args: &BenchTrainOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    use crate::train::PolicyClass;
    use vfaug_policy::Policy;
    use vfaug_protocol::layout::LAYOUT_VERSION;
    crate::ensure!(
        args.epochs > 0 && args.calls > 0,
        "--epochs and --calls must be ≥ 1"
    );
    crate::ensure!(
        !args.policies.is_empty(),
        "--policies needs at least one class"
    );
    let cfg = &args.run.cfg;
    let scratch = std::env::temp_dir().join(format!("vfaug-bench-train-{}", std::process::id()));
    std::fs::create_dir_all(&scratch)?;
    let result = (|| -> crate::Result<()> {
        let dataset = match &args.dataset {
            Some(p) => p.clone(),
            None => {
                let p = scratch.join("dataset.mcap");
                crate::generate::variant::build_variant(
                    cfg,
                    &mut crate::exec::InProcess::default(),
                    cfg.run.seed,
                    crate::generate::plan::Variant::WAug,
                    &p,
                    args.run.quiet,
                    &mut crate::util::report::Discard,
                )?;
                p
            }
        };
        let episodes = crate::dataset::mcap::load_episodes(&dataset)?;
        let obs: Vec<Vec<f32>> = episodes
            .iter()
            .flat_map(|e| e.obs.iter().map(|o| o.to_vec()))
            .take(args.calls * 2)
            .collect();
        crate::ensure!(
            obs.len() >= 2,
            "{} holds too few observations",
            dataset.display()
        );
        let mut rows = Vec::new();
        for &class in &args.policies {
            let dir = scratch.join(class.name());
            let j = crate::train::train_file(
                &dataset,
                &dir,
                crate::train::TrainRequest {
                    class,
                    epochs: args.epochs,
                    steps: None,
                    seed: cfg.run.seed,
                    obs_horizon: None,
                    dp: args.dp,
                    snapshots: Vec::new(),
                    lr: None,
                },
                None,
                args.run.quiet,
            )?;
            let policy = Policy::load(&dir, LAYOUT_VERSION)?;
            let mut times = Vec::with_capacity(args.calls);
            for i in 0..args.calls {
                let o = &obs[(2 * i) % (obs.len() - 1)];
                let t0 = Instant::now();
                match &policy {
                    Policy::Mlp(m) => {
                        let mut hist = o.clone();
                        if m.sidecar.mlp.obs_horizon > 1 {
                            hist.extend_from_slice(&obs[(2 * i) % (obs.len() - 1) + 1]);
                        }
                        std::hint::black_box(m.act_batch(&hist));
                    }
                    Policy::Dp(d) => {
                        let mut hist = o.clone();
                        hist.extend_from_slice(&obs[(2 * i) % (obs.len() - 1) + 1]);
                        std::hint::black_box(d.plan(&hist, i as u64));
                    }
                }
                times.push(t0.elapsed().as_secs_f64() * 1e3);
            }
            let infer_ms = crate::util::stats::median(&times);
            let per_epoch = j.seconds_per_epoch_median;
            let samples = j.samples as u64;
            rep.line(format!(
                "{:<4} {samples} samples: {per_epoch:.2} s an epoch (median of {}), {:.0} samples/s; \
                 inference {infer_ms:.3} ms a call{}",
                class.name(),
                args.epochs,
                samples as f64 / per_epoch,
                if class == PolicyClass::Dp {
                    " (one chunk plan)"
                } else {
                    ""
                }
            ));
            rows.push(json!({
                "policy": class.name(),
                "samples": samples,
                "epochs": args.epochs,
                "seconds_per_epoch_median": per_epoch,
                "inference_ms_median": infer_ms,
                "parameters": match j.model {
                    crate::train::ModelSpec::Dp { parameters, .. } => Some(parameters),
                    crate::train::ModelSpec::Mlp { .. } => None,
                },
            }));
        }
        if let [a, b] = rows.as_slice() {
            let ratio = b["seconds_per_epoch_median"].as_f64().unwrap_or(f64::NAN)
                / a["seconds_per_epoch_median"].as_f64().unwrap_or(f64::NAN);
            rep.line(format!(
                "epoch time {} / {}: {ratio:.1}×",
                b["policy"], a["policy"]
            ));
        }
        rep.json(
            &json!({"bench": "train", "dataset": dataset.display().to_string(), "policies": rows}),
        );
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    result
}
