//! The command line of expert data collection, shared by `lfgp expert` and the `teleop_expert`
//! executable: what to collect ([`ExpertArgs`]), who demonstrates, where it runs (in process or
//! against a live environment over DDS), and how the bag is written (compression, splits).
//! [`run`] does the whole collection and prints its summary.

use crate::ros_env::{LiveOptions, collect_live};
use anyhow::{Result, bail};
use lfgp_bags::{Compression, WriterOptions};
use lfgp_expert::collect::{Collection, CollectionSummary, collect_with};
use lfgp_expert::guide::{Demonstrator, Protocol};
use lfgp_expert::scripted::ScriptedDemonstrator;
use lfgp_runtime::RosArgs;
use lfgp_runtime::progress::Reporter;
use lfgp_sim::Task;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Options of an expert data collection.
#[derive(Clone, Debug, clap::Args)]
pub struct ExpertArgs {
    /// The main task; its whole task list is demonstrated (stack, unstack_stack, bring, insert, lift, reach, move_object).
    #[arg(long, default_value = "stack")]
    pub main_task: String,
    /// Pairs per task: in the reference protocol 80 % regular pairs and 20 % extra final pairs (800 + 200 by default).
    #[arg(long, default_value_t = 1000)]
    pub pairs_per_task: usize,
    /// Extra final pairs per task (reference protocol); default 20 % of --pairs-per-task.
    #[arg(long)]
    pub extra_final_pairs: Option<usize>,
    /// Pairs of the main task (reference protocol), split like the other tasks'. Default for
    /// the scripted experts: --pairs-per-task times the task list's length, what the
    /// single-task baselines (DAC, BC) read, so one collection serves every method (the
    /// multitask ones read the first --pairs-per-task of them); with --teleop, --pairs-per-task.
    #[arg(long)]
    pub main_task_pairs: Option<usize>,
    /// reference: reset between intentions, successful episodes only; free-play: tasks chained in long episodes.
    #[arg(long, default_value = "reference", value_parser = ["reference", "free-play"])]
    pub protocol: String,
    /// Steps per free-play episode.
    #[arg(long, default_value_t = lfgp_expert::guide::FREE_PLAY_EPISODE)]
    pub free_play_steps: u32,
    /// Action noise of the scripted experts (standard deviation of a Gaussian on every action
    /// component, 0 for none); the default stands in for the original's stochastic experts.
    #[arg(long, default_value_t = lfgp_expert::DEFAULT_NOISE)]
    pub noise: f32,
    /// Seed of task draws, resets and expert noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many episodes even if some task lacks data.
    #[arg(long, default_value_t = 100_000)]
    pub max_episodes: u64,
    /// The bag directory to create (must not exist).
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// Drive a running environment over DDS (sim_node or a robot driver in the namespace given
    /// by `--ros-args -r __ns:=...`) instead of simulating in process; the bag records what
    /// crossed the wire. The `teleop_expert` executable always does.
    #[arg(long)]
    pub live: bool,
    /// Live: how long to wait for the environment to appear, to answer a reset or a command (s).
    #[arg(long, default_value_t = 20.0)]
    pub live_timeout_s: f64,
    /// Record only the four contract topics (observation, command, intention, task_status), not
    /// the scene a viewer needs (joint_states, /tf, /tf_static, robot_description, markers).
    #[arg(long)]
    pub no_scene: bool,
    /// How the bag is written: compression and splits.
    #[command(flatten)]
    pub bag: BagWriteArgs,
    /// Keyboard teleop: you are the expert, at this terminal (keys: a/d x, w/s y, r/f z, space
    /// gripper, q quit; see the README). Needs an interactive terminal.
    #[arg(long)]
    pub teleop: bool,
    /// With --teleop: steps per wall-clock second (default 5; at most the control rate, 20).
    /// Only the pace changes: every step is one 20 Hz control step, the episode limits hold and
    /// the bag's simulation times are 20 Hz ones.
    #[arg(long)]
    pub teleop_hz: Option<f64>,
    /// With --teleop: prompt only these tasks of the main task's list, comma-separated (e.g.
    /// `--tasks reach,close_gripper`); all of them by default.
    #[arg(long, value_delimiter = ',')]
    pub tasks: Vec<String>,
}

