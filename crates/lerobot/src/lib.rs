//! `lfgp-lerobot`: an expert bag as a LeRobotDataset v3 (the format of Hugging Face's `lerobot`
//! 0.4), so guided-play demonstrations reach LeRobot's trainers. Knows nothing of ROS.
//!
//! Each episode of the bag (one `StepId` env and episode) whose commands answer recorded
//! observations becomes one dataset episode; each command is one frame: `observation.state`
//! (the 59 values with the layout's names), `action` (4), `timestamp` (frame / 20 Hz),
//! `frame_index`, `episode_index`, `index` and `task_index`, the task being the command's label
//! (`reach`, `lift`, ...). The files:
//!
//! ```text
//! OUT/meta/info.json                          version v3.0, fps 20, features, totals, paths
//! OUT/meta/stats.json                         min, max, mean, std, count, q01…q99 per feature
//! OUT/meta/tasks.parquet                      task (the pandas index) → task_index
//! OUT/meta/episodes/chunk-000/file-000.parquet episode_index, tasks, length, frame ranges, file indices
//! OUT/data/chunk-000/file-000.parquet          the frames
//! ```
//!
//! What LeRobot's own writer adds and a loader does not need is left out: per-episode
//! statistics columns in the episodes table, videos (the suite records no images), and the
//! Hub's README card.

mod stats;
pub mod table;

use anyhow::{Context as _, Result, bail};
use lfgp_bags::BagReader;
use lfgp_core::action::ACTION_DIM;
use lfgp_core::episode::CONTROL_HZ;
use lfgp_core::observation::{NAMED_RANGES, OBS_DIM};
use lfgp_msgs::RosMessage as _;
use lfgp_msgs::msg::{Command, Observation};
use serde_json::json;
use std::collections::HashMap;
use std::path::Path;
use table::{Column, Table};

/// The LeRobot dataset format version written.
pub const CODEBASE_VERSION: &str = "v3.0";
/// The names of the four action values.
pub const ACTION_NAMES: [&str; ACTION_DIM] = ["dx", "dy", "dz", "gripper"];
const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
const EPISODES_FILE: &str = "meta/episodes/chunk-000/file-000.parquet";
const DATA_FILE: &str = "data/chunk-000/file-000.parquet";

/// The names of the 59 observation values: `ee_pos.0`, `ee_pos.1`, …, `torque.2`.
pub fn state_names() -> Vec<String> {
    NAMED_RANGES.iter().flat_map(|(name, range)| (0..range.len()).map(move |i| format!("{name}.{i}"))).collect()
}

/// One dataset episode: its frames in step order.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// `StepId.env` of the bag's episode.
    pub env: String,
    /// `StepId.episode` of the bag's episode.
    pub episode: u64,
    /// Observations, `frames × 59`.
    pub states: Vec<f32>,
    /// Actions, `frames × 4`.
    pub actions: Vec<f32>,
    /// The label of each frame's command.
    pub tasks: Vec<String>,
}

impl Episode {
    /// Frames in the episode.
    pub fn len(&self) -> usize {
        self.tasks.len()
    }
    /// Whether it has no frame.
    pub fn is_empty(&self) -> bool {
        self.tasks.is_empty()
    }
}

/// The episodes of a bag: every command joined with the observation of its `StepId`, in the
/// order the episodes first appear. A command whose observation is not in the bag, and a
/// repeated command for a step already taken, are skipped (and counted).
pub fn read_episodes(bag: &Path) -> Result<(Vec<Episode>, usize)> {
    let reader = BagReader::open(bag).with_context(|| format!("cannot open the bag {}", bag.display()))?;
    let topics_of = |type_name: &str| -> Vec<String> {
        reader.channels().iter().filter(|c| c.type_name == type_name).map(|c| c.topic.clone()).collect()
    };
    let (obs_topics, cmd_topics) = (topics_of(Observation::TYPE_NAME), topics_of(Command::TYPE_NAME));
    if obs_topics.is_empty() || cmd_topics.is_empty() {
        bail!("{} holds no lfgp_msgs observations and commands: not an expert bag", bag.display());
    }
    let mut topics: Vec<&str> = obs_topics.iter().map(String::as_str).collect();
    topics.extend(cmd_topics.iter().map(String::as_str));
    let mut observations: HashMap<(String, u64, u32), [f32; OBS_DIM]> = HashMap::new();
    let mut commands: Vec<Command> = Vec::new();
    for m in reader.messages_on(&topics)? {
        let m = m?;
        if m.type_name() == Observation::TYPE_NAME {
            let o = m.decode::<Observation>()?;
            observations.entry((o.id.env.clone(), o.id.episode, o.id.step)).or_insert(o.state);
        } else {
            commands.push(m.decode::<Command>()?);
        }
    }
    let mut order: Vec<(String, u64)> = Vec::new();
    let mut by_episode: HashMap<(String, u64), Vec<Command>> = HashMap::new();
    for c in commands {
        let key = (c.id.env.clone(), c.id.episode);
        if !by_episode.contains_key(&key) {
            order.push(key.clone());
        }
        by_episode.entry(key).or_default().push(c);
    }
    let mut skipped = 0;
    let mut episodes = Vec::new();
    for key in order {
        let mut cmds = by_episode.remove(&key).unwrap_or_default();
        cmds.sort_by_key(|c| c.id.step);
        let mut episode = Episode { env: key.0.clone(), episode: key.1, states: Vec::new(), actions: Vec::new(), tasks: Vec::new() };
        let mut last_step = None;
        for c in cmds {
            let Some(state) = observations.get(&(key.0.clone(), key.1, c.id.step)) else {
                skipped += 1;
                continue;
            };
            if last_step == Some(c.id.step) {
                skipped += 1;
                continue;
            }
            last_step = Some(c.id.step);
            episode.states.extend_from_slice(state);
            episode.actions.extend_from_slice(&c.action);
            episode.tasks.push(c.task.clone());
        }
        if !episode.is_empty() {
            episodes.push(episode);
        }
    }
    Ok((episodes, skipped))
}

