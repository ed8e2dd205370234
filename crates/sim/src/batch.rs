//! N environments stepped in parallel on a fixed number of threads: the same code a learner's
//! vectorised actors use. Each environment is independent and deterministic, so a batch gives
//! the same trajectories whatever the thread count.
//!
//! A control step takes about 0.4 ms, so the hand-off between threads must cost far less: the
//! environments are split into one group per thread, the calling thread steps the first group
//! itself, and each other group lives on a persistent worker that spins briefly for the next job
//! before it parks. (A general-purpose pool put the caller to sleep and woke workers through the
//! kernel at every step, which cost a fifth of the throughput on 2 cores.)

use crate::env::{EnvConfig, PlayEnv, ResetVariant, StepResult};
use crate::robot::PandaModel;
use crate::{OBS_DIM, Result};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker spins for the next job before it parks.
const SPIN: Duration = Duration::from_micros(200);

enum Job {
    Step(Vec<[f32; 4]>),
    Reset(Vec<u64>, ResetVariant),
}

enum Output {
    Step(Vec<Result<StepResult>>),
    Reset(Vec<[f32; OBS_DIM]>),
}

#[derive(Default)]
struct Slot {
    posted: AtomicU64,
    finished: AtomicU64,
    quit: AtomicBool,
    job: Mutex<Option<Job>>,
    output: Mutex<Option<Output>>,
}

struct Worker {
    slot: Arc<Slot>,
    thread: Option<JoinHandle<()>>,
    len: usize,
}

fn run_job(envs: &mut [PlayEnv], job: Job) -> Output {
    match job {
        Job::Step(actions) => Output::Step(envs.iter_mut().zip(actions).map(|(env, a)| env.step(a)).collect()),
        Job::Reset(seeds, variant) => Output::Reset(envs.iter_mut().zip(seeds).map(|(env, s)| env.reset(s, variant)).collect()),
    }
}

fn worker_loop(mut envs: Vec<PlayEnv>, slot: Arc<Slot>) {
    let mut seen = 0u64;
    loop {
        let idle_since = Instant::now();
        while slot.posted.load(Ordering::Acquire) == seen {
            if slot.quit.load(Ordering::Acquire) {
                return;
            }
            if idle_since.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                std::thread::park_timeout(Duration::from_millis(50));
            }
        }
        seen = slot.posted.load(Ordering::Acquire);
        let job = slot.job.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(job) = job {
            let out = run_job(&mut envs, job);
            *slot.output.lock().unwrap_or_else(|e| e.into_inner()) = Some(out);
        }
        slot.finished.store(seen, Ordering::Release);
    }
}

/// A batch of environments over a fixed set of threads.
pub struct BatchEnv {
    local: Vec<PlayEnv>,
    workers: Vec<Worker>,
    generation: u64,
    len: usize,
}

