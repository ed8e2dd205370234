//! Expert data for the learner, from demonstration bags: per task label, the transitions
//! (s, a, s', final) the original code keeps in its `int_{i}.gz` buffers (`create_expert_data.py`).
//!
//! Each `command` is joined with the `observation` of the same `StepId` (s) and the one of the
//! next step of the same episode and env (s'). A command without both is not a transition.
//! The last transition of every contiguous same-task run within an episode is *final*: the
//! reference's "end" indices, where the next stored observation is not this transition's s'.
//!
//! Speed: chunks are decompressed and decoded on all cores straight from the memory map into
//! preallocated contiguous `Vec<f32>`s; the join is a merge of two sorted key lists.

use crate::error::{Error, Result};
use crate::reader::{BagReader, McapFile};
use crate::types::schema_matches;
use lfgp_msgs::RosMessage;
use lfgp_msgs::msg::{Command, Observation};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

/// Floats in an observation (`Observation.state`) and in an action (`Command.action`).
pub use lfgp_core::{ACTION_DIM, OBS_DIM};

/// The transitions of one task, in contiguous row-major buffers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskBuffer {
    /// s, `len() × OBS_DIM`.
    pub observations: Vec<f32>,
    /// a, `len() × ACTION_DIM`.
    pub actions: Vec<f32>,
    /// s', `len() × OBS_DIM`.
    pub next_observations: Vec<f32>,
    /// Last transition of a contiguous same-task run within an episode.
    pub is_final: Vec<bool>,
}

impl TaskBuffer {
    /// Transitions.
    pub fn len(&self) -> usize {
        self.is_final.len()
    }
    /// No transitions.
    pub fn is_empty(&self) -> bool {
        self.is_final.is_empty()
    }
    /// s of transition `i`.
    pub fn observation(&self, i: usize) -> &[f32] {
        &self.observations[i * OBS_DIM..(i + 1) * OBS_DIM]
    }
    /// a of transition `i`.
    pub fn action(&self, i: usize) -> &[f32] {
        &self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM]
    }
    /// s' of transition `i`.
    pub fn next_observation(&self, i: usize) -> &[f32] {
        &self.next_observations[i * OBS_DIM..(i + 1) * OBS_DIM]
    }
    /// Indices of final transitions.
    pub fn final_indices(&self) -> Vec<usize> {
        self.is_final.iter().enumerate().filter(|(_, f)| **f).map(|(i, _)| i).collect()
    }
    /// The share of a reference-protocol dataset a run reads: the first `regular` transitions
    /// (in recorded order), then the final transition of each later demonstration (the
    /// success-triggering last pair of every further successful episode) up to `extra_finals`
    /// of them. That is how the original data were cut (`create_subsampled_data.py`: the
    /// first 800 pairs, then the last pairs of 200 further trajectories), so a collection made
    /// to 800 + 200 reads back whole at 800 + 200, and a larger one gives the same kind of data
    /// at any smaller share. The last regular transition ends a demonstration (it is final).
    /// A buffer holding less gives what it has.
    pub fn protocol_share(&self, regular: usize, extra_finals: usize) -> ProtocolShare {
        let regular = regular.min(self.len());
        let mut out = TaskBuffer::default();
        let finals: Vec<usize> = (regular..self.len()).filter(|&i| self.is_final[i]).take(extra_finals).collect();
        out.reserve(regular + finals.len());
        for i in (0..regular).chain(finals.iter().copied()) {
            out.observations.extend_from_slice(self.observation(i));
            out.actions.extend_from_slice(self.action(i));
            out.next_observations.extend_from_slice(self.next_observation(i));
            out.is_final.push(self.is_final[i] || i + 1 == regular);
        }
        ProtocolShare { regular, extra_finals: finals.len(), buffer: out }
    }

    /// Every `every`-th transition of each demonstration (offsets 0, every, 2·every, … from
    /// its start) and its last one, as the original's subsampled datasets were made
    /// (`create_subsampled_data.py` with `keep_every_nth` and `--keep_last`; the paper's
    /// every-20th ablation, after DAC and GAIL). `every` 1 (or 0) keeps everything.
    pub fn subsampled(&self, every: usize) -> TaskBuffer {
        let every = every.max(1);
        let mut out = TaskBuffer::default();
        let mut offset = 0;
        for i in 0..self.len() {
            if offset % every == 0 || self.is_final[i] {
                out.observations.extend_from_slice(self.observation(i));
                out.actions.extend_from_slice(self.action(i));
                out.next_observations.extend_from_slice(self.next_observation(i));
                out.is_final.push(self.is_final[i]);
            }
            offset = if self.is_final[i] { 0 } else { offset + 1 };
        }
        out
    }

    fn reserve(&mut self, n: usize) {
        self.observations.reserve(n * OBS_DIM);
        self.actions.reserve(n * ACTION_DIM);
        self.next_observations.reserve(n * OBS_DIM);
        self.is_final.reserve(n);
    }
}

