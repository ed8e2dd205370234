//! `bag check`: does ROS 2 Jazzy accept this bag, and does every message decode? The rules are
//! the ones its source enforces (bag-format.md): header profile `ros2`; schemas `ros2msg`;
//! channels `cdr` with complete QoS YAML; a Statistics record; the first chunk indexed with
//! message indexes (libmcap 1.3.0 refuses time-ordered reads otherwise); CRCs; and a v9
//! `metadata.yaml` with every field, consistent with the files. The first problem is returned
//! as an error naming the file and byte offset.

use crate::chunk::Chunk;
use crate::error::{Error, Result};
use crate::metadata::{self, BagMetadata, FILE_NAME, RECORD_KEY, RECORD_NAME, REQUIRED_FIELDS, REQUIRED_TOPIC_FIELDS, missing_keys};
use crate::qos::Qos;
use crate::reader::{McapFile, mcap_files_in};
use crate::recover::metadata_from_files;
use crate::scan::{RawRecord, Scanner, StopKind, opcode_name};
use crate::types;
use mcap::records::{Record, op};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// One file that passed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileCheck {
    /// The file.
    pub path: PathBuf,
    /// Its size.
    pub bytes: u64,
    /// Chunks in it.
    pub chunks: u64,
    /// Messages in it.
    pub messages: u64,
}

/// What a passing check saw.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CheckReport {
    /// The path checked.
    pub path: PathBuf,
    /// The files, in play order.
    pub files: Vec<FileCheck>,
    /// Messages in all files.
    pub messages: u64,
    /// Messages decoded with their compiled-in type.
    pub decoded: u64,
    /// Types without a compiled-in definition, with their message counts (their bytes were not
    /// decoded; a player without those types skips the topic).
    pub undecoded_types: BTreeMap<String, u64>,
}

/// Checks a bag directory or a lone `.mcap` file.
pub fn check(path: impl AsRef<Path>) -> Result<CheckReport> {
    let path = path.as_ref();
    let mut report = CheckReport { path: path.to_path_buf(), ..Default::default() };
    if path.is_file() {
        check_file(path, &mut report)?;
        return Ok(report);
    }
    if !path.is_dir() {
        return Err(Error::NotABag { path: path.to_path_buf(), reason: "no such file or directory".into() });
    }
    let meta_path = path.join(FILE_NAME);
    if !meta_path.is_file() {
        return Err(rule(
            &meta_path,
            None,
            "the bag directory has no metadata.yaml (ros2 bag play needs it; run recover if the recorder was killed)",
        ));
    }
    let meta = check_metadata_fields(&meta_path)?;
    let listed: Vec<PathBuf> = meta.relative_file_paths.iter().map(|r| path.join(r)).collect();
    for f in &listed {
        if !f.is_file() {
            return Err(rule(&meta_path, None, format!("relative_file_paths lists {}, which does not exist", f.display())));
        }
    }
    for f in mcap_files_in(path)? {
        if !listed.contains(&f) {
            return Err(rule(
                &meta_path,
                None,
                format!("{} is in the bag directory but not in relative_file_paths (it would never be played)", f.display()),
            ));
        }
    }
    for f in &listed {
        check_file(f, &mut report)?;
    }
    check_consistency(&meta_path, &meta, &listed)?;
    Ok(report)
}

fn rule(file: &Path, offset: Option<u64>, what: impl Into<String>) -> Error {
    Error::Rule { file: file.to_path_buf(), offset, rule: what.into() }
}

/// Every field Jazzy's decoder needs, per topic too, and version 9.
fn check_metadata_fields(meta_path: &Path) -> Result<BagMetadata> {
    let text = std::fs::read_to_string(meta_path).map_err(crate::error::io("read", meta_path))?;
    let doc: serde_norway::Value = serde_norway::from_str(&text).map_err(|e| rule(meta_path, None, format!("not YAML: {e}")))?;
    let info = doc.get("rosbag2_bagfile_information").ok_or_else(|| rule(meta_path, None, "no rosbag2_bagfile_information mapping"))?;
    check_fields(meta_path, None, info, "metadata.yaml")?;
    let meta = BagMetadata::from_yaml_file(&text, meta_path)?;
    if meta.storage_identifier != "mcap" {
        return Err(rule(meta_path, None, format!("storage_identifier is '{}', not mcap", meta.storage_identifier)));
    }
    Ok(meta)
}