impl BatchEnv {
    /// `n` environments reset with seeds `seed, seed + 1, …`, stepped on `threads` threads
    /// (the caller's plus `threads − 1` workers).
    pub fn new(cfg: EnvConfig, n: usize, threads: usize, seed: u64) -> Result<BatchEnv> {
        let model = Arc::new(PandaModel::load()?);
        let threads = threads.clamp(1, n.max(1));
        let mut groups: Vec<Vec<PlayEnv>> = (0..threads).map(|_| Vec::new()).collect();
        for i in 0..n {
            // Contiguous groups, so environment i keeps its index in every result.
            groups[i * threads / n.max(1)].push(PlayEnv::with_model(cfg.clone(), model.clone(), seed + i as u64));
        }
        let mut groups = groups.into_iter();
        let local = groups.next().unwrap_or_default();
        let mut workers = Vec::new();
        for (k, envs) in groups.enumerate() {
            let slot = Arc::new(Slot::default());
            let len = envs.len();
            let worker_slot = slot.clone();
            let thread = std::thread::Builder::new()
                .name(format!("lfgp-sim-{}", k + 1))
                .spawn(move || worker_loop(envs, worker_slot))
                .map_err(|e| crate::SimError::Thread(e.to_string()))?;
            workers.push(Worker { slot, thread: Some(thread), len });
        }
        Ok(BatchEnv { local, workers, generation: 0, len: n })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Threads stepping the batch (including the caller's).
    pub fn threads(&self) -> usize {
        1 + self.workers.len()
    }

    fn dispatch(&mut self, mut jobs: Vec<Job>, local_job: Job) -> (Output, Vec<Output>) {
        self.generation += 1;
        for (worker, job) in self.workers.iter().zip(jobs.drain(..)) {
            *worker.slot.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(job);
            worker.slot.posted.store(self.generation, Ordering::Release);
            if let Some(t) = &worker.thread {
                t.thread().unpark();
            }
        }
        let local = run_job(&mut self.local, local_job);
        let mut outputs = Vec::with_capacity(self.workers.len());
        for worker in &self.workers {
            while worker.slot.finished.load(Ordering::Acquire) != self.generation {
                std::hint::spin_loop();
            }
            outputs.push(worker.slot.output.lock().unwrap_or_else(|e| e.into_inner()).take().expect("a finished job leaves its output"));
        }
        (local, outputs)
    }

    fn split<T: Clone>(&self, items: &[T]) -> (Vec<T>, Vec<Vec<T>>) {
        let mut rest = items;
        let (local, tail) = rest.split_at(self.local.len().min(rest.len()));
        rest = tail;
        let per_worker = self
            .workers
            .iter()
            .map(|w| {
                let (head, tail) = rest.split_at(w.len.min(rest.len()));
                rest = tail;
                head.to_vec()
            })
            .collect();
        (local.to_vec(), per_worker)
    }

    /// Resets every environment, environment `i` with `seeds[i]`.
    pub fn reset(&mut self, seeds: &[u64], variant: ResetVariant) -> Vec<[f32; OBS_DIM]> {
        let (local, per_worker) = self.split(seeds);
        let jobs = per_worker.into_iter().map(|s| Job::Reset(s, variant)).collect();
        let (local, outputs) = self.dispatch(jobs, Job::Reset(local, variant));
        std::iter::once(local)
            .chain(outputs)
            .flat_map(|o| match o {
                Output::Reset(obs) => obs,
                Output::Step(_) => unreachable!("a reset job answers with observations"),
            })
            .collect()
    }

    /// Steps environment `i` with `actions[i]`, all in parallel.
    pub fn step(&mut self, actions: &[[f32; 4]]) -> Vec<Result<StepResult>> {
        let (local, per_worker) = self.split(actions);
        let jobs = per_worker.into_iter().map(Job::Step).collect();
        let (local, outputs) = self.dispatch(jobs, Job::Step(local));
        std::iter::once(local)
            .chain(outputs)
            .flat_map(|o| match o {
                Output::Step(results) => results,
                Output::Reset(_) => unreachable!("a step job answers with step results"),
            })
            .collect()
    }
}

impl Drop for BatchEnv {
    fn drop(&mut self) {
        for worker in &mut self.workers {
            worker.slot.quit.store(true, Ordering::Release);
            if let Some(t) = worker.thread.take() {
                t.thread().unpark();
                let _ = t.join();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_match_single_environments_whatever_the_thread_count() {
        let cfg = EnvConfig::default();
        let actions: Vec<[f32; 4]> = (0..3).map(|i| [0.5 - i as f32 * 0.4, 0.3, -0.6, if i == 1 { 1.0 } else { -1.0 }]).collect();
        let mut one = BatchEnv::new(cfg.clone(), 3, 1, 40).unwrap();
        let mut two = BatchEnv::new(cfg.clone(), 3, 2, 40).unwrap();
        let mut three = BatchEnv::new(cfg.clone(), 3, 3, 40).unwrap();
        assert_eq!((one.threads(), two.threads(), three.threads()), (1, 2, 3));
        let mut last = Vec::new();
        for _ in 0..10 {
            let a: Vec<_> = one.step(&actions).into_iter().map(|r| r.unwrap().observation).collect();
            let b: Vec<_> = two.step(&actions).into_iter().map(|r| r.unwrap().observation).collect();
            let c: Vec<_> = three.step(&actions).into_iter().map(|r| r.unwrap().observation).collect();
            assert_eq!(a, b);
            assert_eq!(a, c);
            last = a;
        }
        let mut single = PlayEnv::new(cfg, 41).unwrap();
        for _ in 0..10 {
            single.step(actions[1]).unwrap();
        }
        assert_eq!(single.observation(), &last[1], "environment 1 of the batch is seed 41");
        let results = two.step(&[[f32::NAN, 0.0, 0.0, 0.0], [0.0; 4], [0.0; 4]]);
        assert!(results[0].is_err() && results[1].is_ok() && results[2].is_ok());
        let obs = two.reset(&[5, 6, 7], ResetVariant::Default);
        assert_eq!(obs[2], PlayEnv::new(EnvConfig::default(), 7).unwrap().observation().to_owned());
    }
}
