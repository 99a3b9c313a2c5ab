"""Camera observations of a vfaug dataset: the images decoded from the MCAP file by Python's mcap
readers equal the zarr export's arrays and the LeRobot export's PNG frames pixel for pixel, and
they are sane — the red cube's pixels move (up, in the scene camera) as the cube is lifted, and
depth grows toward the far side of the table.

usage: check_cameras.py DATASET.mcap LEROBOT_DIR ZARR_DIR"""
import glob
import io
import json
import sys

import numpy as np
import pyarrow.parquet as pq
import zarr
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from PIL import Image

f, le, zd = sys.argv[1:4]
imgs, cube_z, ends = {}, [], []
with open(f, "rb") as fh:
    r = make_reader(fh, decoder_factories=[DecoderFactory()])
    for _, ch, _, m in r.iter_decoded_messages():
        if ch.topic == "/vfaug/episode":
            ends.append((ends[-1] if ends else 0) + m.length)
        elif ch.topic == "/vfaug/step":
            cube_z.append(m.observation.cube_pos[2])
        elif ch.topic.startswith("/vfaug/camera/"):
            if m.encoding == "rgb8":
                a = np.frombuffer(bytes(m.data), dtype=np.uint8).reshape(m.height, m.width, 3)
            else:
                assert m.encoding == "32FC1", m.encoding
                a = np.frombuffer(bytes(m.data), dtype="<f4").reshape(m.height, m.width)
            imgs.setdefault(ch.topic, []).append(a)
topics = sorted(imgs)
assert topics == ["/vfaug/camera/scene/depth", "/vfaug/camera/scene/rgb",
                  "/vfaug/camera/wrist/depth", "/vfaug/camera/wrist/rgb"], topics
n = len(cube_z)
imgs = {k: np.stack(v) for k, v in imgs.items()}
assert all(len(v) == n for v in imgs.values())

# zarr: the same pixels
z = zarr.open(zd, "r")
for cam in ["scene", "wrist"]:
    rgb, depth = z[f"data/camera_{cam}_rgb"][:], z[f"data/camera_{cam}_depth"][:]
    assert rgb.dtype == np.uint8 and depth.dtype == np.float32
    assert np.array_equal(rgb, imgs[f"/vfaug/camera/{cam}/rgb"]), cam
    assert np.array_equal(depth, imgs[f"/vfaug/camera/{cam}/depth"]), cam

# LeRobot: PNG frames decode to the same pixels
info = json.load(open(le + "/meta/info.json"))
for cam in ["scene", "wrist"]:
    ft = info["features"][f"observation.images.{cam}"]
    assert ft["dtype"] == "image" and ft["shape"] == [96, 96, 3], ft
frames = {"scene": [], "wrist": []}
for p in sorted(glob.glob(le + "/data/chunk-*/file-*.parquet")):
    t = pq.read_table(p)
    for cam in frames:
        for cell in t.column(f"observation.images.{cam}").to_pylist():
            frames[cam].append(np.array(Image.open(io.BytesIO(cell["bytes"])).convert("RGB")))
for cam, fr in frames.items():
    assert np.array_equal(np.stack(fr), imgs[f"/vfaug/camera/{cam}/rgb"]), cam

# Sanity: the cube (red) moves in the image when it moves in the world.
def cube_centroid(rgb):
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    mask = (r > 90) & (r > 2 * g) & (r > 2 * b)
    if mask.sum() < 5:
        return None
    ys, xs = np.nonzero(mask)
    return ys.mean(), xs.mean(), int(mask.sum())

scene = imgs["/vfaug/camera/scene/rgb"]
moves = []
start = 0
for end in ends:
    a, b = cube_centroid(scene[start]), cube_centroid(scene[end - 1])
    assert a and b, "cube visible at the start and the end of every episode"
    lift = cube_z[end - 1] - cube_z[start]
    assert lift > 0.09, lift
    # Lifted ~10 cm: its pixels rise in the scene camera.
    assert b[0] < a[0] - 3, (a, b)
    moves.append(a[0] - b[0])
    # At rest on the table, the cube's pixels stay put.
    c = cube_centroid(scene[start + 1])
    assert abs(c[0] - a[0]) < 0.5 and abs(c[1] - a[1]) < 0.5, (a, c)
    start = end
# Depth: finite, 0 only where nothing is hit (the sky: exactly the sky-coloured pixels), and
# the table's far side is farther than its near side (the top of the image looks farther away).
d = imgs["/vfaug/camera/scene/depth"][0]
assert np.isfinite(d).all() and (d >= 0).all()
sky = np.all(scene[0] == scene[0][0, 0], axis=-1)
assert np.array_equal(d == 0, sky), ((d == 0).sum(), sky.sum())
top, bottom = d[: d.shape[0] // 2], d[d.shape[0] // 2:]
assert top[top > 0].mean() > bottom[bottom > 0].mean() > 0
# The wrist camera sees the cube under the gripper at the grasp.
w = imgs["/vfaug/camera/wrist/rgb"]
seen = sum(cube_centroid(w[i]) is not None for i in range(n))
assert seen > n // 4, seen
print(json.dumps({"frames": n, "episodes": len(ends), "cube_rise_px": [round(m, 1) for m in moves],
                  "wrist_frames_with_cube": seen}))
