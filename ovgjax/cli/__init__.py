"""The ``ovgjax`` command.

ovgjax bench kernels [...]           FMM and Dijkstra throughput against references
ovgjax bench sim [...]               simulator env-steps/s, memory, ray-box rate
ovgjax bench loop [--against REV]    the OVG-Nav loop on real episodes beside another commit's, results compared
ovgjax bench odometry [...]          visual odometry's frame pairs/s, drift and fallbacks
ovgjax bench warp [...]              the front camera through MJX-Warp against the JAX kernel (warp extra)
ovgjax generate episodes --preset P  houses and ObjectNav episodes of a preset
ovgjax generate ovgs --preset P      OVGs of the oracle and exploring agents, stored as shards
ovgjax train --data DIR              OVGNet on a stored OVG data set
ovgjax sweep --data DIR              lr x beta x seed grid in one compiled program
ovgjax view house --seed S           top-down PNG and rerun recording of a house
ovgjax view episode --seed S         image strip of the simulated sensors
ovgjax view ovg --seed S             an OVG along an oracle path over the house map
ovgjax build text-table | commonsense FILES   rebuild a table in data/
ovgjax demo                          the main job on the embedded defaults
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from ovgjax.bench import BENCHES

_COMMANDS = {  # (command, what) -> (module of ovgjax.cli, its function)
    ("generate", "episodes"): ("scene", "generate_episodes"),
    ("generate", "ovgs"): ("dataset", "generate_ovgs"),
    ("view", "house"): ("scene", "view_house"),
    ("view", "episode"): ("sim", "view_episode"),
    ("view", "ovg"): ("ovg", "view_ovg"),
    ("train", None): ("train", "train"),
    ("sweep", None): ("train", "sweep"),
    ("eval", None): ("eval", "evaluate_command"),
}


def _command(key: tuple[str, str | None]):
    """The function that runs subcommand ``key``, its module alone imported,
    and only when a command runs (``ovgjax --help`` and a bad choice start no JAX)."""
    module, name = _COMMANDS[key]
    if module == "dataset":
        from ovgjax.cli import dataset as chosen
    elif module == "eval":
        from ovgjax.cli import eval as chosen
    elif module == "ovg":
        from ovgjax.cli import ovg as chosen
    elif module == "scene":
        from ovgjax.cli import scene as chosen
    elif module == "sim":
        from ovgjax.cli import sim as chosen
    else:
        from ovgjax.cli import train as chosen
    return getattr(chosen, name)


def _demo(argv: list[str]) -> None:
    """The main job on the embedded defaults: the tiny episode set and a house
    map, OVGs collected by the shortest-path oracle and by an agent exploring
    with random subgoals (half the episodes each), a brief OVGNet training run,
    and OVG-Nav against the random-subgoal baseline and the room-level bounds
    on unseen validation houses (table, JSON, SR by distance, an episode
    picture and a rerun recording), all under ``--out``."""
    parser = argparse.ArgumentParser(
        prog="ovgjax demo",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description=_demo.__doc__.split("\n\n")[0],
    )
    parser.add_argument("--out", default="results", help="output folder")
    args = parser.parse_args(argv)
    from ovgjax.cli.dataset import generate_ovgs
    from ovgjax.cli.eval import evaluate_command
    from ovgjax.cli.scene import generate_episodes, view_house
    from ovgjax.cli.train import train

    out = Path(args.out)
    print("== episodes (preset tiny)", flush=True)
    generate_episodes(["--preset", "tiny", "--out", str(out / "episodes" / "tiny")])
    print("== a validation house", flush=True)
    view_house(["--seed", "1000000", "--max-rooms", "5", "--out", str(out / "view")])
    print("== OVGs along shortest paths and from the agent's own exploration (tiny preset, small cameras)", flush=True)
    tiny = "--preset tiny --small-cameras".split()
    mix = "--policy oracle:0.5,random:0.5 --max-steps 150".split()
    generate_ovgs([*tiny, *mix, "--out", str(out / "ovgs" / "tiny")])
    print("== OVGNet, briefly (validated on unseen houses)", flush=True)
    brief = "--steps 200 --chunk 100 --batch 32 --layers 2 --width 64 --lr 3e-4 --beta 10".split()
    # --fresh: the demo's run, each time anew (a folder from an earlier version would be refused).
    train(["--data", str(out / "ovgs" / "tiny"), "--out", str(out / "train" / "tiny"), *brief, "--fresh"])
    print("== OVG-Nav and the random-subgoal baseline on the unseen validation houses", flush=True)
    agents = ["--agents", "ovgnav,random,room-oracle,prior-oracle", "--model", str(out / "train" / "tiny")]
    budget = "--batch 32 --max-nodes 64 --max-steps 300 --record 1 --record-agents ovgnav".split()
    evaluate_command([*tiny, *agents, *budget, "--out", str(out / "eval" / "tiny")])


def _commonsense_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ovgjax build commonsense",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Commonsense table from ATOMIC-2020 / ConceptNet TSV files, folded onto a home's room types.",
    )
    parser.add_argument("files", nargs="+", help="tab-separated knowledge-base files")
    parser.add_argument(
        "--out",
        required=True,
        help="where to write the table (point OVGJAX_DATA at its folder to use it; the shipped "
        "data/commonsense.json is rebuilt only by experiments/build_commonsense.py)",
    )
    parser.add_argument(
        "--fallback-to-name",
        action="store_true",
        help="a goal none of whose assertions names a place in a home keeps its own name as its place (as "
        "the shipped table does); without it such an import is refused, and with it one that places no goal",
    )
    return parser


def _build_commonsense(argv: list[str]) -> None:
    from ovgjax.checks import fail_unwritable

    parser = _commonsense_parser()
    args = parser.parse_args(argv)
    missing = [f for f in args.files if not Path(f).is_file()]
    if missing:
        parser.exit(2, f"{parser.prog}: no such file: {', '.join(missing)}\n")
    fail_unwritable(parser, "--out", args.out, folder=False)
    from ovgjax.config import GOAL_CATEGORIES
    from ovgjax.data import load_table
    from ovgjax.files import write_json
    from ovgjax.perception.commonsense import fold_report, import_files

    try:
        table = import_files(args.files)
        counts = fold_report(args.files)
    except ValueError as err:
        parser.exit(2, f"{parser.prog}: {err}\n")
    empty = [c for c in GOAL_CATEGORIES if not table[c]]
    if len(empty) == len(GOAL_CATEGORIES):  # a prior that places nothing: no flag makes it one
        parser.exit(
            2,
            f"{parser.prog}: none of the {len(GOAL_CATEGORIES)} goals gets a place in a home from "
            f"{', '.join(args.files)}; nothing written (check the files' layout and heads: ConceptNet "
            "or ATOMIC-2020 AtLocation rows)\n",
        )
    if empty and not args.fallback_to_name:
        parser.exit(
            2,
            f"{parser.prog}: {len(empty)} of the {len(GOAL_CATEGORIES)} goals get no place in a home from "
            f"{', '.join(args.files)} ({', '.join(empty)}); nothing written (check the files' layout and heads, "
            "or pass --fallback-to-name to give those goals their own name)\n",
        )
    for c in empty:
        table[c] = [(c.replace("_", " "), 1.0)]
    doc = dict(load_table("commonsense.json"))
    doc.update(
        source=f"imported by `ovgjax build commonsense` from {', '.join(args.files)}",
        locations=table,
        fallback_to_name=empty,
        support={c: counts[c]._asdict() for c in GOAL_CATEGORIES},
    )
    write_json(args.out, doc)
    print(f"wrote {args.out} ({len(GOAL_CATEGORIES) - len(empty)} goals placed in rooms, {len(empty)} by name)")


def _compilation_cache() -> None:
    """A persistent JAX compilation cache (``$OVGJAX_JAX_CACHE``, default
    ``.jax_cache`` in the working folder; ``off`` disables it): the second
    run of a command skips most of its compile."""
    import os

    folder = os.environ.get("OVGJAX_JAX_CACHE", ".jax_cache")
    if folder == "off":
        return
    from ovgjax.checks import unwritable

    why = unwritable(folder)
    if why and "OVGJAX_JAX_CACHE" in os.environ:
        print(f"ovgjax: OVGJAX_JAX_CACHE={folder}: {why} (point it at a folder, or set it to off)", file=sys.stderr)
        raise SystemExit(2)
    if why:
        return  # the default in a working folder that cannot be written: no cache, as JAX would have it
    import jax

    jax.config.update("jax_compilation_cache_dir", str(Path(folder).resolve()))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


# A negative number in scientific notation ("-1e-3"), which argparse takes for a flag.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _joined_negatives(argv: list[str]) -> list[str]:
    """``--flag -1e-3`` as ``--flag=-1e-3``, so that every negative number
    reaches the flag's own range check (argparse reads "-1e-3" as a flag)."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("--") and "=" not in a and i + 1 < len(argv) and _NEGATIVE_NUMBER.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
        else:
            out.append(a)
            i += 1
    return out


