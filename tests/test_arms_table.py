"""scripts/arms_table.py: one row per controller on an arm, ideal and with sensors, diverged runs said so."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import load_script


@pytest.fixture(scope="module")
def table():
    return load_script("arms_table")


def _m(rms, chattering, label="completed"):
    return SimpleNamespace(rms_error_window=None if rms is None else np.array(rms), chattering=np.array(chattering),
                           label=label)


def test_a_row_gives_the_ideal_numbers_then_the_largest_error_and_chattering_with_sensors(table):
    row = table.row("kinova", 6, "robust", _m([1e-3, 3e-3], [0.01, 0.03]), _m([2e-3, 4e-3], [1.0, 2.0]))
    assert row == "| kinova | 6 | robust | 3.00e-03 | 2.00e-03 | 0.02 | 4.00e-03 | 1.5 | completed |"
    assert row.count("|") == table.HEADER.splitlines()[0].count("|")


def test_a_row_says_when_the_run_with_sensors_diverges_or_stops_tracking(table):
    ideal = _m([1e-3, 3e-3], [0.01, 0.03])
    row = table.row("z1", 6, "PD + gravity", ideal, _m(None, [np.nan, np.nan], "DIVERGED"))
    assert row == "| z1 | 6 | PD + gravity | 3.00e-03 | 2.00e-03 | 0.02 | – | – | completed; with sensors: DIVERGED |"
    row = table.row("z1", 6, "robust", _m(None, [np.nan] * 2, "DIVERGED"), _m([0.1, 0.2], [1, 1], "completed, NOT TRACKING"))
    assert row == ("| z1 | 6 | robust | – | – | – | 2.00e-01 | 1 | DIVERGED; with sensors: completed, NOT TRACKING |")
