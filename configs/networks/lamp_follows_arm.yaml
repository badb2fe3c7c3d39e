# The lamp follows the arm (docs/networks.md): while the arm reaches for its target, the lamp's
# head tracks the arm's tool, 10 cm above it; when the arm stops reaching, or goes silent, the
# lamp holds.  Check it as one network:  motiond check lamp_follows_arm
# Run it (two daemons on one machine):    motiond --config arm --sim --network lamp_follows_arm
#                                         motiond --config luxo --sim --network lamp_follows_arm
network:
  name: lamp-follows-arm
  description: the lamp's head follows the arm's tool while the arm reaches
  key_env: MOTIOND_NETWORK_KEY          # the HMAC key of links and heartbeats (unset: loopback only)
  peer_lost: 0.5 s                      # a peer silent this long is lost
  rigs:
    arm: {config: ../arm.yaml, zenoh: tcp/127.0.0.1:7447}   # the key is the rig config's name:;
    #   zenoh: where its daemon listens (unless its config has api.zenoh), the others connect
    # the lamp stands 35 cm in front of the arm, facing it: its head, 10 cm above the arm's
    # tool, reaches every point of the arm's reach and of its line, circle and pick with 5 cm to
    # spare around the reach (tests/daemon/test_frame_stream.py); the arm's home is out of reach
    luxo: {config: ../luxo.yaml, base: {xyz: [0.35, 0.0, 0.0], rpy: [0, 0, 180 deg]},
           zenoh: tcp/127.0.0.1:7448}
  links:
    - {from: arm.reaching, to: luxo.arm_reaching, capacity: 2}   # start (every 0.5 s) / stop
  streams:
    - {from: arm.tool, to: luxo.arm_tool, offset: [0, 0, 0.10], rate: 20 Hz}
