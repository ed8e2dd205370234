//! Integration tests of the interface package: wire format, type hashes, the ROS package itself.
//! One test binary for the crate (each module was its own binary before): the build links
//! the crate and its dependencies once.

mod interface_package;
mod type_hash;
mod wire_format;
