"""Control allocation: from a body wrench to rotor thrusts and tilt-angle targets.

Rotor i pushes along its unit axis d_i (body frame). Front and back tilt about body x,
so d = (0, -sin t, cos t); left and right tilt about body y, so d = (sin t, 0, cos t)
(Eq. 1 of the paper). Its wrench per newton is [d_i; r_i x d_i + s_i (k_m/k_f) d_i],
with s_i its spin direction.
"""

from __future__ import annotations

import numpy as np

from vectorpilot.vehicle import VehicleParams

# Unit rotor positions (times arm length) and which axis each rotor tilts about.
_ROTOR_XY = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
_TILTS_ABOUT_X = (True, False, True, False)


def wrench_matrix(params: VehicleParams, tilt_rad: np.ndarray) -> np.ndarray:
    """(6, 4) map from rotor thrusts (N) to the body wrench [force (3); torque (3)].

    Python floats for the four columns (numpy costs more per call than the arithmetic on
    3-vectors), each column the operations of the vectorised form in its order."""
    sines, cosines = np.sin(tilt_rad).tolist(), np.cos(tilt_rad).tolist()
    arm, ratio = params.arm_length_m, params.drag_torque_ratio_m
    columns = []
    for (ux, uy), about_x, spin, s, c in zip(_ROTOR_XY, _TILTS_ABOUT_X, params.spin_directions, sines, cosines):
        d0, d1, d2 = (0.0, -s, c) if about_x else (s, 0.0, c)      # the rotor's thrust direction
        p0, p1, p2 = ux * arm, uy * arm, 0.0                        # its position
        k = float(spin) * ratio                                     # drag torque per newton, along d
        columns.append((d0, d1, d2, p1 * d2 - p2 * d1 + k * d0, p2 * d0 - p0 * d2 + k * d1, p0 * d1 - p1 * d0 + k * d2))
    return np.array(columns).T


class Mixer:
    """Thrusts that realise (collective Fz, roll, pitch, yaw torque) within [F_min, F_max].

    Works in delivered thrust; a motor known to deliver only a share of its command is
    given the most it can reach and commanded that much more.

    A weighted least-squares fit with the rotor limits as box constraints. The weights
    rank what matters when the rotors cannot do it all: roll and pitch torque first,
    collective thrust next, yaw last. Unsaturated demands (the usual case) take one
    linear solve; saturated ones a projected Gauss-Seidel descent on the 4-variable
    quadratic, which converges to the constrained optimum.
    """

    def __init__(self, params: VehicleParams, weights=(1.0, 10.0, 10.0, 3.0), sweeps: int = 40):
        self.params = params
        self.sweeps = sweeps
        self.motor_share = np.ones(4)  # thrust delivered per newton commanded; lowered for a motor found degraded
        arm = params.arm_length_m
        # Torque rows divided by the arm turn them into forces, so weights compare like with like.
        self._row_scale = np.sqrt(np.asarray(weights)) * np.array([1.0, 1 / arm, 1 / arm, 1 / arm])
        self._rows_for, self._rows = b"", np.zeros((4, 4))   # the weighted rows, and the tilts they are for

    def allocate(self, thrust_z_n: float, torque_nm: np.ndarray, tilt_rad: np.ndarray) -> np.ndarray:
        p = self.params
        key = tilt_rad.tobytes()
        if key != self._rows_for:   # the quadcopter's tilts never change: its rows are computed once
            self._rows = wrench_matrix(p, tilt_rad)[[2, 3, 4, 5]] * self._row_scale[:, None]
            self._rows_for = key
        rows = self._rows
        demand = np.array([thrust_z_n, *torque_nm]) * self._row_scale
        thrust = np.linalg.lstsq(rows, demand, rcond=None)[0]
        top = self.motor_share * p.thrust_max_n
        lo, hi = p.thrust_min_n, top.tolist()
        if thrust.min() >= lo and np.all(thrust <= top):
            return thrust / self.motor_share
        gram = (rows.T @ rows).tolist()
        target = (rows.T @ demand).tolist()
        f = np.clip(thrust, lo, top).tolist()
        for _ in range(self.sweeps):
            moved = 0.0
            for i in range(4):
                row = gram[i]
                gradient = row[0] * f[0] + row[1] * f[1] + row[2] * f[2] + row[3] * f[3] - target[i]
                new = min(max(f[i] - gradient / row[i], lo), hi[i])
                moved = max(moved, abs(new - f[i]))
                f[i] = new
            if moved < 1e-6:
                break
        return np.array(f) / self.motor_share


def tilt_targets(params: VehicleParams, lateral_force_n: np.ndarray, yaw_torque_nm: float,
                 rotor_thrust_n: np.ndarray) -> np.ndarray:
    """Tilt angles that would give the body-frame lateral force (Fx, Fy) and a yaw torque
    from differential tilt, shared equally by each pair of rotors."""
    fx, fy = lateral_force_n
    differential = yaw_torque_nm / (4.0 * params.arm_length_m)
    horizontal = np.array([-fy / 2 - differential, fx / 2 - differential,
                           -fy / 2 + differential, fx / 2 + differential])
    # Front/back push -y per unit of sin(t); left/right push +x: h_i = F_i sin(t_i) in both cases.
    vertical = np.maximum(rotor_thrust_n, 0.05 * params.thrust_max_n)
    return np.clip(np.arctan2(horizontal, vertical), -params.tilt_range_rad, params.tilt_range_rad)
