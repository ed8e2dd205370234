//! `lfgp bench learner`: full learner updates per second at the paper's size (batch 256, 6 tasks,
//! 256 units, discriminator with gradient penalty) or the sizes given, on the CPU at one thread by
//! default (or on CUDA), and with `--vs-torch` the same update in PyTorch (bench/torch_learner.py,
//! embedded in the binary) run back to back, rounds alternating, reported as the ratio
//! candle / PyTorch. Every run also prints its distance to the machine's limit: the update's
//! matmul work counted from the layer sizes ([`lfgp_learner::cost`]), the rate achieved, and a
//! fixed reference timed in the same run (a 256×256×256 f32 matrix product on the same threads).

use anyhow::{Context, Result, bail};
use candle_core::{DType, Device, Tensor};
use lfgp_learner::{DiscBatch, Learner, LearnerConfig, LearnerNetworks, NetworkSizes, SacBatch};
use lfgp_policy::Noise;
use std::process::ExitCode;
use std::time::Instant;

/// The PyTorch reference of the same update.
const TORCH_SCRIPT: &str = include_str!("../../../bench/torch_learner.py");
/// Where `--vs-torch` looks for a python with torch unless `LFGP_TORCH_PYTHON` is set.
const DEFAULT_TORCH_PYTHON: &str = ".venv-torch/bin/python";

/// Options of `lfgp bench learner`.
#[derive(Debug, clap::Args)]
#[command(after_help = "With --vs-torch, the python comes from $LFGP_TORCH_PYTHON, or else .venv-torch/bin/python \
under the current directory; make one with `python3 -m venv .venv-torch && .venv-torch/bin/pip install torch`. \
Run a release build (`cargo run --release -p lfgp -- bench learner`).")]
pub struct LearnerBenchArgs {
    /// Which update: `lfgp` (6 tasks, shared trunk), `dac` (one task, separate networks) or `bc`
    /// (multitask behavioural cloning, 6 tasks).
    #[arg(long, value_enum, default_value_t = Method::Lfgp)]
    method: Method,
    /// Also time the PyTorch reference of the same update and print vs_torch = candle / torch.
    #[arg(long)]
    vs_torch: bool,
    /// CPU threads for both frameworks (PyTorch's intra-op threads; candle's update cuts its
    /// batches into that many row parts, see `lfgp_learner::parallel`). Above 1, each round also times one
    /// thread against this many, update by update in alternation, and the last line adds
    /// one_thread_updates_per_s, vs_one_thread (the median over rounds of the median ratio of
    /// adjacent updates) and core_scaling (what independent work gains from the cores here).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed updates per round (the median is reported).
    #[arg(long, default_value_t = 20)]
    updates: usize,
    /// Untimed updates before each round.
    #[arg(long, default_value_t = 3)]
    warmup: usize,
    /// Rounds; with --vs-torch they alternate candle, torch, candle, torch, ...
    #[arg(long, default_value_t = 2)]
    rounds: usize,
    /// Batch rows of the SAC batch and of every discriminator batch.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Hidden width of the actor-critic (trunk, heads; DAC's networks).
    #[arg(long, default_value_t = 256)]
    hidden: usize,
    /// Hidden width of the discriminator.
    #[arg(long, default_value_t = 256)]
    disc_hidden: usize,
    /// `cpu`, or `cuda` / `cuda:N` (a build with `--features cuda`).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Hold a replay buffer of this many transitions (360-step episodes of random observations)
    /// while timing, so `peak_rss_mb` shows the learner's memory with its replay (the paper's
    /// capacity: 4000000).
    #[arg(long, default_value_t = 0)]
    replay: usize,
}

