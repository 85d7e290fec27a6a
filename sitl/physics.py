"""N copies of one vehicle stepped together: physical commands in, state arrays out.

One class serves the simulator process (N = 1) and the vectorised learning environment
(N = 64): the same code path, so what a policy learns is what the simulator flies.
Faults and randomisation are applied here, below the command interface, where a real
airframe would suffer them.
"""

from __future__ import annotations

import copy
import math

import mujoco
import mujoco.batch
import numpy as np

from sitl.faults import FaultConfig, Randomisation
from sitl.model import build_model
from vectorpilot.messages import NO_TILT, VehicleState
from vectorpilot.small_vectors import clip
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
# The forward stages a step computes at the new state when asked to sense: mj_forward's.
_SENSE = mujoco.mjtStage.mjSTAGE_ACC.value
_NO_STAGES = mujoco.mjtStage.mjSTAGE_NONE.value
# What `_compile` builds again after unpickling, rather than pickle.
_REBUILT = ("model", "models", "_sims", "_state", "_clean_state", "qpos", "qvel", "act", "ctrl", "_force", "sensordata",
            "_command", "_thrust_command", "_tilt_command", "_wind", "_models_changed",
            "_message_index")


def _thread_count(threads: int) -> int:
    """A batch's thread count, checked where a batch is built and where it changes."""
    if threads < 1:
        raise ValueError(f"need at least one thread, got threads={threads}")
    return threads


def _limit(x: float, low: float, high: float) -> float:
    """np.minimum(np.maximum(x, low), high) of one float: NaN passes, and a tie gives the bound
    (numpy's vectorised maximum and minimum do, so -0.0 against a bound of 0.0 is 0.0)."""
    x = x if x > low or x != x else low
    return x if x < high or x != x else high


