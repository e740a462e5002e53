"""The stage runner: trains the chain tracker -> latent model -> prior -> NaP policies one stage at a time, each
from the committed checkpoints of the stages it needs, and leaves each result where it is committed.

Per stage, ``checkpoints/<stage>/`` holds ``model.pt`` (compact: fp16 weights, no optimizer state), the
``config.yaml`` that trained it (self-contained, no ``base``), ``training.json`` (the ledger: device, samples and
wall-clock per training session), ``stage.json`` (the identities of the inputs it was made from, the sessions of
this runner, the evaluation against the targets) and ``train.log``; its evaluation JSON goes to docs/results/.
A stage whose inputs changed since it was made is stale and trains afresh; a present, fresh stage below its
target resumes from its committed checkpoint. The runner works from subprocesses (the repository's own scripts),
so every stage is the command a user would type, and a crash in one names itself.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tarfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from nap_newton.chain.config import ChainCfg, StageCfg
from nap_newton.config import load_yaml, merge
from nap_newton.paths import atomic_write, file_id, latest_checkpoint

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
# what the committed train.log keeps of a stage's output (rsl-rl prints ~40 lines per iteration): progress, errors,
# the learning curve, each iteration's collection and learning seconds (where a window's time goes), and how its
# episodes ended (success, falls, the divergence guard: a contact overflow shows there) with the task's episode
# metrics (the far goal's progress toward its goals: a learning curve before any far goal is reached), and the
# update's losses (value, surrogate, bound: whether the critic keeps up, when the return stays flat)
_PER_ITERATION = r"/track/|(Collection|Learning) time|/episode/(success|fell|diverged):|/episode_metric/"
_LOG_KEEP = re.compile(rf"^\[|rror|Mean reward|Mean episode length|Mean \w+ loss:|{_PER_ITERATION}|Traceback|wrote ")
# of those, what a device command's output leaves out: the per-iteration lines, which would push the progress and
# the errors out of the little of it that comes back
_LOG_QUIET = re.compile(rf"Mean|{_PER_ITERATION}")
TRAIN_TASK = {"track": "track", "distill": "distill"}
# a policy stage's action layer reads these stages' models: (its config key under `action`, the stage)
ACTION_INPUTS = (("prior", "prior"), ("latent", "distill"))


def git_commit(root: Path) -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True)
    except OSError:
        return None
    return out.stdout.strip() or None


class StageError(RuntimeError):
    """A stage cannot run (an input is missing) or one of its commands failed; the message says which."""


@dataclass
class Status:
    """Where a stage stands: ``missing``, ``stale``, ``unevaluated``, ``below`` (its target) or ``met``."""

    state: str
    detail: str = ""

    @property
    def needs_work(self) -> bool:
        return self.state != "met"


class Chain:
    """The stages of ``cfg`` over the repository at ``root`` (paths in the config are relative to it)."""

    def __init__(
        self,
        cfg: ChainCfg,
        root: Path,
        device: str = "cpu",
        out: Path | None = None,
        scale: float = 1.0,
        evaluate: bool = True,
    ) -> None:
        self.cfg, self.root, self.device, self.out = cfg, Path(root), device, out
        self.scale = scale  # a short window: every stage's training minutes times this
        self.evaluate_here = evaluate  # False: leave the evaluation to another machine (chain.py eval)
        self.python = sys.executable
        self._at_start: dict[str, dict[str, Any]] = {}  # each stage's state as this command found it

    def missing_files(self) -> list[str]:
        """Every stage's config and evaluation overlays that are not in the repository, named by stage: found
        before a device window is spent, not at an evaluation after it."""
        out = []
        for name, st in self.cfg.stages.items():
            paths = [f"rsl_configs/{st.config}", *st.eval.get("overlay", [])]
            out += [f"stages.{name}: no file {p}" for p in paths if not (self.root / p).is_file()]
        return out

    def minutes(self, st: StageCfg) -> float:
        return st.minutes * self.scale

    def reserve(self, st: StageCfg) -> float:
        """Minutes kept after training: export and packing (half a minute), and the evaluation when it runs here."""
        return st.reserve_minutes if self.evaluate_here else 0.5

    # --- where things are ---------------------------------------------------------------------------------
    def ckpt_dir(self, name: str) -> Path:
        return self.root / self.cfg.checkpoints / name

    def model(self, name: str) -> Path:
        return self.ckpt_dir(name) / "model.pt"

    def work(self, name: str) -> Path:
        return self.root / self.cfg.work / name

    def dataset(self) -> Path:
        return self.root / self.cfg.work / "dataset"

    def rel(self, path: Path) -> str:
        """``path`` relative to the repository when it lies inside it (how configs and records name files)."""
        p = Path(path).resolve()
        return str(p.relative_to(self.root.resolve())) if p.is_relative_to(self.root.resolve()) else str(p)

    def record(self, name: str) -> dict[str, Any] | None:
        path = self.ckpt_dir(name) / "stage.json"
        return json.loads(path.read_text()) if path.is_file() else None

    def state(self, name: str, model: Path | None = None) -> dict[str, Any]:
        """The stage's record and the identity of its model (``model``: another file in its place)."""
        model = model or self.model(name)
        return {"record": self.record(name), "model": file_id(model) if model.is_file() else None}

    def state_at_start(self, name: str) -> dict[str, Any]:
        """The stage's state as this command found it, before it trained or landed anything."""
        if name not in self._at_start:
            self._at_start[name] = self.state(name)
        return self._at_start[name]

    def sent(self) -> Path:
        """Where a device machine keeps a copy of every ``<stage>.tgz`` it sent back, with the stage's state (record
        and model) in the tree it was made from: the next command on the machine checks that it was landed."""
        return self.root / self.cfg.work / "sent"

    def inputs(self, name: str) -> dict[str, str | None]:
        """The identity of each needed stage's committed model (None: not there)."""
        return {n: file_id(self.model(n)) if self.model(n).is_file() else None for n in self.cfg.stages[name].needs}

    # --- judging --------------------------------------------------------------------------------------------
    def status(self, name: str) -> Status:
        rec = self.record(name)
        if rec is None or not self.model(name).is_file():
            return Status("missing")
        now = self.inputs(name)
        changed = [n for n, i in now.items() if i != rec.get("inputs", {}).get(n)]
        if changed:
            return Status("stale", f"made from another {', '.join(changed)}")
        ev = rec.get("eval")
        if not ev or ev.get("model") != file_id(self.model(name)):
            return Status("unevaluated", "no evaluation of this checkpoint")
        below = [t["target"] + f" (is {t['value']})" for t in ev["targets"] if not t["met"]]
        return Status("below", "; ".join(below)) if below else Status("met")

    def pool(self, only: list[str] | None = None) -> list[str] | None:
        """The stages ``next`` chooses among: ``only`` when given, else the plan's ``focus``; None: every stage."""
        return only or self.cfg.focus

    def next_stage(self, only: list[str] | None = None) -> str | None:
        """The first stage that is missing or stale (a complete chain first), else the first that is not
        evaluated or below its target; None when every stage meets its target. ``only``: among these (default:
        the plan's ``focus``, else every stage)."""
        pool = self.pool(only)
        states = {n: self.status(n) for n in self.cfg.stages if pool is None or n in pool}
        for wanted in (("missing", "stale"), ("unevaluated", "below")):
            for n, s in states.items():
                if s.state in wanted:
                    return n
        return None

    # --- running ----------------------------------------------------------------------------------------------
    def run(self, name: str, deadline: float, train: bool = True) -> dict[str, Any]:
        """Train stage ``name`` (resuming from its committed checkpoint when that is fresh) until its minutes are
        used or ``deadline`` (Unix time) minus its reserve, export, evaluate, write its record; returns it."""
        st = self.cfg.stages[name]
        inputs = self.inputs(name)
        absent = [n for n, i in inputs.items() if i is None]
        if absent:
            where = f"{self.cfg.checkpoints}/{absent[0]}/model.pt"
            raise StageError(f"stage {name} needs the committed checkpoint of {', '.join(absent)} ({where}): "
                             "run that stage first")  # fmt: skip
        self.state_at_start(name)  # before anything is written: what this stage's sent archive is made from
        status = self.status(name)
        resume = status.state in ("unevaluated", "below", "met")  # fresh: trained on (missing, stale: afresh)
        work, ck = self.work(name), self.ckpt_dir(name)
        shutil.rmtree(work, ignore_errors=True)  # a run folder belongs to one lineage: start it clean
        run_dir = work / "run"
        run_dir.mkdir(parents=True)
        ck.mkdir(parents=True, exist_ok=True)
        how = f"resuming from {self.rel(self.model(name))}" if resume else "training afresh"
        if not train:
            how = f"evaluating {self.rel(self.model(name))} on {self.device}"
        why = f" ({status.detail})" if status.detail else ""
        print(f"[chain] {name}: {status.state}{why}; {how}", flush=True)
        config = self.write_config(name, work / "config.yaml")
        if resume and (ck / "training.json").is_file():
            shutil.copy(ck / "training.json", run_dir / "training.json")  # the ledger goes on
        rec = self.record(name) if resume else None
        sessions = list(rec.get("sessions", [])) if rec else []
        log = work / "stage.log"
        t0 = t_train = time.time()
        watcher = _Watcher(self, name, run_dir, inputs, sessions, log, resume) if self.out is not None else None
        try:
            if train:
                if watcher is not None:
                    watcher.start()
                train_by = deadline - self.reserve(st) * 60
                if st.kind == "prior":
                    self.ensure_dataset(st, log)
                    t_train = time.time()
                    self.train_prior(st, config, run_dir, resume, train_by, log)
                    t_train = time.time() - t_train
                else:
                    self.train_policy(name, st, config, run_dir, resume, train_by, log)
        finally:
            if watcher is not None:
                watcher.stop()
        if train:
            self.export(name, run_dir)
            shutil.copy(config, ck / "config.yaml")
            sessions.append({"date": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "device": self.device_label(),
                             "commit": git_commit(self.root), "resumed": resume, "minutes": round(self.minutes(st), 2),
                             "wall_s": round(time.time() - t0, 1)})  # fmt: skip
            self.write_ledger(name, st, run_dir, t_train if st.kind == "prior" else 0.0, resume)
            _keep_log(log, ck / "train.log", append=resume)
        record = {"stage": name, "kind": st.kind, "inputs": inputs, "model": file_id(self.model(name)),
                  "sessions": sessions, "eval": None}  # fmt: skip
        (ck / "stage.json").write_text(json.dumps(record, indent=2) + "\n")
        if self.out is not None and train:
            self.pack(name)  # what was trained comes back even if its evaluation fails or outlasts the command
        if self.evaluate_here or not train:
            record["eval"] = self.evaluate(name, log)
            (ck / "stage.json").write_text(json.dumps(record, indent=2) + "\n")
            if self.out is not None:
                self.pack(name)  # again, with the evaluation
        return record

    def write_config(self, name: str, path: Path) -> Path:
        """The stage's config, self-contained: the named rsl_configs/ file with its bases resolved, the chain's
        overrides and the committed inputs it reads. Written beside the run and committed with the checkpoint."""
        st = self.cfg.stages[name]
        data = load_yaml(self.root / "rsl_configs" / st.config)
        fixed: dict[str, Any] = {}
        if st.kind in ("track", "distill", "policy") and "task" in data and "motion_library" in (data["task"] or {}):
            fixed["task"] = {"motion_library": self.cfg.library}
            if st.kind in ("track", "distill"):  # the teacher's subset is the student's, and so the prior's data
                fixed["task"]["categories"] = self.cfg.subset
        if st.kind == "distill":
            fixed["algorithm"] = {"teacher": self.rel(self.model("track"))}
            # the teacher's network is the one the committed tracker was trained with, not track.yaml's default
            # (distill.yaml's base): a tracker stage with other sizes needs no second override here
            made = self.ckpt_dir("track") / "config.yaml"
            if made.is_file() and "actor" in (teacher := load_yaml(made)):
                fixed["actor"] = teacher["actor"]
        if st.kind == "policy":
            act = {k: self.rel(self.model(n)) for k, n in ACTION_INPUTS if n in st.needs}
            if act:
                fixed["action"] = act
        if st.kind != "prior":
            fixed["num_envs"] = st.num_envs
        data = merge(merge(data, st.overrides), fixed)
        path.write_text(f"# stage '{name}' of rsl_configs/chain.yaml (base {st.config}); written by scripts/chain.py\n"
                        + yaml.safe_dump(data, sort_keys=False))  # fmt: skip
        return path

    def train_policy(self, name, st: StageCfg, config: Path, run_dir: Path, resume: bool, by: float, log: Path):
        task = TRAIN_TASK.get(st.kind, st.task)
        cmd = ["scripts/train.py", "--task", task, "--config", self.rel(config), "--device", self.device,
               "--max-iterations", str(st.iterations or 1_000_000), "--max-minutes", f"{self.minutes(st):.2f}",
               "--stop-by", f"{by:.0f}", "--run-dir", self.rel(run_dir)]  # fmt: skip
        if resume:
            cmd += ["--resume", self.rel(self.model(name))]
        self.call(cmd, log)

    def ensure_dataset(self, st: StageCfg, log: Path) -> None:
        """Collect the prior's dataset with the committed latent model, unless this machine already holds one
        collected by that very model with the stage's repeats (the dataset is not committed: it is remade in two
        minutes)."""
        data, latent = self.dataset(), self.model("distill")
        summary = data / "summary.json"
        if summary.is_file():
            held = json.loads(summary.read_text())
            if held.get("latent_id") == file_id(latent) and held.get("repeats", 1) == st.dataset_repeats:
                print(f"[chain] dataset {self.rel(data)} was collected by this latent model: kept", flush=True)
                return
        shutil.rmtree(data, ignore_errors=True)
        config = self.rel(self.ckpt_dir("distill") / "config.yaml")
        self.call(["scripts/collect_latent_dataset.py", "--latent", self.rel(latent), "--config", config,
                   "--library", self.cfg.library, "--out", self.rel(data), "--device", self.device,
                   "--repeats", str(st.dataset_repeats)], log)  # fmt: skip
        s = json.loads(summary.read_text())
        s["latent_id"] = file_id(latent)
        summary.write_text(json.dumps(s, indent=2) + "\n")

    def train_prior(self, st: StageCfg, config: Path, run_dir: Path, resume: bool, by: float, log: Path) -> None:
        cmd = ["scripts/train_prior.py", "--data", self.rel(self.dataset()), "--config", self.rel(config),
               "--device", self.device, "--max-minutes", f"{self.minutes(st):.2f}", "--stop-by", f"{by:.0f}",
               "--run-dir", self.rel(run_dir)]  # fmt: skip
        if st.iterations is not None:
            cmd += ["--steps", str(st.iterations)]
        if resume:
            cmd += ["--resume", self.rel(self.model("prior"))]
        self.call(cmd, log)

    def export(self, name: str, run_dir: Path) -> None:

        src = latest_checkpoint(run_dir)
        _export(src, self.model(name))
        print(f"[chain] {name}: {self.rel(self.model(name))} ({self.model(name).stat().st_size / 1e6:.1f} MB) "
              f"from {src.name}", flush=True)  # fmt: skip

    def write_ledger(self, name: str, st: StageCfg, run_dir: Path, wall_s: float, resume: bool) -> None:
        """training.json beside the checkpoint: train.py's ledger, or for the prior one made here (steps, training
        windows seen, wall-clock per session)."""
        ck = self.ckpt_dir(name)
        if st.kind != "prior":
            shutil.copy(run_dir / "training.json", ck / "training.json")
            return
        import torch

        from nap_newton.rl.ledger import device_label

        old = {"sessions": [], "steps": 0}
        if resume and (ck / "training.json").is_file():
            old = json.loads((ck / "training.json").read_text())
        made = torch.load(str(self.model(name)), map_location="cpu", weights_only=False)
        start = int(old["steps"])
        batch = int(made["train_cfg"]["batch_size"])
        steps = int(made["step"]) - start
        sessions = [*old["sessions"], {"device": device_label(self.device), "start_step": start, "steps": steps,
                                       "windows": steps * batch, "wall_s": round(wall_s, 1)}]  # fmt: skip
        data = {"sessions": sessions, "steps": int(made["step"]), "windows": sum(s["windows"] for s in sessions),
                "wall_s": round(sum(s["wall_s"] for s in sessions), 1),
                "devices": sorted({s["device"] for s in sessions})}  # fmt: skip
        (ck / "training.json").write_text(json.dumps(data, indent=2) + "\n")

    def evaluate(self, name: str, log: Path) -> dict[str, Any]:
        """Run the stage's evaluation of its committed model; returns the record of it against the targets."""
        st, ck = self.cfg.stages[name], self.ckpt_dir(name)
        out = self.root / st.eval_out
        model, config = self.rel(self.model(name)), self.rel(ck / "config.yaml")
        if st.kind == "track":
            cmd = ["scripts/eval_track.py", "--checkpoint", model, "--config", config]
        elif st.kind == "distill":
            cmd = ["scripts/eval_latent.py", model, "--config", config]
        elif st.kind == "prior":
            cmd = ["scripts/eval_prior.py", model, "--latent", self.rel(self.model("distill"))]
            if self.dataset().is_dir():
                cmd += ["--data", self.rel(self.dataset())]
        else:
            cmd = ["scripts/play.py", "--task", st.task, "--config", config, "--checkpoint", model]
        if st.kind in ("track", "distill") and self.cfg.subset is not None:
            cmd += ["--subset", *self.cfg.subset]  # the chain's subset, whatever config trained the checkpoint
        cmd += [*_flags(st.eval), "--device", self.device, "--out", self.rel(out)]
        t0 = time.time()
        self.call(cmd, log)
        result = json.loads(out.read_text())
        targets = []
        for t in st.targets:
            rec: dict[str, Any] = {"target": t.describe(), "value": _round(t.value(result)), "met": t.met(result)}
            if (sp := t.spread(result)) is not None:  # the same clips played again under perturbed actions
                rec["spread"] = {"runs": len(sp["runs"]), **{k: _round(sp[k]) for k in ("min", "median", "max")}}
            targets.append(rec)
            print(f"[chain] {name}: {rec['target']}: {rec['value']}{spread_text(rec)} -> "
                  f"{'met' if rec['met'] else 'not met'}", flush=True)  # fmt: skip
        return {"file": self.rel(out), "model": file_id(self.model(name)), "device": self.device_label(),
                "wall_s": round(time.time() - t0, 1), "targets": targets}  # fmt: skip

    def call(self, cmd: list[str], log: Path) -> None:
        """Run one of the repository's scripts; its full output goes to ``log``, the progress lines to stdout."""
        cmd = [self.python, *cmd]
        shown = " ".join(cmd[1:])
        print(f"[chain] $ {shown}", flush=True)
        with open(log, "a") as f:
            f.write(f"$ {shown}\n")
            proc = subprocess.Popen(cmd, cwd=self.root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                    bufsize=1)  # fmt: skip
            assert proc.stdout is not None
            for line in proc.stdout:
                f.write(line)
                if _LOG_KEEP.search(line) and not _LOG_QUIET.search(line):
                    print(line, end="", flush=True)
            rc = proc.wait()
        if rc != 0:
            raise StageError(f"{shown} exited with {rc} (its output: {self.rel(log)})")

    def device_label(self) -> str:
        from nap_newton.rl.ledger import device_label

        return device_label(self.device)

    # --- what comes back from a device ------------------------------------------------------------------------
    def pack(self, name: str, model: Path | None = None, partial: bool = False) -> Path:
        """``<out>/<name>.tgz``: the stage's committed files (and its evaluation) at their repository paths, so that
        ``scripts/chain.py land`` puts them in place. ``model``: a newer checkpoint than the committed one (the
        safety export of a command still training)."""
        assert self.out is not None
        ck = self.ckpt_dir(name)
        files = {self.rel(p): p for p in sorted(ck.iterdir()) if p.is_file()}
        if model is not None:
            files[self.rel(self.model(name))] = model
        ev = self.root / self.cfg.stages[name].eval_out
        if not partial and ev.is_file():
            files[self.rel(ev)] = ev
        self.out.mkdir(parents=True, exist_ok=True)

        def write(tmp: Path) -> None:
            with tarfile.open(tmp, "w:gz") as tar:
                for arc, path in files.items():
                    tar.add(path, arcname=arc)

        packed = atomic_write(self.out / f"{name}.tgz", write)
        sent = self.sent()
        sent.mkdir(parents=True, exist_ok=True)
        shutil.copy(packed, sent / packed.name)
        states = {"base": self.state_at_start(name), "sent": self.state(name, model)}
        (sent / f"{name}.json").write_text(json.dumps(states) + "\n")
        return packed

    def reland(self) -> list[str]:
        """Land here what an earlier command on this machine sent back and the tree it was given still lacks.

        Each device call brings a fresh copy of the tree, so a stage trained by the call before, not landed and
        committed in between, would otherwise be trained again from the older checkpoint (the 2026-12-21 window
        lost 3 minutes so). A sent stage is landed again when the tree still holds the checkpoint it was made from;
        its archive goes into this command's output too, so landing this command's folder brings it. A tree that
        holds the sent checkpoint has landed it; one that holds a third was changed on purpose and is kept.
        Returns one line per sent stage."""
        lines: list[str] = []
        if not self.sent().is_dir():
            return lines
        checkpoints = self.rel(self.root / self.cfg.checkpoints)
        for tgz in sorted(self.sent().glob("*.tgz")):
            name = tgz.name.removesuffix(".tgz")
            meta = self.sent() / f"{name}.json"
            states = json.loads(meta.read_text()) if meta.is_file() else None
            tree = self.state_at_start(name)
            if states is None or tree == states["sent"] or tree != states["base"]:
                if states is not None and tree != states["sent"]:
                    lines.append(
                        f"[chain] {name}: the tree's checkpoint is neither what this machine sent back "
                        f"before nor what that was made from; kept the tree's, dropped {self.rel(tgz)}"
                    )
                tgz.unlink()
                meta.unlink(missing_ok=True)
                continue
            _land_tgz(tgz, self.root, checkpoints)
            if self.out is not None:
                self.out.mkdir(parents=True, exist_ok=True)
                shutil.copy(tgz, self.out / tgz.name)
            lines.append(
                f"[chain] {name}: what the last command on this machine sent back "
                f"({self.describe(states['sent']['record'] or {})}) was not landed in this tree; landed it "
                "here, and it comes back in this command's output again: land this command's folder"
            )
        return lines

    @staticmethod
    def describe(rec: dict[str, Any]) -> str:
        """``2 sessions, the last 2026-12-21 20:58, partial`` for a stage record."""
        sessions = rec.get("sessions") or []
        last = f", the last {sessions[-1].get('date')}" if sessions else ""
        partial = ", partial" if rec.get("partial") else ""
        return f"{len(sessions)} session{'s' * (len(sessions) != 1)}{last}{partial}"


