"""The shared language of selfcal: log contract, robot file and parameter tables.

``calib`` (the engine), ``drivers`` (the sensors) and ``agent`` (the daemon and CLI) all
depend on this package, and it depends on none of them: a driver writes a log message
without importing the calibration engine, and the engine reads a log without the drivers.
"""
