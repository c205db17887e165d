"""The environment process: its interface, and its model against AstrobeeEnv stepped by hand (Lava's style:
a ring-buffer source into the process, a sink out, compared with a numpy reference)."""

import dataclasses

import numpy as np
import pytest
from lava.magma.core.run_conditions import RunSteps
from lava.proc.io import sink, source

from neuroflyer.envs import AstrobeeEnv, EnvConfig
from neuroflyer.envs.episode import new_record_file, read_record
from neuroflyer.netx.host import ControlClock
from neuroflyer.netx.run_config import sim_config
from neuroflyer.processes.mujoco_env.process import MujocoEnv


def test_process_interface():
    env = MujocoEnv(seed=4, clock=ControlClock(3), task="random", episode_length=7, thrust_scale=0.9)
    cfg = env.proc_params["env_cfg"]
    assert env.act_in.shape == (6,) and env.obs_out.shape == (12,)
    assert env.qpos.shape == (7,) and env.goal_quat.shape == (4,)
    assert (cfg.task.name, cfg.episode_length, cfg.thrust_scale) == ("random", 7, 0.9)
    assert cfg.auto_reset is False, "one recorded episode: the env must never reset itself"
    assert env.proc_params["seed"] == 4 and env.clock == ControlClock(3)
    with pytest.raises(ValueError, match="clock must be a ControlClock"):
        MujocoEnv(seed=0, clock=0)


@pytest.mark.parametrize("preroll", [0, 2])
def test_model_steps_the_same_env(tmp_path, preroll):
    k, length, seed = 2, 3, 11
    steps = preroll + 9  # 3 Lava steps past the end: the env must hold and ignore actions
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 6))
    cfg = dataclasses.replace(EnvConfig(), episode_length=length)
    record = str(tmp_path / "record.npy")
    new_record_file(record, length)
    env = MujocoEnv(seed=seed, clock=ControlClock(k, preroll), env_cfg=cfg, task="random", record_path=record)
    src = source.RingBuffer(data=actions.T.copy())
    out = sink.RingBuffer(shape=(12,), buffer=steps)
    src.s_out.connect(env.act_in)
    env.obs_out.connect(out.a_in)
    extra = {source.RingBuffer: source.PySendModelFloat, sink.RingBuffer: sink.PyReceiveModelFloat}
    try:
        env.run(condition=RunSteps(num_steps=steps), run_cfg=sim_config(extra=extra))
        sent = out.data.get().T
        qpos = env.qpos.get()
        counters = [
            int(getattr(env, name).get()[0]) for name in ("control_step", "lava_step", "done", "failed")
        ]
        goal = env.goal_pos.get()
    finally:
        env.stop()

    ref = AstrobeeEnv(
        dataclasses.replace(cfg, auto_reset=False, task=dataclasses.replace(cfg.task, name="random"))
    )
    obs = ref.reset(seeds=[seed])[0]
    expected_sent, applied, held_obs, errors = [], [], [], []
    for t in range(1, steps + 1):
        expected_sent.append(obs)
        if t > preroll and (t - preroll) % k == 0 and len(applied) < length:
            held_obs.append(obs)
            applied.append(actions[t - 1])
            result = ref.step(actions[t - 1][None])
            obs = result.obs[0]
            errors.append(result.info["position_error_m"][0])
    np.testing.assert_array_equal(sent, np.array(expected_sent), err_msg="observations sent per Lava step")
    got = read_record(record, "random", seed, cfg.control_dt)
    np.testing.assert_array_equal(got.actions, np.array(applied), err_msg="applied actions")
    np.testing.assert_array_equal(got.observations, np.array(held_obs))
    np.testing.assert_array_equal(got.position_error_m, np.array(errors))
    np.testing.assert_array_equal(qpos, ref.qpos[0])
    np.testing.assert_array_equal(got.steps["qpos"][-1], ref.qpos[0])
    np.testing.assert_array_equal(goal, ref.goal_pos[0])
    assert counters == [length, steps, 1, 0], f"{counters=}"
