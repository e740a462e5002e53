"""Export a trained NaP policy with its prior and decoder as two ONNX graphs and a JSON layout (docs/deploy.md),
then check that onnxruntime reproduces the eager outputs on random inputs (the largest difference is printed and
recorded in the JSON).

  python scripts/export_controller.py --task goal --config checkpoints/goal/config.yaml \\
      --checkpoint checkpoints/goal/model.pt --out exported/goal
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from nap_newton.cli.args import positive_int
from nap_newton.cli.errors import command, error_exit
from nap_newton.config import to_dict
from nap_newton.paths import latest_checkpoint

PROPRIO_LAYOUT = "proprioception (358, docs/state_layouts.md)"
HEIGHT_MAP_LAYOUT = ("the height map (1024): terrain height minus root height at 32 x 32 points 0.125 m apart in a "
                     "4 x 4 m window around the head, turned with the heading; row-major over (forward, left) "
                     "offsets, forward slowest, both from negative to positive")  # fmt: skip


def obs_layout(task: str, widths: dict[str, int]) -> str:
    """The policy's input in words: its observation groups (name -> width, in the order the exported graph
    concatenates them). The task inputs are in the task's own words (``ControlTask.obs_words``); a group whose
    width is not the one described is an error, not a wrong document. A task of one's own without words is
    described by its width alone."""
    from nap_newton.envs.registry import get_task
    from nap_newton.humanoid.features import PROPRIO_DIM

    task_cls = get_task(task).task_cls
    n = widths["task"] if "task" in widths else widths.get("policy", PROPRIO_DIM) - PROPRIO_DIM
    text, n = getattr(task_cls, "obs_words", None) or (f"the task's inputs ({n}, {task_cls.__name__}.task_obs)", n)
    parts = {"policy": (f"{PROPRIO_LAYOUT}, then {text}", PROPRIO_DIM + n), "proprio": (PROPRIO_LAYOUT, PROPRIO_DIM),
             "task": (text, n), "height_map": (HEIGHT_MAP_LAYOUT, 1024)}  # fmt: skip
    unknown = [g for g in widths if g not in parts]
    if unknown:
        raise ValueError(f"the policy reads observation groups {unknown} that the exporter cannot describe")
    wrong = {g: w for g, w in widths.items() if w != parts[g][1]}
    if wrong:
        raise RuntimeError(f"{task}: observation group widths {wrong} differ from the layout described "
                           f"({ {g: parts[g][1] for g in wrong} })")  # fmt: skip
    return ", then ".join(parts[g][0] for g in widths)


def env_layout(env_cfg) -> dict:
    """The training environment as controller.json keeps it (the player rebuilds it: terrain, solver settings,
    episode rules), without the world count and device, which are the player's."""
    data = to_dict(env_cfg)
    data["scene"] = {k: v for k, v in data["scene"].items() if k not in ("num_envs", "device")}
    return data


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True, help="a NaP task (goal, reach, velocity, sit, or one of your own)")
    p.add_argument("--checkpoint", required=True, help="the NaP policy (model_N.pt or a run folder)")
    p.add_argument("--config", default=None, help="its training YAML (default: the task's)")
    p.add_argument("--out", required=True, help="folder for chunk.onnx, decoder.onnx and controller.json")
    p.add_argument("--check-batch", type=positive_int, default=3, help="random inputs compared with onnxruntime")
    return p.parse_args(argv)


@command
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from nap_newton.compose import load_policy, load_train_cfg
    from nap_newton.config import ConfigError
    from nap_newton.deploy.export import ChunkDecision, DecoderStep, export_controller
    from nap_newton.paths import file_id
    from nap_newton.rl import ledger as L

    cfg, task_cfg = load_train_cfg(args.task, args.config)
    if cfg.action.get("name") != "nap":
        raise ConfigError(f"action.name is {cfg.action.get('name')!r}: only NaP controllers are exported")
    ckpt = latest_checkpoint(args.checkpoint)
    cfg.num_envs = 1
    loaded = load_policy(args.task, cfg, task_cfg, "cpu", ckpt)
    vec = loaded.vec
    try:
        policy = loaded.runner.alg.get_policy().as_onnx()
    except NotImplementedError as e:  # a network rsl-rl cannot export
        return error_exit(e)
    layer = vec.unwrapped.layer
    lc = layer.cfg
    chunk = ChunkDecision(policy, layer.prior, layer.stats, lc.chunk, lc.history, lc.ddim_steps, lc.schedule,
                          lc.noise == "latent_only")  # fmt: skip
    decoder = DecoderStep(layer.decoder)
    groups = list(cfg.runner.obs_groups["actor"])
    observations = vec.unwrapped.observations()
    widths = {g: int(observations[g].shape[-1]) for g in groups}
    obs_dim = sum(widths.values())
    meta = {"task": args.task, "obs_dim": obs_dim, "obs_layout": obs_layout(args.task, widths), "obs_groups": groups,
            "env": env_layout(cfg.env), "task_cfg": to_dict(task_cfg),
            "policy": {"file": str(ckpt), "id": file_id(ckpt)},
            "prior": {"file": str(layer.prior_file), "id": file_id(layer.prior_file)},
            "latent": {"file": str(layer.latent_file), "id": file_id(layer.latent_file)},
            "training": L.load_ledger(ckpt.parent)}  # fmt: skip
    out = Path(args.out)
    paths = export_controller(chunk, decoder, out, meta)
    worst = check(chunk, decoder, paths, obs_dim, lc.history, args.check_batch)
    layout = json.loads(paths.layout.read_text())
    layout["onnxruntime_max_abs_difference"] = worst
    paths.layout.write_text(json.dumps(layout, indent=2) + "\n")
    mb = sum(p.stat().st_size for p in (paths.chunk, paths.decoder)) / 1e6
    print(f"wrote {paths.chunk}, {paths.decoder} ({mb:.1f} MB) and {paths.layout}")
    print(f"onnxruntime against eager: largest difference {worst['latents']:.2e} in the latents, "
          f"{worst['pd_targets']:.2e} rad in the targets")  # fmt: skip
    return 0


def check(chunk, decoder, paths, obs_dim: int, history: int, batch: int) -> dict[str, float]:
    """onnxruntime (CPU) against the eager modules on the same random inputs: the largest absolute difference."""
    import numpy as np
    import torch

    from nap_newton.deploy.player import session
    from nap_newton.humanoid.features import PROPRIO_DIM
    from nap_newton.prior.tokens import FRAME_DIM

    g = torch.Generator().manual_seed(0)
    obs = torch.randn(batch, obs_dim, generator=g)
    frames = torch.randn(batch, history, FRAME_DIM, generator=g)
    frames[..., 35:39] = torch.nn.functional.normalize(frames[..., 35:39], dim=-1)  # unit root quaternions
    real = torch.arange(batch) % (history + 1)  # 0 .. h real frames
    with torch.no_grad():
        want = chunk(obs, frames, real).numpy()
        proprio, z = torch.randn(batch, PROPRIO_DIM, generator=g), torch.randn(batch, 32, generator=g)
        want_pd = decoder(proprio, z).numpy()
    s1 = session(paths.chunk)
    got = s1.run(None, {"obs": obs.numpy(), "history": frames.numpy(), "real_frames": real.numpy()})[0]
    s2 = session(paths.decoder)
    got_pd = s2.run(None, {"proprio": proprio.numpy(), "z": z.numpy()})[0]
    return {"latents": float(np.abs(got - want).max()), "pd_targets": float(np.abs(got_pd - want_pd).max())}


if __name__ == "__main__":
    sys.exit(main())
