"""A logged flight in the paper's style: the 3D trajectory with the mission's waypoints, and
position, Euler angles, tilt angles and thrusts against time with their setpoints, the
controller timeline shaded behind (PID red, policy unshaded)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vectorpilot.flight_log import FlightRecord
from vectorpilot.frames import GeodeticOrigin
from vectorpilot.mission import POSITIONAL, MissionItem, local_position_m
from vectorpilot.plotting import plt
from vectorpilot.rotations import matrix_to_euler, quat_to_matrix
from vectorpilot.vehicle import ROTORS


def _waypoints(record: FlightRecord) -> np.ndarray:
    missions = record.topic("/mission")
    if not missions or not missions[-1]["items"]:
        return np.zeros((0, 3))
    home = GeodeticOrigin(**missions[-1]["home"])
    items = [MissionItem.from_dict(i) for i in missions[-1]["items"]]
    return np.array([local_position_m(i, home, np.zeros(3)) for i in items if i.command in POSITIONAL])


def _shade(ax, time_s: np.ndarray, controllers: list[str]) -> None:
    start = None
    for t, who in zip(list(time_s) + [time_s[-1]], controllers + ["end"]):
        if who == "pid" and start is None:
            start = t
        elif who != "pid" and start is not None:
            ax.axvspan(start, t, color="tab:red", alpha=0.12, linewidth=0)
            start = None


def plot_flight_log(record: FlightRecord, folder: str | Path) -> list[Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ticks = record.topic("/tick")
    if not ticks:
        return []
    t = np.array([k["time_s"] for k in ticks])
    pos = np.array([k["state"]["position_m"] for k in ticks])
    quat = np.array([k["state"]["quaternion_wxyz"] for k in ticks])
    setpoint = np.array([k["setpoint"]["position_m"] if k["setpoint"] else [np.nan] * 3 for k in ticks])
    thrust = np.array([[np.nan if v is None else v for v in k["command"]["thrust_n"]] for k in ticks])
    tilt = np.array([k["state"]["tilt_rad"] for k in ticks])
    who = [k["controller"] for k in ticks]
    euler = np.degrees(matrix_to_euler(quat_to_matrix(quat)))
    waypoints = _waypoints(record)
    vehicle = record.metadata.get("vehicle", "")

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*pos.T, color="tab:blue", label="trajectory")
    ax.plot(*setpoint.T, color="tab:gray", linestyle=":", linewidth=0.8, label="setpoint (carrot)")
    if len(waypoints):
        ax.scatter(*waypoints.T, color="k", marker="x", s=50, label="mission items")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    ax.legend(loc="upper left")
    ax.set_title(f"{vehicle} flight: {Path(record.path).name}")
    fig.tight_layout()
    paths = [folder / "trajectory_3d.png"]
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)

    rows = 4 if tilt.size else 3
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.4 * rows), sharex=True)
    for k, name in enumerate("xyz"):
        axes[0].plot(t, pos[:, k], color=f"C{k}", label=name)
        axes[0].plot(t, setpoint[:, k], color=f"C{k}", linestyle=":", linewidth=0.9)
    axes[0].set_ylabel("position [m]\n(dotted: setpoint)")
    for k, name in enumerate(("roll", "pitch", "yaw")):
        axes[1].plot(t, euler[:, k], label=name)
    axes[1].set_ylabel("Euler angles [deg]")
    row = 2
    if tilt.size:
        for k, name in enumerate(ROTORS):
            axes[row].plot(t, np.degrees(tilt[:, k]), label=name)
        axes[row].set_ylabel("tilt angles [deg]")
        row += 1
    for k, name in enumerate(ROTORS):
        axes[row].plot(t, thrust[:, k], label=name, linewidth=0.8)
    axes[row].set_ylabel("thrust command [N]")
    axes[row].set_xlabel("time [s] (shaded: PID flies)")
    for axis in axes:
        _shade(axis, t, who)
        axis.legend(loc="right", fontsize=7)
    fig.suptitle(f"{vehicle}: {Path(record.path).name}")
    fig.tight_layout()
    paths.append(folder / "timeseries.png")
    fig.savefig(paths[1], dpi=110)
    plt.close(fig)
    return paths
