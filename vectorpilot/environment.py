"""The world the sensors measure, shared by the simulator's sensor model and the estimator.

Earth's magnetic field at PX4's default home (Zurich, about 0.22 G north, 0.42 G down) and
the International Standard Atmosphere's pressure-altitude relation below 11 km.
"""

from __future__ import annotations

import numpy as np

EARTH_FIELD_ENU_GAUSS = np.array([0.01, 0.216, -0.42])   # east, north, up
SEA_LEVEL_HPA = 1013.25
_ISA_EXPONENT = 5.25588
_ISA_LAPSE = 2.25577e-5   # 1/m


def pressure_hpa(altitude_amsl_m: float) -> float:
    return SEA_LEVEL_HPA * (1.0 - _ISA_LAPSE * altitude_amsl_m) ** _ISA_EXPONENT


def pressure_altitude_m(pressure: float) -> float:
    return (1.0 - (pressure / SEA_LEVEL_HPA) ** (1.0 / _ISA_EXPONENT)) / _ISA_LAPSE