/// A replay buffer of `transitions` random transitions in 360-step episodes.
fn filled_replay(transitions: usize) -> Result<lfgp_learner::replay::ReplayBuffer> {
    let mut replay = lfgp_learner::replay::ReplayBuffer::new(transitions.max(1))?;
    let mut g = Noise::from_seed(11);
    let dim = lfgp_core::OBS_DIM;
    let mut obs = g.normal(dim, DType::F32, &Device::Cpu)?.to_vec1::<f32>()?;
    let action = [0.1f32, -0.2, 0.3, 1.0];
    for k in 0..transitions {
        // A cheap next state: the same random vector shifted, new at every episode start.
        let mut next = obs.clone();
        next.rotate_left(1);
        replay.push(&obs, &action, &next)?;
        obs = next;
        if (k + 1) % lfgp_core::EPISODE_STEPS as usize == 0 {
            replay.end_episode(0);
            obs = g.normal(dim, DType::F32, &Device::Cpu)?.to_vec1::<f32>()?;
        }
    }
    Ok(replay)
}

/// The process's peak resident memory (VmHWM) in MB, where the system tells it.
fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

impl LearnerBenchArgs {
    fn device(&self) -> Result<Device> {
        let ordinal = match self.device.as_str() {
            "cpu" => None,
            "cuda" => Some(0),
            other => match other.strip_prefix("cuda:").and_then(|i| i.parse().ok()) {
                Some(i) => Some(i),
                None => bail!("--device must be cpu, cuda or cuda:N, not {other:?}"),
            },
        };
        lfgp_policy::select_device(ordinal).with_context(|| format!("cannot open device {}", self.device))
    }

    fn sizes(&self, tasks: usize) -> NetworkSizes {
        NetworkSizes { tasks, hidden: self.hidden, disc_hidden: self.disc_hidden, ..NetworkSizes::default() }
    }

    /// Multiply-adds of one update of the measured method.
    fn multiply_adds(&self) -> u64 {
        use lfgp_learner::cost;
        match self.method {
            Method::Lfgp => cost::lfgp_update_multiply_adds(&self.sizes(6), self.batch),
            Method::Dac => cost::dac_update_multiply_adds(&self.sizes(1), self.batch),
            Method::Bc => cost::multitask_bc_update_multiply_adds(&self.sizes(6), self.batch),
        }
    }
}

/// The update measured.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Method {
    /// LfGP: multitask discriminator step + SAC-X step over 6 tasks.
    Lfgp,
    /// DAC: single-task discriminator step + SAC step with separate networks.
    Dac,
    /// Multitask BC: one MSE step over 6 tasks' expert batches (trunk + policy heads).
    Bc,
}

impl Method {
    fn name(self) -> &'static str {
        match self {
            Method::Lfgp => "lfgp",
            Method::Dac => "dac",
            Method::Bc => "bc",
        }
    }
}

fn random_batches(sizes: &NetworkSizes, tasks: usize, rows: usize, dev: &Device) -> Result<(SacBatch, DiscBatch)> {
    let mut g = Noise::from_seed(99);
    let obs = |g: &mut Noise| -> Result<Tensor> {
        let o = g.normal((rows, sizes.obs_dim - 1), DType::F32, dev)?;
        Ok(Tensor::cat(&[o, Tensor::zeros((rows, 1), DType::F32, dev)?], 1)?)
    };
    let act = |g: &mut Noise| -> Result<Tensor> { Ok(g.uniform((rows, sizes.action_dim), DType::F32, dev)?.affine(2.0, -1.0)?) };
    let sac = SacBatch { obs: obs(&mut g)?, action: act(&mut g)?, next_obs: obs(&mut g)? };
    let disc = DiscBatch {
        policy_obs: obs(&mut g)?,
        policy_action: act(&mut g)?,
        expert_obs: (0..tasks).map(|_| obs(&mut g)).collect::<Result<_>>()?,
        expert_action: (0..tasks).map(|_| act(&mut g)).collect::<Result<_>>()?,
    };
    Ok((sac, disc))
}

