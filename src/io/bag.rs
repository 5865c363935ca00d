//! rosbag2 bags with MCAP storage, in and out, the way `ros2 bag record`
//! writes them: a directory with `metadata.yaml` (version 9, storage `mcap`)
//! and one `.mcap` file, profile `ros2`, `ros2msg` schemas, CDR messages
//! (little-endian XCDR1), zstd chunk compression. Reading streams: memory
//! scales with a chunk, not with the bag. A bare `.mcap` file is read too.

use crate::io::messages::{Attitude, Imu, StandReference};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub const IMU_TOPIC: &str = "/imu/data_raw";
pub const REFERENCE_TOPIC: &str = "/turntable/reference";
pub const ATTITUDE_TOPIC: &str = "/attitude";
pub const CORRECTED_TOPIC: &str = "/imu/data_corrected";

/// rosbag2's separator between a schema's definitions: 80 `=`.
const SEPARATOR: &str =
    "================================================================================";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const IMU: &str = "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n";

/// A message type as a bag names and describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BagType {
    /// `pkg/msg/Type`.
    pub name: &'static str,
    /// The top-level definition (`.msg` text).
    pub definition: &'static str,
    /// Its dependencies, as `MSG:` names and their definitions.
    pub dependencies: &'static [(&'static str, &'static str)],
    /// RIHS01 type hash where known (ROS 2's own types); empty otherwise.
    pub hash: &'static str,
}

pub const IMU_TYPE: BagType = BagType {
    name: "sensor_msgs/msg/Imu",
    definition: IMU,
    dependencies: &[
        ("geometry_msgs/Quaternion", QUATERNION),
        ("geometry_msgs/Vector3", VECTOR3),
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ],
    hash: "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
};

pub const ATTITUDE_TYPE: BagType = BagType {
    name: "tiltcal_msgs/msg/Attitude",
    definition: include_str!("../../msg/msg/Attitude.msg"),
    dependencies: &[
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ],
    hash: "",
};

pub const STAND_REFERENCE_TYPE: BagType = BagType {
    name: "tiltcal_msgs/msg/StandReference",
    definition: include_str!("../../msg/msg/StandReference.msg"),
    dependencies: &[
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ],
    hash: "",
};

impl BagType {
    /// The schema text rosbag2 writes: the definition, then each dependency
    /// after a separator line and `MSG: name`.
    pub fn schema(&self) -> String {
        let mut text = self.definition.to_string();
        for (name, definition) in self.dependencies {
            text.push_str(&format!("\n{SEPARATOR}\nMSG: {name}\n{definition}"));
        }
        text
    }
}

/// Fields (type, name) of a definition's first section: comments,
/// constants and defaults dropped, `pkg/msg/T` spelled `pkg/T`.
fn fields(schema: &str) -> Vec<(String, String)> {
    schema
        .lines()
        .take_while(|l| !l.starts_with("==="))
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .filter_map(|l| {
            let mut words = l.split_whitespace();
            let ty = words.next()?.replace("/msg/", "/");
            Some((ty, words.next()?.to_string()))
        })
        .collect()
}

#[derive(Debug, Error)]
pub enum BagError {
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error("{path}: topic {topic}: {reason}")]
    Topic {
        path: String,
        topic: String,
        reason: String,
    },
    #[error("{path}: topic {topic}, message {index}: {reason}")]
    Message {
        path: String,
        topic: String,
        index: u64,
        reason: String,
    },
    #[error("{path}: no topic {topic} (the bag has: {present})")]
    NoTopic {
        path: String,
        topic: String,
        present: String,
    },
}

fn file_error(path: &Path, reason: impl ToString) -> BagError {
    BagError::File {
        path: path.display().to_string(),
        reason: reason.to_string(),
    }
}

/// The largest MCAP record (or chunk, compressed or not) read: 64 MiB
/// (rosbag2 writes chunks of 768 KiB or 4 MiB).
pub const MAX_RECORD_BYTES: usize = 64 << 20;

