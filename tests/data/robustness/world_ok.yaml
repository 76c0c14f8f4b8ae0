name: box
bounds: [0, 0, 4, 4]
resolution: 0.1
static:
  - {name: wall-s, polygon: [[0, 0], [4, 0], [4, 0.1], [0, 0.1]]}
  - {name: wall-n, polygon: [[0, 3.9], [4, 3.9], [4, 4], [0, 4]]}
robot: {route: [[1, 1], [3, 1], [3, 3]], speed: 0.8}
laser: {beams: 36, max_range: 8, rate_hz: 5}
sessions: [{name: s1, start: "08:00"}, {name: s2, start: "09:00"}]