/// Median seconds per full update and per discriminator step alone, over `updates` timed
/// updates each.
fn time_candle<M: LearnerNetworks>(args: &LearnerBenchArgs, tasks: usize, dev: &Device) -> Result<(f64, f64)> {
    let sizes = args.sizes(tasks);
    let mut learner = Learner::<M>::new(sizes, LearnerConfig::default(), 0, DType::F32, dev)?;
    learner.set_threads(args.threads);
    let (sac, disc) = random_batches(&sizes, tasks, args.batch, dev)?;
    for _ in 0..args.warmup {
        learner.update(&sac, &disc)?;
    }
    dev.synchronize()?;
    let mut times = Vec::with_capacity(args.updates);
    for _ in 0..args.updates {
        let start = Instant::now();
        let m = learner.update(&sac, &disc)?;
        dev.synchronize()?;
        times.push(start.elapsed().as_secs_f64());
        if !m.sac.critic_loss.is_finite() {
            bail!("the critic loss became {}", m.sac.critic_loss);
        }
    }
    let mut disc_times = Vec::with_capacity(args.updates);
    for _ in 0..args.updates {
        let start = Instant::now();
        learner.update_discriminator(&disc)?;
        dev.synchronize()?;
        disc_times.push(start.elapsed().as_secs_f64());
    }
    Ok((median(&mut times), median(&mut disc_times)))
}

