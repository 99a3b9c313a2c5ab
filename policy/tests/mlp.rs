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
