"""The stage runner's rules (scripts/chain.py, docs/chain.md) on hand-made checkpoint folders: which stage is next,
when a stage is stale, how targets are judged, what `land` accepts; and the compact prior checkpoint."""

from __future__ import annotations

import io
import json
import tarfile
from pathlib import Path

import pytest
import torch
import yaml

from conftest import synthetic_library
from nap_newton.chain.config import ChainCfg, StageCfg, Target, dig, load_chain
from nap_newton.chain.stages import Chain, _flags, land
from nap_newton.config import ConfigError, from_dict
from nap_newton.paths import CONFIG_DIR, file_id


def _chain(tmp: Path) -> Chain:
    stages = {
        "track": StageCfg(kind="track", config="track.yaml", eval_out="r/track.json",
                          targets=[Target(key="library.success_rate", min=0.95)]),
        "distill": StageCfg(kind="distill", config="distill.yaml", needs=["track"], eval_out="r/latent.json",
                            targets=[Target(key="s", over="t", min=0.9)]),
        "prior": StageCfg(kind="prior", config="prior.yaml", needs=["distill"], eval_out="r/prior.json"),
    }  # fmt: skip
    return Chain(ChainCfg(checkpoints=str(tmp / "ck"), work=str(tmp / "work"), stages=stages), tmp)


def _commit(chain: Chain, name: str, weights: bytes, inputs: dict, targets: list | None) -> None:
    """A stage folder as the runner leaves it: a model file, and a record of its inputs and evaluation."""
    ck = chain.ckpt_dir(name)
    ck.mkdir(parents=True, exist_ok=True)
    (ck / "model.pt").write_bytes(weights)
    ev = None if targets is None else {"model": file_id(ck / "model.pt"), "targets": targets}
    (ck / "stage.json").write_text(json.dumps({"stage": name, "inputs": inputs, "eval": ev}))


def test_next_completes_the_chain_before_improving_it(tmp_path):
    ch = _chain(tmp_path)
    assert [ch.status(n).state for n in ch.cfg.stages] == ["missing"] * 3
    assert ch.next_stage() == "track"
    below = [{"target": "library.success_rate >= 0.95", "value": 0.616, "met": False}]
    _commit(ch, "track", b"tracker v1", {}, below)
    # the tracker is below its target, but the missing latent model comes first
    assert ch.status("track").state == "below" and "0.616" in ch.status("track").detail
    assert ch.next_stage() == "distill"
    met = [{"target": "x", "value": 1, "met": True}]
    _commit(ch, "distill", b"latent v1", {"track": file_id(ch.model("track"))}, met)
    assert ch.status("distill").state == "met"
    assert ch.next_stage() == "prior"
    _commit(ch, "prior", b"prior v1", {"distill": file_id(ch.model("distill"))}, [])
    assert ch.next_stage() == "track"  # chain complete: now the first stage below its target
    assert ch.next_stage(only=["distill", "prior"]) is None
    # the tracker trained further: the latent model distilled from the old one is stale, the prior is not (yet)
    (ch.model("track")).write_bytes(b"tracker v2")
    assert ch.status("track").state == "unevaluated"  # its evaluation was of v1
    assert ch.status("distill").state == "stale" and "track" in ch.status("distill").detail
    assert ch.status("prior").state == "met"
    assert ch.next_stage() == "distill"


