//! CDR (XCDR1, plain CDR) encoding as ROS 2 RMWs put it on the wire and rosbag2 stores it:
//! a 4-byte encapsulation header (`00 01 00 00` = CDR little endian) followed by the body,
//! aligned from the first byte after the header, with no trailing padding.

use crate::{Error, Result, RosMessage};
use byteorder::{BigEndian, LittleEndian};

/// The encapsulation header of a little-endian plain-CDR payload.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Encodes a message as a complete CDR payload (header + little-endian body).
pub fn to_bytes<T: RosMessage>(value: &T) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(64);
    write(value, &mut out)?;
    Ok(out)
}

/// Appends a complete CDR payload (header + little-endian body) to `out`, reusing its capacity.
pub fn write<T: RosMessage>(value: &T, out: &mut Vec<u8>) -> Result<()> {
    out.extend_from_slice(&CDR_LE_HEADER);
    // The serializer counts alignment from its own first byte, which is the byte after the header.
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *out, value)
        .map_err(|e| Error::Encode { type_name: T::TYPE_NAME.to_string(), reason: e.to_string() })
}

/// Decodes a complete CDR payload. Accepts CDR_LE and CDR_BE; at most 3 bytes of trailing
/// alignment padding are tolerated (some RMWs pad), more means the layout differs.
pub fn from_bytes<T: RosMessage>(bytes: &[u8]) -> Result<T> {
    if bytes.len() < 4 {
        return Err(Error::Truncated { len: bytes.len() });
    }
    let body = &bytes[4..];
    let decoded = match [bytes[0], bytes[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, BigEndian>(body),
        found => return Err(Error::Encapsulation { found }),
    };
    let decode_error = |reason: String| Error::Decode { type_name: T::TYPE_NAME.to_string(), reason };
    let (value, consumed) = decoded.map_err(|e| decode_error(e.to_string()))?;
    let trailing = body.len() - consumed;
    if trailing > 3 {
        return Err(decode_error(format!("{trailing} bytes left over after the message: the sender's layout differs")));
    }
    Ok(value)
}
