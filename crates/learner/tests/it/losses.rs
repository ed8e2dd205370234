//! Each loss against a small case worked out by hand (scalar arithmetic, no tensors): two rows,
//! two tasks, weights set by hand.

use candle_core::{DType, Device, Tensor, Var};
use lfgp_learner::{Discriminator, SacBatch, actor_losses, critic_loss, hard_update, zero_absorbing_actions};
use lfgp_policy::{Activation, ActorCritic, ActorCriticConfig, Linear, Mlp, MultitaskActorCritic};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn dev() -> Device {
    Device::Cpu
}

fn t2(rows: &[&[f64]]) -> Tensor {
    Tensor::new(rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>(), &dev()).unwrap()
}

fn scalar(t: &Tensor) -> f64 {
    t.to_scalar::<f64>().unwrap()
}

fn softplus(x: f64) -> f64 {
    (1.0 + x.exp()).ln()
}

// ── discriminator ──

/// D: 2 inputs → 2 tanh → 2 tanh → 2 logits, weights by hand.
fn hand_disc() -> Discriminator {
    let l1 = Linear::from_tensors(&t2(&[&[0.5, -0.3], &[0.2, 0.8]]), &Tensor::new(&[0.1f64, -0.2], &dev()).unwrap()).unwrap();
    let l2 = Linear::from_tensors(&t2(&[&[1.0, 0.4], &[-0.6, 0.3]]), &Tensor::new(&[0.0f64, 0.05], &dev()).unwrap()).unwrap();
    let l3 = Linear::from_tensors(&t2(&[&[0.7, -1.1], &[0.9, 0.2]]), &Tensor::new(&[0.3f64, -0.4], &dev()).unwrap()).unwrap();
    Discriminator::from_mlp(Mlp::from_layers(vec![l1, l2, l3], Activation::Tanh)).unwrap()
}

const W1: [[f64; 2]; 2] = [[0.5, -0.3], [0.2, 0.8]];
const B1: [f64; 2] = [0.1, -0.2];
const W2: [[f64; 2]; 2] = [[1.0, 0.4], [-0.6, 0.3]];
const B2: [f64; 2] = [0.0, 0.05];
const W3: [[f64; 2]; 2] = [[0.7, -1.1], [0.9, 0.2]];
const B3: [f64; 2] = [0.3, -0.4];

fn layer(w: &[[f64; 2]; 2], b: &[f64; 2], x: [f64; 2]) -> [f64; 2] {
    [w[0][0] * x[0] + w[0][1] * x[1] + b[0], w[1][0] * x[0] + w[1][1] * x[1] + b[1]]
}

/// (logits, ∂Σlogits/∂x) by the chain rule, one row.
fn hand_forward(x: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let h1 = layer(&W1, &B1, x).map(f64::tanh);
    let h2 = layer(&W2, &B2, h1).map(f64::tanh);
    let out = layer(&W3, &B3, h2);
    let g2 = [(W3[0][0] + W3[1][0]) * (1.0 - h2[0] * h2[0]), (W3[0][1] + W3[1][1]) * (1.0 - h2[1] * h2[1])];
    let gh1 = [g2[0] * W2[0][0] + g2[1] * W2[1][0], g2[0] * W2[0][1] + g2[1] * W2[1][1]];
    let g1 = [gh1[0] * (1.0 - h1[0] * h1[0]), gh1[1] * (1.0 - h1[1] * h1[1])];
    (out, [g1[0] * W1[0][0] + g1[1] * W1[1][0], g1[0] * W1[0][1] + g1[1] * W1[1][1]])
}

