//! Recovery of a bag whose recorder died (SIGKILL, power loss): its last file has no summary or
//! footer and there is no `metadata.yaml`. Every complete chunk that passes its CRC is copied,
//! message by message, into a new valid MCAP file that replaces the damaged one (which is kept
//! beside it as `<name>.mcap.damaged`); the rest is reported as dropped. Finished files are
//! left alone. Then `metadata.yaml` is written from what the files now hold.

use crate::chunk::Chunk;
use crate::error::{Error, Result, io};
use crate::metadata::{BagMetadata, FileInformation, Nanoseconds, RECORD_KEY, RECORD_NAME, Timestamp, TopicMetadata, TopicWithCount};
use crate::reader::{McapFile, mcap_files_in};
use crate::scan::{Scanner, StopKind};
use mcap::records::{Record, op};
use std::collections::{BTreeMap, HashMap};
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};

/// What happened to one file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecoveryAction {
    /// The file was complete and every chunk checked out: left as it was.
    Intact,
    /// Rewritten from its readable chunks.
    Rebuilt,
    /// Nothing in it was readable (e.g. killed before its first chunk was full): moved aside.
    Removed,
}

/// The account of one file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileRecovery {
    /// The file (its name in the bag).
    pub path: PathBuf,
    /// What was done.
    pub action: RecoveryAction,
    /// Chunks kept.
    pub chunks_kept: u64,
    /// Messages kept.
    pub messages_kept: u64,
    /// Bytes of the original that could not be used.
    pub bytes_dropped: u64,
    /// Complete messages seen in the unusable bytes (readable prefix of an unfinished chunk):
    /// a lower bound of what was lost.
    pub messages_dropped: u64,
    /// Why bytes were dropped, with offsets.
    pub problems: Vec<String>,
    /// Where the original was moved, when it was replaced or removed.
    pub original: Option<PathBuf>,
}

/// The result of [`recover`].
#[derive(Clone, Debug, PartialEq)]
pub struct RecoveryReport {
    /// The bag directory.
    pub dir: PathBuf,
    /// One entry per `.mcap` file found.
    pub files: Vec<FileRecovery>,
    /// The `metadata.yaml` written.
    pub metadata: BagMetadata,
}

impl RecoveryReport {
    /// Messages in the recovered bag.
    pub fn messages_kept(&self) -> u64 {
        self.files.iter().map(|f| f.messages_kept).sum()
    }
    /// Lower bound of messages lost.
    pub fn messages_dropped(&self) -> u64 {
        self.files.iter().map(|f| f.messages_dropped).sum()
    }
    /// Bytes that could not be used.
    pub fn bytes_dropped(&self) -> u64 {
        self.files.iter().map(|f| f.bytes_dropped).sum()
    }
}

/// Recovers the bag directory `dir` in place. See the module docs.
pub fn recover(dir: impl AsRef<Path>) -> Result<RecoveryReport> {
    let dir = dir.as_ref().to_path_buf();
    if !dir.is_dir() {
        return Err(Error::NotABag { path: dir, reason: "recover works on a bag directory".into() });
    }
    let existing = BagMetadata::read(&dir).ok();
    let paths = mcap_files_in(&dir)?;
    if paths.is_empty() {
        return Err(Error::NothingToRecover { dir, reason: "no .mcap files in the directory".into() });
    }
    let mut reports = Vec::new();
    let mut custom_data = existing.as_ref().and_then(|m| m.custom_data.clone());
    for path in &paths {
        let (report, record) = match recover_file(path) {
            Ok(r) => r,
            Err(e) => {
                discard(&reports);
                return Err(e);
            }
        };
        if custom_data.is_none() {
            custom_data = record.and_then(|text| BagMetadata::from_yaml_record(&text, path).ok()).and_then(|m| m.custom_data);
        }
        reports.push(report);
    }
    if reports.iter().all(|r| r.action == RecoveryAction::Removed) {
        discard(&reports);
        let why: Vec<String> = reports.iter().flat_map(|r| r.problems.clone()).collect();
        return Err(Error::NothingToRecover { dir, reason: format!("no complete chunk in any file ({})", why.join("; ")) });
    }
    // Only now touch the originals: a failed recovery leaves the directory as it was.
    let mut kept = Vec::new();
    for r in &mut reports {
        if r.action == RecoveryAction::Intact {
            kept.push(r.path.clone());
            continue;
        }
        let damaged = r.path.with_extension("mcap.damaged");
        std::fs::rename(&r.path, &damaged).map_err(io("rename", &r.path))?;
        r.original = Some(damaged);
        if r.action == RecoveryAction::Rebuilt {
            let tmp = recovering_path(&r.path);
            std::fs::rename(&tmp, &r.path).map_err(io("rename", &tmp))?;
            kept.push(r.path.clone());
        }
    }
    let metadata = metadata_from_files(&kept, custom_data.unwrap_or_default())?;
    metadata.write(&dir)?;
    Ok(RecoveryReport { dir, files: reports, metadata })
}

