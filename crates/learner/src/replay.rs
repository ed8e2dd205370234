//! Replay and expert buffers, and the batch samplers of the LfGP, DAC and BC updates.
//!
//! # Storage
//! Rows are 60 `f32`s: the 59-D observation plus the absorbing flag (0 for every transition
//! the environment produces; episodes only end by timeout). A transition stores its action
//! (4 `f32`) and the indices of its s and s' rows (2 `u32`). Consecutive transitions of one
//! stream (one environment) share rows: when s of a new transition equals, bit for bit, s' of
//! the stream's previous transition, that row is reused, so an episode of L steps stores L + 1
//! rows instead of 2L.
//!
//! Bytes per transition, for episodes of L transitions: 16 (action) + 8 (row indices) +
//! 240 · (L + 1)/L, i.e. **264.67 bytes at L = 360** (the training episodes) and 266.67 at
//! L = 90, against 496 for separate s and s' arrays. 4 M transitions of 360-step episodes
//! take 1.06 GB. Storage grows in blocks of 65 536 rows (15.7 MB of rows), so nothing is
//! preallocated for an unused capacity and growing never copies what is stored; only the
//! first block grows by doubling, so a small buffer stays small. Like the reference's 4 M
//! memory, the buffer does not overwrite: a push past the capacity is an error.
//!
//! # Sampling
//! Every sampler draws from a caller-provided RNG (the learner's seeded `ChaCha8Rng`), so a
//! resumed run that restores the RNG (and the buffer: [`ReplayBuffer::save`] / [`ReplayBuffer::load`])
//! draws the same batches. All draws are uniform with
//! replacement, as the reference's `randint` sampling.
//! - [`ReplayBuffer::sample_uniform`]: the discriminator's policy batch and BC batches.
//! - [`ExpertBuffer::sample_final_biased`]: a discriminator expert batch with the 0.95 final
//!   bias: int(0.95·256) = 243 rows from the "end" transitions and 13 from the others.
//! - [`sample_sac_batch`] with [`ExpertMix`]: the SAC batch, whose first int(rate·256) rows
//!   come from the expert buffers (rate 0.1, × 0.99999 before every update), int(n/T) per task
//!   and the remainder to the main task, the rest from the agent's buffer.

use lfgp_bags::{ExpertData, TaskBuffer};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// Floats of an environment observation, of a stored row and of the networks' observation input
/// (observation + absorbing flag), and of an action.
pub use lfgp_core::{ACTION_DIM, OBS_DIM, ROW_DIM};
/// Batch size of every update in the reference.
pub const BATCH_SIZE: usize = 256;
/// Share of a discriminator expert batch taken from final transitions.
pub const FINAL_SAMPLE_PROPORTION: f64 = 0.95;
/// Initial share of expert rows in the SAC batch.
pub const EXPERT_RATE: f64 = 0.1;
/// Factor applied to the expert share before every SAC update.
pub const EXPERT_RATE_DECAY: f64 = 0.99999;
/// The reference replay capacity (transitions).
pub const REFERENCE_CAPACITY: usize = 4_000_000;

/// Rows per storage block.
const BLOCK_ROWS: usize = 1 << 16;

/// What can go wrong filling or sampling buffers.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    /// An observation, row or action of the wrong length.
    #[error("{what} has {got} floats; expected {expected}")]
    WrongWidth {
        /// Which input.
        what: &'static str,
        /// Accepted length(s), in words.
        expected: &'static str,
        /// Given length.
        got: usize,
    },
    /// The buffer holds its capacity already.
    #[error("replay buffer full: capacity {capacity} transitions (the buffer does not overwrite)")]
    Full {
        /// The capacity.
        capacity: usize,
    },
    /// Sampling from a buffer without transitions.
    #[error("cannot sample from the empty {0}")]
    Empty(String),
    /// The expert data has no buffer for a task the learner needs.
    #[error("the expert data has no transitions for task {task:?} (it has: {available})")]
    MissingTask {
        /// The task's label.
        task: String,
        /// The labels present.
        available: String,
    },
    /// The per-task split or an index is inconsistent with the buffers.
    #[error("{0}")]
    Invalid(String),
    /// Reading or writing a saved buffer failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Rows of `W` floats in blocks of [`BLOCK_ROWS`]; the first block grows, later blocks are
