//! The learner's parameters (node name `learner`) and the run settings built from them.
//!
//! One list, [`param_specs`], serves the `learner_node` executable, `lfgp learn`, the
//! in-process `lfgp launch` and `--help`; its defaults are the original code's settings
//! (`rl_sandbox/examples/lfgp/run_lfgp.py`, its evaluation protocol included), and `params/<task>_<method>.yaml` override what differs per experiment.

use anyhow::{Result, anyhow, bail};
use lfgp_learner::bc::BcConfig;
use lfgp_learner::trainer::{Method, OnlineConfig};
use lfgp_learner::{LearnerConfig, NetworkSizes};
use lfgp_policy::schedulers::SchedulerKind;
use lfgp_runtime::{ParamSpec, Params};
use lfgp_sim::Task;
use lfgp_sim::tasks::task_list;
use std::path::PathBuf;

/// The learner's parameters.
pub fn param_specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::string("method", "lfgp", "what to train").choices(&Method::NAMES),
        ParamSpec::string("main_task", "stack", "main task; LfGP and multitask BC learn its whole task list")
            .choices(&lfgp_core::tasks::main_task_names()),
        ParamSpec::bool(
            "auxiliary_tasks",
            true,
            "multitask methods: learn the main task's whole list (the paper); false: the main task alone with the same networks (one head, one discriminator logit; needs scheduler fixed)",
        ),
        ParamSpec::string("scheduler", "wrs_hc", "LfGP's intention scheduler (the policy nodes run it; in process, the launch does)")
            .choices(&SchedulerKind::NAMES),
        ParamSpec::int("seed", 0, "seed of the networks, the update noise and, in process, the environment").range(0.0, 9.0e15),
        ParamSpec::int("hidden", 256, "hidden units of the actor-critic (trunk and heads)").range(1.0, 65536.0),
        ParamSpec::bool(
            "shared_trunk",
            true,
            "LfGP and multitask BC: the heads read a trunk shared by all tasks (the paper); false: every task has DAC's separate policy and Q networks",
        ),
        ParamSpec::int("disc_hidden", 256, "hidden units of the discriminator").range(1.0, 65536.0),
        ParamSpec::int("batch_size", 256, "rows of every batch").range(1.0, 1.0e7),
        ParamSpec::int("buffer_warmup", 25_000, "env steps before the first update").range(0.0, 9.0e15),
        ParamSpec::int(
            "exploration_steps",
            50_000,
            "env steps of uniform random actions at the start (the policy nodes' exploration_steps)",
        )
        .range(0.0, 9.0e15),
        ParamSpec::double("updates_per_step", 1.0, "updates owed per env step after the warm-up (update-to-data ratio)").range(0.0, 1000.0),
        ParamSpec::int("replay_capacity", 4_000_000, "replay buffer capacity in transitions (no overwrite)").range(1.0, 4.0e9),
        ParamSpec::int("total_env_steps", 2_000_000, "env steps of the whole run (2M; 4M for insert); BC: updates").range(1.0, 9.0e15),
        ParamSpec::int(
            "bc_updates",
            0,
            "BC methods: updates of the run; 0: total_env_steps (so one file can give LfGP and BC different lengths)",
        )
        .range(0.0, 9.0e15),
        ParamSpec::int("episode_steps", 360, "control steps per training episode").range(1.0, 1.0e6),
        ParamSpec::int("eval_every_steps", 100_000, "env steps (BC: updates) between evaluations; 0 = only at the end").range(0.0, 9.0e15),
        ParamSpec::int("eval_episodes", 50, "deterministic evaluation episodes per task").range(0.0, 1.0e6),
        ParamSpec::int("eval_episode_steps", 360, "longest evaluation episode (it ends at the first success)").range(1.0, 1.0e6),
        ParamSpec::int("eval_threads", 1, "threads of the in-process evaluation actor").range(1.0, 256.0),
        ParamSpec::int("publish_every_updates", 200, "updates between policy_checkpoint messages").range(1.0, 9.0e15),
        ParamSpec::int("checkpoint_every_updates", 10_000, "updates between run checkpoints on disk (0: only at the end)")
            .range(0.0, 9.0e15),
        ParamSpec::string_array("expert_bags", &[], "demonstration bags; empty: collect them with the scripted experts first"),
        ParamSpec::int(
            "expert_pairs_per_task",
            800,
            "regular expert pairs per task, collected and read; DAC and BC read the task list's length times this of the main task",
        )
        .range(1.0, 1.0e9),
        ParamSpec::int(
            "expert_extra_final_pairs",
            200,
            "extra final expert pairs per task, collected and read; DAC and BC read the task list's length times this of the main task",
        )
        .range(0.0, 1.0e9),
        ParamSpec::double("policy_lr", 1e-5, "policy heads' AdamW learning rate").range(0.0, 10.0),
        ParamSpec::double("critic_lr", 3e-4, "Q heads' and trunk's AdamW learning rate").range(0.0, 10.0),
        ParamSpec::double("alpha_lr", 3e-4, "temperatures' Adam learning rate").range(0.0, 10.0),
        ParamSpec::double("disc_lr", 3e-4, "discriminator's AdamW learning rate").range(0.0, 10.0),
        ParamSpec::double("weight_decay", 1e-2, "AdamW weight decay of the policy, critic and discriminator").range(0.0, 10.0),
        ParamSpec::double("tau", 1e-4, "Polyak rate of the target critic").range(0.0, 1.0),
        ParamSpec::double("gamma", 0.99, "discount").range(0.0, 1.0),
        ParamSpec::double("initial_alpha", 0.01, "initial temperature of every task").range(1e-12, 1.0e6),
        ParamSpec::double("gp_lambda", 10.0, "gradient-penalty weight").range(0.0, 1.0e6),
        ParamSpec::double(
            "grad_clip",
            10.0,
            "global L2 norm each SAC parameter group's gradient (critic with trunk, policy, temperatures) is clipped to; 0: no clipping",
        )
        .range(0.0, 1.0e12),
        ParamSpec::double(
            "reward_clip",
            0.0,
            "clip the rewards (discriminator logits) to plus or minus this; 0: no clipping, as the reference",
        )
        .range(0.0, 1.0e6),
        ParamSpec::double(
            "expert_noise",
            lfgp_expert::DEFAULT_NOISE as f64,
            "scripted collection: standard deviation of the Gaussian noise on the experts' actions",
        )
        .range(0.0, 2.0),
        ParamSpec::double(
            "expert_final_proportion",
            0.95,
            "share of each discriminator expert batch drawn from the final (success) transitions",
        )
        .range(0.0, 1.0),
        ParamSpec::string(
            "expert_sampling",
            "final_biased",
            "discriminator expert rows: final_biased (expert_final_proportion of them from final transitions, the reference) or uniform over each task's buffer (the paper's expert-sampling ablation)",
        )
        .choices(&["final_biased", "uniform"]),
        ParamSpec::int(
            "expert_subsample_every",
            1,
            "read every n-th step of each demonstration and its last (the paper's every-20th ablation); 1: every step",
        )
        .range(1.0, 1.0e6),
        ParamSpec::double("expert_sac_rate", 0.1, "initial share of expert rows in each SAC batch (it decays by 0.99999 per update)")
            .range(0.0, 1.0),
        ParamSpec::bool(
            "normalize_obs",
            false,
            "normalise observations by the expert data's mean and spread before every network (not in the reference)",
        ),
        ParamSpec::double("bc_lr", 1e-5, "BC learning rate (AdamW)").range(0.0, 10.0),
        ParamSpec::int("bc_patience", 100, "BC with early stopping: epochs without improvement").range(1.0, 1.0e9),
        ParamSpec::string("out_dir", "runs/experiment", "where checkpoints, eval.csv and the curves go"),
        ParamSpec::string_array("actors", &[], "namespaces of the actors to learn from (e.g. /actor_1); empty: this node's own namespace"),
        ParamSpec::int("threads", 1, "CPU threads of the updates").range(1.0, 256.0),
        ParamSpec::string("device", "cpu", "cpu, or cuda / cuda:N with the cuda feature"),
    ]
}

