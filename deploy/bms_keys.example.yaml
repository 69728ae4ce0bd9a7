# SafeGuard BMS key file: sender id -> HMAC-SHA256 key, hex (16 to 64 bytes). An EXAMPLE:
# these keys are public, never use them. Make real ones on an admin machine with
#   python -m shared.signing keygen --out bms_keys.yaml g1_0 g1_1 g1_2 op_ada
# The BMS (fleet.sim --bms-keys, or the site's BMS gateway) gets this whole file; each robot
# gets a file with its own key alone (python -m shared.signing extract bms_keys.yaml g1_0
# --out g1_0.yaml), installed mode 0600 (owner safeguard) as /etc/safeguard/bms_key.yaml.
keys:
  g1_0: 9c2f4e7a1b3d5f60718293a4b5c6d7e8f90112233445566778899aabbccddeef
  g1_1: 1f2e3d4c5b6a79880716253443526170819fa0b1c2d3e4f5061728394a5b6c7d
  g1_2: 5a4b3c2d1e0f9e8d7c6b5a49382716050f1e2d3c4b5a69788796a5b4c3d2e1f0
  op_ada: 0b1c2d3e4f5a69788796a5b4c3d2e1f00112233445566778899aabbccddeeff0
