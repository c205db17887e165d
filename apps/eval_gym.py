"""``neuroflyer eval --env NAME --actor FILE``: the ANN against its SDNN on a Gymnasium task, one table.

::

    calibrate   fly the ANN on --calibration-episodes seeds from --calibration-seed; record its observations
    convert     nf.convert(actor, out=..., calibration=obs), the default recipe (nothing else given)
    fly         on --seeds held-out seeds from --seed-offset (default HELD_OUT_SEED0 = 100000, away from
                train --env's resets): the ANN, the SDNN (the bit-exact emulator, SdnnPolicy.act's
                arithmetic), the 8-bit-weight ANN (models.weight_floor: one scale per output neuron), the file's
                own 8-bit weights as a float ANN (netx.finetune.netx_file.float_actor: the conversion's scales
                and rounding, no time steps) and a random policy
    resolve     the ANN against itself: it flies ``SELF_FACTOR - 1`` times as many seeds again, after the
                held-out ones, and random splits of all its episodes into two sets of --seeds say how far one
                set's mean return lies from another's (``self_agreement``): what --seeds episodes can resolve

With ``--finetune-rounds N`` the conversion's finetune stage runs N DAgger rounds flying the task itself
(``recipe.finetune_rounds``, ``convert(..., rollout=NAME)``).

It prints the return of each (mean ± SD over the episodes, the SDNN's and the floor's as % of the ANN's), K,
the SDNN's synaptic operations per Lava step as a fraction of the dense network's MACs, and the limit
violations: the conversion report's (on the calibration observations) and the flights' (every message beyond
16 bits and state beyond 24 bits, counted by the emulator). Every input and the seeds are checked before
anything flies; ``--out DIR`` (``eval``'s, default ``out/eval``) receives the netx file ``sdnn.net`` and the
figures, ``gym_eval.json`` (``--overwrite`` replaces them). Of ``eval``'s other options it takes ``--seeds``,
``--seed-offset``, ``--allow-package-data`` and ``--input-path`` (the emulator's input path, read as every
command reads the Lava options: ``apps.lava_args.lava_options``); any other given is one line, exit 2
(``apps.gym_args.refuse_unused``: the backends, tasks, flight conditions, K, the Lava run's SDNN model and
watchdog, the board, workers, ``--stress``, ``--resume``, ...).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from neuroflyer.apps import bounds
from neuroflyer.errors import NeuroflyerError
from neuroflyer.netx.run_config import HOST_INPUT

CALIBRATION_SEED = 1_000_000
"""First calibration seed, away from the held-out episodes' (``eval --env``'s ``--seed-offset``, default
``evaluate.GYM_SEED0`` = ``HELD_OUT_SEED0``) and from ``train --env``'s resets (seeds ``seed..seed+N-1``)."""


class GymEvalError(NeuroflyerError, ValueError):
    """A bad argument of ``eval --env``; found before anything flies."""


def add_args(parser: argparse.ArgumentParser) -> None:
    """``eval``'s Gymnasium options (the others of ``eval`` are Astrobee's and refused with ``--env``)."""
    parser.add_argument("--env", default=None, metavar="NAME", help="evaluate on this Gymnasium task instead")
    parser.add_argument(
        "--actor",
        type=Path,
        default=None,
        help="with --env: the actor.pt of train --env, or a stable-baselines3 TD3/SAC .zip",
    )
    parser.add_argument(
        "--calibration-episodes",
        type=bounds.EPISODES,
        default=4,
        help="with --env: ANN episodes whose observations calibrate the conversion (default 4)",
    )
    parser.add_argument(
        "--calibration-seed",
        type=bounds.FIRST_SEED,
        default=CALIBRATION_SEED,
        help=f"with --env: first calibration seed (default {CALIBRATION_SEED})",
    )
    parser.add_argument(
        "--finetune-rounds",
        type=bounds.ROUNDS_OR_OFF,
        default=0,
        help="with --env: DAgger rounds of the conversion's finetune stage, flying the task (default 0: none)",
    )
    parser.add_argument(
        "--steps",
        type=bounds.CONTROL_STEPS,
        default=None,
        help="with --env: control steps at most per episode",
    )