/// What [`TaskBuffer::protocol_share`] took.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ProtocolShare {
    /// The transitions: the regular ones, then the extra finals.
    pub buffer: TaskBuffer,
    /// Regular transitions taken.
    pub regular: usize,
    /// Extra final transitions taken.
    pub extra_finals: usize,
}

/// Counts that explain what was and was not used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExpertStats {
    /// Bags read.
    pub bags: usize,
    /// Observation messages decoded.
    pub observations: u64,
    /// Command messages decoded.
    pub commands: u64,
    /// Observations repeated with a `StepId` already seen (lockstep re-publishes); first kept.
    pub duplicate_observations: u64,
    /// Commands repeated with a `StepId` already seen; first kept.
    pub duplicate_commands: u64,
    /// Commands with an empty task label (not used).
    pub unlabelled_commands: u64,
    /// Labelled commands lacking s or s' (e.g. answering the last observation of an episode).
    pub unpaired_commands: u64,
}

/// Per-task expert buffers from one or more bags.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExpertData {
    /// Buffers by task label (`Command.task`).
    pub tasks: BTreeMap<String, TaskBuffer>,
    /// What was read.
    pub stats: ExpertStats,
}

impl ExpertData {
    /// The buffer of one task.
    pub fn task(&self, label: &str) -> Option<&TaskBuffer> {
        self.tasks.get(label)
    }
    /// Transitions over all tasks.
    pub fn transitions(&self) -> usize {
        self.tasks.values().map(TaskBuffer::len).sum()
    }
}

/// Reads expert buffers from bags (directories or `.mcap` files), bag after bag.
/// Errors name the bag: no `command` topic ([`Error::NoCommands`]), no labels
/// ([`Error::NoLabels`]), an observation or command topic whose schema or bytes are not the
/// 59-float layout ([`Error::Layout`]).
pub fn read_expert_buffers<P: AsRef<Path>>(paths: &[P]) -> Result<ExpertData> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(8);
    read_expert_buffers_with(paths, threads)
}

/// [`read_expert_buffers`] with an explicit number of decoding threads (at least 1).
pub fn read_expert_buffers_with<P: AsRef<Path>>(paths: &[P], threads: usize) -> Result<ExpertData> {
    let mut data = ExpertData::default();
    for p in paths {
        let bag = p.as_ref();
        let decoded = decode_bag(bag, threads.max(1))?;
        join_into(&mut data, decoded, bag, threads.max(1))?;
        data.stats.bags += 1;
    }
    Ok(data)
}

/// (env id, episode, step).
type Key = (u32, u64, u32);

#[derive(Default)]
struct Interner {
    ids: HashMap<String, u32>,
    names: Vec<String>,
}

impl Interner {
    fn id(&mut self, s: &str) -> u32 {
        if let Some(&i) = self.ids.get(s) {
            return i;
        }
        let i = self.names.len() as u32;
        self.names.push(s.to_string());
        self.ids.insert(s.to_string(), i);
        i
    }
}

/// What one worker decoded from its chunks.
#[derive(Default)]
struct Decoded {
    envs: Interner,
    labels: Interner,
    obs_keys: Vec<Key>,
    obs: Vec<f32>,
    cmd_keys: Vec<Key>,
    actions: Vec<f32>,
    /// Label id, `u32::MAX` for an empty label.
    cmd_labels: Vec<u32>,
}

impl Decoded {
    fn with_capacity(obs: usize, cmds: usize) -> Self {
        Decoded {
            obs_keys: Vec::with_capacity(obs),
            obs: Vec::with_capacity(obs * OBS_DIM),
            cmd_keys: Vec::with_capacity(cmds),
            actions: Vec::with_capacity(cmds * ACTION_DIM),
            cmd_labels: Vec::with_capacity(cmds),
            ..Default::default()
        }
    }
}