/// The bag writer's flags shared by every command that writes a bag (`lfgp expert`,
/// `teleop_expert`, `lfgp bag record`): chunk compression and file splits.
#[derive(Clone, Debug, clap::Args)]
pub struct BagWriteArgs {
    /// Start the next bag file once the current one has this many megabytes (10^6 bytes).
    #[arg(long)]
    pub split_size_mb: Option<f64>,
    /// Start the next bag file once it spans this many seconds of log time.
    #[arg(long)]
    pub split_duration_s: Option<f64>,
    /// Chunk compression of the bag.
    #[arg(long, default_value = "zstd", value_parser = ["zstd", "lz4", "none"])]
    pub compression: String,
}

impl BagWriteArgs {
    /// The bag writer's compression and split settings.
    pub fn writer_options(&self) -> Result<WriterOptions> {
        let compression = match self.compression.as_str() {
            "zstd" => Compression::Zstd,
            "lz4" => Compression::Lz4,
            "none" => Compression::None,
            other => bail!("unknown compression '{other}' (zstd, lz4 or none)"),
        };
        let mut options = WriterOptions::default().compression(compression);
        if let Some(mb) = self.split_size_mb {
            if !(mb.is_finite() && mb > 0.0) {
                bail!("--split-size-mb must be a positive number, not {mb}");
            }
            options = options.split_bytes((mb * 1e6) as u64);
        }
        if let Some(s) = self.split_duration_s {
            if !(s.is_finite() && s > 0.0) {
                bail!("--split-duration-s must be a positive number, not {s}");
            }
            options = options.split_duration_ns((s * 1e9) as u64);
        }
        Ok(options)
    }
}

impl ExpertArgs {
    /// The main task, refusing auxiliary ones.
    pub fn main_task(&self) -> Result<Task> {
        let Some(main) = Task::from_name(&self.main_task) else { bail!("unknown main task '{}'", self.main_task) };
        if matches!(main, Task::OpenGripper | Task::CloseGripper | Task::Unstack) {
            bail!("'{}' is an auxiliary task; choose a main task such as stack, bring, insert or unstack_stack", self.main_task);
        }
        Ok(main)
    }

    /// The protocol with its sizes.
    pub fn protocol(&self) -> Result<Protocol> {
        if self.protocol != "reference" {
            if self.main_task_pairs.is_some() {
                bail!("--main-task-pairs applies to the reference protocol only");
            }
            return Ok(Protocol::FreePlay { pairs_per_task: self.pairs_per_task, episode_steps: self.free_play_steps });
        }
        let extra = self.extra_final_pairs.unwrap_or(self.pairs_per_task / 5);
        if extra > self.pairs_per_task {
            bail!("--extra-final-pairs ({extra}) exceeds --pairs-per-task ({})", self.pairs_per_task);
        }
        let regular = self.pairs_per_task - extra;
        let main = self.main_task()?;
        let Some(main_pairs) = self.main_task_pairs.or(self.teleop.then_some(self.pairs_per_task)) else {
            return Ok(Protocol::with_single_task_data(main, regular, extra));
        };
        // The main task's pairs split in the other tasks' proportion (extra / pairs).
        let main_extra =
            if self.pairs_per_task == 0 { 0 } else { (main_pairs as u128 * extra as u128 / self.pairs_per_task as u128) as usize };
        Ok(Protocol::Reference {
            regular_pairs: regular,
            extra_final_pairs: extra,
            main_task_pairs: Some((main_pairs - main_extra, main_extra)),
        })
    }

