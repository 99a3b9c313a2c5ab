//! Velocity-field rollouts from perturbed starts converge to the demonstration and succeed.

use vfaug_protocol::Config;
use vfaug_protocol::episodes::Episode;
use vfaug_worker::CubeLiftEnv;
use vfaug_worker::demos::generate_demo;
use vfaug_worker::rollout::rollout;

fn demos(cfg: &Config, env: &mut CubeLiftEnv, n: u64) -> Vec<Episode> {
    (0..n)
        .filter_map(|id| generate_demo(cfg, env, 1, id, false).result.ok())
        .filter(|d| d.success)
        .collect()
}

#[test]
fn rollouts_around_demos_converge_and_succeed() {
    let cfg = Config::default();
    let mut env = CubeLiftEnv::new(&cfg.task);
    let demos = demos(&cfg, &mut env, 10);
    let (mut ok, mut n) = (0, 0);
    for d in &demos {
        for k in 0..6 {
            let r = rollout(&cfg, &mut env, d, 1, k);
            n += 1;
            ok += r.episode.success as u32;
            if !r.episode.success {
                eprintln!(
                    "demo {} k {k}: {:?} steps {} d0 {:.3} dmax {:.3} dend {:.3} lift {:.3}",
                    d.id.demo_id,
                    r.start,
                    r.episode.obs.len(),
                    r.distance[0],
                    r.distance.iter().cloned().fold(0.0, f32::max),
                    r.distance.last().unwrap_or(&0.0),
                    env.cube_lift()
                );
            }
        }
    }
    eprintln!("{ok}/{n}");
    assert!(ok as f64 >= 0.95 * n as f64, "{ok}/{n}");
}
