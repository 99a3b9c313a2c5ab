//! The Diffusion Policy learns action chunks, samples within the normalized range, and a
//! checkpoint reproduces its plans exactly.

use vfaug_policy::{DpPolicy, DpSpec, Policy, Samples, TrainSpec, train_dp};

/// Episodes of a 1-D point moving towards a goal: obs (pos, goal, vel), action = bounded step.
fn data(episodes: usize) -> Samples {
    let mut s = Samples {
        obs_dim: 3,
        act_dim: 2,
        ..Default::default()
    };
    for e in 0..episodes {
        let goal = (e % 7) as f32 / 7.0 - 0.5;
        let mut x = (e % 5) as f32 / 5.0;
        let mut v = 0.0;
        for _ in 0..24 {
            let a = (0.3 * (goal - x)).clamp(-0.05, 0.05);
            s.obs.extend_from_slice(&[x, goal, v]);
            s.act
                .extend_from_slice(&[a, if (goal - x).abs() < 0.05 { 1.0 } else { -1.0 }]);
            v = a;
            x += a;
        }
        s.episode_ends.push(s.act.len() / 2);
    }
    s
}

fn spec() -> DpSpec {
    DpSpec {
        channels: vec![16, 32],
        step_embed: 16,
        inference_steps: 8,
        ..DpSpec::new(3, 2)
    }
}

fn train(epochs: usize) -> DpPolicy {
    train_dp(
        &data(24),
        spec(),
        TrainSpec {
            epochs,
            steps: None,
            batch: 64,
            lr: 2e-3,
            weight_decay: 1e-6,
            seed: 3,
        },
        "sha",
        1,
        |_, _, _| {},
    )
    .expect("trains")
}

#[test]
fn dp_loss_falls_on_a_small_fixed_dataset() {
    let p = train(12);
    let l = &p.sidecar.stats.epoch_loss;
    assert!(l.iter().all(|v| v.is_finite()), "{l:?}");
    // ε-prediction starts near 1 (unit noise) and must fall well below it.
    assert!(
        l[l.len() - 1] < 0.5 * l[0],
        "loss {} → {}",
        l[0],
        l[l.len() - 1]
    );
}

#[test]
fn dp_sampling_respects_shapes_normalization_and_seeds() {
    let p = train(2);
    let s = p.spec().clone();
    let obs = [0.1f32, 0.3, 0.0, 0.12, 0.3, 0.02];
    let a = p.plan(&obs, 7);
    assert_eq!(a.len(), s.pred_horizon * s.act_dim);
    let n = &p.sidecar.act_norm;
    for row in a.chunks(s.act_dim) {
        for (d, v) in row.iter().enumerate() {
            // The clean sample is clipped to [−1, 1] before denormalizing.
            assert!(
                v.is_finite() && *v >= n.min[d] - 1e-5 && *v <= n.max[d] + 1e-5,
                "action {v} outside [{}, {}]",
                n.min[d],
                n.max[d]
            );
        }
    }
    assert_eq!(a, p.plan(&obs, 7), "same seed, same plan");
    assert_ne!(a, p.plan(&obs, 8), "the starting noise comes from the seed");
}

#[test]
fn dp_checkpoint_save_then_load_gives_identical_plans() {
    let p = train(1);
    let dir = std::env::temp_dir().join(format!("vfaug-dp-ckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    p.save(&dir).expect("saves");
    let q = match Policy::load(&dir, 1).expect("loads") {
        Policy::Dp(q) => q,
        Policy::Mlp(_) => panic!("loaded an MLP"),
    };
    let obs = [0.0f32, -0.2, 0.01, 0.0, -0.2, 0.0];
    assert_eq!(p.plan(&obs, 1), q.plan(&obs, 1), "bit-identical plans");
    assert_eq!(q.sidecar.dataset_sha256, "sha");
    // A sidecar whose architecture disagrees with the weights is refused.
    let side = dir.join("policy.json");
    let text = std::fs::read_to_string(&side).expect("sidecar");
    std::fs::write(
        &side,
        text.replace("\"channels\": [\n      16,", "\"channels\": [\n      24,"),
    )
    .expect("write");
    let e = DpPolicy::load(&dir, 1).expect_err("shape mismatch");
    assert!(e.to_string().contains("does not match"), "{e}");
    // An MLP loader refuses a DP checkpoint by name.
    let e = vfaug_policy::MlpPolicy::load(&dir, 1).expect_err("class");
    assert!(e.to_string().contains("is not \"mlp\""), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