/// What an export wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportSummary {
    /// Dataset episodes.
    pub episodes: usize,
    /// Frames over all episodes.
    pub frames: usize,
    /// Distinct tasks, in `task_index` order.
    pub tasks: Vec<String>,
    /// Commands of the bag left out (no observation for their step, or a repeat).
    pub skipped_commands: usize,
}

/// Writes the episodes of `bag` as a LeRobotDataset v3 into `out`, which must not exist.
pub fn export(bag: &Path, out: &Path) -> Result<ExportSummary> {
    if out.exists() {
        bail!("{} exists: an export never overwrites a directory", out.display());
    }
    let (episodes, skipped) = read_episodes(bag)?;
    if episodes.is_empty() {
        bail!("{} holds no command that answers a recorded observation: nothing to export", bag.display());
    }
    let written = write_dataset(&episodes, out);
    if written.is_err() {
        let _ = std::fs::remove_dir_all(out); // a half-written dataset would load wrongly
    }
    let (frames, tasks) = written?;
    Ok(ExportSummary { episodes: episodes.len(), frames, tasks, skipped_commands: skipped })
}

/// Writes `episodes` as a dataset into `out`; returns the frame count and the task list.
pub fn write_dataset(episodes: &[Episode], out: &Path) -> Result<(usize, Vec<String>)> {
    let mut tasks: Vec<String> = Vec::new();
    for e in episodes {
        for t in &e.tasks {
            if !tasks.contains(t) {
                tasks.push(t.clone());
            }
        }
    }
    let task_index = |t: &str| tasks.iter().position(|x| x == t).expect("collected above") as i64;
    let frames: usize = episodes.iter().map(Episode::len).sum();
    let dt = 1.0 / CONTROL_HZ as f64;

    // The frames.
    let (mut states, mut actions) = (Vec::with_capacity(frames * OBS_DIM), Vec::with_capacity(frames * ACTION_DIM));
    let (mut timestamp, mut frame_index, mut episode_index, mut index, mut frame_task) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (e, episode) in episodes.iter().enumerate() {
        states.extend_from_slice(&episode.states);
        actions.extend_from_slice(&episode.actions);
        for (f, task) in episode.tasks.iter().enumerate() {
            timestamp.push((f as f64 * dt) as f32);
            frame_index.push(f as i64);
            episode_index.push(e as i64);
            index.push(index.len() as i64);
            frame_task.push(task_index(task));
        }
    }
    let stats = json!({
        "observation.state": stats::of_rows(&states, OBS_DIM),
        "action": stats::of_rows(&actions, ACTION_DIM),
        "timestamp": stats::of_rows(&timestamp, 1),
        "frame_index": stats::of_rows(&frame_index.iter().map(|&x| x as f32).collect::<Vec<_>>(), 1),
        "episode_index": stats::of_rows(&episode_index.iter().map(|&x| x as f32).collect::<Vec<_>>(), 1),
        "index": stats::of_rows(&index.iter().map(|&x| x as f32).collect::<Vec<_>>(), 1),
        "task_index": stats::of_rows(&frame_task.iter().map(|&x| x as f32).collect::<Vec<_>>(), 1),
    });
    Table::default()
        .with("observation.state", Column::Float32Vector { width: OBS_DIM, values: states })
        .with("action", Column::Float32Vector { width: ACTION_DIM, values: actions })
        .with("timestamp", Column::Float32(timestamp))
        .with("frame_index", Column::Int64(frame_index))
        .with("episode_index", Column::Int64(episode_index))
        .with("index", Column::Int64(index))
        .with("task_index", Column::Int64(frame_task))
        .write(&out.join(DATA_FILE))?;

    // One row per episode: where its frames are.
    let n = episodes.len();
    let mut from = Vec::with_capacity(n);
    let mut acc = 0i64;
    for e in episodes {
        from.push(acc);
        acc += e.len() as i64;
    }
    let episode_tasks: Vec<Vec<String>> = episodes
        .iter()
        .map(|e| {
            let mut t: Vec<String> = Vec::new();
            for x in &e.tasks {
                if !t.contains(x) {
                    t.push(x.clone());
                }
            }
            t
        })
        .collect();
    let zeros = || Column::Int64(vec![0; n]);
    Table::default()
        .with("episode_index", Column::Int64((0..n as i64).collect()))
        .with("tasks", Column::Utf8List(episode_tasks))
        .with("length", Column::Int64(episodes.iter().map(|e| e.len() as i64).collect()))
        .with("data/chunk_index", zeros())
        .with("data/file_index", zeros())
        .with("dataset_from_index", Column::Int64(from.clone()))
        .with("dataset_to_index", Column::Int64(from.iter().zip(episodes).map(|(f, e)| f + e.len() as i64).collect()))
        .with("meta/episodes/chunk_index", zeros())
        .with("meta/episodes/file_index", zeros())
        .write(&out.join(EPISODES_FILE))?;

    // Tasks, indexed by their text as pandas writes a DataFrame index.
    let mut task_table =
        Table::default().with("task_index", Column::Int64((0..tasks.len() as i64).collect())).with("task", Column::Utf8(tasks.clone()));
    task_table.metadata.push(("pandas".into(), pandas_index_metadata("task", "task_index").to_string()));
    task_table.write(&out.join("meta/tasks.parquet"))?;

    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let info = json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "franka_panda",
        "total_episodes": n,
        "total_frames": frames,
        "total_tasks": tasks.len(),
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": CONTROL_HZ,
        "splits": {"train": format!("0:{n}")},
        "data_path": DATA_PATH,
        "video_path": null,
        "features": {
            "observation.state": {"dtype": "float32", "shape": [OBS_DIM], "names": state_names()},
            "action": {"dtype": "float32", "shape": [ACTION_DIM], "names": ACTION_NAMES},
            "timestamp": scalar("float32"),
            "frame_index": scalar("int64"),
            "episode_index": scalar("int64"),
            "index": scalar("int64"),
            "task_index": scalar("int64"),
        },
    });
    write_json(&out.join("meta/info.json"), &info)?;
    write_json(&out.join("meta/stats.json"), &stats)?;
    Ok((frames, tasks))
}

fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// The `pandas` schema metadata that makes `pandas.read_parquet` take `index` (a string column)
/// as the DataFrame's index and `value` (int64) as its one column, as `DataFrame.to_parquet`
/// writes it.
fn pandas_index_metadata(index: &str, value: &str) -> serde_json::Value {
    json!({
        "index_columns": [index],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": value, "field_name": value, "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": index, "field_name": index, "pandas_type": "unicode", "numpy_type": "object", "metadata": null},
        ],
        "creator": {"library": "lfgp", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3",
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(env: &str, n: usize, task: &str) -> Episode {
        Episode {
            env: env.into(),
            episode: 0,
            states: (0..n * OBS_DIM).map(|i| i as f32).collect(),
            actions: (0..n * ACTION_DIM).map(|i| (i % 3) as f32 - 1.0).collect(),
            tasks: vec![task.to_string(); n],
        }
    }

    #[test]
    fn the_layout_names_every_state_value() {
        let names = state_names();
        assert_eq!(names.len(), OBS_DIM);
        assert_eq!((names[0].as_str(), names[58].as_str()), ("ee_pos.0", "torque.2"));
    }

    #[test]
    fn info_counts_episodes_frames_and_tasks() {
        let dir = lfgp_test_support::scratch("lerobot-write");
        let out = dir.path().join("ds");
        let (frames, tasks) =
            write_dataset(&[episode("/a", 3, "reach"), episode("/a", 2, "lift"), episode("/b", 4, "reach")], &out).unwrap();
        assert_eq!((frames, tasks.clone()), (9, vec!["reach".to_string(), "lift".to_string()]));
        let info: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
        assert_eq!(
            (info["total_episodes"].as_u64(), info["total_frames"].as_u64(), info["total_tasks"].as_u64()),
            (Some(3), Some(9), Some(2))
        );
        assert_eq!(info["features"]["observation.state"]["names"].as_array().unwrap().len(), OBS_DIM);
        let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap()).unwrap();
        assert_eq!(stats["action"]["mean"].as_array().unwrap().len(), ACTION_DIM);
        assert_eq!(stats["frame_index"]["max"][0].as_f64(), Some(3.0));
        assert_eq!(stats["index"]["count"][0].as_u64(), Some(9));
        assert!(export(Path::new("/nonexistent/bag"), &out).unwrap_err().to_string().contains("exists"));
    }
}
