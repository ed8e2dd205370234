//! `bag info`: what `ros2 bag info` prints (files, duration, start/end, messages per topic with
//! type and QoS), plus what a demonstration bag is worth for learning: per task label the
//! (s, a) pairs and episodes in the `command` stream, and from `task_status` how often episodes
//! succeeded.

use crate::error::Result;
use crate::qos::Qos;
use crate::reader::BagReader;
use lfgp_msgs::RosMessage;
use lfgp_msgs::msg::{Command, TaskStatus};
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::fmt;
use std::path::PathBuf;

/// One storage file.
#[derive(Clone, Debug, PartialEq)]
pub struct FileSummary {
    /// Path.
    pub path: PathBuf,
    /// Size on disk.
    pub bytes: u64,
    /// Messages (Statistics).
    pub messages: u64,
    /// Chunks.
    pub chunks: u32,
    /// First log time, ns (0 if empty).
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
}

/// One topic over the bag.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicSummary {
    /// Topic name.
    pub name: String,
    /// Type name.
    pub type_name: String,
    /// Messages over all files.
    pub messages: u64,
    /// Serialization format (`cdr`).
    pub serialization_format: String,
    /// Offered QoS (empty when the channel gives none or it does not parse).
    pub qos: Vec<Qos>,
}

/// Episodes and how many succeeded.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SuccessCount {
    /// Episodes with a known outcome.
    pub episodes: u64,
    /// Of which successful.
    pub successes: u64,
}

impl SuccessCount {
    /// successes / episodes, `None` without episodes.
    pub fn rate(&self) -> Option<f64> {
        (self.episodes > 0).then(|| self.successes as f64 / self.episodes as f64)
    }
}

/// What the commands say about one task label.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskInfo {
    /// Commands (one per StepId) carrying this label: the (s, a) pairs.
    pub pairs: u64,
    /// Distinct (env, episode) with at least one such command.
    pub episodes: u64,
    /// Of those episodes with a `task_status`, how many latched this task's success.
    pub success: SuccessCount,
}

/// The result of [`BagReader::info`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BagInfo {
    /// The path opened.
    pub path: PathBuf,
    /// Storage files, in play order.
    pub files: Vec<FileSummary>,
    /// Total size of the files.
    pub bytes: u64,
    /// Messages in all files.
    pub messages: u64,
    /// First log time, ns.
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
    /// Topics, sorted by name.
    pub topics: Vec<TopicSummary>,
    /// `custom_data`.
    pub custom_data: BTreeMap<String, String>,
    /// Per task label of the `command` messages.
    pub tasks: BTreeMap<String, TaskInfo>,
    /// Commands whose label is empty.
    pub unlabelled_commands: u64,
    /// Per task of `task_status`: episodes and latched successes, over all episodes.
    pub task_status: BTreeMap<String, SuccessCount>,
}

impl BagInfo {
    /// `end - start`.
    pub fn duration_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.start_ns)
    }
}

type EpisodeKey = (String, u64);

