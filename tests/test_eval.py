"""Evaluation: episode batches, per-agent layout, summary tables, the eval command's checks."""

import numpy as np
import pytest

from ovgjax.eval import markdown_report, paired_differences, summarise
from ovgjax.eval.metrics import mcnemar_exact, mean_ci, paired_bootstrap
from ovgjax.ovg import OVGSpec
from ovgjax.scene import PRESETS, generate_split
from ovgjax.sim import CameraSpec, SimConfig

CFG = SimConfig(camera=CameraSpec(width=48, height=36), panorama_view=CameraSpec(width=12, height=18, hfov_deg=30.0))


def test_summary_tables_count_episodes_by_category_and_distance():
    res = {
        "called_stop": np.array([True, True, False, True]),
        "final_dist_m": np.array([0.0, 3.0, 0.0, 0.0]),
        "shortest_m": np.array([2.0, 6.0, 12.0, 4.0]),
        "travelled_m": np.array([4.0, 8.0, 20.0, 4.0]),
        "goal": np.array([0, 0, 1, 2]),
    }
    s = summarise(res)
    assert s["overall"]["episodes"] == 4
    assert s["overall"]["sr"][0] == pytest.approx(0.5)
    assert s["overall"]["spl"][0] == pytest.approx((0.5 + 1.0) / 4)
    assert s["per_distance"]["< 5 m"]["episodes"] == 2 and s["per_distance"]["< 5 m"]["sr"][0] == 1.0
    assert s["per_distance"]["5-10 m"]["sr"][0] == 0.0 and s["per_distance"][">= 10 m"]["episodes"] == 1
    assert s["per_category"]["chair"]["episodes"] == 2
    text = markdown_report({"a": s})
    assert "| a | 4 | 50.0" in text and "chair" in text and "same episodes" not in text
    # A second agent on the same episodes: fails episode 0 (no stop), succeeds on episode 2 (stops there).
    other = summarise({**res, "called_stop": np.array([False, True, True, True])})
    d = paired_differences({"a": s, "b": other})["b"]
    diff_sr = np.array([-1.0, 0.0, 1.0, 0.0])  # b minus a: success 0,0,1,1 against 1,0,0,1
    assert d["episodes"] == 4 and d["sr"][0] == pytest.approx(0.0)
    assert d["sr"][1] == pytest.approx(1.96 * diff_sr.std(ddof=1) / 2.0)
    diff_spl = np.array([-0.5, 0.0, 0.6, 0.0])  # SPL 2/4 lost; 12 m shortest over 20 m travelled gained
    assert d["spl"][0] == pytest.approx(diff_spl.mean())
    assert d["spl"][1] == pytest.approx(1.96 * diff_spl.std(ddof=1) / 2.0)
    # Cut short after two episodes: compared on those two only.
    cut = {**other, "success": other["success"][:2], "spl": other["spl"][:2]}
    assert paired_differences({"a": s, "b": cut})["b"]["episodes"] == 2
    # Won one episode (2) and lost one (0): McNemar p = 1; the SPL columns follow.
    assert d["mcnemar"] == {"won": 1, "lost": 1, "p": 1.0}
    assert "| b | 4 | 0.0 ± 80.0 | 1 / 1 | 1 | 2.5 ± 44.1 | [" in markdown_report({"a": s, "b": other})


