"""curve_animator: closed C1 Bezier curves that drive the simulator's setpoints."""
