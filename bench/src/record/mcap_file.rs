//! The MCAP file under a recording: one channel per topic, JSON messages, a JSON Schema per
//! channel inferred from its first message (so Foxglove and PlotJuggler know the fields), and
//! per-topic message counts.
//!
//! Streaming: messages go into 1 MiB chunks that are written as they fill; the writer keeps
//! only the current chunk, its message index and one index entry per finished chunk, so
//! memory stays bounded by the chunk size (plus ≈ 100 bytes per MiB written).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::Duration;

use serde_json::{Map, Value, json};

/// Why the recording file failed.
#[derive(Debug, thiserror::Error)]
pub enum McapFileError {
    /// The file could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP writer failed (I/O error, disk full …).
    #[error("writing the recording: {0}")]
    Write(#[from] mcap::McapError),
    /// A message could not be encoded as JSON.
    #[error("encoding a message: {0}")]
    Json(#[from] serde_json::Error),
    /// The file was already finished.
    #[error("the recording is already closed")]
    Closed,
}

/// A JSON Schema for values shaped like `value`: objects with their properties, arrays of the
/// first element's shape, numbers, strings, booleans; `null` (an absent option) constrains
/// nothing (tested below).
pub fn infer_schema(value: &Value) -> Value {
    match value {
        Value::Null => json!({}),
        Value::Bool(_) => json!({"type": "boolean"}),
        Value::Number(_) => json!({"type": "number"}),
        Value::String(_) => json!({"type": "string"}),
        Value::Array(items) => json!({
            "type": "array",
            "items": items.first().map(infer_schema).unwrap_or_else(|| json!({})),
        }),
        Value::Object(fields) => {
            let properties: Map<String, Value> = fields
                .iter()
                .map(|(k, v)| (k.clone(), infer_schema(v)))
                .collect();
            json!({"type": "object", "properties": properties})
        }
    }
}

/// An MCAP file being written.
pub struct McapFile {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<String, u16>,
    sequence: HashMap<u16, u32>,
    counts: BTreeMap<String, u64>,
}

impl std::fmt::Debug for McapFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapFile")
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl McapFile {
    /// Creates (truncates) `path`.
    ///
    /// # Errors
    /// [`McapFileError::Create`], [`McapFileError::Write`].
    pub fn create(path: &Path) -> Result<McapFile, McapFileError> {
        let file = File::create(path).map_err(|source| McapFileError::Create {
            path: path.display().to_string(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("meshworm-bench ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))?;
        Ok(McapFile {
            writer: Some(writer),
            channels: HashMap::new(),
            sequence: HashMap::new(),
            counts: BTreeMap::new(),
        })
    }

    /// Writes `value` on `topic` at `log_time` (the target's clock), creating the channel (and
    /// its schema, from this first value) on first use.
    ///
    /// # Errors
    /// [`McapFileError::Write`], [`McapFileError::Json`], [`McapFileError::Closed`].
    pub fn write(
        &mut self,
        topic: &str,
        log_time: Duration,
        value: &Value,
    ) -> Result<(), McapFileError> {
        let writer = self.writer.as_mut().ok_or(McapFileError::Closed)?;
        let channel = match self.channels.get(topic) {
            Some(&id) => id,
            None => {
                let mut schema = infer_schema(value);
                if let Some(object) = schema.as_object_mut() {
                    object.insert(
                        "$schema".into(),
                        json!("https://json-schema.org/draft/2020-12/schema"),
                    );
                    object.insert("title".into(), json!(topic));
                }
                let schema_id = writer.add_schema(
                    topic.trim_start_matches('/'),
                    "jsonschema",
                    &serde_json::to_vec(&schema)?,
                )?;
                let id = writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
                self.channels.insert(topic.to_string(), id);
                id
            }
        };
        let sequence = self.sequence.entry(channel).or_insert(0);
        *sequence = sequence.wrapping_add(1);
        let ns = u64::try_from(log_time.as_nanos()).unwrap_or(u64::MAX);
        let data = serde_json::to_vec(value)?;
        writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: *sequence,
                log_time: ns,
                publish_time: ns,
            },
            &data,
        )?;
        *self.counts.entry(topic.to_string()).or_insert(0) += 1;
        Ok(())
    }

    /// Writes a metadata record (name → key/value strings).
    ///
    /// # Errors
    /// [`McapFileError::Write`], [`McapFileError::Closed`].
    pub fn metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), McapFileError> {
        let writer = self.writer.as_mut().ok_or(McapFileError::Closed)?;
        writer.write_metadata(&mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries,
        })?;
        Ok(())
    }

    /// Messages written per topic so far.
    pub fn counts(&self) -> &BTreeMap<String, u64> {
        &self.counts
    }

    /// Writes the summary (indexes, statistics) and closes the file.
    ///
    /// # Errors
    /// [`McapFileError::Write`], [`McapFileError::Closed`].
    pub fn finish(&mut self) -> Result<(), McapFileError> {
        let mut writer = self.writer.take().ok_or(McapFileError::Closed)?;
        writer.finish()?;
        let mut inner = writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(mcap::McapError::from)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn schemas_follow_the_first_message() {
        let s = infer_schema(&json!({"a": 1, "b": [true], "c": null, "d": {"e": "x"}}));
        assert_eq!(s["type"], "object");
        assert_eq!(s["properties"]["a"]["type"], "number");
        assert_eq!(s["properties"]["b"]["items"]["type"], "boolean");
        assert_eq!(s["properties"]["c"], json!({}));
        assert_eq!(s["properties"]["d"]["properties"]["e"]["type"], "string");
    }

    #[test]
    fn a_file_reads_back_with_its_messages() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut f = McapFile::create(&path).unwrap();
        for k in 0..3u64 {
            f.write("/a", Duration::from_millis(k), &json!({"k": k}))
                .unwrap();
        }
        f.write("/b", Duration::ZERO, &json!("x")).unwrap();
        f.finish().unwrap();
        assert!(matches!(
            f.write("/a", Duration::ZERO, &json!(1)),
            Err(McapFileError::Closed)
        ));
        let bytes = std::fs::read(&path).unwrap();
        let mut n = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            *n.entry(m.channel.topic.clone()).or_insert(0u64) += 1;
            assert_eq!(m.channel.message_encoding, "json");
            assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "jsonschema");
        }
        assert_eq!(n, f.counts().clone());
    }
}
