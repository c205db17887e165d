"""Conversion time of a 256-256 tanh actor for HalfCheetah-v4 (17 inputs), search and fine-tuning included.

The actor: behaviour cloning of models/policies/gym/halfcheetah_ppo.pt (clipped to [-1, 1]) into a
17-256-256-6 ReLU MLP ending in nn.Tanh, 3000 Adam steps on 8 ANN episodes (seeds 3000000-3000007).
Usage: ./nf python tests/netx/measure_finetune_256.py ROUNDS [EPISODES_TO_FLY]
"""

import statistics
import sys
import time

import numpy as np
import torch
from torch import nn

from neuroflyer.envs.gym_env import fly_gym, stacked_observations
from neuroflyer.models.actor import ActorController
from neuroflyer.models.gym_actor import load_gym_actor
from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.emulator_controller import EmulatorController
from neuroflyer.netx.recipe import DEFAULT
from neuroflyer.netx.validate import load_converted

ENV = "HalfCheetah-v4"
rounds = int(sys.argv[1])
n_fly = int(sys.argv[2]) if len(sys.argv) > 2 else 0
torch.set_num_threads(1)
teacher, _ = load_gym_actor("models/policies/gym/halfcheetah_ppo.pt")
obs = np.concatenate(
    [e.observations for e in fly_gym(ActorController(teacher), ENV, range(3000000, 3000008))]
)
x = torch.as_tensor(obs, dtype=torch.float32)
with torch.no_grad():
    y = teacher(x).clamp(-1, 1)
torch.manual_seed(0)
actor = nn.Sequential(
    nn.Linear(17, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 6), nn.Tanh()
)
opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
t0 = time.perf_counter()
for _ in range(3000):
    idx = torch.randint(0, len(x), (256,))
    loss = ((actor(x[idx]) - y[idx]) ** 2).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
print(f"BC loss {float(loss):.4f} ({time.perf_counter() - t0:.0f} s)")
cal = stacked_observations(fly_gym(ActorController(actor), ENV, range(1000000, 1000004)))
recipe = DEFAULT.replace(finetune_rounds=rounds)
t0 = time.perf_counter()
conv = convert_actor(actor, cal, f"runs/big256-{rounds}.net", recipe, rollout=ENV if rounds else None)
print(f"convert {time.perf_counter() - t0:.0f} s, rounds {rounds}")
rep = conv.meta.report
print(
    "check",
    rep["check"]["action_error"],
    "vth",
    rep["check"]["vth_mant"],
    "synops/step",
    rep["check"]["synops_per_lava_step"],
    "fraction",
    rep["check"]["synops_fraction"],
)
for h in rep.get("finetune", {}).get("history", []):
    print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in h.items()})
if n_fly:
    seeds = range(100000, 100000 + n_fly)
    ann = [e.return_ for e in fly_gym(ActorController(actor), ENV, seeds)]
    net, meta = load_converted(conv.path)
    sdnn = [
        fly_gym(EmulatorController.of_network(conv.path, net, meta, 1), ENV, [s])[0].return_ for s in seeds
    ]
    print("ANN", statistics.fmean(ann), "SDNN", statistics.fmean(sdnn))