/// allocated whole.
#[derive(Clone, Debug, Default)]
struct RowStore<const W: usize> {
    blocks: Vec<Vec<f32>>,
    rows: usize,
}

impl<const W: usize> RowStore<W> {
    fn push(&mut self, row: &[f32]) {
        debug_assert_eq!(row.len(), W);
        if self.rows.is_multiple_of(BLOCK_ROWS) && self.rows / BLOCK_ROWS == self.blocks.len() {
            let capacity = if self.blocks.is_empty() { 0 } else { BLOCK_ROWS * W };
            self.blocks.push(Vec::with_capacity(capacity));
        }
        self.blocks.last_mut().expect("a block exists").extend_from_slice(row);
        self.rows += 1;
    }

    fn row(&self, i: usize) -> &[f32] {
        let block = &self.blocks[i / BLOCK_ROWS];
        let at = (i % BLOCK_ROWS) * W;
        &block[at..at + W]
    }

    fn allocated_bytes(&self) -> usize {
        self.blocks.iter().map(|b| b.capacity() * size_of::<f32>()).sum()
    }
}

/// The agent's (or one expert task's) transitions, stored without duplicating chained
/// observations (see the module docs for the layout and its bytes per transition).
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    capacity: usize,
    rows: RowStore<ROW_DIM>,
    actions: RowStore<ACTION_DIM>,
    /// (s row, s' row) of each transition.
    links: Vec<[u32; 2]>,
    /// The s' row of each stream's latest transition.
    stream_tails: BTreeMap<u32, u32>,
}

impl ReplayBuffer {
    /// An empty buffer for at most `capacity` transitions; nothing is allocated up front.
    pub fn new(capacity: usize) -> Result<ReplayBuffer, ReplayError> {
        // Two rows per transition at worst, indexed by u32.
        if capacity == 0 || capacity > (u32::MAX as usize) / 2 {
            return Err(ReplayError::Invalid(format!("replay capacity {capacity} must be in 1..={}", u32::MAX / 2)));
        }
        Ok(ReplayBuffer {
            capacity,
            rows: RowStore::default(),
            actions: RowStore::default(),
            links: Vec::new(),
            stream_tails: BTreeMap::new(),
        })
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.links.len()
    }

    /// No transitions.
    pub fn is_empty(&self) -> bool {
        self.links.is_empty()
    }

    /// Maximum transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Distinct observation rows stored.
    pub fn stored_rows(&self) -> usize {
        self.rows.rows
    }

    /// Bytes held by the buffer's storage (allocated, not just used).
    pub fn allocated_bytes(&self) -> usize {
        self.rows.allocated_bytes() + self.actions.allocated_bytes() + self.links.capacity() * size_of::<[u32; 2]>()
    }

    /// Bytes used by the stored transitions: rows, actions and row indices.
    pub fn used_bytes(&self) -> usize {
        self.rows.rows * ROW_DIM * 4 + self.links.len() * (ACTION_DIM * 4 + size_of::<[u32; 2]>())
    }

    /// Appends a transition of stream 0 (a single environment); see [`push_from`](Self::push_from).
    pub fn push(&mut self, obs: &[f32], action: &[f32], next_obs: &[f32]) -> Result<(), ReplayError> {
        self.push_from(0, obs, action, next_obs)
    }

    /// Appends the transition (s, a, s') of `stream` (an environment id). `obs` and
    /// `next_obs` are 59-D observations (absorbing flag 0 appended) or 60-D rows. s reuses
    /// the stream's previous s' row when bit-identical.
    pub fn push_from(&mut self, stream: u32, obs: &[f32], action: &[f32], next_obs: &[f32]) -> Result<(), ReplayError> {
        let obs = to_row(obs, "observation")?;
        let next_obs = to_row(next_obs, "next observation")?;
        if action.len() != ACTION_DIM {
            return Err(ReplayError::WrongWidth { what: "action", expected: "4", got: action.len() });
        }
        if self.links.len() >= self.capacity {
            return Err(ReplayError::Full { capacity: self.capacity });
        }
        let chained = self.stream_tails.get(&stream).copied().filter(|&tail| bits_equal(self.rows.row(tail as usize), &obs));
        let obs_row = match chained {
            Some(row) => row,
            None => {
                self.rows.push(&obs);
                (self.rows.rows - 1) as u32
            }
        };
        self.rows.push(&next_obs);
        let next_row = (self.rows.rows - 1) as u32;
        self.actions.push(action);
        if self.links.len() == self.links.capacity() {
            // Grow the index like the row blocks: doubling while small, then whole blocks.
            let extra = self.links.capacity().clamp(16, BLOCK_ROWS).min(self.capacity - self.links.len());
            self.links.reserve_exact(extra);
        }
        self.links.push([obs_row, next_row]);
        self.stream_tails.insert(stream, next_row);
        Ok(())
    }

