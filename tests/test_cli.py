"""The ``ovgjax`` command line: every subcommand's --help lists its flags."""

import pytest

from ovgjax.cli import main

# (argv, a flag its help must list)
COMMANDS = [
    (["generate", "episodes"], "--preset"),
    (["generate", "ovgs"], "--policy"),
    (["train"], "--epochs"),
    (["sweep"], "--seeds"),
    (["eval"], "--agents"),
    (["demo"], "--out"),
    (["view", "house"], "--seed"),
    (["view", "episode"], "--seed"),
    (["view", "ovg"], "--seed"),
    (["build", "commonsense"], "--top-k"),
    (["build", "text-table"], "out"),
    (["bench", "kernels"], "--"),
    (["bench", "sim"], "--batches"),
    (["bench", "eval"], "--batches"),
    (["bench", "train"], "--batches"),
]


@pytest.mark.parametrize("argv,flag", COMMANDS, ids=[" ".join(c) for c, _ in COMMANDS])
def test_every_subcommand_help_lists_its_flags(argv, flag, capsys):
    with pytest.raises(SystemExit) as done:
        main([*argv, "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: ovgjax {' '.join(argv)}"), out[:200]
    assert flag in out and "-h, --help" in out


def test_top_level_and_group_help_list_their_choices(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    for name in ("bench", "generate", "train", "sweep", "eval", "view", "build", "demo"):
        assert name in out
    with pytest.raises(SystemExit) as done:
        main(["generate", "--help"])
    assert done.value.code == 0 and "episodes,ovgs" in capsys.readouterr().out.replace(" ", "")