def test_the_plans_focus_picks_what_next_improves(tmp_path, capsys):
    """After the first window's chain (tracker, latent model, prior, far goal) `next` would start the missing
    hand-reaching stage; a focus in the chain YAML keeps it on the stages named (here the latent model, which is
    below its target, though the tracker before it is too); `--only` overrides the focus for one command."""
    from nap_newton.cli.chain import main as chain_main

    def stage(kind, config, needs, **kw):
        return {"kind": kind, "config": config, "needs": needs, "eval_out": f"r/{config}", **kw}

    stages = {"track": stage("track", "track.yaml", []), "distill": stage("distill", "distill.yaml", ["track"]),
              "prior": stage("prior", "prior.yaml", ["distill"]),
              "goal": stage("policy", "nap_goal.yaml", ["prior", "distill"], task="goal"),
              "reach": stage("policy", "nap_reach.yaml", ["prior", "distill"], task="reach")}  # fmt: skip
    cfg = {"checkpoints": str(tmp_path / "ck"), "stages": stages, "focus": ["distill", "prior", "goal"]}
    (tmp_path / "chain.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    ch = Chain(load_chain(tmp_path / "chain.yaml"), tmp_path)
    below = [{"target": "t", "value": 0.1, "met": False}]
    _commit(ch, "track", b"tracker", {}, below)
    _commit(ch, "distill", b"latent", {"track": file_id(ch.model("track"))}, below)
    _commit(ch, "prior", b"prior", {"distill": file_id(ch.model("distill"))}, below)
    _commit(ch, "goal", b"goal", {"prior": file_id(ch.model("prior")), "distill": file_id(ch.model("distill"))}, below)
    assert ch.next_stage() == "distill"
    assert ch.next_stage(only=list(stages)) == "reach"  # without the focus: the missing stage first
    capsys.readouterr()
    assert chain_main(["status", "--config", str(tmp_path / "chain.yaml")]) == 0
    assert capsys.readouterr().out.splitlines()[-2] == (
        "next: distill (among distill, prior, goal: the focus in the chain YAML)"
    )
    assert chain_main(["status", "--config", str(tmp_path / "chain.yaml"), "--only", "goal,reach"]) == 0
    assert capsys.readouterr().out.splitlines()[-2] == "next: reach (among goal, reach: --only)"
    assert chain_main(["status", "--config", str(tmp_path / "chain.yaml"), "--only", "goal", "reach"]) == 0
    assert capsys.readouterr().out.splitlines()[-2] == "next: reach (among goal, reach: --only)"  # as typed on 12-21
    cfg["focus"] = ["distill", "gaol"]
    with pytest.raises(ConfigError, match=r"focus: unknown stage\(s\) gaol; stages: track, distill, prior"):
        from_dict(ChainCfg, cfg)
    cfg["focus"] = []
    with pytest.raises(ConfigError, match="focus: name at least one stage"):
        from_dict(ChainCfg, cfg)


def test_a_commands_minutes_count_from_when_the_device_command_began(tmp_path, monkeypatch, capsys):
    """On 2026-12-21 a first command on a fresh machine unpacked the bundle and built the motion library for about
    2 minutes before chain.py started; its 9.5 minutes then counted from chain.py's start and the command ran past
    the call's 10-minute limit. gpu_session.sh passes its own start (--started): the deadline is that plus the
    minutes (here 100 s before now + 9.5 x 60 s), and minutes spent before the chain began are a named error."""
    import time

    from nap_newton.cli.chain import main as chain_main

    ch = _chain(tmp_path)
    cfg = {"checkpoints": str(tmp_path / "ck"), "work": str(tmp_path / "work"),
           "stages": {n: {"kind": s.kind, "config": s.config, "needs": s.needs, "eval_out": s.eval_out}
                      for n, s in ch.cfg.stages.items()}}  # fmt: skip
    (tmp_path / "chain.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    deadlines = []
    monkeypatch.setattr(Chain, "run", lambda self, name, deadline, train=True: deadlines.append((name, deadline)))
    monkeypatch.setattr(Chain, "next_stage", lambda self, only=None: None if deadlines else "track")
    began = time.time() - 100.0
    args = ["next", "--config", str(tmp_path / "chain.yaml"), "--minutes", "9.5"]
    assert chain_main([*args, "--started", str(began)]) == 0
    assert deadlines == [("track", began + 570.0)]
    assert "[chain] 1.7 of 9.5 min used before the chain began" in capsys.readouterr().out
    assert chain_main([*args, "--started", str(time.time() - 600.0)]) == 2
    assert "the 9.5 minutes were spent before the chain began (10.0 min ago)" in capsys.readouterr().err
    assert chain_main([*args, "--started", str(time.time() + 60.0)]) == 2
    assert "is in the future" in capsys.readouterr().err


def test_the_stage_table_follows_the_chains_order(tmp_path):
    """docs/results.md lists the stages as the chain runs them (tracker, latent model, prior, far goal), not by
    name (distill, goal, prior, track); a stage the chain YAML does not name comes last."""
    from nap_newton.cli.results_table import stage_rows

    ch = _chain(tmp_path)
    for name in ("goal", "prior", "distill", "track", "extra"):
        _commit(ch, name, name.encode(), {}, [{"target": "t", "value": 1, "met": True}])
    rows = stage_rows(tmp_path / "ck", ["track", "distill", "prior", "goal"])
    assert [r.split(" | ")[0] for r in rows] == ["| track", "| distill", "| prior", "| goal", "| extra"]


def test_a_stage_keeps_where_its_time_went_and_shows_only_progress(tmp_path, capsys):
    """The committed train.log keeps rsl-rl's collection and learning seconds of every iteration (how a window's
    minutes split between the rollout and the update) and the update's losses (whether the critic keeps up); a
    device command's output, of which only the tail comes back, shows the progress and errors without the
    per-iteration lines."""
    from nap_newton.chain.stages import _keep_log

    ch = _chain(tmp_path)
    block = ["[train] iteration 10/20", "             Collection time: 12.500s", "               Learning time: 1.800s",
             "                 Mean reward: 0.93", "         Mean action std: 0.40", "   /track/mean_error_m: 0.1170",
             "         Mean value loss: 41.2000", "     Mean surrogate loss: -0.0031", "   Mean bound loss: 0.0000",
             "   /episode_metric/goal_progress: 0.4200", "Traceback (most recent call last):"]  # fmt: skip
    log = tmp_path / "full.log"
    ch.call(["-c", f"print({chr(10).join(block)!r})"], log)
    shown = [ln.strip() for ln in capsys.readouterr().out.splitlines()[1:]]
    assert shown == ["[train] iteration 10/20", "Traceback (most recent call last):"]
    _keep_log(log, tmp_path / "train.log", append=False)
    kept = [ln.strip() for ln in (tmp_path / "train.log").read_text().splitlines()[1:]]
    assert kept == [b.strip() for b in block if "std" not in b]


def test_eval_without_a_stage_evaluates_each_unevaluated_one_and_names_a_failure(tmp_path, monkeypatch, capsys):
    """After a window trained with --no-eval: the tracker and the prior await an evaluation (no record of one),
    the latent model has one of its own weights. `chain.py eval` evaluates the two in the chain's order; the
    tracker's failing does not stop the prior's, and the command exits 1 naming it."""
    from nap_newton.chain.stages import StageError
    from nap_newton.cli.chain import _evaluate

    ch = _chain(tmp_path)
    _commit(ch, "track", b"tracker", {}, None)
    _commit(ch, "distill", b"latent", {"track": file_id(ch.model("track"))}, [{"target": "x", "value": 1, "met": True}])
    _commit(ch, "prior", b"prior", {"distill": file_id(ch.model("distill"))}, None)
    ran = []

    def run(name, deadline, train=True):
        ran.append((name, train))
        if name == "track":
            raise StageError("eval_track.py exited with 2")

    monkeypatch.setattr(ch, "run", run)
    assert _evaluate(ch, None, 1e12) == 1
    assert ran == [("track", False), ("prior", False)]
    out = capsys.readouterr()
    assert "error: eval_track.py exited with 2" in out.err and "the evaluation of track failed" in out.out
    _commit(ch, "track", b"tracker", {}, [{"target": "x", "value": 1, "met": True}])
    _commit(ch, "prior", b"prior", {"distill": file_id(ch.model("distill"))}, [])
    ran.clear()
    assert _evaluate(ch, None, 1e12) == 0 and ran == []
    assert "no stage awaits an evaluation" in capsys.readouterr().out


def test_a_stage_cannot_run_without_its_inputs(tmp_path):
    from nap_newton.chain.stages import StageError

    ch = _chain(tmp_path)
    with pytest.raises(StageError, match=r"distill needs the committed checkpoint of track \(.*track/model.pt\)"):
        ch.run("distill", deadline=0.0)


def test_targets_by_hand():
    result = {"tracking": {"student": {"success_rate": 0.45}, "teacher": {"success_rate": 0.5}}, "rows": [{"ms": 4.0}]}
    ratio = Target(key="tracking.student.success_rate", over="tracking.teacher.success_rate", min=0.9)
    assert ratio.value(result) == pytest.approx(0.9)
    assert ratio.met(result)
    assert not Target(key="tracking.student.success_rate", over="tracking.teacher.success_rate", min=0.91).met(result)
    assert Target(key="rows.0.ms", max=5.0).met(result) and not Target(key="rows.0.ms", max=3.9).met(result)
    assert Target(key="missing.key", min=0.0).value(result) is None
    assert not Target(key="missing.key", min=0.0).met(result)  # no measurement is never a met target
    assert dig({"a": True}, "a") is None  # a flag is not a number
    assert ratio.describe() == "tracking.student.success_rate / tracking.teacher.success_rate >= 0.9"


def test_chain_config_errors_are_named(tmp_path):
    with pytest.raises(ConfigError, match="give 'min' or 'max'"):
        from_dict(Target, {"key": "a"})
    bad = {"stages": {"goal": {"kind": "policy", "task": "goal", "config": "nap_goal.yaml", "needs": ["prior"],
                               "eval_out": "x.json"}}}  # fmt: skip
    with pytest.raises(ConfigError, match=r"stages\.goal\.needs: unknown stage 'prior'"):
        from_dict(ChainCfg, bad)
    with pytest.raises(ConfigError, match=r"unknown config key 'stages\.goal\.minuets'"):
        from_dict(ChainCfg, {"stages": {"goal": {"minuets": 3}}})
    with pytest.raises(ConfigError, match=r"stages.goal.minutes: 0.0 is out of range \(must be > 0\)"):
        from_dict(ChainCfg, {"stages": {"goal": {"minutes": 0}}})
    goal = {"kind": "policy", "task": "goal", "config": "nap_goal.yaml", "eval_out": "x.json", "dataset_repeats": 4}
    with pytest.raises(ConfigError, match=r"stages\.goal\.dataset_repeats: only a prior stage collects a dataset"):
        from_dict(ChainCfg, {"stages": {"goal": goal}})
    with pytest.raises(ConfigError, match=r"stages.prior.dataset_repeats: 0 is out of range"):
        from_dict(ChainCfg, {"stages": {"prior": {"kind": "prior", "dataset_repeats": 0}}})


def test_the_shipped_plan_loads_and_orders_its_needs():
    cfg = load_chain(CONFIG_DIR / "chain.yaml")
    names = list(cfg.stages)
    assert names[:4] == ["track", "distill", "prior", "goal"]
    assert cfg.stages["goal"].needs == ["prior", "distill"]
    # one window's stages after the transfers: distill, prior, goal (docs/chain.md's plan, 19 minutes evaluated)
    plan = sum(cfg.stages[n].minutes + cfg.stages[n].reserve_minutes for n in ("distill", "prior", "goal"))
    assert plan == pytest.approx(7.0 + 5.5 + 6.5)


def test_stage_config_is_self_contained_and_names_committed_inputs(tmp_path):
    cfg = load_chain(CONFIG_DIR / "chain.yaml")
    ch = Chain(cfg, CONFIG_DIR.parent)
    import yaml

    goal = yaml.safe_load(ch.write_config("goal", tmp_path / "goal.yaml").read_text())
    assert "base" not in goal
    assert goal["action"]["prior"] == "checkpoints/prior/model.pt"
    assert goal["action"]["latent"] == "checkpoints/distill/model.pt"
    assert goal["num_envs"] == 4096 and goal["runner"]["save_interval"] == 10
    distill = yaml.safe_load(ch.write_config("distill", tmp_path / "distill.yaml").read_text())
    alg = distill["algorithm"]
    assert alg["name"] == "distill" and alg["teacher"] == "checkpoints/track/model.pt"
    assert alg["model"]["decoder_dims"] == [1024, 512]
    assert distill["task"]["motion_library"] == "runs/motion/cmu.npz"
    assert alg["loss"]["ar1_weight"] == 0.005  # distill.yaml's own keys survive the merge
    assert "clip_param" not in alg and "_replace" not in alg  # track.yaml's PPO section replaced, not mixed in
    # the shipped subset (locomotion and sitting) goes to the tracker and its student, not to the NaP tasks
    subset = ["walk", "turn", "run", "start/stop", "sit"]
    assert distill["task"]["categories"] == subset
    assert yaml.safe_load(ch.write_config("track", tmp_path / "track.yaml").read_text())["task"]["categories"] == subset
    assert "categories" not in (goal.get("task") or {})


def test_a_subset_is_evaluated_and_judged_apart(tmp_path, monkeypatch):
    """The tracker's evaluation is asked for the chain's subset (whatever config trained the checkpoint), and its
    target reads the subset's figure: 0.97 on the subset meets ">= 0.95" while the whole library's 0.6 would not."""
    ch = _chain(tmp_path)
    ch.cfg.subset = ["walk", "sit"]
    ch.cfg.stages["track"].targets = [Target(key="library.subset.success_rate", min=0.95)]
    _commit(ch, "track", b"tracker v1", {}, None)
    (ch.ckpt_dir("track") / "config.yaml").write_text("{}\n")
    calls = []

    def fake_call(cmd, log):
        calls.append(cmd)
        (tmp_path / "r").mkdir(exist_ok=True)
        (tmp_path / "r/track.json").write_text(json.dumps({"library": {"success_rate": 0.6,
                                                                       "subset": {"success_rate": 0.97}}}))  # fmt: skip

    monkeypatch.setattr(ch, "call", fake_call)
    ev = ch.evaluate("track", tmp_path / "log")
    cmd = calls[0]
    assert cmd[0] == "scripts/eval_track.py" and cmd[cmd.index("--subset") + 1 : cmd.index("--subset") + 3] == [
        "walk", "sit"]  # fmt: skip
    assert ev["targets"] == [{"target": "library.subset.success_rate >= 0.95", "value": 0.97, "met": True}]
    with pytest.raises(ConfigError, match=r"subset\[0\]: 'dance' is not one of"):
        from_dict(ChainCfg, {"subset": ["dance"]})


def test_a_trained_stage_comes_back_though_its_evaluation_fails(tmp_path, monkeypatch):
    """A device command packs the stage it trained before evaluating it: an evaluation that fails (or that the
    command's limit cuts off) must not leave only the last safety export, or nothing, in <stage>.tgz."""
    from nap_newton.chain.stages import StageError

    ch = _chain(tmp_path)
    ch.out = tmp_path / "out"
    ch.cfg.stages["track"].minutes = 1.0

    def fake_call(cmd, log):
        log.write_text("[train] done\n")
        if cmd[0] == "scripts/train.py":
            run = Path(cmd[cmd.index("--run-dir") + 1])
            (tmp_path / run).mkdir(parents=True, exist_ok=True)
            (tmp_path / run / "training.json").write_text('{"iterations": 3}')
            return
        raise StageError(f"{cmd[0]} exited with 2")

    monkeypatch.setattr(ch, "call", fake_call)
    monkeypatch.setattr(ch, "export", lambda name, run_dir: ch.model(name).write_bytes(b"trained weights"))

    def write_config(name: str, path: Path) -> Path:
        path.write_text("{}\n")
        return path

    monkeypatch.setattr(ch, "write_config", write_config)
    with pytest.raises(StageError, match=r"eval_track\.py exited with 2"):
        ch.run("track", deadline=1e12)
    with tarfile.open(tmp_path / "out" / "track.tgz") as tar:
        packed = {m.name: tar.extractfile(m).read() for m in tar.getmembers()}
    model = str(Path(ch.cfg.checkpoints).relative_to(tmp_path) / "track" / "model.pt")
    assert packed[model] == b"trained weights"
    assert json.loads(packed[model.replace("model.pt", "stage.json")])["eval"] is None


def test_a_repeated_evaluation_records_each_targets_spread(tmp_path, monkeypatch):
    """An evaluation that played its clips three times (``repeats``): each target whose figure has a spread keeps
    it beside the plain run's value (the subset's success and MPJPE; the whole library's success), a target
    without one keeps none, and the results table prints it."""
    from nap_newton.cli.results_table import stage_rows

    ch = _chain(tmp_path)
    ch.cfg.stages["track"].targets = [Target(key="library.subset.success_rate", min=0.95),
                                      Target(key="library.subset.mpjpe_mm", max=60.0),
                                      Target(key="library.success_rate", min=0.5),
                                      Target(key="library.rest.success_rate", min=0.1)]  # fmt: skip
    _commit(ch, "track", b"tracker v1", {}, None)
    (ch.ckpt_dir("track") / "config.yaml").write_text("{}\n")

    def three(a: float, b: float, c: float) -> dict:
        return {"runs": [a, b, c], "min": min(a, b, c), "median": sorted((a, b, c))[1], "max": max(a, b, c)}

    result = {"library": {"success_rate": 0.6, "subset": {"success_rate": 0.96, "mpjpe_mm": 50.0},
                          "rest": {"success_rate": 0.2},
                          "repeats": {"success_rate": three(0.6, 0.58, 0.61),
                                      "subset_success_rate": three(0.96, 0.94, 0.97),
                                      "subset_mpjpe_mm": three(50.0, 52.5, 49.0)}}}  # fmt: skip

    def fake_call(cmd, log):
        (tmp_path / "r").mkdir(exist_ok=True)
        (tmp_path / "r/track.json").write_text(json.dumps(result))

    monkeypatch.setattr(ch, "call", fake_call)
    ev = ch.evaluate("track", tmp_path / "log")
    spreads = [t.get("spread") for t in ev["targets"]]
    assert spreads == [{"runs": 3, "min": 0.94, "median": 0.96, "max": 0.97},
                       {"runs": 3, "min": 49.0, "median": 50.0, "max": 52.5},
                       {"runs": 3, "min": 0.58, "median": 0.6, "max": 0.61}, None]  # fmt: skip
    ck = ch.ckpt_dir("track")
    (ck / "stage.json").write_text(json.dumps({"stage": "track", "eval": ev}))
    row = stage_rows(ck.parent)[0]
    assert "library.subset.success_rate >= 0.95: 0.96 (0.94-0.97 over 3 runs) (met)" in row
    assert "library.rest.success_rate >= 0.1: 0.2 (met)" in row


def test_a_ratio_targets_spread_is_the_ratio_run_by_run(tmp_path, monkeypatch):
    """The latent model's target (student's subset success over its teacher's) with both played three times: the
    spread is run 1 over run 1, 2 over 2, 3 over 3: 0.72/0.80 = 0.9, 0.70/0.78 = 0.8974, 0.75/0.75 = 1.0; runs that
    do not pair up give none."""
    ch = _chain(tmp_path)
    t = Target(key="tracking.student.subset.success_rate", over="tracking.teacher.subset.success_rate", min=0.9)
    ch.cfg.stages["distill"].targets = [t]

    def runs(*v: float) -> dict:
        return {"runs": list(v), "min": min(v), "median": sorted(v)[len(v) // 2], "max": max(v)}

    student = {"subset": {"success_rate": 0.72}, "repeats": {"subset_success_rate": runs(0.72, 0.70, 0.75)}}
    teacher = {"subset": {"success_rate": 0.80}, "repeats": {"subset_success_rate": runs(0.80, 0.78, 0.75)}}
    result = {"tracking": {"student": student, "teacher": teacher}}
    _commit(ch, "track", b"tracker v1", {}, None)
    _commit(ch, "distill", b"latent v1", {"track": file_id(ch.model("track"))}, None)
    (ch.ckpt_dir("distill") / "config.yaml").write_text("{}\n")

    def fake_call(cmd, log):
        (tmp_path / "r").mkdir(exist_ok=True)
        (tmp_path / "r/latent.json").write_text(json.dumps(result))

    monkeypatch.setattr(ch, "call", fake_call)
    [rec] = ch.evaluate("distill", tmp_path / "log")["targets"]
    assert rec["target"] == "tracking.student.subset.success_rate / tracking.teacher.subset.success_rate >= 0.9"
    assert (rec["value"], rec["met"]) == (0.9, True)
    assert rec["spread"] == {"runs": 3, "min": 0.8974, "median": 0.9, "max": 1.0}
    teacher["repeats"]["subset_success_rate"] = runs(0.80, 0.78)
    assert t.spread(result) is None


def test_eval_flags():
    assert _flags({"episodes": 1000, "overlay": ["a.yaml", "b.yaml"], "skip_teacher": True, "record": None}) == [
        "--episodes", "1000", "--overlay", "a.yaml", "--overlay", "b.yaml", "--skip-teacher"]  # fmt: skip


def _tgz(path: Path, members: dict[str, bytes]) -> None:
    with tarfile.open(path, "w:gz") as tar:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))


def test_land_puts_files_in_place_and_refuses_others(tmp_path):
    back = tmp_path / "back"
    back.mkdir()
    _tgz(back / "goal.tgz", {"checkpoints/goal/model.pt": b"w", "docs/results/nap_goal.json": b"{}"})
    _tgz(back / "wcache.tgz", {"wcache/x": b"kernel"})  # the kernel cache is not a stage's
    root = tmp_path / "repo"
    assert land(back, root) == ["checkpoints/goal/model.pt", "docs/results/nap_goal.json"]
    assert (root / "checkpoints/goal/model.pt").read_bytes() == b"w"
    for bad in ("../evil", "docs/media/x.gif", "README.md"):
        _tgz(back / "goal.tgz", {bad: b"x"})
        with pytest.raises(ValueError, match="refusing member"):
            land(back, root)


def test_a_device_lands_again_what_it_sent_back_and_the_tree_lacks(tmp_path):
    """Each call brings a fresh copy of the tree: a stage the last call trained, not landed in between, is landed
    again on the machine (and sent back again), so it is not retrained from the older checkpoint."""

    def command(n: int) -> Chain:
        chain = _chain(tmp_path)
        chain.out = tmp_path / f"out{n}"
        return chain

    _commit(command(0), "distill", b"old", {"track": "t"}, None)
    first = command(1)
    first.state_at_start("distill")  # what the command found, as run() reads it
    _commit(first, "distill", b"new", {"track": "t"}, None)  # what it trained
    first.pack("distill")
    assert (tmp_path / "out1/distill.tgz").is_file()

    _commit(command(0), "distill", b"old", {"track": "t"}, None)  # the next call's copy of the unlanded tree
    second = command(2)
    (line,) = second.reland()
    assert "distill" in line and "was not landed" in line
    assert second.model("distill").read_bytes() == b"new"
    assert land(tmp_path / "out2", tmp_path / "local", "ck") == ["ck/distill/model.pt", "ck/distill/stage.json"]
    assert (tmp_path / "local/ck/distill/model.pt").read_bytes() == b"new"  # landing this call's folder brings it
    assert command(3).reland() == []  # landed: the machine's copy is dropped
    assert not (tmp_path / "work/sent/distill.tgz").exists()

    fourth = command(4)
    fourth.state_at_start("distill")
    _commit(fourth, "distill", b"newer", {"track": "t"}, None)
    fourth.pack("distill")
    _commit(command(0), "distill", b"other", {"track": "t"}, None)  # the tree changed otherwise: it is kept
    (line,) = command(5).reland()
    assert "kept the tree's" in line
    assert command(0).model("distill").read_bytes() == b"other"


def test_compact_prior_loads_as_the_original_and_resumes(tmp_path):
    from nap_newton.prior.diffusion import DENOISER_PRESETS, CausalDenoiser
    from nap_newton.prior.load import export_compact_prior, is_prior_checkpoint, load_prior
    from nap_newton.prior.tokens import TOKEN_DIM

    torch.manual_seed(0)
    cfg = DENOISER_PRESETS["tiny"]
    model = CausalDenoiser(cfg)
    opt = torch.optim.AdamW(model.parameters())
    stats = {"mean": torch.randn(TOKEN_DIM), "std": torch.rand(TOKEN_DIM) + 0.5}
    import dataclasses

    full = {"model": model.state_dict(), "ema": None, "optimizer": opt.state_dict(), "step": 7, "stats": stats,
            "model_cfg": dataclasses.asdict(cfg), "train_cfg": {"batch_size": 8}, "data": {}}  # fmt: skip
    torch.save(full, tmp_path / "model_7.pt")
    small = export_compact_prior(tmp_path / "model_7.pt", tmp_path / "model.pt")
    data = torch.load(small, weights_only=False)
    assert "optimizer" not in data and data["step"] == 7
    assert all(v.dtype == torch.float16 for v in data["model"].values() if v.dim() >= 2)
    assert is_prior_checkpoint(small) and not is_prior_checkpoint(tmp_path / "nothing.pt")
    a, _ = load_prior(tmp_path / "model_7.pt")
    b, st = load_prior(small)
    assert torch.equal(st.mean, stats["mean"])
    for (k, pa), pb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert pb.dtype == torch.float32, k
        assert torch.allclose(pa, pb, atol=2e-3, rtol=1e-3), k  # fp16 rounding of the weights only


def test_a_safety_export_brings_back_the_log_so_far_and_the_stage_end_keeps_it_once(tmp_path):
    """A command killed at its limit returns the watcher's last export; on 12-21 that came back with the train.log
    as committed before the command, so 30 iterations of learning curve were lost. The partial record now holds the
    committed log plus the kept lines logged so far (a resumed stage; afresh, those alone); when training ends
    normally the committed log is put back, so that the stage's own append adds the lines once."""
    from nap_newton.chain.stages import _keep_log, _Watcher

    ch = _chain(tmp_path)
    ck = ch.ckpt_dir("track")
    ck.mkdir(parents=True)
    (ck / "train.log").write_text("$ first session\n                            Mean reward: 1.00\n")
    run_dir = tmp_path / "work/track/run"
    run_dir.mkdir(parents=True)
    log = tmp_path / "work/track/stage.log"
    reward = "                            Mean reward: 2.00\n"
    log.write_text(f"$ scripts/train.py --resume\n[train] resumed at iteration 34\nunkept noise\n{reward}")
    kept = f"$ scripts/train.py --resume\n[train] resumed at iteration 34\n{reward}"
    model = tmp_path / "m.pt"
    model.write_bytes(b"weights")
    for resume, before in ((True, "$ first session\n                            Mean reward: 1.00\n"), (False, "")):
        w = _Watcher(ch, "track", run_dir, {}, [], log, resume)
        w.write_partial_record(model)
        assert (ck / "train.log").read_text() == before + kept
        w.stop()
        assert (ck / "train.log").read_text() == "$ first session\n                            Mean reward: 1.00\n"
    _keep_log(log, ck / "train.log", append=True)  # what run() does after training
    assert (ck / "train.log").read_text().count("Mean reward: 2.00") == 1


def test_the_chain_trains_every_window_stage_on_the_cpu(tmp_path, monkeypatch):
    """`chain.py run` stage by stage as a GPU window runs them (`--no-eval`), on the CPU with tiny sizes: tracker,
    latent model (from the committed tracker), dataset and prior (from the committed latent model), NaP far goal
    (from both, and evaluated by play.py), each trained, exported and packed for the trip back; the other stages'
    evaluation commands as the chain writes them are read by their scripts' own parsers (running them would add a
    minute of CI: tests/test_latent.py and test_prior.py run those scripts); then a second `run track` resumes
    the tracker, which makes the latent model distilled from the first one stale. Figures by hand: the tracker's
    ledger counts 2 iterations x 2 worlds x 4 steps = 16 frames per session; the prior saw 4 steps x 8 windows."""
    from nap_newton.cli import eval_latent, eval_prior, eval_track
    from nap_newton.cli.chain import main as chain_main

    lib = synthetic_library(tmp_path)
    tiny = {"actor": {"hidden_dims": [32, 32]}, "critic": {"hidden_dims": [32, 32]}}
    forgiving = {"task": {"max_error": 10.0}, "env": {"termination": {"fall_height": 0.0}}}  # collect keeps them
    stages = {
        "track": {"kind": "track", "config": "track.yaml", "num_envs": 2, "iterations": 2, "minutes": 1.0,
                  "reserve_minutes": 0.1, "eval_out": str(tmp_path / "r/track.json"),
                  "overrides": {"runner": {"num_steps_per_env": 4, "save_interval": 1}, **tiny},
                  "targets": [{"key": "library.success_rate", "max": 0.5}]},
        "distill": {"kind": "distill", "config": "distill.yaml", "needs": ["track"], "num_envs": 4, "iterations": 2,
                    "minutes": 1.0, "reserve_minutes": 0.1, "eval_out": str(tmp_path / "r/latent.json"),
                    "overrides": {"runner": {"num_steps_per_env": 8, "save_interval": 1}, **forgiving},
                    "eval": {"episodes": 2, "skip_teacher": True},
                    "targets": [{"key": "prior_rollouts.stay_up_fraction", "max": 0.5}]},
        "prior": {"kind": "prior", "config": "prior.yaml", "needs": ["distill"], "iterations": 4, "minutes": 1.0,
                  "reserve_minutes": 0.1, "eval_out": str(tmp_path / "r/prior.json"), "dataset_repeats": 2,
                  "overrides": {"preset": "tiny", "window": 16, "stride": 8, "batch_size": 8, "warmup_steps": 2,
                                "save_every": 2, "log_every": 1},
                  "eval": {"episodes": 2, "seconds": 1.0, "batches": "1", "windows": 4}},
        "goal": {"kind": "policy", "task": "goal", "config": "nap_goal.yaml", "needs": ["prior", "distill"],
                 "num_envs": 3, "iterations": 2, "minutes": 1.0, "reserve_minutes": 0.1,
                 "eval_out": str(tmp_path / "r/goal.json"),
                 "overrides": {"action": {"chunk": 4}, "runner": {"num_steps_per_env": 4, "save_interval": 1}, **tiny},
                 "eval": {"episodes": 3, "num_envs": 3}, "targets": [{"key": "success_rate", "max": 0.5}]},
    }  # fmt: skip
    cfg = {"library": str(lib), "checkpoints": str(tmp_path / "ck"), "work": str(tmp_path / "work"),
           "subset": None, "stages": stages}  # fmt: skip
    (tmp_path / "chain.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    out = tmp_path / "out"
    common = ["--config", str(tmp_path / "chain.yaml"), "--device", "cpu", "--out", str(out)]
    ch = Chain(load_chain(tmp_path / "chain.yaml"), CONFIG_DIR.parent)
    for name in ("track", "distill", "prior"):
        assert ch.next_stage() == name
        assert chain_main(["run", name, "--minutes", "10", "--no-eval", *common]) == 0
    assert chain_main(["next", "--only", "goal", "--minutes", "10", *common]) == 0  # goal, trained and evaluated
    ck = tmp_path / "ck"
    # every stage made from the committed checkpoints of the ones before it, and brought back whole
    assert json.loads((ck / "distill/stage.json").read_text())["inputs"] == {"track": file_id(ck / "track/model.pt")}
    assert json.loads((ck / "goal/stage.json").read_text())["inputs"] == {
        "prior": file_id(ck / "prior/model.pt"), "distill": file_id(ck / "distill/model.pt")}  # fmt: skip
    goal_cfg = yaml.safe_load((ck / "goal/config.yaml").read_text())
    assert goal_cfg["action"]["prior"] == str(ck / "prior/model.pt") and goal_cfg["num_envs"] == 3
    for name in stages:
        with tarfile.open(out / f"{name}.tgz") as tar:
            names = tar.getnames()
        assert f"{str(ck)[1:]}/{name}/model.pt" in names and f"{str(ck)[1:]}/{name}/stage.json" in names
    with tarfile.open(out / "goal.tgz") as tar:  # the evaluated stage comes back with its evaluation
        packed = json.loads(tar.extractfile(f"{str(ck)[1:]}/goal/stage.json").read())
    assert packed["eval"]["targets"][0]["target"] == "success_rate <= 0.5"
    track = json.loads((ck / "track/training.json").read_text())
    assert (track["iterations"], track["env_frames"]) == (2, 16)
    prior = json.loads((ck / "prior/training.json").read_text())
    assert (prior["steps"], prior["windows"]) == (4, 32)
    # the dataset's noisy and perturbed passes played each of the 2 clips on 2 worlds, the clean pass's copy once
    passes = json.loads((tmp_path / "work/dataset/summary.json").read_text())["passes"]
    assert {k: p["played"] for k, p in passes.items()} == {"clean": 2, "noisy": 4, "perturbed": 4}
    # the far goal's evaluation ran on its committed model and was judged (a target an untrained policy meets)
    rec = json.loads((ck / "goal/stage.json").read_text())["eval"]
    assert rec["model"] == file_id(ck / "goal/model.pt") and json.loads((tmp_path / "r/goal.json").read_text())[
        "episodes"] == 3  # fmt: skip
    assert rec["targets"] == [{"target": "success_rate <= 0.5", "value": 0.0, "met": True}]
    assert [ch.status(n).state for n in stages] == ["unevaluated"] * 3 + ["met"] and ch.next_stage() == "track"
    # what `chain.py eval STAGE` runs here after a window, read by each script's own parser, on files that exist
    parsers = {"scripts/eval_track.py": eval_track.parse_args, "scripts/eval_latent.py": eval_latent.parse_args,
               "scripts/eval_prior.py": eval_prior.parse_args}  # fmt: skip
    seen = []

    def parse_only(cmd, log):
        args = parsers[cmd[0]](cmd[1:])
        assert all(Path(a).is_file() for a in cmd if a.endswith((".pt", ".yaml"))), cmd
        seen.append((cmd[0], vars(args)))
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"library": {"success_rate": 0.0}}))

    monkeypatch.setattr(ch, "call", parse_only)
    for name in ("track", "distill", "prior"):  # judged on the stand-in results, recorded as `chain.py eval` does
        record = json.loads((ck / name / "stage.json").read_text())
        record["eval"] = ch.evaluate(name, tmp_path / "log")
        (ck / name / "stage.json").write_text(json.dumps(record))
    (_, track_args), (_, latent_args), (_, prior_args) = seen
    assert track_args["checkpoint"] == str(ck / "track/model.pt") and track_args["config"] == str(
        ck / "track/config.yaml")  # fmt: skip
    assert (latent_args["episodes"], latent_args["skip_teacher"]) == (2, True)
    assert prior_args["latent"] == str(ck / "distill/model.pt") and prior_args["data"] == str(tmp_path / "work/dataset")
    assert (prior_args["episodes"], prior_args["seconds"], prior_args["batches"]) == (2, 1.0, [1])
    monkeypatch.undo()
    # the tracker meets its (stand-in) target, the student has no prior-rollout figure to meet its own
    assert [ch.status(n).state for n in stages] == ["met", "below", "met", "met"]
    # a later window trains the tracker on from its committed checkpoint (met or not); what was distilled from it
    # is stale
    first = file_id(ck / "track/model.pt")
    assert chain_main(["run", "track", "--minutes", "10", "--no-eval", *common]) == 0
    track = json.loads((ck / "track/training.json").read_text())
    assert (track["iterations"], track["env_frames"]) == (4, 32)
    sessions = json.loads((ck / "track/stage.json").read_text())["sessions"]
    assert [s["resumed"] for s in sessions] == [False, True] and file_id(ck / "track/model.pt") != first
    assert ch.status("track").state == "unevaluated" and ch.status("distill").state == "stale"
    assert ch.next_stage() == "distill" and ch.status("prior").state == "met"  # its latent model is unchanged