/// Whether `path` names a bag (a rosbag2 directory or an `.mcap` file)
/// rather than a CSV.
pub fn is_bag(path: &Path) -> bool {
    path.is_dir() || path.extension().is_some_and(|e| e == "mcap")
}

/// The `.mcap` files of a bag, in order.
fn mcap_files(path: &Path) -> Result<Vec<PathBuf>, BagError> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let meta_path = path.join("metadata.yaml");
    let text = crate::io::limits::read_bounded(&meta_path, crate::io::limits::MAX_PLAN_BYTES)
        .map_err(|e| file_error(&meta_path, e))?;
    crate::io::limits::check_yaml(&text, crate::io::limits::MAX_PLAN_BYTES)
        .map_err(|e| file_error(&meta_path, e))?;
    let meta: serde_yaml::Value =
        serde_yaml::from_str(&text).map_err(|e| file_error(&meta_path, e))?;
    let info = &meta["rosbag2_bagfile_information"];
    match info["version"].as_u64() {
        Some(1..=9) => {}
        other => {
            let version = other.map_or("missing".to_string(), |v| v.to_string());
            return Err(file_error(
                &meta_path,
                format!("rosbag2 metadata version {version}: this tiltcal reads versions 1 to 9"),
            ));
        }
    }
    let storage = info["storage_identifier"].as_str().unwrap_or("");
    if storage != "mcap" {
        return Err(file_error(
            &meta_path,
            format!("storage_identifier `{storage}`: only mcap bags are read"),
        ));
    }
    let files: Vec<PathBuf> = info["relative_file_paths"]
        .as_sequence()
        .map(|s| {
            s.iter()
                .filter_map(|f| f.as_str())
                .map(|f| path.join(Path::new(f).file_name().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    if files.is_empty() {
        return Err(file_error(&meta_path, "no relative_file_paths"));
    }
    Ok(files)
}

/// One message as read: its topic, its index on that topic, its times.
pub struct BagMessage<'a> {
    pub topic: &'a str,
    pub index: u64,
    pub log_time: u64,
    pub publish_time: u64,
    /// The channel's schema name, encoding and text, for copying.
    pub schema: Option<(&'a str, &'a str, &'a [u8])>,
    pub message_encoding: &'a str,
    pub data: &'a [u8],
    channel_id: u16,
    /// Channels already checked against a type: checked once, not per message.
    checked: &'a RefCell<HashMap<u16, &'static str>>,
}

impl BagMessage<'_> {
    /// Decodes a CDR message of `expected` type, checking the channel's
    /// type, encodings and fields first.
    pub fn decode<T: DeserializeOwned>(
        &self,
        path: &Path,
        expected: &BagType,
    ) -> Result<T, BagError> {
        let decode = || {
            decode_cdr(self.data).map_err(|reason| BagError::Message {
                path: path.display().to_string(),
                topic: self.topic.to_string(),
                index: self.index,
                reason,
            })
        };
        if self.checked.borrow().get(&self.channel_id) == Some(&expected.name) {
            return decode();
        }
        let topic_error = |reason: String| BagError::Topic {
            path: path.display().to_string(),
            topic: self.topic.to_string(),
            reason,
        };
        let Some((name, encoding, text)) = self.schema else {
            return Err(topic_error("no schema".into()));
        };
        if name != expected.name
            && name.replace("/msg/", "/") != expected.name.replace("/msg/", "/")
        {
            return Err(topic_error(format!(
                "of type {name}, expected {}",
                expected.name
            )));
        }
        if encoding != "ros2msg" || self.message_encoding != "cdr" {
            return Err(topic_error(format!(
                "schema encoding `{encoding}` and message encoding `{}`, expected ros2msg and cdr",
                self.message_encoding
            )));
        }
        let have = fields(&String::from_utf8_lossy(text));
        let want = fields(expected.definition);
        if have != want {
            return Err(topic_error(format!(
                "the schema of {name} does not match ({} fields where {} are expected, or other names and types)",
                have.len(),
                want.len()
            )));
        }
        self.checked
            .borrow_mut()
            .insert(self.channel_id, expected.name);
        decode()
    }
}

/// A CDR payload (its 4-byte encapsulation header first) as `T`.
pub fn decode_cdr<T: DeserializeOwned>(data: &[u8]) -> Result<T, String> {
    let Some((head, body)) = data.split_at_checked(4) else {
        return Err("shorter than its CDR header".into());
    };
    let value = match head[..2] {
        [0, 1] => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        [0, 0] => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        _ => return Err(format!("CDR encapsulation {head:02x?} is not plain CDR")),
    };
    value
        .map(|(v, _)| v)
        .map_err(|e| format!("cannot decode: {e}"))
}

/// `T` as a little-endian plain CDR payload.
pub fn encode_cdr<T: Serialize>(value: &T) -> Vec<u8> {
    let mut out = vec![0, 1, 0, 0];
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, value)
        .expect("our messages serialise");
    out
}

/// Streams every message of the bag, in file order, to `each`.
pub fn read(
    path: &Path,
    mut each: impl FnMut(&BagMessage) -> Result<(), BagError>,
) -> Result<BTreeMap<String, u64>, BagError> {
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for file in mcap_files(path)? {
        let checked = RefCell::new(HashMap::new());
        let opened = std::fs::File::open(&file).map_err(|e| file_error(&file, e))?;
        // A chunk's CRC is checked before its messages are used, so that a
        // damaged chunk is an error, not garbage; a damaged length cannot
        // make it allocate more than MAX_RECORD_BYTES.
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_record_length_limit(MAX_RECORD_BYTES);
        let reader = mcap::io::MessageReader::new_with_options(BufReader::new(opened), options);
        for message in reader {
            let message = message.map_err(|e| {
                file_error(&file, format!("corrupt, truncated or unreadable MCAP: {e}"))
            })?;
            let topic = message.channel.topic.as_str();
            let count = counts.entry(topic.to_string()).or_insert(0);
            let schema = message
                .channel
                .schema
                .as_ref()
                .map(|s| (s.name.as_str(), s.encoding.as_str(), s.data.as_ref()));
            each(&BagMessage {
                topic,
                index: *count,
                log_time: message.log_time,
                publish_time: message.publish_time,
                schema,
                message_encoding: &message.channel.message_encoding,
                data: &message.data,
                channel_id: message.channel.id,
                checked: &checked,
            })?;
            *count += 1;
        }
    }
    Ok(counts)
}

/// The error for a topic the bag does not have.
pub fn no_topic(path: &Path, topic: &str, counts: &BTreeMap<String, u64>) -> BagError {
    BagError::NoTopic {
        path: path.display().to_string(),
        topic: topic.to_string(),
        present: if counts.is_empty() {
            "no messages".into()
        } else {
            counts.keys().cloned().collect::<Vec<_>>().join(", ")
        },
    }
}

/// What rosbag2 records as a topic's offered QoS: reliable, volatile,
/// keep last `depth`, infinite times. The same text goes into the channel
/// metadata and, as a list, into `metadata.yaml` (rosbags matches the two).
fn qos_yaml(indent: &str) -> String {
    let infinite = "{sec: 9223372036, nsec: 854775807}";
    [
        "- history: keep_last".to_string(),
        "  depth: 1000".into(),
        "  reliability: reliable".into(),
        "  durability: volatile".into(),
        format!("  deadline: {infinite}"),
        format!("  lifespan: {infinite}"),
        "  liveliness: automatic".into(),
        format!("  liveliness_lease_duration: {infinite}"),
        "  avoid_ros_namespace_conventions: false".into(),
    ]
    .iter()
    .map(|l| format!("{indent}{l}\n"))
    .collect()
}

#[derive(Debug, Clone)]
struct TopicStats {
    type_name: String,
    hash: String,
    count: u64,
}

/// One `.mcap` file of a bag, for `metadata.yaml`.
#[derive(Debug, Clone)]
struct FileStats {
    name: String,
    start: u64,
    duration: u64,
    count: u64,
}

/// rosbag2's `metadata.yaml` (version 9) for these topics and files.
fn metadata_yaml(topics: &BTreeMap<String, TopicStats>, files: &[FileStats]) -> String {
    let start = files.iter().map(|f| f.start).min().unwrap_or(0);
    let end = files
        .iter()
        .map(|f| f.start + f.duration)
        .max()
        .unwrap_or(0);
    let total: u64 = files.iter().map(|f| f.count).sum();
    let mut y =
        String::from("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n");
    y += &format!(
        "  duration:\n    nanoseconds: {}\n",
        end.saturating_sub(start)
    );
    y += &format!("  starting_time:\n    nanoseconds_since_epoch: {start}\n");
    y += &format!("  message_count: {total}\n  topics_with_message_count:\n");
    for (topic, t) in topics {
        y += &format!(
            "    - topic_metadata:\n        name: {topic}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles:\n{}        type_description_hash: \"{}\"\n      message_count: {}\n",
            t.type_name,
            qos_yaml("          "),
            t.hash,
            t.count
        );
    }
    y += "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n";
    for f in files {
        y += &format!("    - {}\n", f.name);
    }
    y += "  files:\n";
    for f in files {
        y += &format!(
            "    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: {}\n      duration:\n        nanoseconds: {}\n      message_count: {}\n",
            f.name, f.start, f.duration, f.count
        );
    }
    y += "  custom_data: ~\n  ros_distro: jazzy\n";
    y
}

type McapWriter = mcap::Writer<BufWriter<std::fs::File>>;

/// A new MCAP file as rosbag2 writes it: profile `ros2`, zstd chunks.
fn mcap_writer(path: &Path) -> Result<McapWriter, BagError> {
    let file = std::fs::File::create(path).map_err(|e| file_error(path, e))?;
    mcap::WriteOptions::new()
        .profile("ros2")
        .library("tiltcal")
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(file))
        .map_err(|e| file_error(path, e))
}

