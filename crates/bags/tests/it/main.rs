//! Integration tests of the bag library: real MCAP files, read back by our reader and by independent ones.
//! One test binary for the crate (each module was its own binary before): the build links
//! the crate and its dependencies once.

mod bench;
mod common;
mod damage;
mod expert;
mod kill_recover;
mod layout;
mod python_readers;
mod round_trip;
mod types;
