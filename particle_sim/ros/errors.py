"""The start-up error every node raises for bad configuration. No ROS imports, so that
:mod:`~particle_sim.ros.deps` can report a missing ``rclpy`` itself."""


class StartupError(Exception):
    """A configuration problem found while starting: printed as one line, exit status 2."""
