# The built-in parking lot of 'dyngrid simulate parking-lot' as a world file.
name: parking-lot
bounds: [-0.5, -0.5, 37.5, 46.5]
resolution: 0.1
static:
- name: building
  polygon:
  - [-0.4, 12.0]
  - [0.0, 12.0]
  - [0.0, 34.0]
  - [-0.4, 34.0]
- name: canopy-post-s
  circle:
    center: [0.8, 21.5]
    radius: 0.12
- name: canopy-post-n
  circle:
    center: [0.8, 24.5]
    radius: 0.12
- name: fence-south
  posts:
    points:
    - [6.6, -0.25]
    - [37.2, -0.25]
    spacing: 2.55
    radius: 0.04
- name: fence-west
  posts:
    points:
    - [-0.25, 1.0]
    - [-0.25, 11.8]
    spacing: 1.8
    radius: 0.04
- name: bollard-w
  circle:
    center: [0.3, -0.25]
    radius: 0.1
- name: bollard-e
  circle:
    center: [6.0, -0.25]
    radius: 0.1
- name: ticket-machine
  rectangle:
    center: [1.0, 6.0]
    size: [0.5, 0.7]
    yaw: 0.0
- name: lamp-1
  circle:
    center: [6.2, 15.35]
    radius: 0.15
- name: lamp-2
  circle:
    center: [6.2, 30.6]
    radius: 0.15
- name: lamp-3
  circle:
    center: [36.85, 15.35]
    radius: 0.15
- name: lamp-4
  circle:
    center: [36.85, 30.6]
    radius: 0.15
- name: lamp-5
  circle:
    center: [12.0, 46.2]
    radius: 0.15
- name: lamp-6
  circle:
    center: [30.0, 46.2]
    radius: 0.15
- name: tree-1
  circle:
    center: [37.05, 3.0]
    radius: 0.35
- name: tree-2
  circle:
    center: [37.05, 8.5]
    radius: 0.35
- name: tree-3
  circle:
    center: [37.05, 24.0]
    radius: 0.35
- name: tree-4
  circle:
    center: [37.05, 39.5]
    radius: 0.35
- name: tree-5
  circle:
    center: [1.4, 44.8]
    radius: 0.35
laser: {beams: 180, fov_deg: 180.0, max_range: 30.0, sigma: 0.02, p_dropout: 0.005, p_spurious: 0.002, rate_hz: 5.0}
odometry: {trans_scale_error: 0.01, rot_scale_error: 0.005, drift_per_m: 0.0005}
robot: {speed: 0.75, turn_rate: 0.8}
sessions:
- {name: s01_0700, start: '07:00'}
- {name: s02_0800, start: '08:00'}
- {name: s03_0900, start: '09:00'}
- {name: s04_1000, start: '10:00'}
- {name: s05_1100, start: '11:00'}
- {name: s06_1200, start: '12:00'}
- {name: s07_1300, start: '13:00'}
- {name: s08_1400, start: '14:00'}
- {name: s09_1500, start: '15:00'}
- {name: s10_1600, start: '16:00'}
- {name: s11_1700, start: '17:00'}
- {name: s12_1800, start: '18:00'}
parking:
  rows:
  - name: A
    origin: [6.5, 0.1]
    count: 12
    pitch: 2.5
    depth: 5.0
  - name: B
    origin: [6.5, 10.35]
    count: 12
    pitch: 2.5
    depth: 5.0
  - name: C
    origin: [6.5, 15.35]
    count: 12
    pitch: 2.5
    depth: 5.0
  - name: D
    origin: [6.5, 25.6]
    count: 12
    pitch: 2.5
    depth: 5.0
  - name: E
    origin: [6.5, 30.6]
    count: 12
    pitch: 2.5
    depth: 5.0
  - name: F
    origin: [6.5, 40.85]
    count: 12
    pitch: 2.5
    depth: 5.0
  entrance: [3.5, 0.0]
  connector:
  - [3.5, 1.5]
  - [3.5, 44.5]
  lanes:
  - - [3.5, 7.725]
    - [35.5, 7.725]
  - - [3.5, 22.975]
    - [35.5, 22.975]
  - - [3.5, 38.225]
    - [35.5, 38.225]
  places:
  - [3.5, 2.5]
  - [3.5, 23.0]
  - [3.5, 43.5]
  doors:
  - [0.4, 23.0]
  - [3.5, -0.3]
  session_duration: 180.0
  speed_range: [0.6, 0.9]
  pedestrians: [2, 4]
  driving_car_probability: 0.5
  process:
    night_fraction: 0.05
    arrival_rates:
    - [0.0, 0.0]
    - [6.0, 1.0]
    - [7.0, 5.0]
    - [8.0, 40.0]
    - [9.5, 8.0]
    - [11.0, 5.0]
    - [12.0, 12.0]
    - [14.0, 4.0]
    - [16.0, 2.0]
    - [18.0, 1.0]
    - [20.0, 0.0]
    entrance_scale: 8.0
    commuter_before_10: 0.85
    commuter_after_10: 0.3
    leave_mean: 17.3
    leave_sd: 0.9
    leave_min: 16.0
    visit_median: 1.2
    visit_sigma: 0.6
    visit_min: 0.25
    width: [1.6, 2.0]
    length: [3.6, 5.2]
    lateral_jitter: 0.2
    longitudinal_jitter: 0.25
    heading_jitter_deg: 3.0
