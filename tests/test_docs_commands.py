"""Every command line that README.md and docs/*.md show composes with the shipped conf/.

Each ``torchhmc-track|evaluate|synth|draw ...`` line in a shell block or inline code is
read, its ``key=value`` overrides composed by Hydra's compose API (no job runs): an
unknown key, a group option that does not exist or a malformed override fails here, not
in a user's shell. Placeholders (``DIR``, ``NAME``, ``[runs=R]``) are left out, a sweep
(``filter=qrs,apf``) composes its first value, and a launcher whose plugin lives in an
environment of its own (``hydra/launcher=ray``: docs/study.md) is skipped when absent.
"""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

ROOT = Path(__file__).resolve().parents[1]
APPS = {"torchhmc-track": "track", "torchhmc-evaluate": "evaluate", "torchhmc-synth": "synth"}
APPS["torchhmc-draw"] = "draw"
COMMAND = re.compile(r"(?:\S+/)?(torchhmc-(?:track|evaluate|synth|draw))\s+(.*)")
#: Values that stand for what the user fills in (DIR, NAME_OR_PATH, RUN_DIR, B, R, ...).
PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*$|\.\.\.")
#: Launcher plugins installed apart (docs/study.md): the module each needs.
PLUGINS = {"hydra/launcher=ray": "hydra_plugins.hydra_ray_launcher"}


def documented_commands() -> list[tuple[str, str, str]]:
    """(file, app, arguments) of every command line in README.md and docs/*.md."""
    found = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = path.read_text()
        for block in re.findall(r"```(?:sh|bash|console|shell)?\n(.*?)```", text, re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.strip().removeprefix("$ ")
                line = line.split(" #")[0].split("&&")[0].split("|")[0].strip()
                match = COMMAND.match(line)
                if match:
                    found.append((path.name, match.group(1), match.group(2)))
        for match in re.finditer(r"`(torchhmc-(?:track|evaluate|synth|draw)) ([^`]*)`", text):
            found.append((path.name, match.group(1), match.group(2)))
    return found


def overrides_of(arguments: str) -> list[str] | None:
    """The composable overrides of one command's arguments; None to skip the command
    (a launcher plugin that is not installed)."""
    try:
        words = shlex.split(arguments)
    except ValueError:  # an unbalanced quote in prose: the words as they stand
        words = arguments.split()
    overrides = []
    for word in words:
        word = word.strip("[]")
        if "=" not in word or word.startswith("-"):
            continue
        if word in PLUGINS and importlib.util.find_spec(PLUGINS[word]) is None:
            return None
        key, value = word.split("=", 1)
        if PLACEHOLDER.search(value) or value.startswith("..."):
            continue
        if "," in value and not value.startswith("["):  # a sweep: its first value
            value = value.split(",")[0]
        overrides.append(f"{key}={value}")
    return overrides


COMMANDS = documented_commands()


def test_the_docs_show_commands() -> None:
    assert len(COMMANDS) >= 30  # the reader finds them (a broken pattern finds none)


@pytest.mark.parametrize(
    ("source", "app", "arguments"),
    COMMANDS,
    ids=[f"{source}-{app}-{i}" for i, (source, app, _) in enumerate(COMMANDS)],
)
def test_a_documented_command_composes(source: str, app: str, arguments: str) -> None:
    overrides = overrides_of(arguments)
    if overrides is None:
        pytest.skip(f"{source}: a launcher plugin installed apart ({arguments[:60]})")
    with initialize_config_module("torchhmc.conf", version_base="1.3"):
        compose(APPS[app], overrides=overrides)


def test_a_wrong_key_fails_to_compose() -> None:
    """The check can fail: a key the conf lacks is refused (as a typo in a doc would be)."""
    with (
        pytest.raises(Exception, match="budgett"),
        initialize_config_module("torchhmc.conf", version_base="1.3"),
    ):
        compose("track", overrides=overrides_of("data=default budgett=5") or [])