def run(args: argparse.Namespace) -> int:
    plan = checked(args)
    rows = evaluate(**plan)
    print(format_table([rows]))
    if rows.get("finetune"):
        print(format_finetune(rows["finetune"]))
    from neuroflyer import atomic

    atomic.write_bytes(plan["out"] / RESULTS, json.dumps(rows, indent=2).encode())
    print(f"wrote {plan['out'] / RESULTS} and {plan['out'] / NET}")
    return 0


RESULTS, NET = "gym_eval.json", "sdnn.net"
"""What ``--out`` receives."""
SELF_FACTOR = 4
"""The ANN flies this many times --seeds episodes in all, for ``self_agreement`` (its flights are cheap)."""
TARGET = 0.98
"""The share of the ANN's mean return an SDNN is to keep; ``self_agreement`` says how often the ANN itself
reaches it against another set of its own episodes."""
USED = (
    "--env",
    "--actor",
    "--calibration-episodes",
    "--calibration-seed",
    "--steps",
    "--finetune-rounds",
    "--seeds",
    "--seed-offset",
    "--out",
    "--overwrite",
    "--allow-package-data",
    "--input-path",
)
"""``eval``'s options a Gymnasium evaluation takes; any other given is refused rather than ignored."""


def checked(args: argparse.Namespace) -> dict:
    """Every input checked, in one line each (exit 2), before anything flies."""
    from neuroflyer.apps.evaluate import GYM_SEED0, configure
    from neuroflyer.apps.gym_args import refuse_unused
    from neuroflyer.apps.lava_args import lava_options

    refuse_unused(args, configure, USED, "eval --env", GymEvalError)
    input_path = lava_options(args).input_path
    if args.actor is None:
        raise GymEvalError(
            "--env needs --actor FILE (the actor.pt of `neuroflyer train --env`, or an SB3 TD3/SAC zip)"
        )
    first = GYM_SEED0 if args.seed_offset is None else args.seed_offset
    held_out = range(first, first + args.seeds)
    calibration = range(args.calibration_seed, args.calibration_seed + args.calibration_episodes)
    if set(held_out) & set(calibration):
        raise GymEvalError(
            f"held-out seeds {first}..{held_out[-1]} overlap the calibration seeds "
            f"{calibration[0]}..{calibration[-1]}; move --seed-offset or --calibration-seed"
        )
    from neuroflyer.envs.gym_env import env_dims, make_env
    from neuroflyer.models.gym_actor import load_gym_actor
    from neuroflyer.models.sb3_actor import is_sb3_zip, load_sb3_actor

    env = make_env(args.env)
    dims = env_dims(env)
    env.close()
    actor, info = (load_sb3_actor if is_sb3_zip(args.actor) else load_gym_actor)(args.actor)
    if (int(info["obs_dim"]), int(info["action_dim"])) != dims:
        raise GymEvalError(
            f"{args.actor}: the actor is {info['obs_dim']} -> {info['action_dim']}, but {args.env} has "
            f"{dims[0]} observations and {dims[1]} actions"
        )
    from neuroflyer.folder_lock import check_free, lock_folder
    from neuroflyer.paths import HDF5, JSON, check_output

    check_free(args.out, "--out")
    inputs, allow = (("--actor", args.actor),), args.allow_package_data
    out = check_output(args.out, "--out", inputs=inputs, allow_package_data=allow, folder=True)
    for name, kind in ((RESULTS, JSON), (NET, HDF5)):
        check_output(out / name, "--out", kind, inputs, allow)
        if (out / name).exists() and not args.overwrite:
            raise GymEvalError(f"{out / name} exists; give another --out or --overwrite")
    out.mkdir(parents=True, exist_ok=True)
    lock_folder(out, "--out")
    return {
        "env_id": args.env,
        "actor": actor,
        "held_out": list(held_out),
        "calibration": list(calibration),
        "steps": args.steps,
        "finetune_rounds": args.finetune_rounds,
        "out": out,
        "input_path": input_path,
    }


