"""N copies of one vehicle stepped together: physical commands in, state arrays out.

One class serves the simulator process (N = 1) and the vectorised learning environment
(N = 64): the same code path, so what a policy learns is what the simulator flies.
Faults and randomisation are applied here, below the command interface, where a real
airframe would suffer them.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from sitl.faults import FaultConfig, Randomisation
from sitl.model import build_model
from vectorpilot.messages import NO_TILT, VehicleState
from vectorpilot.vehicle import ROTORS, VehicleParams

# Named slices of qpos / qvel (free joint first, then the four tilt hinges).
POSITION = slice(0, 3)
QUATERNION = slice(3, 7)
TILT = slice(7, 11)
VELOCITY = slice(0, 3)
ANGULAR_VELOCITY = slice(3, 6)
TILT_RATE = slice(6, 10)
# The whole integration state: what a reset clears (faster than mj_resetData, which wipes the
# whole arena) and what a pickle keeps.
_RESET_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
# The model fields `VehicleBatch._randomise` changes per vehicle.
_RANDOMISED_FIELDS = ("body_mass", "body_inertia", "actuator_dynprm")


class VehicleBatch:
    """`n` independent vehicles of one airframe sharing one compiled model (unless randomised).

    State after the latest step is in the arrays `qpos`, `qvel` and `act` (rotor thrust
    after the motor lag), with named views `position_m`, `quaternion_wxyz`, `tilt_rad`,
    `velocity_mps`, `angular_velocity_rads` and `rotor_thrust_n`.
    """

    def __init__(self, params: VehicleParams, n: int, *, faults: FaultConfig = FaultConfig(),
                 randomisation: Randomisation = Randomisation(), contacts: bool = True,
                 sensors: bool = True, rngs: list[np.random.Generator] | None = None):
        if n < 1:
            raise ValueError(f"need at least one vehicle, got n={n}")
        self.params = params
        self.n = n
        self.faults = faults
        self.randomisation = randomisation
        self._build = {"contacts": contacts, "sensors": sensors}
        self._compile()
        self.rngs = rngs if rngs is not None else [np.random.default_rng(i) for i in range(n)]
        nq, nv, nu = self.model.nq, self.model.nv, self.model.nu
        self.qpos = np.zeros((n, nq))
        self.qvel = np.zeros((n, nv))
        self.act = np.zeros((n, 4))
        self.ctrl = np.zeros((n, nu))
        self.time_s = np.zeros(n)
        self._nominal_mass = self.model.body_mass.copy()
        self._nominal_inertia = self.model.body_inertia.copy()
        self._nominal_tau = self.model.actuator_dynprm[:4, 0].copy()
        faulty = np.array([r in faults.faulty_servos for r in ROTORS])
        self.faulty_servos = np.tile(faulty, (n, 1))
        self._any_faulty = bool(faulty.any())
        self.motor_scale = np.tile(np.asarray(faults.motor_thrust_scale, dtype=float), (n, 1))
        self.thrust_gain = np.ones((n, 4))
        self.held_tilt_rate = np.zeros((n, 4))
        self.wind_n = np.tile(np.asarray(faults.wind_mean_n, dtype=float), (n, 1))
        self._gust_n = np.zeros((n, 3))
        self.push_n = np.zeros((n, 3))  # an external force set by the caller (a scripted gust), world frame
        self._pushed = False
        for i in range(n):
            self.reset(i)

    def _compile(self) -> None:
        """The compiled model, one model per vehicle where randomisation changes it, fresh data,
        and the views into that data that `step` writes and reads."""
        self.model = build_model(self.params, **self._build)
        changes = self.randomisation.changes_model
        self.models = [copy.deepcopy(self.model) if changes else self.model for _ in range(self.n)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self._clean_state = np.zeros(mujoco.mj_stateSize(self.model, _RESET_STATE))
        mujoco.mj_getState(self.model, self.datas[0], self._clean_state, _RESET_STATE)
        core = self.model.body("core").id
        self._views = [(d.ctrl, d.qpos, d.qvel, d.act, d.xfrc_applied[core]) for d in self.datas]

    # -- pickling: a copy that steps exactly as the original ---------------------------
    # MjData is mostly scratch arenas (megabytes per vehicle) and `_views` point into it, so a
    # pickle keeps each vehicle's integration state and the model fields `_randomise` changes,
    # and the copy compiles its model again and writes them back.
    def __getstate__(self) -> dict:
        state = {k: v for k, v in self.__dict__.items()
                 if k not in ("model", "models", "datas", "_clean_state", "_views")}
        size = mujoco.mj_stateSize(self.model, _RESET_STATE)
        integration = np.zeros((self.n, size))
        for i, (m, d) in enumerate(zip(self.models, self.datas)):
            mujoco.mj_getState(m, d, integration[i], _RESET_STATE)
        state["_integration"] = integration
        if self.randomisation.changes_model:
            state["_randomised"] = [{name: getattr(m, name).copy() for name in _RANDOMISED_FIELDS} for m in self.models]
        return state

    def __setstate__(self, state: dict) -> None:
        integration = state.pop("_integration")
        randomised = state.pop("_randomised", None)
        self.__dict__.update(state)
        self._compile()
        for i, (m, d) in enumerate(zip(self.models, self.datas)):
            if randomised is not None:
                for name, value in randomised[i].items():
                    getattr(m, name)[:] = value
            mujoco.mj_setState(m, d, integration[i], _RESET_STATE)

    # -- named readouts -------------------------------------------------------------
    @property
    def position_m(self) -> np.ndarray:
        return self.qpos[:, POSITION]

    @property
    def quaternion_wxyz(self) -> np.ndarray:
        return self.qpos[:, QUATERNION]

    @property
    def tilt_rad(self) -> np.ndarray:
        return self.qpos[:, TILT]

    @property
    def velocity_mps(self) -> np.ndarray:
        return self.qvel[:, VELOCITY]

    @property
    def angular_velocity_rads(self) -> np.ndarray:
        return self.qvel[:, ANGULAR_VELOCITY]

    @property
    def rotor_thrust_n(self) -> np.ndarray:
        return self.act

    def state(self, i: int) -> VehicleState:
        """Vehicle i's state as the typed message (copies, safe to keep)."""
        return VehicleState(time_s=float(self.time_s[i]), position_m=self.position_m[i].copy(),
                            velocity_mps=self.velocity_mps[i].copy(), quaternion_wxyz=self.quaternion_wxyz[i].copy(),
                            angular_velocity_rads=self.angular_velocity_rads[i].copy(),
                            tilt_rad=self.tilt_rad[i].copy() if self.params.has_tilt else NO_TILT,
                            rotor_thrust_n=self.rotor_thrust_n[i].copy())

    # -- control --------------------------------------------------------------------
    def reset(self, i: int, *, position_m=(0.0, 0.0, 1.0), quaternion_wxyz=(1.0, 0.0, 0.0, 0.0),
              velocity_mps=(0.0, 0.0, 0.0), angular_velocity_rads=(0.0, 0.0, 0.0),
              tilt_rad=(0.0, 0.0, 0.0, 0.0), rotor_thrust_n: float | None = None) -> None:
        """Put vehicle i in a state; rotors spin at hover thrust unless told otherwise.

        Derived quantities (body poses, sensors) are computed by the next step, or by
        `mujoco.mj_forward` where a caller needs them at once."""
        m, d = self.models[i], self.datas[i]
        mujoco.mj_setState(m, d, self._clean_state, _RESET_STATE)
        d.qpos[POSITION] = position_m
        d.qpos[QUATERNION] = np.asarray(quaternion_wxyz) / np.linalg.norm(quaternion_wxyz)
        d.qvel[VELOCITY] = velocity_mps
        d.qvel[ANGULAR_VELOCITY] = angular_velocity_rads
        if self.params.has_tilt:
            d.qpos[TILT] = tilt_rad
        d.act[:] = self.params.hover_thrust_n if rotor_thrust_n is None else rotor_thrust_n
        self.held_tilt_rate[i] = 0.0
        self._gust_n[i] = 0.0
        if self.randomisation.enabled:
            self._randomise(i)
        self.qpos[i], self.qvel[i], self.act[i] = d.qpos, d.qvel, d.act
        self.time_s[i] = 0.0

    def set_faults(self, i: int, *, faulty_servos=None, motor_thrust_scale=None) -> None:
        """Override vehicle i's faults (evaluation trials draw them per trial)."""
        if faulty_servos is not None:
            self.faulty_servos[i] = [r in faulty_servos for r in ROTORS]
            self._any_faulty = bool(self.faulty_servos.any())
        if motor_thrust_scale is not None:
            self.motor_scale[i] = motor_thrust_scale

    def _randomise(self, i: int) -> None:
        r, rng, m = self.randomisation, self.rngs[i], self.models[i]
        mass, inertia, tau, gain = (rng.uniform(*bounds) for bounds in
                                    (r.mass_scale, r.inertia_scale, r.motor_time_constant_scale, r.thrust_gain_scale))
        if r.changes_model:
            m.body_mass[:] = self._nominal_mass * mass
            m.body_inertia[:] = self._nominal_inertia * mass * inertia
            m.actuator_dynprm[:4, 0] = self._nominal_tau * tau
        self.thrust_gain[i] = gain

    def step(self, thrust_n: np.ndarray, tilt_rate_rads: np.ndarray | None = None, substeps: int = 1) -> None:
        """Hold the commands for `substeps` physics steps. Shapes (n, 4) and (n, 4) or None."""
        p = self.params
        ctrl = self.ctrl
        ctrl[:, :4] = np.minimum(np.maximum(thrust_n, p.thrust_min_n), p.thrust_max_n) * self.motor_scale * self.thrust_gain
        if p.has_tilt:
            rate = np.minimum(np.maximum(tilt_rate_rads, -p.tilt_rate_max_rads), p.tilt_rate_max_rads)
            faulty_rows = np.flatnonzero(self.faulty_servos.any(axis=1)) if self._any_faulty else ()
            if len(faulty_rows):
                accept = np.ones((self.n, 4), dtype=bool)
                for i in faulty_rows:
                    draw = self.rngs[i].random(4) < self.faults.servo_accept_probability
                    accept[i] = ~self.faulty_servos[i] | draw
                self.held_tilt_rate = np.where(accept, rate, self.held_tilt_rate)
            else:
                self.held_tilt_rate[:] = rate
            # The servo's end stops: never command a rate that would carry a tilt past its
            # range within this control period (the hinge limit catches what is left).
            lower, upper = p.servo_end_stops(self.qpos[:, TILT], substeps * p.timestep_s)
            ctrl[:, 4:8] = np.minimum(np.maximum(self.held_tilt_rate, lower), upper)
        if not np.all(np.isfinite(ctrl)):
            raise ValueError("actuator commands must be finite")
        if self.faults.has_wind:
            self._update_wind(substeps * p.timestep_s)
        wind = self.faults.has_wind or bool(self.push_n.any()) or self._pushed
        self._pushed = bool(self.push_n.any())  # one more step after a push ends clears the force
        step = mujoco.mj_step
        qpos, qvel, act = self.qpos, self.qvel, self.act
        for i, (m, d, (c, q, v, a, f)) in enumerate(zip(self.models, self.datas, self._views)):
            c[:] = ctrl[i]
            if wind:
                f[:3] = self.wind_n[i] + self.push_n[i]
            for _ in range(substeps):
                step(m, d)
            qpos[i] = q
            qvel[i] = v
            act[i] = a
        self.time_s += substeps * p.timestep_s

    def _update_wind(self, dt: float) -> None:
        f = self.faults
        if f.gust_std_n > 0:
            decay = np.exp(-dt / f.gust_time_constant_s)
            noise = np.stack([rng.standard_normal(3) for rng in self.rngs])
            self._gust_n = decay * self._gust_n + f.gust_std_n * np.sqrt(1 - decay * decay) * noise
        self.wind_n = np.asarray(f.wind_mean_n) + self._gust_n