class VehicleBatch:
    """`n` independent vehicles of one airframe sharing one compiled model (unless randomised).

    State after the latest step is in the arrays `qpos`, `qvel` and `act` (rotor thrust
    after the motor lag), with named views `position_m`, `quaternion_wxyz`, `tilt_rad`,
    `velocity_mps`, `angular_velocity_rads` and `rotor_thrust_n`. They are live views of
    the simulations' state rows (a `mujoco.batch.Batch`, which steps every vehicle in one
    call, bit-identical to a loop of `mj_step` over one MjData each, on `threads` threads:
    the same bits at any count): read them, copy what must outlast the next step, and change
    a state through `reset`.
    """

    def __init__(self, params: VehicleParams, n: int, *, faults: FaultConfig = FaultConfig(),
                 randomisation: Randomisation = Randomisation(), contacts: bool = True,
                 sensors: bool = True, rngs: list[np.random.Generator] | None = None, threads: int = 1):
        if n < 1:
            raise ValueError(f"need at least one vehicle, got n={n}")
        self.threads = _thread_count(threads)
        self.params = params
        self.n = n
        self.faults = faults
        self.randomisation = randomisation
        self._build = {"contacts": contacts, "sensors": sensors}
        self._compile()
        self.rngs = rngs if rngs is not None else [np.random.default_rng(i) for i in range(n)]
        self.time_s = np.zeros(n)
        self._nominal_mass = self.model.body_mass.copy()
        self._nominal_inertia = self.model.body_inertia.copy()
        self._nominal_tau = self.model.actuator_dynprm[:4, 0].copy()
        faulty = np.array([r in faults.faulty_servos for r in ROTORS])
        self.faulty_servos = np.tile(faulty, (n, 1))
        self._any_faulty = bool(faulty.any())
        self.motor_scale = np.tile(np.asarray(faults.motor_thrust_scale, dtype=float), (n, 1))
        self.thrust_gain = np.ones((n, 4))
        self.dynamics_scale = np.ones((n, 4))   # each vehicle's drawn mass, inertia, motor lag and thrust gain scales
        self.held_tilt_rate = np.zeros((n, 4))
        self.wind_n = np.tile(np.asarray(faults.wind_mean_n, dtype=float), (n, 1))
        self._gust_n = np.zeros((n, 3))
        self.push_n = np.zeros((n, 3))  # an external force set by the caller (a scripted gust), world frame
        self._pushed = False
        for i in range(n):
            self.reset(i)

    def _compile(self) -> None:
        """The compiled model, one model per vehicle where randomisation changes it, the batch
        of simulations that runs on them, and the views of its state rows that `step` writes
        and reads."""
        self.model = build_model(self.params, **self._build)
        changes = self.randomisation.changes_model
        self.models = [copy.deepcopy(self.model) if changes else self.model for _ in range(self.n)]
        self._sims = mujoco.batch.Batch(self.model, self.n, nthread=self.threads)
        # The batch runs on our models (so a change to `model` takes effect) and is told again
        # before the next call when `_randomise` has changed one of `models`.
        self._sims.set_models(self.models if changes else self.model)
        self._models_changed = False
        self._state = self._sims.state
        self._clean_state = np.zeros(mujoco.mj_stateSize(self.model, _RESET_STATE))
        mujoco.mj_getState(self.model, mujoco.MjData(self.model), self._clean_state, _RESET_STATE)
        self.qpos, self.qvel, self.act, self.ctrl = (self._sims.bind(f) for f in ("qpos", "qvel", "act", "ctrl"))
        self._force = self._sims.bind("xfrc_applied")[:, self.model.body("core").id, :3]
        self.sensordata = self._sims.bind("sensordata")  # read-only: after a step with `sense`, or `forward`
        self._command = np.zeros((self.n, self.model.nu))  # a step's actuator commands, checked before they reach ctrl
        self._thrust_command, self._tilt_command = self._command[:, :4], self._command[:, 4:8]
        self._wind = self.faults.has_wind
        self._message_index = self._message_fields()

    def _message_fields(self) -> np.ndarray:
        """Where a state row holds what `state` copies, in the message's order: position, velocity,
        quaternion, body rates, tilts (a tilt-rotor's), rotor thrusts. A row is the state components
        one after another in the order of their mjtState bits: time, qpos, qvel, act, ..."""
        qpos = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME)
        qvel, act = qpos + self.model.nq, qpos + self.model.nq + self.model.nv
        parts = [qpos + np.r_[POSITION], qvel + np.r_[VELOCITY], qpos + np.r_[QUATERNION], qvel + np.r_[ANGULAR_VELOCITY]]
        if self.params.has_tilt:
            parts.append(qpos + np.r_[TILT])
        parts.append(act + np.r_[0:4])
        return np.concatenate(parts)

    # -- pickling: a copy that steps exactly as the original ---------------------------
    # The batch and the views into it are rebuilt: a pickle keeps each vehicle's integration
    # state and the model fields `_randomise` changes, and the copy compiles its model again
    # and writes them back.
    def __getstate__(self) -> dict:
        state = {k: v for k, v in self.__dict__.items() if k not in _REBUILT}
        state["_integration"] = self._state.copy()
        if self.randomisation.changes_model:
            state["_randomised"] = [{name: getattr(m, name).copy() for name in _RANDOMISED_FIELDS} for m in self.models]
        return state

    def __setstate__(self, state: dict) -> None:
        state.setdefault("threads", 1)   # pickled before batches had a thread count
        integration = state.pop("_integration")
        randomised = state.pop("_randomised", None)
        self.__dict__.update(state)
        self._compile()
        if randomised is not None:
            for m, fields in zip(self.models, randomised):
                for name, value in fields.items():
                    getattr(m, name)[:] = value
            self._models_changed = True
        self._state[:] = integration

    def use_threads(self, threads: int) -> None:
        """Step on `threads` threads from now on (a resumed run on another machine): the batch
        is rebuilt around the same state, as a pickle's copy would be."""
        if _thread_count(threads) != self.threads:
            state = self.__getstate__()
            state["threads"] = threads
            self.__setstate__(state)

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
        """Vehicle i's state as the typed message (one copy of its state row, safe to keep)."""
        values = self._state[i, self._message_index]
        return VehicleState(time_s=float(self.time_s[i]), position_m=values[0:3], velocity_mps=values[3:6],
                            quaternion_wxyz=values[6:10], angular_velocity_rads=values[10:13],
                            tilt_rad=values[13:17] if self.params.has_tilt else NO_TILT, rotor_thrust_n=values[-4:])

    # -- control --------------------------------------------------------------------
    def reset(self, i: int, *, position_m=(0.0, 0.0, 1.0), quaternion_wxyz=(1.0, 0.0, 0.0, 0.0),
              velocity_mps=(0.0, 0.0, 0.0), angular_velocity_rads=(0.0, 0.0, 0.0),
              tilt_rad=(0.0, 0.0, 0.0, 0.0), rotor_thrust_n: float | None = None) -> None:
        """Put vehicle i in a state; rotors spin at hover thrust unless told otherwise.

        Derived quantities (body poses, sensors) are computed by the next step, or by
        `forward` where a caller needs them at once."""
        self._state[i] = self._clean_state
        qpos = self.qpos[i]
        qpos[POSITION] = position_m
        quat = np.asarray(quaternion_wxyz, dtype=float)
        qpos[QUATERNION] = quat / math.sqrt(quat @ quat)   # np.linalg.norm's arithmetic, without its wrapper
        qvel = self.qvel[i]
        qvel[VELOCITY] = velocity_mps
        qvel[ANGULAR_VELOCITY] = angular_velocity_rads
        if self.params.has_tilt:
            qpos[TILT] = tilt_rad
        self.act[i] = self.params.hover_thrust_n if rotor_thrust_n is None else rotor_thrust_n
        self.held_tilt_rate[i] = 0.0
        self._gust_n[i] = 0.0
        if self.randomisation.enabled:
            self._randomise(i)
        self.time_s[i] = 0.0

    def forward(self) -> None:
        """Compute the derived quantities (`sensordata`) at the current state, as `mj_forward`."""
        self._refresh_models()
        self._sims.forward()

    def _refresh_models(self) -> None:
        if self._models_changed:
            self._sims.set_models(self.models)
            self._models_changed = False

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
            self._models_changed = True
        self.thrust_gain[i] = gain
        self.dynamics_scale[i] = (mass, inertia, tau, gain)

    def step(self, thrust_n: np.ndarray, tilt_rate_rads: np.ndarray | None = None, substeps: int = 1, *,
             sense: bool = False) -> None:
        """Hold the commands for `substeps` physics steps. Shapes (n, 4) and (n, 4) or None.

        `sense` also computes the sensors (`sensordata`) at the new state, as `forward` would."""
        p = self.params
        period_s = substeps * p.timestep_s
        if self.n == 1 and not self._any_faulty:
            self._command_one(thrust_n, tilt_rate_rads, period_s)
        else:
            self._command_batch(thrust_n, tilt_rate_rads, period_s)
        self.ctrl[:] = self._command
        if self._wind:
            self._update_wind(period_s)
        pushed = np.count_nonzero(self.push_n) > 0
        if self._wind or pushed or self._pushed:
            np.add(self.wind_n, self.push_n, out=self._force)
        self._pushed = pushed  # one more step after a push ends clears the force
        self._refresh_models()
        self._sims.step(nstep=substeps, stage=_SENSE if sense else _NO_STAGES)
        self.time_s += period_s

    def _command_one(self, thrust_n, tilt_rate_rads, period_s: float) -> None:
        """`_command_batch` for one vehicle whose servos all work, in Python floats: the same
        doubles, operation for operation, without numpy's cost per call on 4-vectors (the
        simulator steps one vehicle at every tick, on its critical path)."""
        p = self.params
        low, high = p.thrust_min_n, p.thrust_max_n
        thrust = [_limit(t, low, high) * scale * gain for t, scale, gain in
                  zip(np.ravel(thrust_n).tolist(), self.motor_scale[0].tolist(), self.thrust_gain[0].tolist())]
        command = thrust
        if p.has_tilt:
            limit = p.tilt_rate_max_rads
            held = [_limit(r, -limit, limit) for r in np.ravel(tilt_rate_rads).tolist()]
            self.held_tilt_rate[0] = held
            command = thrust + [_limit(rate, *p.servo_end_stops(at, period_s))
                                for rate, at in zip(held, self.qpos[0, TILT].tolist())]
        self._command[0, :len(command)] = command
        if not all(map(math.isfinite, command)):
            raise ValueError("actuator commands must be finite")

    def _command_batch(self, thrust_n, tilt_rate_rads, period_s: float) -> None:
        """The actuator commands the step flies: thrusts within the rotor's range and scaled by
        each motor's health and gain; tilt rates within the servo's, held where a faulty servo
        ignores a new one, and never carrying a tilt past its end stops within the period."""
        p = self.params
        thrust = self._thrust_command
        np.maximum(thrust_n, p.thrust_min_n, out=thrust)
        np.minimum(thrust, p.thrust_max_n, out=thrust)
        thrust *= self.motor_scale
        thrust *= self.thrust_gain
        if p.has_tilt:
            faulty_rows = np.flatnonzero(self.faulty_servos.any(axis=1)) if self._any_faulty else ()
            if len(faulty_rows):
                rate = clip(tilt_rate_rads, -p.tilt_rate_max_rads, p.tilt_rate_max_rads)
                accept = np.ones((self.n, 4), dtype=bool)
                for i in faulty_rows:
                    draw = self.rngs[i].random(4) < self.faults.servo_accept_probability
                    accept[i] = ~self.faulty_servos[i] | draw
                self.held_tilt_rate = np.where(accept, rate, self.held_tilt_rate)
            else:
                np.maximum(tilt_rate_rads, -p.tilt_rate_max_rads, out=self.held_tilt_rate)
                np.minimum(self.held_tilt_rate, p.tilt_rate_max_rads, out=self.held_tilt_rate)
            # The servo's end stops: never command a rate that would carry a tilt past its
            # range within this control period (the hinge limit catches what is left).
            lower, upper = p.servo_end_stops(self.tilt_rad, period_s)
            tilt = self._tilt_command
            np.maximum(self.held_tilt_rate, lower, out=tilt)
            np.minimum(tilt, upper, out=tilt)
        if np.count_nonzero(np.isfinite(self._command)) < self._command.size:
            raise ValueError("actuator commands must be finite")

    def _update_wind(self, dt: float) -> None:
        f = self.faults
        if f.gust_std_n > 0:
            decay = np.exp(-dt / f.gust_time_constant_s)
            noise = np.stack([rng.standard_normal(3) for rng in self.rngs])
            self._gust_n = decay * self._gust_n + f.gust_std_n * np.sqrt(1 - decay * decay) * noise
        self.wind_n = np.asarray(f.wind_mean_n) + self._gust_n
