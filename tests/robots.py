"""Robot files the tests share (TOML text): the reference tricycle with its box."""

from __future__ import annotations

TRICYCLE = """
[robot]
id = "jarvis-01"
model = "tricycle"
[joints]
wheel = "front_wheel"
steering = "steering"
[initial]
wheel_diameter = 0.1522
wheelbase = 0.5891
steering_offset_deg = -56.72
laser_x = 0.194
laser_y = 0.0
laser_yaw_deg = 0.0
[bounds]
wheel_diameter = 0.01
wheelbase = 0.025
steering_offset_deg = 2.5
laser_x = 0.02
laser_y = 0.02
laser_yaw_deg = 2.5
[topics]
scan = "/scan"
joints = "/joint_states"
"""
