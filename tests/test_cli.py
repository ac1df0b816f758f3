"""The ``ovgjax`` command line: every subcommand's --help lists its flags."""

import json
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
    (["build", "commonsense"], "--fallback-to-name"),
    (["build", "text-table"], "out"),
    (["bench", "kernels"], "--"),
    (["bench", "sim"], "--batches"),
    (["bench", "eval"], "--batches"),
    (["bench", "loop"], "--against"),
    (["bench", "train"], "--batches"),
    (["bench", "odometry"], "--driver"),
    (["bench", "warp"], "--batches"),
    (["bench", "signal"], "--encoders"),
    (["bench", "prior"], "--thin"),
    (["bench", "world"], "--house"),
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
    (["generate", "ovgs", "--batch", "100000000"], "--batch 100000000 at --max-nodes 128 needs at least"),
    (["generate", "ovgs", "--time-budget", "-1"], "--time-budget: must be a finite number > 0, got -1.0"),
    (["generate", "ovgs", "--policy", "oracle:x"], "oracle:x"),
    (["view", "episode", "--steps", "0"], "--steps: must be a positive integer, got 0"),
    (["view", "episode", "--noise", "-1"], "--noise: must be a finite number >= 0, got -1.0"),
    (["view", "house", "--seed", "1", "--max-rooms", "0"], "--max-rooms: must be a positive integer, got 0"),
    (
        ["view", "house", "--seed", "1", "--min-rooms", "9", "--max-rooms", "3"],
        "--min-rooms 9 is more than --max-rooms 3",
    ),
    (["view", "episode", "--max-rooms", "1"], "--max-rooms: must be an integer >= 3, got 1"),
    (["view", "ovg", "--max-rooms", "2"], "--max-rooms: must be an integer >= 3, got 2"),
    (["view", "ovg", "--steps", "-1"], "--steps: must be a positive integer, got -1"),
    (["build", "commonsense", "x.tsv"], "the following arguments are required: --out"),
    (["build", "commonsense", "nowhere.tsv", "--out", "x.json"], "no such file: nowhere.tsv"),
    (["build", "text-table"], "the following arguments are required: out"),
    (["eval", "--agents", " , "], "--agents ' , ' names no agent"),
    (["eval", "--settings", ","], "--settings takes clean and/or noisy, got ','"),
    (["eval", "--agents", "random", "--record-agents", "bogus"], "--record-agents 'bogus': record only agents of"),
    (["eval", "--agents", "random,oracle", "--batch", "4", "--record", "3"], "--record 3: recordings are kept from"),
    (["bench", "loop", "--against-tree", "nowhere"], "--against-tree nowhere: no tree of ovgjax there"),
    (["bench", "loop", "--against", "HEAD", "--against-tree", "."], "--against and --against-tree: give one reference"),
    (["train", "--lr", "-1e-3"], "--lr: must be a finite number > 0, got -0.001"),
    (["sweep", "--lr", "-1e-3"], "--lr and --beta take comma-separated numbers"),
    (["train", "--seed", "18446744073709551617"], "--seed: must be at most 4294967295 (seeds are 32-bit)"),
    (["train", "--seeds", "0,18446744073709551617"], "--seeds must be comma-separated integers in [0, 2^32)"),
    (["eval", "--seed", "-1"], "--seed: must be an integer >= 0, got -1"),
    (["generate", "ovgs", "--seed", str(2**70)], "--seed: must be at most 4294967295"),
    (["train", "--steps", "10000000000"], "--steps: must be at most 2147483647"),
    (["train", "--batch", "10000000000"], "--batch: must be at most 2147483647"),
    (["eval", "--max-steps", "3000000000"], "--max-steps: must be at most 2147483647"),
    (["train", "--devices", "foo"], "--devices: invalid choice: 'foo'"),
    (["train", "--early-stop", "3"], "--early-stop needs --dev-houses"),
    (["bench", "train", "--dtypes", "float16"], "--dtypes takes float32 and/or bfloat16, got 'float16'"),
    (["bench", "sim", "--reference-solver=-1,-1"], "--reference-solver takes IT,LS (positive integers) or none"),
    (["bench", "signal", "--encoders", "clip"], "--encoders: choose from scene, area-mean, got 'clip'"),
    (["bench", "kernels", "--batches", "1,0"], "--batches: must be comma-separated positive integers, got '1,0'"),
    (["bench", "sim", "--steps", "0"], "--steps: must be a positive integer, got 0"),
    (["bench", "eval", "--budget-s", "-1"], "--budget-s: must be a finite number > 0, got -1.0"),
    (["bench", "train", "--batches", "x"], "--batches: must be comma-separated positive integers, got 'x'"),
    (["eval", "--renderer", "optix"], "--renderer: must be one of jax, warp, got 'optix'"),
    (["generate", "ovgs", "--renderer", "optix"], "--renderer: must be one of jax, warp, got 'optix'"),
    (["bench", "eval", "--renderers", "jax,optix"], "--renderers: must be one of jax, warp, got 'optix'"),
    (["bench", "loop", "--against", "no-such-revision"], "--against 'no-such-revision': not a commit of"),
    (["bench", "loop", "--preset", "mp3d"], "--preset 'mp3d': not one of"),
    (["bench", "loop", "--decide-share", "0"], "--decide-share: must be in (0, 1], got 0"),
    (["bench", "loop", "--against", "HEAD", "--against-xla-flags=-x"], "--against and --against-xla-flags: give one"),
    (["bench", "world", "--agents", "random,telepathy"], "--agents 'random,telepathy': choose from"),
    (["bench", "world", "--house", "rooms=3"], "--house 'rooms=3': take KEY=VALUE with KEY of"),
    (["bench", "world", "--house", "min_rooms=x"], "--house 'min_rooms=x': 'x' is not an integer"),
    (["bench", "world", "--house", "goal_room_share=2"], "goal_room_share 2.0 (must lie in (0, 1])"),
    (["bench", "world", "--detector-fp", "1.5"], "--detector-fp: must be a number in [0, 1], got 1.5"),
    (["bench", "world", "--geodesic-ratio", "nan"], "--geodesic-ratio: must be a finite number >= 0, got 'nan'"),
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


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    """Files a user might hand the commands, each wrong in one way: an episode
    set of the tiny preset with one field spoiled per copy, a store whose
    manifest lists its shards wrongly, a model folder with a string where a
    number belongs, scene files that are empty or another program's, a
    knowledge-base file with no AtLocation row, a file where a folder goes."""
    import gzip
    import json

    import numpy as np

    from ovgjax.model.io import save_model
    from ovgjax.model.ovgnet import OVGNetConfig, init
    from ovgjax.scene import PRESETS, episodes_to_json, generate_split, save_episodes

    root = tmp_path_factory.mktemp("bad")
    episodes, houses, _ = generate_split(PRESETS["tiny"], "val")
    good = episodes_to_json(episodes[:2], houses, PRESETS["tiny"], "val")
    save_episodes(root / "good.json", good)

    def spoiled(name, change):
        doc = json.loads(json.dumps(good))
        change(doc)
        save_episodes(root / name, doc)

    spoiled("far.json", lambda d: d["episodes"][0]["info"].update(geodesic_distance=1e9))
    first_goals = lambda d: next(iter(d["goals_by_category"].values()))
    spoiled("goal.json", lambda d: first_goals(d)[0].update(position=[1e9, 0.0, 1e9]))
    spoiled("view.json", lambda d: first_goals(d)[0]["view_points"][0]["agent_state"].update(position=[-50, 0, 50]))
    spoiled("rooms.json", lambda d: d["house_config"].update(max_rooms=-4))
    (root / "damaged.json.gz").write_bytes(gzip.compress(b'{"episodes": []}' * 40)[:30] + b"\x00" * 20)
    for name, shards, config in (
        ("store", {"file": None}, {}),  # shards not a list
        ("store-config", [], ["not", "an", "object"]),
        ("store-file", [{"file": None, "sha256": "0", "trajectories": 1, "snapshots": 1}], {}),
    ):
        for split in ("train", "val"):
            (root / name / split).mkdir(parents=True)
            (root / name / split / "manifest.json").write_text(
                json.dumps({"format": "ovgjax-ovg-store", "version": 3, "shards": shards, "config": config})
            )
    model = root / "model"
    cfg = OVGNetConfig(visual_dim=24, psi_dim=12, mu_dim=7, num_layers=1, width=4, head_width=4, out_hidden=4)
    save_model(model, init(__import__("jax").random.key(0), cfg), cfg)
    (model / "model.json").write_text(
        (model / "model.json").read_text().replace('"num_layers": 1', '"num_layers": "1"')
    )
    np.savez(root / "foreign.npz", x=np.zeros(3))
    (root / "scenes.tsv").write_text("house\tseed\n0\t1\n")
    np.savez(root / "empty.npz", **{f: np.zeros((0,)) for f in __import__("ovgjax").scene.SceneArrays._fields})
    (root / "junk.tsv").write_text("this\tis\tnot\tAtLocation\nnor\tthis\tone\n")
    (root / "a-file").write_text("not a folder\n")
    (root / "a-folder").mkdir()
    return root


