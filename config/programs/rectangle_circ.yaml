# A horizontal loop from the IRB 120's start configuration: two LINs, a CIRC bulging outward and a LIN back,
# every corner blended with 20 mm (planning/program.py describes the format; m, rad, m/s).
start: [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]
items:
  - {type: LIN, offset: [0.0, 0.15, 0.0], speed: 0.25, blend_radius: 0.02}
  - {type: LIN, offset: [-0.12, 0.0, 0.0], speed: 0.25, blend_radius: 0.02}
  - {type: CIRC, offset: [0.0, -0.15, 0.0], interim_offset: [-0.04, -0.075, 0.0], speed: 0.25, blend_radius: 0.02}
  - {type: LIN, offset: [0.12, 0.0, 0.0], speed: 0.25, blend_radius: 0.0}
