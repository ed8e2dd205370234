//! Reading bags: a rosbag2 directory (files from `metadata.yaml`, or every `*.mcap` in it when
//! there is none) or a lone `.mcap`. Files are memory-mapped and read through their summary
//! (the mcap crate's indexed reader), so messages come in log-time order within a file without
//! reading the whole file first; across files they are merged by log time too.

use crate::chunk::{self, Chunk};
use crate::error::{Error, Result, io};
use crate::metadata::{BagMetadata, FILE_NAME, RECORD_KEY, RECORD_NAME};
use crate::scan::{Scanner, StopKind};
use lfgp_msgs::RosMessage;
use mcap::Summary;
use std::cmp::Reverse;
use std::collections::{BTreeSet, BinaryHeap, HashMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What a channel declares, shared by all its messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name, `pkg/msg/Type`.
    pub type_name: String,
    /// Schema encoding (`ros2msg` in playable bags).
    pub schema_encoding: String,
    /// Schema text.
    pub schema: String,
    /// Message encoding (`cdr` in playable bags).
    pub message_encoding: String,
    /// The channel's `offered_qos_profiles` metadata ("" if absent).
    pub offered_qos_profiles: String,
    /// The channel's `topic_type_hash` metadata ("" if absent).
    pub type_hash: String,
}

impl ChannelInfo {
    fn from_mcap(c: &mcap::Channel<'_>) -> Self {
        let meta = |k: &str| c.metadata.get(k).cloned().unwrap_or_default();
        let (type_name, schema_encoding, schema) = match &c.schema {
            Some(s) => (s.name.clone(), s.encoding.clone(), String::from_utf8_lossy(&s.data).into_owned()),
            None => (String::new(), String::new(), String::new()),
        };
        ChannelInfo {
            topic: c.topic.clone(),
            type_name,
            schema_encoding,
            schema,
            message_encoding: c.message_encoding.clone(),
            offered_qos_profiles: meta("offered_qos_profiles"),
            type_hash: meta("topic_type_hash"),
        }
    }
}

/// One message, with its bytes copied out of the file.
#[derive(Clone, Debug)]
pub struct BagMessage {
    /// Its channel.
    pub channel: Arc<ChannelInfo>,
    /// Receive time, ns (playback order).
    pub log_time: u64,
    /// Source time, ns.
    pub publish_time: u64,
    /// The CDR payload, encapsulation header included.
    pub data: Vec<u8>,
    /// The MCAP file it came from.
    pub file: Arc<Path>,
    /// Offset of its chunk record in the file, when known.
    pub chunk_offset: Option<u64>,
}

impl BagMessage {
    /// The topic.
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }

    /// The type name.
    pub fn type_name(&self) -> &str {
        &self.channel.type_name
    }

    /// Decodes the payload as `T`, which must be the channel's type.
    pub fn decode<T: RosMessage>(&self) -> Result<T> {
        if lfgp_msgs::registry::normalize(&self.channel.type_name) != T::TYPE_NAME {
            return Err(Error::TopicType {
                topic: self.channel.topic.clone(),
                existing: self.channel.type_name.clone(),
                requested: T::TYPE_NAME.into(),
            });
        }
        lfgp_msgs::cdr::from_bytes::<T>(&self.data).map_err(|source| Error::Decode {
            file: self.file.to_path_buf(),
            chunk_offset: self.chunk_offset,
            topic: self.channel.topic.clone(),
            type_name: self.channel.type_name.clone(),
            log_time: self.log_time,
            source: Box::new(source),
        })
    }
}

/// One memory-mapped MCAP file with its summary.
pub struct McapFile {
    path: Arc<Path>,
    map: memmap2::Mmap,
    summary: Summary,
    channels: HashMap<u16, Arc<ChannelInfo>>,
}