# (argv with {root} for the files above, a phrase the one-line message must hold): each exits 2
# before anything compiles, and no file under {root} changes or appears.
BAD_FILES = [
    (["train", "--out", "{root}/a-file"], "--out {root}/a-file: it exists and is not a folder"),
    (["sweep", "--out", "{root}/a-file"], "--out {root}/a-file: it exists and is not a folder"),
    (["eval", "--agents", "random", "--out", "{root}/a-file"], "--out {root}/a-file: it exists and is not a folder"),
    (["generate", "ovgs", "--out", "{root}/a-file/x"], "{root}/a-file is a file, so {root}/a-file/x cannot be made"),
    (["generate", "episodes", "--out", "{root}/a-file"], "it exists and is not a folder"),
    (["bench", "kernels", "--out", "{root}/a-folder"], "--out {root}/a-folder: it is a folder, not a file"),
    (["bench", "signal", "--out", "{root}/a-folder"], "it is a folder, not a file"),
    (["eval", "--agents", "random", "--episodes", "{root}/far.json"], "differs from the house's"),
    (["eval", "--agents", "random", "--episodes", "{root}/goal.json"], "is farther than 0.5 m from every"),
    (["eval", "--agents", "random", "--episodes", "{root}/view.json"], "is not in the object's success region"),
    (
        ["eval", "--agents", "random", "--episodes", "{root}/rooms.json"],
        "{root}/rooms.json: house settings out of range",
    ),
    (["eval", "--agents", "random", "--episodes", "{root}/damaged.json.gz"], "cannot read the episode set"),
    (["eval", "--agents", "ovgnav", "--model", "{root}/model"], "num_layers must be int, got '1'"),
    (["train", "--data", "{root}/store", "--out", "{root}/run"], "the manifest's 'shards' must be a list"),
    (["train", "--data", "{root}/store-config", "--out", "{root}/run"], "the manifest's 'config' must be an object"),
    (["train", "--data", "{root}/store-file", "--out", "{root}/run"], "shard entry 0 has file=None"),
    (["bench", "sim", "--scenes", "{root}/foreign.npz"], "not ovgjax scene arrays"),
    (["bench", "sim", "--scenes", "{root}/empty.npz"], "holds no house"),
    (["bench", "sim", "--scenes", "{root}/scenes.tsv"], "scenes.tsv: not an .npz archive (NumPy's zip of arrays)"),
    (
        ["build", "commonsense", "{root}/junk.tsv", "--out", "{root}/cs.json"],
        "none of the 21 goals gets a place in a home",
    ),
    (
        ["build", "commonsense", "{root}/junk.tsv", "--out", "{root}/cs.json", "--fallback-to-name"],
        "none of the 21 goals gets a place in a home",
    ),
]


