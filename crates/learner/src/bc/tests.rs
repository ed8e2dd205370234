use super::*;
use crate::replay::{ExpertBuffer, OBS_DIM, ReplayBuffer};
use lfgp_policy::{ActorCriticConfig, DacNets, DacNetsConfig, MultitaskActorCritic};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// An expert buffer of `n` transitions (episodes of 10) whose action is a fixed smooth
/// function of the observation, different per task.
fn expert_buffer(task: usize, n: usize, rng: &mut ChaCha8Rng) -> ExpertBuffer {
    let mut buffer = ReplayBuffer::new(n).unwrap();
    let mut obs: Vec<f32> = (0..OBS_DIM).map(|_| rng.random_range(-1.0..1.0)).collect();
    for t in 0..n {
        if t % 10 == 0 {
            obs = (0..OBS_DIM).map(|_| rng.random_range(-1.0..1.0)).collect();
        }
        let next: Vec<f32> = obs.iter().map(|x| (x + rng.random_range(-0.1f32..0.1)).clamp(-1.0, 1.0)).collect();
        let sign = if task.is_multiple_of(2) { 1.0 } else { -1.0 };
        let action = [(sign * 0.8 * obs[0]).tanh(), (0.5 * obs[1] - 0.3 * obs[2]).tanh(), (sign * obs[3] * 0.6).tanh(), 0.2 * sign];
        buffer.push(&obs, &action, &next).unwrap();
        obs = next;
    }
    ExpertBuffer::new(buffer)
}

fn experts(tasks: usize, n: usize, seed: u64) -> ExpertBuffers {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    ExpertBuffers::new((0..tasks).map(|t| expert_buffer(t, n, &mut rng)).collect()).unwrap()
}

fn multitask_net(tasks: usize, seed: u64) -> MultitaskActorCritic {
    let config = ActorCriticConfig { obs_dim: ROW_DIM, action_dim: ACTION_DIM, hidden: 32, tasks, shared_trunk: true };
    MultitaskActorCritic::new(config, &mut ChaCha8Rng::seed_from_u64(seed), DType::F32, &Device::Cpu).unwrap()
}

/// A single-task (DAC-shaped) network of `hidden` units, seeded 8.
fn dac_net(hidden: usize) -> DacNets {
    let config = DacNetsConfig { obs_dim: ROW_DIM, action_dim: ACTION_DIM, hidden };
    DacNets::new(config, &mut ChaCha8Rng::seed_from_u64(8), DType::F32, &Device::Cpu).unwrap()
}

fn fast(config: BcConfig) -> BcConfig {
    BcConfig { batch_size: 64, lr: 1e-3, ..config }
}

/// The updates at which a fresh single-task BC run of `total_updates`, evaluated every
/// `eval_every`, calls its evaluation hook.
fn evaluation_points(data: &ExpertBuffers, total_updates: u64, eval_every: u64, rng: &mut ChaCha8Rng) -> Vec<u64> {
    let mut learner = BcLearner::new(dac_net(32), BcConfig { total_updates, eval_every, ..fast(BcConfig::default()) }).unwrap();
    let mut points = Vec::new();
    learner
        .train(
            data,
            rng,
            |_, _| {},
            |updates, _net| {
                points.push(updates);
                Ok(())
            },
        )
        .unwrap();
    points
}

fn values(vars: &[(String, Var)]) -> Vec<Vec<f32>> {
    vars.iter().map(|(_, v)| v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap()).collect()
}

#[test]
fn paper_settings_by_default() {
    let c = BcConfig::default();
    assert_eq!((c.batch_size, c.lr, c.weight_decay, c.total_updates, c.eval_every), (256, 1e-5, 1e-2, 2_000_000, 100_000));
    let e = EarlyStopping::default();
    assert_eq!((e.train_fraction, e.patience), (0.7, 100));
}

