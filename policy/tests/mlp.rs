//! The MLP learns a fixed mapping, and a checkpoint reproduces its actions exactly.

use vfaug_policy::{MinMax, MlpPolicy, MlpSpec, Samples, TrainSpec, train_mlp};

/// A fixed nonlinear mapping 4 → 2.
fn data(n: usize) -> Samples {
    let mut s = Samples {
        obs_dim: 4,
        act_dim: 2,
        ..Default::default()
    };
    for i in 0..n {
        let x: Vec<f32> = (0..4)
            .map(|d| ((i * 7 + d * 13) % 97) as f32 / 97.0 - 0.5)
            .collect();
        s.obs.extend_from_slice(&x);
        s.act.push(x[0] * x[1] + 0.5 * x[2]);
        s.act.push((3.0 * x[3]).sin() * 0.2 + 10.0);
    }
    s
}

fn spec() -> MlpSpec {
    MlpSpec {
        obs_dim: 4,
        act_dim: 2,
        hidden: 64,
        layers: 2,
        obs_horizon: 1,
    }
}

#[test]
fn loss_falls_on_a_small_fixed_dataset() {
    let d = data(512);
    let p = train_mlp(
        &d,
        spec(),
        TrainSpec {
            epochs: 30,
            batch: 64,
            ..Default::default()
        },
        "test",
        1,
        |_, _, _| {},
    )
    .expect("trains");
    let l = &p.sidecar.stats.epoch_loss;
    assert!(l.iter().all(|v| v.is_finite()));
    assert!(
        l[l.len() - 1] < 0.2 * l[0],
        "loss {} → {}",
        l[0],
        l[l.len() - 1]
    );
}

#[test]
fn checkpoint_save_then_load_gives_identical_actions() {
    let d = data(256);
    let p = train_mlp(
        &d,
        spec(),
        TrainSpec {
            epochs: 3,
            batch: 64,
            ..Default::default()
        },
        "abc",
        1,
        |_, _, _| {},
    )
    .expect("trains");
    let dir = std::env::temp_dir().join(format!("vfaug-ckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    p.save(&dir).expect("saves");
    let q = MlpPolicy::load(&dir, 1).expect("loads");
    let x = &d.obs[..4 * 10];
    assert_eq!(p.act_batch(x), q.act_batch(x), "bit-identical actions");
    assert_eq!(q.sidecar.dataset_sha256, "abc");
    // Another layout version, a broken sidecar, missing weights: clear errors.
    let e = MlpPolicy::load(&dir, 2).expect_err("layout");
    assert!(e.to_string().contains("layout"), "{e}");
    std::fs::write(dir.join("policy.json"), "{").expect("w");
    let e = MlpPolicy::load(&dir, 1).expect_err("sidecar");
    assert!(e.to_string().contains("policy.json"), "{e}");
    p.save(&dir).expect("saves");
    std::fs::remove_file(dir.join("model.safetensors")).expect("rm");
    let e = MlpPolicy::load(&dir, 1).expect_err("weights");
    assert!(e.to_string().contains("model.safetensors"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn minmax_round_trip_and_constant_dimensions() {
    let rows = vec![0.0, 5.0, 2.0, 5.0, 4.0, 5.0];
    let m = MinMax::fit(&rows, 2);
    let mut v = rows.clone();
    m.normalize(&mut v);
    assert_eq!(v[0], -1.0);
    assert_eq!(v[4], 1.0);
    assert!(
        v.iter().all(|x| x.is_finite()),
        "a constant dimension stays finite"
    );
    m.denormalize(&mut v);
    for (a, b) in v.iter().zip(&rows) {
        assert!((a - b).abs() < 1e-6);
    }
}

#[test]
fn a_step_budget_runs_exactly_that_many_steps_whatever_the_data_size() {
    // 200 samples in batches of 64 are 4 steps a pass: 10 steps are 2 full passes and 2 steps of
    // a third, and a dataset 3× larger gets the same 10 steps (not 3× as many, as epochs would).
    for (n, passes) in [(200, 3), (600, 1)] {
        let mut steps_seen = 0;
        let p = train_mlp(
            &data(n),
            spec(),
            TrainSpec {
                epochs: 99,
                steps: Some(10),
                batch: 64,
                ..Default::default()
            },
            "budget",
            1,
            |_, s, _| steps_seen = s,
        )
        .expect("trains");
        let st = &p.sidecar.stats;
        assert_eq!((st.steps, steps_seen), (10, 10), "{n} samples");
        assert_eq!(st.epoch_loss.len(), passes, "{n} samples");
        assert!(st.epoch_loss.iter().all(|l| l.is_finite()));
    }
    let spec = TrainSpec {
        steps: Some(10),
        batch: 64,
        ..Default::default()
    };
    assert_eq!(spec.schedule(200), (10, 3));
    assert_eq!(
        TrainSpec {
            steps: None,
            epochs: 2,
            batch: 64,
            ..spec
        }
        .schedule(200),
        (8, 2)
    );
}