@pytest.mark.parametrize("argv,message", BAD_FILES, ids=[" ".join(c).replace("{root}/", "") for c, _ in BAD_FILES])
def test_bad_files_and_outputs_exit_2_naming_them_and_change_nothing(argv, message, bad_files, capsys, monkeypatch):
    monkeypatch.chdir(bad_files)
    before = {p: p.stat().st_mtime_ns for p in bad_files.rglob("*")}
    with pytest.raises(SystemExit) as done:
        main([a.format(root=bad_files) for a in argv])
    err = capsys.readouterr().err
    assert done.value.code == 2, err[-500:]
    assert message.format(root=bad_files) in err and "Traceback" not in err, err[-800:]
    assert {p: p.stat().st_mtime_ns for p in bad_files.rglob("*")} == before


def test_the_good_episode_file_passes_the_same_checks(bad_files):
    from ovgjax.scene import PRESETS, check_in_houses, load_episodes, prepare_houses

    episodes, cfg, _ = load_episodes(bad_files / "good.json", PRESETS["tiny"].house)
    check_in_houses(episodes, prepare_houses([e.house_seed for e in episodes], cfg), "good.json")
    assert all(e.goals for e in episodes)
    far, cfg, _ = load_episodes(bad_files / "far.json", PRESETS["tiny"].house)
    check_in_houses(far, prepare_houses([e.house_seed for e in far], cfg), "far.json", trust_file=True)


