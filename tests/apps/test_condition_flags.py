"""The flight-condition flags of fly, eval and train, and the SDNN's --steps-per-control."""

import argparse

import pytest

from neuroflyer.apps.condition_flags import (
    ConditionError,
    add_condition_args,
    add_steps_per_control_arg,
    check_steps_per_control,
    conditions_from_args,
    pipeline_delay,
    pipelined_success,
)
from neuroflyer.envs import EnvConfig, eval_env_config
from neuroflyer.envs.actuation import ASTROBEE_ACTUATOR_TAU_S
from neuroflyer.envs.robot import ISS_COM_OFFSET_M
from neuroflyer.envs.stress import combined_conditions
from neuroflyer.errors import NeuroflyerError


def parse(*argv):
    parser = argparse.ArgumentParser()
    add_condition_args(parser)
    add_steps_per_control_arg(parser)
    return parser.parse_args(argv)


def test_no_flags_leave_the_ideal_robot():
    assert conditions_from_args(parse()) == {}


def test_every_flag_becomes_its_env_config_field():
    args = parse(
        "--action-delay",
        "2",
        "--obs-noise",
        "0.005,0.5",
        "--actuator-tau",
        "0.1",
        "--com-offset",
        "0.001,-0.002,0",
        "--init-velocity",
        "0.05,0.02",
        "--thrust-scale",
        "0.8",
        "--mass-scale",
        "1.2",
    )
    out = conditions_from_args(args)
    assert out == {
        "action_delay": 2,
        "obs_noise_position": 0.005,
        "obs_noise_attitude_deg": 0.5,
        "actuator_tau": 0.1,
        "com_offset": [0.001, -0.002, 0.0],
        "init_lin_vel": 0.05,
        "init_ang_vel": 0.02,
        "thrust_scale": 0.8,
        "mass_scale": 1.2,
    }
    cfg = eval_env_config("random", **out)
    assert cfg.com_offset == (0.001, -0.002, 0.0) and cfg.action_delay == 2


def test_shorthands_astrobee_lag_and_the_flight_unit_com_and_explicit_velocity_noise():
    out = conditions_from_args(
        parse("--actuator-tau", "--com-offset", "iss", "--obs-noise", "0.01,1,0.002,0.003")
    )
    assert conditions_from_args(parse("--com-offset=-0.003,0,0.001"))["com_offset"] == [-0.003, 0.0, 0.001]
    assert out["actuator_tau"] == ASTROBEE_ACTUATOR_TAU_S
    assert tuple(out["com_offset"]) == ISS_COM_OFFSET_M
    assert (out["obs_noise_lin_vel"], out["obs_noise_ang_vel"]) == (0.002, 0.003)


@pytest.mark.parametrize(
    "argv, words",
    [
        (("--action-delay", "-1"), ">= 0"),
        (("--com-offset=-0.1,x,0",), "X,Y,Z"),
        (("--action-delay", "1.5"), "whole number"),
        (("--action-delay", "two"), "whole number"),
        (("--action-delay", "200"), "not shorter than the episode"),
        (("--obs-noise=-0.005,0.5",), ">= 0"),
        (("--obs-noise", "0.005"), "2 or 4 comma-separated"),
        (("--obs-noise", "0.005,x"), "POS_M,ATT_DEG"),
        (("--actuator-tau", "-0.1"), ">= 0"),
        (("--actuator-tau", "nan"), "--actuator-tau"),
        (("--com-offset", "0.01,0"), "3 comma-separated"),
        (("--init-velocity", "0.05"), "LIN,ANG"),
        (("--init-velocity", "0.05,-1"), ">= 0"),
        (("--thrust-scale", "0"), "above 0"),
    ],
)
def test_bad_values_get_an_error_naming_the_flag(argv, words):
    with pytest.raises(ConditionError) as err:
        conditions_from_args(parse(*argv))
    assert isinstance(err.value, NeuroflyerError)
    assert argv[0].split("=")[0] in str(err.value) and words in str(err.value)


def test_a_delay_must_be_shorter_than_the_episode_flown():
    assert conditions_from_args(parse("--action-delay", "9"), episode_length=10)["action_delay"] == 9
    with pytest.raises(ConditionError, match="10 control steps"):
        conditions_from_args(parse("--action-delay", "10"), episode_length=10)
    assert EnvConfig().episode_length == 200


def test_the_pipeline_latency_of_each_k():
    # K Lava steps per control step through 3 Dense layers: K = 1 reads an observation 3 control steps old.
    assert [pipeline_delay(k) for k in (1, 2, 3, 4, 8)] == [3, 1, 1, 0, 0]


def test_steps_per_control_is_refused_where_it_cannot_fly_and_says_why():
    assert check_steps_per_control(None, ["torch"]) is None
    assert check_steps_per_control(4, ["emulator", "lava-cpu"]) == 4  # not pipelined: nothing to check
    with pytest.raises(ConditionError, match="SDNN backends"):
        check_steps_per_control(4, ["torch", "emulator"])
    with pytest.raises(ConditionError, match=">= 1"):
        check_steps_per_control(0, ["emulator"])


def test_a_pipelined_k_is_flown_first_and_refused_with_what_it_reached():
    seeds = range(100000, 100010)
    # The shipped SDNN holds the goals at K = 1 on the ideal robot, so K = 1 flies there...
    assert check_steps_per_control(1, ["emulator"], seeds=seeds) == 1
    # ...but not with two more control steps of delay on top of the pipeline's three.
    assert pipelined_success(1, None, {"action_delay": 2}, seeds) < 0.99
    with pytest.raises(ConditionError) as err:
        check_steps_per_control(1, ["emulator"], conditions={"action_delay": 2}, seeds=seeds)
    message = str(err.value)
    assert "3 control step(s) old (5 with --action-delay 2)" in message
    assert f"{100 * pipelined_success(1, None, {'action_delay': 2}, seeds):.1f} %" in message
    assert "K >= 4" in message


@pytest.mark.slow
def test_the_lava_environment_process_flies_every_condition_as_the_emulator_does():
    """The Lava closed loop (one robot in the MujocoEnv process) and the batched emulator: the same actions."""
    import numpy as np

    from neuroflyer.envs import fly
    from neuroflyer.models.shipped import DEFAULT_NET
    from neuroflyer.netx.emulator_controller import EmulatorController
    from neuroflyer.processes.closed_loop import fly_lava_episodes

    cfg = eval_env_config("random", **combined_conditions(), episode_length=30)
    lava = fly_lava_episodes("lava-cpu", DEFAULT_NET, cfg, [100003])[0]
    batched = fly(EmulatorController.from_file(DEFAULT_NET, 2, input_path="host"), cfg, [100002, 100003])[1]
    np.testing.assert_array_equal(lava.actions, batched.actions)
    np.testing.assert_array_equal(lava.steps["qpos"], batched.steps["qpos"])
