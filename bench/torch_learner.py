#!/usr/bin/env python3
"""PyTorch CPU reference of the learner update that `lfgp bench learner` times in candle.

Benchmark-only (no test depends on it). It runs the same update as the Rust learner
(nodes/learner): for `lfgp`, the multitask discriminator step with the two-sided per-element
gradient penalty (autograd with create_graph), rewards = raw logits of the stepped
discriminator, the SAC-X critic step (trunk + twin Q heads, AdamW 3e-4, wd 0.01, clip 10),
the policy + temperature step (policy heads AdamW 1e-5, log alpha Adam 3e-4, clip 10; the
trunk and critic are read without weight gradients) and Polyak averaging (tau 1e-4) of
trunk + Q heads. `dac` is the same with one task and separate networks; `bc` is one multitask
behavioural-cloning step (MSE of tanh(mean) per task, trunk + policy heads, AdamW 1e-5).

Prints `torch updates_per_s=X method=M threads=N` as its last line.
"""

import argparse
import copy
import statistics
import sys
import time

try:
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
except ImportError:
    print("torch_learner.py: PyTorch is not installed for this python "
          f"({sys.executable}); pip install torch", file=sys.stderr)
    sys.exit(3)

OBS, ACT, HID = 60, 4, 256
GAMMA, TAU, TARGET_ENTROPY, GP_LAMBDA = 0.99, 1e-4, -4.0, 10.0


def mlp(widths, act):
    layers = []
    for i in range(len(widths) - 1):
        layers.append(nn.Linear(widths[i], widths[i + 1]))
        if i < len(widths) - 2:
            layers.append(act())
    return nn.Sequential(*layers)


class Multitask(nn.Module):
    """Shared trunk, per-task policy heads and twin Q heads (looped heads)."""

    def __init__(self, tasks):
        super().__init__()
        self.tasks = tasks
        self.trunk = nn.Sequential(nn.Linear(OBS, HID), nn.ReLU(), nn.Linear(HID, HID), nn.ReLU())
        self.policy = nn.ModuleList([mlp([HID, HID, 2 * ACT], nn.ReLU) for _ in range(tasks)])
        self.q1 = nn.ModuleList([mlp([HID + ACT, HID, 1], nn.ReLU) for _ in range(tasks)])
        self.q2 = nn.ModuleList([mlp([HID + ACT, HID, 1], nn.ReLU) for _ in range(tasks)])

    def features(self, obs):
        return self.trunk(obs)

    def critic_params(self):
        return list(self.trunk.parameters()) + list(self.q1.parameters()) + list(self.q2.parameters())

    def policy_params(self):
        return list(self.policy.parameters())

    def q_values(self, f, actions, q1=None, q2=None):
        q1 = q1 or self.q1
        q2 = q2 or self.q2
        if len(actions) == 1:
            x = torch.cat([f, actions[0]], 1)
            xs = [x] * self.tasks
        else:
            xs = [torch.cat([f, a], 1) for a in actions]
        return (torch.stack([q1[i](xs[i]).squeeze(1) for i in range(self.tasks)]),
                torch.stack([q2[i](xs[i]).squeeze(1) for i in range(self.tasks)]))


class Separate(nn.Module):
    """DAC: separate policy and twin Q networks, one task."""

    def __init__(self):
        super().__init__()
        self.tasks = 1
        self.pi = mlp([OBS, HID, HID, 2 * ACT], nn.ReLU)
        self.q1n = mlp([OBS + ACT, HID, HID, 1], nn.ReLU)
        self.q2n = mlp([OBS + ACT, HID, HID, 1], nn.ReLU)
        self.policy = nn.ModuleList([self.pi])
        self.q1 = nn.ModuleList([self.q1n])
        self.q2 = nn.ModuleList([self.q2n])

    def features(self, obs):
        return obs

    def critic_params(self):
        return list(self.q1.parameters()) + list(self.q2.parameters())

    def policy_params(self):
        return list(self.policy.parameters())

    def q_values(self, f, actions, q1=None, q2=None):
        q1 = q1 or self.q1
        q2 = q2 or self.q2
        x = torch.cat([f, actions[0]], 1)
        return q1[0](x).squeeze(1).unsqueeze(0), q2[0](x).squeeze(1).unsqueeze(0)


def squashed_sample(out, eps):
    mean, raw = out[:, :ACT], out[:, ACT:]
    std = F.softplus(raw) + 1e-7
    u = mean + std * eps
    gauss = -0.5 * eps.pow(2) - std.log() - 0.9189385332046727
    log_det = 2.0 * (0.6931471805599453 - u - F.softplus(-2.0 * u))
    return torch.tanh(u), (gauss - log_det).sum(1)


