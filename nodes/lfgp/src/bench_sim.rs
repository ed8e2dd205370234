//! `lfgp bench sim`: control steps per second of the play environment with everything a step
//! does (IK, physics, full observation, success rules and rewards of every task), on one core,
//! and the speed-up of the vectorised batch on several threads. Episodes are 360 steps of
//! piecewise-constant random actions (like the uniform exploration phase), resets included.

use anyhow::Result;
use lfgp_sim::batch::BatchEnv;
use lfgp_sim::{EPISODE_STEPS, EnvConfig, ResetVariant};
use std::process::ExitCode;
use std::time::Instant;

/// Options of `lfgp bench sim`.
#[derive(Debug, clap::Args)]
pub struct SimBenchArgs {
    /// Control steps per environment in each measurement.
    #[arg(long, default_value_t = 3600)]
    steps: u32,
    /// Threads of the batch measurement.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Environments of the batch measurement (several per thread even out their uneven steps).
    #[arg(long, default_value_t = 8)]
    batch_envs: usize,
}

struct Actions(u64);

impl Actions {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// Runs `envs` environments on `threads` threads; returns control steps per second (all envs).
fn measure(envs: usize, threads: usize, steps: u32) -> Result<f64> {
    let mut batch = BatchEnv::new(EnvConfig::default(), envs, threads, 1)?;
    let mut rng = Actions(7);
    let mut actions = vec![[0.0f32; 4]; envs];
    let start = Instant::now();
    for k in 0..steps {
        if k % 10 == 0 {
            for a in actions.iter_mut() {
                *a = [rng.next(), rng.next(), rng.next(), rng.next()];
            }
        }
        for r in batch.step(&actions) {
            r?;
        }
        if (k + 1) % EPISODE_STEPS == 0 {
            let seeds: Vec<u64> = (0..envs as u64).map(|i| (k as u64 + 1) * 100 + i).collect();
            batch.reset(&seeds, ResetVariant::Default);
        }
    }
    Ok((envs as u64 * steps as u64) as f64 / start.elapsed().as_secs_f64())
}

/// Entry point of the subcommand.
pub fn run(args: SimBenchArgs) -> Result<ExitCode> {
    let single = measure(1, 1, args.steps)?;
    eprintln!("1 environment on 1 thread: {single:.0} control steps/s");
    let batch = measure(args.batch_envs, args.threads, args.steps / (args.batch_envs / args.threads).max(1) as u32)?;
    let speedup = batch / single;
    eprintln!("{} environments on {} threads: {batch:.0} control steps/s ({speedup:.2}x)", args.batch_envs, args.threads);
    println!(
        "sim steps_per_s={single:.0} envs=1 threads=1 batch_steps_per_s={batch:.0} batch_envs={} batch_threads={} speedup={speedup:.2}",
        args.batch_envs, args.threads
    );
    Ok(ExitCode::SUCCESS)
}
