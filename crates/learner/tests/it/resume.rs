//! Exact resume: on the CPU, N updates straight equal N/2 updates, save, load into a fresh
//! learner, N/2 more — bit for bit, for every tensor in the checkpoint and the RNG stream, on one
//! update thread and on two (the resumed learner runs on the same count).

use candle_core::{DType, Device, Tensor};
use lfgp_learner::{DacLearner, DiscBatch, Learner, LearnerConfig, LearnerNetworks, LfgpLearner, NetworkSizes, SacBatch};

const SIZES: NetworkSizes = NetworkSizes { obs_dim: 6, action_dim: 2, hidden: 8, disc_hidden: 7, tasks: 3, shared_trunk: true };

/// The batches of update `k`, with row 0 absorbing.
fn batches(k: u64, tasks: usize, rows: usize) -> (SacBatch, DiscBatch) {
    crate::batches::batches(1000 + k, SIZES, tasks, rows, 0, DType::F32)
}

fn snapshot<M: LearnerNetworks>(l: &Learner<M>) -> Vec<(String, Vec<u32>)> {
    let mut out: Vec<(String, Vec<u32>)> = l
        .checkpoint_tensors()
        .into_iter()
        .map(|(n, t)| (n, t.flatten_all().unwrap().to_vec1::<f32>().unwrap().into_iter().map(f32::to_bits).collect()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn run<M: LearnerNetworks>(tasks: usize, threads: usize) {
    const N: u64 = 6;
    let dev = Device::Cpu;
    let cfg = LearnerConfig::default();
    let sizes = NetworkSizes { tasks, ..SIZES };
    let mut straight = Learner::<M>::new(sizes, cfg, 42, DType::F32, &dev).unwrap();
    straight.set_threads(threads);
    straight.set_scheduler_state(b"{\"q\":[1,2]}".to_vec());
    for k in 0..N {
        let (s, d) = batches(k, tasks, 5);
        let m = straight.update(&s, &d).unwrap();
        assert!(m.sac.critic_loss.is_finite() && m.disc_bce.is_finite() && m.disc_gradient_penalty.is_finite());
    }

    let mut first = Learner::<M>::new(sizes, cfg, 42, DType::F32, &dev).unwrap();
    first.set_threads(threads);
    first.set_scheduler_state(b"{\"q\":[1,2]}".to_vec());
    for k in 0..N / 2 {
        let (s, d) = batches(k, tasks, 5);
        first.update(&s, &d).unwrap();
    }
    first.counters_mut().env_steps = 1234;
    let dir_scratch = lfgp_test_support::scratch("resume");
    let dir = dir_scratch.path().join("resume");
    first.save(&dir).unwrap();
    drop(first);
    let mut resumed = Learner::<M>::load(&dir, &dev).unwrap();
    resumed.set_threads(threads);
    assert_eq!(resumed.counters().updates, N / 2);
    assert_eq!(resumed.counters().env_steps, 1234);
    assert_eq!(resumed.scheduler_state(), b"{\"q\":[1,2]}");
    for k in N / 2..N {
        let (s, d) = batches(k, tasks, 5);
        resumed.update(&s, &d).unwrap();
    }
    let (a, b) = (snapshot(&straight), snapshot(&resumed));
    assert_eq!(a.len(), b.len());
    for ((na, va), (nb, vb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert!(va == vb, "{na} differs after resume");
    }
    assert_eq!(straight.noise().state(), resumed.noise().state());
    // The updates really moved the weights (a resume test of a frozen learner proves nothing).
    let fresh = snapshot(&Learner::<M>::new(sizes, cfg, 42, DType::F32, &dev).unwrap());
    let moved = fresh.iter().zip(&a).filter(|((n, _), _)| n.starts_with("net/")).filter(|((_, x), (_, y))| x != y).count();
    assert!(moved > 0);
}

#[test]
fn lfgp_resume_is_bit_exact() {
    run::<lfgp_policy::MultitaskActorCritic>(3, 1);
    run::<lfgp_policy::MultitaskActorCritic>(3, 2);
}

#[test]
fn dac_resume_is_bit_exact() {
    run::<lfgp_policy::DacNets>(1, 1);
    run::<lfgp_policy::DacNets>(1, 2);
}

#[test]
fn loading_the_wrong_method_or_a_missing_checkpoint_fails_cleanly() {
    let dev = Device::Cpu;
    let dir_scratch = lfgp_test_support::scratch("wrong-method");
    let dir = dir_scratch.path().join("wrong-method");
    let l = LfgpLearner::new(SIZES, LearnerConfig::default(), 1, DType::F32, &dev).unwrap();
    l.save(&dir).unwrap();
    let err = DacLearner::load(&dir, &dev).unwrap_err().to_string();
    assert!(err.contains("lfgp checkpoint"), "{err}");
    std::fs::remove_file(dir.join(lfgp_learner::TENSORS_FILE)).unwrap();
    assert!(LfgpLearner::load(&dir, &dev).is_err());
    assert!(LfgpLearner::load(&dir.join("nothing-here"), &dev).is_err());
    // A checkpoint of other sizes is refused.
    let other = LfgpLearner::new(NetworkSizes { hidden: 9, ..SIZES }, LearnerConfig::default(), 1, DType::F32, &dev).unwrap();
    other.save(&dir).unwrap();
    let mut l = l;
    assert!(l.restore(&dir).is_err());
    // So is one of the other layout, and a checkpoint without the trunk loads as that layout.
    let no_trunk = LfgpLearner::new(NetworkSizes { shared_trunk: false, ..SIZES }, LearnerConfig::default(), 1, DType::F32, &dev).unwrap();
    no_trunk.save(&dir).unwrap();
    let err = l.restore(&dir).unwrap_err().to_string();
    assert!(err.contains("shared_trunk: false"), "{err}");
    let back = LfgpLearner::load(&dir, &dev).unwrap();
    assert!(!back.sizes().shared_trunk);
    use lfgp_policy::ActorCritic as _;
    let names = |l: &LfgpLearner| l.model().named_tensors().unwrap().into_iter().map(|(n, _)| n).collect::<Vec<_>>();
    assert_eq!(names(&back), names(&no_trunk));
    assert!(names(&back).iter().all(|n| !n.starts_with("trunk.")));
}

#[test]
fn bad_batches_are_errors() {
    let dev = Device::Cpu;
    let mut l = LfgpLearner::new(SIZES, LearnerConfig::default(), 1, DType::F32, &dev).unwrap();
    let (s, mut d) = batches(0, 3, 4);
    d.expert_obs.pop();
    assert!(l.update(&s, &d).is_err());
    let (mut s, d) = batches(0, 3, 4);
    s.action = Tensor::zeros((4, 3), DType::F32, &dev).unwrap();
    assert!(l.update(&s, &d).is_err());
}

#[test]
fn reward_clip_bounds_the_rewards_and_nothing_else() {
    let dev = Device::Cpu;
    let (sac, _) = batches(0, SIZES.tasks, 64);
    let raw = LfgpLearner::new(SIZES, LearnerConfig::default(), 42, DType::F32, &dev).unwrap();
    let raw_rewards = raw.rewards(&sac).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let spread = raw_rewards.iter().fold(0.0f32, |m, r| m.max(r.abs()));
    assert!(spread > 0.0, "the untrained discriminator gives non-zero logits");
    // A bound inside the logits' range, so some are clipped and some are not.
    let c = spread / 2.0;
    let clipped =
        LfgpLearner::new(SIZES, LearnerConfig { reward_clip: c as f64, ..LearnerConfig::default() }, 42, DType::F32, &dev).unwrap();
    let clipped_rewards = clipped.rewards(&sac).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(raw_rewards.len(), clipped_rewards.len());
    assert!(raw_rewards.iter().any(|r| r.abs() > c) && raw_rewards.iter().any(|r| r.abs() < c));
    for (r, k) in raw_rewards.iter().zip(&clipped_rewards) {
        assert!((r.clamp(-c, c) - k).abs() < 1e-6, "{r} clipped to ±{c} gave {k}");
    }
}