/// A schema and a channel with rosbag2's channel metadata (the offered QoS,
/// as metadata.yaml has it, and the type hash); `at` names the file in errors.
fn add_channel(
    writer: &mut McapWriter,
    at: &Path,
    topic: &str,
    (name, encoding, text): (&str, &str, &[u8]),
    message_encoding: &str,
    hash: &str,
) -> Result<u16, BagError> {
    let schema_id = writer
        .add_schema(name, encoding, text)
        .map_err(|e| file_error(at, e))?;
    let metadata = BTreeMap::from([
        ("offered_qos_profiles".to_string(), qos_yaml("")),
        ("topic_type_hash".to_string(), hash.to_string()),
    ]);
    writer
        .add_channel(schema_id, topic, message_encoding, &metadata)
        .map_err(|e| file_error(at, e))
}

/// The RIHS01 hash of a type we know by name; empty for others.
fn known_hash(type_name: &str) -> &'static str {
    [IMU_TYPE, ATTITUDE_TYPE, STAND_REFERENCE_TYPE]
        .iter()
        .find(|t| t.name == type_name)
        .map_or("", |t| t.hash)
}

/// Writes a rosbag2 directory. Everything goes into a hidden sibling
/// directory first, renamed into place by `finish`: a failure leaves no
/// partial bag.
pub struct BagWriter {
    target: PathBuf,
    partial: PathBuf,
    file_name: String,
    /// Taken by `finish`.
    writer: Option<mcap::Writer<BufWriter<std::fs::File>>>,
    channels: BTreeMap<String, u16>,
    topics: BTreeMap<String, TopicStats>,
    first: Option<u64>,
    last: u64,
    /// The CDR buffer, reused from message to message.
    scratch: Vec<u8>,
}