    /// Ends `stream`'s episode: its next transition never chains to the last one, even if
    /// its s equals the last s' (a reset to the same state).
    pub fn end_episode(&mut self, stream: u32) {
        self.stream_tails.remove(&stream);
    }

    /// s (60-D row) of transition `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        self.rows.row(self.links[i][0] as usize)
    }

    /// a of transition `i`.
    pub fn action(&self, i: usize) -> &[f32] {
        self.actions.row(i)
    }

    /// s' (60-D row) of transition `i`.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        self.rows.row(self.links[i][1] as usize)
    }

    /// Whether transition `i + 1` does not continue transition `i` (its s is not i's s'), the
    /// reference's "end" test `obs[i+1] != next_obs[i]`; false for the last transition, which
    /// the reference counts among the "others".
    pub fn is_end(&self, i: usize) -> bool {
        i + 1 < self.len() && !bits_equal(self.obs(i + 1), self.next_obs(i))
    }

    /// Appends transition `i` to `batch`.
    pub fn copy_into(&self, i: usize, batch: &mut Batch) {
        batch.obs.extend_from_slice(self.obs(i));
        batch.actions.extend_from_slice(self.action(i));
        batch.next_obs.extend_from_slice(self.next_obs(i));
    }

    /// Appends `n` transitions drawn uniformly with replacement to `batch`.
    pub fn sample_uniform<R: Rng + ?Sized>(&self, n: usize, rng: &mut R, batch: &mut Batch) -> Result<(), ReplayError> {
        if n == 0 {
            return Ok(());
        }
        if self.is_empty() {
            return Err(ReplayError::Empty("replay buffer".into()));
        }
        batch.reserve(n);
        for _ in 0..n {
            let i = rng.random_range(0..self.len());
            self.copy_into(i, batch);
        }
        Ok(())
    }
}

/// First bytes of a saved replay buffer (format version 1).
const SAVE_MAGIC: &[u8; 8] = b"LFGPRB01";