def test_ctrl_c_ends_with_one_line_and_status_130(monkeypatch, capsys):
    import ovgjax.cli as cli

    def interrupted(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_main", interrupted)
    with pytest.raises(SystemExit) as done:
        cli.main(["train"])
    err = capsys.readouterr().err
    assert done.value.code == 130 and "interrupted" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("platform", ["nosuch", "cuda"])
def test_a_backend_that_does_not_start_is_one_line_and_exit_2(platform, tmp_path):
    """JAX raises a RuntimeError for an unknown platform and a bare
    AssertionError for cuda without its plugin; either is one line."""
    import importlib.util
    import os
    import subprocess
    import sys

    if platform == "cuda" and any(importlib.util.find_spec(m) for m in ("jax_cuda12_plugin", "jax_cuda13_plugin")):
        pytest.skip("this machine has JAX's CUDA plugin")
    env = dict(os.environ, JAX_PLATFORMS=platform)
    argv = [sys.executable, "-m", "ovgjax.cli", "view", "house", "--seed", "1", "--out", str(tmp_path / "v")]
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert f"JAX_PLATFORMS={platform!r}: no such backend runs on this machine" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "v").exists()


def test_cpu_emitters_are_set_only_for_a_measured_jaxlib_and_never_over_the_users_flag(monkeypatch, capsys):
    """``use_cpu_emitters`` writes XLA's flag for the jaxlib versions it was
    measured with (XLA aborts at a flag it does not know), leaves an
    ``XLA_FLAGS`` that names it alone, and the command refuses any other
    ``OVGJAX_CPU_EMITTERS`` in one line before JAX starts. The suite itself
    runs with the classic emitters (tests/conftest.py)."""
    import os
    from importlib import metadata

    import ovgjax
    from ovgjax.cli import main

    if metadata.version("jaxlib").startswith(ovgjax.CPU_EMITTER_JAXLIB):
        assert "--xla_cpu_use_fusion_emitters=false" in os.environ["XLA_FLAGS"]
    versions = {"0.10.2": True, "0.11.0": False, "0.4.35": False}
    for version, known in versions.items():
        monkeypatch.setattr(metadata, "version", lambda name, v=version: v)
        monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
        assert ovgjax.use_cpu_emitters("fusion") is known
        want = "--xla_force_host_platform_device_count=2" + (" --xla_cpu_use_fusion_emitters=true" if known else "")
        assert os.environ["XLA_FLAGS"] == want, version
    monkeypatch.setattr(metadata, "version", lambda name: "0.10.2")
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert (
        ovgjax.use_cpu_emitters("classic") is False and os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    )
    with pytest.raises(ValueError, match="'mlir': not one of classic, fusion"):
        ovgjax.use_cpu_emitters("mlir")
    monkeypatch.setenv("OVGJAX_CPU_EMITTERS", "fast")
    with pytest.raises(SystemExit) as done:
        main(["view", "house", "--seed", "1"])
    err = capsys.readouterr().err
    assert done.value.code == 2 and err.strip() == (
        "ovgjax: OVGJAX_CPU_EMITTERS='fast': not one of classic, fusion "
        "(XLA:CPU's code generator; unset it for XLA's own choice)"
    )