impl BagWriter {
    pub fn create(target: &Path) -> Result<Self, BagError> {
        if target.exists() {
            return Err(file_error(
                target,
                "exists: a bag is written into a new directory",
            ));
        }
        let name = target
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| file_error(target, "not a directory name"))?
            .to_string();
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        crate::io::files::remove_stale(dir, &format!(".{name}.partial-"));
        let partial = target.with_file_name(format!(".{name}.partial-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&partial);
        std::fs::create_dir_all(&partial).map_err(|e| file_error(&partial, e))?;
        let file_name = format!("{name}_0.mcap");
        let writer = mcap_writer(&partial.join(&file_name))?;
        Ok(Self {
            target: target.to_path_buf(),
            partial,
            file_name,
            writer: Some(writer),
            channels: BTreeMap::new(),
            topics: BTreeMap::new(),
            first: None,
            last: 0,
            scratch: Vec::with_capacity(512),
        })
    }

    fn channel(
        &mut self,
        topic: &str,
        schema: (&str, &str, &[u8]),
        message_encoding: &str,
        hash: &str,
    ) -> Result<u16, BagError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let writer = self.writer.as_mut().expect("open until finish");
        let id = add_channel(writer, &self.partial, topic, schema, message_encoding, hash)?;
        self.channels.insert(topic.to_string(), id);
        self.topics.insert(
            topic.to_string(),
            TopicStats {
                type_name: schema.0.to_string(),
                hash: hash.to_string(),
                count: 0,
            },
        );
        Ok(id)
    }

