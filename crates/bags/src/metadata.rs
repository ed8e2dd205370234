//! `metadata.yaml` (rosbag2 `BagMetadata`, version 9) and the same mapping as the `rosbag2`
//! Metadata record inside each MCAP file. Jazzy's yaml-cpp decoder requires every field of the
//! version it reads, rosbags requires the file list and counts; so we always write all of them.

use crate::error::{Error, Result, io};
use crate::qos::{Qos, QosProfileYaml};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The metadata version Jazzy writes and reads.
pub const VERSION: u32 = 9;
/// Name of the bag's metadata file.
pub const FILE_NAME: &str = "metadata.yaml";
/// Name of the MCAP Metadata record rosbag2 reads back (`serialized_metadata` key).
pub const RECORD_NAME: &str = "rosbag2";
/// Key of the YAML text inside the `rosbag2` record.
pub const RECORD_KEY: &str = "serialized_metadata";

/// The fields a v9 `metadata.yaml` must have, as yaml-cpp in Jazzy decodes them.
pub const REQUIRED_FIELDS: &[&str] = &[
    "version",
    "storage_identifier",
    "duration",
    "starting_time",
    "message_count",
    "topics_with_message_count",
    "compression_format",
    "compression_mode",
    "relative_file_paths",
    "files",
    "custom_data",
    "ros_distro",
];

/// The fields each `topic_metadata` entry must have in v9.
pub const REQUIRED_TOPIC_FIELDS: &[&str] = &["name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash"];

/// `{nanoseconds: N}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Nanoseconds {
    /// The duration.
    pub nanoseconds: i64,
}

/// `{nanoseconds_since_epoch: N}`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Timestamp {
    /// The time point.
    pub nanoseconds_since_epoch: i64,
}

/// One topic's description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TopicMetadata {
    /// Topic name.
    pub name: String,
    /// `pkg/msg/Type`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Always `cdr` for playable bags.
    pub serialization_format: String,
    /// v9: a sequence of profiles; v≤8: a string (kept as YAML so both read).
    #[serde(default)]
    pub offered_qos_profiles: serde_norway::Value,
    /// `RIHS01_…` or empty.
    #[serde(default)]
    pub type_description_hash: String,
}

impl TopicMetadata {
    /// The offered QoS, whichever form the file uses.
    pub fn qos(&self) -> std::result::Result<Vec<Qos>, String> {
        match &self.offered_qos_profiles {
            serde_norway::Value::Null => Ok(Vec::new()),
            serde_norway::Value::String(s) => Qos::parse_offered(s),
            list => {
                let text = serde_norway::to_string(list).map_err(|e| e.to_string())?;
                Qos::parse_offered(&text)
            }
        }
    }
}

/// A topic with its message count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TopicWithCount {
    /// The topic.
    pub topic_metadata: TopicMetadata,
    /// Messages on it.
    pub message_count: u64,
}

/// One storage file of the bag.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileInformation {
    /// Relative to the bag directory.
    pub path: String,
    /// First message's log time.
    pub starting_time: Timestamp,
    /// Last minus first log time.
    pub duration: Nanoseconds,
    /// Messages in the file.
    pub message_count: u64,
}

/// `rosbag2_bagfile_information` (v9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BagMetadata {
    /// 9.
    pub version: u32,
    /// `mcap`.
    pub storage_identifier: String,
    /// Last minus first log time over the bag.
    pub duration: Nanoseconds,
    /// First log time (i64::MAX while nothing is written, as rosbag2 does).
    pub starting_time: Timestamp,
    /// Messages in the bag.
    pub message_count: u64,
    /// Topics with counts.
    pub topics_with_message_count: Vec<TopicWithCount>,
    /// rosbag2 file/message compression: always "" (our compression is MCAP chunk compression).
    #[serde(default)]
    pub compression_format: String,
    /// "" for the same reason.
    #[serde(default)]
    pub compression_mode: String,
    /// Files, in play order.
    pub relative_file_paths: Vec<String>,
    /// Per-file information.
    #[serde(default)]
    pub files: Vec<FileInformation>,
    /// Free-form strings (environment, main task, protocol, seed, ...).
    #[serde(default)]
    pub custom_data: Option<BTreeMap<String, String>>,
    /// `jazzy`.
    #[serde(default)]
    pub ros_distro: String,
}

#[derive(Serialize, Deserialize)]
struct Document {
    rosbag2_bagfile_information: BagMetadata,
}

impl TopicMetadata {
    /// A v9 topic entry.
    pub fn new(name: &str, type_name: &str, qos: Qos, type_hash: &str) -> Self {
        let profiles = vec![QosProfileYaml::from(qos)];
        TopicMetadata {
            name: name.to_string(),
            type_name: type_name.to_string(),
            serialization_format: "cdr".into(),
            // Serialising plain structs into a Value cannot fail.
            offered_qos_profiles: serde_norway::to_value(profiles).unwrap_or_default(),
            type_description_hash: type_hash.to_string(),
        }
    }
}