/// Rows of floats left in the buffers the workers filled: merging moves them, never copies.
struct Rows {
    dim: usize,
    parts: Vec<Vec<f32>>,
    /// First global row of each part.
    starts: Vec<usize>,
    rows: usize,
}

impl Rows {
    fn new(dim: usize) -> Self {
        Rows { dim, parts: Vec::new(), starts: Vec::new(), rows: 0 }
    }
    fn push(&mut self, part: Vec<f32>) {
        self.starts.push(self.rows);
        self.rows += part.len() / self.dim;
        self.parts.push(part);
    }
    fn row(&self, g: usize) -> &[f32] {
        let p = self.starts.partition_point(|&s| s <= g).saturating_sub(1);
        let local = g - self.starts[p];
        &self.parts[p][local * self.dim..(local + 1) * self.dim]
    }
}

/// Everything decoded from one bag: keys with bag-wide env and label ids, rows in parts.
struct Merged {
    envs: Interner,
    labels: Interner,
    obs_keys: Vec<Key>,
    obs: Rows,
    cmd_keys: Vec<Key>,
    actions: Rows,
    cmd_labels: Vec<u32>,
}

impl Merged {
    fn new() -> Self {
        Merged {
            envs: Interner::default(),
            labels: Interner::default(),
            obs_keys: Vec::new(),
            obs: Rows::new(OBS_DIM),
            cmd_keys: Vec::new(),
            actions: Rows::new(ACTION_DIM),
            cmd_labels: Vec::new(),
        }
    }

    /// Takes over a worker's part, remapping its env and label ids.
    fn append(&mut self, part: Decoded) {
        let envs: Vec<u32> = part.envs.names.iter().map(|n| self.envs.id(n)).collect();
        let labels: Vec<u32> = part.labels.names.iter().map(|n| self.labels.id(n)).collect();
        self.obs_keys.extend(part.obs_keys.iter().map(|&(e, ep, s)| (envs[e as usize], ep, s)));
        self.cmd_keys.extend(part.cmd_keys.iter().map(|&(e, ep, s)| (envs[e as usize], ep, s)));
        self.cmd_labels.extend(part.cmd_labels.iter().map(|&l| if l == u32::MAX { l } else { labels[l as usize] }));
        self.obs.push(part.obs);
        self.actions.push(part.actions);
    }
}

fn is_topic(topic: &str, name: &str) -> bool {
    topic.trim_end_matches('/').rsplit('/').next() == Some(name)
}

/// Finds the observation and command channels of a file and checks their layout.
fn select_channels(file: &McapFile, bag: &Path) -> Result<(HashSet<u16>, HashSet<u16>)> {
    let mut obs = HashSet::new();
    let mut cmd = HashSet::new();
    for (&id, c) in file.channels() {
        let ty = lfgp_msgs::registry::normalize(&c.type_name);
        let (wanted, set, what) = if ty == Observation::TYPE_NAME || is_topic(&c.topic, "observation") {
            (Observation::TYPE_NAME, &mut obs, "observation")
        } else if ty == Command::TYPE_NAME || is_topic(&c.topic, "command") {
            (Command::TYPE_NAME, &mut cmd, "command")
        } else {
            continue;
        };
        let layout = |reason: String| Error::Layout { bag: bag.to_path_buf(), topic: c.topic.clone(), reason };
        if ty != wanted {
            return Err(layout(format!("the {what} topic has type {}, the learner needs {wanted}", c.type_name)));
        }
        if c.message_encoding != "cdr" {
            return Err(layout(format!("message encoding is '{}', not cdr", c.message_encoding)));
        }
        if c.schema_encoding == "ros2msg" {
            schema_matches(wanted, &c.schema)
                .map_err(|e| layout(format!("its schema is not the {OBS_DIM}-float layout of {wanted}: {e}")))?;
        }
        set.insert(id);
    }
    Ok((obs, cmd))
}