/// Builds `metadata.yaml` content from finished MCAP files (their summaries and channels).
pub(crate) fn metadata_from_files(paths: &[PathBuf], custom_data: BTreeMap<String, String>) -> Result<BagMetadata> {
    let mut meta = BagMetadata::empty(custom_data);
    let mut topics: BTreeMap<String, TopicWithCount> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for path in paths {
        let file = McapFile::open(path)?;
        let stats = file.summary().stats.clone().unwrap_or_default();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let mut ids: Vec<u16> = file.channels().keys().copied().collect();
        ids.sort_unstable();
        for id in ids {
            let c = &file.channels()[&id];
            let n = stats.channel_message_counts.get(&id).copied().unwrap_or(0);
            let entry = topics.entry(c.topic.clone()).or_insert_with(|| {
                order.push(c.topic.clone());
                let mut t = TopicMetadata::new(&c.topic, &c.type_name, Default::default(), &c.type_hash);
                t.serialization_format = c.message_encoding.clone();
                // The channel's QoS text is YAML already: keep it exactly, as a list.
                t.offered_qos_profiles = serde_norway::from_str(&c.offered_qos_profiles).unwrap_or(serde_norway::Value::Null);
                TopicWithCount { topic_metadata: t, message_count: 0 }
            });
            entry.message_count += n;
        }
        let start = stats.message_start_time;
        meta.relative_file_paths.push(name.clone());
        meta.files.push(FileInformation {
            path: name,
            starting_time: Timestamp { nanoseconds_since_epoch: if stats.message_count > 0 { start as i64 } else { i64::MAX } },
            duration: Nanoseconds { nanoseconds: stats.message_end_time.saturating_sub(start) as i64 },
            message_count: stats.message_count,
        });
    }
    meta.topics_with_message_count = order.into_iter().filter_map(|t| topics.remove(&t)).collect();
    meta.update_totals();
    Ok(meta)
}

/// Whether a file with a summary also has every chunk intact.
fn chunks_intact(file: &McapFile) -> std::result::Result<(), String> {
    for index in &file.summary().chunk_indexes {
        let chunk = file.load_chunk(index).map_err(|e| e.to_string())?;
        chunk.parsed().map_err(|e| format!("chunk at byte {}: {e}", index.chunk_start_offset))?;
    }
    Ok(())
}

