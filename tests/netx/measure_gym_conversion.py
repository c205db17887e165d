"""A measurement command, not a test: ``nf.convert``'s default on actors it was never tuned on, flying Gymnasium.

Each actor is a 256-256 ReLU MLP with a tanh head (PyTorch's init, hidden layers x2, the last layer scaled so
its pre-tanh output has unit spread on the actor's own flight), seeded by ``--seeds``. It flies its task
(``terminate_when_unhealthy=False``, so every episode has ``--steps`` steps) for the calibration episodes (env
seeds 1000+) and the held-out ones (env seeds 5000+). Printed per actor, as JSON: the conversion's time and
check block, and on the held-out episodes open loop: the |action error| against the ANN, the limit violations,
the 8-bit-weight float ANN's error (the floor), and with ``--closed-loop`` the returns of both.

    ./nf python tests/netx/measure_gym_conversion.py --tasks Hopper-v4 Walker2d-v4 --seeds 0 1
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from neuroflyer.netx import fixed_point as fp
from neuroflyer.netx.convert import convert_actor
from neuroflyer.netx.emulator import Emulator
from neuroflyer.netx.network import load_network
from neuroflyer.netx.recipe import DEFAULT
from neuroflyer.netx.rescale import apply_scales, float_layers


def make_env(task: str):
    kwargs = {} if task.startswith("HalfCheetah") else {"terminate_when_unhealthy": False}
    return gym.make(task, **kwargs)


def rollout(env, policy, seed: int, steps: int):
    """(steps, n_obs) observations seen and the return of ``policy`` (obs (n,) -> action) from ``seed``."""
    obs, _ = env.reset(seed=seed)
    seen, total = [], 0.0
    for _ in range(steps):
        seen.append(obs)
        obs, reward, term, trunc, _ = env.step(np.asarray(policy(obs), dtype=np.float32))
        total += reward
        if term or trunc:
            obs, _ = env.reset()
    return np.asarray(seen, dtype=np.float64), total


def torch_policy(actor):
    def act(obs):
        with torch.no_grad():
            return actor(torch.as_tensor(obs[None], dtype=torch.float32))[0].numpy()

    return act


def make_actor(env, seed: int, steps: int) -> nn.Sequential:
    torch.manual_seed(seed)
    dims = (env.observation_space.shape[0], 256, 256, env.action_space.shape[0])
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:], strict=False)):
        layers.append(nn.Linear(a, b))
        if i < len(dims) - 2:
            layers.append(nn.ReLU())
    actor = nn.Sequential(*layers, nn.Tanh())
    with torch.no_grad():
        for lin in (actor[2], actor[4]):
            lin.weight.mul_(2.0)
        obs, _ = rollout(env, torch_policy(actor), seed=999, steps=steps)
        pre = actor[:-1](torch.as_tensor(obs, dtype=torch.float32))
        actor[4].weight.div_(pre.std(0, keepdim=True).T.clamp(min=1e-3))
        actor[4].bias.div_(pre.std(0).clamp(min=1e-3))
    return actor


def floor_actions(actor, scales, obs):
    """The float ANN with its (rescaled) weights and biases rounded to 8 bits: what scales alone cannot beat."""
    w = [m.weight.detach().double().numpy() for m in actor[:-1:2]]
    b = [m.bias.detach().double().numpy() for m in actor[:-1:2]]
    sw, sb = apply_scales(w, b, scales)
    qw, qb = [fp.quantize_8bit(x) for x in sw], [fp.quantize_8bit(x) for x in sb]
    y = float_layers(qw, [*qb, np.zeros(len(b[-1]))], obs * scales.input_gain)[-1]
    return np.tanh(y / scales.output + b[-1])


def measure(task: str, seed: int, args, recipe) -> dict:
    env = make_env(task)
    actor = make_actor(env, seed, args.steps)
    ann = torch_policy(actor)
    cal = np.stack([rollout(env, ann, 1000 + i, args.steps)[0] for i in range(args.episodes)])
    held = [rollout(env, ann, 5000 + i, args.steps) for i in range(args.held_out)]
    held_obs = np.stack([h[0] for h in held])
    path = f"{args.out}/{task}_{seed}.net"
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        conv = convert_actor(actor, cal, path, recipe)
    seconds = time.perf_counter() - t0
    meta = conv.meta
    emu = Emulator(load_network(path), batch=len(held_obs), meta=meta)
    sdnn = np.stack([emu.act(held_obs[:, t]) for t in range(held_obs.shape[1])], axis=1)
    with torch.no_grad():
        ref = actor(torch.as_tensor(held_obs, dtype=torch.float32)).double().numpy()
    err = np.abs(sdnn - ref)
    floor = np.abs(
        floor_actions(actor, conv.scales, held_obs.reshape(-1, held_obs.shape[2]))
        - ref.reshape(-1, ref.shape[2])
    )
    viol = emu.limit_violations()
    counts = emu.counts()
    out = {
        "task": task,
        "seed": seed,
        "convert_s": round(seconds, 1),
        "gain": meta.codec.input_gain,
        "obs_limit": meta.codec.obs_limit,
        "vth_mant": list(meta.report["check"]["vth_mant"]),
        "check": {
            k: meta.report["check"][k] for k in ("action_error", "violations_total", "saturated_fraction")
        },
        "held_out": {
            "p99": float(np.percentile(err, 99)),
            "mean": float(err.mean()),
            "max": float(err.max()),
            "floor_p99": float(np.percentile(floor, 99)),
            "floor_mean": float(floor.mean()),
            "violations": int(viol.total().sum()),
            "violations_by_layer": {
                n: int(m + s)
                for n, m, s in zip(viol.names, viol.messages.sum(1), viol.states.sum(1), strict=True)
            },
            "saturated_fraction": float(emu.saturated / held_obs.size),
            "synops_fraction": counts.synops_fraction,
            "synops_per_lava_step": float(counts.synops.sum()),
        },
        "warnings": [str(w.message).split(": ", 1)[1] for w in caught],
    }
    if args.closed_loop:
        ann_returns = [h[1] for h in held]
        sdnn_returns = []
        for i in range(args.held_out):
            emu1 = Emulator(load_network(path), batch=1, meta=meta, counting=False, check_limits=False)
            sdnn_returns.append(rollout(env, lambda o, e=emu1: e.act(o[None])[0], 5000 + i, args.steps)[1])
        out["returns"] = {"ann": ann_returns, "sdnn": sdnn_returns}
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--tasks", nargs="+", default=["Hopper-v4"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--episodes", type=int, default=4, help="calibration episodes (a quarter checked)")
    parser.add_argument("--held-out", type=int, default=2)
    parser.add_argument("--closed-loop", action="store_true")
    parser.add_argument("--out", default="/tmp")
    parser.add_argument("--set", nargs="*", default=[], help="recipe fields, NAME=VALUE (a Python literal)")
    args = parser.parse_args()
    import ast

    recipe = DEFAULT.replace(**{k: ast.literal_eval(v) for k, v in (s.split("=", 1) for s in args.set)})
    torch.set_num_threads(1)
    for task in args.tasks:
        for seed in args.seeds:
            print(json.dumps(measure(task, seed, args, recipe)), flush=True)


if __name__ == "__main__":
    main()
