"""Experimental dam-break data shipped with the project (files keep their provenance headers).

Each data set is dimensionless. Front data are scaled with the scene's column width a = gate_x:
T = t * sqrt(k g / a), Z/a = front distance from the back wall / a (k = 2 for all three). Pressure data with the
column height H = h0: T = t * sqrt(g / H), P / (rho g H).
"""
from dataclasses import dataclass
from importlib.resources import files

import numpy as np


@dataclass(frozen=True)
class Experiment:
    file: str
    time_factor: float  # T = t * sqrt(time_factor * g / a) (front) or sqrt(time_factor * g / H) (pressure)
    citation: str
    kind: str = "front"  # what the data set measures: "front" or "pressure"


EXPERIMENTS = {
    "martin_moyce_1952_a2.25in": Experiment("exp_martin_moyce_1952_a2.25in_n2_2.csv", 2.0,
                                            "Martin & Moyce (1952), a = 57.2 mm, column 2a high"),
    "martin_moyce_1952_a1.125in": Experiment("exp_martin_moyce_1952_a1.125in_n2_2.csv", 2.0,
                                             "Martin & Moyce (1952), a = 28.6 mm, column 2a high"),
    "koshizuka_oka_1996": Experiment("exp_koshizuka_oka_1996_front.csv", 2.0,
                                     "Koshizuka & Oka (1996), column L wide, 2L high"),
    "buchner_2002": Experiment("exp_buchner_2002_2d_pressure.csv", 1.0,
                               "Buchner (2002), column H high, 2H wide, pressure on the far wall at 0.2 H",
                               kind="pressure"),
}
WATER_DENSITY = 1000.0  # kg/m^3: the water of every solver, and the rho of the experiments' P / (rho g H)


def _columns(exp: Experiment) -> tuple[np.ndarray, np.ndarray]:
    path = files("comparisons") / "data" / exp.file
    return np.loadtxt(str(path), delimiter=",", comments="#", unpack=True)


def front_data(name: str, column_width: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Dimensional (t, x_front) of an experiment for a column of the given width under gravity g (front from
    the back wall)."""
    exp = EXPERIMENTS[name]
    T, Z = _columns(exp)
    return T / np.sqrt(exp.time_factor * g / column_width), Z * column_width


def pressure_data(name: str, column_height: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Dimensional (t, p) of a pressure experiment for a column of the given height under gravity g, sorted by
    time (digitised points come slightly out of order)."""
    exp = EXPERIMENTS[name]
    T, P = _columns(exp)
    order = np.argsort(T, kind="stable")
    return T[order] / np.sqrt(exp.time_factor * g / column_height), P[order] * WATER_DENSITY * g * column_height
