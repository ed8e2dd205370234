//! Updates on several threads: the batch's row parts run on their own threads and their
//! gradients are summed. The result equals the one-thread update up to the order of the sums
//! (checked in f64, every weight, optimizer moment and metric), is bit for bit the same from run
//! to run at a given thread count, and draws exactly the same noise.

use candle_core::{DType, Device};
use lfgp_learner::{DiscBatch, Learner, LearnerConfig, LearnerNetworks, NetworkSizes, SacBatch, UpdateMetrics};
use lfgp_policy::{DacNets, MultitaskActorCritic, multiply_adds_on_this_thread};

const SIZES: NetworkSizes = NetworkSizes { obs_dim: 6, action_dim: 2, hidden: 8, disc_hidden: 7, tasks: 3, shared_trunk: true };
/// Odd, so the parts differ in length.
const ROWS: usize = 7;
const UPDATES: u64 = 4;

fn batches(k: u64, tasks: usize) -> (SacBatch, DiscBatch) {
    crate::batches::batches(500 + k, SIZES, tasks, ROWS, 3, DType::F64)
}

/// Every checkpoint tensor (weights, targets, optimizer moments, temperatures) as f64, sorted
/// by name; the last update's metrics; the noise stream's state; the multiply-adds the calling
/// thread ran.
struct Outcome {
    tensors: Vec<(String, Vec<f64>)>,
    metrics: UpdateMetrics,
    noise: lfgp_policy::NoiseState,
    multiply_adds_here: u64,
}

fn run<M: LearnerNetworks>(tasks: usize, threads: usize) -> Outcome {
    let sizes = NetworkSizes { tasks, ..SIZES };
    let mut learner = Learner::<M>::new(sizes, LearnerConfig::default(), 9, DType::F64, &Device::Cpu).unwrap();
    learner.set_threads(threads);
    assert_eq!(learner.threads(), threads);
    let before = multiply_adds_on_this_thread();
    let mut metrics = UpdateMetrics::default();
    for k in 0..UPDATES {
        let (s, d) = batches(k, tasks);
        metrics = learner.update(&s, &d).unwrap();
    }
    let multiply_adds_here = multiply_adds_on_this_thread() - before;
    let mut tensors: Vec<(String, Vec<f64>)> =
        learner.checkpoint_tensors().into_iter().map(|(n, t)| (n, t.flatten_all().unwrap().to_vec1::<f64>().unwrap())).collect();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    Outcome { tensors, metrics, noise: learner.noise().state(), multiply_adds_here }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-3)
}

fn check<M: LearnerNetworks>(tasks: usize) {
    let one = run::<M>(tasks, 1);
    for threads in [2, 3] {
        let many = run::<M>(tasks, threads);
        assert_eq!(one.noise, many.noise, "the same noise is drawn on {threads} threads");
        assert_eq!(one.tensors.len(), many.tensors.len());
        for ((name, a), (name_b, b)) in one.tensors.iter().zip(&many.tensors) {
            assert_eq!(name, name_b);
            for (x, y) in a.iter().zip(b) {
                assert!(close(*x, *y), "{name} on {threads} threads: {y} vs {x} on one");
            }
        }
        for (x, y) in crate::batches::metrics(&one.metrics).iter().zip(crate::batches::metrics(&many.metrics)) {
            assert!(close(*x, y), "metric on {threads} threads: {y} vs {x}");
        }
        // The other parts' products ran on other threads.
        assert!(many.multiply_adds_here < one.multiply_adds_here * 3 / 4, "{threads} threads: the work stayed on the calling thread");
        // Bit for bit again on the same count.
        let again = run::<M>(tasks, threads);
        assert!(again.tensors == many.tensors, "{threads} threads: a second run differs");
        assert_eq!(crate::batches::metrics(&again.metrics), crate::batches::metrics(&many.metrics));
    }
    // The updates moved the weights (equal results of a frozen learner would prove nothing).
    let fresh = Learner::<M>::new(NetworkSizes { tasks, ..SIZES }, LearnerConfig::default(), 9, DType::F64, &Device::Cpu).unwrap();
    let moved = fresh.checkpoint_tensors().into_iter().filter(|(n, _)| n.starts_with("net/")).filter(|(n, t)| {
        let v = t.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        one.tensors.iter().find(|(m, _)| m == n).is_some_and(|(_, w)| *w != v)
    });
    assert!(moved.count() > 0);
}

#[test]
fn lfgp_update_on_several_threads_equals_one_thread() {
    check::<MultitaskActorCritic>(SIZES.tasks);
}

#[test]
fn dac_update_on_several_threads_equals_one_thread() {
    check::<DacNets>(1);
}
