//! A walk over the top-level records of an MCAP file held in memory, with the byte offset of
//! each. The mcap crate parses record bodies (`parse_record`) and chunk contents
//! (`ChunkReader`); this adds what `check` and `recover` need on top: where each record starts,
//! and a precise account of where and why a damaged or unfinished file stops being readable.

use mcap::records::op;

/// The 8 magic bytes at both ends of an MCAP file.
pub const MAGIC: &[u8] = mcap::MAGIC;

/// One top-level record.
#[derive(Clone, Copy, Debug)]
pub struct RawRecord<'a> {
    /// Offset of the opcode byte in the file.
    pub offset: u64,
    /// The opcode.
    pub opcode: u8,
    /// The record body (after opcode and length).
    pub body: &'a [u8],
}

impl RawRecord<'_> {
    /// Offset of the first byte after this record.
    pub fn end(&self) -> u64 {
        self.offset + 9 + self.body.len() as u64
    }
}

/// Why the walk stopped before a footer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StopKind {
    /// The file does not start with the MCAP magic.
    BadMagic,
    /// The bytes end cleanly between records, but there is no footer (the writer was killed
    /// between chunks).
    NoFooter,
    /// A record header or body runs past the end of the file.
    Truncated,
    /// A chunk whose header still holds the writer's placeholder length: it was being written
    /// when the writer stopped.
    UnfinishedChunk,
    /// Bytes after the footer are not the closing magic.
    BadEnd,
}

/// Where and why the walk stopped.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Stop {
    /// Offset of the first byte that could not be used.
    pub offset: u64,
    /// Why.
    pub kind: StopKind,
    /// Human-readable detail.
    pub what: String,
}

/// Iterates top-level records; yields `Err(Stop)` once where the file stops being readable.
pub struct Scanner<'a> {
    buf: &'a [u8],
    pos: usize,
    done: bool,
    pending: Option<Stop>,
}

impl<'a> Scanner<'a> {
    /// Starts at the beginning of `buf` (the whole file).
    pub fn new(buf: &'a [u8]) -> Self {
        Scanner { buf, pos: 0, done: false, pending: None }
    }

    fn stop(&mut self, offset: usize, kind: StopKind, what: String) -> Option<Result<RawRecord<'a>, Stop>> {
        self.done = true;
        Some(Err(Stop { offset: offset as u64, kind, what }))
    }
}

impl<'a> Iterator for Scanner<'a> {
    type Item = Result<RawRecord<'a>, Stop>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        if let Some(stop) = self.pending.take() {
            self.done = true;
            return Some(Err(stop));
        }
        let len = self.buf.len();
        if self.pos == 0 {
            if len < MAGIC.len() || &self.buf[..MAGIC.len()] != MAGIC {
                return self.stop(
                    0,
                    StopKind::BadMagic,
                    format!("not an MCAP file: the first 8 bytes are not the MCAP magic ({len} bytes in the file)"),
                );
            }
            self.pos = MAGIC.len();
        }
        let start = self.pos;
        if start == len {
            return self.stop(start, StopKind::NoFooter, format!("the file ends at byte {len} after a complete record, without a footer"));
        }
        if len - start < 9 {
            return self.stop(start, StopKind::Truncated, format!("a record header needs 9 bytes, only {} remain", len - start));
        }
        let opcode = self.buf[start];
        let mut length_bytes = [0u8; 8];
        length_bytes.copy_from_slice(&self.buf[start + 1..start + 9]);
        let body_len = u64::from_le_bytes(length_bytes);
        if opcode == op::CHUNK && body_len == u64::MAX {
            return self.stop(
                start,
                StopKind::UnfinishedChunk,
                format!("the chunk at byte {start} was never finished (placeholder length); its {} bytes are dropped", len - start),
            );
        }
        let available = (len - start - 9) as u64;
        if body_len > available {
            return self.stop(
                start,
                StopKind::Truncated,
                format!("record opcode 0x{opcode:02x} at byte {start} declares {body_len} bytes, only {available} remain in the file"),
            );
        }
        let body_end = start + 9 + body_len as usize;
        let record = RawRecord { offset: start as u64, opcode, body: &self.buf[start + 9..body_end] };
        self.pos = body_end;
        if opcode == op::FOOTER {
            let rest = &self.buf[body_end..];
            if rest == MAGIC {
                self.done = true;
            } else {
                // Yield the footer now; report the bad ending on the next call.
                self.pending = Some(Stop {
                    offset: body_end as u64,
                    kind: StopKind::BadEnd,
                    what: format!("after the footer come {} bytes that are not the closing MCAP magic", rest.len()),
                });
            }
        }
        Some(Ok(record))
    }
}

/// A chunk record's header and compressed data, parsed by the mcap crate.
pub fn parse_chunk(body: &[u8]) -> Result<(mcap::records::ChunkHeader, &[u8]), String> {
    match mcap::read::parse_record(op::CHUNK, body) {
        Ok(mcap::records::Record::Chunk { header, data }) => match data {
            std::borrow::Cow::Borrowed(d) => Ok((header, d)),
            std::borrow::Cow::Owned(_) => Err("chunk data was copied, not borrowed".into()),
        },
        Ok(_) => Err("not a chunk".into()),
        Err(e) => Err(format!("chunk header does not parse: {e}")),
    }
}

/// The name of an opcode, for messages.
pub fn opcode_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "MessageIndex",
        op::CHUNK_INDEX => "ChunkIndex",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "AttachmentIndex",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "MetadataIndex",
        op::SUMMARY_OFFSET => "SummaryOffset",
        op::DATA_END => "DataEnd",
        _ => "unknown",
    }
}