impl ReplayBuffer {
    /// Writes the buffer to `path` (little-endian: magic, capacity, rows, transitions, streams,
    /// then the rows, actions, row indices and stream tails), so a resumed run continues on the
    /// same data; [`ReplayBuffer::load`] reads it back bit for bit.
    pub fn save(&self, path: &Path) -> Result<(), ReplayError> {
        let io = |e: std::io::Error| ReplayError::Io { path: path.to_path_buf(), message: e.to_string() };
        let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(path).map_err(io)?);
        w.write_all(SAVE_MAGIC).map_err(io)?;
        for n in [self.capacity, self.rows.rows, self.links.len(), self.stream_tails.len()] {
            w.write_all(&(n as u64).to_le_bytes()).map_err(io)?;
        }
        for block in self.rows.blocks.iter().chain(&self.actions.blocks) {
            for v in block {
                w.write_all(&v.to_le_bytes()).map_err(io)?;
            }
        }
        for link in &self.links {
            w.write_all(&link[0].to_le_bytes()).map_err(io)?;
            w.write_all(&link[1].to_le_bytes()).map_err(io)?;
        }
        for (stream, tail) in &self.stream_tails {
            w.write_all(&stream.to_le_bytes()).map_err(io)?;
            w.write_all(&tail.to_le_bytes()).map_err(io)?;
        }
        w.flush().map_err(io)
    }

    /// Reads a buffer written by [`ReplayBuffer::save`]; a file of another format, truncated,
    /// or with row indices out of range is an error.
    pub fn load(path: &Path) -> Result<ReplayBuffer, ReplayError> {
        let io = |e: std::io::Error| ReplayError::Io { path: path.to_path_buf(), message: e.to_string() };
        let bad = |what: String| ReplayError::Io { path: path.to_path_buf(), message: what };
        let mut r = BufReader::with_capacity(1 << 20, std::fs::File::open(path).map_err(io)?);
        let mut magic = [0u8; 8];
        r.read_exact(&mut magic).map_err(io)?;
        if &magic != SAVE_MAGIC {
            return Err(bad("not a saved lfgp replay buffer (bad magic)".into()));
        }
        let mut u64s = [0usize; 4];
        for n in &mut u64s {
            let mut b = [0u8; 8];
            r.read_exact(&mut b).map_err(io)?;
            *n = usize::try_from(u64::from_le_bytes(b)).map_err(|_| bad("size does not fit this machine".into()))?;
        }
        let [capacity, rows, transitions, streams] = u64s;
        if transitions > capacity || rows > 2 * transitions {
            return Err(bad(format!("inconsistent header: capacity {capacity}, rows {rows}, transitions {transitions}")));
        }
        let mut buffer = ReplayBuffer::new(capacity)?;
        let mut read_f32s = |n: usize, out: &mut Vec<f32>| -> Result<(), ReplayError> {
            let mut bytes = vec![0u8; n * 4];
            r.read_exact(&mut bytes).map_err(io)?;
            out.extend(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])));
            Ok(())
        };
        let mut row = Vec::with_capacity(ROW_DIM);
        for _ in 0..rows {
            row.clear();
            read_f32s(ROW_DIM, &mut row)?;
            buffer.rows.push(&row);
        }
        for _ in 0..transitions {
            row.clear();
            read_f32s(ACTION_DIM, &mut row)?;
            buffer.actions.push(&row);
        }
        let mut read_u32 = || -> Result<u32, ReplayError> {
            let mut b = [0u8; 4];
            r.read_exact(&mut b).map_err(io)?;
            Ok(u32::from_le_bytes(b))
        };
        // A corrupt header must not reserve memory the file does not back.
        buffer.links.reserve_exact(transitions.min(BLOCK_ROWS));
        for _ in 0..transitions {
            let link = [read_u32()?, read_u32()?];
            if link.iter().any(|&i| i as usize >= rows) {
                return Err(bad(format!("row index {link:?} beyond {rows} rows")));
            }
            buffer.links.push(link);
        }
        for _ in 0..streams {
            let (stream, tail) = (read_u32()?, read_u32()?);
            if tail as usize >= rows {
                return Err(bad(format!("stream tail {tail} beyond {rows} rows")));
            }
            buffer.stream_tails.insert(stream, tail);
        }
        Ok(buffer)
    }
}

/// A 60-D row from a 59-D observation (flag 0) or a 60-D row.
fn to_row(values: &[f32], what: &'static str) -> Result<[f32; ROW_DIM], ReplayError> {
    let mut row = [0.0; ROW_DIM];
    match values.len() {
        OBS_DIM | ROW_DIM => {
            row[..values.len()].copy_from_slice(values);
            Ok(row)
        }
        got => Err(ReplayError::WrongWidth { what, expected: "59 (observation) or 60 (with absorbing flag)", got }),
    }
}

fn bits_equal(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// A batch of transitions as row-major `f32` arrays, ready to upload as tensors.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// s, `len() × 60`.
    pub obs: Vec<f32>,
    /// a, `len() × 4`.
    pub actions: Vec<f32>,
    /// s', `len() × 60`.
    pub next_obs: Vec<f32>,
}

impl Batch {
    /// An empty batch with room for `n` transitions.
    pub fn with_capacity(n: usize) -> Batch {
        let mut b = Batch::default();
        b.reserve(n);
        b
    }

    /// Transitions in the batch.
    pub fn len(&self) -> usize {
        self.actions.len() / ACTION_DIM
    }

    /// No transitions.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Empties the batch, keeping its allocation.
    pub fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.next_obs.clear();
    }

    fn reserve(&mut self, n: usize) {
        self.obs.reserve(n * ROW_DIM);
        self.actions.reserve(n * ACTION_DIM);
        self.next_obs.reserve(n * ROW_DIM);
    }
}

/// One task's expert transitions with the reference's end/other split.
#[derive(Clone, Debug)]
pub struct ExpertBuffer {
    buffer: ReplayBuffer,
    ends: Vec<u32>,
    others: Vec<u32>,
}

