"""Headless rendering of trajectories with MuJoCo's own renderer (OSMesa on a CPU, EGL on a GPU machine).

The character is drawn from the spec's real capsules and boxes, as 24 mocap bodies placed at the recorded
body transforms, on a checkered ground plane, with task markers as spheres; the camera follows the pelvis.
Several trajectories render as side-by-side panels (e.g. reference | simulated).

Why MuJoCo: it is already a dependency (SolverMuJoCo), its renderer is maintained, runs offscreen with
OSMesa (apt package libosmesa6) or EGL, and needs no display.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from nap_newton.humanoid import spec
from nap_newton.render.trajectory import Trajectory

INSTALL_HINT = (
    "headless rendering needs an offscreen OpenGL library: on Debian/Ubuntu `apt-get install libosmesa6` "
    "(then MUJOCO_GL=osmesa, the default here), or on a machine with a GPU driver set MUJOCO_GL=egl"
)
COLORS = [(0.85, 0.45, 0.2, 1.0), (0.25, 0.5, 0.85, 1.0), (0.3, 0.7, 0.35, 1.0)]


class RenderBackendError(RuntimeError):
    """No offscreen OpenGL available; the message says what to install."""


def default_backend() -> str:
    """MUJOCO_GL if set, else GLFW with a display and OSMesa without one."""
    return os.environ.get("MUJOCO_GL", "").lower() or ("glfw" if os.environ.get("DISPLAY") else "osmesa")


def configure_backend(find_library=ctypes.util.find_library) -> str:
    """Set MuJoCo's GL backend (``default_backend``) and check that its library exists.

    MuJoCo reads MUJOCO_GL once, when ``mujoco`` is first imported (building a Scene imports it), so this
    runs when ``nap_newton.render`` is imported; import it before anything simulates. Raises
    ``RenderBackendError`` with install instructions when the library is missing."""
    backend = default_backend()
    lib = {"osmesa": "OSMesa", "egl": "EGL"}.get(backend)
    if lib and find_library(lib) is None:  # the root cause first: without it nothing below can work
        raise RenderBackendError(f"lib{lib} not found: {INSTALL_HINT}")
    if "mujoco" in sys.modules:
        from mujoco.rendering.classic import gl_context

        chosen = gl_context._MUJOCO_GL or "glfw"
        if chosen != backend:
            raise RenderBackendError(
                f"mujoco was imported with MUJOCO_GL={chosen!r} before the renderer could choose {backend!r}: "
                "import nap_newton.render (or set MUJOCO_GL) before building a scene"
            )
    os.environ["MUJOCO_GL"] = backend
    if lib:
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def _rgba(c: Sequence[float]) -> str:
    return " ".join(f"{v:.3f}" for v in c)


def humanoid_mjcf(num_markers: int, color: Sequence[float], terrain=None, boxes: np.ndarray | None = None) -> str:
    """MJCF of the humanoid's geoms on 24 mocap bodies, a grid floor (or the terrain's heightfield), lights,
    marker spheres and the task's static boxes (``boxes``: (n, 6) centre, half extents)."""
    bodies = []
    for b in spec.BODIES:
        g = b.geom
        if isinstance(g, spec.Box):
            geom = (
                f'<geom type="box" pos="{_rgba(g.center)}" size="{_rgba(g.half)}" rgba="{_rgba(color)}" '
                f'material="skin"/>'
            )
        else:
            geom = (
                f'<geom type="capsule" fromto="{_rgba(g.p0)} {_rgba(g.p1)}" size="{g.radius:.4f}" '
                f'rgba="{_rgba(color)}" material="skin"/>'
            )
        bodies.append(f'<body name="{b.name}" mocap="true">{geom}</body>')
    markers = [
        f'<body name="marker{i}" mocap="true" pos="0 0 -10"><geom type="sphere" size="0.08" rgba="1 0 0 0.9" '
        f'contype="0" conaffinity="0"/></body>'
        for i in range(num_markers)
    ]
    floor = '<geom name="floor" type="plane" size="0 0 0.05" material="floor"/>'
    scenery = "".join(
        f'<geom type="box" pos="{_rgba(b[:3])}" size="{_rgba(b[3:])}" rgba="0.55 0.42 0.32 1" contype="0" '
        'conaffinity="0"/>'
        for b in (boxes if boxes is not None else [])
    )
    hfield = ""
    if terrain is not None:
        z = terrain.heights
        ny, nx = z.shape
        sx, sy = terrain.size
        lo, span = float(z.min()), max(float(z.max() - z.min()), 1e-3)
        hfield = f'<hfield name="terrain" nrow="{ny}" ncol="{nx}" size="{sx / 2} {sy / 2} {span} 0.1"/>'
        floor = (
            f'<geom name="floor" type="hfield" hfield="terrain" pos="{sx / 2} {sy / 2} {lo}" '
            'material="floor" rgba="0.75 0.77 0.8 1"/>'
        )
    return f"""<mujoco model="render">
  <visual><headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/><quality shadowsize="2048"/>
    <global offwidth="1920" offheight="1080"/></visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.62 0.74 0.86" rgb2="0.95 0.96 0.98" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.68 0.71 0.74" width="512"
      height="512" mark="edge" markrgb="0.5 0.52 0.55"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.05"/>
    <material name="skin" specular="0.3" shininess="0.4"/>
    {hfield}
  </asset>
  <worldbody>
    <light directional="true" pos="0 0 5" dir="-0.3 0.2 -1" diffuse="0.6 0.6 0.6" castshadow="true"/>
    {floor}
    {scenery}
    {"".join(bodies)}
    {"".join(markers)}
  </worldbody>
</mujoco>"""