def test_mcnemar_exact_and_paired_bootstrap_match_hand_computed_cases():
    # 6 episodes won, 1 lost, 3 concordant: p = 2 P(X <= 1), X ~ Bin(7, 1/2) = 2 (1 + 7) / 128.
    a = np.array([1, 1, 1, 1, 1, 1, 0, 1, 0, 1], bool)
    b = np.array([0, 0, 0, 0, 0, 0, 1, 1, 0, 1], bool)
    assert mcnemar_exact(a, b) == (6, 1, 16 / 128)
    assert mcnemar_exact(b, a) == (1, 6, 16 / 128)
    assert mcnemar_exact(a, a) == (0, 0, 1.0)
    # 0 won, 5 lost: 2 / 32; thousands of episodes stay finite (exact integers).
    assert mcnemar_exact(np.zeros(5, bool), np.ones(5, bool))[2] == pytest.approx(2 / 32)
    p_big = mcnemar_exact(np.arange(3000) % 2 == 0, np.arange(3000) % 3 == 0)[2]
    assert 0.0 <= p_big < 1e-6
    with pytest.raises(ValueError, match="differ in number"):
        mcnemar_exact(a, b[:5])
    # Differences 0 and 1: a resampled mean is 0, 1/2 or 1 with chances 1/4, 1/2, 1/4, so the 95%
    # percentile interval is [0, 1]; a constant difference has a zero-width interval.
    assert paired_bootstrap([1.0, 1.0], [1.0, 0.0], seed=3) == (0.5, 0.0, 1.0)
    assert paired_bootstrap([0.7] * 9, [0.2] * 9) == pytest.approx((0.5, 0.5, 0.5))
    # Many episodes: close to the normal interval, and reproducible on a fixed seed.
    rng = np.random.default_rng(1)
    x, y = rng.random(2000), rng.random(2000)
    mean, lo, hi = paired_bootstrap(x, y, seed=7)
    m, half = mean_ci(x - y)
    assert mean == pytest.approx(m)
    assert lo == pytest.approx(m - half, abs=0.004) and hi == pytest.approx(m + half, abs=0.004)
    assert paired_bootstrap(x, y, seed=7) == (mean, lo, hi) != paired_bootstrap(x, y, seed=8)


def test_agent_groups_lay_jobs_out_episode_by_episode():
    from ovgjax.eval.agents import agent_groups, make_agents, per_agent
    from ovgjax.perception.text import text_table

    assert agent_groups(["ovgnav", "frontier", "random"]) == [["ovgnav", "random"], ["frontier"]]
    table = text_table()
    episodes, _, _ = generate_split(PRESETS["tiny"], "val")
    group = ["random", "oracle", "ovgnav"]
    jobs = [e for e in episodes[:4] for _ in group]
    _, inputs = make_agents(group, CFG, table, OVGSpec(max_nodes=8, feat_dim=table.dim), {"ovgnav": None})
    member = np.asarray(inputs(jobs, None, None, np.arange(len(jobs))).member)
    assert member.tolist() == [0, 1, 2] * 4
    # Two models (training seeds) for ovgnav: its episodes alternate between them.
    _, inputs = make_agents(group, CFG, table, OVGSpec(max_nodes=8, feat_dim=table.dim), {"ovgnav": "a,b"})
    member = np.asarray(inputs(jobs, None, None, np.arange(len(jobs))).member)
    assert member.tolist() == [0, 1, 2, 0, 1, 3, 0, 1, 2, 0, 1, 3]
    # Each agent's rows are the episodes in order; a cut-short run keeps whole episodes.
    res = {"goal": np.repeat(np.arange(4), 3), "job": np.arange(12)}
    mine = per_agent(res, 3, 2)
    assert [m["goal"].tolist() for m in mine] == [[0, 1]] * 3
    assert [m["job"].tolist() for m in mine] == [[0, 3], [1, 4], [2, 5]]