/// The update hyperparameters from the parameters (defaults: `run_lfgp.py`'s).
fn learner_config(p: &Params) -> LearnerConfig {
    use lfgp_learner::AdamConfig;
    let wd = p.double("weight_decay");
    let d = LearnerConfig::default();
    // The reference clips every group at 10; the discriminator is never clipped.
    let clip = |c: AdamConfig| match p.double("grad_clip") {
        x if x > 0.0 => c.clipped(x),
        _ => c,
    };
    LearnerConfig {
        sac: lfgp_learner::SacConfig {
            gamma: p.double("gamma"),
            tau: p.double("tau"),
            initial_alpha: p.double("initial_alpha"),
            policy_optimizer: clip(AdamConfig::adamw(p.double("policy_lr"), wd)),
            critic_optimizer: clip(AdamConfig::adamw(p.double("critic_lr"), wd)),
            alpha_optimizer: clip(AdamConfig::adam(p.double("alpha_lr"), 0.0)),
            ..d.sac
        },
        disc_optimizer: AdamConfig::adamw(p.double("disc_lr"), wd),
        gp_lambda: p.double("gp_lambda"),
        reward_clip: p.double("reward_clip"),
    }
}

/// Everything a run needs, checked.
#[derive(Clone, Debug)]
pub struct RunSettings {
    /// What is trained.
    pub method: Method,
    /// The main task.
    pub main: Task,
    /// The learned tasks (main task's list for multitask methods unless `auxiliary_tasks` is
    /// false, else the main task alone).
    pub tasks: Vec<Task>,
    /// Index of the main task in `tasks`.
    pub main_index: usize,
    /// LfGP's scheduler.
    pub scheduler: SchedulerKind,
    /// Seed.
    pub seed: u64,
    /// Online trainer settings (LfGP, DAC).
    pub online: OnlineConfig,
    /// BC settings.
    pub bc: BcConfig,
    /// Early stopping patience.
    pub bc_patience: usize,
    /// Uniform exploration steps.
    pub exploration_steps: u64,
    /// Env steps of the run (updates for BC).
    pub total_env_steps: u64,
    /// Steps per training episode.
    pub episode_steps: u32,
    /// Evaluation cadence (env steps; BC: updates); 0 = only at the end.
    pub eval_every: u64,
    /// Evaluation episodes per task.
    pub eval_episodes: u32,
    /// Longest evaluation episode.
    pub eval_episode_steps: u32,
    /// Evaluation threads.
    pub eval_threads: usize,
    /// Updates between published actors.
    pub publish_every_updates: u64,
    /// Updates between run checkpoints.
    pub checkpoint_every_updates: u64,
    /// Expert bags (empty: collect).
    pub expert_bags: Vec<PathBuf>,
    /// Scripted collection sizes.
    pub expert_pairs_per_task: usize,
    /// Scripted collection extra final pairs.
    pub expert_extra_final_pairs: usize,
    /// Scripted collection action noise (standard deviation).
    pub expert_noise: f32,
    /// Every n-th step of each demonstration is read (and its last); 1: all.
    pub expert_subsample_every: usize,
    /// Output directory.
    pub out_dir: PathBuf,
    /// Actor namespaces (empty: own).
    pub actors: Vec<String>,
    /// Update threads.
    pub threads: usize,
    /// Device name.
    pub device: String,
}