def evaluate(
    env_id: str,
    actor,
    held_out: list[int],
    calibration: list[int],
    out: Path,
    steps=None,
    input_path: str = HOST_INPUT,
    finetune_rounds: int = 0,
    recipe=None,
) -> dict:
    """Calibrate, convert into ``out / NET`` by ``recipe`` (None: ``DEFAULT``) with ``finetune_rounds``, fly
    (the SDNN on ``input_path``, ``netx.run_config.INPUT_PATHS``); the table's row (JSON-ready)."""
    import numpy as np
    import torch

    from neuroflyer.envs.gym_env import fly_gym, stacked_observations
    from neuroflyer.models.actor import ActorController
    from neuroflyer.models.weight_floor import eight_bit_weights
    from neuroflyer.netx.convert import convert
    from neuroflyer.netx.finetune.netx_file import float_actor, read_params
    from neuroflyer.netx.recipe import DEFAULT

    ann = ActorController(actor)
    cal = fly_gym(ann, env_id, calibration, steps)
    obs = stacked_observations(cal)
    start = time.perf_counter()
    recipe = (recipe or DEFAULT).replace(finetune_rounds=finetune_rounds)  # 0: DEFAULT itself
    path = convert(
        actor, out=out / NET, calibration=obs, recipe=recipe, rollout=env_id if finetune_rounds else None
    )
    convert_s = time.perf_counter() - start
    sdnn, counts = _fly_sdnn(path, env_id, held_out, steps, input_path)
    ann_eps = fly_gym(ann, env_id, held_out, steps)
    floor_eps = fly_gym(ActorController(eight_bit_weights(actor)), env_id, held_out, steps)
    file_floor_eps = fly_gym(ActorController(float_actor(read_params(path)[0])), env_id, held_out, steps)
    rng = np.random.default_rng(held_out[0])
    linears = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)]  # a Tanh may end the actor
    n_out = linears[-1].out_features
    random_eps = fly_gym(lambda o: rng.uniform(-1.0, 1.0, (len(o), n_out)), env_id, held_out, steps)
    row = {
        "env": env_id,
        "episodes": len(held_out),
        "held_out_seeds": [held_out[0], held_out[-1]],
        "calibration_seeds": [calibration[0], calibration[-1]],
        "ann": _returns(ann_eps),
        "sdnn": _returns(sdnn),
        "floor_8bit": _returns(floor_eps),
        "floor_file": _returns(file_floor_eps),
        "finetune_rounds": finetune_rounds,
        "random": _returns(random_eps),
        "convert_s": convert_s,
        **counts,
    }
    row["paired"] = paired(row["sdnn"], row["ann"])
    row["ann_self"] = None
    if len(held_out) > 1:
        more = range(held_out[-1] + 1, held_out[-1] + 1 + (SELF_FACTOR - 1) * len(held_out))
        others = [e.return_ for e in fly_gym(ann, env_id, more, steps)]
        row["ann_self"] = self_agreement([*row["ann"]["returns"], *others], len(held_out))
    return row


