"""Fixtures shared by the netx tests: a synthetic actor, its calibration observations, its exported file."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def actor():
    from neuroflyer.netx.synthetic import scaled_random_actor

    return scaled_random_actor(0)


@pytest.fixture(scope="session")
def calibration_obs():
    from neuroflyer.netx.synthetic import episode_observations

    return episode_observations(2, 300, seed=7)


@pytest.fixture(scope="session")
def exported(tmp_path_factory, actor, calibration_obs):
    from neuroflyer.netx.convert import convert_actor
    from neuroflyer.netx.recipe import PLAIN

    path = tmp_path_factory.mktemp("netx") / "actor.net"
    paper = PLAIN.replace(threshold=0.1)  # the paper's threshold, vThMant 6, that the tests of this file name
    return convert_actor(actor, calibration_obs, path, paper, source_sha256="ab" * 32)
