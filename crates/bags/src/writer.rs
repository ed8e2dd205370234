//! The bag writer: a rosbag2 directory `DIR/` with `DIR_0.mcap`, `DIR_1.mcap`, … and
//! `metadata.yaml`, laid out exactly as Jazzy's `ros2 bag record` does, and built to survive
//! being killed:
//!
//! - the chunk boundaries are ours (the library's automatic chunking is off), and each full chunk
//!   is handed to the OS at once, so after a SIGKILL every completed chunk is on disk and
//!   [`crate::recover`] can rebuild a valid bag from it;
//! - the `rosbag2` Metadata record is written when a file opens (before any schema, so it never
//!   closes a chunk of only schemas and channels, the Jazzy "no message index" trap) and again
//!   after the last message when it closes;
//! - schemas and channels are written into each file just before their first message there, so
//!   every file is self-contained and its first chunk always holds messages.

use crate::error::{Error, Result, io};
use crate::metadata::{BagMetadata, FileInformation, Nanoseconds, RECORD_KEY, RECORD_NAME, Timestamp, TopicMetadata, TopicWithCount};
use crate::qos::Qos;
use lfgp_msgs::RosMessage;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// Chunk compression.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Compression {
    /// Uncompressed chunks (rosbag2's own default).
    None,
    /// LZ4 frames: faster to read, ~13% larger than zstd on our data.
    Lz4,
    /// Zstandard (default): smallest files at recording speed.
    #[default]
    Zstd,
}

impl Compression {
    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd => Some(mcap::Compression::Zstd),
        }
    }
}

/// How to write a bag. `Default` is zstd, 1 MiB chunks, no splitting, no custom data.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// Compression level; 0 means the library's default (zstd 3).
    pub compression_level: u32,
    /// zstd worker threads: 0 compresses on the writing thread; N > 0 hands compression to N
    /// background threads so the recording thread only copies bytes.
    pub compression_threads: u32,
    /// Uncompressed bytes of records per chunk. A chunk reaches the file when it is full, so this
    /// is also the most a SIGKILL can lose (plus the compressor's buffer).
    pub chunk_size: u64,
    /// Start the next file once the current one has this many bytes on disk.
    pub max_file_bytes: Option<u64>,
    /// Start the next file once a message's log time is this far past the file's first message.
    pub max_file_duration_ns: Option<u64>,
    /// `custom_data` for `metadata.yaml` and the `rosbag2` records (environment, main_task,
    /// protocol, seed, ...).
    pub custom_data: BTreeMap<String, String>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            compression: Compression::Zstd,
            compression_level: 0,
            compression_threads: 1,
            chunk_size: 1 << 20,
            max_file_bytes: None,
            max_file_duration_ns: None,
            custom_data: BTreeMap::new(),
        }
    }
}

impl WriterOptions {
    /// Sets the chunk compression.
    pub fn compression(mut self, c: Compression) -> Self {
        self.compression = c;
        self
    }
    /// Sets the chunk size (uncompressed bytes); at least 1 KiB.
    pub fn chunk_size(mut self, bytes: u64) -> Self {
        self.chunk_size = bytes.max(1024);
        self
    }
    /// Splits into the next file at this many bytes (rosbag2 `--max-bag-size`).
    pub fn split_bytes(mut self, bytes: u64) -> Self {
        self.max_file_bytes = Some(bytes);
        self
    }
    /// Splits into the next file after this much log time (rosbag2 `--max-bag-duration`).
    pub fn split_duration_ns(mut self, ns: u64) -> Self {
        self.max_file_duration_ns = Some(ns);
        self
    }
    /// Adds one `custom_data` entry.
    pub fn custom(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        self.custom_data.insert(key.into(), value.into());
        self
    }
}

/// A topic of the bag: what its channel and `metadata.yaml` entry say.
#[derive(Clone, Debug, PartialEq)]
pub struct Topic {
    /// Topic name.
    pub name: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// The `ros2msg` schema text.
    pub schema: String,
    /// `RIHS01_…`, or "" when unknown.
    pub type_hash: String,
    /// Offered QoS.
    pub qos: Qos,
}

