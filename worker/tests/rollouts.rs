//! Velocity-field rollouts from perturbed starts converge to the demonstration and succeed.

use vfaug_protocol::Config;
use vfaug_protocol::episodes::Episode;
use vfaug_worker::CubeLiftEnv;
use vfaug_worker::demos::generate_demo;
use vfaug_worker::rollout::{StartKind, rollout};

fn demos(cfg: &Config, env: &mut CubeLiftEnv, n: u64) -> Vec<Episode> {
    (0..n)
        .filter_map(|id| generate_demo(cfg, env, 1, id, false).result.ok())
        .filter(|d| d.success)
        .collect()
}

/// Perturbed starts within 10 cm around τ: the distance shrinks after a short transient and
/// at least 95 % of rollouts lift the cube. (`vfaug augment --per-demo 5` on 200 demos runs the
/// 1,000-start version; see the issue note.)
#[test]
fn rollouts_around_demos_converge_and_succeed() {
    let mut cfg = Config::default();
    cfg.field.strategy = vfaug_protocol::Strategy::Around;
    assert_eq!(cfg.field.radius, [0.01, 0.10]);
    let mut env = CubeLiftEnv::new(&cfg.task);
    let demos = demos(&cfg, &mut env, 20);
    let (mut ok, mut n, mut shrunk) = (0, 0, 0);
    for d in &demos {
        for k in 0..5 {
            let r = rollout(&cfg, &mut env, d, 1, k);
            assert_eq!(r.start.kind, StartKind::Around);
            n += 1;
            ok += r.episode.success as u32;
            // After a transient of 20 steps the distance to τ is down to a fifth (or < 1 mm).
            let (d0, d20) = (r.distance[0], r.distance[20.min(r.distance.len() - 1)]);
            if d20 <= (0.2 * d0).max(1e-3) {
                shrunk += 1;
            } else {
                eprintln!("demo {} k {k}: distance {d0:.4} -> {d20:.4}", d.id.demo_id);
            }
        }
    }
    eprintln!("success {ok}/{n}, shrunk {shrunk}/{n}");
    assert!(ok as f64 >= 0.95 * n as f64, "success {ok}/{n}");
    assert!(shrunk as f64 >= 0.95 * n as f64, "shrunk {shrunk}/{n}");
}

#[test]
fn uniform_starts_find_their_phase_and_mostly_succeed() {
    let mut cfg = Config::default();
    cfg.field.strategy = vfaug_protocol::Strategy::Around;
    cfg.field.uniform_share = 1.0;
    let mut env = CubeLiftEnv::new(&cfg.task);
    let demos = demos(&cfg, &mut env, 10);
    let (mut ok, mut n) = (0, 0);
    for d in &demos {
        for k in 0..3 {
            let r = rollout(&cfg, &mut env, d, 2, k);
            assert_eq!(r.start.kind, StartKind::Uniform);
            n += 1;
            ok += r.episode.success as u32;
        }
    }
    eprintln!("uniform starts: {ok}/{n}");
    assert!(ok as f64 >= 0.7 * n as f64, "{ok}/{n}");
}

#[test]
fn rollout_depends_only_on_seed_demo_and_k() {
    let cfg = Config::default();
    let mut env = CubeLiftEnv::new(&cfg.task);
    let demos = demos(&cfg, &mut env, 3);
    let a = rollout(&cfg, &mut env, &demos[2], 9, 4).episode;
    // Run something else in between: nothing carries over.
    let _ = rollout(&cfg, &mut env, &demos[0], 9, 1);
    let mut fresh = CubeLiftEnv::new(&cfg.task);
    let b = rollout(&cfg, &mut fresh, &demos[2], 9, 4).episode;
    assert_eq!(a, b);
    let c = rollout(&cfg, &mut fresh, &demos[2], 9, 5).episode;
    assert_ne!(a.obs[0], c.obs[0], "another k draws another start");
}