impl RunSettings {
    /// Reads and checks the parameters.
    pub fn from_params(p: &Params) -> Result<RunSettings> {
        let method = Method::parse(&p.string("method")).map_err(|e| anyhow!("{e}"))?;
        let main = Task::from_name(&p.string("main_task")).ok_or_else(|| anyhow!("unknown main_task {:?}", p.string("main_task")))?;
        let scheduler: SchedulerKind = p.string("scheduler").parse().map_err(|e| anyhow!("{e}"))?;
        let (tasks, main_index) = if method.multitask() && p.bool("auxiliary_tasks") {
            let list = task_list(main);
            let i = list.iter().position(|&t| t == main).expect("a task list holds its main task");
            (list, i)
        } else {
            // Every scheduler but the fixed one draws intentions from the whole list, which a
            // learner of the main task alone has no heads for.
            if method == Method::Lfgp && scheduler != SchedulerKind::Fixed {
                bail!(
                    "auxiliary_tasks false leaves LfGP one intention, the main task's: it needs scheduler fixed, not {}",
                    scheduler.name()
                );
            }
            (vec![main], 0)
        };
        let u = |name: &str| p.int(name).max(0) as u64;
        let batch_size = u("batch_size") as usize;
        let sizes = NetworkSizes {
            hidden: u("hidden") as usize,
            disc_hidden: u("disc_hidden") as usize,
            tasks: tasks.len(),
            shared_trunk: p.bool("shared_trunk"),
            ..NetworkSizes::default()
        };
        let online = OnlineConfig {
            sizes,
            learner: learner_config(p),
            main_index,
            batch_size,
            buffer_warmup: u("buffer_warmup"),
            updates_per_step: p.double("updates_per_step"),
            replay_capacity: u("replay_capacity") as usize,
            final_proportion: p.double("expert_final_proportion"),
            uniform_expert_sampling: p.string("expert_sampling") == "uniform",
            expert_rate: p.double("expert_sac_rate"),
            normalize_obs: p.bool("normalize_obs"),
            seed: u("seed"),
        };
        let total_env_steps = match u("bc_updates") {
            n if n > 0 && !method.online() => n,
            _ => u("total_env_steps"),
        };
        let eval_every = u("eval_every_steps");
        let bc = BcConfig { batch_size, lr: p.double("bc_lr"), total_updates: total_env_steps, eval_every, ..BcConfig::default() };
        let episode_steps = u("episode_steps") as u32;
        if method.online() && total_env_steps < online.buffer_warmup {
            log::warn!("total_env_steps {total_env_steps} ends before buffer_warmup {}: no update will run", online.buffer_warmup);
        }
        let device = p.string("device");
        if device != "cpu" && !device.starts_with("cuda") {
            bail!("device must be cpu, cuda or cuda:N, not {device:?}");
        }
        Ok(RunSettings {
            method,
            main,
            tasks,
            main_index,
            scheduler,
            seed: u("seed"),
            online,
            bc,
            bc_patience: u("bc_patience") as usize,
            exploration_steps: u("exploration_steps"),
            total_env_steps,
            episode_steps,
            eval_every,
            eval_episodes: u("eval_episodes") as u32,
            eval_episode_steps: u("eval_episode_steps") as u32,
            eval_threads: u("eval_threads") as usize,
            publish_every_updates: u("publish_every_updates"),
            checkpoint_every_updates: u("checkpoint_every_updates"),
            expert_bags: p.string_array("expert_bags").into_iter().map(PathBuf::from).collect(),
            expert_pairs_per_task: u("expert_pairs_per_task") as usize,
            expert_extra_final_pairs: u("expert_extra_final_pairs") as usize,
            expert_noise: p.double("expert_noise") as f32,
            expert_subsample_every: u("expert_subsample_every").max(1) as usize,
            out_dir: PathBuf::from(p.string("out_dir")),
            actors: p.string_array("actors"),
            threads: u("threads") as usize,
            device,
        })
    }

    /// Task names in learning order.
    pub fn task_names(&self) -> Vec<String> {
        self.tasks.iter().map(|t| t.name().to_string()).collect()
    }

    /// Whether evaluation is due after `done` of `total` units, given the last one at `last`.
    pub fn eval_due(&self, done: u64, last: u64) -> bool {
        (self.eval_every > 0 && done >= last + self.eval_every) || (done >= self.total_env_steps && last < done)
    }
}
