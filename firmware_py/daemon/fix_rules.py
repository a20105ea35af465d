"""The loss-of-fix rules (config `localization`): how the gait follows the age of the newest marker fix.

An ageing fix (older than fix_slow_after_s) slows the gait to slow_amplitude_scale, reported once each time it
starts; a lost one (older than fix_stop_after_s) stops the gait, and the daemon searches (ACQUIRE).
"""
from __future__ import annotations

import enum

from firmware_py.config import LocalizationCfg
from firmware_py.daemon.fault_report import FaultReport


class FixAge(enum.Enum):
    FRESH = "fresh"
    AGEING = "ageing"  # the gait slowed
    LOST = "lost"  # the gait stopped


class FixRules:
    def __init__(self, cfg: LocalizationCfg, report: FaultReport):
        self.cfg, self.report = cfg, report
        self.stale = False  # in an ageing stretch (already reported)

    def judge(self, t_s: float, age_s: float) -> FixAge:
        """The fix's age against the rules; counts and reports what a person reading the log needs."""
        c = self.cfg
        if age_s > c.fix_stop_after_s:
            self.report.count("fix_lost")
            self.stale = False
            return FixAge.LOST
        if age_s <= c.fix_slow_after_s:
            self.stale = False
            return FixAge.FRESH
        if not self.stale:
            self.stale = True
            self.report.count("fix_stale")
            self.report.event(t_s, "fix_stale", f"no marker fix for {age_s:.2f} s: gait slowed to "
                                                f"{c.slow_amplitude_scale:.2f} amplitude", level="info")
        return FixAge.AGEING

    def amplitude_scale(self, age_s: float) -> float:
        return 1.0 if age_s <= self.cfg.fix_slow_after_s else self.cfg.slow_amplitude_scale
