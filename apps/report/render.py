"""Figure 4: the robot's final pose against the goal, one panel per backend, drawn by MuJoCo where it can.

MuJoCo's renderer needs an OpenGL backend chosen before ``mujoco`` is imported (``MUJOCO_GL``), and a missing
one can crash the process, so the drawing runs in a child process (``python -m
neuroflyer.apps.report.render SPEC OUT``) tried with EGL (GPU machines) and then OSMesa (Debian's
``libosmesa6``). Where neither works, a matplotlib 3-D drawing of the same scene is made instead. The
function returns which was used; the report says so.

The scene: the robot as an opaque cube with its body axes (red x, green y, blue z) at its final pose; the goal
as a translucent cube with longer, thinner axes. Where they overlap the goal is reached (the paper's Fig. 4).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from neuroflyer.atomic import atomic_path

PANEL_PX = (480, 400)
"""Width and height of one panel of the MuJoCo rendering, pixels."""
PANEL_IN = (5.0, 4.4)
"""Size of one panel of Figure 4 in inches (100 dpi)."""
GL_BACKENDS = ("egl", "osmesa")
RENDER_TIMEOUT_S = 120


def panels_from_records(records: list[dict], device: str = "cpu", task: str = "undock") -> list[dict]:
    """One panel per backend: the lowest seed's complete episode of ``task``."""
    from neuroflyer.apps.report.tables import platform

    chosen: dict[tuple, dict] = {}
    for r in records:
        if r["complete"] and r["task"] == task and r["final"]["qpos"] is not None:
            key = (r["backend"], r.get("label", ""))
            if key not in chosen or r["seed"] < chosen[key]["seed"]:
                chosen[key] = r
    return [
        {
            "title": f"{platform(b, device)}{' [' + label + ']' if label else ''}, {task} seed {r['seed']}\n"
            f"final {100 * r['summary']['final_position_m']:.2f} cm, {r['summary']['final_orientation_deg']:.2f} deg",
            "qpos": list(r["final"]["qpos"]),
            "goal_pos": list(r["final"]["goal_pos"]),
            "goal_quat": list(r["final"]["goal_quat"]),
        }
        for (b, label), r in chosen.items()
    ]


def final_pose_figure(panels: list[dict], path: Path, backends=GL_BACKENDS) -> str | None:
    """Draw Figure 4 to ``path``; returns ``mujoco:<gl>`` or ``matplotlib-3d`` (None when there is nothing to draw)."""
    if not panels:
        return None
    with atomic_path(
        path
    ) as drawn:  # the renderer writes the temporary; ``path`` only ever holds a whole figure
        return _draw(panels, drawn, backends)


def _draw(panels: list[dict], path: Path, backends) -> str:
    spec = path.with_suffix(".json")
    spec.write_text(json.dumps(panels))
    try:
        for gl in backends:
            env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl}
            try:
                done = subprocess.run(
                    [sys.executable, "-m", "neuroflyer.apps.report.render", str(spec), str(path)],
                    env=env,
                    capture_output=True,
                    timeout=RENDER_TIMEOUT_S,
                    check=False,
                )
            except subprocess.TimeoutExpired:
                continue
            if done.returncode == 0 and path.exists():
                return f"mujoco:{gl}"
    finally:
        spec.unlink(missing_ok=True)
    matplotlib_figure(panels, path)
    return "matplotlib-3d"