def test_eval_command_rejects_bad_agents_and_names_a_missing_model(tmp_path, capsys):
    from ovgjax.cli.eval import evaluate_command

    with pytest.raises(SystemExit):
        evaluate_command(["--agents", "ovgnav,telepathy", "--out", str(tmp_path)])
    assert "telepathy" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate_command(
            [
                "--agents",
                "ovgnav",
                "--model",
                str(tmp_path / "none"),
                "--max-episodes",
                "1",
                "--small-cameras",
                "--out",
                str(tmp_path),
            ]
        )
    assert f"{tmp_path / 'none' / 'model.json'} is missing" in capsys.readouterr().err
    for bad, says in (("ovgnav=x", "is taken"), ("no-equals", "NAME=MODELS"), ("a b=x", "letters, digits")):
        with pytest.raises(SystemExit):
            evaluate_command(["--agents", "random", "--variant", bad, "--out", str(tmp_path)])
        assert says in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a variant's models are checked before anything compiles, too
        evaluate_command(["--agents", "random", "--variant", f"big={tmp_path / 'gone'}", "--out", str(tmp_path)])
    assert "agent 'big'" in capsys.readouterr().err
    # More stratified episodes than the tiny validation set's distance bins hold: exit 2 with the counts.
    with pytest.raises(SystemExit) as exit_:
        evaluate_command(["--agents", "random", "--stratify", "--max-episodes", "300", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "--stratify: cannot stratify 300 episodes" in err and "< 5 m:" in err
    with pytest.raises(SystemExit) as exit_:  # a detector rate outside [0, 1], named before anything is built
        evaluate_command(["--agents", "random", "--detector-miss", "1.5", "--out", str(tmp_path)])
    assert (
        exit_.value.code == 2
        and "--detector-miss / --detector-fp: detector rates must lie in" in capsys.readouterr().err
    )
    assert not (tmp_path / "report.md").exists()


def test_a_seeds_folder_stands_for_its_seeds_in_order(tmp_path):
    from ovgjax.eval.agents import model_folders

    for s in (10, 2, 0):
        (tmp_path / "runs" / f"seed-{s}").mkdir(parents=True)
        (tmp_path / "runs" / f"seed-{s}" / "model.json").write_text("{}")
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "model.json").write_text("{}")
    models = {"ovgnav": f"{tmp_path / 'runs'},{tmp_path / 'one'}", "big": str(tmp_path / "runs" / "seed-2")}
    assert model_folders(models, "ovgnav") == [str(tmp_path / "runs" / f"seed-{s}") for s in (0, 2, 10)] + [
        str(tmp_path / "one")
    ]
    assert model_folders(models, "big") == [str(tmp_path / "runs" / "seed-2")]
    assert model_folders(models, "random") == [None]


def test_every_failed_episode_gets_one_cause_from_the_agents_record():
    from ovgjax.eval.stats import FAILURE_CAUSES, STUCK_STEPS, failure_causes

    # Episode 0 succeeds; then one failure per cause, in FAILURE_CAUSES' order; the last two also
    # meet a later cause's condition (overflow beats stuck; stuck beats never seeing the goal).
    res = {
        "called_stop": np.array([1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0], bool),
        "boxed": np.array([0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0], bool),
        "goal_false": np.array([0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0], bool),
        "overflow": np.array([0, 0, 0, 0, 3, 0, 0, 0, 0, 2, 0]),
        "still": np.array([0, 0, 0, 0, 0, STUCK_STEPS, 5, 5, 5, STUCK_STEPS, STUCK_STEPS]),
        "sightings": np.array([1, 1, 1, 0, 1, 1, 0, 2, 1, 0, 0]),
        "lm_failures": np.array([0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0]),
    }
    success = np.array([1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], bool)
    causes = failure_causes(res, success)
    assert causes == [None, *FAILURE_CAUSES, "graph full", "stuck"]
    # Through summarise and the report: the counts per cause, overall and per distance bin.
    full = {
        **res,
        "final_dist_m": np.where(success, 0.0, 3.0),
        "travelled_m": np.full(11, 5.0),
        "shortest_m": np.array([2.0, 3.0, 3.0, 4.0, 6.0, 7.0, 8.0, 12.0, 2.0, 3.0, 4.0]),
        "goal": np.zeros(11, int),
    }
    s = summarise(full)
    assert s["failure_cause"] == causes
    assert s["failures"]["overall"]["graph full"] == 2 and sum(s["failures"]["overall"].values()) == 10
    assert s["failures"]["< 5 m"] == {
        **dict.fromkeys(FAILURE_CAUSES, 0),
        "stopped at a false detection": 1,
        "stopped outside the region": 1,
        "boxed in": 1,
        "out of steps": 1,
        "graph full": 1,
        "stuck": 1,
    }
    text = markdown_report({"ovgnav": s})
    assert "Why episodes failed" in text and "| ovgnav | overall | 10 | 1 (10%) | 1 (10%) | 1 (10%) | 2 (20%) |" in text
    assert "Why episodes failed" not in markdown_report(
        {
            "random": summarise(
                {k: full[k] for k in full if k in ("called_stop", "final_dist_m", "travelled_m", "shortest_m", "goal")}
            )
        }
    )


def test_paper_shaped_tables_put_the_papers_numbers_and_the_gain_over_random_beside_ours():
    """Tables I and III from constructed results of random subgoals and
    OVG-Nav on the same 4 episodes, clean and noisy (OVG-Nav succeeds on 3,
    random on 1): our SR and the paired gain, the paper's numbers and its gain
    (35.8 - 19.7 = +16.1 SR points, clean only); no table without its agents."""
    from ovgjax.eval import paper_tables

    res = {
        "final_dist_m": np.zeros(4),
        "shortest_m": np.array([2.0, 6.0, 12.0, 4.0]),
        "travelled_m": np.array([2.0, 6.0, 12.0, 4.0]),
        "goal": np.array([0, 0, 1, 2]),
    }
    ovgnav = summarise({**res, "called_stop": np.array([True, True, True, False])})
    rand = summarise({**res, "called_stop": np.array([True, False, False, False])})
    both = {f"{a} ({st})": s for st in ("clean", "noisy") for a, s in (("ovgnav", ovgnav), ("random", rand))}
    text = paper_tables(both, ("clean", "noisy"))
    gain = paired_differences(both, "random (clean)")["ovgnav (clean)"]["sr"]
    assert gain[0] == pytest.approx(0.5)
    clean = "| clean | 4 | 75.0 ± 49.0 | 75.0 ± 49.0 | 0.0 ± 0.0 | 35.8 | 12.3 | 5.69 |"
    assert f"{clean} 50.0 ± {100 * gain[1]:.1f} | +16.1 |" in text
    assert "| noisy | 4 | 75.0 ± 49.0 | 75.0 ± 49.0 | 0.0 ± 0.0 | 27.8 | 8.1 | 6.40 | 50.0 ±" in text
    assert "| random subgoal | 4 | 25.0 ± 49.0 | 25.0 ± 49.0 | 19.7 | 5.3 | - | - | - |" in text
    assert (
        "| OVG-Nav (both) | 4 | 75.0 ± 49.0 | 75.0 ± 49.0 | 35.8 | 12.3 | 50.0 ±" in text and "| +16.1 / +7.0 |" in text
    )
    assert "Table II (OVGNet)" not in text  # no online ranking in these results
    # Table II: the online ranking at the agent's own decisions, the best rule's beside it.
    online = {
        "agent": {"decisions": 9, "nrs": 0.61, "esa": 0.55, "mdt_m": 1.25, "esa_ref": 0.5, "mdt_ref_m": 2.0},
        "random": {"decisions": 9, "nrs": 0.52, "esa": 0.5, "mdt_m": 2.0},
        "nearest": {"decisions": 9, "nrs": 0.58, "esa": 0.5, "mdt_m": 1.5},
    }
    two = paper_tables({"ovgnav": {**ovgnav, "online": online}, "random": rand})
    assert "| φ + ψ (the method) | 9 | 0.610 | 0.550 | 1.25 | 0.500 / 2.00 | 0.580 (nearest) | 0.912 | 0.695 |" in two
    assert paper_tables({"frontier": rand}) == "" and markdown_report({"ovgnav": ovgnav}).startswith("Table I")


def test_an_interrupted_evaluation_marks_every_program_it_did_not_finish():
    """Random finished, the frontier explorer's program cut short after 3 of 8
    episodes, the noisy setting's programs never started: each of those is
    listed with the episodes it has, the finished one is not."""
    from ovgjax.eval.evaluation import incomplete

    expected = ["random (clean)", "frontier (clean)", "random (noisy)", "frontier (noisy)"]
    summaries = {"random (clean)": {"overall": {"episodes": 8}}, "frontier (clean)": {"overall": {"episodes": 3}}}
    assert incomplete(expected, summaries, 8) == {"frontier (clean)": 3, "random (noisy)": 0, "frontier (noisy)": 0}
    assert incomplete(expected[:1], summaries, 8) == {}


def test_table_three_lists_the_bounds_with_their_share_of_the_oracles_headroom():
    """Random subgoals succeed on 1 of 4 episodes, the room oracle on 2, the
    geodesic oracle on all 4: the room oracle's +25 SR points are a third of
    the oracle's +75; the bounds have no paper numbers."""
    from ovgjax.eval import paper_tables

    res = {
        "final_dist_m": np.zeros(4),
        "shortest_m": np.full(4, 2.0),
        "travelled_m": np.full(4, 2.0),
        "goal": np.array([0, 0, 1, 2]),
    }
    runs = {
        "random": [True, False, False, False],
        "room-oracle": [True, True, False, False],
        "oracle": [True, True, True, True],
    }
    text = paper_tables({a: summarise({**res, "called_stop": np.array(s)}) for a, s in runs.items()})
    assert "| room oracle (bound) | 4 | 50.0 ± 56.6 | 50.0 ± 56.6 | - | - | 25.0 ±" in text
    assert "| 33% | - |" in text and "| 100% | - |" in text
    assert text.index("random subgoal") < text.index("room oracle (bound)") < text.index("geodesic oracle (bound)")


def test_the_evaluation_config_refuses_unknown_agents_and_settings_and_picks_episodes_round_robin():
    from ovgjax.eval import EvalConfig
    from ovgjax.eval.evaluation import select_episodes

    EvalConfig(agents=("random", "mine"), models={"mine": "some/folder"}, max_steps=10)  # a variant's name
    for bad in ({"agents": ("telepathy",)}, {"agents": ()}, {"settings": ("windy",)}, {"settings": ()}):
        with pytest.raises(ValueError):
            EvalConfig(**{"agents": ("random",), "models": {}, "max_steps": 10, **bad})
    # A recording comes from the scored run's first batch: 3 episodes of 2 OVG agents need a batch of 6.
    ok = {"agents": ("random", "oracle", "frontier"), "models": {}, "max_steps": 10, "batch": 6}
    EvalConfig(**ok, record=3)
    with pytest.raises(ValueError, match=r"--record 4: .* 3 episodes of the 2 agents at --batch 6; record at most 3"):
        EvalConfig(**ok, record=4)
    EvalConfig(**{**ok, "agents": ("frontier",)}, record=4)  # the frontier explorer is never recorded
    episodes, _, _ = generate_split(PRESETS["tiny"], "val")
    picked = select_episodes(episodes, 4)
    assert len(picked) == 4 and {e.house_seed for e in picked} == {e.house_seed for e in episodes}  # every house
    assert select_episodes(episodes) == episodes


def test_a_recording_holds_the_last_decisions_panorama_where_none_was_rendered():
    from ovgjax.viz.episode import _held

    frames = np.zeros((5, 2, 2, 3), np.uint8)
    frames[1], frames[3] = 7, 9  # rendered at steps 1 and 3 (gated: at decisions)
    held = _held(frames)
    assert [int(f.max()) for f in held] == [0, 7, 7, 9, 9] and not frames[2].any()  # the input is left as it was
