# Parameters for every node, for `--ros-args --params-file config/params.yaml`.
# Keys match the node name in any namespace (/**/), so sharded simulators read it too.
# Units are SI, z is up, and positions are in frame `map`.

/**/simulator:
  ros__parameters:
    dt: 0.01666               # step length Delta [s]
    restitution: 0.6          # c: the share of normal speed kept after a bounce, in [0, 1]
    wind: [0.4, 0.0, 0.0]     # v_wind [m/s]
    k1: 30.0                  # attractor strength [m^3/s^2]
    k2: 0.6                   # viscous drag [kg/s]
    particle_count: 20000     # live particles; can change live
    seed: 1                   # random seed (read-only)
    mass_mean: 1.0            # mean mass of new particles [kg]
    mass_spread: 0.3          # masses are uniform in mean +- spread (kept > 0) [kg]
    ejection_velocity: [0.8, 1.2, 2.5]   # mean ejection velocity [m/s]
    ejection_spread: 1.0      # standard deviation around the mean, per axis [m/s]
    lifetime_range: [120, 480]   # [min, max] lifetime of new particles [steps]
    emitter_position: [-3.0, 0.0, 0.3]   # [m]
    attractor_position: [1.5, 0.0, 2.5]  # [m]
    capture_radius: 0.12      # respawn when this close to the attractor [m]
    far_distance: 25.0        # respawn when this far from the scene centre [m]
    scene_center: [0.0, 0.0, 0.0]        # centre for far_distance [m]
    # spheres, x y z radius each [m]; any number, [] for none
    obstacles: [-1.2, 0.0, 1.6, 0.55,  0.8, 1.0, 1.0, 0.45,  0.6, -1.1, 1.9, 0.4,  2.8, 0.2, 1.0, 0.5]
    collision_mode: push_out          # push_out or inward_only
    collision_detection: continuous   # discrete or continuous
    backend: auto             # auto, numpy or numba
    step_rate: 60.0           # steps per second [Hz]
    color_mode: age           # age, speed, mass or uniform
    line_width: 0.02          # width of the drawn segments [m]
    frame_id: map             # frame of every published marker
    paused: false             # true stops stepping; the frozen frame keeps being sent
    burst_count: 2000         # ~/burst respawns this many of the oldest particles
    burst_position: [0.0, 0.0, 3.0]      # at this point [m] (within far_distance)
    burst_velocity: [0.0, 0.0, 3.0]      # with this mean velocity [m/s]
    burst_spread: 1.5         # standard deviation per axis [m/s]

/**/curve_animator:
  ros__parameters:
    curve_file: lively.txt    # a path, or a bare name from the installed config/curves/
    t_increment: 0.005        # delta: the step in t per tick, in (0, 1]; 200 ticks per segment
    rate: 60.0                # ticks per second [Hz]
    paused: false             # true stops t (setpoints are still published)
    evaluation: forward_differences   # forward_differences or direct
    frame_id: map             # frame of the setpoints and markers
    show_constraints: true    # publish input and control point spheres with the curve

/**/viewer:
  ros__parameters:
    headless: false           # true: offscreen EGL, no display; writes PNGs (read-only)
    width: 1280               # image / initial window width [px]
    height: 720               # image / initial window height [px]
    render_mode: lines        # lines (motion-blurred segments) or billboards (round sprites)
    show_constraints: true    # draw the curve inputs, control points and curves (key c)
    blending: true            # alpha-blended lines, additive billboards; false draws opaque
    point_size: 5.0           # billboard diameter at the orbit distance [px]
    background: '#0b0f17'     # background colour, '#rrggbb' or 'r,g,b'
    show_grid: true           # ground grid on z = 0
    fixed_frame: map          # markers in other frames are skipped (read-only)
    output_dir: out/viewer    # where headless frames and screenshots (key s) go
    frame_interval: 1.0       # seconds between PNGs (headless, or with record_window) [s]
    duration: 0.0             # quit after this many seconds; 0 runs until stopped [s]
    max_fps: 60.0             # window frame-rate cap; 0 = as fast as possible [Hz]
    record_window: false      # also write the window, panel included, every frame_interval
    show_panel: true          # the controls panel in the window
    simulator_node: simulator         # the node the panel's simulation controls set (read-only)
    animator_node: curve_animator     # the node the curve controls set (read-only)
    segment_topics: ['particles/segments']   # drawn together, one per shard (read-only)

/**/recorder:
  ros__parameters:
    topics: [setpoints/emitter, setpoints/attractor, setpoints/mass, particles/segments, scene/markers, curve/markers]  # relative names resolve in the node namespace
    output: ''                # bag directory to create; '' = rosbag2_YYYY_MM_DD-HH_MM_SS (read-only)
    storage: mcap             # mcap or sqlite3 (read-only)
    compression: none         # none or zstd (chunks of small messages; sqlite3: every message)
    compress_large: false     # also zstd big messages such as particles/segments (~50 MB/s max)
    chunk_size: 1048576       # small messages are batched into chunks this big; bigger ones go alone [bytes]
    flush_period: 1.0         # flush this often; bounds what a SIGKILL loses [s]
    max_queue_mb: 2048.0      # drop (and count) new messages while the write queue holds more [MB]
    warn_lag: 1.0             # diagnostics WARN when a message waits longer than this [s]

/**/player:
  ros__parameters:
    bag: ''                   # bag directory (or give it as the first argument: player BAG)
    rate: 1.0                 # playback speed factor
    loop: false               # start over at the end
    start_offset: 0.0         # skip this much of the beginning [s]
    # topics: [/particles/segments]  # play only these recorded names (unset: all topics)
    wait_for_subscribers: 0   # wait for this many subscribers on every volatile topic first