impl ExpertBuffer {
    /// The expert buffer of `transitions` (in stored order). "End" indices are the i where
    /// s of i + 1 differs from s' of i (the last transition of each stored trajectory); the
    /// rest, the final buffer index included, are "others".
    pub fn new(buffer: ReplayBuffer) -> ExpertBuffer {
        let (ends, others): (Vec<u32>, Vec<u32>) = (0..buffer.len() as u32).partition(|&i| buffer.is_end(i as usize));
        ExpertBuffer { buffer, ends, others }
    }

    /// The buffer of one task read from demonstration bags (`lfgp_bags::read_expert_buffers`).
    pub fn from_task_buffer(task: &TaskBuffer) -> Result<ExpertBuffer, ReplayError> {
        let mut buffer = ReplayBuffer::new(task.len().max(1))?;
        for i in 0..task.len() {
            buffer.push(task.observation(i), task.action(i), task.next_observation(i))?;
        }
        Ok(ExpertBuffer::new(buffer))
    }

    /// The transitions.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// Transitions.
    pub fn len(&self) -> usize {
        self.buffer.len()
    }

    /// No transitions.
    pub fn is_empty(&self) -> bool {
        self.buffer.is_empty()
    }

    /// The "end" indices.
    pub fn ends(&self) -> &[u32] {
        &self.ends
    }

    /// The other indices (the final buffer index among them).
    pub fn others(&self) -> &[u32] {
        &self.others
    }

    /// Appends a discriminator expert batch of `n` rows: int(`final_proportion`·n) drawn
    /// uniformly with replacement from the ends and the rest from the others (243 + 13 for
    /// n = 256 and the reference 0.95). A buffer without ends (a single stored trajectory)
    /// draws every row from the others.
    pub fn sample_final_biased<R: Rng + ?Sized>(
        &self,
        n: usize,
        final_proportion: f64,
        rng: &mut R,
        batch: &mut Batch,
    ) -> Result<(), ReplayError> {
        if self.is_empty() {
            return Err(ReplayError::Empty("expert buffer".into()));
        }
        let n_ends = if self.ends.is_empty() { 0 } else { (final_proportion * n as f64) as usize };
        batch.reserve(n);
        for (pool, count) in [(&self.ends, n_ends), (&self.others, n - n_ends)] {
            for _ in 0..count {
                let i = pool[rng.random_range(0..pool.len())];
                self.buffer.copy_into(i as usize, batch);
            }
        }
        Ok(())
    }
}

impl ExpertBuffer {
    /// Appends `n` rows drawn uniformly with replacement from the whole buffer, finals and
    /// others alike (the paper's expert-sampling ablation).
    pub fn sample_uniform<R: Rng + ?Sized>(&self, n: usize, rng: &mut R, batch: &mut Batch) -> Result<(), ReplayError> {
        if self.is_empty() {
            return Err(ReplayError::Empty("expert buffer".into()));
        }
        batch.reserve(n);
        for _ in 0..n {
            self.buffer.copy_into(rng.random_range(0..self.len()), batch);
        }
        Ok(())
    }
}

/// The expert buffers of every task, in task-list order.
#[derive(Clone, Debug)]
pub struct ExpertBuffers {
    buffers: Vec<ExpertBuffer>,
}