impl BagReader {
    /// Summarises the bag (reads the command and task_status messages; everything else comes
    /// from the summaries).
    pub fn info(&self) -> Result<BagInfo> {
        let mut info = BagInfo { path: self.path().to_path_buf(), custom_data: self.custom_data(), ..Default::default() };
        let mut starts = Vec::new();
        let mut ends = Vec::new();
        let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
        for f in self.files() {
            let stats = f.summary().stats.clone().unwrap_or_default();
            let bytes = f.bytes().len() as u64;
            if stats.message_count > 0 {
                starts.push(stats.message_start_time);
                ends.push(stats.message_end_time);
            }
            for (id, n) in &stats.channel_message_counts {
                if let Some(c) = f.channels().get(id) {
                    *per_topic.entry(c.topic.clone()).or_default() += n;
                }
            }
            info.bytes += bytes;
            info.messages += stats.message_count;
            info.files.push(FileSummary {
                path: f.path().to_path_buf(),
                bytes,
                messages: stats.message_count,
                chunks: stats.chunk_count,
                start_ns: stats.message_start_time,
                end_ns: stats.message_end_time,
            });
        }
        info.start_ns = starts.into_iter().min().unwrap_or(0);
        info.end_ns = ends.into_iter().max().unwrap_or(0);
        let channels = self.channels();
        for c in &channels {
            info.topics.push(TopicSummary {
                name: c.topic.clone(),
                type_name: c.type_name.clone(),
                messages: per_topic.get(&c.topic).copied().unwrap_or(0),
                serialization_format: c.message_encoding.clone(),
                qos: Qos::parse_offered(&c.offered_qos_profiles).unwrap_or_default(),
            });
        }
        let norm = |t: &str| lfgp_msgs::registry::normalize(t);
        let command_topics: Vec<&str> =
            channels.iter().filter(|c| norm(&c.type_name) == Command::TYPE_NAME).map(|c| c.topic.as_str()).collect();
        let status_topics: Vec<&str> =
            channels.iter().filter(|c| norm(&c.type_name) == TaskStatus::TYPE_NAME).map(|c| c.topic.as_str()).collect();

        // Latched success per episode and task, from task_status.
        let mut outcomes: HashMap<EpisodeKey, BTreeMap<String, bool>> = HashMap::new();
        if !status_topics.is_empty() {
            for m in self.messages_on(&status_topics)? {
                let s: TaskStatus = m?.decode()?;
                let entry = outcomes.entry((s.id.env.clone(), s.id.episode)).or_default();
                for (i, task) in s.tasks.iter().enumerate() {
                    let ok = s.success.get(i).copied().unwrap_or(false);
                    *entry.entry(task.clone()).or_default() |= ok;
                }
            }
        }
        for tasks in outcomes.values() {
            for (task, ok) in tasks {
                let c = info.task_status.entry(task.clone()).or_default();
                c.episodes += 1;
                c.successes += u64::from(*ok);
            }
        }

        // Pairs and episodes per label, from the commands (one per StepId: re-sends count once).
        if !command_topics.is_empty() {
            let mut seen: HashSet<(String, u64, u32)> = HashSet::new();
            let mut episodes: BTreeMap<String, BTreeSet<EpisodeKey>> = BTreeMap::new();
            for m in self.messages_on(&command_topics)? {
                let c: Command = m?.decode()?;
                if !seen.insert((c.id.env.clone(), c.id.episode, c.id.step)) {
                    continue;
                }
                if c.task.is_empty() {
                    info.unlabelled_commands += 1;
                    continue;
                }
                info.tasks.entry(c.task.clone()).or_default().pairs += 1;
                episodes.entry(c.task).or_default().insert((c.id.env, c.id.episode));
            }
            for (task, eps) in episodes {
                let t = info.tasks.entry(task.clone()).or_default();
                t.episodes = eps.len() as u64;
                for ep in &eps {
                    if let Some(outcome) = outcomes.get(ep) {
                        t.success.episodes += 1;
                        t.success.successes += u64::from(outcome.get(&task).copied().unwrap_or(false));
                    }
                }
            }
        }
        Ok(info)
    }
}

fn seconds(ns: u64) -> String {
    format!("{:.3} s", ns as f64 / 1e9)
}

impl fmt::Display for BagInfo {
    /// The layout of `ros2 bag info`, then the task table.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<String> =
            self.files.iter().map(|x| x.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()).collect();
        writeln!(f, "Files:             {}", names.join(", "))?;
        writeln!(f, "Bag size:          {:.1} KiB", self.bytes as f64 / 1024.0)?;
        writeln!(f, "Storage id:        mcap")?;
        writeln!(f, "Duration:          {}", seconds(self.duration_ns()))?;
        writeln!(f, "Start:             {} ns", self.start_ns)?;
        writeln!(f, "End:               {} ns", self.end_ns)?;
        writeln!(f, "Messages:          {}", self.messages)?;
        write!(f, "Topic information: ")?;
        for (i, t) in self.topics.iter().enumerate() {
            if i > 0 {
                write!(f, "                   ")?;
            }
            let qos: Vec<String> = t.qos.iter().map(|q| q.to_string()).collect();
            writeln!(
                f,
                "Topic: {} | Type: {} | Count: {} | Serialization Format: {} | QoS: {}",
                t.name,
                t.type_name,
                t.messages,
                t.serialization_format,
                qos.join(", ")
            )?;
        }
        if self.topics.is_empty() {
            writeln!(f)?;
        }
        for (k, v) in &self.custom_data {
            writeln!(f, "Custom data:       {k} = {v}")?;
        }
        if !self.tasks.is_empty() || self.unlabelled_commands > 0 {
            writeln!(f, "Tasks (from commands):")?;
            for (task, t) in &self.tasks {
                let rate =
                    t.success.rate().map(|r| format!("{:.1}% of {}", 100.0 * r, t.success.episodes)).unwrap_or_else(|| "unknown".into());
                writeln!(f, "  {task}: pairs {} | episodes {} | success {rate}", t.pairs, t.episodes)?;
            }
            if self.unlabelled_commands > 0 {
                writeln!(f, "  (unlabelled): pairs {}", self.unlabelled_commands)?;
            }
        }
        if !self.task_status.is_empty() {
            writeln!(f, "Task success (from task_status, all episodes):")?;
            for (task, s) in &self.task_status {
                writeln!(f, "  {task}: {} of {} episodes ({:.1}%)", s.successes, s.episodes, 100.0 * s.rate().unwrap_or(0.0))?;
            }
        }
        Ok(())
    }
}
