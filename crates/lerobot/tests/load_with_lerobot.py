#!/usr/bin/env python3
"""Loads a dataset written by `lfgp bag export --format lerobot` with LeRobot itself and iterates
every frame, as a LeRobot trainer would (the opt-in test; `lerobot` pulls torch).

Usage: load_with_lerobot.py DATASET
Prints one JSON line (frames, episodes, tasks, the lerobot version); exits non-zero on a problem.
"""

import json
import sys
from pathlib import Path

import lerobot
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

root = Path(sys.argv[1])
dataset = LeRobotDataset("lfgp/expert", root=root)
loader = torch.utils.data.DataLoader(dataset, batch_size=64, shuffle=False)
frames, tasks = 0, set()
for batch in loader:
    state, action = batch["observation.state"], batch["action"]
    assert state.shape[1:] == (59,) and state.dtype == torch.float32, state.shape
    assert action.shape[1:] == (4,) and action.dtype == torch.float32, action.shape
    frames += state.shape[0]
    tasks.update(batch["task"])
assert frames == dataset.num_frames == dataset.meta.total_frames, (frames, dataset.num_frames)
first = dataset[0]
assert isinstance(first["task"], str), first["task"]
print(json.dumps({"frames": frames, "episodes": dataset.num_episodes, "tasks": sorted(tasks), "lerobot": lerobot.__version__, "fps": dataset.fps}))
