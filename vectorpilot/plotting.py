"""Figures in the paper's style (Fig. 4 and 5): 3D trajectory, position, Euler and tilt angles.

matplotlib with the Agg backend: files only, no screen needed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vectorpilot.rotations import matrix_to_euler, quat_to_matrix  # noqa: E402
from vectorpilot.vehicle import ROTORS  # noqa: E402


def plot_flight(path: str | Path, time_s: np.ndarray, position_m: np.ndarray, quaternion_wxyz: np.ndarray,
                tilt_rad: np.ndarray | None, goal_m: np.ndarray, title: str) -> Path:
    """One flight: 3D path, position, roll/pitch/yaw and (tilt-rotor) tilt angles against time."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    euler_deg = np.degrees(matrix_to_euler(quat_to_matrix(quaternion_wxyz)))
    has_tilt = tilt_rad is not None and tilt_rad.size > 0
    fig = plt.figure(figsize=(12, 8 if has_tilt else 6))
    rows = 3 if has_tilt else 2
    ax3d = fig.add_subplot(rows, 2, (1, 3), projection="3d")
    ax3d.plot(*position_m.T, color="tab:blue", label="trajectory")
    ax3d.scatter(*position_m[0], color="tab:orange", label="start")
    ax3d.scatter(*goal_m, color="tab:green", marker="*", s=120, label="goal")
    span = np.vstack([position_m, goal_m[None]])
    centre = 0.5 * (span.min(axis=0) + span.max(axis=0))
    half = max(0.5 * float(np.ptp(span, axis=0).max()), 0.25)
    ax3d.set_xlim(centre[0] - half, centre[0] + half)
    ax3d.set_ylim(centre[1] - half, centre[1] + half)
    ax3d.set_zlim(centre[2] - half, centre[2] + half)
    ax3d.set_xlabel("x [m]")
    ax3d.set_ylabel("y [m]")
    ax3d.set_zlabel("z [m]")
    ax3d.legend(loc="upper left")
    ax_pos = fig.add_subplot(rows, 2, 2)
    for k, name in enumerate("xyz"):
        ax_pos.plot(time_s, position_m[:, k], label=name)
        ax_pos.axhline(goal_m[k], color=f"C{k}", linestyle=":", linewidth=0.8)
    ax_pos.set_ylabel("position [m]")
    ax_pos.legend(loc="right")
    ax_eul = fig.add_subplot(rows, 2, 4)
    for k, name in enumerate(("roll", "pitch", "yaw")):
        ax_eul.plot(time_s, euler_deg[:, k], label=name)
    ax_eul.set_ylabel("Euler angles [deg]")
    ax_eul.legend(loc="right")
    last = ax_eul
    if has_tilt:
        ax_tilt = fig.add_subplot(rows, 2, (5, 6))
        for k, name in enumerate(ROTORS):
            ax_tilt.plot(time_s, np.degrees(tilt_rad[:, k]), label=name)
        ax_tilt.set_ylabel("tilt angles [deg]")
        ax_tilt.legend(loc="right")
        last = ax_tilt
    last.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
