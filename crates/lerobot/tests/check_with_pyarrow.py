#!/usr/bin/env python3
"""Checks a LeRobotDataset v3 written by `lfgp bag export --format lerobot` with pyarrow, pandas
and numpy, as LeRobot 0.4's loader reads it (without LeRobot itself, which pulls torch).

Usage: check_with_pyarrow.py DATASET [--episodes N] [--frames N]

  * meta/info.json: version v3.0, fps 20, the features and totals the files hold;
  * data/chunk-000/file-000.parquet: the feature columns with their types; every list of its
    feature's width, castable to the fixed-size lists `datasets` makes of them; `index` 0..N-1;
    per episode `frame_index` 0..len-1 and `timestamp` = frame_index / fps;
  * meta/episodes/...: one row per episode, frame ranges that tile the data, the episode's tasks;
  * meta/tasks.parquet: pandas reads the task text as the index (LeRobot takes
    `tasks.iloc[task_index].name` as a frame's task);
  * meta/stats.json: min, max, mean, std, count and q01..q99 of every feature, equal to numpy's.
Prints one JSON line with counts; exits non-zero at the first problem.
"""

import argparse
import json
import sys
from pathlib import Path

try:
    import numpy as np
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq
except ImportError as e:
    print(f"{e}: the interop venv lacks pyarrow/pandas; run tests/run.sh (it installs tests/interop/requirements.txt)", file=sys.stderr)
    sys.exit(2)


def fail(msg):
    print(f"PROBLEM: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--episodes", type=int)
    ap.add_argument("--frames", type=int)
    args = ap.parse_args()
    root = args.dataset

    info = json.loads((root / "meta/info.json").read_text())
    if info["codebase_version"] != "v3.0" or info["fps"] != 20:
        fail(f"info.json: version {info['codebase_version']}, fps {info['fps']}")
    features = info["features"]
    expected = {"observation.state": ("float32", 59), "action": ("float32", 4), "timestamp": ("float32", 1),
                "frame_index": ("int64", 1), "episode_index": ("int64", 1), "index": ("int64", 1), "task_index": ("int64", 1)}
    for name, (dtype, width) in expected.items():
        ft = features.get(name)
        if ft is None or ft["dtype"] != dtype or ft["shape"] != [width]:
            fail(f"info.json feature {name}: {ft}")
    if len(features["observation.state"]["names"]) != 59 or features["observation.state"]["names"][0] != "ee_pos.0":
        fail(f"observation.state names: {features['observation.state']['names'][:3]}")

    data_path = root / info["data_path"].format(chunk_index=0, file_index=0)
    table = pq.read_table(data_path)
    n = table.num_rows
    if n != info["total_frames"] or (args.frames is not None and n != args.frames):
        fail(f"{n} frames in the data, info says {info['total_frames']}, expected {args.frames}")
    if set(table.column_names) != set(expected):
        fail(f"data columns {table.column_names}")
    arrow_type = {"float32": pa.float32(), "int64": pa.int64()}
    for name, (dtype, width) in expected.items():
        column = table.column(name)
        if width == 1:
            if column.type != arrow_type[dtype]:
                fail(f"{name} is {column.type}, not {dtype}")
        else:
            if not pa.types.is_list(column.type) or column.type.value_type != pa.float32():
                fail(f"{name} is {column.type}, not a list of float32")
            lengths = pa.compute.list_value_length(column).to_numpy()
            if not (lengths == width).all():
                fail(f"{name}: lists of {sorted(set(lengths.tolist()))} values, not {width}")
            column.cast(pa.list_(pa.float32(), width))  # what `datasets` does with Sequence(length=width)
    frames = table.to_pandas()
    if not (frames["index"].to_numpy() == np.arange(n)).all():
        fail("index is not 0..N-1")

    episodes = pd.read_parquet(next((root / "meta/episodes").glob("*/*.parquet")))
    e = len(episodes)
    if e != info["total_episodes"] or (args.episodes is not None and e != args.episodes):
        fail(f"{e} episodes, info says {info['total_episodes']}, expected {args.episodes}")
    for column in ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                   "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index"]:
        if column not in episodes.columns:
            fail(f"episodes lack {column}: {list(episodes.columns)}")

    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    if tasks.index.name != "task" or list(tasks["task_index"]) != list(range(len(tasks))) or len(tasks) != info["total_tasks"]:
        fail(f"tasks.parquet: index {tasks.index.name}, {tasks}")
    task_names = [tasks.iloc[i].name for i in range(len(tasks))]

    at = 0
    for i in range(e):
        ep = episodes.iloc[i]
        lo, hi = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
        if ep["episode_index"] != i or lo != at or hi - lo != ep["length"]:
            fail(f"episode {i}: index {ep['episode_index']}, frames {lo}..{hi}, length {ep['length']}, expected to start at {at}")
        at = hi
        part = frames.iloc[lo:hi]
        if not (part["episode_index"] == i).all() or list(part["frame_index"]) != list(range(hi - lo)):
            fail(f"episode {i}: frames of other episodes or frame_index {list(part['frame_index'])}")
        if not np.allclose(part["timestamp"].to_numpy(), np.arange(hi - lo) / 20.0, atol=1e-6):
            fail(f"episode {i}: timestamps {part['timestamp'].tolist()}")
        used = list(dict.fromkeys(task_names[t] for t in part["task_index"]))
        if list(ep["tasks"]) != used:
            fail(f"episode {i}: tasks {list(ep['tasks'])}, its frames {used}")
    if at != n:
        fail(f"episodes cover {at} of {n} frames")

    stats = json.loads((root / "meta/stats.json").read_text())
    for name, (_, width) in expected.items():
        values = np.stack(frames[name].to_numpy()) if width > 1 else frames[name].to_numpy()[:, None]
        values = values.astype(np.float64)
        s = stats.get(name)
        if s is None:
            fail(f"stats.json lacks {name}")
        want = {"min": values.min(0), "max": values.max(0), "mean": values.mean(0), "std": values.std(0)}
        for q in [1, 10, 50, 90, 99]:
            want[f"q{q:02d}"] = np.quantile(values, q / 100.0, axis=0)
        for key, value in want.items():
            got = np.asarray(s[key], dtype=np.float64)
            if got.shape != (width,) or not np.allclose(got, value, rtol=1e-5, atol=1e-6):
                fail(f"stats {name}.{key}: {got[:4]} vs numpy {value[:4]}")
        if s["count"] != [n]:
            fail(f"stats {name}.count {s['count']}")
    print(json.dumps({"episodes": e, "frames": n, "tasks": task_names}))


if __name__ == "__main__":
    main()