class _Watcher:
    """Every ``export_every_s`` seconds, the newest checkpoint of a stage still training is exported (compact) and
    packed into the output folder with a record that says so, so that a command stopped at its time limit still
    brings back what it trained, and its train.log with what this command logged so far (on 12-21 a killed
    command's 30 iterations came back without theirs)."""

    def __init__(self, chain: Chain, name: str, run_dir: Path, inputs: dict, sessions: list, log: Path,
                 resume: bool) -> None:  # fmt: skip
        self.chain, self.name, self.run_dir, self.inputs, self.sessions = chain, name, run_dir, inputs, sessions
        self.log, self.resume = log, resume
        self.train_log = chain.ckpt_dir(name) / "train.log"  # the committed one, which a partial record replaces
        self.log_at_start = self.train_log.read_text() if self.train_log.is_file() else None
        self.done = threading.Event()
        self.thread = threading.Thread(target=self.loop, daemon=True)

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        """Stop exporting, and put the committed train.log back as it was (the stage appends its log itself)."""
        self.done.set()
        if self.thread.is_alive():
            self.thread.join(timeout=60)
        if self.log_at_start is not None:
            self.train_log.write_text(self.log_at_start)
        else:
            self.train_log.unlink(missing_ok=True)

    def loop(self) -> None:
        last = None
        while not self.done.wait(self.chain.cfg.export_every_s):
            try:
                src = latest_checkpoint(self.run_dir)
                if src == last:
                    continue
                tmp = self.run_dir.parent / "safety" / "model.pt"
                _export(src, tmp)
                self.write_partial_record(tmp)
                self.chain.pack(self.name, model=tmp, partial=True)
                last = src
            except FileNotFoundError:  # no checkpoint yet
                continue
            except Exception as e:  # a checkpoint being written: try again next time
                print(f"[chain] (safety export skipped: {str(e).splitlines()[0] if str(e) else type(e).__name__})",
                      flush=True)  # fmt: skip

    def write_partial_record(self, model: Path) -> None:
        ck = self.chain.ckpt_dir(self.name)
        rec = {"stage": self.name, "kind": self.chain.cfg.stages[self.name].kind, "inputs": self.inputs,
               "model": file_id(model), "sessions": self.sessions, "eval": None,
               "partial": "exported while training; the command ended before its evaluation"}  # fmt: skip
        (ck / "stage.json").write_text(json.dumps(rec, indent=2) + "\n")
        ledger = self.run_dir / "training.json"
        if ledger.is_file():
            shutil.copy(ledger, ck / "training.json")
        so_far = _kept(self.log.read_text()) if self.log.is_file() else ""
        before = (self.log_at_start or "") if self.resume else ""
        self.train_log.write_text(before + so_far)


