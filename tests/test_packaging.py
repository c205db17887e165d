"""The wheel must hold every package folder: setuptools only packs the packages pyproject lists."""

from pathlib import Path

import tomli

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed_for_the_wheel():
    cfg = tomli.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = set()
    for name, folder in cfg["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([name, *rel.parts]))
    assert (
        found == listed
    ), f"missing from pyproject: {sorted(found - listed)}; stale: {sorted(listed - found)}"
