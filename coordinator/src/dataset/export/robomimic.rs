//! robomimic's HDF5 dataset (also MimicGen's), written episode by episode as the MCAP file is
//! streamed ([`crate::dataset::stream`]) by vfaug's own streaming writer ([`super::hdf5`]):
//! each episode's objects go to the file as it is read, and only their names and addresses
//! are kept, so memory is flat in the dataset's size (`docs/dataset.md` has the figures).
//!
//! Layout, as robomimic's `SequenceDataset` reads it:
//! * `data` (attributes `total`: transitions, `env_args`: JSON with `env_name`, `type` 2 —
//!   robomimic's Gym type: the task is `vfaug.CubeLiftEnv` — and `env_kwargs`: run seed,
//!   control period, layout and dataset versions, the configuration);
//! * `data/demo_<i>` (attributes `num_samples`, and the source kept: `source` demo / field / rnd,
//!   `demo_id`, `k`, `success`): `obs/<key>` and `next_obs/<key>` float32 `[T, d]` for every
//!   observation field (`ee_pos`, `ee_yaw_cos_sin`, …), `actions` float32 `[T, 5]`, `rewards`
//!   float64 `[T]` (1 on the last step of a successful episode), `dones` int64 `[T]` (1 on the
//!   last step). vfaug stores the observation each action was taken in, not the one after the
//!   last action, so the last `next_obs` repeats the last `obs`;
//! * `mask/train`, `mask/valid`: filter keys (every tenth episode, `i % 10 == 9`, is held out,
//!   so the split does not depend on a random draw); `mask/demo`, `mask/field`, `mask/rnd`: the
//!   episodes of each source present, for training on a part (robomimic's `hdf5_filter_key`).
//!
//! `--out DIR` gets `DIR/dataset.hdf5`, `--out FILE.hdf5` (or `.h5`) that file; either is written
//! under a temporary name and renamed when complete.

use crate::Context;
use crate::dataset::export::hdf5::{Attr, Dtype, H5Writer};
use crate::dataset::export::table::le_bytes;
use crate::dataset::stream::{DatasetStream, StreamSummary};
use std::path::Path;
use vfaug_protocol::Observation;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

/// A filter key's element: a demo's name as robomimic's own files store them, a fixed-length,
/// null-padded ASCII string (numpy `S16`; h5py reads `bytes`, which robomimic decodes).
const NAME_LEN: usize = 16;

/// The file's name in an `--out` directory.
pub const FILE_NAME: &str = "dataset.hdf5";

/// Which share of the episodes is held out for validation: episode `i` with `i % 10 == 9`.
pub fn is_valid(i: usize) -> bool {
    i % 10 == 9
}

