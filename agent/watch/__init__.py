"""The drift watch: calibrate windows of ordinary driving, judge each against the
calibration in force, confirm a drift by agreeing windows (issue 19).

``windows`` chooses the windows, ``judge`` gives each its verdict, ``confirm`` turns
agreeing drift verdicts into a confirmed drift, ``store`` keeps the judged windows,
``runner`` schedules it all on the daemon's loop.
"""