/// Recovers one file; also returns the text of its last `rosbag2` record, if any was readable.
fn recover_file(path: &Path) -> Result<(FileRecovery, Option<String>)> {
    let mut report = FileRecovery {
        path: path.to_path_buf(),
        action: RecoveryAction::Intact,
        chunks_kept: 0,
        messages_kept: 0,
        bytes_dropped: 0,
        messages_dropped: 0,
        problems: Vec::new(),
        original: None,
    };
    if let Ok(file) = McapFile::open(path)
        && chunks_intact(&file).is_ok()
    {
        report.chunks_kept = file.summary().chunk_indexes.len() as u64;
        report.messages_kept = file.message_count();
        let record = file.rosbag2_record().ok().flatten().map(|(_, t)| t);
        return Ok((report, record));
    }
    let bytes = std::fs::read(path).map_err(io("read", path))?;
    let tmp = recovering_path(path);
    let record = match salvage(path, &bytes, &tmp, &mut report) {
        Ok(record) => record,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    report.action = if report.messages_kept == 0 { RecoveryAction::Removed } else { RecoveryAction::Rebuilt };
    Ok((report, record))
}

/// Where a file's rebuilt copy is written before it replaces the original.
fn recovering_path(path: &Path) -> PathBuf {
    path.with_extension("mcap.recovering")
}

/// Removes the rebuilt copies of an abandoned recovery.
fn discard(reports: &[FileRecovery]) {
    for r in reports {
        let _ = std::fs::remove_file(recovering_path(&r.path));
    }
}

/// Copies the readable chunks of `bytes` into a new MCAP file at `out`.
fn salvage(path: &Path, bytes: &[u8], out: &Path, report: &mut FileRecovery) -> Result<Option<String>> {
    let corrupt = |offset: u64, what: String| Error::Corrupt { file: path.to_path_buf(), offset, what };
    let mut writer: Option<mcap::Writer<BufWriter<std::fs::File>>> = None;
    let mut schemas: HashMap<u16, (String, String, Vec<u8>)> = HashMap::new();
    let mut channels: HashMap<u16, mcap::records::Channel> = HashMap::new();
    let mut mapped: HashMap<u16, u16> = HashMap::new();
    let mut rosbag2: Option<String> = None;
    let mut compression: Option<mcap::Compression> = None;
    let mut first = true;
    let mcap_err = |source| Error::Mcap { file: out.to_path_buf(), source: Box::new(source) };

    let mut emit = |writer: &mut Option<mcap::Writer<BufWriter<std::fs::File>>>,
                    records: Vec<Record<'static>>,
                    schemas: &mut HashMap<u16, (String, String, Vec<u8>)>,
                    channels: &mut HashMap<u16, mcap::records::Channel>,
                    compression: Option<mcap::Compression>,
                    offset: u64|
     -> Result<u64> {
        let mut messages = 0;
        for r in records {
            match r {
                Record::Schema { header, data } => {
                    schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
                }
                Record::Channel(c) => {
                    channels.insert(c.id, c);
                }
                Record::Message { header, data } => {
                    if writer.is_none() {
                        let f = std::fs::File::create(out).map_err(io("create", out))?;
                        let w = mcap::WriteOptions::new()
                            .profile("ros2")
                            .library(concat!("lfgp-bags ", env!("CARGO_PKG_VERSION"), " recover"))
                            .compression(compression)
                            .create(BufWriter::new(f))
                            .map_err(mcap_err)?;
                        *writer = Some(w);
                    }
                    let Some(w) = writer.as_mut() else { continue };
                    let id = match mapped.get(&header.channel_id) {
                        Some(&id) => id,
                        None => {
                            let Some(c) = channels.get(&header.channel_id) else {
                                return Err(corrupt(
                                    offset,
                                    format!("a message refers to channel {}, which is not defined before it", header.channel_id),
                                ));
                            };
                            let schema_id = match schemas.get(&c.schema_id) {
                                Some((name, encoding, data)) => w.add_schema(name, encoding, data).map_err(mcap_err)?,
                                None if c.schema_id == 0 => 0,
                                None => {
                                    return Err(corrupt(
                                        offset,
                                        format!("channel {} refers to schema {}, which is not defined before it", c.id, c.schema_id),
                                    ));
                                }
                            };
                            let id = w.add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata).map_err(mcap_err)?;
                            mapped.insert(header.channel_id, id);
                            id
                        }
                    };
                    let h = mcap::records::MessageHeader { channel_id: id, ..header };
                    w.write_to_known_channel(&h, &data).map_err(mcap_err)?;
                    messages += 1;
                }
                _ => {}
            }
        }
        Ok(messages)
    };

    for item in Scanner::new(bytes) {
        let record = match item {
            Ok(r) => r,
            Err(stop) => {
                if stop.kind == StopKind::BadMagic {
                    return Err(corrupt(0, stop.what));
                }
                report.bytes_dropped += bytes.len() as u64 - stop.offset;
                if stop.kind == StopKind::UnfinishedChunk {
                    report.messages_dropped += count_messages_in_unfinished_chunk(&bytes[stop.offset as usize..]);
                }
                if stop.kind != StopKind::NoFooter {
                    report.problems.push(format!("byte {}: {}", stop.offset, stop.what));
                }
                break;
            }
        };
        let offset = record.offset;
        match record.opcode {
            op::HEADER if first => {
                first = false;
            }
            op::CHUNK => match Chunk::load(offset, record.body).and_then(|c| {
                let records: Vec<Record<'static>> = c.parsed()?.into_iter().map(|(_, r)| r.into_owned()).collect();
                Ok((c.header, records))
            }) {
                Ok((header, records)) => {
                    if compression.is_none() && writer.is_none() {
                        compression = match header.compression.as_str() {
                            "zstd" => Some(mcap::Compression::Zstd),
                            "lz4" => Some(mcap::Compression::Lz4),
                            _ => None,
                        };
                    }
                    report.messages_kept += emit(&mut writer, records, &mut schemas, &mut channels, compression, offset)?;
                    report.chunks_kept += 1;
                }
                Err(e) => {
                    report.bytes_dropped += record.end() - offset;
                    report.problems.push(format!("chunk at byte {offset} dropped: {e}"));
                }
            },
            op::SCHEMA | op::CHANNEL | op::MESSAGE => match mcap::read::parse_record(record.opcode, record.body) {
                Ok(r) => report.messages_kept += emit(&mut writer, vec![r.into_owned()], &mut schemas, &mut channels, compression, offset)?,
                Err(e) => {
                    report.bytes_dropped += record.end() - offset;
                    report.problems.push(format!("record at byte {offset} dropped: {e}"));
                }
            },
            op::METADATA => {
                if let Ok(Record::Metadata(m)) = mcap::read::parse_record(record.opcode, record.body)
                    && m.name == RECORD_NAME
                {
                    rosbag2 = m.metadata.get(RECORD_KEY).cloned();
                }
            }
            // The data section ends here; whatever summary follows is rebuilt anyway.
            op::DATA_END => break,
            _ => {}
        }
    }
    if let Some(mut w) = writer {
        // The rosbag2 record after the messages, so it never closes a message-less chunk.
        if let Some(text) = &rosbag2 {
            w.write_metadata(&mcap::records::Metadata {
                name: RECORD_NAME.into(),
                metadata: BTreeMap::from([(RECORD_KEY.into(), text.clone())]),
            })
            .map_err(mcap_err)?;
        }
        w.finish().map_err(mcap_err)?;
        let f = w.into_inner().into_inner().map_err(|e| io("flush", out)(e.into_error()))?;
        f.sync_all().map_err(io("sync", out))?;
    }
    Ok(rosbag2)
}