impl McapFile {
    /// Maps a file and reads its summary. A file without a summary (its writer was killed) gives
    /// [`Error::Unfinished`]; damage gives [`Error::Corrupt`] with the offset.
    pub fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(io("open", path))?;
        // SAFETY: the map is read-only; a bag being rewritten under us is outside the contract,
        // as for every mmap-based reader (rosbag2's included).
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io("map", path))?;
        let summary = match Summary::read(&map) {
            Ok(Some(s)) => s,
            Ok(None) => return Err(Error::Unfinished { file: path.to_path_buf(), reason: "its footer points to no summary".into() }),
            Err(e) => return Err(diagnose(path, &map, &e.to_string())),
        };
        let channels = summary.channels.iter().map(|(id, c)| (*id, Arc::new(ChannelInfo::from_mcap(c)))).collect();
        Ok(McapFile { path: Arc::from(path), map, summary, channels })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// The parsed summary.
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// Channels by id.
    pub fn channels(&self) -> &HashMap<u16, Arc<ChannelInfo>> {
        &self.channels
    }

    /// The last `rosbag2` Metadata record (the one rosbag2 uses), if any.
    pub fn rosbag2_record(&self) -> Result<Option<(u64, String)>> {
        let Some(index) = self.summary.metadata_indexes.iter().rfind(|m| m.name == RECORD_NAME) else {
            return Ok(None);
        };
        let record = mcap::read::metadata(&self.map, index).map_err(|e| Error::Corrupt {
            file: self.path.to_path_buf(),
            offset: index.offset,
            what: format!("the rosbag2 Metadata record does not read: {e}"),
        })?;
        Ok(record.metadata.get(RECORD_KEY).map(|t| (index.offset, t.clone())))
    }

    /// Messages in the file, from its Statistics record.
    pub fn message_count(&self) -> u64 {
        self.summary.stats.as_ref().map_or(0, |s| s.message_count)
    }

    /// The chunk indexes in log-time read order: by start time, then position in the file.
    pub(crate) fn chunks_in_time_order(&self) -> Vec<mcap::records::ChunkIndex> {
        let mut chunks = self.summary.chunk_indexes.clone();
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        chunks
    }

    /// Loads (decompresses and CRC-checks) the chunk an index points to.
    pub(crate) fn load_chunk(&self, index: &mcap::records::ChunkIndex) -> Result<Chunk<'_>> {
        let corrupt = |what: String| Error::Corrupt { file: self.path.to_path_buf(), offset: index.chunk_start_offset, what };
        let start = index.chunk_start_offset as usize;
        let end = (index.chunk_start_offset.checked_add(index.chunk_length))
            .and_then(|e| usize::try_from(e).ok())
            .filter(|&e| e <= self.map.len() && index.chunk_length >= 9)
            .ok_or_else(|| corrupt(format!("the chunk index points outside the file ({} bytes)", self.map.len())))?;
        let record = &self.map[start..end];
        if record[0] != mcap::records::op::CHUNK || u64::from_le_bytes(record[1..9].try_into().unwrap_or([0; 8])) != index.chunk_length - 9
        {
            return Err(corrupt("the chunk index does not point to a chunk record of its length".into()));
        }
        Chunk::load(index.chunk_start_offset, &record[9..]).map_err(corrupt)
    }

    /// Reads every message of an unchunked (or index-less) file in file order.
    fn linear_messages(&self, topics: Option<&BTreeSet<String>>) -> Result<VecDeque<BagMessage>> {
        let mut out = Vec::new();
        let stream = mcap::MessageStream::new(&self.map).map_err(|e| diagnose(&self.path, &self.map, &e.to_string()))?;
        for m in stream {
            let m = m.map_err(|e| diagnose(&self.path, &self.map, &e.to_string()))?;
            if topics.is_some_and(|t| !t.contains(&m.channel.topic)) {
                continue;
            }
            let channel = self.channels.get(&m.channel.id).cloned().unwrap_or_else(|| Arc::new(ChannelInfo::from_mcap(&m.channel)));
            out.push(BagMessage {
                channel,
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.into_owned(),
                file: self.path.clone(),
                chunk_offset: None,
            });
        }
        out.sort_by_key(|m| m.log_time);
        Ok(out.into())
    }
}

/// Turns a summary-reading failure into the most useful error: where the file stops being
/// readable and whether it looks like a killed writer.
pub(crate) fn diagnose(path: &Path, bytes: &[u8], library_error: &str) -> Error {
    let stop = Scanner::new(bytes).find_map(|r| r.err());
    match stop {
        Some(stop) if matches!(stop.kind, StopKind::NoFooter | StopKind::UnfinishedChunk) => {
            Error::Unfinished { file: path.to_path_buf(), reason: stop.what }
        }
        Some(stop) => Error::Corrupt { file: path.to_path_buf(), offset: stop.offset, what: stop.what },
        None => Error::Corrupt { file: path.to_path_buf(), offset: 0, what: format!("the summary does not read: {library_error}") },
    }
}

/// A bag opened for reading.
pub struct BagReader {
    path: PathBuf,
    metadata: Option<BagMetadata>,
    files: Vec<McapFile>,
}

/// The MCAP files of a bag directory in play order: `metadata.yaml`'s list if there is one,
/// else every `*.mcap` sorted by the rosbag2 `_N` suffix.
pub(crate) fn bag_files(dir: &Path) -> Result<(Option<BagMetadata>, Vec<PathBuf>)> {
    if dir.join(FILE_NAME).is_file() {
        let meta = BagMetadata::read(dir)?;
        let mut files = Vec::new();
        for rel in &meta.relative_file_paths {
            let p = dir.join(rel);
            if !p.is_file() {
                return Err(Error::Metadata {
                    file: dir.join(FILE_NAME),
                    what: format!("relative_file_paths lists {rel}, which does not exist"),
                });
            }
            files.push(p);
        }
        return Ok((Some(meta), files));
    }
    Ok((None, mcap_files_in(dir)?))
}