/// Writes the robomimic file of `dataset` at `tmp` (the caller renames it into place).
pub fn write(dataset: &DatasetStream, tmp: &Path) -> crate::Result<StreamSummary> {
    let file = || tmp.display().to_string();
    let mut h5 = H5Writer::create(tmp).with_context(|| format!("creating {}", file()))?;
    // (name, object header, source, held out) of every episode written so far.
    let mut demos: Vec<(String, u64, &'static str, bool)> = Vec::new();
    let summary = dataset.for_each_episode(|i, ep| {
        crate::util::signal::check()?;
        let name = format!("demo_{i}");
        let t = ep.actions.len() as u64;
        let mut obs = Vec::new();
        let mut next = Vec::new();
        let put = |h5: &mut H5Writer, dtype, dims: &[u64], data: &[u8]| {
            h5.dataset(dtype, dims, data, &[])
                .with_context(|| format!("writing data/{name} to {}", file()))
        };
        for &(key, off, len) in &Observation::FIELDS {
            let cur: Vec<f32> = ep
                .obs
                .iter()
                .flat_map(|o| o[off..off + len].iter().copied())
                .collect();
            // The observation after step t is the one step t + 1 was taken in; the last repeats.
            let mut nxt = cur[len.min(cur.len())..].to_vec();
            nxt.extend_from_slice(&cur[cur.len().saturating_sub(len)..]);
            let dims = [t, len as u64];
            obs.push((
                key,
                put(
                    &mut h5,
                    Dtype::F32,
                    &dims,
                    &le_bytes(&cur, f32::to_le_bytes),
                )?,
            ));
            next.push((
                key,
                put(
                    &mut h5,
                    Dtype::F32,
                    &dims,
                    &le_bytes(&nxt, f32::to_le_bytes),
                )?,
            ));
        }
        let actions: Vec<f32> = ep.actions.iter().flatten().copied().collect();
        let actions = put(
            &mut h5,
            Dtype::F32,
            &[t, ACTION_DIM as u64],
            &le_bytes(&actions, f32::to_le_bytes),
        )?;
        let mut rewards = vec![0.0f64; t as usize];
        let mut dones = vec![0i64; t as usize];
        if let (Some(r), Some(d)) = (rewards.last_mut(), dones.last_mut()) {
            *r = if ep.success { 1.0 } else { 0.0 };
            *d = 1;
        }
        let rewards = put(
            &mut h5,
            Dtype::F64,
            &[t],
            &le_bytes(&rewards, f64::to_le_bytes),
        )?;
        let dones = put(
            &mut h5,
            Dtype::I64,
            &[t],
            &le_bytes(&dones, i64::to_le_bytes),
        )?;
        let at = || format!("writing data/{name} to {}", file());
        let obs = h5.group(&obs, &[]).with_context(at)?;
        let next = h5.group(&next, &[]).with_context(at)?;
        let attrs = [
            Attr::i64("num_samples", t as i64),
            Attr::string("source", ep.id.source.name()),
            Attr::u64("demo_id", ep.id.demo_id),
            Attr::u32("k", ep.id.k),
            Attr::u8("success", u8::from(ep.success)),
        ];
        let links = [
            ("obs", obs),
            ("next_obs", next),
            ("actions", actions),
            ("rewards", rewards),
            ("dones", dones),
        ];
        let g = h5.group(&links, &attrs).with_context(at)?;
        demos.push((name, g, ep.id.source.name(), is_valid(i)));
        Ok(())
    })?;
    let m = dataset.metadata();
    let get = |k: &str| m.get(k).cloned().unwrap_or_default();
    let dt_ns: f64 = get("control_dt_ns").parse().unwrap_or(0.0);
    let env_args = serde_json::json!({
        "env_name": "vfaug.CubeLiftEnv",
        "type": 2,
        "env_kwargs": {
            "run_seed": get("seed").parse::<u64>().ok(),
            "control_dt": dt_ns * 1e-9,
            "layout_version": get("layout_version"),
            "dataset_version": get("dataset_version"),
            "obs_dim": OBS_DIM,
            "action_dim": ACTION_DIM,
            "config_toml": get("config_toml"),
        },
    });
    let at = |what: &str| format!("writing {what} to {}", file());
    let links: Vec<(&str, u64)> = demos.iter().map(|d| (d.0.as_str(), d.1)).collect();
    let data = h5
        .group(
            &links,
            &[
                Attr::i64("total", summary.transitions as i64),
                Attr::string("env_args", &env_args.to_string()),
            ],
        )
        .with_context(|| at("data"))?;
    let mut masks = Vec::new();
    for key in ["train", "valid", "demo", "field", "rnd"] {
        let mut names = Vec::new();
        for (name, _, source, valid) in &demos {
            let member = match key {
                "train" => !valid,
                "valid" => *valid,
                _ => *source == key,
            };
            if member {
                let mut b = [0u8; NAME_LEN];
                let n = name.len().min(NAME_LEN);
                b[..n].copy_from_slice(&name.as_bytes()[..n]);
                names.extend_from_slice(&b);
            }
        }
        // A source with no episodes gets no key (an empty train or valid key is kept).
        if names.is_empty() && !matches!(key, "train" | "valid") {
            continue;
        }
        let n = (names.len() / NAME_LEN) as u64;
        let ds = h5
            .dataset(Dtype::FixedString(NAME_LEN as u32), &[n], &names, &[])
            .with_context(|| at(&format!("mask/{key}")))?;
        masks.push((key, ds));
    }
    let mask = h5.group(&masks, &[]).with_context(|| at("mask"))?;
    let meta = serde_json::to_string(m).context("encoding the metadata")?;
    let root = h5
        .group(
            &[("data", data), ("mask", mask)],
            &[Attr::string("vfaug_metadata", &meta)],
        )
        .with_context(|| at("the root group"))?;
    h5.finish(root)
        .with_context(|| format!("closing {}", file()))?;
    Ok(summary)
}