fn decode_bag(bag: &Path, threads: usize) -> Result<Merged> {
    let reader = BagReader::open(bag)?;
    let mut out = Merged::new();
    let mut any_command_channel = false;
    let mut any_observation_channel = false;
    for file in reader.files() {
        let (obs_ids, cmd_ids) = select_channels(file, bag)?;
        any_command_channel |= !cmd_ids.is_empty();
        any_observation_channel |= !obs_ids.is_empty();
        if obs_ids.is_empty() && cmd_ids.is_empty() {
            continue;
        }
        for part in decode_file(file, &obs_ids, &cmd_ids, bag, threads)? {
            out.append(part);
        }
    }
    if !any_command_channel {
        return Err(Error::NoCommands { bag: bag.to_path_buf() });
    }
    if !any_observation_channel {
        return Err(Error::Layout {
            bag: bag.to_path_buf(),
            topic: "observation".into(),
            reason: "the bag has no observation topic (lfgp_msgs/msg/Observation)".into(),
        });
    }
    Ok(out)
}

fn decode_file(file: &McapFile, obs_ids: &HashSet<u16>, cmd_ids: &HashSet<u16>, bag: &Path, threads: usize) -> Result<Vec<Decoded>> {
    let stats = file.summary().stats.clone().unwrap_or_default();
    let count = |ids: &HashSet<u16>| ids.iter().map(|id| stats.channel_message_counts.get(id).copied().unwrap_or(0)).sum::<u64>() as usize;
    let (n_obs, n_cmd) = (count(obs_ids), count(cmd_ids));
    let wanted: HashSet<u16> = obs_ids.union(cmd_ids).copied().collect();
    // Only the chunks that hold observations or commands (by their message indexes).
    let mut chunks: Vec<_> = file
        .summary()
        .chunk_indexes
        .iter()
        .filter(|c| c.message_index_offsets.is_empty() || c.message_index_offsets.keys().any(|id| wanted.contains(id)))
        .cloned()
        .collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    if file.summary().chunk_indexes.is_empty() {
        return decode_unchunked(file, obs_ids, cmd_ids, bag).map(|d| vec![d]);
    }
    let workers = threads.min(chunks.len()).max(1);
    let per = chunks.len().div_ceil(workers).max(1);
    let parts: Vec<Result<Decoded>> = std::thread::scope(|s| {
        let handles: Vec<_> = chunks
            .chunks(per)
            .map(|group| {
                let share = group.len() as f64 / chunks.len() as f64;
                let cap = ((n_obs as f64 * share) as usize + 16, (n_cmd as f64 * share) as usize + 16);
                s.spawn(move || decode_chunks(file, group, obs_ids, cmd_ids, bag, cap))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(Error::Layout { bag: bag.to_path_buf(), topic: String::new(), reason: "a decoding thread panicked".into() })
                })
            })
            .collect()
    });
    parts.into_iter().collect()
}

fn decode_chunks(
    file: &McapFile,
    chunks: &[mcap::records::ChunkIndex],
    obs_ids: &HashSet<u16>,
    cmd_ids: &HashSet<u16>,
    bag: &Path,
    capacity: (usize, usize),
) -> Result<Decoded> {
    let mut part = Decoded::with_capacity(capacity.0, capacity.1);
    for index in chunks {
        let chunk = file.load_chunk(index)?;
        let corrupt = |what: String| Error::Corrupt { file: file.path().to_path_buf(), offset: chunk.offset, what };
        for r in chunk.records() {
            let r = r.map_err(corrupt)?;
            if !crate::chunk::is_message(&r) {
                continue;
            }
            let (header, data) = crate::chunk::message(r.body).map_err(corrupt)?;
            decode_one(&mut part, file, header.channel_id, header.log_time, data, Some(chunk.offset), obs_ids, cmd_ids, bag)?;
        }
    }
    Ok(part)
}

fn decode_unchunked(file: &McapFile, obs_ids: &HashSet<u16>, cmd_ids: &HashSet<u16>, bag: &Path) -> Result<Decoded> {
    let mut part = Decoded::default();
    let stream = mcap::MessageStream::new(file.bytes()).map_err(|e| crate::reader::diagnose(file.path(), file.bytes(), &e.to_string()))?;
    for m in stream {
        let m = m.map_err(|e| crate::reader::diagnose(file.path(), file.bytes(), &e.to_string()))?;
        if obs_ids.contains(&m.channel.id) || cmd_ids.contains(&m.channel.id) {
            decode_one(&mut part, file, m.channel.id, m.log_time, &m.data, None, obs_ids, cmd_ids, bag)?;
        }
    }
    Ok(part)
}