def _fly_sdnn(path, env_id, seeds, steps, input_path):
    """The SDNN's episodes (one emulator per episode, so each episode's counts are its own) and the figures."""
    from neuroflyer.envs.gym_env import fly_gym
    from neuroflyer.netx.emulator_controller import EmulatorController
    from neuroflyer.netx.validate import load_converted

    net, meta = load_converted(path)
    episodes, synops, macs, inferences, flight_violations = [], 0.0, 0.0, 0, 0
    for seed in seeds:
        controller = EmulatorController.of_network(path, net, meta, 1, input_path=input_path)
        episodes += fly_gym(controller, env_id, [seed], steps)
        c = controller.emulator.counts()
        synops += float(c.synops.sum()) * c.inferences
        macs = float(c.dense_macs.sum())
        inferences += c.inferences
        flight_violations += int(episodes[-1].counts.get("limit_violations", 0))
    report = meta.report or {}
    check = report.get("check", {})
    clock = meta.codec.clock
    return episodes, {
        "steps_per_control": clock.steps_per_control,
        "preroll_steps": clock.preroll_steps,
        "input_path": input_path,
        "synops_per_lava_step": synops / max(inferences, 1),
        "dense_macs": macs,
        "synops_fraction": synops / max(inferences, 1) / max(macs, 1.0),
        "report_limit_violations": report_limits(report),
        "report_warnings": list(report.get("warnings", [])),
        "check_limit_violations": int(check.get("violations_total", 0)),
        "check": {
            key: check[key]
            for key in ("on", "episodes", "action_error", "saturated_fraction", "vth_mant", "peak_fraction")
            if key in check
        },
        "flight_limit_violations": flight_violations,
        "finetune": report.get("finetune"),
    }


def report_limits(report: dict) -> int:
    """The conversion report's limits reached on the fit observations: one per layer and limit (its warnings
    say the same in words, among others that are not limits)."""
    from neuroflyer.netx.conversion_report import limits_reached

    return sum(len(limits_reached(e)) for e in report.get("layers", []))


def _returns(episodes) -> dict:
    values = [e.return_ for e in episodes]
    return {
        "mean": statistics.fmean(values),
        "sd": statistics.stdev(values) if len(values) > 1 else 0.0,
        "mean_length": statistics.fmean(e.length for e in episodes),
        "returns": values,
    }


def paired(sdnn: dict, ann: dict) -> dict:
    """SDNN - ANN return per held-out seed (both fly the same seeds): mean and standard error, and both as a
    fraction of the ANN's mean. The seeds' own difficulty cancels, so the SE is of the conversion's effect::

        d_i = R_sdnn(seed_i) - R_ann(seed_i),   mean d,   SE = sd(d) / sqrt(n)
    """
    d = [s - a for s, a in zip(sdnn["returns"], ann["returns"], strict=True)]
    se = statistics.stdev(d) / len(d) ** 0.5 if len(d) > 1 else 0.0
    scale = abs(ann["mean"]) or 1.0
    return {
        "mean": statistics.fmean(d),
        "se": se,
        "fraction": statistics.fmean(d) / scale,
        "fraction_se": se / scale,
    }


def self_agreement(returns: list[float], n: int, target: float = TARGET, splits: int = 10000) -> dict:
    """How far the mean of ``n`` of one policy's episodes lies from the mean of ``n`` others: over ``splits``
    random splits of ``returns`` (at least 2 n, one per seed), two disjoint sets A and B of ``n`` each::

        ratio = mean(A) / mean(B),   reach = P(ratio >= target),   low, high = its 5th and 95th percentiles

    A conversion that flies exactly as the ANN does, on other seeds, meets ``target`` with probability
    ``reach``; an SDNN whose share of the ANN's return lies within [low, high] is one ``n`` episodes cannot tell
    from the ANN itself. Seeded, so the same returns give the same figures."""
    import numpy as np

    r = np.asarray(returns, dtype=np.float64)
    if n < 1 or len(r) < 2 * n:
        raise ValueError(f"self agreement needs at least {2 * n} returns for sets of {n}, got {len(r)}")
    rng = np.random.default_rng(0)
    order = np.argsort(rng.random((splits, len(r))), axis=1)[:, : 2 * n]
    a, b = r[order[:, :n]].mean(axis=1), r[order[:, n:]].mean(axis=1)
    ratio = a / np.where(b == 0, np.nan, b)
    ratio = ratio[np.isfinite(ratio)]
    return {
        "episodes": len(r),
        "n": n,
        "target": target,
        "reach": float(np.mean(ratio >= target)),
        "low": float(np.percentile(ratio, 5)),
        "high": float(np.percentile(ratio, 95)),
    }


