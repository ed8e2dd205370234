//! Expert data for a run: per-task expert buffers read from demonstration bags, collected first
//! with the scripted experts (reference protocol) when the run names no bag.

use crate::settings::RunSettings;
use anyhow::{Context as _, Result, bail};
use lfgp_bags::WriterOptions;
use lfgp_expert::collect::{Collection, collect_with};
use lfgp_expert::guide::Protocol;
use lfgp_expert::scripted::ScriptedDemonstrator;
use lfgp_learner::replay::ExpertBuffers;
use lfgp_runtime::progress::Reporter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// The bag directory a run collects into when it is given none.
pub fn collected_bag_dir(out_dir: &Path) -> PathBuf {
    out_dir.join("expert_bag")
}

/// The run's demonstration bags: the configured ones, or the one collected into
/// `<out_dir>/expert_bag` (collected now unless a previous start of the run already did).
pub fn expert_bags(s: &RunSettings, stop: &Arc<AtomicBool>) -> Result<Vec<PathBuf>> {
    if !s.expert_bags.is_empty() {
        for bag in &s.expert_bags {
            if !bag.exists() {
                bail!("expert bag {} does not exist", bag.display());
            }
        }
        return Ok(s.expert_bags.clone());
    }
    let dir = collected_bag_dir(&s.out_dir);
    if dir.join("metadata.yaml").is_file() {
        log::info!("using the expert bag collected earlier in {}", dir.display());
        return Ok(vec![dir]);
    }
    if dir.exists() {
        // A collection killed before it finished: its bag is incomplete; collect afresh.
        log::warn!("{} holds an unfinished collection; collecting again", dir.display());
        std::fs::remove_dir_all(&dir).with_context(|| format!("cannot remove {}", dir.display()))?;
    }
    std::fs::create_dir_all(&s.out_dir).with_context(|| format!("cannot create {}", s.out_dir.display()))?;
    // Every method of a main task and seed collects the same data: the multitask methods' share
    // of every task and the single-task baselines' share of the main task.
    let protocol = Protocol::with_single_task_data(s.main, s.expert_pairs_per_task, s.expert_extra_final_pairs);
    let (main_regular, main_extra) = protocol.reference_targets(s.main, s.main);
    let collection = Collection {
        main: s.main,
        protocol,
        out: dir.clone(),
        seed: s.seed.wrapping_add(1_000_003),
        max_episodes: 200 * (s.expert_pairs_per_task + s.expert_extra_final_pairs) as u64 + 2 * (main_regular + main_extra) as u64 + 1000,
        stop: stop.clone(),
        scene: true,
    };
    log::info!(
        "collecting expert data for {} with the scripted experts ({} + {} pairs per task, {main_regular} + {main_extra} of {}) into {}",
        s.main.name(),
        s.expert_pairs_per_task,
        s.expert_extra_final_pairs,
        s.main.name(),
        dir.display()
    );
    let mut demonstrator = ScriptedDemonstrator::new(s.expert_noise, collection.seed);
    let summary = collect_with(&collection, WriterOptions::default(), &mut demonstrator, &mut Reporter::new(Duration::from_secs(2)))?;
    log::info!("collected {} episodes ({} kept) in {:.1} s", summary.progress.episodes, summary.progress.kept, summary.seconds);
    Ok(vec![dir])
}

/// The (regular, extra final) pairs a run reads of each of its tasks, in its task order: the
/// multitask methods `expert_pairs_per_task` + `expert_extra_final_pairs` of every task, the
/// single-task ones as many of the main task as the multitask ones read in all (the task list's
/// length times those).
pub fn expert_shares(s: &RunSettings) -> Vec<(usize, usize)> {
    let (regular, extra) = (s.expert_pairs_per_task, s.expert_extra_final_pairs);
    if s.method.multitask() {
        vec![(regular, extra); s.tasks.len()]
    } else {
        vec![Protocol::with_single_task_data(s.main, regular, extra).reference_targets(s.main, s.main)]
    }
}

/// Per-task expert buffers, in the run's task order, from `bags`: of each task the share of
/// [`expert_shares`], read in the reference protocol's order ([`lfgp_bags::TaskBuffer::protocol_share`]),
/// then subsampled if `expert_subsample_every` asks.
pub fn load_expert_buffers(s: &RunSettings, bags: &[PathBuf]) -> Result<ExpertBuffers> {
    let data = lfgp_bags::read_expert_buffers(bags).with_context(|| {
        format!("cannot read expert data from {}", bags.iter().map(|b| b.display().to_string()).collect::<Vec<_>>().join(", "))
    })?;
    let mut shared = lfgp_bags::ExpertData { stats: data.stats, ..Default::default() };
    for (task, (regular, extra)) in s.tasks.iter().zip(expert_shares(s)) {
        let Some(buffer) = data.task(task.name()).filter(|b| !b.is_empty()) else {
            bail!(
                "the expert bags do not cover the run's tasks: they have no transitions for task {:?} (they have: {})",
                task.name(),
                data.tasks.keys().cloned().collect::<Vec<_>>().join(", ")
            );
        };
        let share = buffer.protocol_share(regular, extra);
        let (got_regular, got_extra) = (share.regular, share.extra_finals);
        if got_regular < regular || got_extra < extra {
            log::warn!(
                "the expert bags hold {got_regular} + {got_extra} pairs of {} where the run reads {regular} + {extra}: using all of them",
                task.name()
            );
        }
        let buffer = share.buffer.subsampled(s.expert_subsample_every);
        match s.expert_subsample_every {
            1 => log::info!("expert data of {}: {got_regular} regular + {got_extra} final pairs", task.name()),
            n => log::info!(
                "expert data of {}: {got_regular} regular + {got_extra} final pairs, every {n}th step of each demonstration kept: {} pairs",
                task.name(),
                buffer.len()
            ),
        }
        shared.tasks.insert(task.name().to_string(), buffer);
    }
    let labels: Vec<&str> = s.tasks.iter().map(|t| t.name()).collect();
    let buffers = ExpertBuffers::from_expert_data(&shared, &labels).context("the expert bags do not cover the run's tasks")?;
    log::info!("expert data: {} transitions over {} task(s)", buffers.transitions(), buffers.tasks());
    Ok(buffers)
}