#[allow(clippy::too_many_arguments)]
fn decode_one(
    part: &mut Decoded,
    file: &McapFile,
    channel: u16,
    log_time: u64,
    data: &[u8],
    chunk: Option<u64>,
    obs_ids: &HashSet<u16>,
    cmd_ids: &HashSet<u16>,
    bag: &Path,
) -> Result<()> {
    let layout = |what: &str, source: lfgp_msgs::Error| {
        let topic = file.channels().get(&channel).map(|c| c.topic.clone()).unwrap_or_default();
        let place = chunk.map(|o| format!(" (chunk at byte {o})")).unwrap_or_default();
        Error::Layout {
            bag: bag.to_path_buf(),
            topic,
            reason: format!(
                "the {what} at log time {log_time} ns in {}{place} does not decode as the {OBS_DIM}-float layout: {source}",
                file.path().display()
            ),
        }
    };
    if obs_ids.contains(&channel) {
        let o: Observation = lfgp_msgs::cdr::from_bytes(data).map_err(|e| layout("observation", e))?;
        let env = part.envs.id(&o.id.env);
        part.obs_keys.push((env, o.id.episode, o.id.step));
        part.obs.extend_from_slice(&o.state);
    } else if cmd_ids.contains(&channel) {
        let c: Command = lfgp_msgs::cdr::from_bytes(data).map_err(|e| layout("command", e))?;
        let env = part.envs.id(&c.id.env);
        part.cmd_keys.push((env, c.id.episode, c.id.step));
        part.actions.extend_from_slice(&c.action);
        part.cmd_labels.push(if c.task.is_empty() { u32::MAX } else { part.labels.id(&c.task) });
    }
    Ok(())
}

/// Sorted, de-duplicated (first occurrence kept) indices of `keys`.
fn sorted_unique(keys: &[Key]) -> (Vec<u32>, u64) {
    let mut order: Vec<u32> = (0..keys.len() as u32).collect();
    // Stable: among equal keys the first in file order (the first one published) comes first.
    order.sort_by_key(|&i| keys[i as usize]);
    let before = order.len();
    order.dedup_by_key(|i| keys[*i as usize]);
    let dups = (before - order.len()) as u64;
    (order, dups)
}

