//! Two policies' yaw actions on the same states: the states a trace recorded after a
//! re-placement (`vfaug eval --trace DIR`), fed to a Diffusion Policy and to an MLP.
//!
//! Why: a trace of the DP alone cannot tell a DP that does not turn from a DP that drifted into
//! states where turning is not needed. On the states of the MLP's own recoveries, the wanted
//! turn is known (the MLP makes it), so the DP's answer there measures what it learned.
//!
//! usage (build with `--workspace`, so the dependencies keep the workspace's features):
//! `cargo build --release --workspace --examples &&
//!  target/release/examples/same_states DP_DIR MLP_DIR TRACE.jsonl [EPISODES]`
//!
//! Prints, per step since the re-placement, the median yaw error of the traced states and the
//! median yaw action of each policy towards the cube's nearest face (rad per control step).

use std::io::BufRead;
use vfaug_policy::{DpPolicy, MlpPolicy, Policy, RelYaw};

type Error = Box<dyn std::error::Error>;

/// Layout v2 (docs/dataset.md): `ee_yaw_cos_sin` at 3, `cube_quat` (x, y, z, w) at 9; the
/// cube's yaw is 4-fold symmetric.
const REL: RelYaw = RelYaw {
    ee_cos_sin: 3,
    quat: 9,
    order: 4,
};
const LAYOUT: u32 = 2;
const STEPS: usize = 12;

/// The gripper's yaw minus the cube's, wrapped to the nearest face (radians): the angle of
/// [`RelYaw`]'s feature, which is 4 × (cube − gripper), brought back.
fn yaw_error(o: &[f32]) -> f64 {
    let [c, s] = REL.of(o);
    -(s as f64).atan2(c as f64) / REL.order as f64
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    x.get(x.len() / 2).copied().unwrap_or(f64::NAN)
}

fn load(dir: &str) -> Result<Policy, Error> {
    Ok(Policy::load(dir.as_ref(), LAYOUT)?)
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dp, mlp, trace, rest @ ..] = args.as_slice() else {
        return Err("usage: same_states DP_DIR MLP_DIR TRACE.jsonl [EPISODES]".into());
    };
    let episodes: usize = rest.first().map_or(Ok(40), |s| s.parse())?;
    let (Policy::Dp(dp), Policy::Mlp(mlp)) = (load(dp)?, load(mlp)?) else {
        return Err("expected a Diffusion Policy and then an MLP checkpoint".into());
    };
    let (dp, mlp): (Box<DpPolicy>, Box<MlpPolicy>) = (dp, mlp);
    let file = std::fs::File::open(trace).map_err(|e| format!("{trace}: {e}"))?;
    // Per step since the re-placement: (yaw error, MLP's turn, DP's turn), the turns signed so
    // that positive reduces the error.
    let mut rows: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); STEPS];
    for (n, line) in std::io::BufReader::new(file)
        .lines()
        .take(episodes)
        .enumerate()
    {
        let ep: serde_json::Value = serde_json::from_str(&line?)?;
        let Some(fired) = ep["fired_at"].as_u64().map(|f| f as usize) else {
            continue;
        };
        let obs: Vec<Vec<f32>> = serde_json::from_value(ep["obs"].clone())?;
        for (k, row) in rows.iter_mut().enumerate() {
            let t = fired + k;
            if t >= obs.len() {
                break;
            }
            // The DP's observation history, oldest first (the first frame repeated before it).
            let h = dp.spec().obs_horizon;
            let history: Vec<f32> = (0..h)
                .flat_map(|j| obs[(t + j + 1).saturating_sub(h)].iter().copied())
                .collect();
            let e = yaw_error(&obs[t]);
            let turn = |a: f32| -(a as f64) * e.signum();
            let m = mlp.act_batch(&obs[t]);
            let d = dp.plan(&history, 1234 + n as u64);
            row.push((e.abs().to_degrees(), turn(m[3]), turn(d[3])));
        }
    }
    println!("step  states  |yaw error|°  MLP turn  DP turn  (medians; rad per step)");
    for (k, r) in rows.iter().enumerate() {
        let col = |f: fn(&(f64, f64, f64)) -> f64| median(r.iter().map(f).collect());
        println!(
            "{k:4} {:7} {:12.1} {:9.4} {:8.4}",
            r.len(),
            col(|x| x.0),
            col(|x| x.1),
            col(|x| x.2)
        );
    }
    Ok(())
}