impl ExpertBuffers {
    /// Buffers in the order of `task_labels` (snake_case task names, as in the bags' command
    /// labels). A task without transitions is an error naming it and the labels present.
    pub fn from_expert_data(data: &ExpertData, task_labels: &[&str]) -> Result<ExpertBuffers, ReplayError> {
        let buffers = task_labels
            .iter()
            .map(|&label| match data.task(label).filter(|b| !b.is_empty()) {
                Some(task) => ExpertBuffer::from_task_buffer(task),
                None => Err(ReplayError::MissingTask {
                    task: label.to_string(),
                    available: data.tasks.keys().cloned().collect::<Vec<_>>().join(", "),
                }),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ExpertBuffers { buffers })
    }

    /// Buffers given directly, in task order (none may be empty).
    pub fn new(buffers: Vec<ExpertBuffer>) -> Result<ExpertBuffers, ReplayError> {
        if let Some(i) = buffers.iter().position(ExpertBuffer::is_empty) {
            return Err(ReplayError::Empty(format!("expert buffer of task {i}")));
        }
        Ok(ExpertBuffers { buffers })
    }

    /// Tasks.
    pub fn tasks(&self) -> usize {
        self.buffers.len()
    }

    /// The buffer of task `i`.
    pub fn task(&self, i: usize) -> &ExpertBuffer {
        &self.buffers[i]
    }

    /// Transitions over all tasks.
    pub fn transitions(&self) -> usize {
        self.buffers.iter().map(ExpertBuffer::len).sum()
    }

    /// One discriminator expert batch per task (`n` rows each, task i's rows labelled 1 for
    /// logit i), appended to `batch` task after task: `n × T` rows.
    pub fn sample_discriminator_batch<R: Rng + ?Sized>(
        &self,
        n: usize,
        final_proportion: f64,
        rng: &mut R,
        batch: &mut Batch,
    ) -> Result<(), ReplayError> {
        for buffer in &self.buffers {
            buffer.sample_final_biased(n, final_proportion, rng, batch)?;
        }
        Ok(())
    }

    /// Like [`ExpertBuffers::sample_discriminator_batch`], each task's rows drawn uniformly
    /// from its whole buffer.
    pub fn sample_discriminator_batch_uniform<R: Rng + ?Sized>(&self, n: usize, rng: &mut R, batch: &mut Batch) -> Result<(), ReplayError> {
        for buffer in &self.buffers {
            buffer.sample_uniform(n, rng, batch)?;
        }
        Ok(())
    }
}

/// The share of expert rows in SAC batches: `rate` starts at 0.1 and is multiplied by
/// 0.99999 before every update; serde-serialisable for checkpoints.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpertMix {
    /// The current share.
    pub rate: f64,
    /// The factor applied before each update.
    pub decay: f64,
}

impl Default for ExpertMix {
    fn default() -> Self {
        ExpertMix { rate: EXPERT_RATE, decay: EXPERT_RATE_DECAY }
    }
}

impl ExpertMix {
    /// Decays the rate for the next update and returns its expert row count int(rate·`batch`)
    /// (25 at the first update for 256 rows; 0 after about 324k updates).
    pub fn next_expert_rows(&mut self, batch: usize) -> usize {
        self.rate *= self.decay;
        (self.rate * batch as f64) as usize
    }
}

/// Expert rows per task for `n_expert` rows over `tasks` tasks: int(n/T) each, and the
/// remainder to `main` (25 at T = 6, main 2 → [4, 4, 5, 4, 4, 4]).
pub fn split_expert_rows(n_expert: usize, tasks: usize, main: usize) -> Result<Vec<usize>, ReplayError> {
    if main >= tasks {
        return Err(ReplayError::Invalid(format!("main task index {main} is not among {tasks} tasks")));
    }
    let each = n_expert / tasks;
    let mut split = vec![each; tasks];
    split[main] += n_expert - each * tasks;
    Ok(split)
}

/// What [`sample_sac_batch`] put in the batch.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SacBatchInfo {
    /// Expert rows per task (they come first, task after task).
    pub expert_rows: Vec<usize>,
    /// Rows from the agent's buffer (after the expert rows).
    pub agent_rows: usize,
}

/// Fills `batch` (cleared first) with a SAC batch of `batch_size` rows: the expert rows of
/// `mix.next_expert_rows` split by [`split_expert_rows`], each drawn uniformly from its task's
/// expert buffer, then agent rows drawn uniformly. Rewards are not stored: the learner
/// computes them for every row with the discriminator.
pub fn sample_sac_batch<R: Rng + ?Sized>(
    agent: &ReplayBuffer,
    experts: &ExpertBuffers,
    main: usize,
    mix: &mut ExpertMix,
    batch_size: usize,
    rng: &mut R,
    batch: &mut Batch,
) -> Result<SacBatchInfo, ReplayError> {
    batch.clear();
    let n_expert = mix.next_expert_rows(batch_size).min(batch_size);
    let expert_rows = split_expert_rows(n_expert, experts.tasks(), main)?;
    for (task, &rows) in expert_rows.iter().enumerate() {
        experts.task(task).buffer().sample_uniform(rows, rng, batch)?;
    }
    let agent_rows = batch_size - n_expert;
    agent.sample_uniform(agent_rows, rng, batch)?;
    Ok(SacBatchInfo { expert_rows, agent_rows })
}

#[cfg(test)]
mod tests;