def test_a_stage_file_missing_from_the_repository_is_named_before_any_work(tmp_path, capsys):
    """The shipped chain names only files the repository has; a misspelled overlay stops every command of the
    chain at once (status included), naming the stage and the path, before a device window is spent on it."""
    from nap_newton.cli.chain import main as chain_main

    assert Chain(load_chain(CONFIG_DIR / "chain.yaml"), CONFIG_DIR.parent).missing_files() == []
    text = (CONFIG_DIR / "chain.yaml").read_text().replace("/eval_terrain.yaml", "/eval_terain.yaml")
    (tmp_path / "chain.yaml").write_text(text)
    capsys.readouterr()
    assert chain_main(["status", "--config", str(tmp_path / "chain.yaml")]) == 2
    err = capsys.readouterr().err
    assert "stages.terrain_goal: no file rsl_configs/eval_terain.yaml" in err
    assert "stages.terrain_velocity: no file rsl_configs/eval_terain.yaml" in err


def _git(root: Path, *args: str) -> None:
    import subprocess

    subprocess.run(["git", "-c", "user.email=t@t", "-c", "user.name=t", *args], cwd=root, check=True,
                   capture_output=True)  # fmt: skip


def test_a_stale_stage_is_played_with_the_inputs_it_was_made_from_out_of_git(tmp_path):
    """The far goal trained on latent model v1; a later window committed v2 (the far goal is stale). `inputs`
    gives v1's bytes from the commit before, the prior still committed as it was, and the overlay names both
    under the action layer's keys; an identity found in no commit is named, not guessed."""
    from nap_newton.chain.history import action_overlay, trained_inputs
    from nap_newton.chain.stages import StageError

    stages = {"distill": StageCfg(kind="distill", config="distill.yaml", eval_out="r/l.json"),
              "prior": StageCfg(kind="prior", config="prior.yaml", needs=["distill"], eval_out="r/p.json"),
              "goal": StageCfg(kind="policy", task="goal", config="nap_goal.yaml", needs=["prior", "distill"],
                               eval_out="r/g.json")}  # fmt: skip
    ch = Chain(ChainCfg(checkpoints="ck", work="work", stages=stages), tmp_path)
    _git(tmp_path, "init", "-q")
    _commit(ch, "distill", b"latent v1", {}, None)
    _commit(ch, "prior", b"prior v1", {"distill": file_id(ch.model("distill"))}, None)
    _commit(ch, "goal", b"goal v1", {"prior": file_id(ch.model("prior")), "distill": file_id(ch.model("distill"))},
            None)  # fmt: skip
    _git(tmp_path, "add", "-A")
    _git(tmp_path, "commit", "-qm", "the first chain")
    _commit(ch, "distill", b"latent v2", {}, None)
    _git(tmp_path, "commit", "-qam", "the latent model retrained")
    (tmp_path / "ck" / "distill" / "model.pt").write_bytes(b"latent v3, not committed")
    assert ch.status("goal").state == "stale"

    found = trained_inputs(ch, "goal", tmp_path / "inputs")
    assert found["distill"][0] == tmp_path / "inputs" / "distill" / "model.pt"
    assert found["distill"][0].read_bytes() == b"latent v1" and found["distill"][1] is not None
    assert found["prior"] == (ch.model("prior"), None)
    assert action_overlay(found) == {"action": {"prior": str(ch.model("prior")), "latent": str(found["distill"][0])}}

    rec = json.loads((ch.ckpt_dir("goal") / "stage.json").read_text())
    rec["inputs"]["distill"] = "0123456789abcdef"
    (ch.ckpt_dir("goal") / "stage.json").write_text(json.dumps(rec))
    with pytest.raises(StageError, match="distill it was trained with \\(0123456789abcdef\\)"):
        trained_inputs(ch, "goal", tmp_path / "inputs")