fn join_into(data: &mut ExpertData, d: Merged, bag: &Path, threads: usize) -> Result<()> {
    let commands = d.cmd_keys.len() as u64;
    data.stats.observations += d.obs_keys.len() as u64;
    data.stats.commands += commands;
    if d.cmd_labels.iter().all(|&l| l == u32::MAX) {
        return Err(Error::NoLabels { bag: PathBuf::from(bag), commands });
    }
    let (obs_order, obs_dups) = sorted_unique(&d.obs_keys);
    let (cmd_order, cmd_dups) = sorted_unique(&d.cmd_keys);
    data.stats.duplicate_observations += obs_dups;
    data.stats.duplicate_commands += cmd_dups;

    // Merge join: for each command (sorted), the obs with its key (s) and with step + 1 (s').
    struct Pair {
        cmd: u32,
        s: u32,
        next: u32,
    }
    let mut pairs: Vec<Pair> = Vec::with_capacity(cmd_order.len());
    let mut o = 0usize;
    for &c in &cmd_order {
        let label = d.cmd_labels[c as usize];
        if label == u32::MAX {
            data.stats.unlabelled_commands += 1;
            continue;
        }
        let key = d.cmd_keys[c as usize];
        while o < obs_order.len() && d.obs_keys[obs_order[o] as usize] < key {
            o += 1;
        }
        let s = (o < obs_order.len() && d.obs_keys[obs_order[o] as usize] == key).then(|| obs_order[o]);
        let next_key = (key.0, key.1, key.2.wrapping_add(1));
        let next = s.and_then(|_| {
            let j = o + 1;
            (key.2 != u32::MAX && j < obs_order.len() && d.obs_keys[obs_order[j] as usize] == next_key).then(|| obs_order[j])
        });
        match (s, next) {
            (Some(s), Some(next)) => pairs.push(Pair { cmd: c, s, next }),
            _ => data.stats.unpaired_commands += 1,
        }
    }

    // Final: the next transition is not this one's successor in the same episode and task.
    let finals: Vec<bool> = (0..pairs.len())
        .map(|i| {
            let key = d.cmd_keys[pairs[i].cmd as usize];
            let label = d.cmd_labels[pairs[i].cmd as usize];
            match pairs.get(i + 1) {
                None => true,
                Some(q) => {
                    let k = d.cmd_keys[q.cmd as usize];
                    k.0 != key.0 || k.1 != key.1 || k.2 != key.2.wrapping_add(1) || d.cmd_labels[q.cmd as usize] != label
                }
            }
        })
        .collect();

    // Per task: reserve once, then fill s (+ a, final) and s' side by side.
    let mut by_label: Vec<Vec<usize>> = vec![Vec::new(); d.labels.names.len()];
    for (i, p) in pairs.iter().enumerate() {
        by_label[d.cmd_labels[p.cmd as usize] as usize].push(i);
    }
    for (label, members) in d.labels.names.iter().zip(&by_label) {
        if members.is_empty() {
            continue;
        }
        let buf = data.tasks.entry(label.clone()).or_default();
        buf.reserve(members.len());
        let TaskBuffer { observations, actions, next_observations, is_final } = buf;
        let mut fill_s = || {
            for &i in members {
                observations.extend_from_slice(d.obs.row(pairs[i].s as usize));
                actions.extend_from_slice(d.actions.row(pairs[i].cmd as usize));
                is_final.push(finals[i]);
            }
        };
        let mut fill_next = || {
            for &i in members {
                next_observations.extend_from_slice(d.obs.row(pairs[i].next as usize));
            }
        };
        // Writing fresh memory is page-fault bound: two threads halve it on big buffers.
        if threads > 1 && members.len() > 4096 {
            std::thread::scope(|scope| {
                scope.spawn(fill_next);
                fill_s();
            });
        } else {
            fill_s();
            fill_next();
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A buffer of demonstrations with the given lengths; transition i's first observation
    /// value is i.
    fn runs(lengths: &[usize]) -> TaskBuffer {
        let mut b = TaskBuffer::default();
        let mut i = 0;
        for &len in lengths {
            for k in 0..len {
                b.observations.extend(std::iter::once(i as f32).chain(std::iter::repeat_n(0.0, OBS_DIM - 1)));
                b.actions.extend([i as f32; ACTION_DIM]);
                b.next_observations.extend(std::iter::repeat_n(i as f32 + 0.5, OBS_DIM));
                b.is_final.push(k + 1 == len);
                i += 1;
            }
        }
        b
    }

    fn firsts(b: &TaskBuffer) -> Vec<usize> {
        (0..b.len()).map(|i| b.observation(i)[0] as usize).collect()
    }

    #[test]
    fn protocol_share_takes_the_first_regular_pairs_then_later_finals() {
        // 800 + 200 in miniature: regular demonstrations of 5 + 4 (cut to 9), then 3 finals.
        let small = runs(&[5, 4, 1, 1, 1]);
        let whole = small.protocol_share(9, 3);
        assert_eq!((whole.regular, whole.extra_finals), (9, 3));
        assert_eq!(whole.buffer, small, "a collection read at its own sizes is read whole");
        // A larger collection (the single-task share) read at the multitask share: the first 7
        // transitions (the second demonstration cut after 2), then the last transition of the
        // cut one and of the next, up to 2.
        let large = runs(&[5, 4, 6, 3, 1, 1]);
        let share = large.protocol_share(7, 2);
        assert_eq!((share.regular, share.extra_finals), (7, 2));
        assert_eq!(firsts(&share.buffer), vec![0, 1, 2, 3, 4, 5, 6, 8, 14]);
        assert_eq!(share.buffer.is_final, vec![false, false, false, false, true, false, true, true, true]);
        assert_eq!(share.buffer.action(8), &[14.0; ACTION_DIM]);
        assert_eq!(share.buffer.next_observation(7)[0], 8.5);
        // Every 3rd transition of each demonstration and its last: of [5, 4, 6, 3, 1, 1],
        // offsets 0, 3, 4 | 0, 3 | 0, 3, 5 | 0, 2 | 0 | 0.
        let sub = large.subsampled(3);
        assert_eq!(firsts(&sub), vec![0, 3, 4, 5, 8, 9, 12, 14, 15, 17, 18, 19]);
        assert_eq!(sub.final_indices().len(), 6);
        assert_eq!(large.subsampled(1), large);
        // Too little data: all there is.
        let short = runs(&[3, 1]).protocol_share(10, 5);
        assert_eq!((short.regular, short.extra_finals), (4, 0));
        assert_eq!(short.buffer.len(), 4);
    }
}
