"""Experimental dam-break data shipped with the project (files keep their provenance headers).

Each data set is dimensionless; it is scaled with the scene's column width a = gate_x:
front data  T = t * sqrt(k g / a),  Z/a = front distance from the back wall / a  (k = 2 for all three).
"""
from dataclasses import dataclass
from importlib.resources import files

import numpy as np


@dataclass(frozen=True)
class Experiment:
    file: str
    time_factor: float  # T = t * sqrt(time_factor * g / a)
    citation: str


EXPERIMENTS = {
    "martin_moyce_1952_a2.25in": Experiment("exp_martin_moyce_1952_a2.25in_n2_2.csv", 2.0,
                                            "Martin & Moyce (1952), a = 57.2 mm, column 2a high"),
    "martin_moyce_1952_a1.125in": Experiment("exp_martin_moyce_1952_a1.125in_n2_2.csv", 2.0,
                                             "Martin & Moyce (1952), a = 28.6 mm, column 2a high"),
    "koshizuka_oka_1996": Experiment("exp_koshizuka_oka_1996_front.csv", 2.0,
                                     "Koshizuka & Oka (1996), column L wide, 2L high"),
}


def front_data(name: str, column_width: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Dimensional (t, x_front) of an experiment for a column of the given width under gravity g (front from
    the back wall)."""
    exp = EXPERIMENTS[name]
    path = files("comparisons") / "data" / exp.file
    T, Z = np.loadtxt(str(path), delimiter=",", comments="#", unpack=True)
    t = T / np.sqrt(exp.time_factor * g / column_width)
    return t, Z * column_width
