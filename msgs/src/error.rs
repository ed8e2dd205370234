use thiserror::Error;

/// What can go wrong encoding, decoding or describing a message.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// The bytes are too short to hold the 4-byte CDR encapsulation header.
    #[error("CDR payload of {len} bytes is shorter than the 4-byte encapsulation header")]
    Truncated {
        /// The payload length.
        len: usize,
    },
    /// The encapsulation header names a representation we do not decode (only XCDR1 plain CDR is).
    #[error("unsupported CDR encapsulation {found:02x?}: expected CDR_LE [00, 01] or CDR_BE [00, 00]")]
    Encapsulation {
        /// The first two header bytes.
        found: [u8; 2],
    },
    /// The CDR body does not decode as the requested type.
    #[error("CDR body does not decode as {type_name}: {reason}")]
    Decode {
        /// The requested type.
        type_name: String,
        /// The decoder's message.
        reason: String,
    },
    /// The value could not be encoded.
    #[error("cannot encode {type_name} as CDR: {reason}")]
    Encode {
        /// The type being encoded.
        type_name: String,
        /// The encoder's message.
        reason: String,
    },
    /// A type name that no compiled-in definition has.
    #[error("unknown interface type '{0}' (expected pkg/msg/Name of a type compiled into lfgp_msgs)")]
    UnknownType(String),
    /// A definition that does not parse.
    #[error("invalid interface definition: {0}")]
    Parse(#[from] crate::idl::ParseError),
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