impl Topic {
    /// The topic for a generated type, with its schema and hash from `lfgp_msgs`.
    pub fn of<T: RosMessage>(name: &str, qos: Qos) -> Self {
        Topic { name: name.to_string(), type_name: T::TYPE_NAME.to_string(), schema: T::ros2msg_schema(), type_hash: T::type_hash(), qos }
    }
}

/// An MCAP output file that counts its bytes (for size splits) and flushes to the OS on demand.
struct FileSink {
    inner: BufWriter<File>,
    pos: u64,
    len: u64,
    /// `len`, readable while the mcap writer owns the sink.
    shared_len: Arc<AtomicU64>,
}

impl Write for FileSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        if self.pos > self.len {
            self.len = self.pos;
            self.shared_len.store(self.len, Ordering::Relaxed);
        }
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for FileSink {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }
    fn stream_position(&mut self) -> std::io::Result<u64> {
        Ok(self.pos)
    }
}

/// Record overhead of one message inside a chunk: opcode, length, channel, sequence, 2 times.
const MESSAGE_RECORD_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

struct OpenFile {
    path: PathBuf,
    relative: String,
    mcap: mcap::Writer<FileSink>,
    len: Arc<AtomicU64>,
    /// Channel id in this file per topic index, once its first message is written here.
    channels: Vec<Option<u16>>,
    chunk_bytes: u64,
    first_log: u64,
    last_log: u64,
    messages: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Open,
    Finished,
    Failed,
}

/// Writes a rosbag2 bag directory. See the module docs for the layout and crash behaviour.
///
/// ```no_run
/// use lfgp_bags::{BagWriter, WriterOptions, Qos};
/// use lfgp_msgs::msg::Observation;
/// let mut bag = BagWriter::create("demo", WriterOptions::default().custom("main_task", "stack"))?;
/// bag.add_topic::<Observation>("/lfgp/observation", Qos::reliable(100))?;
/// bag.write("/lfgp/observation", &Observation::default(), 1_000, 900)?;
/// bag.finish()?;
/// # Ok::<(), lfgp_bags::Error>(())
/// ```
pub struct BagWriter {
    dir: PathBuf,
    name: String,
    options: WriterOptions,
    topics: Vec<Topic>,
    topic_index: HashMap<String, usize>,
    topic_counts: Vec<u64>,
    file: Option<OpenFile>,
    closed: Vec<FileInformation>,
    state: State,
    written: u64,
    flushed: u64,
    scratch: Vec<u8>,
    finished: Option<BagMetadata>,
}

