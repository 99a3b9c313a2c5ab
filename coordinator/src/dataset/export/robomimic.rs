//! robomimic's HDF5 dataset (also MimicGen's), written episode by episode as the MCAP file is
//! streamed ([`crate::dataset::stream`]). The reading side is flat in the dataset's size; the
//! writer (rust-hdf5) is not: it holds every object header until the file is closed
//! (`docs/dataset.md` has the figures).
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
use crate::dataset::stream::{DatasetStream, StreamSummary};
use rust_hdf5::H5File;
use std::path::Path;
use vfaug_protocol::Observation;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

fn h5<T>(r: Result<T, rust_hdf5::Hdf5Error>, what: impl FnOnce() -> String) -> crate::Result<T> {
    r.map_err(|e| crate::err!("{}: {e}", what()))
}

/// A demo's name as robomimic's own files store filter keys: a fixed-length, null-padded ASCII
/// string (numpy `S16`; h5py reads `bytes`, which robomimic decodes). rust-hdf5 0.7 writes an
/// empty variable-length string dataset that h5py cannot open, and a key may be empty.
#[derive(Debug, Clone, Copy)]
#[repr(transparent)]
struct DemoName(#[allow(dead_code, reason = "read by rust-hdf5 as the element bytes")] [u8; 16]);

impl DemoName {
    fn new(name: &str) -> Self {
        let mut b = [0u8; 16];
        let n = name.len().min(16);
        b[..n].copy_from_slice(&name.as_bytes()[..n]);
        Self(b)
    }
}

impl rust_hdf5::types::H5Type for DemoName {
    fn hdf5_type() -> rust_hdf5::DatatypeMessage {
        rust_hdf5::DatatypeMessage::fixed_string(16)
    }
    fn element_size() -> usize {
        16
    }
}

/// The file's name in an `--out` directory.
pub const FILE_NAME: &str = "dataset.hdf5";

/// Which share of the episodes is held out for validation: episode `i` with `i % 10 == 9`.
pub fn is_valid(i: usize) -> bool {
    i % 10 == 9
}

/// Writes the robomimic file of `dataset` at `tmp` (the caller renames it into place).
pub fn write(dataset: &DatasetStream, tmp: &Path) -> crate::Result<StreamSummary> {
    let file = h5(H5File::create(tmp), || {
        format!("creating {}", tmp.display())
    })?;
    let data = h5(file.create_group("data"), || "creating group data".into())?;
    let mut names: Vec<(String, &'static str, bool)> = Vec::new();
    let summary = dataset.for_each_episode(|i, ep| {
        crate::util::signal::check()?;
        let name = format!("demo_{i}");
        let at = || format!("writing data/{name}");
        let g = h5(data.create_group(&name), at)?;
        let t = ep.actions.len();
        let obs = h5(g.create_group("obs"), at)?;
        let next = h5(g.create_group("next_obs"), at)?;
        for &(key, off, len) in &Observation::FIELDS {
            let cur: Vec<f32> = ep
                .obs
                .iter()
                .flat_map(|o| o[off..off + len].iter().copied())
                .collect();
            // The observation after step t is the one step t + 1 was taken in; the last repeats.
            let mut nxt = cur[len.min(cur.len())..].to_vec();
            nxt.extend_from_slice(&cur[cur.len().saturating_sub(len)..]);
            for (grp, vals) in [(&obs, &cur), (&next, &nxt)] {
                let ds = h5(grp.new_dataset::<f32>().shape([t, len]).create(key), at)?;
                h5(ds.write_raw(vals), at)?;
            }
        }
        let actions: Vec<f32> = ep.actions.iter().flatten().copied().collect();
        let ds = h5(
            g.new_dataset::<f32>()
                .shape([t, ACTION_DIM])
                .create("actions"),
            at,
        )?;
        h5(ds.write_raw(&actions), at)?;
        let mut rewards = vec![0.0f64; t];
        let mut dones = vec![0i64; t];
        if let (Some(r), Some(d)) = (rewards.last_mut(), dones.last_mut()) {
            *r = if ep.success { 1.0 } else { 0.0 };
            *d = 1;
        }
        let ds = h5(g.new_dataset::<f64>().shape([t]).create("rewards"), at)?;
        h5(ds.write_raw(&rewards), at)?;
        let ds = h5(g.new_dataset::<i64>().shape([t]).create("dones"), at)?;
        h5(ds.write_raw(&dones), at)?;
        h5(g.set_attr_numeric("num_samples", &(t as i64)), at)?;
        h5(g.set_attr_string("source", ep.id.source.name()), at)?;
        h5(g.set_attr_numeric("demo_id", &ep.id.demo_id), at)?;
        h5(g.set_attr_numeric("k", &ep.id.k), at)?;
        h5(g.set_attr_numeric("success", &u8::from(ep.success)), at)?;
        // Hands the episode's bytes to the OS rather than rust-hdf5's write accumulator.
        h5(file.flush(), at)?;
        names.push((name, ep.id.source.name(), is_valid(i)));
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
    let at = || "writing the attributes of data".to_string();
    h5(
        data.set_attr_numeric("total", &(summary.transitions as i64)),
        at,
    )?;
    h5(data.set_attr_string("env_args", &env_args.to_string()), at)?;
    let meta = serde_json::to_string(m).context("encoding the metadata")?;
    h5(file.set_attr_string("vfaug_metadata", &meta), at)?;
    let mask = h5(file.create_group("mask"), || "creating group mask".into())?;
    for key in ["train", "valid", "demo", "field", "rnd"] {
        let list: Vec<&str> = names
            .iter()
            .filter(|(_, source, valid)| match key {
                "train" => !valid,
                "valid" => *valid,
                _ => *source == key,
            })
            .map(|n| n.0.as_str())
            .collect();
        // A source with no episodes gets no key (an empty train or valid key is kept).
        if list.is_empty() && !matches!(key, "train" | "valid") {
            continue;
        }
        let at = || format!("writing mask/{key}");
        let names: Vec<DemoName> = list.iter().map(|n| DemoName::new(n)).collect();
        let ds = h5(
            mask.new_dataset::<DemoName>()
                .shape([names.len()])
                .create(key),
            at,
        )?;
        if !names.is_empty() {
            h5(ds.write_raw(&names), at)?;
        }
    }
    h5(file.close(), || format!("closing {}", tmp.display()))?;
    Ok(summary)
}
