"""The soak's account of the machine during a run: what share of the cores' time was busy, stolen by the
hypervisor, this process's, the other processes' (so a miss can be told the load's or the daemon's)."""
from __future__ import annotations

import os
import time

import pytest

from sim_harness.soak import cpu_ticks, machine_load


def test_shares_of_the_cores_time():
    # /proc/stat order: user nice system idle iowait irq softirq steal
    before = ([100, 0, 50, 800, 50, 0, 0, 0], 20)
    after = ([300, 0, 100, 900, 50, 0, 0, 50], 120)
    load = machine_load(before, after)
    assert load["soak_machine_busy_frac"] == pytest.approx(300 / 400)
    assert load["soak_machine_steal_frac"] == pytest.approx(50 / 400)
    assert load["soak_own_process_frac"] == pytest.approx(100 / 400)
    assert load["soak_other_processes_frac"] == pytest.approx(150 / 400)
    assert load["soak_cores"] == os.cpu_count()


def test_own_cpu_time_is_counted():
    before = cpu_ticks()
    until = time.process_time() + 0.3  # CPU time, not wall time: the same on a busy machine
    while time.process_time() < until:
        pass
    after = cpu_ticks()
    hz = os.sysconf("SC_CLK_TCK")
    assert after[1] - before[1] >= 0.2 * hz
    assert sum(after[0]) > sum(before[0])