#[test]
fn discriminator_loss_by_hand() {
    let disc = hand_disc();
    let policy = [[0.3, -0.7], [1.2, 0.4]];
    let expert = [[[-0.5, 0.9], [0.0, 0.2]], [[0.8, -0.1], [-1.0, -0.6]]]; // task, row
    let mix = [[0.25, 0.5], [0.9, 0.1], [0.0, 1.0], [0.6, 0.3]]; // (T·n, 2): task 0 rows, then task 1 rows
    // BCE: policy rows, all logits labelled 0; expert rows of task i, logit i labelled 1.
    let mut bce_policy = 0.0;
    for x in policy {
        let (l, _) = hand_forward(x);
        bce_policy += softplus(l[0]) + softplus(l[1]);
    }
    bce_policy /= 4.0;
    let mut bce_expert = 0.0;
    for (i, rows) in expert.iter().enumerate() {
        for x in rows {
            bce_expert += softplus(-hand_forward(*x).0[i]);
        }
    }
    bce_expert /= 4.0;
    let bce = 0.5 * (bce_policy + bce_expert);
    // GP: policy row b paired with expert row b of each task; u per element.
    let mut gp = 0.0;
    for i in 0..2 {
        for b in 0..2 {
            let u = mix[2 * i + b];
            let x = [u[0] * policy[b][0] + (1.0 - u[0]) * expert[i][b][0], u[1] * policy[b][1] + (1.0 - u[1]) * expert[i][b][1]];
            let g = hand_forward(x).1;
            gp += ((g[0] * g[0] + g[1] * g[1]).sqrt() - 1.0).powi(2);
        }
    }
    gp = 10.0 * gp / 4.0;

    let to = |rows: &[[f64; 2]]| Tensor::from_vec(rows.iter().flatten().copied().collect::<Vec<f64>>(), (rows.len(), 2), &dev()).unwrap();
    let loss = disc.loss(&to(&policy), &[to(&expert[0]), to(&expert[1])], &to(&mix), 10.0).unwrap();
    assert!((scalar(&loss.bce) - bce).abs() < 1e-14, "bce {} vs {bce}", scalar(&loss.bce));
    assert!((scalar(&loss.gradient_penalty) - gp).abs() < 1e-13, "gp {} vs {gp}", scalar(&loss.gradient_penalty));
    assert!((scalar(&loss.total) - bce - gp).abs() < 1e-13);
    // Wrong batch shapes are errors, not panics.
    assert!(disc.loss(&to(&policy), &[to(&expert[0])], &to(&mix), 10.0).is_err());
    assert!(disc.loss(&to(&policy), &[to(&expert[0]), to(&expert[1])], &to(&mix[..2]), 10.0).is_err());
}

/// With a zero output layer the logits are the biases and the input gradient vanishes, so the
/// two-sided penalty is exactly λ·(0 − 1)² = λ.
#[test]
fn zero_output_layer_gives_penalty_lambda() {
    let l1 = Linear::from_tensors(&t2(&[&[0.5, -0.3], &[0.2, 0.8]]), &Tensor::new(&[0.1f64, -0.2], &dev()).unwrap()).unwrap();
    let l2 = Linear::from_tensors(&Tensor::zeros((3, 2), DType::F64, &dev()).unwrap(), &Tensor::new(&[0.5f64, -1.0, 2.0], &dev()).unwrap())
        .unwrap();
    let disc = Discriminator::from_mlp(Mlp::from_layers(vec![l1, l2], Activation::Tanh)).unwrap();
    let x = t2(&[&[1.0, 2.0]]);
    let loss = disc.loss(&x, &[x.clone(), x.clone(), x.clone()], &Tensor::full(0.5f64, (3, 2), &dev()).unwrap(), 10.0).unwrap();
    assert_eq!(scalar(&loss.gradient_penalty), 10.0);
    let b = [0.5f64, -1.0, 2.0];
    let want = 0.5 * (b.iter().map(|&v| softplus(v)).sum::<f64>() / 3.0 + b.iter().map(|&v| softplus(-v)).sum::<f64>() / 3.0);
    assert!((scalar(&loss.bce) - want).abs() < 1e-15);
}

#[test]
fn absorbing_rows_get_zero_actions() {
    let obs = t2(&[&[0.3, 0.0], &[0.9, 1.0]]);
    let act = t2(&[&[0.5, -0.5], &[0.7, 0.2]]);
    let z: Vec<Vec<f64>> = zero_absorbing_actions(&obs, &act).unwrap().to_vec2().unwrap();
    assert_eq!(z, vec![vec![0.5, -0.5], vec![0.0, 0.0]]);
}

// ── SAC losses ──

const MEAN: [[f64; 2]; 2] = [[0.2, -0.4], [0.0, 0.6]]; // task, action dim
const RAW_STD: [[f64; 2]; 2] = [[-1.0, 0.5], [0.3, -0.2]];
const Q1: [f64; 2] = [1.5, -0.5]; // online Q1 per task
const Q2: [f64; 2] = [1.2, -0.3];
const Q1_TARGET: [f64; 2] = [1.0, 0.4];
const Q2_TARGET: [f64; 2] = [1.1, 0.2];

