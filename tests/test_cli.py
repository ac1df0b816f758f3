"""The ``ovgjax`` command line: every subcommand's --help lists its flags."""

import re

import pytest

from ovgjax.cli import main
from ovgjax.sim.warp_render import available as warp_available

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
    (["bench", "odometry"], "--driver"),
    (["bench", "warp"], "--batches"),
]


@pytest.mark.parametrize("argv,flag", COMMANDS, ids=[" ".join(c) for c, _ in COMMANDS])
def test_every_subcommand_help_lists_its_flags(argv, flag, capsys):
    with pytest.raises(SystemExit) as done:
        main([*argv, "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: ovgjax {' '.join(argv)}"), out[:200]
    assert flag in out and "-h, --help" in out
    # Every option has its one-line description (and so its default, from the formatter).
    options = out.split("options:", 1)[-1].splitlines()
    undescribed = []
    for i, line in enumerate(options):
        if re.match(r"^  -", line):
            described_here = re.search(r"\S {2,}\S", line.strip())
            next_line = options[i + 1] if i + 1 < len(options) else ""
            if not described_here and not re.match(r"^ {6,}\S", next_line):
                undescribed.append(line.strip())
    assert not undescribed, undescribed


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


# (argv, text the error must hold): numbers out of range end with exit 2 before anything is built.
BAD_NUMBERS = [
    (["train", "--batch", "0"], "--batch: must be a positive integer, got 0"),
    (["train", "--batch", "-4"], "--batch: must be a positive integer, got -4"),
    (["train", "--chunk", "0"], "--chunk: must be a positive integer, got 0"),
    (["train", "--steps", "0"], "--steps: must be a positive integer, got 0"),
    (["train", "--lr", "nan"], "--lr: must be a finite number > 0, got 'nan'"),
    (["train", "--lr", "-1"], "--lr: must be a finite number > 0, got -1.0"),
    (["train", "--epochs", "0"], "--epochs: must be a finite number > 0, got 0.0"),
    (["train", "--beta", "-1"], "--beta: must be a finite number >= 0, got -1.0"),
    (["train", "--dropout", "1.5"], "--dropout: must be a number in [0, 1), got 1.5"),
    (["train", "--out-depth", "1"], "--out-depth: must be an integer >= 2, got 1"),
    (["train", "--seeds", "1,1"], "--seeds needs distinct integers"),
    (["train", "--steps", "150", "--chunk", "100"], "--steps (150) must be a multiple of --chunk (100)"),
    (["sweep", "--lr", "3e-4,nan"], "--lr and --beta take comma-separated numbers"),
    (["sweep", "--steps", "0"], "--steps: must be a positive integer, got 0"),
    (["eval", "--batch", "0"], "--batch: must be a positive integer, got 0"),
    (["eval", "--max-episodes", "0"], "--max-episodes: must be a positive integer, got 0"),
    (["eval", "--max-steps", "-5"], "--max-steps: must be a positive integer, got -5"),
    (["eval", "--agents", "ovgnav,nobody"], "unknown agent(s) ['nobody']"),
    (["eval", "--settings", "foggy"], "--settings takes clean and/or noisy"),
    (["eval", "--agents", "random", "--episodes", "nowhere.json"], "nowhere.json: cannot read the episode set"),
    (["generate", "ovgs", "--max-episodes", "0"], "--max-episodes: must be a positive integer, got 0"),
    (["generate", "ovgs", "--batch", "0"], "--batch: must be a positive integer, got 0"),
    (["generate", "ovgs", "--time-budget", "-1"], "--time-budget: must be a finite number > 0, got -1.0"),
    (["generate", "ovgs", "--policy", "oracle:x"], "oracle:x"),
    (["view", "episode", "--steps", "0"], "--steps: must be a positive integer, got 0"),
    (["view", "episode", "--noise", "-1"], "--noise: must be a finite number >= 0, got -1.0"),
    (["view", "house", "--seed", "1", "--max-rooms", "0"], "--max-rooms: must be a positive integer, got 0"),
    (["view", "ovg", "--steps", "-1"], "--steps: must be a positive integer, got -1"),
    (["build", "commonsense", "x.tsv", "--top-k", "0"], "--top-k: must be a positive integer, got 0"),
    (["bench", "kernels", "--batches", "1,0"], "--batches: must be comma-separated positive integers, got '1,0'"),
    (["bench", "sim", "--steps", "0"], "--steps: must be a positive integer, got 0"),
    (["bench", "eval", "--budget-s", "-1"], "--budget-s: must be a finite number > 0, got -1.0"),
    (["bench", "train", "--batches", "x"], "--batches: must be comma-separated positive integers, got 'x'"),
    (["eval", "--renderer", "optix"], "--renderer: must be one of jax, warp, got 'optix'"),
    (["generate", "ovgs", "--renderer", "optix"], "--renderer: must be one of jax, warp, got 'optix'"),
    (["bench", "eval", "--renderers", "jax,optix"], "--renderers: must be one of jax, warp, got 'optix'"),
]


@pytest.mark.parametrize("argv,message", BAD_NUMBERS, ids=[" ".join(c) for c, _ in BAD_NUMBERS])
def test_bad_input_exits_2_naming_the_flag(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written; an empty folder shows it
    with pytest.raises(SystemExit) as done:
        main(argv)
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err[-500:]
    assert not any(tmp_path.iterdir())


def test_progress_off_a_terminal_writes_lines_and_counts_only_this_calls_work(monkeypatch):
    import io

    from ovgjax import progress

    now = [0.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: now[0])
    out = io.StringIO()  # not a terminal: plain lines, no carriage returns
    bar = progress.Progress(10, "train", start=6, stream=out, every=0.0)
    for t, done in ((50.0, 7), (60.0, 8), (70.0, 9)):  # 50 s of compiling and a chunk, then 10 s a chunk
        now[0] = t
        bar.update(done, f"loss {done}")
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and lines[0] == "train: 6/10, compiling"
    assert lines[1].startswith("train: 7/10") and "eta   ?" not in lines[1]
    # After a resume at 6 of 10 the ETA counts the chunks of this call after the first (compile) one.
    assert "9/10" in lines[3] and "eta  10.0s" in lines[3], lines


@pytest.mark.skipif(warp_available(), reason="MJX's Warp implementation is installed here")
@pytest.mark.parametrize("argv", [["eval", "--renderer", "warp"], ["generate", "ovgs", "--renderer", "warp"]])
def test_the_warp_renderer_without_its_extra_says_how_to_install_it(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as done:
        main(argv)
    err = capsys.readouterr().err
    assert done.value.code == 2 and "pip install 'ovgjax[warp]'" in err and "--renderer" in err, err[-500:]