    /// Writes a payload as it is, with its channel's schema (for copying).
    pub fn write_raw(
        &mut self,
        topic: &str,
        schema: (&str, &str, &[u8]),
        message_encoding: &str,
        times: (u64, u64),
        data: &[u8],
    ) -> Result<(), BagError> {
        let id = self.channel(topic, schema, message_encoding, known_hash(schema.0))?;
        self.put(topic, id, times, data)
    }

    /// Writes one of our messages as CDR.
    pub fn write<T: Serialize>(
        &mut self,
        topic: &str,
        ty: &BagType,
        times: (u64, u64),
        message: &T,
    ) -> Result<(), BagError> {
        let id = match self.channels.get(topic) {
            Some(&id) => id,
            None => {
                let schema = ty.schema();
                self.channel(
                    topic,
                    (ty.name, "ros2msg", schema.as_bytes()),
                    "cdr",
                    ty.hash,
                )?
            }
        };
        self.scratch.clear();
        self.scratch.extend_from_slice(&[0, 1, 0, 0]);
        cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut self.scratch, message)
            .expect("our messages serialise");
        let data = std::mem::take(&mut self.scratch);
        let written = self.put(topic, id, times, &data);
        self.scratch = data;
        written
    }

    fn put(
        &mut self,
        topic: &str,
        id: u16,
        (log_time, publish_time): (u64, u64),
        data: &[u8],
    ) -> Result<(), BagError> {
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: 0,
            log_time,
            publish_time,
        };
        self.writer
            .as_mut()
            .expect("open until finish")
            .write_to_known_channel(&header, data)
            .map_err(|e| file_error(&self.partial, e))?;
        if let Some(t) = self.topics.get_mut(topic) {
            t.count += 1;
        }
        self.first = Some(self.first.map_or(log_time, |f| f.min(log_time)));
        self.last = self.last.max(log_time);
        Ok(())
    }

    fn metadata(&self) -> String {
        let start = self.first.unwrap_or(0);
        let file = FileStats {
            name: self.file_name.clone(),
            start,
            duration: self.last.saturating_sub(start),
            count: self.topics.values().map(|t| t.count).sum(),
        };
        metadata_yaml(&self.topics, &[file])
    }

    /// Finishes the MCAP, writes `metadata.yaml`, syncs, and renames the
    /// bag into place. Returns the messages written per topic.
    pub fn finish(mut self) -> Result<BTreeMap<String, u64>, BagError> {
        let fail = |e: &dyn std::fmt::Display, at: &Path| file_error(at, e);
        let mut writer = self.writer.take().expect("finished once");
        writer.finish().map_err(|e| fail(&e, &self.partial))?;
        let meta = self.metadata();
        let partial = self.partial.clone();
        let mut file = writer.into_inner();
        file.flush().map_err(|e| fail(&e, &partial))?;
        file.get_ref().sync_all().map_err(|e| fail(&e, &partial))?;
        drop(file);
        let meta_path = partial.join("metadata.yaml");
        std::fs::write(&meta_path, meta).map_err(|e| fail(&e, &meta_path))?;
        std::fs::File::open(&meta_path)
            .and_then(|f| f.sync_all())
            .map_err(|e| fail(&e, &meta_path))?;
        std::fs::rename(&partial, &self.target).map_err(|e| fail(&e, &self.target))?;
        Ok(self
            .topics
            .iter()
            .map(|(k, t)| (k.clone(), t.count))
            .collect())
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        // Unfinished: nothing of it stays.
        if self.partial.exists() {
            let _ = std::fs::remove_dir_all(&self.partial);
        }
    }
}

