//! Which shard this run is: from `--shard-index/--shard-count` or the scheduler's environment
//! (Slurm job arrays, Kubernetes Indexed Jobs).

use crate::Context;
use serde::{Deserialize, Serialize};

/// Which shard of how many.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardSpec {
    /// 0-based index.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

/// Where the shard index and count came from (for the log and the manifest).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resolved {
    /// The shard.
    pub spec: ShardSpec,
    /// A human-readable description of the source, e.g. `--shard-index/--shard-count`.
    pub source: String,
}

fn env_u64(env: &dyn Fn(&str) -> Option<String>, name: &str) -> crate::Result<Option<u64>> {
    match env(name) {
        None => Ok(None),
        Some(v) if v.trim().is_empty() => Ok(None),
        Some(v) => v.trim().parse::<u64>().map(Some).map_err(|_| {
            crate::err!("{name}={v:?} is not a non-negative integer (a shard index or count)")
        }),
    }
}

/// The shard from the scheduler's environment: a Slurm job array (`SLURM_ARRAY_TASK_ID` minus
/// `SLURM_ARRAY_TASK_MIN`, divided by `SLURM_ARRAY_TASK_STEP`, of `SLURM_ARRAY_TASK_COUNT`) or a
/// Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` of `VFAUG_SHARD_COUNT`).
fn from_env(env: &dyn Fn(&str) -> Option<String>) -> crate::Result<Option<Resolved>> {
    let mut found = Vec::new();
    if let Some(id) = env_u64(env, "SLURM_ARRAY_TASK_ID")? {
        let count = env_u64(env, "SLURM_ARRAY_TASK_COUNT")?.context(
            "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not (Slurm sets both for \
             a job array)",
        )?;
        let min = env_u64(env, "SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = env_u64(env, "SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let max = env_u64(env, "SLURM_ARRAY_TASK_MAX")?;
        crate::ensure!(
            id >= min && (id - min) % step == 0,
            "SLURM_ARRAY_TASK_ID={id} is not on the array's grid (min {min}, step {step})"
        );
        if let Some(max) = max {
            crate::ensure!(
                (max - min) / step + 1 == count,
                "the job array is not a contiguous range (SLURM_ARRAY_TASK_MIN={min}, MAX={max}, \
                 STEP={step}, COUNT={count}): submit it as --array=0-{}",
                count.saturating_sub(1)
            );
        }
        found.push(Resolved {
            spec: ShardSpec {
                index: (id - min) / step,
                count,
            },
            source: format!(
                "Slurm job array (SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_MIN={min}, \
                 SLURM_ARRAY_TASK_COUNT={count})"
            ),
        });
    }
    if let Some(index) = env_u64(env, "JOB_COMPLETION_INDEX")? {
        let count = env_u64(env, "VFAUG_SHARD_COUNT")?.context(
            "JOB_COMPLETION_INDEX is set (a Kubernetes Indexed Job) but VFAUG_SHARD_COUNT is \
             not: set it to the Job's `completions`",
        )?;
        found.push(Resolved {
            spec: ShardSpec { index, count },
            source: format!(
                "Kubernetes Indexed Job (JOB_COMPLETION_INDEX={index}, VFAUG_SHARD_COUNT={count})"
            ),
        });
    }
    match found.as_slice() {
        [] => Ok(None),
        [one] => Ok(Some(one.clone())),
        [a, b, ..] if a.spec == b.spec => Ok(Some(a.clone())),
        [a, b, ..] => crate::bail!(
            "the scheduler environment contradicts itself: {} says shard {} of {}, {} says {} of {}",
            a.source,
            a.spec.index,
            a.spec.count,
            b.source,
            b.spec.index,
            b.spec.count
        ),
    }
}

/// Decides which shard this run is: the `--shard-index/--shard-count` flags if given, else the
/// scheduler's environment (`env`, normally `std::env::var`), else none (an unsharded run).
/// Flags that disagree with a scheduler environment that is also present are an error: that is
/// almost always a script that gives every array task the same index.
pub fn resolve(
    index: Option<u64>,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> crate::Result<Option<Resolved>> {
    let from_env = from_env(env)?;
    let flags = match (index, count) {
        (Some(index), Some(count)) => Some(ShardSpec { index, count }),
        (None, None) => None,
        (Some(_), None) => crate::bail!("--shard-index needs --shard-count"),
        (None, Some(_)) => crate::bail!("--shard-count needs --shard-index"),
    };
    let r = match (flags, from_env) {
        (Some(spec), Some(e)) if e.spec != spec => crate::bail!(
            "--shard-index {} --shard-count {} contradicts the {}, which says shard {} of {}",
            spec.index,
            spec.count,
            e.source,
            e.spec.index,
            e.spec.count
        ),
        (Some(spec), _) => Resolved {
            spec,
            source: "--shard-index/--shard-count".into(),
        },
        (None, Some(e)) => e,
        (None, None) => return Ok(None),
    };
    crate::ensure_usage!(r.spec.count >= 1, "the shard count must be at least 1");
    crate::ensure_usage!(
        r.spec.index < r.spec.count,
        "shard index {} is out of range for {} shards (from {}): indices are 0..{}",
        r.spec.index,
        r.spec.count,
        r.source,
        r.spec.count - 1
    );
    Ok(Some(r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shard::manifest::slice;
    use std::collections::HashMap;

    fn env(vars: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn slices_tile_the_planned_items_for_any_count() {
        for planned in [0u64, 1, 7, 20, 608] {
            for count in 1..=9 {
                let mut next = 0;
                for index in 0..count {
                    let (a, b) = slice(planned, ShardSpec { index, count });
                    assert_eq!(a, next);
                    assert!(b >= a);
                    next = b;
                }
                assert_eq!(next, planned);
            }
        }
    }

    #[test]
    fn slurm_array_offsets_and_steps_map_to_dense_indices() {
        let r = resolve(
            None,
            None,
            &env(&[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_MIN", "3"),
                ("SLURM_ARRAY_TASK_MAX", "7"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
                ("SLURM_ARRAY_TASK_STEP", "2"),
            ]),
        )
        .expect("valid")
        .expect("sharded");
        assert_eq!(r.spec, ShardSpec { index: 1, count: 3 });
        assert!(r.source.contains("Slurm"), "{}", r.source);
        // A list like --array=1,5,7 is not a dense range.
        let e = resolve(
            None,
            None,
            &env(&[
                ("SLURM_ARRAY_TASK_ID", "5"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_MAX", "7"),
                ("SLURM_ARRAY_TASK_COUNT", "3"),
            ]),
        )
        .expect_err("not contiguous");
        assert!(e.to_string().contains("contiguous"), "{e}");
    }

    #[test]
    fn kubernetes_index_needs_a_count_and_flags_must_agree_with_the_environment() {
        let k8s = env(&[("JOB_COMPLETION_INDEX", "2"), ("VFAUG_SHARD_COUNT", "4")]);
        let r = resolve(None, None, &k8s).expect("ok").expect("sharded");
        assert_eq!(r.spec, ShardSpec { index: 2, count: 4 });
        assert!(resolve(Some(2), Some(4), &k8s).is_ok());
        let e = resolve(Some(0), Some(4), &k8s).expect_err("contradiction");
        assert!(e.to_string().contains("contradicts"), "{e}");
        let e = resolve(None, None, &env(&[("JOB_COMPLETION_INDEX", "2")])).expect_err("count");
        assert!(e.to_string().contains("VFAUG_SHARD_COUNT"), "{e}");
        let e = resolve(Some(3), Some(3), &env(&[])).expect_err("range");
        assert!(e.to_string().contains("out of range"), "{e}");
        assert_eq!(resolve(None, None, &env(&[])).expect("ok"), None);
        let e = resolve(None, None, &env(&[("SLURM_ARRAY_TASK_ID", "x")])).expect_err("parse");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_ID"), "{e}");
    }
}