fn check_fields(file: &Path, offset: Option<u64>, info: &serde_norway::Value, what: &str) -> Result<()> {
    let missing = missing_keys(info, REQUIRED_FIELDS);
    if !missing.is_empty() {
        return Err(rule(file, offset, format!("{what} lacks v9 field(s) {} (yaml-cpp in Jazzy requires them)", missing.join(", "))));
    }
    let version = info.get("version").and_then(|v| v.as_u64()).unwrap_or(0);
    if version != u64::from(metadata::VERSION) {
        return Err(rule(file, offset, format!("{what} has version {version}; Jazzy writes and reads 9")));
    }
    let topics = info.get("topics_with_message_count").and_then(|t| t.as_sequence()).cloned().unwrap_or_default();
    for t in &topics {
        let Some(tm) = t.get("topic_metadata") else {
            return Err(rule(file, offset, format!("{what}: a topics_with_message_count entry has no topic_metadata")));
        };
        let missing = missing_keys(tm, REQUIRED_TOPIC_FIELDS);
        if !missing.is_empty() {
            let name = tm.get("name").and_then(|n| n.as_str()).unwrap_or("?");
            return Err(rule(file, offset, format!("{what}: topic {name} lacks {}", missing.join(", "))));
        }
    }
    let meta: BagMetadata =
        serde_norway::from_value(info.clone()).map_err(|e| rule(file, offset, format!("{what} does not parse: {e}")))?;
    for t in &meta.topics_with_message_count {
        let tm = &t.topic_metadata;
        if tm.serialization_format != "cdr" {
            return Err(rule(
                file,
                offset,
                format!("{what}: topic {} has serialization_format '{}', not cdr", tm.name, tm.serialization_format),
            ));
        }
        tm.qos().map_err(|e| rule(file, offset, format!("{what}: topic {}: {e}", tm.name)))?;
    }
    Ok(())
}

/// `metadata.yaml` against what the files hold.
fn check_consistency(meta_path: &Path, meta: &BagMetadata, files: &[PathBuf]) -> Result<()> {
    let actual = metadata_from_files(files, BTreeMap::new())?;
    let differs = |what: String| Err(rule(meta_path, None, what));
    if meta.message_count != actual.message_count {
        return differs(format!("message_count is {}, the files hold {}", meta.message_count, actual.message_count));
    }
    if actual.message_count > 0 {
        if meta.starting_time != actual.starting_time {
            return differs(format!(
                "starting_time is {}, the first message is at {}",
                meta.starting_time.nanoseconds_since_epoch, actual.starting_time.nanoseconds_since_epoch
            ));
        }
        if meta.duration != actual.duration {
            return differs(format!("duration is {} ns, the files span {} ns", meta.duration.nanoseconds, actual.duration.nanoseconds));
        }
    }
    if meta.files.len() != actual.files.len() {
        return differs(format!("files lists {} entries for {} files", meta.files.len(), actual.files.len()));
    }
    for (m, a) in meta.files.iter().zip(&actual.files) {
        if m.path != a.path
            || m.message_count != a.message_count
            || (a.message_count > 0 && (m.starting_time != a.starting_time || m.duration != a.duration))
        {
            return differs(format!("files entry {m:?} does not match the file ({a:?})"));
        }
    }
    let counts: HashMap<&str, (&str, u64)> = actual
        .topics_with_message_count
        .iter()
        .map(|t| (t.topic_metadata.name.as_str(), (t.topic_metadata.type_name.as_str(), t.message_count)))
        .collect();
    for t in &meta.topics_with_message_count {
        let name = t.topic_metadata.name.as_str();
        match counts.get(name) {
            Some((ty, n)) => {
                if *ty != t.topic_metadata.type_name {
                    return differs(format!("topic {name} has type {} here, {ty} in the files", t.topic_metadata.type_name));
                }
                if *n != t.message_count {
                    return differs(format!("topic {name} has message_count {}, the files hold {n}", t.message_count));
                }
            }
            None if t.message_count > 0 => {
                return differs(format!("topic {name} has {} messages here but no channel in the files", t.message_count));
            }
            None => {}
        }
    }
    for t in &actual.topics_with_message_count {
        if !meta.topics_with_message_count.iter().any(|m| m.topic_metadata.name == t.topic_metadata.name) {
            return differs(format!("topic {} is in the files but not in topics_with_message_count", t.topic_metadata.name));
        }
    }
    Ok(())
}

struct ChannelState {
    topic: String,
    type_name: Option<String>,
    count: u64,
}

#[derive(Default)]
struct FileState {
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, ChannelState>,
    messages: u64,
    chunks: u64,
}

