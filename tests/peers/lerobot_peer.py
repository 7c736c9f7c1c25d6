"""LeRobot's side of the dataset tests, with lerobot's own code (the venv's lerobot 0.4):

  load ROOT ROW KEY=JPEG...
                          LeRobotDataset(root=ROOT): prints its size, features, stats' keys, the
                          policy features LeRobot's policies would see, and row ROW's action,
                          state and images, each image compared pixel for pixel with the JPEG
                          file given for its feature KEY (decoded by PIL, as LeRobot's loader
                          decodes)
  record ROOT             records a dataset with LeRobot's writer (PNG images, two episodes) in
                          our state and action names, the state's names in another order
  record-videos ROOT      the same with video features, as LeRobot's recorder makes by default
                          (its default codec; three episodes in one file per camera), each
                          frame one flat colour that changes from row to row
  delete ROOT OUT INDEX   LeRobot's dataset_tools.delete_episodes: OUT is ROOT without episode INDEX

Prints one JSON object; exits non-zero on any failure."""
import json
import sys

import numpy as np
from PIL import Image

from lerobot.datasets.lerobot_dataset import LeRobotDataset

# Our state's names in another order than ours.
names = ["x_m", "y_m", "z_m", "gripper_opening", "gripper_rate", "roll_rad", "pitch_rad", "yaw_rad", "depth_m"]
# What the recorders write besides cameras: our state's names in another order, our action.
PROPRIO_AND_ACTION = {
    "observation.state": {"dtype": "float32", "shape": (9,), "names": names},
    "action": {
        "dtype": "float32",
        "shape": (8,),
        "names": ["surge", "sway", "heave", "roll", "pitch", "yaw", "gripper_open", "gripper_close"],
    },
}
cmd = sys.argv[1]
if cmd == "load":
    root, row, jpegs = sys.argv[2], int(sys.argv[3]), sys.argv[4:]
    ds = LeRobotDataset("aquabot/export", root=root)
    item = ds[row]
    from lerobot.datasets.utils import dataset_to_policy_features

    out = {
        "num_frames": ds.num_frames,
        "num_episodes": ds.num_episodes,
        "fps": ds.fps,
        "features": {k: list(v["shape"]) for k, v in ds.features.items()},
        "camera_keys": ds.meta.camera_keys,
        "policy_features": sorted(dataset_to_policy_features(ds.features)),
        "stats": sorted(ds.meta.stats),
        "action_mean": [float(x) for x in ds.meta.stats["action"]["mean"]],
        "task": item["task"],
        "episode_index": int(item["episode_index"]),
        "action": [float(x) for x in item["action"]],
        "state": [float(x) for x in item["observation.state"]],
        "image_max_abs_diff": [],
    }
    for key, path in (j.split("=", 1) for j in jpegs):
        ours = np.asarray(Image.open(path).convert("RGB"), dtype=np.float32) / 255.0
        theirs = item[key].numpy().transpose(1, 2, 0)
        out["image_max_abs_diff"].append([key, float(np.abs(ours - theirs).max())])
        out.setdefault("image_mean_abs_diff", []).append([key, float(np.abs(ours - theirs).mean())])
        out.setdefault("image_shape", list(item[key].shape))
    print(json.dumps(out))
elif cmd == "record":
    root = sys.argv[2]
    features = {
        **PROPRIO_AND_ACTION,
        "observation.images.top": {"dtype": "image", "shape": (24, 32, 3), "names": ["height", "width", "channel"]},
    }
    ds = LeRobotDataset.create("local/recorded", fps=10, features=features, root=root, robot_type="fifish", use_videos=False)
    rng = np.random.default_rng(0)
    for ep, n in enumerate([6, 4]):
        for i in range(n):
            ds.add_frame(
                {
                    "observation.state": np.arange(9, dtype=np.float32) + 10 * ep + 0.5 * i,
                    "action": np.full(8, ep + i / 8, np.float32),
                    "observation.images.top": rng.integers(0, 255, (24, 32, 3), dtype=np.uint8),
                    "task": "grasp the rock",
                }
            )
        ds.save_episode()
    ds.finalize()
    print(json.dumps({"episodes": 2, "frames": 10}))
elif cmd == "delete":
    from lerobot.datasets.dataset_tools import delete_episodes

    root, out_dir, index = sys.argv[2], sys.argv[3], int(sys.argv[4])
    new = delete_episodes(LeRobotDataset("aquabot/export", root=root), [index], output_dir=out_dir, repo_id="aquabot/edited")
    print(json.dumps({"episodes": new.num_episodes, "frames": new.num_frames}))
elif cmd == "record-videos":
    root = sys.argv[2]
    features = {
        **PROPRIO_AND_ACTION,
        "observation.images.top": {"dtype": "video", "shape": (64, 96, 3), "names": ["height", "width", "channels"]},
        "observation.images.front": {"dtype": "video", "shape": (72, 128, 3), "names": ["height", "width", "channels"]},
    }
    ds = LeRobotDataset.create("local/recorded", fps=10, features=features, root=root, robot_type="fifish", use_videos=True)
    row = 0
    for ep, n in enumerate([7, 5, 9]):
        for i in range(n):
            # One colour per row, far from its neighbours' (a frame off by one shows).
            level = (53 * row) % 200 + 30
            ds.add_frame(
                {
                    "observation.state": np.arange(9, dtype=np.float32) + 10 * ep + 0.5 * i,
                    "action": np.full(8, ep + i / 8, np.float32),
                    "observation.images.top": np.full((64, 96, 3), [level, 255 - level, 128], np.uint8),
                    "observation.images.front": np.full((72, 128, 3), [128, level, 255 - level], np.uint8),
                    "task": "grasp the rock",
                }
            )
            row += 1
        ds.save_episode()
    ds.finalize()
    print(json.dumps({"episodes": 3, "frames": row, "video_path": ds.meta.video_path}))
else:
    sys.exit(f"unknown command {cmd}")