def _export(src: Path, dst: Path) -> None:
    from nap_newton.prior.load import export_compact_prior, is_prior_checkpoint
    from nap_newton.rl import checkpoints as C

    if is_prior_checkpoint(src):
        export_compact_prior(src, dst)
    else:
        C.export_compact(src, dst)


def _kept(text: str) -> str:
    """The lines of a stage's full log that its committed train.log keeps (``_LOG_KEEP``, and the commands)."""
    return "".join(ln for ln in text.splitlines(keepends=True) if _LOG_KEEP.search(ln) or ln.startswith("$"))


def _keep_log(full: Path, dst: Path, append: bool) -> None:
    with open(dst, "a" if append else "w") as f:
        f.write(_kept(full.read_text()))


def _flags(options: dict[str, Any]) -> list[str]:
    """``{"episodes": 1000, "overlay": ["a.yaml"], "skip_teacher": true}`` -> ``--episodes 1000 --overlay a.yaml
    --skip-teacher``."""
    out: list[str] = []
    for key, value in options.items():
        flag = "--" + key.replace("_", "-")
        if value is True:
            out.append(flag)
        elif value is False or value is None:
            continue
        elif isinstance(value, list):
            for v in value:
                out += [flag, str(v)]
        else:
            out += [flag, str(value)]
    return out


