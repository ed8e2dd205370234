//! Finite-difference checks (f64, central differences) of every gradient the updates use: the
//! discriminator's analytic input gradient, the full discriminator loss with its gradient penalty
//! with respect to every discriminator weight, the critic loss, the policy loss through the
//! reparameterised squashed Gaussian and detached critic, and the temperature loss.

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use lfgp_learner::{Discriminator, DiscriminatorConfig, SacBatch, actor_losses, critic_loss};
use lfgp_policy::{ActorCritic, ActorCriticConfig, MultitaskActorCritic, Noise, Weights};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const H: f64 = 1e-5;

fn scalar(t: &Tensor) -> f64 {
    t.to_scalar::<f64>().unwrap()
}

/// Compares autograd gradients of `vars` with central differences of `f`; returns the worst
/// absolute error.
fn check(vars: &[(String, Var)], grads: &GradStore, mut f: impl FnMut() -> f64, tol: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for (name, var) in vars {
        let shape = var.as_tensor().shape().clone();
        let base: Vec<f64> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
        // No gradient means zero (e.g. the penalty does not depend on the output bias); the
        // finite difference then has to be zero too.
        let grad: Vec<f64> = match grads.get(var.as_tensor()) {
            Some(g) => g.flatten_all().unwrap().to_vec1().unwrap(),
            None => vec![0.0; base.len()],
        };
        for j in 0..base.len() {
            let mut p = base.clone();
            p[j] = base[j] + H;
            var.set(&Tensor::from_vec(p.clone(), shape.clone(), &Device::Cpu).unwrap()).unwrap();
            let plus = f();
            p[j] = base[j] - H;
            var.set(&Tensor::from_vec(p, shape.clone(), &Device::Cpu).unwrap()).unwrap();
            let minus = f();
            var.set(&Tensor::from_vec(base.clone(), shape.clone(), &Device::Cpu).unwrap()).unwrap();
            let fd = (plus - minus) / (2.0 * H);
            let err = (fd - grad[j]).abs();
            assert!(err <= tol * (1.0 + fd.abs()), "{name}[{j}]: autograd {} vs finite difference {fd}", grad[j]);
            worst = worst.max(err);
        }
    }
    worst
}

fn random(rng: &mut Noise, shape: (usize, usize)) -> Tensor {
    rng.normal(shape, DType::F64, &Device::Cpu).unwrap()
}

fn tiny_disc() -> Discriminator {
    let cfg = DiscriminatorConfig { input_dim: 5, hidden: 6, tasks: 3 };
    Discriminator::new(cfg, &mut ChaCha8Rng::seed_from_u64(11), DType::F64, &Device::Cpu).unwrap()
}

#[test]
fn discriminator_input_gradient_matches_finite_differences() {
    let disc = tiny_disc();
    let mut noise = Noise::from_seed(1);
    let x = random(&mut noise, (4, 5));
    let analytic: Vec<Vec<f64>> = disc.input_grad_of_sum(&x, Weights::Online).unwrap().to_vec2().unwrap();
    let base: Vec<Vec<f64>> = x.to_vec2().unwrap();
    let sum_logits = |rows: &Vec<Vec<f64>>| {
        scalar(&disc.logits(&Tensor::new(rows.clone(), &Device::Cpu).unwrap(), Weights::Online).unwrap().sum_all().unwrap())
    };
    for r in 0..4 {
        for c in 0..5 {
            let mut p = base.clone();
            p[r][c] += H;
            let plus = sum_logits(&p);
            p[r][c] -= 2.0 * H;
            let minus = sum_logits(&p);
            let fd = (plus - minus) / (2.0 * H);
            assert!((fd - analytic[r][c]).abs() < 1e-9, "[{r}][{c}] analytic {} vs fd {fd}", analytic[r][c]);
        }
    }
}

#[test]
fn discriminator_loss_with_gradient_penalty_matches_finite_differences() {
    let disc = tiny_disc();
    let mut noise = Noise::from_seed(2);
    let n = 4;
    let policy = random(&mut noise, (n, 5));
    let experts: Vec<Tensor> = (0..3).map(|_| random(&mut noise, (n, 5))).collect();
    let mix = noise.uniform((3 * n, 5), DType::F64, &Device::Cpu).unwrap();
    let loss = disc.loss(&policy, &experts, &mix, 10.0).unwrap();
    // The penalty is not negligible here, so a wrong penalty gradient would show.
    assert!(scalar(&loss.gradient_penalty) > 0.1, "penalty {}", scalar(&loss.gradient_penalty));
    let grads = loss.total.backward().unwrap();
    let vars = disc.vars();
    let worst = check(&vars, &grads, || scalar(&disc.loss(&policy, &experts, &mix, 10.0).unwrap().total), 1e-8);
    eprintln!("discriminator loss: worst |autograd − fd| = {worst:e}");
    // The penalty alone too (its weight gradient is the part candle's backward cannot give).
    let gp = disc.loss(&policy, &experts, &mix, 10.0).unwrap().gradient_penalty;
    let grads = gp.backward().unwrap();
    check(&vars, &grads, || scalar(&disc.loss(&policy, &experts, &mix, 10.0).unwrap().gradient_penalty), 1e-8);
}

