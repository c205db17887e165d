"""The README's library example runs word for word: the public face a researcher meets first."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_example() -> str:
    """The Python block after the README's ``<!-- example: ... -->`` marker, exactly as a reader copies it."""
    text = README.read_text()
    match = re.search(r"<!-- example:[^>]*-->\s*```python\n(.*?)```", text, re.S)
    assert match, "README.md lost its library example"
    return match.group(1)


def test_the_readme_example_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # it writes my_actor.net into the working folder
    exec(compile(readme_example(), str(README), "exec"), {"__name__": "readme_example"})
    printed = capsys.readouterr().out.splitlines()
    assert re.fullmatch(r"\d+\.\d cm to go after 20 control steps", printed[0]), printed
    assert (tmp_path / "my_actor.net").is_file()
    assert len(printed[-1].strip("[]").split()) == 4, "the converted 8-32-32-4 actor gives four actions"