fn check_file(path: &Path, report: &mut CheckReport) -> Result<()> {
    // The summary first: it is what Jazzy reads, and a file without one gets the clearest error.
    let file = McapFile::open(path)?;
    let bytes = file.bytes();
    let corrupt = |offset: u64, what: String| Error::Corrupt { file: path.to_path_buf(), offset, what };
    let mut state = FileState::default();
    let mut header_seen = false;
    // The data-section CRC first: no damaged byte is parsed as a length or a string.
    if let Some(end) = Scanner::new(bytes).filter_map(|r| r.ok()).find(|r| r.opcode == op::DATA_END)
        && let Ok(Record::DataEnd(d)) = mcap::read::parse_record(end.opcode, end.body)
    {
        let crc = crc32fast::hash(&bytes[..end.offset as usize]);
        if d.data_section_crc != 0 && d.data_section_crc != crc {
            return Err(corrupt(end.offset, format!("data section CRC is {crc:08x}, DataEnd says {:08x}", d.data_section_crc)));
        }
    }
    let mut data_end: Option<u64> = None;
    for item in Scanner::new(bytes) {
        let record = match item {
            Ok(r) => r,
            Err(stop) if matches!(stop.kind, StopKind::NoFooter | StopKind::UnfinishedChunk) => {
                return Err(Error::Unfinished { file: path.to_path_buf(), reason: format!("at byte {}: {}", stop.offset, stop.what) });
            }
            Err(stop) => return Err(corrupt(stop.offset, stop.what)),
        };
        if !header_seen {
            header_seen = true;
            check_header(path, &record)?;
            continue;
        }
        if data_end.is_some() {
            if record.opcode == op::FOOTER {
                check_footer(path, bytes, &record)?;
            }
            continue;
        }
        match record.opcode {
            op::CHUNK => {
                let chunk = Chunk::load(record.offset, record.body).map_err(|e| corrupt(record.offset, format!("chunk: {e}")))?;
                state.chunks += 1;
                for (_, r) in chunk.parsed().map_err(|e| corrupt(record.offset, format!("chunk: {e}")))? {
                    check_record(path, record.offset, r.into_owned(), &mut state, report)?;
                }
            }
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => {
                let r = mcap::read::parse_record(record.opcode, record.body)
                    .map_err(|e| corrupt(record.offset, format!("{} record does not parse: {e}", opcode_name(record.opcode))))?;
                check_record(path, record.offset, r.into_owned(), &mut state, report)?;
            }
            op::DATA_END => {
                data_end = Some(record.offset);
            }
            _ => {}
        }
    }
    check_summary(path, &file, &state)?;
    for c in state.channels.values() {
        report.messages += c.count;
    }
    report.files.push(FileCheck { path: path.to_path_buf(), bytes: bytes.len() as u64, chunks: state.chunks, messages: state.messages });
    Ok(())
}

fn check_header(path: &Path, record: &RawRecord<'_>) -> Result<()> {
    if record.opcode != op::HEADER {
        return Err(rule(path, Some(record.offset), format!("the first record is {}, not Header", opcode_name(record.opcode))));
    }
    match mcap::read::parse_record(record.opcode, record.body) {
        Ok(Record::Header(h)) if h.profile == "ros2" => Ok(()),
        Ok(Record::Header(h)) => {
            Err(rule(path, Some(record.offset), format!("header profile is '{}', not ros2 (rosbags and rosbag2 require ros2)", h.profile)))
        }
        _ => Err(Error::Corrupt { file: path.to_path_buf(), offset: record.offset, what: "the Header record does not parse".into() }),
    }
}

fn check_footer(path: &Path, bytes: &[u8], record: &RawRecord<'_>) -> Result<()> {
    let Ok(Record::Footer(f)) = mcap::read::parse_record(record.opcode, record.body) else {
        return Err(Error::Corrupt { file: path.to_path_buf(), offset: record.offset, what: "the Footer does not parse".into() });
    };
    if f.summary_crc != 0 && f.summary_start != 0 {
        let end = record.offset as usize + 1 + 8 + 8 + 8;
        let start = f.summary_start as usize;
        let crc = if start <= end && end <= bytes.len() { crc32fast::hash(&bytes[start..end]) } else { !f.summary_crc };
        if crc != f.summary_crc {
            return Err(Error::Corrupt {
                file: path.to_path_buf(),
                offset: f.summary_start,
                what: format!("summary CRC is {crc:08x}, the footer says {:08x}", f.summary_crc),
            });
        }
    }
    Ok(())
}

