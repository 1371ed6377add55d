# Parameters for every node, for `--ros-args --params-file config/params.yaml`.
# Units are SI, z is up, and positions are in frame `map`.

simulator:
  ros__parameters:
    dt: 0.01666               # step length Delta [s]
    restitution: 0.6          # c: the share of normal speed kept after a bounce, in [0, 1]
    wind: [0.4, 0.0, 0.0]     # v_wind [m/s]
    k1: 6.0                   # attractor strength [m^3/s^2]
    k2: 0.25                  # viscous drag [kg/s]
    particle_count: 20000     # live particles; can change live
    seed: 1                   # random seed (read-only)
    mass_mean: 1.0            # mean mass of new particles [kg]
    mass_spread: 0.3          # masses are uniform in mean +- spread (kept > 0) [kg]
    ejection_velocity: [2.5, 0.0, 3.5]   # mean ejection velocity [m/s]
    ejection_spread: 0.8      # standard deviation around the mean, per axis [m/s]
    lifetime_min: 120         # lifetime range of new particles [steps]
    lifetime_max: 480
    emitter_position: [-3.0, 0.0, 0.3]   # [m]
    attractor_position: [1.5, 0.0, 2.5]  # [m]
    capture_radius: 0.12      # respawn when this close to the attractor [m]
    far_distance: 25.0        # respawn when this far from the scene centre [m]
    obstacle_centers: [-1.2, 0.0, 1.6, 0.8, 1.0, 1.0, 0.6, -1.1, 1.9, 2.8, 0.2, 1.0]  # 3 per sphere [m]
    obstacle_radii: [0.55, 0.45, 0.4, 0.5]   # one per sphere [m]
    collision_mode: push_out          # push_out or inward_only
    collision_detection: continuous   # discrete or continuous
    backend: auto             # auto, numpy or numba
    step_rate: 60.0           # steps per second [Hz]
    color_mode: age           # age, speed, mass or uniform
    line_width: 0.02          # width of the drawn segments [m]
    frame_id: map

curve_animator:
  ros__parameters:
    curve_file: lively.txt    # a path, or a bare name from the installed config/curves/
    t_increment: 0.005        # delta: the step in t per tick, in (0, 1]; 200 ticks per segment
    rate: 60.0                # ticks per second [Hz]
    paused: false             # true stops t (setpoints are still published)
    evaluation: forward_differences   # forward_differences or direct
    frame_id: map             # frame of the setpoints and markers
    show_constraints: true    # publish input and control point spheres with the curve

viewer:
  ros__parameters: {}
