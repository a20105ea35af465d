"""Run logs off the robot and into reports.

- fetch_logs: `python -m sim_harness.analysis.fetch_logs SRC [--dest logs]` copies new or grown run
  directories from the robot (ssh + rsync, resumable) or from a local directory; never deletes anything.
- analyze: `python -m sim_harness.analysis.analyze RUN_DIR [--out DIR]` turns one run (robot or harness,
  complete or cut off by a kill) into PNG plots and a summary JSON: load (run directory, config, telemetry as
  arrays), summary (the figures, through sim_harness.metrics.run_summary), plots.
"""
