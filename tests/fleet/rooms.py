"""Small facilities for the simulator's tests."""

WALLED_ROOM = """
name: room
bounds: {xmin: 0, ymin: 0, xmax: 10, ymax: 6}
walls:
  - {id: s, from: [0, 0], to: [10, 0], thickness: 0.2, height: 2.5}
  - {id: n, from: [0, 6], to: [10, 6], thickness: 0.2, height: 2.5}
  - {id: w, from: [0, 0], to: [0, 6], thickness: 0.2, height: 2.5}
  - {id: e, from: [10, 0], to: [10, 6], thickness: 0.2, height: 2.5}
"""
"""A 10 m x 6 m room with 2.5 m walls; a test appends its equipment, zones, checkpoints, docks."""
