# Parameters of the tracking graph (standard ROS 2 params file).
# Every parameter, its unit and range: docs/parameters.md.
# The quantities several nodes need (the mode, ts, the tip frame, the tip path, the arm, the
# motor models) are declared once, under /**: resonant-ctrl run refuses a file or a -p that
# gives two nodes different values. The node sections apply to the graph in any namespace
# (resonant-ctrl run --namespace arm1).
/**:
  ros__parameters:
    mode: lockstep            # lockstep | realtime
    ts: 0.001                 # s: the sample time of the motors, controllers and references
    frame_id: base_link       # frame of the tip points
    path:                     # the tip reference (trajectory; motor_sim for the start pose)
      kind: ellipse           # ellipse (paper) | plane_ellipse | circle | lemniscate |
                              #   rounded_rectangle | lissajous (docs/paths.md)
      center: [0.0, 0.5, 0.2] # m, base frame (of every path.kind); the ellipse: plane z = 0.2
      yaw: 0.0                # rad, about the path's normal
      speed: 0.2              # m/s along the curve (paper); speed.law cosine: its mean level
      start_phase: 0.0        # rad
      normal: [0.0, 0.0, 1.0] # plane of every kind but ellipse (horizontal)
      circle: {radius: 0.1}
      lemniscate: {half_length: 0.2}
      rounded_rectangle: {length: 0.3, width: 0.2, corner_radius: 0.05}
      lissajous: {a: 0.2, b: 0.1, phase: 0.0}
    ellipse:                  # path.kind ellipse and plane_ellipse
      semi_major: 0.2         # m  (paper)
      semi_minor: 0.1         # m  (paper)
    speed:
      law: constant           # constant | cosine: v = path.speed (1 + amplitude cos(2 pi
      amplitude: 0.3          #   harmonic s / perimeter))
      harmonic: 1
    arm:                      # 3-joint anthropomorphic arm (ik; motor_sim for the start pose)
      base_height: 0.3        # m
      upper_arm: 0.4          # m
      forearm: 0.4            # m
      lower_limits: [-2.9, -1.6, -2.6]
      upper_limits: [2.9, 1.6, 2.6]
      elbow: up
    joint1: {K: 22.515, T: 0.0056409, gear_ratio: 185.0}   # paper, eq. (4)
    joint2: {K: 22.515, T: 0.0056409, gear_ratio: 632.0}
    joint3: {K: 22.515, T: 0.0056409, gear_ratio: 140.0}

controller:
  ros__parameters:
    joint1: {lambda: 0.056409, voltage_limit: 24.0}        # lambda = 10 T (paper)
    joint2: {lambda: 0.056409, voltage_limit: 24.0}
    joint3: {lambda: 0.056409, voltage_limit: 24.0}
    omega0: 0.0               # rad/s; 0 = from /trajectory/omega0
    method: tustin_prewarp
    harmonics: 1              # resonant pairs at k omega0, k = 1..H (1 = paper, max 2)
    anti_windup: back_calculation
    diagnostics_period: 1.0   # s

motor_sim:
  ros__parameters:
    dynamics: linear          # linear = the paper's motors; mujoco = the rigid arm (rigid.*)
    voltage_limit: 24.0
    duration: 0.0             # s of simulated time; resonant-ctrl run sets it from --loops
    timeout: 10.0
    wait_for_subscribers: 2   # controller and ik; resonant-ctrl run adds the logger
