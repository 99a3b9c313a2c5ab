"""Reads a vfaug MCAP dataset with Python's mcap + mcap-ros2-support and its robomimic export with
h5py, and compares every value and robomimic's layout (groups, attributes, filter keys).

usage: check_robomimic.py DATASET.mcap EXPORT.hdf5
Prints one JSON line with what was compared; any mismatch raises (non-zero exit)."""
import json
import sys

import h5py
import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from vfaug_fields import fields, flat

f, h5 = sys.argv[1:3]

eps = []
with open(f, "rb") as fh:
    r = make_reader(fh, decoder_factories=[DecoderFactory()])
    meta = {m.name: m.metadata for m in r.iter_metadata()}["vfaug"]
    of, af = fields(meta["observation_fields"]), fields(meta["action_fields"])
    for _, ch, _, m in r.iter_decoded_messages(topics=["/vfaug/episode", "/vfaug/step"]):
        if ch.topic == "/vfaug/episode":
            eps.append(dict(source=m.source, demo_id=m.demo_id, k=m.k, length=m.length,
                            success=m.success, obs=[], act=[]))
        else:
            assert m.episode == len(eps) - 1
            eps[-1]["obs"].append(flat(m.observation, of))
            eps[-1]["act"].append(flat(m.action, af))


def same(name, got, want, dtype):
    got = np.asarray(got)
    want = np.asarray(want, dtype=dtype)
    assert got.dtype == want.dtype, (name, got.dtype, want.dtype)
    assert got.shape == want.shape, (name, got.shape, want.shape)
    assert np.array_equal(got, want), name


def text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


compared = 0
with h5py.File(h5, "r") as h:
    data = h["data"]
    total = sum(e["length"] for e in eps)
    assert int(data.attrs["total"]) == total == int(meta["transitions"])
    env_args = json.loads(text(data.attrs["env_args"]))
    assert env_args["env_name"] == "vfaug.CubeLiftEnv" and env_args["type"] == 2, env_args
    kw = env_args["env_kwargs"]
    assert kw["run_seed"] == int(meta["seed"]), kw
    assert abs(kw["control_dt"] - int(meta["control_dt_ns"]) * 1e-9) < 1e-12
    assert kw["layout_version"] == meta["layout_version"]
    assert sorted(data.keys()) == sorted(f"demo_{i}" for i in range(len(eps)))
    for i, e in enumerate(eps):
        g = data[f"demo_{i}"]
        t = e["length"]
        assert int(g.attrs["num_samples"]) == t
        assert text(g.attrs["source"]) == e["source"]
        assert int(g.attrs["demo_id"]) == e["demo_id"] and int(g.attrs["k"]) == e["k"]
        assert bool(g.attrs["success"]) == bool(e["success"])
        obs = np.array(e["obs"], dtype=np.float32)
        off = 0
        assert sorted(g["obs"].keys()) == sorted(n for n, _ in of)
        for name, n in of:
            cur = obs[:, off:off + n]
            same(f"demo_{i}/obs/{name}", g["obs"][name], cur, np.float32)
            nxt = np.concatenate([cur[1:], cur[-1:]])
            same(f"demo_{i}/next_obs/{name}", g["next_obs"][name], nxt, np.float32)
            off += n
            compared += cur.size
        same(f"demo_{i}/actions", g["actions"], e["act"], np.float32)
        rewards = np.zeros(t)
        rewards[-1] = 1.0 if e["success"] else 0.0
        same(f"demo_{i}/rewards", g["rewards"], rewards, np.float64)
        dones = np.zeros(t, dtype=np.int64)
        dones[-1] = 1
        same(f"demo_{i}/dones", g["dones"], dones, np.int64)
        compared += t * (len(af) + 2)
    # robomimic reads filter keys as `[elem.decode("utf-8") for elem in f["mask/<key>"][:]]`.
    masks = {k: [x.decode("utf-8") for x in h["mask"][k][:]] for k in h["mask"].keys()}
    names = [f"demo_{i}" for i in range(len(eps))]
    assert masks["valid"] == [n for i, n in enumerate(names) if i % 10 == 9]
    assert masks["train"] == [n for i, n in enumerate(names) if i % 10 != 9]
    for src in ("demo", "field", "rnd"):
        want = [n for n, e in zip(names, eps) if e["source"] == src]
        assert masks.get(src, []) == want, src
        assert (src in masks) == bool(want), src
    assert json.loads(text(h.attrs["vfaug_metadata"]))["seed"] == meta["seed"]

print(json.dumps({"episodes": len(eps), "frames": total, "values": compared,
                  "masks": {k: len(v) for k, v in masks.items()}}))
