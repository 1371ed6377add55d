"""particle_sim: a ROS 2 particle system (simulator, curve animator, OpenGL viewer)."""