/// A message kept for a session bag: its topic, type, log time and CDR.
#[derive(Debug, Clone, PartialEq)]
pub struct Buffered {
    pub topic: String,
    pub ty: BagType,
    pub log_time: u64,
    pub data: Vec<u8>,
}

impl Buffered {
    pub fn new<T: Serialize>(topic: &str, ty: BagType, log_time: u64, message: &T) -> Self {
        Self {
            topic: topic.to_string(),
            ty,
            log_time,
            data: encode_cdr(message),
        }
    }
}

/// A bag that grows by whole files, one per station, as rosbag2 splits
/// them: each file is complete, synced and renamed into place before
/// `append` returns, then `metadata.yaml` is replaced atomically. A crash
/// leaves every appended file readable; `open` rebuilds the metadata from
/// the files themselves.
pub struct SessionBag {
    dir: PathBuf,
    topics: BTreeMap<String, TopicStats>,
    files: Vec<FileStats>,
}

impl SessionBag {
    pub fn open(dir: &Path) -> Result<Self, BagError> {
        std::fs::create_dir_all(dir).map_err(|e| file_error(dir, e))?;
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .map_err(|e| file_error(dir, e))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".mcap") && !n.starts_with('.'))
            .collect();
        names.sort();
        let mut bag = Self {
            dir: dir.to_path_buf(),
            topics: BTreeMap::new(),
            files: Vec::new(),
        };
        for name in names {
            let path = dir.join(&name);
            let (mut first, mut last, mut count) = (u64::MAX, 0, 0);
            read(&path, |m| {
                first = first.min(m.log_time);
                last = last.max(m.log_time);
                count += 1;
                let name = m.schema.map_or("", |s| s.0);
                let entry = bag.topics.entry(m.topic.to_string()).or_insert(TopicStats {
                    type_name: name.to_string(),
                    hash: known_hash(name).into(),
                    count: 0,
                });
                entry.count += 1;
                Ok(())
            })?;
            bag.files.push(FileStats {
                name,
                start: if count == 0 { 0 } else { first },
                duration: last.saturating_sub(if count == 0 { 0 } else { first }),
                count,
            });
        }
        if !bag.files.is_empty() {
            bag.write_metadata()?;
        }
        Ok(bag)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn write_metadata(&self) -> Result<(), BagError> {
        let path = self.dir.join("metadata.yaml");
        let text = metadata_yaml(&self.topics, &self.files);
        crate::io::files::write_atomic(&path, |w| w.write_all(text.as_bytes()))
            .map_err(|e| file_error(&path, e))
    }

    /// Writes `messages` as the file `stem.mcap` (synced), then the metadata.
    pub fn append(&mut self, stem: &str, messages: &[Buffered]) -> Result<(), BagError> {
        let name = format!("{stem}.mcap");
        let path = self.dir.join(&name);
        let tmp = self.dir.join(format!(".{name}.tmp{}", std::process::id()));
        let written = (|| -> Result<(), BagError> {
            let mut writer = mcap_writer(&tmp)?;
            let mut channels: BTreeMap<&str, u16> = BTreeMap::new();
            for m in messages {
                let id = match channels.get(m.topic.as_str()) {
                    Some(&id) => id,
                    None => {
                        let text = m.ty.schema();
                        let schema = (m.ty.name, "ros2msg", text.as_bytes());
                        let id =
                            add_channel(&mut writer, &tmp, &m.topic, schema, "cdr", m.ty.hash)?;
                        channels.insert(&m.topic, id);
                        id
                    }
                };
                let header = mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: 0,
                    log_time: m.log_time,
                    publish_time: m.log_time,
                };
                writer
                    .write_to_known_channel(&header, &m.data)
                    .map_err(|e| file_error(&tmp, e))?;
            }
            writer.finish().map_err(|e| file_error(&tmp, e))?;
            let mut file = writer.into_inner();
            file.flush().map_err(|e| file_error(&tmp, e))?;
            file.get_ref().sync_all().map_err(|e| file_error(&tmp, e))?;
            std::fs::rename(&tmp, &path).map_err(|e| file_error(&path, e))?;
            std::fs::File::open(&self.dir)
                .and_then(|d| d.sync_all())
                .map_err(|e| file_error(&self.dir, e))
        })();
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
            return written;
        }
        let (first, last) = messages.iter().fold((u64::MAX, 0), |(f, l), m| {
            (f.min(m.log_time), l.max(m.log_time))
        });
        let start = if messages.is_empty() { 0 } else { first };
        self.files.retain(|f| f.name != name);
        self.files.push(FileStats {
            name,
            start,
            duration: last.saturating_sub(start),
            count: messages.len() as u64,
        });
        for m in messages {
            self.topics
                .entry(m.topic.clone())
                .or_insert(TopicStats {
                    type_name: m.ty.name.to_string(),
                    hash: m.ty.hash.to_string(),
                    count: 0,
                })
                .count += 1;
        }
        self.write_metadata()
    }
}