/// Seconds per update of a learner on `args.threads` threads and of the same learner on one
/// thread (one gemm thread too), timed update by update in alternation (`args.updates` pairs,
/// the order swapped every pair), so both see the same machine: on a shared virtual machine the
/// speed of one core moved by 2.5× within seconds. Returns (many, one), the times of each.
fn time_alternating<M: LearnerNetworks>(args: &LearnerBenchArgs, tasks: usize, dev: &Device) -> Result<(Vec<f64>, Vec<f64>)> {
    let sizes = args.sizes(tasks);
    let (sac, disc) = random_batches(&sizes, tasks, args.batch, dev)?;
    let mut many = Learner::<M>::new(sizes, LearnerConfig::default(), 0, DType::F32, dev)?;
    many.set_threads(args.threads);
    let mut one = Learner::<M>::new(sizes, LearnerConfig::default(), 0, DType::F32, dev)?;
    let timed = |learner: &mut Learner<M>, single: bool| -> Result<f64> {
        let start = Instant::now();
        if single {
            lfgp_policy::with_matmul_threads(1, || learner.update(&sac, &disc))?;
        } else {
            learner.update(&sac, &disc)?;
        }
        Ok(start.elapsed().as_secs_f64())
    };
    for _ in 0..args.warmup {
        timed(&mut many, false)?;
        timed(&mut one, true)?;
    }
    let (mut t_many, mut t_one) = (Vec::new(), Vec::new());
    for k in 0..args.updates {
        if k % 2 == 0 {
            t_many.push(timed(&mut many, false)?);
            t_one.push(timed(&mut one, true)?);
        } else {
            t_one.push(timed(&mut one, true)?);
            t_many.push(timed(&mut many, false)?);
        }
    }
    Ok((t_many, t_one))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Median seconds per multitask BC update (6 tasks, `batch` rows each, sampled from expert
/// buffers of random transitions).
fn time_bc(args: &LearnerBenchArgs, dev: &Device) -> Result<f64> {
    use lfgp_learner::bc::{BcConfig, BcLearner};
    use lfgp_learner::replay::{ExpertBuffer, ExpertBuffers, ReplayBuffer};
    let sizes = args.sizes(6);
    let mut g = Noise::from_seed(5);
    let mut buffers = Vec::new();
    for _ in 0..sizes.tasks {
        let mut buffer = ReplayBuffer::new(2000)?;
        for _ in 0..2000 {
            let obs = g.normal(sizes.obs_dim - 1, DType::F32, &Device::Cpu)?.to_vec1::<f32>()?;
            let next = g.normal(sizes.obs_dim - 1, DType::F32, &Device::Cpu)?.to_vec1::<f32>()?;
            let act = g.uniform(sizes.action_dim, DType::F32, &Device::Cpu)?.to_vec1::<f32>()?;
            buffer.push(&obs, &act, &next)?;
        }
        buffers.push(ExpertBuffer::new(buffer));
    }
    let experts = ExpertBuffers::new(buffers)?;
    let cfg = lfgp_policy::ActorCriticConfig { hidden: sizes.hidden, ..lfgp_policy::ActorCriticConfig::default() };
    let net = lfgp_policy::MultitaskActorCritic::new(cfg, g.rng(), DType::F32, dev)?;
    let mut learner = BcLearner::new(net, BcConfig { batch_size: args.batch, ..BcConfig::default() })?;
    for _ in 0..args.warmup {
        learner.update(&experts, g.rng())?;
    }
    dev.synchronize()?;
    let mut times = Vec::with_capacity(args.updates);
    for _ in 0..args.updates {
        let start = Instant::now();
        learner.update(&experts, g.rng())?;
        dev.synchronize()?;
        times.push(start.elapsed().as_secs_f64());
    }
    Ok(median(&mut times))
}

/// Side of the reference matrix product.
const PEAK_SIZE: usize = 256;

/// The reference rate (GFLOP/s) the update is measured against: the fastest of 100 timed
/// 256×256×256 f32 products (after 10 untimed), on the CPU through the same kernel and threads
/// as the networks' products ([`lfgp_policy::host_matmul`]), on CUDA through candle's matmul.
/// The fastest, not the median: each product takes about a millisecond, and on a shared
/// machine a median of such short runs moved by 2× between runs of the same binary, while the
/// fastest is the limit the machine shows when nothing interferes.
fn peak_gflops(dev: &Device) -> Result<f64> {
    let n = PEAK_SIZE;
    let flop = 2.0 * (n * n * n) as f64;
    let mut g = Noise::from_seed(7);
    let mut times = Vec::with_capacity(100);
    if dev.is_cpu() {
        let a = g.normal((n, n), DType::F32, &Device::Cpu)?.flatten_all()?.to_vec1::<f32>()?;
        let b = g.normal((n, n), DType::F32, &Device::Cpu)?.flatten_all()?.to_vec1::<f32>()?;
        let mut c = vec![0f32; n * n];
        let (am, bm) = (lfgp_policy::HostMat::new(&a, n, n)?, lfgp_policy::HostMat::new(&b, n, n)?);
        for round in 0..110 {
            let start = Instant::now();
            lfgp_policy::host_matmul(&mut c, false, am, bm)?;
            if round >= 10 {
                times.push(start.elapsed().as_secs_f64());
            }
        }
        std::hint::black_box(&c);
    } else {
        let a = g.normal((n, n), DType::F32, dev)?;
        let b = g.normal((n, n), DType::F32, dev)?;
        for round in 0..110 {
            dev.synchronize()?;
            let start = Instant::now();
            let c = a.matmul(&b)?;
            dev.synchronize()?;
            if round >= 10 {
                times.push(start.elapsed().as_secs_f64());
            }
            drop(c);
        }
    }
    Ok(flop / times.iter().copied().fold(f64::INFINITY, f64::min) / 1e9)
}

/// How much more arithmetic `threads` cores give than one: `threads` independent 256³ f32
/// products per round, one per thread (one gemm thread each), against the same products on one
/// thread, as total throughput (fastest of 5 rounds each). `threads` when every core is a core
/// of its own; about 1 when the cores share one physical core's arithmetic (virtual machines
/// whose vCPUs are hyper-threads of one core), in which case no update can run `threads`× faster.
fn core_scaling(threads: usize) -> Result<f64> {
    let n = PEAK_SIZE;
    let mut g = Noise::from_seed(8);
    let a = g.normal((n, n), DType::F32, &Device::Cpu)?.flatten_all()?.to_vec1::<f32>()?;
    let b = g.normal((n, n), DType::F32, &Device::Cpu)?.flatten_all()?.to_vec1::<f32>()?;
    let products = |count: usize| -> Result<()> {
        let (am, bm) = (lfgp_policy::HostMat::new(&a, n, n)?, lfgp_policy::HostMat::new(&b, n, n)?);
        let mut c = vec![0f32; n * n];
        lfgp_policy::with_matmul_threads(1, || (0..count).try_for_each(|_| lfgp_policy::host_matmul(&mut c, false, am, bm)))?;
        std::hint::black_box(&c);
        Ok(())
    };
    const PER_THREAD: usize = 40;
    let best = |run: &dyn Fn() -> Result<()>| -> Result<f64> {
        let mut fastest = f64::INFINITY;
        for _ in 0..5 {
            let start = Instant::now();
            run()?;
            fastest = fastest.min(start.elapsed().as_secs_f64());
        }
        Ok(fastest)
    };
    let one = best(&|| products(PER_THREAD))?;
    let many = best(&|| {
        std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads).map(|_| s.spawn(|| products(PER_THREAD))).collect();
            handles.into_iter().try_for_each(|h| h.join().map_err(|_| anyhow::anyhow!("a gemm thread panicked"))?)
        })
    })?;
    Ok(threads as f64 * one / many)
}