fn tiny_net() -> MultitaskActorCritic {
    let cfg = ActorCriticConfig { obs_dim: 4, action_dim: 2, hidden: 5, tasks: 2, shared_trunk: true };
    MultitaskActorCritic::new(cfg, &mut ChaCha8Rng::seed_from_u64(5), DType::F64, &Device::Cpu).unwrap()
}

fn tiny_batch(noise: &mut Noise, n: usize) -> (SacBatch, Tensor) {
    let batch = SacBatch { obs: random(noise, (n, 4)), action: random(noise, (n, 2)).tanh().unwrap(), next_obs: random(noise, (n, 4)) };
    let rewards = random(noise, (n, 2));
    (batch, rewards)
}

#[test]
fn critic_loss_matches_finite_differences() {
    let net = tiny_net();
    let mut noise = Noise::from_seed(3);
    let (batch, rewards) = tiny_batch(&mut noise, 3);
    // Move the targets away from the online critic so target and online paths differ.
    for (_, t) in net.target_tensors() {
        let delta = (random(&mut noise, (t.elem_count(), 1)).reshape(t.shape().clone()).unwrap() * 0.1).unwrap();
        let shifted = (&t + &delta).unwrap();
        lfgp_learner::hard_update(&[(shifted, t)]).unwrap();
    }
    let alpha = Tensor::new(&[[0.2f64], [0.05]], &Device::Cpu).unwrap();
    let eps_next = noise.normal((2, 3, 2), DType::F64, &Device::Cpu).unwrap();
    let critic = critic_loss(&net, &batch, &rewards, &alpha, &eps_next, 0.99, batch.rows()).unwrap();
    let grads = critic.loss.backward().unwrap();
    // The targets y are constants of the critic step; the trunk also feeds the (detached) next
    // actions, so the finite difference holds y fixed as the update does.
    let y = critic.next_q.clone();
    let loss_with_fixed_targets = || {
        let f = net.features(&batch.obs, Weights::Online).unwrap();
        let (q1, q2) = net.q_values(&f, &batch.action, Weights::Online).unwrap();
        let l = ((&q1 - &y).unwrap().sqr().unwrap().sum_all().unwrap() + (&q2 - &y).unwrap().sqr().unwrap().sum_all().unwrap()).unwrap();
        scalar(&l) / 3.0
    };
    assert!((loss_with_fixed_targets() - scalar(&critic.loss)).abs() < 1e-12);
    check(&net.critic_vars(), &grads, loss_with_fixed_targets, 1e-8);
    // Policy heads get no gradient from the critic loss.
    assert!(net.policy_vars().iter().all(|(_, v)| grads.get(v.as_tensor()).is_none()));
}

#[test]
fn policy_and_temperature_losses_match_finite_differences() {
    let net = tiny_net();
    let mut noise = Noise::from_seed(4);
    let (batch, _) = tiny_batch(&mut noise, 3);
    let log_alpha = Var::from_tensor(&Tensor::new(&[-1.5f64, -3.0], &Device::Cpu).unwrap()).unwrap();
    let eps = noise.normal((2, 3, 2), DType::F64, &Device::Cpu).unwrap();
    let losses = actor_losses(&net, &batch.obs, log_alpha.as_tensor(), &eps, -2.0, batch.rows()).unwrap();
    let grads = (&losses.policy_loss + &losses.alpha_loss).unwrap().backward().unwrap();
    // Only the policy heads and log α are reached: the trunk and the critic are detached.
    assert!(net.critic_vars().iter().all(|(_, v)| grads.get(v.as_tensor()).is_none()));
    let policy_loss = || scalar(&actor_losses(&net, &batch.obs, log_alpha.as_tensor(), &eps, -2.0, batch.rows()).unwrap().policy_loss);
    check(&net.policy_vars(), &grads, policy_loss, 1e-8);
    // The α loss holds log π fixed (detached), so its FD is taken with the policy unchanged.
    let alpha_loss = || scalar(&actor_losses(&net, &batch.obs, log_alpha.as_tensor(), &eps, -2.0, batch.rows()).unwrap().alpha_loss);
    check(&[("log_alpha".into(), log_alpha.clone())], &grads, alpha_loss, 1e-8);
}
