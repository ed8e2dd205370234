//! One MCAP chunk, decompressed into memory and checked against its CRC before any record in
//! it is parsed. Every reader in this crate goes through here, so a flipped byte gives
//! "chunk at byte N: CRC mismatch" instead of garbage values, and no length field inside a
//! damaged chunk is ever trusted (the mcap crate's streaming readers parse records before the
//! CRC is known, and a corrupt length there can ask for terabytes).

use crate::scan::parse_chunk;
use mcap::records::{ChunkHeader, MessageHeader, Record, op};
use std::borrow::Cow;
use std::io::Read;

/// Largest uncompressed chunk we agree to inflate: damage in a size field must give an error,
/// not a multi-gigabyte allocation.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// A decompressed, CRC-checked chunk.
pub struct Chunk<'a> {
    /// Offset of the chunk record in the file.
    pub offset: u64,
    /// Its header.
    pub header: ChunkHeader,
    /// The uncompressed records (borrowed from the file when the chunk is not compressed).
    pub data: Cow<'a, [u8]>,
}

/// One record inside a chunk: offset within the uncompressed data, opcode, body.
#[derive(Clone, Copy, Debug)]
pub struct InnerRecord<'a> {
    /// Offset of the opcode within the uncompressed chunk data.
    pub offset: usize,
    /// Opcode.
    pub opcode: u8,
    /// Body.
    pub body: &'a [u8],
}

impl<'a> Chunk<'a> {
    /// Decompresses and checks the chunk whose record (opcode and length excluded) is `body`,
    /// found at `offset` in the file.
    pub fn load(offset: u64, body: &'a [u8]) -> Result<Self, String> {
        let (header, compressed) = parse_chunk(body)?;
        let size = header.uncompressed_size;
        if header.compressed_size != compressed.len() as u64 {
            return Err(format!("chunk header says {} compressed bytes, the record holds {}", header.compressed_size, compressed.len()));
        }
        if size > MAX_CHUNK_BYTES {
            return Err(format!("chunk header claims {size} uncompressed bytes (more than the {MAX_CHUNK_BYTES} we accept)"));
        }
        let data: Cow<'a, [u8]> = match header.compression.as_str() {
            "" => Cow::Borrowed(compressed),
            // One shot into a buffer of the announced size (no zero fill, no stream copies);
            // a stream that inflates to more is an error.
            "zstd" => {
                Cow::Owned(zstd::bulk::decompress(compressed, size as usize).map_err(|e| format!("chunk does not decompress (zstd): {e}"))?)
            }
            "lz4" => Cow::Owned(inflate(lz4::Decoder::new(compressed).map_err(|e| format!("lz4: {e}"))?, size)?),
            other => return Err(format!("unsupported chunk compression '{other}'")),
        };
        if data.len() as u64 != size {
            return Err(format!("chunk inflates to {} bytes, its header says {size}", data.len()));
        }
        if header.uncompressed_crc != 0 {
            let crc = crc32fast::hash(&data);
            if crc != header.uncompressed_crc {
                return Err(format!("chunk CRC mismatch: the data hashes to {crc:08x}, the header says {:08x}", header.uncompressed_crc));
            }
        }
        Ok(Chunk { offset, header, data })
    }

    /// The records, framed by opcode and length; a length running past the end is an error.
    pub fn records(&self) -> impl Iterator<Item = Result<InnerRecord<'_>, String>> + '_ {
        let data: &[u8] = &self.data;
        let mut pos = 0usize;
        std::iter::from_fn(move || {
            if pos >= data.len() {
                return None;
            }
            let start = pos;
            let header = data.get(start..start + 9);
            let result = match header {
                None => Err(format!("a record header at chunk offset {start} is cut off")),
                Some(h) => {
                    let mut len = [0u8; 8];
                    len.copy_from_slice(&h[1..9]);
                    let len = u64::from_le_bytes(len);
                    match usize::try_from(len).ok().and_then(|l| (start + 9).checked_add(l)).filter(|&e| e <= data.len()) {
                        None => Err(format!(
                            "record at chunk offset {start} declares {len} bytes, the chunk has {} left",
                            data.len() - start - 9
                        )),
                        Some(end) => {
                            pos = end;
                            Ok(InnerRecord { offset: start, opcode: h[0], body: &data[start + 9..end] })
                        }
                    }
                }
            };
            if result.is_err() {
                pos = data.len();
            }
            Some(result)
        })
    }

    /// Every record, parsed by the mcap crate.
    pub fn parsed(&self) -> Result<Vec<(usize, Record<'_>)>, String> {
        self.records()
            .map(|r| {
                let r = r?;
                mcap::read::parse_record(r.opcode, r.body)
                    .map(|p| (r.offset, p))
                    .map_err(|e| format!("record at chunk offset {}: {e}", r.offset))
            })
            .collect()
    }
}

/// The header and payload of a Message record body (no copy).
pub fn message(body: &[u8]) -> Result<(MessageHeader, &[u8]), String> {
    if body.len() < 22 {
        return Err(format!("a message record of {} bytes is shorter than its 22-byte header", body.len()));
    }
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&body[i..i + 8]);
        u64::from_le_bytes(b)
    };
    let header = MessageHeader {
        channel_id: u16::from_le_bytes([body[0], body[1]]),
        sequence: u32::from_le_bytes([body[2], body[3], body[4], body[5]]),
        log_time: u64_at(6),
        publish_time: u64_at(14),
    };
    Ok((header, &body[22..]))
}

/// Whether an inner record is a message.
pub fn is_message(r: &InnerRecord<'_>) -> bool {
    r.opcode == op::MESSAGE
}

fn inflate(reader: impl Read, size: u64) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(size as usize);
    // One byte more than announced, to notice a stream that is longer than its header says.
    reader.take(size + 1).read_to_end(&mut out).map_err(|e| format!("chunk does not decompress: {e}"))?;
    Ok(out)
}
