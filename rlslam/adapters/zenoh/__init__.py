"""The Zenoh robot link: the robot ports over Zenoh, and a server for a simulated robot.

    link.ZenohRobot   agent side: LiDAR, odometry, velocity, status (and truth) ports
    server.RobotServer robot side: serves a `SimRobot` in lockstep or in real time
    keys              the key expressions, the only place they are spelled
    config            the embedded peer-to-peer default and JSON5 files

Importing this package imports no zenoh; its modules do.
"""