/// Runs the PyTorch reference once; returns its updates per second.
fn time_torch(args: &LearnerBenchArgs, script: &std::path::Path) -> Result<f64> {
    let python = std::env::var("LFGP_TORCH_PYTHON").unwrap_or_else(|_| DEFAULT_TORCH_PYTHON.to_string());
    let out = std::process::Command::new(&python)
        .arg(script)
        .args(["--method", args.method.name()])
        .args([
            "--threads",
            &args.threads.to_string(),
            "--updates",
            &args.updates.to_string(),
            "--warmup",
            &args.warmup.to_string(),
            "--batch",
            &args.batch.to_string(),
        ])
        .env("OMP_NUM_THREADS", args.threads.to_string())
        .env("MKL_NUM_THREADS", args.threads.to_string())
        .output()
        .with_context(|| format!("cannot run {python} (set LFGP_TORCH_PYTHON to a python that has torch; see --help)"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        bail!(
            "the PyTorch reference failed ({}) with {python}: {}{}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim(),
            if out.status.code() == Some(3) { " (set LFGP_TORCH_PYTHON; see --help)" } else { "" }
        );
    }
    let last = stdout.lines().last().unwrap_or_default();
    let value = last
        .split_whitespace()
        .find_map(|kv| kv.strip_prefix("updates_per_s="))
        .with_context(|| format!("unexpected output from the PyTorch reference: {last:?}"))?;
    Ok(value.parse()?)
}

/// Entry point of the subcommand.
pub fn run(args: LearnerBenchArgs) -> Result<ExitCode> {
    if args.threads == 0 || args.updates == 0 || args.rounds == 0 || args.batch == 0 || args.hidden == 0 || args.disc_hidden == 0 {
        bail!("--threads, --updates, --rounds, --batch, --hidden and --disc-hidden must be positive");
    }
    if args.vs_torch && (args.device != "cpu" || args.hidden != 256 || args.disc_hidden != 256) {
        bail!("--vs-torch compares the paper's sizes on the CPU: leave --device, --hidden and --disc-hidden at their defaults");
    }
    // candle sizes its rayon pool (matmul) and its own pool (large elementwise ops) from these on
    // first use; nothing in this process has touched candle yet.
    for (var, value) in lfgp_learner::parallel::thread_environment(args.threads) {
        // SAFETY: single-threaded here; no other thread reads the environment concurrently.
        unsafe { std::env::set_var(var, value) };
    }
    let script = std::env::temp_dir().join(format!("lfgp-torch-learner-{}.py", std::process::id()));
    if args.vs_torch {
        std::fs::write(&script, TORCH_SCRIPT).with_context(|| format!("writing {}", script.display()))?;
    }
    // Timings on a shared machine mean little without its load: print it with them.
    if let Ok(load) = std::fs::read_to_string("/proc/loadavg") {
        let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        println!("machine load_average={} cpus={cpus}", load.split_whitespace().take(3).collect::<Vec<_>>().join(","));
    }
    let dev = args.device()?;
    let replay = if args.replay > 0 { Some(filled_replay(args.replay)?) } else { None };
    let (mut candle_rates, mut torch_rates) = (Vec::new(), Vec::new());
    // On several threads, every round also times the update on one thread, alternating update by
    // update with the same update on every thread: on a shared machine the speed drifts by more
    // than the gain between runs minutes (or seconds) apart.
    let compare_one = args.threads > 1 && dev.is_cpu() && !matches!(args.method, Method::Bc);
    let (mut one_rates, mut ratios, mut scalings) = (Vec::new(), Vec::new(), Vec::new());
    for round in 1..=args.rounds {
        let (secs, disc_secs) = match args.method {
            Method::Lfgp => time_candle::<lfgp_policy::MultitaskActorCritic>(&args, 6, &dev)?,
            Method::Dac => time_candle::<lfgp_policy::DacNets>(&args, 1, &dev)?,
            Method::Bc => (time_bc(&args, &dev)?, f64::NAN),
        };
        let disc = if disc_secs.is_nan() { String::new() } else { format!(" discriminator_ms={:.2}", disc_secs * 1e3) };
        println!("candle round={round} median_ms={:.2}{disc} updates_per_s={:.3}", secs * 1e3, 1.0 / secs);
        candle_rates.push(1.0 / secs);
        if compare_one {
            let (mut many, mut one) = match args.method {
                Method::Lfgp => time_alternating::<lfgp_policy::MultitaskActorCritic>(&args, 6, &dev)?,
                _ => time_alternating::<lfgp_policy::DacNets>(&args, 1, &dev)?,
            };
            let mut pair_ratios: Vec<f64> = one.iter().zip(&many).map(|(o, m)| o / m).collect();
            let (many, one, ratio) = (median(&mut many), median(&mut one), median(&mut pair_ratios));
            let scaling = core_scaling(args.threads)?;
            println!(
                "alternating round={round} threads={} median_ms={:.2} threads=1 median_ms={:.2} vs_one_thread={ratio:.3} core_scaling={scaling:.2}",
                args.threads,
                many * 1e3,
                one * 1e3,
            );
            one_rates.push(1.0 / one);
            ratios.push(ratio);
            scalings.push(scaling);
        }
        if args.vs_torch {
            let rate = time_torch(&args, &script);
            if rate.is_err() {
                std::fs::remove_file(&script).ok();
            }
            let rate = rate?;
            println!("torch round={round} median_ms={:.2} updates_per_s={rate:.3}", 1e3 / rate);
            torch_rates.push(rate);
        }
    }
    std::fs::remove_file(&script).ok();
    let candle = median(&mut candle_rates);
    let peak = peak_gflops(&dev)?;
    let gflop = 2.0 * args.multiply_adds() as f64 / 1e9;
    let gflops = gflop * candle;
    let mut line = format!(
        "learner updates_per_s={candle:.3} method={} threads={} device={} batch={} hidden={} disc_hidden={} \
         gflop_per_update={gflop:.4} gflops={gflops:.2} peak_gflops={peak:.2} of_peak={:.3}",
        args.method.name(),
        args.threads,
        args.device,
        args.batch,
        args.hidden,
        args.disc_hidden,
        gflops / peak
    );
    if compare_one {
        line += &format!(
            " one_thread_updates_per_s={:.3} vs_one_thread={:.3} core_scaling={:.2}",
            median(&mut one_rates),
            median(&mut ratios),
            median(&mut scalings)
        );
    }
    if let Some(replay) = &replay {
        line += &format!(" replay_transitions={} replay_mb={:.1}", replay.len(), replay.allocated_bytes() as f64 / 1e6);
    }
    if let Some(rss) = peak_rss_mb() {
        line += &format!(" peak_rss_mb={rss:.1}");
    }
    if args.vs_torch {
        let torch = median(&mut torch_rates);
        line += &format!(" torch_updates_per_s={torch:.3} vs_torch={:.3}", candle / torch);
    }
    println!("{line}");
    Ok(ExitCode::SUCCESS)
}
