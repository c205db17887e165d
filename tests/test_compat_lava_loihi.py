"""The Lava shim's version check where lava-loihi is installed: it names the lava-nc the installed lava-loihi
declares and what to do, and says nothing where lava-loihi is absent or fits."""

import importlib.metadata

import pytest

from neuroflyer.compat import UnsupportedVersion, lava


def _installed(monkeypatch, versions: dict, loihi_requires: list[str]):
    real_version, real_requires = importlib.metadata.version, importlib.metadata.requires

    def version(dist):
        if dist in versions:
            return versions[dist]
        if dist == "lava-loihi":
            raise importlib.metadata.PackageNotFoundError(dist)
        return real_version(dist)

    def requires(dist):
        return loihi_requires if dist == "lava-loihi" else real_requires(dist)

    monkeypatch.setattr(importlib.metadata, "version", version)
    monkeypatch.setattr(importlib.metadata, "requires", requires)


def test_no_lava_loihi_no_conflict(monkeypatch):
    _installed(monkeypatch, {}, [])
    assert lava.loihi_needs() is None and lava.loihi_conflict() is None


def test_a_lava_loihi_for_this_lava_nc_fits(monkeypatch):
    _installed(
        monkeypatch, {"lava-loihi": "0.7.0", "lava-nc": "0.10.0"}, ["lava-nc (>=0.10.0,<0.11)", "numpy"]
    )
    assert lava.loihi_needs() == ("0.7.0", ">=0.10.0,<0.11")
    assert lava.loihi_conflict() is None


def test_a_lava_loihi_for_another_lava_nc_says_which_and_what_to_do(monkeypatch):
    _installed(monkeypatch, {"lava-loihi": "0.9.1", "lava-nc": "0.10.0"}, ["lava-nc==0.11.0"])
    message = lava.loihi_conflict()
    assert "lava-loihi 0.9.1 needs lava-nc ==0.11.0" in message and "lava-nc 0.10.0 exactly" in message
    assert "NF_LOIHI_WHEELS" in message and "built for lava-nc 0.10.0" in message and "\n" not in message


def test_the_shim_names_lava_loihi_when_lava_nc_was_replaced(monkeypatch):
    # lava-loihi installed with its dependencies pulled lava-nc 0.11.0 in: the runner refuses, saying why.
    _installed(monkeypatch, {"lava-loihi": "0.9.1", "lava-nc": "0.11.0"}, ["lava-nc>=0.11"])
    with pytest.raises(UnsupportedVersion, match="lava-loihi 0.9.1 needs lava-nc >=0.11") as info:
        lava.require()
    assert "found 0.11.0" in str(info.value) and "NF_LOIHI_WHEELS" in str(info.value)