def format_table(rows: list[dict]) -> str:
    """The Markdown table of ``evaluate``'s rows."""
    lines = [
        "| task | ANN | SDNN (% of ANN) | 8-bit-weight ANN (% of ANN) | file's weights, float (% of ANN) "
        "| random | K | synops / dense MACs | limit violations (report / check / flights) | convert (s) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        ann = r["ann"]["mean"]
        lines.append(
            f"| {r['env']} | {ann:.1f} ± {r['ann']['sd']:.1f} | {_cell(r, 'sdnn')} | {_cell(r, 'floor_8bit')} "
            f"| {_cell(r, 'floor_file')} "
            f"| {r['random']['mean']:.1f} | {r['steps_per_control']} | {100 * r['synops_fraction']:.1f} % "
            f"| {r['report_limit_violations']} / {r['check_limit_violations']} / {r['flight_limit_violations']} "
            f"| {r['convert_s']:.0f} |"
        )
    for r in rows:
        p = r["paired"]
        lines.append(
            f"{r['env']}: SDNN - ANN per held-out seed {p['mean']:+.1f} ± {p['se']:.1f} (SE), "
            f"{100 * p['fraction']:+.1f} ± {100 * p['fraction_se']:.1f} % of the ANN's mean"
        )
        if r.get("ann_self"):
            lines.append(_self_line(r))
    lines.append(
        f"{rows[0]['episodes']} held-out episodes (seeds {rows[0]['held_out_seeds'][0]}-"
        f"{rows[0]['held_out_seeds'][1]}), mean ± SD of the return; calibration on seeds "
        f"{rows[0]['calibration_seeds'][0]}-{rows[0]['calibration_seeds'][1]}"
    )
    return "\n".join(lines)


def format_finetune(block: dict) -> str:
    """The finetune stage's rounds (the report's ``finetune`` block), one line each, and the kept one."""
    lines = [f"finetune: kept round {block['kept_round']} of {len(block['history']) - 1}"]
    for h in block["history"]:
        score = "-" if h.get("score") is None else f"{h['score']:.1f}"
        lines.append(
            f"  round {h['round']}: check error mean {h['error_mean']:.4f}, {h['violations_total']} violations, "
            f"peak {h['peak_fraction']:.2f}; flights ({h.get('flight_episodes', 0)} episodes): score {score}, "
            f"{h.get('flight_violations', 0)} violations, peak {h.get('flight_peak', 0.0):.2f} of a limit"
        )
    return "\n".join(lines)


def _self_line(row: dict) -> str:
    s, verdict = row["ann_self"], ""
    if row["ann"]["mean"] > 0:
        share = row["sdnn"]["mean"] / row["ann"]["mean"]
        inside = s["low"] <= share <= s["high"]
        verdict = f"; the SDNN's {100 * share:.1f} % is {'inside' if inside else 'outside'} it"
    return (
        f"{row['env']}: the ANN against itself ({s['episodes']} episodes, {s['n']} against {s['n']} others): "
        f"reaches {100 * s['target']:.0f} % of the others' mean in {100 * s['reach']:.0f} % of random splits, "
        f"5-95 % range {100 * s['low']:.1f}-{100 * s['high']:.1f} %{verdict}"
    )


def _cell(row: dict, key: str) -> str:
    s, ann = row[key], row["ann"]["mean"]
    share = f" ({100 * s['mean'] / ann:.1f} %)" if ann > 0 else ""
    return f"{s['mean']:.1f} ± {s['sd']:.1f}{share}"