def spread_text(target: dict[str, Any]) -> str:
    """ " (0.81-0.83 over 3 runs)" for a target record with a spread, else ""."""
    sp = target.get("spread")
    return f" ({sp['min']:g}-{sp['max']:g} over {sp['runs']} runs)" if sp else ""


def _round(v: float | None) -> float | None:
    return None if v is None else round(v, 4)


def land(folder: Path, root: Path, checkpoints: str = "checkpoints") -> list[str]:
    """Unpack every ``<stage>.tgz`` a device command brought back into the repository at ``root``; only paths
    under ``checkpoints/`` and ``docs/results/`` are accepted. Returns the files written."""
    written: list[str] = []
    for tgz in sorted(Path(folder).glob("*.tgz")):
        if tgz.name != "wcache.tgz":
            written += _land_tgz(tgz, root, checkpoints)
    return written


def _land_tgz(tgz: Path, root: Path, checkpoints: str) -> list[str]:
    """One archive of ``land``: only members under ``checkpoints/`` and ``docs/results/``."""
    written: list[str] = []
    with tarfile.open(tgz) as tar:
        for m in tar.getmembers():
            p = Path(m.name)
            if not m.isfile() or p.is_absolute() or ".." in p.parts or p.parts[0] not in (checkpoints, "docs"):
                raise ValueError(f"{tgz}: refusing member '{m.name}' (outside {checkpoints}/ and docs/results/)")
            if p.parts[0] == "docs" and p.parts[:2] != ("docs", "results"):
                raise ValueError(f"{tgz}: refusing member '{m.name}' (outside docs/results/)")
            dst = Path(root) / p
            dst.parent.mkdir(parents=True, exist_ok=True)
            src = tar.extractfile(m)
            assert src is not None
            dst.write_bytes(src.read())
            written.append(str(p))
    return written
