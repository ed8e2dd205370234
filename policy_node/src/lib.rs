//! `lfgp-policy` owns the multitask actor (a policy head per task, tanh-squashed Gaussian,
//! deterministic `tanh(mean)` in evaluation) and every intention scheduler of the paper
//! (weighted random, weighted random + handcrafted, learned Q-table, conditional, fixed,
//! recycle; 45-step period), plus the `policy_node` that answers each `observation` with a
//! `command` labelled by the active intention and announces switches on `intention`.
//!
//! Status: the crate exists so the workspace has its promised layout; its contents arrive with
//! the learning-core and end-to-end issues and are not implemented yet.
