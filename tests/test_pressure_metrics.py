"""The wall-pressure measures (comparisons.metrics) on histories with known answers, and the experiment's."""
import math

import numpy as np

from comparisons.experiments import pressure_data
from comparisons.metrics import PRESSURE_FILTER, filtered_pressure, impact_time, window_mean

H, G = 0.6, 9.81
UNIT_T, UNIT_P = math.sqrt(H / G), 1000.0 * G * H


def test_the_filter_removes_the_acoustic_ringing_and_keeps_the_impact():
    """A step to 0.55 rho g H at T = 2.5 with ringing of period 0.1 sqrt(H/g) (about 2H/c0 at c0 = 20 sqrt(gH))
    and amplitude 0.5: filtered, the ringing falls below 2 % of the step, the mean over T in [3, 5.5] is the
    step's to 1 %, and the first crossing of 0.25 rho g H moves by less than half the filter's window."""
    t = np.linspace(0.0, 7.4, 801) * UNIT_T
    T = t / UNIT_T
    step = np.where(T >= 2.5, 0.55, 0.0)
    ringing = np.where(T >= 2.5, 0.5 * np.sin(2 * math.pi * T / PRESSURE_FILTER), 0.0)
    p = (step + ringing) * UNIT_P
    f = filtered_pressure(t, p, H, G) / UNIT_P
    late = (T > 3.0) & (T < 7.0)
    assert np.abs(f[late] - 0.55).max() < 0.02 * 0.55
    assert abs(window_mean(t, f * UNIT_P, (3.0 * UNIT_T, 5.5 * UNIT_T)) / UNIT_P / 0.55 - 1) < 0.01
    assert abs(impact_time(t, f * UNIT_P, 0.25 * UNIT_P) / UNIT_T - 2.5) < 0.5 * PRESSURE_FILTER


def test_a_probe_that_is_dry_before_the_impact_has_its_impact_at_its_first_wet_sample():
    t = np.linspace(0.0, 1.0, 11)
    p = np.r_[np.full(5, np.nan), np.full(6, 2.0)]
    assert impact_time(t, p, 1.0) == t[5]
    assert math.isnan(impact_time(t, np.zeros(11), 1.0))


def test_buchner_data_scale_to_the_column_and_rise_at_the_reported_time():
    """The digitised points (P / rho g H against T = t sqrt(g/H)) scale back to Pa and s for H = 0.6 m; the wall is
    dry (within the sensor's +-0.16 rho g H) until T = 2.4 and the first crossing of 0.25 rho g H lies at
    T = 2.5 +- 0.1, where the front that left the gate at T = 0 reaches 3.37 H downstream at about 1.4 sqrt(gH)."""
    t, p = pressure_data("buchner_2002", H, G)
    assert np.all(np.diff(t) >= 0)
    T, P = t / UNIT_T, p / UNIT_P
    assert np.abs(P[T < 2.4]).max() < 0.17
    assert abs(impact_time(t, p, 0.25 * UNIT_P) / UNIT_T - 2.5) < 0.1