def test_ovgjax_data_reads_its_own_tables_and_the_shipped_ones_for_the_rest(tmp_path, monkeypatch, capsys):
    """A folder holding only a rebuilt commonsense.json (the README's use):
    that table from there, house_priors.json from the shipped folder. A
    folder that does not exist is one line and exit 2."""
    import json

    from ovgjax.data import SHIPPED, load_table

    mine = json.loads((SHIPPED / "commonsense.json").read_text())
    mine["source"] = "a table of my own"
    (tmp_path / "commonsense.json").write_text(json.dumps(mine))
    load_table.cache_clear()
    try:
        monkeypatch.setenv("OVGJAX_DATA", str(tmp_path))
        assert load_table("commonsense.json")["source"] == "a table of my own"
        assert load_table("house_priors.json") == json.loads((SHIPPED / "house_priors.json").read_text())
        load_table.cache_clear()
        monkeypatch.setenv("OVGJAX_DATA", str(tmp_path / "nope"))
        with pytest.raises(SystemExit) as exc:
            main(["view", "ovg", "--out", str(tmp_path / "v")])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert err == f"ovgjax: OVGJAX_DATA={tmp_path / 'nope'}: no such folder (point it at a folder of data tables)"
    finally:
        monkeypatch.delenv("OVGJAX_DATA")
        load_table.cache_clear()


def test_a_closed_pipe_is_one_line_after_the_json_is_written(tmp_path):
    """`ovgjax bench prior ... | head -1`: the JSON is written before the table
    is printed, and the closed pipe ends the command in one line."""
    import json
    import os
    import subprocess
    import sys

    out = tmp_path / "prior.json"
    argv = [sys.executable, "-m", "ovgjax.cli", "bench", "prior", "--preset", "tiny", "--out", str(out)]
    read, write = os.pipe()
    os.close(read)  # the reader has gone before the first line (`head` after its lines)
    proc = subprocess.run(argv, stdout=write, stderr=subprocess.PIPE, text=True, timeout=300)
    os.close(write)
    err = proc.stderr
    assert proc.returncode == 1 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "ovgjax: the output pipe was closed; every file written is whole"
    assert json.loads(out.read_text())["benchmark"] == "prior"