class TrajectoryRenderer:
    """Renders one or more trajectories frame by frame (panels side by side)."""

    def __init__(
        self,
        trajectories: Sequence[Trajectory],
        width: int = 320,
        height: int = 240,
        distance: float = 3.2,
        azimuth: float = 135.0,
        elevation: float = -15.0,
        terrain=None,
    ) -> None:
        """``terrain``: a ``TerrainData`` to draw instead of the flat grid (the one the run used)."""
        configure_backend()
        import mujoco

        if not trajectories:
            raise ValueError("nothing to render")
        self.trajs = list(trajectories)
        self.mujoco = mujoco
        n_markers = max(len(t.markers) for t in self.trajs)
        self.models = [
            mujoco.MjModel.from_xml_string(humanoid_mjcf(n_markers, COLORS[i % len(COLORS)], terrain, t.boxes))
            for i, t in enumerate(self.trajs)
        ]
        if terrain is not None:
            z = terrain.heights
            norm = (z - z.min()) / max(float(z.max() - z.min()), 1e-3)
            for m in self.models:
                m.hfield_data[:] = norm.ravel()  # row j is y = j * spacing, as in the simulator
        self.datas = [mujoco.MjData(m) for m in self.models]
        try:
            self.renderers = [mujoco.Renderer(m, height, width) for m in self.models]
        except Exception as e:  # GL context creation failed: missing or broken library
            raise RenderBackendError(f"could not create an offscreen GL context ({e}): {INSTALL_HINT}") from e
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = distance, azimuth, elevation
        self._look = [None] * len(self.trajs)
        self.num_frames = max(t.num_frames for t in self.trajs)
        for model, traj in zip(self.models, self.trajs, strict=True):
            for i, m in enumerate(traj.markers):
                model.geom_rgba[model.body(f"marker{i}").geomadr[0]] = m.rgba
                model.geom_size[model.body(f"marker{i}").geomadr[0], 0] = m.radius

    def frame(self, t: int) -> np.ndarray:
        """(H, W * panels, 3) uint8 image of frame ``t`` (a shorter trajectory holds its last frame)."""
        panels = []
        for k, (model, data, traj, r) in enumerate(
            zip(self.models, self.datas, self.trajs, self.renderers, strict=True)
        ):
            i = min(t, traj.num_frames - 1)
            data.mocap_pos[: spec.NUM_BODIES] = traj.body_pos[i]
            data.mocap_quat[: spec.NUM_BODIES] = traj.body_rot[i][:, [3, 0, 1, 2]]  # MuJoCo: wxyz
            for j, m in enumerate(traj.markers):
                data.mocap_pos[spec.NUM_BODIES + j] = m.positions[i]
            self.mujoco.mj_forward(model, data)
            pelvis = traj.body_pos[i, 0].astype(np.float64)
            look = np.array([pelvis[0], pelvis[1], pelvis[2] - 0.1])
            self._look[k] = look if self._look[k] is None else 0.85 * self._look[k] + 0.15 * look
            self.camera.lookat[:] = self._look[k]
            r.update_scene(data, camera=self.camera)
            panels.append(r.render())
        return np.concatenate(panels, axis=1)

    def frames(self) -> Iterator[np.ndarray]:
        for t in range(self.num_frames):
            yield self.frame(t)

    def close(self) -> None:
        for r in self.renderers:
            r.close()


def label(img: np.ndarray, texts: Sequence[str]) -> np.ndarray:
    """Write a caption at the top-left of each panel."""
    from PIL import Image, ImageDraw

    if not any(texts):
        return img
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    w = img.shape[1] // len(texts)
    for k, t in enumerate(texts):
        if t:
            draw.text((k * w + 6, 4), t, fill=(20, 20, 20))
    return np.asarray(im)


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: float = 30.0) -> Path:
    """MP4 (H.264 through imageio-ffmpeg) or GIF (Pillow) by the file suffix."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        from PIL import Image

        # one palette of 64 colours from a few frames, no dithering: the renders are flat-shaded, and dithered
        # per-frame palettes made a 3-second side-by-side GIF 2.2 MB instead of 1.6 (docs/media stays under 2 MB)
        picks = [frames[i] for i in np.linspace(0, len(frames) - 1, min(4, len(frames))).round().astype(int)]
        palette = Image.fromarray(np.concatenate(picks, axis=0)).quantize(colors=64, method=Image.Quantize.MEDIANCUT)
        ims = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
        ims[0].save(path, save_all=True, append_images=ims[1:], duration=round(1000 / fps), loop=0)
    elif path.suffix.lower() == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as e:
            raise RuntimeError("MP4 output needs imageio and imageio-ffmpeg: pip install 'nap-newton[render]'") from e
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
            for f in frames:
                w.append_data(f)
    else:
        raise ValueError(f"{path}: output must end in .mp4 or .gif")
    return path