def main(argv: list[str] | None = None) -> None:
    """The ``ovgjax`` command; Ctrl-C ends it with one line and exit status
    130 (SIGTERM: 143), a file's OS error (a full disk, a symlink loop) and running out of
    memory with one line and exit status 1."""
    import signal
    import threading

    from ovgjax.data import DataTableError

    def terminated(signum, frame):
        raise _Terminated

    # SIGTERM (``kill``, a scheduler's time limit) ends the command as Ctrl-C does, in one line.
    here = threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGTERM, terminated) if here else None
    try:
        _main(list(sys.argv[1:] if argv is None else argv))
        sys.stdout.flush()  # a closed pipe shows here, not at the interpreter's exit
    except _Terminated:
        print("\novgjax: terminated (SIGTERM); every file it wrote is whole", file=sys.stderr)
        raise SystemExit(143) from None
    except DataTableError as err:
        print(f"ovgjax: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    except BrokenPipeError:
        # The reader went away (``| head``): what was written is whole; say so once, where it can be read.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print("ovgjax: the output pipe was closed; every file written is whole", file=sys.stderr)
        raise SystemExit(1) from None
    except KeyboardInterrupt:
        print("\novgjax: interrupted (Ctrl-C); every file it wrote is whole", file=sys.stderr)
        raise SystemExit(130) from None
    except OSError as err:
        if err.filename is None:  # not a file's error: the traceback says more
            raise
        where = f"{err.filename} -> {err.filename2}" if err.filename2 else err.filename
        print(f"ovgjax: {where}: {err.strerror or err}; every file written before it is whole", file=sys.stderr)
        raise SystemExit(1) from None
    except MemoryError as err:  # numpy's array allocations on the host
        print(f"ovgjax: out of host memory ({err}); ask for less (a smaller --batch)", file=sys.stderr)
        raise SystemExit(1) from None
    except RuntimeError as err:
        if "RESOURCE_EXHAUSTED" not in str(err):
            raise
        line = next((ln for ln in str(err).splitlines() if "RESOURCE_EXHAUSTED" in ln), str(err))
        print(f"ovgjax: out of device memory ({line.strip()[:300]}); ask for less (a smaller --batch)", file=sys.stderr)
        raise SystemExit(1) from None
    finally:
        if here:
            signal.signal(signal.SIGTERM, before)


class _Terminated(BaseException):
    """Raised by the SIGTERM handler of :func:`main` (a BaseException, as
    KeyboardInterrupt is, so that no ``except Exception`` swallows it)."""


def _backend_or_exit() -> None:
    """With ``JAX_PLATFORMS`` set, one line and exit status 2 where none of
    its platforms starts here (JAX raises a RuntimeError for an unknown or
    absent one, and a bare AssertionError for ``cuda`` without a GPU)."""
    import os

    platforms = os.environ.get("JAX_PLATFORMS", "")
    if not platforms:
        return
    import jax

    try:
        jax.devices()
    except (RuntimeError, AssertionError) as err:
        why = str(err).splitlines()[0] if str(err) else "none of its platforms started"
        print(
            f"ovgjax: JAX_PLATFORMS={platforms!r}: no such backend runs on this machine ({why}); "
            "unset it to let JAX choose, or set it to cpu",
            file=sys.stderr,
        )
        raise SystemExit(2) from None


def _cpu_emitters_or_exit() -> None:
    """``OVGJAX_CPU_EMITTERS`` checked: one line and exit status 2 for a value
    other than classic or fusion (ovgjax/__init__.py)."""
    import os

    import ovgjax

    kind = os.environ.get("OVGJAX_CPU_EMITTERS")
    if kind is not None and kind not in ovgjax.CPU_EMITTERS:
        print(
            f"ovgjax: OVGJAX_CPU_EMITTERS={kind!r}: not one of {', '.join(ovgjax.CPU_EMITTERS)} "
            "(XLA:CPU's code generator; unset it for XLA's own choice)",
            file=sys.stderr,
        )
        raise SystemExit(2)


def _main(argv: list[str]) -> None:
    argv = _joined_negatives(argv)
    _cpu_emitters_or_exit()
    _backend_or_exit()
    _compilation_cache()
    parser = argparse.ArgumentParser(
        prog="ovgjax",
        description=__doc__.split("\n")[0],
        epilog="Each command's own flags: ovgjax COMMAND [WHAT] --help.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # add_help=False: a command's --help reaches the command's own parser,
    # which lists its flags (the group parsers print their choices).
    leaf = lambda name, text: sub.add_parser(name, help=text, add_help=False)
    groups = {}
    for name, text, choices in (
        ("bench", "benchmarks (print a table, write JSON)", sorted(BENCHES)),
        ("generate", "generate data sets: episodes, OVGs", sorted(w for c, w in _COMMANDS if c == "generate")),
        ("view", "pictures and recordings", sorted(w for c, w in _COMMANDS if c == "view")),
        ("build", "rebuild a shipped table in data/", ["text-table", "commonsense"]),
    ):
        groups[name] = leaf(name, text)
        groups[name].add_argument("what", choices=choices, help="which one")
    groups["bench"].formatter_class = argparse.RawDescriptionHelpFormatter
    groups["bench"].epilog = "\n".join(f"  {name:9s} {what}" for name, what in BENCHES.items())
    leaf("train", "train OVGNet on a stored OVG data set")
    leaf("sweep", "train a grid of hyperparameters at once (jax.vmap)")
    leaf("eval", "OVG-Nav and baselines on an episode set (SR, SPL, DTS, online NRS)")
    leaf("demo", "the main job on the embedded defaults")
    if len(argv) >= 1 and argv[0] in groups and (len(argv) == 1 or argv[1] in ("-h", "--help")):
        groups[argv[0]].print_help()
        sys.exit(0 if len(argv) > 1 else 2)
    args, rest = parser.parse_known_args(argv)
    if args.command == "bench":
        from ovgjax.bench import main_of

        main_of(args.what)(rest)
        return
    key = (args.command, getattr(args, "what", None))
    if key == ("build", "commonsense"):
        _build_commonsense(rest)
    elif key == ("build", "text-table"):
        text = argparse.ArgumentParser(
            prog="ovgjax build text-table",
            description="Embed ovgjax's vocabulary with the packaged MiniLM into a text table.",
        )
        text.add_argument(
            "out", help="file to write (the shipped one is data/text_embeddings.npz: name it to rebuild it)"
        )
        target = text.parse_args(rest).out
        from ovgjax.checks import fail_unwritable
        from ovgjax.perception.text import build_text_table

        fail_unwritable(text, "out", target, folder=False)
        print(f"wrote {build_text_table(target)}")
    elif key == ("demo", None):
        _demo(rest)
    else:
        _command(key)(rest)


if __name__ == "__main__":
    main()
