"""Reads a vfaug MCAP dataset with Python's mcap + mcap-ros2-support, its LeRobot v3.0 export with
pyarrow and its Diffusion Policy export with zarr-python 2, and compares every value.

usage: check_exports.py DATASET.mcap LEROBOT_DIR ZARR_DIR
Prints one JSON line with what was compared; any mismatch raises (non-zero exit)."""
import glob
import json
import sys

import numpy as np
import pyarrow.parquet as pq
import zarr
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from vfaug_fields import fields, flat

f, le, zd = sys.argv[1:4]


# --- the MCAP, decoded by the reference readers
eps, state, action = [], [], []
with open(f, "rb") as fh:
    r = make_reader(fh, decoder_factories=[DecoderFactory()])
    meta = {m.name: m.metadata for m in r.iter_metadata()}["vfaug"]
    of, af = fields(meta["observation_fields"]), fields(meta["action_fields"])
    for _, ch, _, m in r.iter_decoded_messages(topics=["/vfaug/episode", "/vfaug/step"]):
        if ch.topic == "/vfaug/episode":
            eps.append(dict(index=m.index, source=m.source, demo_id=m.demo_id, k=m.k, length=m.length))
        else:
            assert m.episode == len(eps) - 1 and m.step == len(state) - sum(e["length"] for e in eps[:-1])
            state.append(flat(m.observation, of))
            action.append(flat(m.action, af))
# Python floats hold the float32 values exactly, so the cast is exact.
state = np.array(state, dtype=np.float32)
action = np.array(action, dtype=np.float32)
lengths = np.array([e["length"] for e in eps], dtype=np.int64)
ends = np.cumsum(lengths)
starts = ends - lengths
n = len(state)
assert n == int(meta["transitions"]) == ends[-1], (n, meta["transitions"])
dt = int(meta["control_dt_ns"]) * 1e-9
frame_index = np.concatenate([np.arange(l) for l in lengths])
episode_index = np.repeat(np.arange(len(eps)), lengths)


def same(name, got, want):
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, (name, got.shape, want.shape)
    assert got.dtype == want.dtype, (name, got.dtype, want.dtype)
    assert np.array_equal(got, want), (name, np.argwhere(got != want)[:5])


# --- zarr (Diffusion Policy replay buffer)
z = zarr.open(zd, "r")
same("zarr data/state", z["data/state"][:], state)
same("zarr data/action", z["data/action"][:], action)
off = 0
for name, l in of:
    same("zarr data/" + name, z["data/" + name][:], state[:, off:off + l])
    off += l
same("zarr meta/episode_ends", z["meta/episode_ends"][:], ends)
src = {"demo": 0, "field": 1, "rnd": 2}
same("zarr meta/episode_source", z["meta/episode_source"][:],
     np.array([src[e["source"]] for e in eps], dtype=np.uint8))
same("zarr meta/episode_demo_id", z["meta/episode_demo_id"][:],
     np.array([e["demo_id"] for e in eps], dtype=np.int64))
same("zarr meta/episode_k", z["meta/episode_k"][:], np.array([e["k"] for e in eps], dtype=np.int64))
zarr_arrays = sum(1 for _ in z["data"].arrays()) + sum(1 for _ in z["meta"].arrays())

# --- LeRobot v3.0
info = json.load(open(le + "/meta/info.json"))
assert info["codebase_version"] == "v3.0"
assert info["total_frames"] == n and info["total_episodes"] == len(eps) and info["total_tasks"] == 1
assert info["fps"] == round(1 / dt)
feats = info["features"]
assert feats["observation.state"]["shape"] == [state.shape[1]] and len(feats["observation.state"]["names"]) == state.shape[1]
assert feats["action"]["shape"] == [action.shape[1]]
for k in ["timestamp", "frame_index", "episode_index", "index", "task_index"]:
    assert feats[k]["shape"] == [1], k
files = sorted(glob.glob(le + "/data/chunk-*/file-*.parquet"))
assert files and files[0].endswith("data/chunk-000/file-000.parquet"), files
tables = [pq.read_table(p) for p in files]
rows = {c: np.concatenate([t.column(c).to_numpy() if not t.schema.field(c).type.num_fields else
                           np.array(t.column(c).to_pylist()) for t in tables])
        for c in tables[0].column_names}
for t in tables:
    assert str(t.schema.field("observation.state").type) == f"fixed_size_list<item: float>[{state.shape[1]}]"
same("lerobot observation.state", rows["observation.state"].astype(np.float32), state)
same("lerobot action", rows["action"].astype(np.float32), action)
same("lerobot timestamp", rows["timestamp"], (frame_index * dt).astype(np.float32))
same("lerobot frame_index", rows["frame_index"], frame_index)
same("lerobot episode_index", rows["episode_index"], episode_index)
same("lerobot index", rows["index"], np.arange(n))
same("lerobot task_index", rows["task_index"], np.zeros(n, dtype=np.int64))
# pyarrow's list→numpy gives float64 of the float32 values; check the stored type is float32 too
assert str(tables[0].schema.field("timestamp").type) == "float"

ep = pq.read_table(le + "/meta/episodes/chunk-000/file-000.parquet").to_pylist()
assert len(ep) == len(eps)
for i, (row, e) in enumerate(zip(ep, eps)):
    assert row["episode_index"] == i and row["length"] == e["length"] and row["tasks"] == ["Lift the cube off the table"]
    assert row["dataset_from_index"] == starts[i] and row["dataset_to_index"] == ends[i]
    assert (row["source"], row["demo_id"], row["k"]) == (e["source"], e["demo_id"], e["k"])
    data_file = le + f"/data/chunk-{row['data/chunk_index']:03d}/file-{row['data/file_index']:03d}.parquet"
    t = pq.read_table(data_file)
    assert i in set(t.column("episode_index").to_pylist()), (i, data_file)
    s = state[starts[i]:ends[i]].astype(np.float64)
    assert row["stats/observation.state/min"] == s.min(0).tolist()
    assert row["stats/observation.state/max"] == s.max(0).tolist()
    assert np.allclose(row["stats/observation.state/mean"], s.mean(0), rtol=1e-9, atol=1e-12)
    assert np.allclose(row["stats/observation.state/std"], s.std(0), rtol=1e-6, atol=1e-9)
    assert row["stats/action/count"] == [e["length"]]
stats = json.load(open(le + "/meta/stats.json"))
assert stats["observation.state"]["min"] == state.astype(np.float64).min(0).tolist()
assert stats["action"]["max"] == action.astype(np.float64).max(0).tolist()
assert np.allclose(stats["action"]["mean"], action.astype(np.float64).mean(0), rtol=1e-9, atol=1e-12)
assert np.allclose(stats["action"]["std"], action.astype(np.float64).std(0), rtol=1e-6, atol=1e-9)
assert stats["index"]["count"] == [n] and stats["frame_index"]["max"] == [float(lengths.max() - 1)]
tasks = pq.read_table(le + "/meta/tasks.parquet")
assert tasks.schema.pandas_metadata["index_columns"] == ["task"]
assert tasks.column("task_index").to_pylist() == [0]

print(json.dumps({"frames": int(n), "episodes": len(eps), "zarr_arrays": zarr_arrays,
                  "parquet_files": len(files), "values_compared": int(state.size * 3 + action.size * 2)}))