/// Regression: a start displaced low beside the cube used to be pulled straight at the
/// reference and knock the cube over (demo 1, k 0 of seed 1); the clearance filter prevented it.
/// The stateless field recovers from this start with and without the filter (the cone's own
/// test is `field::tests::beside_the_cube_at_grasp_height_the_field_rises`, and the failure
/// geometries are in `field_recovers.rs`).
#[test]
fn low_start_beside_the_cube_does_not_knock_it_over() {
    let mut cfg = Config::default();
    cfg.field.strategy = vfaug_protocol::Strategy::Around;
    let mut env = CubeLiftEnv::new(&cfg.task);
    let d = generate_demo(&cfg, &mut env, 1, 1, false)
        .result
        .expect("plans");
    let r = rollout(&cfg, &mut env, &d, 1, 0);
    assert!(r.episode.success, "{:?}", r.start);
    let mut no_filter = cfg.clone();
    no_filter.field.clearance = 0.0;
    let r = rollout(&no_filter, &mut env, &d, 1, 0);
    assert!(r.episode.success, "without the filter: {:?}", r.start);
}

/// The rollout job restores the world the demonstration job saved at each start
/// (`vfaug_worker::starts`) instead of replaying the demonstration: the same episodes as
/// replaying, for the around and the object strategies (the object one copies the physics at
/// every start step of the lift steps it expects and keeps the demonstration's afterwards),
/// beyond the saved rounds too (replayed).
#[test]
fn rollouts_from_saved_starts_equal_replayed_rollouts() {
    use vfaug_worker::job::{Cache, JobKind, run_item};
    use vfaug_worker::rollout::rollout_from;
    use vfaug_worker::starts::{Starts, rounds};
    for strategy in [
        vfaug_protocol::Strategy::Around,
        vfaug_protocol::Strategy::Object,
    ] {
        let mut cfg = Config::default();
        cfg.field.strategy = strategy;
        cfg.dataset.demos = 3;
        cfg.dataset.rollouts = 6;
        let mut env = CubeLiftEnv::new(&cfg.task);
        let mut cache = Cache::with_starts(Starts::in_memory());
        let kind = JobKind::Demos {
            random_start: false,
        };
        let mut after_first = Default::default();
        let demos: Vec<Episode> = (0..3)
            .filter_map(|i| {
                let r = run_item(&cfg, &mut env, &mut cache, 4, &kind, i).expect("demo");
                if i == 0 {
                    after_first = cache.starts.stats;
                }
                r.outcome.ok()
            })
            .collect();
        assert_eq!(demos.len(), 3);
        let saved = cache.starts.stats.saved;
        assert!(saved >= 6, "{strategy:?}: {saved} starts saved");
        // Once a demonstration has shown where they lift, the next ones copy the physics only
        // at the starts they keep (the object strategy's fixed window took 3,764 copies for the default job's 743 starts).
        let st = cache.starts.stats;
        assert_eq!(
            st.copied - after_first.copied,
            st.saved - after_first.saved,
            "{strategy:?}: {st:?} ({after_first:?} after the first demonstration)"
        );
        let n = demos.len() as u64;
        // Rounds 0..rounds are saved; one more round is replayed.
        for i in 0..n * (rounds(&cfg) as u64 + 1) {
            let (d, k) = (&demos[(i % n) as usize], (i / n) as u32);
            let got = rollout_from(&cfg, &mut env, &mut cache.starts, d, 4, k);
            let want = rollout(&cfg, &mut CubeLiftEnv::new(&cfg.task), d, 4, k);
            assert_eq!(got.episode, want.episode, "{strategy:?} item {i}");
            assert_eq!(got.start, want.start, "{strategy:?} item {i}");
            if i + 1 == n * rounds(&cfg) as u64 {
                // Every start of the saved rounds is restored: the object strategy's window
                // around t_grasp holds these demonstrations' lift steps.
                let st = cache.starts.stats;
                assert_eq!(st.replayed_steps, 0, "{strategy:?}: {st:?}");
            }
        }
        let st = cache.starts.stats;
        assert!(st.restored >= 5, "{strategy:?}: {st:?}");
        assert!(st.replayed >= n, "{strategy:?}: {st:?}");
    }
}