class Learner:
    def __init__(self, method, tasks):
        self.net = Multitask(tasks) if method == "lfgp" else Separate()
        self.tasks = self.net.tasks
        self.target_trunk = copy.deepcopy(self.net.trunk) if method == "lfgp" else None
        self.target_q1 = copy.deepcopy(self.net.q1)
        self.target_q2 = copy.deepcopy(self.net.q2)
        for p in self.targets():
            p.requires_grad_(False)
        self.disc = mlp([OBS + ACT, HID, HID, self.tasks], nn.Tanh)
        self.log_alpha = torch.full((self.tasks,), 0.01).log().requires_grad_(True)
        self.policy_opt = torch.optim.AdamW(self.net.policy_params(), lr=1e-5, weight_decay=0.01)
        self.critic_opt = torch.optim.AdamW(self.net.critic_params(), lr=3e-4, weight_decay=0.01)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=3e-4)
        self.disc_opt = torch.optim.AdamW(self.disc.parameters(), lr=3e-4, weight_decay=0.01)
        self.online_targets = self.net.critic_params()

    def targets(self):
        out = []
        if self.target_trunk is not None:
            out += list(self.target_trunk.parameters())
        return out + list(self.target_q1.parameters()) + list(self.target_q2.parameters())

    def target_features(self, obs):
        return self.target_trunk(obs) if self.target_trunk is not None else obs

    def disc_step(self, p_obs, p_act, e_obs, e_act):
        t, n = self.tasks, p_obs.shape[0]
        policy = torch.cat([p_obs, p_act], 1)
        expert = torch.cat([torch.cat([o, a], 1) for o, a in zip(e_obs, e_act)], 0)
        logits = self.disc(torch.cat([policy, expert], 0))
        pl = logits[:n]
        el = logits[n:].reshape(t, n, t)
        own = torch.stack([el[i, :, i] for i in range(t)])
        bce = 0.5 * (F.softplus(pl).mean() + F.softplus(-own).mean())
        tiled = policy.repeat(t, 1)
        u = torch.rand_like(tiled)
        x_hat = (u * tiled + (1 - u) * expert).requires_grad_(True)
        out = self.disc(x_hat)
        (grad,) = torch.autograd.grad(out.sum(), x_hat, create_graph=True)
        gp = GP_LAMBDA * (grad.norm(2, dim=1) - 1).pow(2).mean()
        self.disc_opt.zero_grad()
        (bce + gp).backward()
        self.disc_opt.step()

    def sac_step(self, obs, act, next_obs):
        t, n = self.tasks, obs.shape[0]
        with torch.no_grad():
            rewards = self.disc(torch.cat([obs, act], 1)).t()  # (T, n)
            alpha = self.log_alpha.exp().unsqueeze(1)
            nf = self.net.features(next_obs)
            nxt = [squashed_sample(self.net.policy[i](nf), torch.randn(n, ACT)) for i in range(t)]
            tf = self.target_features(next_obs)
            tq1, tq2 = self.net.q_values(tf, [a for a, _ in nxt], self.target_q1, self.target_q2)
            nlp = torch.stack([lp for _, lp in nxt])
            y = rewards + GAMMA * (torch.min(tq1, tq2) - alpha * nlp)
        f = self.net.features(obs)
        q1, q2 = self.net.q_values(f, [act])
        critic_loss = ((q1 - y).pow(2).sum() + (q2 - y).pow(2).sum()) / n
        self.critic_opt.zero_grad()
        critic_loss.backward()
        nn.utils.clip_grad_norm_(self.net.critic_params(), 10.0)
        self.critic_opt.step()

        critic = self.net.critic_params()
        for p in critic:
            p.requires_grad_(False)
        with torch.no_grad():
            f = self.net.features(obs)
        samples = [squashed_sample(self.net.policy[i](f), torch.randn(n, ACT)) for i in range(t)]
        q1, q2 = self.net.q_values(f, [a for a, _ in samples])
        lp = torch.stack([l for _, l in samples])
        alpha = self.log_alpha.exp().unsqueeze(1)
        policy_loss = (alpha.detach() * lp - torch.min(q1, q2)).sum() / n
        alpha_loss = (-alpha * (lp.detach() + TARGET_ENTROPY)).sum() / n
        self.policy_opt.zero_grad()
        self.alpha_opt.zero_grad()
        (policy_loss + alpha_loss).backward()
        nn.utils.clip_grad_norm_(self.net.policy_params(), 10.0)
        nn.utils.clip_grad_norm_([self.log_alpha], 10.0)
        self.policy_opt.step()
        self.alpha_opt.step()
        for p in critic:
            p.requires_grad_(True)

        with torch.no_grad():
            torch._foreach_lerp_(self.targets(), [p.detach() for p in self.online_targets], TAU)

    def update(self, batch):
        obs, act, next_obs, p_obs, p_act, e_obs, e_act = batch
        self.disc_step(p_obs, p_act, e_obs, e_act)
        self.sac_step(obs, act, next_obs)


class BcLearner:
    """Multitask BC: sum over tasks of MSE(tanh(mean_i(s)), a) on each task's batch."""

    def __init__(self, tasks):
        self.net = Multitask(tasks)
        self.opt = torch.optim.AdamW(list(self.net.trunk.parameters()) + self.net.policy_params(), lr=1e-5, weight_decay=0.01)

    def update(self, batch):
        e_obs, e_act = batch[5], batch[6]
        loss = 0.0
        for i, (o, a) in enumerate(zip(e_obs, e_act)):
            mean = self.net.policy[i](self.net.trunk(o))[:, :ACT]
            loss = loss + (torch.tanh(mean) - a).pow(2).mean()
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=["lfgp", "dac", "bc"], default="lfgp")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--updates", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--tasks", type=int, default=6)
    ap.add_argument("--batch", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    learner = BcLearner(args.tasks) if args.method == "bc" else Learner(args.method, args.tasks)
    t, n = (args.tasks if args.method == "bc" else learner.tasks), args.batch
    batch = (torch.randn(n, OBS), torch.rand(n, ACT) * 2 - 1, torch.randn(n, OBS),
             torch.randn(n, OBS), torch.rand(n, ACT) * 2 - 1,
             [torch.randn(n, OBS) for _ in range(t)], [torch.rand(n, ACT) * 2 - 1 for _ in range(t)])
    for _ in range(args.warmup):
        learner.update(batch)
    times = []
    for _ in range(args.updates):
        start = time.perf_counter()
        learner.update(batch)
        times.append(time.perf_counter() - start)
    median = statistics.median(times)
    print(f"torch median_ms={median * 1e3:.2f} mean_ms={statistics.mean(times) * 1e3:.2f}")
    print(f"torch updates_per_s={1.0 / median:.3f} method={args.method} threads={args.threads}")


if __name__ == "__main__":
    main()
