# A small warehouse to copy and edit: `dyngrid simulate world maps/warehouse.yaml --out wh`.
# Units: metres, radians; times are seconds since midnight or "HH:MM[:SS]".
# Semi-static objects (pallets) stay put during a session: one is in a session when one of its
# `present` intervals contains the session's start time.  Dynamic objects move along timed paths.
name: warehouse
bounds: [-0.5, -0.5, 30.5, 20.5]     # extent of the maps [m]
resolution: 0.1                      # map cell [m]
static:
  - {name: wall-south, polygon: [[-0.3, -0.3], [30.3, -0.3], [30.3, 0.0], [-0.3, 0.0]]}
  - {name: wall-north, polygon: [[-0.3, 20.0], [30.3, 20.0], [30.3, 20.3], [-0.3, 20.3]]}
  - {name: wall-west, polygon: [[-0.3, 0.0], [0.0, 0.0], [0.0, 20.0], [-0.3, 20.0]]}
  # east wall with a 4 m loading door between y = 8 and y = 12
  - {name: wall-east-1, polygon: [[30.0, 0.0], [30.3, 0.0], [30.3, 8.0], [30.0, 8.0]]}
  - {name: wall-east-2, polygon: [[30.0, 12.0], [30.3, 12.0], [30.3, 20.0], [30.0, 20.0]]}
  - {name: rack-1, rectangle: {center: [10.0, 4.0], size: [14.0, 1.2]}}
  - {name: rack-2, rectangle: {center: [10.0, 10.0], size: [14.0, 1.2]}}
  - {name: rack-3, rectangle: {center: [10.0, 16.0], size: [14.0, 1.2]}}
  - {name: pillar-1, circle: {center: [22.5, 4.0], radius: 0.25}}
  - {name: pillar-2, circle: {center: [22.5, 16.0], radius: 0.25}}
  - {name: office, polygon: [[24.0, 15.0], [29.0, 15.0], [29.0, 19.0], [24.0, 19.0]]}
  - {name: guard-rail, polyline: {points: [[22.0, 1.0], [28.0, 1.0]]}}
semi_static:
  - {name: pallet-1, rectangle: {center: [24.0, 6.0], size: [1.2, 1.0]}, present: [["07:00", "10:30"]]}
  - {name: pallet-2, rectangle: {center: [25.5, 6.0], size: [1.2, 1.0]}, present: [["09:00", "15:00"]]}
  - {name: pallet-3, rectangle: {center: [24.0, 10.0], size: [1.2, 1.0], yaw: 0.3},
     present: [["08:00", "09:30"], ["12:00", "18:00"]]}
  - {name: cart-1, rectangle: {center: [12.0, 8.4], size: [2.0, 0.8]}, present: [["10:00", "13:00"]]}
  - {name: bin-1, circle: {center: [27.0, 3.0], radius: 0.4}, present: [[0, 86400]]}
dynamic:
  - {name: forklift, rectangle: {size: [2.5, 1.2]},
     path: [["11:00:05", 28.0, 10.0], ["11:00:20", 18.0, 10.0], ["11:00:25", 18.0, 7.0], ["11:00:40", 2.0, 7.0]]}
  - {name: worker, circle: {radius: 0.2},
     path: [["08:00:10", 2.0, 13.0], ["08:00:30", 18.0, 13.0], ["08:00:50", 18.0, 18.5]]}
robot:
  speed: 0.7          # [m/s]
  turn_rate: 0.8      # [rad/s]
  route: [[1.5, 1.5], [21.5, 1.5], [21.5, 7.0], [1.5, 7.0], [1.5, 13.0], [21.5, 13.0], [21.5, 18.5],
          [1.5, 18.5]]
laser: {beams: 180, fov_deg: 180, max_range: 30.0, sigma: 0.02, p_dropout: 0.005, p_spurious: 0.002,
        rate_hz: 5.0}
odometry: {trans_scale_error: 0.01, rot_scale_error: 0.005, drift_per_m: 0.0005}
sessions:
  - {name: morning, start: "08:00"}
  - {name: midday, start: "11:00"}
  - {name: afternoon, start: "15:00", route: [[1.5, 1.5], [21.5, 1.5], [21.5, 18.5], [1.5, 18.5]]}