/// The messages tiltcal writes and reads, with their bag types.
pub trait BagMessageType {
    const TYPE: BagType;
}

impl BagMessageType for Imu {
    const TYPE: BagType = IMU_TYPE;
}
impl BagMessageType for Attitude {
    const TYPE: BagType = ATTITUDE_TYPE;
}
impl BagMessageType for StandReference {
    const TYPE: BagType = STAND_REFERENCE_TYPE;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imu_cdr_is_316_bytes_as_ros2_writes_it() {
        let mut imu = Imu::default();
        imu.header.frame_id = "imu".into();
        imu.linear_acceleration.z = -9.80665;
        let bytes = encode_cdr(&imu);
        assert_eq!(bytes.len(), 316);
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        let back: Imu = decode_cdr(&bytes).unwrap();
        assert_eq!(back, imu);
    }

    #[test]
    fn schemas_list_their_fields_and_dependencies() {
        let text = IMU_TYPE.schema();
        assert!(text.contains(&format!("\n{SEPARATOR}\nMSG: std_msgs/Header\n")));
        assert_eq!(fields(&text).len(), 7);
        assert_eq!(
            fields(&ATTITUDE_TYPE.schema())[0],
            ("std_msgs/Header".into(), "header".into())
        );
    }

    #[test]
    fn a_bag_round_trips_and_a_failed_one_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("tiltcal-bag-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("bag");
        let mut w = BagWriter::create(&target).unwrap();
        for k in 0..3u64 {
            let mut imu = Imu::default();
            imu.linear_acceleration.x = k as f64;
            w.write(IMU_TOPIC, &IMU_TYPE, (k, k), &imu).unwrap();
        }
        w.finish().unwrap();
        let mut seen = Vec::new();
        let counts = read(&target, |m| {
            let imu: Imu = m.decode(&target, &IMU_TYPE)?;
            seen.push((m.index, m.log_time, imu.linear_acceleration.x));
            Ok(())
        })
        .unwrap();
        assert_eq!(counts[IMU_TOPIC], 3);
        assert_eq!(seen, vec![(0, 0, 0.0), (1, 1, 1.0), (2, 2, 2.0)]);
        // A topic of another type is refused naming it.
        let e = read(&target, |m| {
            m.decode::<Attitude>(&target, &ATTITUDE_TYPE).map(|_| ())
        })
        .unwrap_err();
        assert!(e.to_string().contains("of type sensor_msgs/msg/Imu"), "{e}");
        // A writer dropped before finish leaves no directory behind.
        let other = dir.join("unfinished");
        drop(BagWriter::create(&other).unwrap());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
