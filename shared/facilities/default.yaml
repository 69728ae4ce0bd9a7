# The default plant: a 60 m x 40 m dark factory after the SafeGuard ASF paper.
# Production floor (CNC machines, conveyors) in the south-west, an overhead pipe rack with
# thermal oil, steam and compressed air across the middle, chemical storage (tanks, manifolds)
# in the north-east, an electrical room in the south-east, and two restricted rooms.
name: default
bounds: {xmin: 0, ymin: 0, xmax: 60, ymax: 40}
wall_height: 4.0

walls:
  - {id: wall_south, from: [0, 0], to: [60, 0]}
  - {id: wall_north, from: [0, 40], to: [60, 40]}
  - {id: wall_west, from: [0, 0], to: [0, 40]}
  - {id: wall_east, from: [60, 0], to: [60, 40]}
  # Chemical storage: door in its west wall at y 31-33 and its south wall at x 50-52.
  - {id: chem_west_a, from: [44, 26], to: [44, 31]}
  - {id: chem_west_b, from: [44, 33], to: [44, 40]}
  - {id: chem_south_a, from: [44, 26], to: [50, 26]}
  - {id: chem_south_b, from: [52, 26], to: [60, 26]}
  # Electrical room: door in its west wall at y 5-7.
  - {id: elec_west_a, from: [44, 0], to: [44, 5]}
  - {id: elec_west_b, from: [44, 7], to: [44, 12]}
  - {id: elec_north, from: [44, 12], to: [60, 12]}
  # Quality lab: door in its west wall at y 34-36.
  - {id: lab_west_a, from: [30, 32], to: [30, 34]}
  - {id: lab_west_b, from: [30, 36], to: [30, 40]}
  - {id: lab_south, from: [30, 32], to: [42, 32]}
  - {id: lab_east, from: [42, 32], to: [42, 40]}
  # Server room: door in its south wall at x 5-7.
  - {id: server_south_a, from: [0, 33], to: [5, 33]}
  - {id: server_south_b, from: [7, 33], to: [10, 33]}
  - {id: server_east, from: [10, 33], to: [10, 40]}

zones:
  - {id: production_floor, kind: production, polygon: [[0, 0], [44, 0], [44, 25], [0, 25]]}
  - {id: pipe_rack_aisle, kind: production, polygon: [[0, 25], [44, 25], [44, 32], [0, 32]]}
  - id: chemical_storage
    kind: chemical_storage
    polygon: [[44, 26], [60, 26], [60, 40], [44, 40]]
    access: {roles: [chemical_operator, safety_officer], hours: [6, 22]}
  - id: electrical_room
    kind: electrical
    polygon: [[44, 0], [60, 0], [60, 12], [44, 12]]
    access: {roles: [electrician, safety_officer], hours: [0, 24]}
  - id: quality_lab
    kind: restricted
    polygon: [[30, 32], [42, 32], [42, 40], [30, 40]]
    access: {roles: [quality_engineer], hours: [7, 19]}
  - id: server_room
    kind: restricted
    polygon: [[0, 33], [10, 33], [10, 40], [0, 40]]
    access: {roles: [it_admin], hours: [0, 24]}
  - {id: dock_bay, kind: dock, polygon: [[44, 12], [60, 12], [60, 26], [44, 26]]}

equipment:
  # Production floor: two rows of CNC machines with a conveyor line between them.
  - {id: cnc_01, kind: cnc_machine, center: [6, 8], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_a, nominal_temp: 38}
  - {id: cnc_02, kind: cnc_machine, center: [13, 8], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_a, nominal_temp: 38}
  - {id: cnc_03, kind: cnc_machine, center: [20, 8], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_a, nominal_temp: 38}
  - {id: cnc_04, kind: cnc_machine, center: [27, 8], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_a, nominal_temp: 38}
  - {id: cnc_05, kind: cnc_machine, center: [6, 17], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_b, nominal_temp: 38}
  - {id: cnc_06, kind: cnc_machine, center: [13, 17], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_b, nominal_temp: 38}
  - {id: cnc_07, kind: cnc_machine, center: [20, 17], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_b, nominal_temp: 38}
  - {id: cnc_08, kind: cnc_machine, center: [27, 17], size: [3, 2, 2.2], zone: production_floor, circuit: circuit_cnc_b, nominal_temp: 38}
  - {id: conveyor_a, kind: conveyor, center: [10, 12.5], size: [12, 0.9, 0.9], zone: production_floor, circuit: circuit_conveyor, nominal_temp: 30}
  - {id: conveyor_b, kind: conveyor, center: [27, 12.5], size: [14, 0.9, 0.9], zone: production_floor, circuit: circuit_conveyor, nominal_temp: 30}
  - {id: press_01, kind: hydraulic_press, center: [37, 8], size: [2.5, 2.5, 3.0], zone: production_floor, circuit: circuit_cnc_a, nominal_temp: 45}
  - {id: compressor_01, kind: air_compressor, center: [37, 19], size: [2, 1.5, 1.6], zone: production_floor, circuit: circuit_utilities, nominal_temp: 55}
  # Pipe rack: columns on the floor, the beam overhead (it does not block walking).
  - {id: rack_col_01, kind: rack_column, center: [4, 27.2], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_col_02, kind: rack_column, center: [14, 27.2], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_col_03, kind: rack_column, center: [24, 27.2], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_col_04, kind: rack_column, center: [34, 27.2], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_col_05, kind: rack_column, center: [4, 29.8], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_col_06, kind: rack_column, center: [14, 29.8], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_col_07, kind: rack_column, center: [24, 29.8], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_col_08, kind: rack_column, center: [34, 29.8], size: [0.3, 0.3, 3.6], zone: pipe_rack_aisle}
  - {id: rack_beam, kind: rack_beam, center: [19, 28.5], size: [32, 3.0, 0.2], elevation: 3.6, zone: pipe_rack_aisle}
  - {id: pump_oil, kind: pump, center: [40, 28.5], size: [1.2, 0.8, 1.0], zone: pipe_rack_aisle, circuit: circuit_utilities, nominal_temp: 60}
  # Chemical storage: three tanks and two manifolds.
  - {id: tank_01, kind: chemical_tank, shape: cylinder, center: [48, 37], size: [2, 2, 3], zone: chemical_storage}
  - {id: tank_02, kind: chemical_tank, shape: cylinder, center: [52, 37], size: [2, 2, 3], zone: chemical_storage}
  - {id: tank_03, kind: chemical_tank, shape: cylinder, center: [56, 37], size: [2, 2, 3], zone: chemical_storage}
  - {id: manifold_01, kind: manifold, center: [50, 30], size: [1.6, 0.6, 1.2], zone: chemical_storage}
  - {id: manifold_02, kind: manifold, center: [56, 30], size: [1.6, 0.6, 1.2], zone: chemical_storage}
  # Electrical room: switchgear along the east wall, a transformer.
  - {id: switchgear_01, kind: switchgear, center: [58.8, 4], size: [0.8, 3, 2.2], zone: electrical_room, circuit: circuit_utilities, nominal_temp: 35}
  - {id: switchgear_02, kind: switchgear, center: [58.8, 9], size: [0.8, 3, 2.2], zone: electrical_room, circuit: circuit_utilities, nominal_temp: 35}
  - {id: transformer_01, kind: transformer, center: [51, 9.5], size: [2.5, 1.6, 2.0], zone: electrical_room, circuit: circuit_utilities, nominal_temp: 60}
  # Restricted rooms.
  - {id: server_rack_01, kind: server_rack, center: [3, 38.5], size: [2.4, 0.8, 2.0], zone: server_room, circuit: circuit_utilities, nominal_temp: 32}
  - {id: lab_bench_01, kind: lab_bench, center: [36, 38.8], size: [6, 0.8, 0.9], zone: quality_lab}
  # Docks area: a parts rack.
  - {id: parts_rack_01, kind: storage_rack, center: [58.5, 19], size: [1, 6, 2.5], zone: dock_bay}