def test_a_folder_that_another_run_writes_is_refused_in_one_line_until_that_run_ends(tmp_path, capsys):
    """One writer per folder: a second ``generate ovgs`` or ``eval`` into the
    folder that a running process holds exits 2 naming that process, before
    it generates or compiles anything; once the holder is killed, the folder
    is free again (the claim is the process's, so no stale lock is left)."""
    import signal
    import subprocess
    import sys

    from ovgjax.cli import main
    from ovgjax.files import claim_folder

    out = tmp_path / "run"
    hold = (
        f"from ovgjax.files import claim_folder; claim_folder({str(out)!r}, 'ovgjax train'); "
        "print('held', flush=True); input()"
    )
    holder = subprocess.Popen([sys.executable, "-c", hold], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        for argv, prog in (
            (["generate", "ovgs", "--preset", "tiny", "--out", str(out)], "ovgjax generate ovgs"),
            (["eval", "--preset", "tiny", "--agents", "random", "--out", str(out)], "ovgjax eval"),
        ):
            with pytest.raises(SystemExit) as exc:
                main(argv)
            assert exc.value.code == 2
            err = capsys.readouterr().err.strip()
            assert err.startswith(f"{prog}: --out {out} is being written by pid {holder.pid} (ovgjax train, since "), (
                err
            )
            assert err.endswith("; wait for it to end or choose another --out"), err
        assert sorted(p.name for p in out.iterdir()) == [".ovgjax.lock"]
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert claim_folder(out, "ovgjax eval") == out
    assert claim_folder(out, "ovgjax eval") == out  # this process's already: a second command of the same session


def test_a_full_disk_is_one_line_naming_the_file_and_leaves_no_temporary(tmp_path, monkeypatch, capsys):
    """ENOSPC while a file is written: exit 1 with one line that names the
    file (not its temporary), and the temporary is removed."""
    import errno

    import ovgjax.files
    from ovgjax.cli import main

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ovgjax.files.os, "fsync", full)
    out = tmp_path / "view"
    with pytest.raises(SystemExit) as exc:
        main(["view", "house", "--seed", "1", "--max-rooms", "3", "--no-rrd", "--out", str(out)])
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(
        rf"ovgjax: {re.escape(str(out))}/[^ ]+\.png: No space left on device; every file written before it is whole",
        err,
    ), err
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_sigterm_ends_with_one_line_and_status_143(tmp_path):
    """``kill PID`` (or a scheduler's time limit) during an evaluation: one
    line, exit status 143, and no temporary file left behind."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "eval"
    argv = [sys.executable, "-m", "ovgjax.cli", "eval", "--preset", "tiny", "--agents", "random", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ".ovgjax.lock").exists() and time.monotonic() < deadline:  # past the flags, into the work
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == "ovgjax: terminated (SIGTERM); every file it wrote is whole"
    assert not [p for p in out.rglob("*.tmp")]


def test_a_compilation_cache_that_is_a_file_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    from ovgjax.cli import main

    cache = tmp_path / "cache"
    cache.write_text("not a folder")
    monkeypatch.setenv("OVGJAX_JAX_CACHE", str(cache))
    with pytest.raises(SystemExit) as exc:
        main(["view", "house", "--seed", "1", "--out", str(tmp_path / "v")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert (
        err
        == f"ovgjax: OVGJAX_JAX_CACHE={cache}: it exists and is not a folder (point it at a folder, or set it to off)"
    )
    assert not (tmp_path / "v").exists()


# Each bench at its smallest size, run to its JSON: (argv, a check of what it measured). Those that compile
# a whole rollout (sim, odometry, eval, loop, world's online part) are marked smoke: `make smoke` runs them,
# `make test` leaves them out for the suite's time (about 60 s of compiling on two cores); `bench world
# --episodes 0` is in test_world.
SMOKE = pytest.mark.smoke
SMOKE_BENCHES = [
    pytest.param(
        ["kernels", "--quick", "--repeats", "1", "--budget-s", "1"],
        lambda d: d["results"][0]["max_rel_err"] < 1e-3,
        id="kernels",
    ),
    pytest.param(
        ["signal", "--preset", "tiny", "--pairs", "2", "--train-houses", "1", "--val-houses", "1"],
        lambda d: d["results"]["val"]["pairs"] > 0,
        id="signal",
    ),
    pytest.param(
        ["train", "--batches", "2", "--steps", "1", "--repeats", "1", "--no-torch", "--nodes", "16", "--layers", "1"]
        + ["--width", "8"],
        lambda d: d["results"][0]["graphs_per_s"] > 0,
        id="train",
    ),
    pytest.param(
        ["odometry", "--episodes", "1", "--steps", "4", "--small-cameras", "--rate-batch", "2", "--repeats", "1"],
        lambda d: d["results"][0]["pairs_per_s_batched"] > 0,
        marks=SMOKE,
        id="odometry",
    ),
    pytest.param(
        ["sim", "--batches", "2", "--steps", "2", "--repeats", "1", "--small-cameras", "--modes", "step", "--houses"]
        + ["1", "--reference-solver", "none", "--reference-contacts", "off", "--reference-render", "off"],
        lambda d: d["results"][0]["env_steps_per_s"] > 0,
        marks=SMOKE,
        id="sim",
    ),
    pytest.param(
        ["eval", "--batches", "2", "--steps", "2", "--repeats", "1", "--small-cameras", "--layers", "1", "--width"]
        + ["16", "--reference", "off", "--houses", "1"],
        lambda d: d["results"][0]["env_steps_per_s"] > 0,
        marks=SMOKE,
        id="eval",
    ),
    pytest.param(
        ["loop", "--preset", "tiny", "--batch", "2", "--steps", "4", "--repeats", "1"]
        + ["--against-xla-flags=--xla_cpu_use_fusion_emitters=true"],
        lambda d: (
            len(d["results"]) == 2
            and all(r["env_steps_per_s"] > 0 and r["compile_s"] > 0 for r in d["results"].values())
            and isinstance(d["equal"], bool)
        ),
        marks=SMOKE,
        id="loop",
    ),
    pytest.param(
        ["world", "--preset", "tiny", "--episodes", "2", "--agents", "random", "--small-cameras", "--max-steps"]
        + ["20", "--batch", "2"],
        lambda d: d["online"]["rows"][0][0] == "random" and d["structure"]["episodes"] > 0,
        marks=SMOKE,
        id="world",
    ),
]


@pytest.mark.parametrize("argv,measured", SMOKE_BENCHES)
def test_every_bench_runs_at_its_smallest_size(argv, measured, tmp_path, capsys):
    main(["bench", *argv, "--out", str(tmp_path / "b.json")])
    out = capsys.readouterr().out
    written = tmp_path / "b.json"
    doc = json.loads((written / "world.json" if written.is_dir() else written).read_text())  # world: a folder
    assert measured(doc), json.dumps(doc)[:800]
    assert "|" in out  # its table


def test_bench_warp_without_warp_says_what_to_install(tmp_path, capsys):
    from ovgjax.sim.warp_render import available

    if available():
        pytest.skip("MJX's Warp implementation is installed: tests/test_warp.py runs it")
    with pytest.raises(SystemExit) as done:
        main(["bench", "warp", "--batches", "2", "--repeats", "1", "--out", str(tmp_path / "w.json")])
    assert done.value.code == 2 and "pip install 'ovgjax[warp]'" in capsys.readouterr().err
    assert not (tmp_path / "w.json").exists()


@pytest.mark.parametrize(
    "argv,message",
    [
        (["train", "--out", "{root}/loop"], "{root}/loop is a loop of symbolic links"),
        (["eval", "--agents", "random", "--out", "{root}/loop/sub"], "{root}/loop is a loop of symbolic links"),
        (["generate", "ovgs", "--preset", "tiny", "--out", "{root}/loop"], "{root}/loop is a loop of symbolic links"),
        (
            ["generate", "episodes", "--preset", "tiny", "--out", "{root}/dangling"],
            "{root}/dangling is a symbolic link to {root}/nowhere, which does not exist",
        ),
        (["view", "house", "--seed", "1", "--out", "{root}/dangling/v"], "{root}/dangling is a symbolic link"),
    ],
    ids=["train loop", "eval loop's subfolder", "generate ovgs loop", "generate episodes dangling", "view dangling"],
)
def test_an_out_through_a_broken_symbolic_link_exits_2_before_any_work(argv, message, tmp_path, capsys):
    import os

    os.symlink("loop", tmp_path / "loop")
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    with pytest.raises(SystemExit) as done:
        main([a.format(root=tmp_path) for a in argv])
    err = capsys.readouterr().err
    assert done.value.code == 2 and message.format(root=tmp_path) in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "loop"]
    assert os.path.islink(tmp_path / "loop") and os.path.islink(tmp_path / "dangling")
