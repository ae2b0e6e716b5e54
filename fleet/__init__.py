"""The fleet-side service: every robot's calibration state, history and alerts in one place.

It runs off the robot, joins the fleet's Zenoh (``ingest``), keeps what it hears in a
database (``store``: SQLite or PostgreSQL through SQLAlchemy Core), and serves a dashboard
and a JSON API (``web``). It imports the contract and zenoh, never the engine or the agent.
"""
