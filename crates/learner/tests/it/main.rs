//! Integration tests of the learning core: gradients, losses, the optimizer, updates on
//! several threads, exact resume.
//! One test binary for the crate (each module was its own binary before): the build links
//! the crate and its dependencies once.

mod batches;
mod gradients;
mod heads_reference;
mod losses;
mod optimizer;
mod parallel;
mod resume;
