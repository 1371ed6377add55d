"""How bytes leave the process: QoS profiles, the frame pipe, direct rcl publishing, Fast DDS
profiles, process-wide tuning and the shard layout; the background worker that takes slow
work off an executor thread (``worker``, no ROS).

May import rclpy (``qos``, ``raw_publish`` at run time), ``particle_sim.core`` and
``particle_sim.wire``; never a node module.
"""