#[test]
fn loss_is_the_sum_of_per_task_mean_squared_errors() {
    let data = experts(2, 40, 1);
    let learner = BcLearner::new(multitask_net(2, 2), BcConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut batches = vec![Batch::default(), Batch::default()];
    for (task, batch) in batches.iter_mut().enumerate() {
        data.task(task).buffer().sample_uniform(16, &mut rng, batch).unwrap();
    }
    let loss = learner.loss(&batches, Weights::Detached).unwrap().to_scalar::<f32>().unwrap() as f64;
    // By hand from the network's evaluation action tanh(mean) of each task.
    let mut expected = 0.0;
    for (task, batch) in batches.iter().enumerate() {
        let obs = Tensor::from_slice(&batch.obs, (16, ROW_DIM), &Device::Cpu).unwrap();
        let predicted = learner.net().mean_action(&obs, task).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let se: f64 = predicted.iter().zip(&batch.actions).map(|(p, a)| ((p - a) as f64).powi(2)).sum();
        expected += se / (16 * ACTION_DIM) as f64;
    }
    assert!((loss - expected).abs() < 1e-5, "{loss} vs {expected}");
    assert!(learner.loss(&batches[..1], Weights::Online).is_err(), "one batch per task");
    // The batched pass (equal batches: one trunk pass, the stacked heads on each task's rows)
    // has the gradients of the task-by-task sum, each batch through its own head.
    let grads = learner.loss(&batches, Weights::Online).unwrap().backward().unwrap();
    let mut by_task: Option<Tensor> = None;
    for (task, batch) in batches.iter().enumerate() {
        let obs = Tensor::from_slice(&batch.obs, (16, ROW_DIM), &Device::Cpu).unwrap();
        let action = Tensor::from_slice(&batch.actions, (16, ACTION_DIM), &Device::Cpu).unwrap();
        let features = learner.net().features(&obs, Weights::Online).unwrap();
        let predicted = learner.net().policy_head(&features, task, Weights::Online).unwrap().deterministic().unwrap();
        let term = (predicted - action).unwrap().sqr().unwrap().mean_all().unwrap();
        by_task = Some(match by_task {
            None => term,
            Some(t) => (t + term).unwrap(),
        });
    }
    let grads_by_task = by_task.unwrap().backward().unwrap();
    for (name, var) in BcLearner::<MultitaskActorCritic>::trained_vars(learner.net()) {
        let flat = |g: &candle_core::backprop::GradStore| g.get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let (a, b) = (flat(&grads), flat(&grads_by_task));
        let scale = b.iter().fold(0f32, |m, v| m.max(v.abs()));
        assert!(scale > 0.0 && a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-5 * scale), "{name}: {a:?} vs {b:?}");
    }
    // Batches of different lengths run task by task, each term the mean over its own rows.
    batches[1].obs.truncate(15 * ROW_DIM);
    batches[1].actions.truncate(15 * ACTION_DIM);
    batches[1].next_obs.truncate(15 * ROW_DIM);
    let uneven = learner.loss(&batches, Weights::Detached).unwrap().to_scalar::<f32>().unwrap() as f64;
    let mut expected = 0.0;
    for (task, batch) in batches.iter().enumerate() {
        let rows = batch.len();
        let obs = Tensor::from_slice(&batch.obs, (rows, ROW_DIM), &Device::Cpu).unwrap();
        let predicted = learner.net().mean_action(&obs, task).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let se: f64 = predicted.iter().zip(&batch.actions).map(|(p, a)| ((p - a) as f64).powi(2)).sum();
        expected += se / (rows * ACTION_DIM) as f64;
    }
    assert!((uneven - expected).abs() < 1e-5, "{uneven} vs {expected}");
}

#[test]
fn multitask_loss_decreases_and_trains_trunk_and_policy_heads_only() {
    let data = experts(3, 200, 4);
    let mut learner = BcLearner::new(multitask_net(3, 5), fast(BcConfig::default())).unwrap();
    let q_heads: Vec<(String, Var)> = learner.net().critic_vars().into_iter().filter(|(n, _)| !n.starts_with("trunk.")).collect();
    let q_before = values(&q_heads);
    let trained_before = values(&BcLearner::<MultitaskActorCritic>::trained_vars(learner.net()));
    let all: Vec<Vec<usize>> = (0..3).map(|t| (0..data.task(t).len()).collect()).collect();
    let start = learner.dataset_loss(&data, &all).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for _ in 0..300 {
        learner.update(&data, &mut rng).unwrap();
    }
    let end = learner.dataset_loss(&data, &all).unwrap();
    assert!(end < 0.3 * start, "loss {start} -> {end}");
    assert_eq!(learner.updates(), 300);
    assert_eq!(values(&q_heads), q_before, "Q heads are not part of BC");
    let trained_after = values(&BcLearner::<MultitaskActorCritic>::trained_vars(learner.net()));
    for (((name, _), before), after) in
        BcLearner::<MultitaskActorCritic>::trained_vars(learner.net()).iter().zip(&trained_before).zip(&trained_after)
    {
        assert_ne!(before, after, "{name} was trained");
    }
    assert!(BcLearner::<MultitaskActorCritic>::trained_vars(learner.net()).iter().any(|(n, _)| n.starts_with("trunk.")));
}