/// A network whose heads ignore their inputs: every weight 0, output biases set by hand, so
/// every policy head is a fixed Gaussian and every Q head a constant.
fn hand_net() -> MultitaskActorCritic {
    let cfg = ActorCriticConfig { obs_dim: 3, action_dim: 2, hidden: 2, tasks: 2, shared_trunk: true };
    let net = MultitaskActorCritic::new(cfg, &mut ChaCha8Rng::seed_from_u64(0), DType::F64, &dev()).unwrap();
    let set = |v: &Var, values: Vec<f64>| v.set(&Tensor::from_vec(values, v.shape().clone(), &dev()).unwrap()).unwrap();
    // <group>.*.<layer>.<weight|bias>, heads stacked: only the output layer's biases `(T, out)`
    // are non-zero, row `task` for the head of that task.
    let output_bias = |name: &str| -> Option<String> {
        let parts: Vec<&str> = name.split('.').collect();
        (parts.len() == 4 && parts[1] == "*" && parts[2] == "1" && parts[3] == "bias").then(|| parts[0].to_string())
    };
    for (name, v) in net.critic_vars().iter().chain(net.policy_vars().iter()) {
        let values: Vec<f64> = match output_bias(name).as_deref() {
            Some("policy") => (0..2).flat_map(|task| [MEAN[task][0], MEAN[task][1], RAW_STD[task][0], RAW_STD[task][1]]).collect(),
            Some("q1") => Q1.to_vec(),
            Some("q2") => Q2.to_vec(),
            _ => vec![0.0; v.elem_count()],
        };
        set(v, values);
    }
    hard_update(&net.target_pairs()).unwrap();
    for (name, t) in net.target_tensors() {
        if let Some(group) = output_bias(&name) {
            let v = if group == "q1" { Q1_TARGET } else { Q2_TARGET };
            hard_update(&[(Tensor::from_vec(v.to_vec(), (2, 1), &dev()).unwrap(), t)]).unwrap();
        }
    }
    net
}

fn log_prob(task: usize, eps: [f64; 2]) -> f64 {
    (0..2)
        .map(|d| {
            let std = softplus(RAW_STD[task][d]) + 1e-7;
            let u = MEAN[task][d] + std * eps[d];
            -0.5 * eps[d] * eps[d] - std.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln() - (1.0 - u.tanh().powi(2)).ln()
        })
        .sum()
}

#[test]
fn sac_losses_by_hand() {
    let net = hand_net();
    let obs = t2(&[&[0.1, 0.2, 0.0], &[-0.3, 0.5, 0.0]]);
    let batch =
        SacBatch { obs: obs.clone(), action: t2(&[&[0.1, -0.2], &[0.3, 0.4]]), next_obs: t2(&[&[0.0, 0.1, 0.0], &[0.2, -0.2, 0.0]]) };
    let rewards = [[0.5, -1.0], [2.0, 0.25]]; // row, task
    let alpha = [0.1, 0.02];
    let eps_next = [[[0.3, -1.2], [0.8, 0.1]], [[-0.5, 0.4], [1.5, -0.9]]]; // task, row, dim
    let eps = [[[1.1, 0.2], [-0.7, -0.3]], [[0.05, 0.6], [-1.4, 0.9]]];
    let gamma = 0.99;

    let mut critic = 0.0;
    for i in 0..2 {
        for b in 0..2 {
            let y = rewards[b][i] + gamma * (Q1_TARGET[i].min(Q2_TARGET[i]) - alpha[i] * log_prob(i, eps_next[i][b]));
            critic += (Q1[i] - y).powi(2) + (Q2[i] - y).powi(2);
        }
    }
    critic /= 2.0;
    let (mut policy, mut temperature) = (0.0, 0.0);
    for i in 0..2 {
        for &e in &eps[i] {
            let lp = log_prob(i, e);
            policy += alpha[i] * lp - Q1[i].min(Q2[i]);
            temperature += -alpha[i] * (lp + -4.0);
        }
    }
    policy /= 2.0;
    temperature /= 2.0;

    let t3 = |e: [[[f64; 2]; 2]; 2]| Tensor::new(&e, &dev()).unwrap();
    let alpha_t = Tensor::new(&[[alpha[0]], [alpha[1]]], &dev()).unwrap();
    let got = critic_loss(&net, &batch, &t2(&[&rewards[0], &rewards[1]]), &alpha_t, &t3(eps_next), gamma, batch.rows()).unwrap();
    assert!((scalar(&got.loss) - critic).abs() < 1e-12, "critic {} vs {critic}", scalar(&got.loss));
    let log_alpha = Tensor::new(&[alpha[0].ln(), alpha[1].ln()], &dev()).unwrap();
    let got = actor_losses(&net, &obs, &log_alpha, &t3(eps), -4.0, obs.dims()[0]).unwrap();
    assert!((scalar(&got.policy_loss) - policy).abs() < 1e-12, "policy {} vs {policy}", scalar(&got.policy_loss));
    assert!((scalar(&got.alpha_loss) - temperature).abs() < 1e-12, "alpha {} vs {temperature}", scalar(&got.alpha_loss));
}