/// Every `*.mcap` in `dir`, sorted by the number after the last `_` (rosbag2 naming), then name.
pub(crate) fn mcap_files_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io("list", dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort_by_key(|p| {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        let n = stem.rsplit('_').next().and_then(|n| n.parse::<u64>().ok()).unwrap_or(u64::MAX);
        (n, stem)
    });
    Ok(files)
}

impl BagReader {
    /// Opens a bag directory or a lone `.mcap` file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let (metadata, file_paths) = if path.is_dir() {
            let (meta, files) = bag_files(&path)?;
            if files.is_empty() && meta.is_none() {
                return Err(Error::NotABag { path, reason: "the directory has neither metadata.yaml nor .mcap files".into() });
            }
            (meta, files)
        } else if path.is_file() {
            (None, vec![path.clone()])
        } else {
            return Err(Error::NotABag { path, reason: "no such file or directory".into() });
        };
        let files = file_paths.iter().map(|p| McapFile::open(p)).collect::<Result<Vec<_>>>()?;
        Ok(BagReader { path, metadata, files })
    }

    /// The path it was opened with.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `metadata.yaml`, when the bag has one.
    pub fn metadata(&self) -> Option<&BagMetadata> {
        self.metadata.as_ref()
    }

    /// The MCAP files, in play order.
    pub fn files(&self) -> &[McapFile] {
        &self.files
    }

    /// `custom_data`: from `metadata.yaml`, else from the first file's `rosbag2` record.
    pub fn custom_data(&self) -> std::collections::BTreeMap<String, String> {
        if let Some(m) = &self.metadata {
            return m.custom_data.clone().unwrap_or_default();
        }
        for f in &self.files {
            if let Ok(Some((_, text))) = f.rosbag2_record()
                && let Ok(meta) = BagMetadata::from_yaml_record(&text, f.path())
            {
                return meta.custom_data.unwrap_or_default();
            }
        }
        Default::default()
    }

    /// Every message, in log-time order.
    pub fn messages(&self) -> Result<Messages<'_>> {
        self.messages_filtered(None)
    }

    /// The messages on the given topics, in log-time order.
    pub fn messages_on(&self, topics: &[&str]) -> Result<Messages<'_>> {
        let set: BTreeSet<String> = topics.iter().map(|t| t.to_string()).collect();
        self.messages_filtered(Some(&set))
    }

    fn messages_filtered(&self, topics: Option<&BTreeSet<String>>) -> Result<Messages<'_>> {
        let mut cursors = Vec::with_capacity(self.files.len());
        for f in &self.files {
            let chunked = !f.summary.chunk_indexes.is_empty();
            let channels: Option<HashSet<u16>> =
                topics.map(|t| f.channels.iter().filter(|(_, c)| t.contains(&c.topic)).map(|(id, _)| *id).collect());
            let cursor = if chunked || f.message_count() == 0 {
                Cursor::Chunks(FileMerge {
                    file: f,
                    chunks: f.chunks_in_time_order(),
                    next: 0,
                    loaded: HashMap::new(),
                    heap: BinaryHeap::new(),
                    channels,
                })
            } else {
                Cursor::Linear(f.linear_messages(topics)?)
            };
            cursors.push(cursor);
        }
        let heads = vec![None; cursors.len()];
        Ok(Messages { cursors, heads, primed: false, done: false, pending_error: None })
    }

    /// Channels of every file, deduplicated by topic (first file wins), sorted by topic.
    pub fn channels(&self) -> Vec<Arc<ChannelInfo>> {
        let mut by_topic: std::collections::BTreeMap<String, Arc<ChannelInfo>> = Default::default();
        for f in &self.files {
            let mut ids: Vec<_> = f.channels.keys().copied().collect();
            ids.sort_unstable();
            for id in ids {
                let c = &f.channels[&id];
                by_topic.entry(c.topic.clone()).or_insert_with(|| c.clone());
            }
        }
        by_topic.into_values().collect()
    }
}

enum Cursor<'a> {
    Chunks(FileMerge<'a>),
    Linear(VecDeque<BagMessage>),
}

impl Cursor<'_> {
    fn next(&mut self) -> Option<Result<BagMessage>> {
        match self {
            Cursor::Linear(q) => q.pop_front().map(Ok),
            Cursor::Chunks(m) => m.next(),
        }
    }
}

