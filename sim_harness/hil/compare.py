"""HIL against lock-step on the same path: `python -m sim_harness.hil.compare [--path SPEC] [--duration S]`.

The same daemon and config twice: once lock-step against the twins, once in real time with an AX-12A twin
on a second pty standing in for the real pan servo behind the HIL proxy (it moves itself at the servo's
speed; the simulated pan follows what it reports). Prints the tracking figures side by side with the
relative difference, and the proxy's figures; `--json FILE` writes them.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

from firmware_py.config import load_config
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides
from sim_harness.twins import Ax12aTwin

FIGURES = ("cross_track_mean_m", "cross_track_p95_m", "progress_m", "marker_visible_frac",
           "localization_error_mean_m")


def compare(path: str = "line:y=0.5", duration_s: float = 20.0, controller: str = "los") -> dict:
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller=controller, path=path, duration=duration_s)
    with open(os.devnull, "w") as quiet:
        lock = Harness(cfg, DEFAULT_CONFIG, None, False, quiet).run().summary
        with tempfile.TemporaryDirectory() as tmp:
            link = os.path.join(tmp, "real-ax12a")
            p = cfg.devices.pan
            with Ax12aTwin(servo_id=p.id, calibration=p,  # devices.pan is a PanCalibration
                           moves_itself=True, link_path=link):
                hil = Harness(cfg, DEFAULT_CONFIG, None, False, quiet, hil={"pan": link}).run().summary
    out = {"path": path, "duration_s": duration_s, "controller": controller}
    for k in FIGURES:
        a, b = lock.get(k), hil.get(k)
        out[f"lockstep_{k}"], out[f"hil_{k}"] = a, b
        out[f"rel_diff_{k}"] = abs(b - a) / abs(a) if a else None
    out["hil_pan"] = hil["hil"]["pan"]
    out["hil_deadline_misses"] = hil["deadline_misses"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim_harness.hil.compare", description=__doc__.split("\n")[0])
    ap.add_argument("--path", default="line:y=0.5")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--controller", default="los", choices=["policy", "los", "gait"])
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    out = compare(args.path, args.duration, args.controller)
    for k in FIGURES:
        rel = out[f"rel_diff_{k}"]
        print(f"  {k:<28} lock-step {out[f'lockstep_{k}']:.4f}  hil {out[f'hil_{k}']:.4f}  "
              f"diff {'n/a' if rel is None else f'{100 * rel:.1f} %'}")
    pan = out["hil_pan"]
    print(f"  proxy: {pan['transactions']} transactions, round trip p50 {pan['rtt_p50_ms']:.3f} ms, "
          f"p99 {pan['rtt_p99_ms']:.3f} ms, errors {pan['error_flags']}, unanswered {pan['unanswered']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
