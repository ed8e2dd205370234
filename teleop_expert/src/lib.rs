//! `lfgp-expert` owns the expert side of guided play: scripted controllers that solve every
//! task from the observation alone, a keyboard teleoperation interface, and the guide that draws
//! tasks, announces them on `intention` and records task-labelled demonstrations (the reference
//! reset-based protocol and free play) through the `bags` recorder.
//!
//! Status: the crate exists so the workspace has its promised layout; its contents arrive with
//! the expert-and-bags issue and are not implemented yet.