impl BagMetadata {
    /// An empty v9 description for an MCAP bag.
    pub fn empty(custom_data: BTreeMap<String, String>) -> Self {
        BagMetadata {
            version: VERSION,
            storage_identifier: "mcap".into(),
            duration: Nanoseconds::default(),
            starting_time: Timestamp { nanoseconds_since_epoch: i64::MAX },
            message_count: 0,
            topics_with_message_count: Vec::new(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: Vec::new(),
            files: Vec::new(),
            // An empty map (`{}`), never null: yaml-cpp decodes custom_data as a map.
            custom_data: Some(custom_data),
            ros_distro: "jazzy".into(),
        }
    }

    /// Sets start, duration and total from the files (start = earliest, end = latest).
    pub fn update_totals(&mut self) {
        let with_messages: Vec<&FileInformation> = self.files.iter().filter(|f| f.message_count > 0).collect();
        self.message_count = self.files.iter().map(|f| f.message_count).sum();
        match (
            with_messages.iter().map(|f| f.starting_time.nanoseconds_since_epoch).min(),
            with_messages.iter().map(|f| f.starting_time.nanoseconds_since_epoch.saturating_add(f.duration.nanoseconds)).max(),
        ) {
            (Some(start), Some(end)) => {
                self.starting_time.nanoseconds_since_epoch = start;
                self.duration.nanoseconds = end.saturating_sub(start);
            }
            _ => {
                self.starting_time.nanoseconds_since_epoch = i64::MAX;
                self.duration.nanoseconds = 0;
            }
        }
    }

    /// The text of `metadata.yaml`.
    pub fn to_yaml_file(&self) -> String {
        // Plain structs of strings and numbers always serialise.
        serde_norway::to_string(&Document { rosbag2_bagfile_information: self.clone() }).unwrap_or_default()
    }

    /// The text of the `rosbag2` record: the same mapping without the top-level key.
    pub fn to_yaml_record(&self) -> String {
        serde_norway::to_string(self).unwrap_or_default()
    }

    /// Parses `metadata.yaml` text.
    pub fn from_yaml_file(text: &str, file: &Path) -> Result<Self> {
        let doc: Document = serde_norway::from_str(text)
            .map_err(|e| Error::Metadata { file: file.to_path_buf(), what: format!("does not parse as rosbag2 metadata: {e}") })?;
        Ok(doc.rosbag2_bagfile_information)
    }

    /// Parses the text of a `rosbag2` record.
    pub fn from_yaml_record(text: &str, file: &Path) -> Result<Self> {
        serde_norway::from_str(text)
            .map_err(|e| Error::Metadata { file: file.to_path_buf(), what: format!("the rosbag2 record does not parse: {e}") })
    }

    /// Reads `DIR/metadata.yaml`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(FILE_NAME);
        let text = std::fs::read_to_string(&path).map_err(io("read", &path))?;
        Self::from_yaml_file(&text, &path)
    }

    /// Writes `DIR/metadata.yaml` atomically (temporary file, fsync, rename), so a crash while
    /// writing leaves either the old file or the new one.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(FILE_NAME);
        let tmp = dir.join(format!(".{FILE_NAME}.tmp"));
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp).map_err(io("create", &tmp))?;
            f.write_all(self.to_yaml_file().as_bytes()).map_err(io("write", &tmp))?;
            f.sync_all().map_err(io("sync", &tmp))?;
        }
        std::fs::rename(&tmp, &path).map_err(io("rename", &path))
    }
}

/// The missing keys of a mapping, for the field checks.
pub(crate) fn missing_keys(map: &serde_norway::Value, keys: &[&str]) -> Vec<String> {
    keys.iter().filter(|k| map.get(**k).is_none()).map(|k| k.to_string()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bag description with every kind of field: two topics (reliable and latched QoS),
    /// two files, custom data.
    fn sample() -> BagMetadata {
        let mut custom = BTreeMap::new();
        custom.insert("lfgp.main_task".to_string(), "stack".to_string());
        custom.insert("lfgp.protocol".to_string(), "reference".to_string());
        let mut m = BagMetadata::empty(custom);
        let topics = [
            (
                "/lfgp/observation",
                "lfgp_msgs/msg/Observation",
                Qos::reliable(100),
                "RIHS01_0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef",
            ),
            ("/lfgp/intention", "lfgp_msgs/msg/Intention", Qos::reliable(1).transient_local(), ""),
        ];
        for (i, (name, ty, qos, hash)) in topics.into_iter().enumerate() {
            m.topics_with_message_count
                .push(TopicWithCount { topic_metadata: TopicMetadata::new(name, ty, qos, hash), message_count: 10 + i as u64 });
        }
        for (i, start) in [1_700_000_000_000_000_000i64, 1_700_000_005_000_000_000].into_iter().enumerate() {
            let path = format!("demo_{i}.mcap");
            m.relative_file_paths.push(path.clone());
            m.files.push(FileInformation {
                path,
                starting_time: Timestamp { nanoseconds_since_epoch: start },
                duration: Nanoseconds { nanoseconds: 4_950_000_000 },
                message_count: 7 + i as u64,
            });
        }
        m.update_totals();
        m
    }

    /// `metadata.yaml` and the `rosbag2` record are byte for byte what the suite has always
    /// written (the files under `tests/data` were written by the YAML library the bags were
    /// first made with), so bags stay identical whatever YAML library reads and writes them.
    #[test]
    fn metadata_text_is_byte_identical_to_the_reference_files() {
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let m = sample();
        for (file, text) in [("metadata.yaml", m.to_yaml_file()), ("rosbag2_record.yaml", m.to_yaml_record())] {
            let path = data.join(file);
            if std::env::var_os("LFGP_WRITE_REFERENCE_FILES").is_some() {
                std::fs::write(&path, &text).unwrap();
            }
            let expected = std::fs::read_to_string(&path).unwrap();
            assert_eq!(text, expected, "{file} differs from {}", path.display());
        }
        assert_eq!(BagMetadata::from_yaml_file(&m.to_yaml_file(), Path::new("m")).unwrap(), m);
        assert_eq!(BagMetadata::from_yaml_record(&m.to_yaml_record(), Path::new("m")).unwrap(), m);
    }
}