def scene_xml(panel: dict) -> str:
    """MJCF of one panel: the robot and the goal as fixed bodies, a light, and a large off-screen buffer."""
    from neuroflyer.envs.robot import HALF_SIZE_M

    h = HALF_SIZE_M
    g_h = 1.01 * h  # a hair larger, so that coinciding faces do not flicker between the two cubes

    def axes(prefix: str, length: float, radius: float, alpha: float) -> str:
        colors = ("1 0.1 0.1", "0.1 0.8 0.1", "0.1 0.3 1")
        tips = (f"{length} 0 0", f"0 {length} 0", f"0 0 {length}")
        return "\n".join(
            f'<geom name="{prefix}{i}" type="capsule" fromto="0 0 0 {tip}" size="{radius}" '
            f'rgba="{c} {alpha}" contype="0" conaffinity="0"/>'
            for i, (c, tip) in enumerate(zip(colors, tips, strict=True))
        )

    q, g, gq = panel["qpos"], panel["goal_pos"], panel["goal_quat"]
    return f"""<mujoco>
  <visual><global offwidth="1280" offheight="1024"/><headlight ambient="0.45 0.45 0.45"/></visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.95 0.95 0.97" rgb2="0.62 0.68 0.78" width="256" height="256"/>
  </asset>
  <worldbody>
    <light pos="0.5 -1 2" dir="0 0.4 -1" diffuse="0.7 0.7 0.7"/>
    <body name="robot" pos="{q[0]} {q[1]} {q[2]}" quat="{q[3]} {q[4]} {q[5]} {q[6]}">
      <geom type="box" size="{h} {h} {h}" rgba="0.85 0.85 0.8 1" contype="0" conaffinity="0"/>
      {axes("r", 0.3, 0.012, 1)}
    </body>
    <body name="goal" pos="{g[0]} {g[1]} {g[2]}" quat="{gq[0]} {gq[1]} {gq[2]} {gq[3]}">
      <geom type="box" size="{g_h} {g_h} {g_h}" rgba="0.3 0.6 1 0.25" contype="0" conaffinity="0"/>
      {axes("g", 0.42, 0.006, 0.6)}
    </body>
    <site name="start" pos="0 0 0" size="0.015" rgba="0.2 0.2 0.2 1"/>
  </worldbody>
</mujoco>"""


def render_panel(panel: dict) -> np.ndarray:
    """One panel as an RGB image through MuJoCo's renderer (``MUJOCO_GL`` must name a working backend)."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(scene_xml(panel))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    width, height = PANEL_PX
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = (np.asarray(panel["qpos"][:3]) + np.asarray(panel["goal_pos"])) / 2
        cam.distance, cam.azimuth, cam.elevation = 1.8, 135.0, -25.0
        renderer.update_scene(data, camera=cam)
        return renderer.render()


def _save_grid(images_or_draw, panels: list[dict], path: Path, projection: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    fig = plt.figure(figsize=(PANEL_IN[0] * n, PANEL_IN[1]), dpi=100)
    for i, panel in enumerate(panels):
        ax = fig.add_subplot(1, n, i + 1, projection=projection)
        images_or_draw(ax, i)
        ax.set_title(panel["title"], fontsize=9)
    fig.suptitle("Final pose (opaque, thick axes) against the goal (translucent, thin axes)", fontsize=10)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.82, bottom=0.03, wspace=0.08)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def matplotlib_figure(panels: list[dict], path: Path) -> None:
    """The fallback: the same scene as wire-frame cubes and axis arrows in a matplotlib 3-D plot."""
    import mujoco

    from neuroflyer.envs.robot import HALF_SIZE_M

    def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        return mat.reshape(3, 3)

    corners = HALF_SIZE_M * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]

    def draw(ax, i):
        p = panels[i]
        for pos, quat, style, length in (
            (p["qpos"][:3], p["qpos"][3:7], "-", 0.3),
            (p["goal_pos"], p["goal_quat"], "--", 0.42),
        ):
            rot = np.asarray(quat_to_matrix(np.asarray(quat, dtype=np.float64)))
            pts = np.asarray(pos) + corners @ rot.T
            for a, b in edges:
                ax.plot(*zip(pts[a], pts[b], strict=True), style, color="0.4", lw=1)
            for axis, color in zip(rot.T, ("r", "g", "b"), strict=True):
                ax.quiver(*pos, *(length * axis), color=color, ls=style, lw=2 if style == "-" else 1)
        centre = (np.asarray(p["qpos"][:3]) + np.asarray(p["goal_pos"])) / 2
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
            setter(c - 0.45, c + 0.45)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")

    _save_grid(draw, panels, path, projection="3d")


def _main(spec: str, out: str) -> int:
    panels = json.loads(Path(spec).read_text())
    images = [render_panel(p) for p in panels]

    def show(ax, i):
        ax.imshow(images[i])
        ax.set_axis_off()

    _save_grid(show, panels, Path(out))
    return 0


if __name__ == "__main__":
    sys.exit(_main(*sys.argv[1:3]))