/// Counts the complete message records in the readable prefix of a chunk that was being written
/// when the writer died (its compressed stream stops mid-way). A lower bound of what was lost.
fn count_messages_in_unfinished_chunk(bytes: &[u8]) -> u64 {
    // opcode, length, start, end, uncompressed size, crc, then the compression string.
    let fixed = 1 + 8 + 8 + 8 + 8 + 4;
    let Some(len_bytes) = bytes.get(fixed..fixed + 4) else { return 0 };
    let name_len = u32::from_le_bytes([len_bytes[0], len_bytes[1], len_bytes[2], len_bytes[3]]) as usize;
    let Some(name) = bytes.get(fixed + 4..fixed + 4 + name_len) else { return 0 };
    let data_start = fixed + 4 + name_len + 8;
    let Some(data) = bytes.get(data_start..) else { return 0 };
    let mut inflated = Vec::new();
    // Read as far as the stream goes; the error at the cut is expected.
    let _ = match name {
        b"zstd" => zstd::stream::read::Decoder::new(data).map(|mut d| d.read_to_end(&mut inflated)),
        b"lz4" => lz4::Decoder::new(data).map(|mut d| d.read_to_end(&mut inflated)),
        b"" => {
            inflated.extend_from_slice(data);
            Ok(Ok(data.len()))
        }
        _ => return 0,
    };
    let mut pos = 0usize;
    let mut messages = 0;
    while pos + 9 <= inflated.len() {
        let mut len = [0u8; 8];
        len.copy_from_slice(&inflated[pos + 1..pos + 9]);
        let Some(end) = usize::try_from(u64::from_le_bytes(len)).ok().and_then(|l| (pos + 9).checked_add(l)) else { break };
        if end > inflated.len() {
            break;
        }
        if inflated[pos] == op::MESSAGE {
            messages += 1;
        }
        pos = end;
    }
    messages
}
