//! The Diffusion Policy learns action chunks, samples within the normalized range, and a
//! checkpoint reproduces its plans exactly.

use vfaug_policy::{
    DenoiserKind, DpPolicy, DpSpec, HistoryJump, Policy, Samples, Snapshots, TrainSpec, train_dp,
    train_dp_snapshots,
};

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

fn resmlp() -> DpSpec {
    DpSpec {
        denoiser: DenoiserKind::Resmlp,
        width: 64,
        blocks: 2,
        ..spec()
    }
}

fn train_spec(epochs: usize) -> TrainSpec {
    TrainSpec {
        epochs,
        steps: None,
        batch: 64,
        lr: 2e-3,
        weight_decay: 1e-6,
        seed: 3,
        history_jump: None,
    }
}

fn train_with(spec: DpSpec, epochs: usize) -> DpPolicy {
    train_dp(&data(24), spec, train_spec(epochs), "sha", 1, |_, _, _| {}).expect("trains")
}

fn train(epochs: usize) -> DpPolicy {
    train_with(spec(), epochs)
}

#[test]
fn dp_loss_falls_on_a_small_fixed_dataset() {
    for s in [spec(), resmlp()] {
        loss_falls(train_with(s, 12));
    }
}

fn loss_falls(p: DpPolicy) {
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
fn resmlp_checkpoint_save_then_load_gives_identical_plans() {
    let p = train_with(resmlp(), 1);
    let dir = std::env::temp_dir().join(format!("vfaug-dp-resmlp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    p.save(&dir).expect("saves");
    let q = DpPolicy::load(&dir, 1).expect("loads");
    assert_eq!(q.spec().denoiser, DenoiserKind::Resmlp);
    let obs = [0.0f32, -0.2, 0.01, 0.0, -0.2, 0.0];
    assert_eq!(p.plan(&obs, 1), q.plan(&obs, 1), "bit-identical plans");
    // A U-Net's weights are not read as a residual MLP's.
    let side = dir.join("policy.json");
    let text = std::fs::read_to_string(&side).expect("sidecar");
    std::fs::write(&side, text.replace("\"resmlp\"", "\"unet\"")).expect("write");
    let e = DpPolicy::load(&dir, 1).expect_err("denoiser mismatch");
    assert!(e.to_string().contains("does not match"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn snapshots_are_the_policy_as_it_stood_at_their_step() {
    let data = data(24);
    let mut got: Vec<DpPolicy> = Vec::new();
    let mut keep = |p: DpPolicy| {
        got.push(p);
        Ok(())
    };
    let train = TrainSpec {
        steps: Some(9),
        ..train_spec(1)
    };
    let last = train_dp_snapshots(
        &data,
        resmlp(),
        train.clone(),
        "sha",
        1,
        |_, _, _| {},
        Snapshots {
            at: &[3, 9, 50],
            each: &mut keep,
        },
    )
    .expect("trains");
    let steps: Vec<usize> = got.iter().map(|p| p.sidecar.stats.steps).collect();
    assert_eq!(
        steps,
        vec![3, 9],
        "a snapshot past the run's end is never taken"
    );
    let obs = [0.1f32, 0.3, 0.0, 0.12, 0.3, 0.02];
    assert_eq!(
        got[1].plan(&obs, 2),
        last.plan(&obs, 2),
        "the last one is the result"
    );
    assert_ne!(got[0].plan(&obs, 2), last.plan(&obs, 2));
    // A snapshot does not disturb the run: the same training without them ends the same.
    let plain = train_dp(&data, resmlp(), train, "sha", 1, |_, _, _| {}).expect("trains");
    assert_eq!(plain.plan(&obs, 2), last.plan(&obs, 2));
}

#[test]
fn history_jumps_change_the_windows_and_are_checked() {
    // Dimension 1 (the goal) jumps; the velocity (2) is recomputed relative to the position (0).
    let jump = HistoryJump {
        prob: 1.0,
        take: vec![1],
        relative: vec![[2, 1, 0]],
    };
    let with = |j: Option<HistoryJump>| {
        let t = TrainSpec {
            steps: Some(6),
            history_jump: j,
            ..train_spec(1)
        };
        train_dp(&data(24), resmlp(), t, "sha", 1, |_, _, _| {})
    };
    let a = with(None).expect("trains");
    let b = with(Some(jump.clone())).expect("trains");
    let c = with(Some(jump.clone())).expect("trains");
    let obs = [0.1f32, 0.3, 0.0, 0.12, 0.3, 0.02];
    assert_ne!(
        a.plan(&obs, 1),
        b.plan(&obs, 1),
        "the jumps reach the batches"
    );
    assert_eq!(b.plan(&obs, 1), c.plan(&obs, 1), "jumps come from the seed");
    assert_eq!(b.sidecar.train.history_jump, Some(jump.clone()));
    let bad = HistoryJump {
        take: vec![3],
        ..jump.clone()
    };
    let e = with(Some(bad)).expect_err("dimension 3 of 3");
    assert!(e.to_string().contains("dimension 3"), "{e}");
    let e = with(Some(HistoryJump { prob: 1.5, ..jump })).expect_err("prob");
    assert!(e.to_string().contains("prob"), "{e}");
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
    // A sidecar written before the denoiser choice existed still loads, as a U-Net.
    let side = dir.join("policy.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&side).expect("sidecar")).expect("json");
    for k in ["denoiser", "width", "blocks"] {
        v["dp"].as_object_mut().expect("dp").remove(k);
    }
    std::fs::write(&side, v.to_string()).expect("write");
    let old = DpPolicy::load(&dir, 1).expect("loads an older sidecar");
    assert_eq!(old.spec().denoiser, DenoiserKind::Unet);
    assert_eq!(p.plan(&obs, 1), old.plan(&obs, 1));
    p.save(&dir).expect("saves again");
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

/// Regression: burn draws a parameter at its first use, which used to come after the seed lock
/// was released, so a Diffusion Policy trained beside other trainings got another training's
/// random stream (Table I's "w/o aug" DPs differed between two runs of the same seeds).
#[test]
fn trainings_side_by_side_give_the_models_they_give_alone() {
    let data = data(8);
    let one = |seed: u64| {
        let t = TrainSpec {
            seed,
            steps: Some(2),
            ..train_spec(1)
        };
        let p = train_dp(&data, resmlp(), t, "sha", 1, |_, _, _| {}).expect("trains");
        p.plan(&[0.0f32, -0.2, 0.01, 0.0, -0.2, 0.0], 1)
    };
    let seeds: Vec<u64> = (1..=12).collect();
    let alone: Vec<Vec<f32>> = seeds.iter().map(|&s| one(s)).collect();
    let together: Vec<Vec<f32>> = std::thread::scope(|s| {
        let hs: Vec<_> = seeds
            .iter()
            .map(|&seed| s.spawn(move || one(seed)))
            .collect();
        hs.into_iter()
            .map(|h| h.join().expect("no panic"))
            .collect()
    });
    assert_eq!(alone, together);
}