/// A chunk being read: its messages (filtered) by position, and how many are still pending.
struct Loaded<'a> {
    chunk: Chunk<'a>,
    messages: Vec<(mcap::records::MessageHeader, usize, usize)>,
    pending: usize,
}

/// Log-time order within one file: chunks are loaded by start time, and a chunk is loaded as
/// soon as it may hold a message as early as the earliest pending one, so overlapping chunks
/// merge correctly; ties keep file order. Disjoint chunks (the usual case) are held one at a time.
struct FileMerge<'a> {
    file: &'a McapFile,
    chunks: Vec<mcap::records::ChunkIndex>,
    next: usize,
    loaded: HashMap<usize, Loaded<'a>>,
    /// (log time, chunk sequence number, message number).
    heap: BinaryHeap<Reverse<(u64, usize, usize)>>,
    channels: Option<HashSet<u16>>,
}

impl FileMerge<'_> {
    fn load(&mut self, seq: usize) -> Result<()> {
        let index = &self.chunks[seq];
        let chunk = self.file.load_chunk(index)?;
        let mut messages = Vec::new();
        for r in chunk.records() {
            let r = r.map_err(|what| Error::Corrupt { file: self.file.path.to_path_buf(), offset: chunk.offset, what })?;
            if !chunk::is_message(&r) {
                continue;
            }
            let (header, payload) =
                chunk::message(r.body).map_err(|what| Error::Corrupt { file: self.file.path.to_path_buf(), offset: chunk.offset, what })?;
            if self.channels.as_ref().is_some_and(|c| !c.contains(&header.channel_id)) {
                continue;
            }
            let start = r.offset + 9 + 22;
            messages.push((header, start, start + payload.len()));
        }
        for (i, (h, _, _)) in messages.iter().enumerate() {
            self.heap.push(Reverse((h.log_time, seq, i)));
        }
        let pending = messages.len();
        if pending > 0 {
            self.loaded.insert(seq, Loaded { chunk, messages, pending });
        }
        Ok(())
    }

    fn next(&mut self) -> Option<Result<BagMessage>> {
        loop {
            let earliest = self.heap.peek().map(|Reverse((t, _, _))| *t);
            if self.next < self.chunks.len() && earliest.is_none_or(|t| self.chunks[self.next].message_start_time <= t) {
                let seq = self.next;
                self.next += 1;
                if let Err(e) = self.load(seq) {
                    self.next = self.chunks.len();
                    self.heap.clear();
                    return Some(Err(e));
                }
                continue;
            }
            let Reverse((_, seq, i)) = self.heap.pop()?;
            let loaded = self.loaded.get_mut(&seq)?;
            let (header, start, end) = loaded.messages[i];
            let offset = loaded.chunk.offset;
            let data = loaded.chunk.data[start..end].to_vec();
            loaded.pending -= 1;
            if loaded.pending == 0 {
                self.loaded.remove(&seq);
            }
            let Some(channel) = self.file.channels.get(&header.channel_id).cloned() else {
                return Some(Err(Error::Corrupt {
                    file: self.file.path.to_path_buf(),
                    offset,
                    what: format!("a message refers to channel {}, which the summary does not define", header.channel_id),
                }));
            };
            return Some(Ok(BagMessage {
                channel,
                log_time: header.log_time,
                publish_time: header.publish_time,
                data,
                file: self.file.path.clone(),
                chunk_offset: Some(offset),
            }));
        }
    }
}

/// Messages of a bag in log-time order (a k-way merge over its files; ties go to the earlier
/// file). After an error the iterator ends.
pub struct Messages<'a> {
    cursors: Vec<Cursor<'a>>,
    heads: Vec<Option<BagMessage>>,
    primed: bool,
    done: bool,
    pending_error: Option<Error>,
}

impl Iterator for Messages<'_> {
    type Item = Result<BagMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if let Some(e) = self.pending_error.take() {
            self.done = true;
            return Some(Err(e));
        }
        if !self.primed {
            self.primed = true;
            for i in 0..self.cursors.len() {
                match self.cursors[i].next() {
                    Some(Ok(m)) => self.heads[i] = Some(m),
                    Some(Err(e)) => {
                        self.done = true;
                        return Some(Err(e));
                    }
                    None => {}
                }
            }
        }
        let (best, _) =
            self.heads.iter().enumerate().filter_map(|(i, h)| h.as_ref().map(|m| (i, m.log_time))).min_by_key(|&(i, t)| (t, i))?;
        let out = self.heads[best].take();
        match self.cursors[best].next() {
            Some(Ok(m)) => self.heads[best] = Some(m),
            // Yield what we have first; the error comes next.
            Some(Err(e)) => self.pending_error = Some(e),
            None => {}
        }
        out.map(Ok)
    }
}
