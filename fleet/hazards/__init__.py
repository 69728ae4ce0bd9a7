"""Hazards the robots can see: fires with smoke, pipe hot spots at stuck valves, people.

Modules: `fire` (stages and heat release), `pipes` (temperature along pipes, valve faults),
`people` (workers and intruders walking free floor), `render` (the pre-allocated mocap
bodies), `manager` (`Hazards`: schedule, control methods, geom temperatures).
"""