impl BagWriter {
    /// Creates the bag directory `dir` (its parent is created if needed). Fails with
    /// [`Error::AlreadyExists`] if `dir` exists: a recording never replaces another.
    pub fn create(dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        let name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty() && *n != "." && *n != "..")
            .ok_or_else(|| Error::NotABag {
                path: dir.clone(),
                reason: "a bag directory needs a UTF-8 name as its last path component".into(),
            })?
            .to_string();
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io("create directory", parent))?;
        }
        match std::fs::create_dir(&dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Err(Error::AlreadyExists { path: dir }),
            Err(e) => return Err(io("create directory", &dir)(e)),
        }
        Ok(BagWriter {
            dir,
            name,
            options,
            topics: Vec::new(),
            topic_index: HashMap::new(),
            topic_counts: Vec::new(),
            file: None,
            closed: Vec::new(),
            state: State::Open,
            written: 0,
            flushed: 0,
            scratch: Vec::with_capacity(512),
            finished: None,
        })
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Messages accepted so far.
    pub fn written_messages(&self) -> u64 {
        self.written
    }

    /// Messages in chunks already handed to the OS: what survives a SIGKILL of this process.
    pub fn flushed_messages(&self) -> u64 {
        self.flushed
    }

    /// The MCAP file being written, if one is open.
    pub fn current_file(&self) -> Option<&Path> {
        self.file.as_ref().map(|f| f.path.as_path())
    }

    /// Adds a topic of a generated type. Adding the same topic again with the same type is a
    /// no-op (the first QoS stays); with another type it is an error.
    pub fn add_topic<T: RosMessage>(&mut self, topic: &str, qos: Qos) -> Result<()> {
        if let Some(&i) = self.topic_index.get(topic) {
            return self.same_type(i, T::TYPE_NAME);
        }
        self.add_topic_raw(Topic::of::<T>(topic, qos))
    }

    /// Adds a topic described by hand (type name, `ros2msg` schema, hash, QoS), for types that
    /// are not compiled into `lfgp_msgs`.
    pub fn add_topic_raw(&mut self, topic: Topic) -> Result<()> {
        if let Some(&i) = self.topic_index.get(&topic.name) {
            return self.same_type(i, &topic.type_name);
        }
        self.topic_index.insert(topic.name.clone(), self.topics.len());
        self.topics.push(topic);
        self.topic_counts.push(0);
        if let Some(f) = self.file.as_mut() {
            f.channels.push(None);
        }
        Ok(())
    }

    fn same_type(&self, i: usize, requested: &str) -> Result<()> {
        let existing = &self.topics[i];
        if existing.type_name == requested {
            Ok(())
        } else {
            Err(Error::TopicType { topic: existing.name.clone(), existing: existing.type_name.clone(), requested: requested.to_string() })
        }
    }

    /// Encodes `msg` as CDR and writes it. A topic not added yet is added with the QoS the
    /// interface contract gives it ([`Qos::for_lfgp_topic`]).
    /// `log_time_ns` is the receive time (playback paces by it), `publish_time_ns` the source time.
    pub fn write<T: RosMessage>(&mut self, topic: &str, msg: &T, log_time_ns: u64, publish_time_ns: u64) -> Result<()> {
        let index = match self.topic_index.get(topic) {
            Some(&i) => {
                self.same_type(i, T::TYPE_NAME)?;
                i
            }
            None => {
                self.add_topic::<T>(topic, Qos::for_lfgp_topic(topic))?;
                self.topics.len() - 1
            }
        };
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        let encoded = lfgp_msgs::cdr::write(msg, &mut scratch).map_err(|source| Error::Encode {
            topic: topic.to_string(),
            type_name: T::TYPE_NAME.to_string(),
            source: Box::new(source),
        });
        let result = encoded.and_then(|()| self.write_indexed(index, &scratch, log_time_ns, publish_time_ns));
        self.scratch = scratch;
        result
    }

    /// Writes a CDR payload (with its 4-byte encapsulation header) on a topic added before.
    pub fn write_cdr(&mut self, topic: &str, cdr: &[u8], log_time_ns: u64, publish_time_ns: u64) -> Result<()> {
        let index = *self.topic_index.get(topic).ok_or_else(|| Error::UnknownTopic { topic: topic.to_string() })?;
        self.write_indexed(index, cdr, log_time_ns, publish_time_ns)
    }

    fn check_open(&self) -> Result<()> {
        match self.state {
            State::Open => Ok(()),
            State::Finished => Err(Error::WriterClosed { dir: self.dir.clone(), state: "finished" }),
            State::Failed => Err(Error::WriterClosed { dir: self.dir.clone(), state: "failed" }),
        }
    }

    fn write_indexed(&mut self, topic: usize, cdr: &[u8], log_time: u64, publish_time: u64) -> Result<()> {
        self.check_open()?;
        let result = self.write_inner(topic, cdr, log_time, publish_time);
        if result.is_err() {
            self.state = State::Failed;
        }
        result
    }

    fn write_inner(&mut self, topic: usize, cdr: &[u8], log_time: u64, publish_time: u64) -> Result<()> {
        if self.should_split(log_time) {
            self.close_file()?;
        }
        if self.file.is_none() {
            self.open_file()?;
        }
        let Some(file) = self.file.as_mut() else {
            return Err(Error::WriterClosed { dir: self.dir.clone(), state: "failed" });
        };
        let mcap_err = |path: &Path| {
            let file = path.to_path_buf();
            move |source| Error::Mcap { file, source: Box::new(source) }
        };
        let channel = match file.channels[topic] {
            Some(c) => c,
            None => {
                let t = &self.topics[topic];
                let schema = file.mcap.add_schema(&t.type_name, "ros2msg", t.schema.as_bytes()).map_err(mcap_err(&file.path))?;
                let metadata = BTreeMap::from([
                    ("offered_qos_profiles".to_string(), t.qos.offered_qos_profiles()),
                    ("topic_type_hash".to_string(), t.type_hash.clone()),
                ]);
                let c = file.mcap.add_channel(schema, &t.name, "cdr", &metadata).map_err(mcap_err(&file.path))?;
                file.chunk_bytes += (t.schema.len() + t.name.len() + 600) as u64;
                file.channels[topic] = Some(c);
                c
            }
        };
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: 0, log_time, publish_time };
        file.mcap.write_to_known_channel(&header, cdr).map_err(mcap_err(&file.path))?;
        if file.messages == 0 {
            file.first_log = log_time;
            file.last_log = log_time;
        }
        file.first_log = file.first_log.min(log_time);
        file.last_log = file.last_log.max(log_time);
        file.messages += 1;
        file.chunk_bytes += MESSAGE_RECORD_OVERHEAD + cdr.len() as u64;
        self.topic_counts[topic] += 1;
        self.written += 1;
        if file.chunk_bytes >= self.options.chunk_size {
            self.flush()?;
        }
        Ok(())
    }

    fn should_split(&self, log_time: u64) -> bool {
        let Some(file) = self.file.as_ref() else { return false };
        if file.messages == 0 {
            return false;
        }
        let by_size = self.options.max_file_bytes.is_some_and(|max| file.mcap_len() >= max);
        let by_time = self.options.max_file_duration_ns.is_some_and(|max| log_time.saturating_sub(file.first_log) >= max);
        by_size || by_time
    }

    /// Closes the current chunk and hands everything written so far to the OS, so it survives a
    /// crash of this process. Cheap when no chunk is open. Call it at episode ends, or on a
    /// timer, to bound what a SIGKILL can lose.
    pub fn flush(&mut self) -> Result<()> {
        self.check_open()?;
        let Some(file) = self.file.as_mut() else { return Ok(()) };
        if let Err(source) = file.mcap.flush() {
            self.state = State::Failed;
            return Err(Error::Mcap { file: file.path.clone(), source: Box::new(source) });
        }
        file.chunk_bytes = 0;
        self.flushed = self.written;
        Ok(())
    }

    fn open_file(&mut self) -> Result<()> {
        let index = self.closed.len();
        let relative = format!("{}_{index}.mcap", self.name);
        let path = self.dir.join(&relative);
        let raw = std::fs::OpenOptions::new().write(true).create_new(true).open(&path).map_err(io("create", &path))?;
        let len = Arc::new(AtomicU64::new(0));
        let sink = FileSink { inner: BufWriter::with_capacity(256 << 10, raw), pos: 0, len: 0, shared_len: len.clone() };
        let mut opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("lfgp-bags ", env!("CARGO_PKG_VERSION"), " (mcap rust 0.26)"))
            .compression(self.options.compression.to_mcap())
            // Chunks are closed by `flush`, never by the library, so we know when one is on disk.
            .chunk_size(None);
        if self.options.compression != Compression::None {
            opts = opts.compression_level(self.options.compression_level);
        }
        if self.options.compression == Compression::Zstd {
            opts = opts.compression_threads(self.options.compression_threads);
        }
        let mut mcap = opts.create(sink).map_err(|source| Error::Mcap { file: path.clone(), source: Box::new(source) })?;
        // At open, as rosbag2 does, and before any schema: no chunk is open, so none is closed.
        // It names only this file (no topics yet, start = i64::MAX, as rosbag2 writes it) and
        // carries custom_data, so even a file whose writer is killed keeps it for recovery.
        let mut at_open = BagMetadata::empty(self.options.custom_data.clone());
        at_open.relative_file_paths.push(relative.clone());
        write_record(&mut mcap, &at_open).map_err(|source| Error::Mcap { file: path.clone(), source: Box::new(source) })?;
        mcap.flush().map_err(|source| Error::Mcap { file: path.clone(), source: Box::new(source) })?;
        self.file = Some(OpenFile {
            path,
            relative,
            mcap,
            len,
            channels: vec![None; self.topics.len()],
            chunk_bytes: 0,
            first_log: 0,
            last_log: 0,
            messages: 0,
        });
        Ok(())
    }

    fn close_file(&mut self) -> Result<()> {
        let Some(mut file) = self.file.take() else { return Ok(()) };
        let info = FileInformation {
            path: file.relative.clone(),
            starting_time: Timestamp { nanoseconds_since_epoch: if file.messages > 0 { file.first_log as i64 } else { i64::MAX } },
            duration: Nanoseconds { nanoseconds: file.last_log.saturating_sub(file.first_log) as i64 },
            message_count: file.messages,
        };
        self.closed.push(info);
        let at_close = self.metadata_so_far();
        let path = file.path.clone();
        let mcap_err = |source| Error::Mcap { file: path.clone(), source: Box::new(source) };
        // After the messages: this closes the last chunk, which holds messages.
        write_record(&mut file.mcap, &at_close).map_err(mcap_err)?;
        file.mcap.finish().map_err(mcap_err)?;
        let sink = file.mcap.into_inner();
        let raw = sink.inner.into_inner().map_err(|e| io("flush", &path)(e.into_error()))?;
        raw.sync_all().map_err(io("sync", &path))?;
        self.flushed = self.written;
        Ok(())
    }

    fn metadata_so_far(&self) -> BagMetadata {
        let mut meta = BagMetadata::empty(self.options.custom_data.clone());
        meta.topics_with_message_count = self
            .topics
            .iter()
            .zip(&self.topic_counts)
            .map(|(t, &n)| TopicWithCount {
                topic_metadata: TopicMetadata::new(&t.name, &t.type_name, t.qos, &t.type_hash),
                message_count: n,
            })
            .collect();
        meta.relative_file_paths = self.closed.iter().map(|f| f.path.clone()).collect();
        meta.files = self.closed.clone();
        meta.update_totals();
        meta
    }

    /// Closes the last file (summary, footer, fsync) and writes `metadata.yaml`. Returns what was
    /// written. Idempotent: later calls return the same metadata. Call it from your SIGINT /
    /// SIGTERM handler; `Drop` calls it too, ignoring errors.
    pub fn finish(&mut self) -> Result<BagMetadata> {
        if let Some(done) = &self.finished {
            return Ok(done.clone());
        }
        self.check_open()?;
        let result = self.close_file().and_then(|()| {
            let meta = self.metadata_so_far();
            meta.write(&self.dir)?;
            Ok(meta)
        });
        match result {
            Ok(meta) => {
                self.state = State::Finished;
                self.finished = Some(meta.clone());
                Ok(meta)
            }
            Err(e) => {
                self.state = State::Failed;
                Err(e)
            }
        }
    }
}

impl OpenFile {
    /// Bytes in the file so far (compressed chunk data streams out as it is produced).
    fn mcap_len(&self) -> u64 {
        self.len.load(Ordering::Relaxed)
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if self.state == State::Open {
            let _ = self.finish();
        }
    }
}

fn write_record(mcap: &mut mcap::Writer<FileSink>, meta: &BagMetadata) -> mcap::McapResult<()> {
    mcap.write_metadata(&mcap::records::Metadata {
        name: RECORD_NAME.to_string(),
        metadata: BTreeMap::from([(RECORD_KEY.to_string(), meta.to_yaml_record())]),
    })
}