    /// The tasks `--tasks` names (empty: all of the main task's list); only with `--teleop`.
    pub fn prompted_tasks(&self) -> Result<Vec<Task>> {
        if !self.tasks.is_empty() && !self.teleop {
            bail!("--tasks applies to keyboard teleop (--teleop) only");
        }
        self.tasks.iter().map(|name| Task::from_name(name).ok_or_else(|| anyhow::anyhow!("unknown task '{name}' in --tasks"))).collect()
    }

    /// The wall-clock time between teleop steps (`--teleop-hz`, only with `--teleop`).
    pub fn teleop_period(&self) -> Result<Duration> {
        if self.teleop_hz.is_some() && !self.teleop {
            bail!("--teleop-hz applies to keyboard teleop (--teleop) only");
        }
        crate::teleop::teleop_period(self.teleop_hz.unwrap_or(crate::teleop::DEFAULT_TELEOP_HZ))
    }

    /// The live environment's patience.
    pub fn live_options(&self) -> Result<LiveOptions> {
        if !(self.live_timeout_s.is_finite() && self.live_timeout_s > 0.0) {
            bail!("--live-timeout-s must be a positive number, not {}", self.live_timeout_s);
        }
        Ok(LiveOptions { timeout: Duration::from_secs_f64(self.live_timeout_s), scene: !self.no_scene, ..LiveOptions::default() })
    }

    /// Who demonstrates: the scripted experts.
    pub fn demonstrator(&self) -> Result<Box<dyn Demonstrator>> {
        if !(self.noise.is_finite() && self.noise >= 0.0) {
            bail!("--noise must be a non-negative number, not {}", self.noise);
        }
        Ok(Box::new(ScriptedDemonstrator::new(self.noise, self.seed)))
    }
}

/// Sets the returned flag on SIGINT or SIGTERM (from a thread of its own), so a collection
/// stops after the current episode and finishes its bag.
pub fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::Builder::new().name("signals".into()).spawn(move || {
        if let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() {
            rt.block_on(lfgp_runtime::shutdown_signal());
            flag.store(true, Ordering::Relaxed);
        }
    })?;
    Ok(stop)
}

/// Runs a whole collection (in process, or live with `args.live`), prints per-task counts on
/// stderr and a last `expert key=value ...` line on stdout.
pub fn run(args: &ExpertArgs, ros_args: RosArgs) -> Result<CollectionSummary> {
    let main = args.main_task()?;
    let prompted = args.prompted_tasks()?;
    let options = args.bag.writer_options()?;
    let live = args.live_options()?;
    let period = args.teleop_period()?;
    let mut demonstrator = args.demonstrator()?;
    let stop = stop_on_signals()?;
    let collection = Collection {
        main,
        protocol: args.protocol()?,
        out: args.out.clone(),
        seed: args.seed,
        max_episodes: args.max_episodes,
        stop,
        scene: !args.no_scene,
    };
    let summary = if args.teleop && args.live {
        crate::teleop::teleop_live(&collection, options, ros_args, live, &prompted, period)?
    } else if args.teleop {
        crate::teleop::teleop(&collection, options, &prompted, period)?
    } else if args.live {
        collect_live(&collection, options, ros_args, live, demonstrator.as_mut())?
    } else {
        collect_with(&collection, options, demonstrator.as_mut(), &mut Reporter::new(Duration::from_secs(2)))?
    };
    let p = &summary.progress;
    for (task, (regular, extra)) in summary.tasks.iter().zip(&p.pairs) {
        eprintln!("  {:<14} {regular} regular + {extra} final pairs", task.name());
    }
    eprintln!(
        "{} episodes ({} kept), {} steps, {} messages in {:.1} s → {}",
        p.episodes,
        p.kept,
        p.steps,
        summary.messages,
        summary.seconds,
        args.out.display()
    );
    println!(
        "expert episodes={} kept={} steps={} messages={} seconds={:.1}",
        p.episodes, p.kept, p.steps, summary.messages, summary.seconds
    );
    Ok(summary)
}