pipes:
  - id: pipe_thermal_oil
    medium: thermal_oil
    points: [[2, 28.0], [42, 28.0]]
    height: 3.4
    diameter: 0.2
    nominal_temp: 65
    valves:
      - {id: valve_oil_01, position: [12, 28.0], setpoint: 0.65}
      - {id: valve_oil_02, position: [30, 28.0], setpoint: 0.65}
  - id: pipe_steam
    medium: steam
    points: [[2, 28.5], [42, 28.5]]
    height: 3.4
    diameter: 0.18
    nominal_temp: 150
    valves:
      - {id: valve_steam_01, position: [20, 28.5], setpoint: 0.5}
  - id: pipe_compressed_air
    medium: compressed_air
    points: [[2, 29.0], [42, 29.0], [42, 20], [37, 20]]
    height: 3.4
    diameter: 0.1
    nominal_temp: 25
    valves:
      - {id: valve_air_01, position: [26, 29.0], setpoint: 0.8}
  - id: pipe_chem_feed
    medium: chemical
    points: [[48, 36], [48, 30], [56, 30], [56, 36]]
    height: 2.2
    diameter: 0.1
    nominal_temp: 22
    valves:
      - {id: valve_chem_01, position: [52, 30], setpoint: 1.0}

checkpoints:
  - {id: cp_prod_sw, position: [3, 3]}
  - {id: cp_prod_s, position: [17, 4.5]}
  - {id: cp_prod_se, position: [34, 3]}
  - {id: cp_conveyor_gap, position: [18.5, 12.5]}
  - {id: cp_prod_nw, position: [3, 21]}
  - {id: cp_prod_n, position: [17, 21]}
  - {id: cp_compressor, position: [34, 21]}
  - {id: cp_rack_west, position: [9, 28.5]}
  - {id: cp_rack_mid, position: [19, 28.5]}
  - {id: cp_rack_east, position: [38, 28.5]}
  - {id: cp_chem_door, position: [47, 32]}
  - {id: cp_chem_tanks, position: [54, 33.5]}
  - {id: cp_elec, position: [48, 6]}
  - {id: cp_switchgear, position: [55, 3]}
  - {id: cp_lab, position: [36, 35]}
  - {id: cp_server, position: [6, 36.5]}
  - {id: cp_dock_bay, position: [52, 19]}

docks:
  - {id: dock_1, position: [46, 15]}
  - {id: dock_2, position: [46, 18]}
  - {id: dock_3, position: [46, 21]}
  - {id: dock_4, position: [49, 15]}
  - {id: dock_5, position: [49, 18]}
  - {id: dock_6, position: [49, 21]}

suppression:
  - {id: sprinklers_production, zone: production_floor, agent: sprinkler}
  - {id: sprinklers_rack, zone: pipe_rack_aisle, agent: sprinkler}
  - {id: foam_chemical, zone: chemical_storage, agent: foam}
  - {id: co2_electrical, zone: electrical_room, agent: co2}

circuits:
  - {id: circuit_cnc_a, equipment: [cnc_01, cnc_02, cnc_03, cnc_04, press_01]}
  - {id: circuit_cnc_b, equipment: [cnc_05, cnc_06, cnc_07, cnc_08]}
  - {id: circuit_conveyor, equipment: [conveyor_a, conveyor_b]}
  - {id: circuit_utilities, equipment: [compressor_01, pump_oil, switchgear_01, switchgear_02, transformer_01, server_rack_01]}
