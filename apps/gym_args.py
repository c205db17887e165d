"""What ``eval --env`` and ``train --env`` take of their command's options: the rest are refused, not ignored.

A Gymnasium run shares its command's parser with the Astrobee run (``eval``'s backends, flight conditions,
Lava and board options, workers; ``train``'s resume, randomisation and curriculum). Every option of that parser
whose value is not its default and which the Gymnasium run does not use is one line, exit 2
(``refuse_unused``); a new option of the command is refused there until the run takes it.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable


def given_options(
    args: argparse.Namespace, configure: Callable[[argparse.ArgumentParser], None]
) -> list[str]:
    """The options of ``configure``'s parser whose value in ``args`` is not the default, as ``--flag`` names
    (every option here is spelled ``--`` + its destination with ``-`` for ``_``), in the parser's order."""
    parser = argparse.ArgumentParser(add_help=False)
    configure(parser)
    defaults = vars(parser.parse_args([]))
    return [
        "--" + dest.replace("_", "-")
        for dest, default in defaults.items()
        if hasattr(args, dest) and getattr(args, dest) != default
    ]


def refuse_unused(
    args: argparse.Namespace,
    configure: Callable[[argparse.ArgumentParser], None],
    used: Iterable[str],
    command: str,
    error: type[Exception],
) -> None:
    """Raise ``error`` naming the first option ``args`` gives (``given_options``) that is not in ``used``
    (``--flag`` names): ``"--stress is an Astrobee option; eval --env does not take it"``."""
    used = set(used)
    refused = [flag for flag in given_options(args, configure) if flag not in used]
    if refused:
        raise error(f"{refused[0]} is an Astrobee option; {command} does not take it")