fn check_record(path: &Path, offset: u64, record: Record<'static>, state: &mut FileState, report: &mut CheckReport) -> Result<()> {
    match record {
        Record::Schema { header, data } => {
            if header.encoding != "ros2msg" {
                return Err(rule(path, Some(offset), format!("schema {} has encoding '{}', not ros2msg", header.name, header.encoding)));
            }
            let text = String::from_utf8_lossy(&data);
            types::schema_matches(&header.name, &text).map_err(|e| rule(path, Some(offset), format!("schema {}: {e}", header.name)))?;
            state.schemas.insert(header.id, (header.name, header.encoding));
        }
        Record::Channel(c) => {
            if c.message_encoding != "cdr" {
                return Err(rule(
                    path,
                    Some(offset),
                    format!(
                        "channel {} has message encoding '{}', not cdr (rosbag2 plays only one serialization format, cdr)",
                        c.topic, c.message_encoding
                    ),
                ));
            }
            let type_name = match state.schemas.get(&c.schema_id) {
                Some((name, _)) => Some(name.clone()),
                None => {
                    return Err(rule(
                        path,
                        Some(offset),
                        format!("channel {} refers to schema {}, not defined before it", c.topic, c.schema_id),
                    ));
                }
            };
            match c.metadata.get("offered_qos_profiles") {
                Some(q) => {
                    Qos::parse_offered(q).map_err(|e| rule(path, Some(offset), format!("channel {}: {e}", c.topic)))?;
                }
                None => {
                    return Err(rule(
                        path,
                        Some(offset),
                        format!("channel {} has no offered_qos_profiles metadata (replay would lose its QoS)", c.topic),
                    ));
                }
            }
            if let Some(h) = c.metadata.get("topic_type_hash") {
                let ok = h.is_empty() || (h.len() == 7 + 64 && h.starts_with("RIHS01_") && h[7..].bytes().all(|b| b.is_ascii_hexdigit()));
                if !ok {
                    return Err(rule(
                        path,
                        Some(offset),
                        format!("channel {} has topic_type_hash '{h}', not RIHS01_<64 hex> or empty", c.topic),
                    ));
                }
            }
            state.channels.insert(c.id, ChannelState { topic: c.topic, type_name, count: 0 });
        }
        Record::Message { header, data } => {
            let Some(channel) = state.channels.get_mut(&header.channel_id) else {
                return Err(rule(path, Some(offset), format!("a message refers to channel {}, not defined before it", header.channel_id)));
            };
            channel.count += 1;
            state.messages += 1;
            let type_name = channel.type_name.clone().unwrap_or_default();
            match types::decode(&type_name, &data) {
                Some(Ok(())) => report.decoded += 1,
                Some(Err(source)) => {
                    return Err(Error::Decode {
                        file: path.to_path_buf(),
                        chunk_offset: Some(offset),
                        topic: channel.topic.clone(),
                        type_name,
                        log_time: header.log_time,
                        source: Box::new(source),
                    });
                }
                None => *report.undecoded_types.entry(type_name).or_default() += 1,
            }
        }
        Record::Metadata(m) if m.name == RECORD_NAME => {
            let text = m
                .metadata
                .get(RECORD_KEY)
                .ok_or_else(|| rule(path, Some(offset), "the rosbag2 Metadata record has no serialized_metadata"))?;
            let value: serde_norway::Value =
                serde_norway::from_str(text).map_err(|e| rule(path, Some(offset), format!("the rosbag2 record is not YAML: {e}")))?;
            check_fields(path, Some(offset), &value, "the rosbag2 record")?;
        }
        _ => {}
    }
    Ok(())
}

fn check_summary(path: &Path, file: &McapFile, state: &FileState) -> Result<()> {
    let summary = file.summary();
    let Some(stats) = &summary.stats else {
        return Err(rule(path, None, "no Statistics record in the summary (Jazzy's reader needs it)"));
    };
    if stats.message_count != state.messages {
        return Err(rule(path, None, format!("Statistics count {} messages, the file holds {}", stats.message_count, state.messages)));
    }
    if state.chunks > 0 {
        let Some(first) = summary.chunk_indexes.first() else {
            return Err(rule(path, None, "the file has chunks but the summary has no chunk indexes"));
        };
        if first.message_index_length == 0 || first.message_index_offsets.is_empty() {
            return Err(rule(
                path,
                Some(first.chunk_start_offset),
                "the first chunk has no message index (libmcap 1.3.0 in Jazzy then refuses to read in time order: a chunk of only schemas and channels?)",
            ));
        }
        if summary.chunk_indexes.len() as u64 != state.chunks {
            return Err(rule(path, None, format!("{} chunk indexes for {} chunks", summary.chunk_indexes.len(), state.chunks)));
        }
    }
    for (id, c) in &state.channels {
        let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        if n != c.count {
            return Err(rule(path, None, format!("Statistics count {n} messages on {}, the file holds {}", c.topic, c.count)));
        }
    }
    Ok(())
}
