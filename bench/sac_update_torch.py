"""The SAC update of `una bench update`, written in PyTorch, for comparison.

Same work as burn's: twin critics (2x256 ReLU) with Polyak targets, a
tanh-squashed Gaussian actor, automatic temperature, Adam; batch 256,
observation 24, action 2. Prints one JSON line: {"updates_per_s": ...}.
Usage: python3 bench/sac_update_torch.py [UPDATES] [THREADS]
"""
import json
import math
import sys
import time

import torch
from torch import nn

updates = int(sys.argv[1]) if len(sys.argv) > 1 else 300
threads = int(sys.argv[2]) if len(sys.argv) > 2 else 2
torch.set_num_threads(threads)
torch.manual_seed(0)
OBS, ACT, HID, B = 24, 2, 256, 256


def mlp(i, o):
    return nn.Sequential(nn.Linear(i, HID), nn.ReLU(), nn.Linear(HID, HID), nn.ReLU(), nn.Linear(HID, o))


actor = mlp(OBS, 2 * ACT)
q1, q2 = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
t1, t2 = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
t1.load_state_dict(q1.state_dict())
t2.load_state_dict(q2.state_dict())
log_alpha = torch.zeros(1, requires_grad=True)
opt_a = torch.optim.Adam(actor.parameters(), lr=3e-4)
opt_q = torch.optim.Adam(list(q1.parameters()) + list(q2.parameters()), lr=3e-4)
opt_t = torch.optim.Adam([log_alpha], lr=3e-4)


def sample(obs):
    out = actor(obs)
    mean, log_std = out[:, :ACT], out[:, ACT:].clamp(-5, 2)
    eps = torch.randn_like(mean)
    u = mean + log_std.exp() * eps
    a = torch.tanh(u)
    logp = (-0.5 * eps.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(1, keepdim=True)
    logp = logp - torch.log(1 - a.pow(2) + 1e-6).sum(1, keepdim=True)
    return a, logp


def update():
    obs, act = torch.randn(B, OBS), torch.rand(B, ACT) * 2 - 1
    rew, nxt, done = torch.randn(B, 1), torch.randn(B, OBS), torch.zeros(B, 1)
    alpha = log_alpha.exp().detach()
    with torch.no_grad():
        a2, logp2 = sample(nxt)
        x2 = torch.cat([nxt, a2], 1)
        y = rew + 0.99 * (1 - done) * (torch.min(t1(x2), t2(x2)) - alpha * logp2)
    x = torch.cat([obs, act], 1)
    loss_q = (q1(x) - y).pow(2).mean() + (q2(x) - y).pow(2).mean()
    opt_q.zero_grad()
    loss_q.backward()
    opt_q.step()
    a, logp = sample(obs)
    xa = torch.cat([obs, a], 1)
    loss_a = (alpha * logp - torch.min(q1(xa), q2(xa))).mean()
    opt_a.zero_grad()
    loss_a.backward()
    opt_a.step()
    loss_t = -(log_alpha * (logp.detach() - ACT).mean())
    opt_t.zero_grad()
    loss_t.backward()
    opt_t.step()
    with torch.no_grad():
        for t, q in ((t1, q1), (t2, q2)):
            for pt, pq in zip(t.parameters(), q.parameters()):
                pt.mul_(0.995).add_(pq, alpha=0.005)


for _ in range(20):
    update()
start = time.perf_counter()
for _ in range(updates):
    update()
print(json.dumps({"updates_per_s": updates / (time.perf_counter() - start), "threads": threads}))