#[test]
fn single_task_bc_trains_the_dac_policy() {
    let data = experts(1, 200, 7);
    let net = dac_net(32);
    let mut learner = BcLearner::new(net, BcConfig { total_updates: 200, eval_every: 50, ..fast(BcConfig::default()) }).unwrap();
    let all = vec![(0..200).collect::<Vec<usize>>()];
    let start = learner.dataset_loss(&data, &all).unwrap();
    let mut evals = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    learner
        .train(
            &data,
            &mut rng,
            |_, _| {},
            |updates, _net| {
                evals.push(updates);
                Ok(())
            },
        )
        .unwrap();
    assert_eq!(evals, vec![50, 100, 150, 200], "evaluation cadence");
    let end = learner.dataset_loss(&data, &all).unwrap();
    assert!(end < 0.3 * start, "loss {start} -> {end}");
    // Done already: training again runs and evaluates nothing.
    learner.train(&data, &mut rng, |_, _| panic!("no update"), |_, _| panic!("no evaluation")).unwrap();
    // A length that is no multiple of the cadence still ends with an evaluation, and without a
    // cadence the end is the only one.
    assert_eq!(evaluation_points(&data, 120, 50, &mut rng), vec![50, 100, 120], "the last update is an evaluation point");
    assert_eq!(evaluation_points(&data, 30, 0, &mut rng), vec![30], "eval_every 0 evaluates only at the end");
    // A multitask data set does not fit a single-task network.
    assert!(learner.update(&experts(2, 20, 1), &mut rng).is_err());
}

#[test]
fn early_stopping_stops_after_patience_epochs_without_improvement() {
    let data = experts(2, 100, 10);
    // lr 0: the validation loss never changes, so the first epoch stays best and training
    // stops `patience` epochs later.
    let frozen = BcConfig { lr: 0.0, weight_decay: 0.0, ..fast(BcConfig::default()) };
    let mut learner = BcLearner::new(multitask_net(2, 11), frozen).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let report = learner.train_early_stopping(&data, EarlyStopping { patience: 5, ..Default::default() }, &mut rng, |_, _| {}).unwrap();
    assert!(report.stopped_early);
    assert_eq!(report.best_epoch, 0);
    assert_eq!(report.validation_losses.len(), 6, "epoch 0 best, then 5 without improvement");
    // 70 training transitions per task, batches of 64: 2 updates per epoch.
    assert_eq!(report.updates, 12);
}

#[test]
fn early_stopping_keeps_the_best_epoch_weights() {
    let data = experts(2, 100, 13);
    let mut learner = BcLearner::new(multitask_net(2, 14), BcConfig { lr: 3e-3, ..fast(BcConfig::default()) }).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let params = EarlyStopping { patience: 10, max_epochs: 400, ..Default::default() };
    let mut epochs = Vec::new();
    let report = learner.train_early_stopping(&data, params, &mut rng, |epoch, loss| epochs.push((epoch, loss))).unwrap();
    let losses = &report.validation_losses;
    let expected: Vec<(usize, f64)> = losses.iter().copied().enumerate().collect();
    assert_eq!(epochs, expected, "on_epoch sees every epoch's validation loss");
    assert!(report.best_validation_loss < losses[0], "training improved validation: {losses:?}");
    let best = losses.iter().cloned().fold(f64::INFINITY, f64::min);
    assert_eq!(report.best_validation_loss, best);
    assert_eq!(losses[report.best_epoch], best);
    if report.stopped_early {
        assert_eq!(losses.len(), report.best_epoch + 11);
    } else {
        assert_eq!(losses.len(), 400);
    }
    // The same split (same seed) evaluated on the restored weights gives the best loss.
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let validation: Vec<Vec<usize>> = (0..2)
        .map(|t| {
            let mut order: Vec<usize> = (0..data.task(t).len()).collect();
            order.shuffle(&mut rng);
            order.split_off(70)
        })
        .collect();
    let restored = learner.dataset_loss(&data, &validation).unwrap();
    assert!((restored - best).abs() < 1e-9, "{restored} vs best {best}");
}

#[test]
fn early_stopping_refuses_data_too_small_to_split() {
    let data = experts(1, 1, 16);
    let net = dac_net(8);
    let mut learner = BcLearner::new(net, BcConfig::default()).unwrap();
    let err = learner.train_early_stopping(&data, EarlyStopping::default(), &mut ChaCha8Rng::seed_from_u64(1), |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("too few"), "{err}");
}
