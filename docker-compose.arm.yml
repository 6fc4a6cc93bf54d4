# The arm stack: the robosuite Panda (scenarios lift, stack, pick_place_can) instead of the mobile base.
#   docker compose -f docker-compose.yml -f docker-compose.arm.yml up --build
#   SIM_SCENARIO=stack docker compose -f docker-compose.yml -f docker-compose.arm.yml up -d
# As `cerebra up --scenario lift`: no brain by default (the cerebellum alone holds the arm still). To drive it
# with a policy, add the full brain image and point the cerebellum at it:
#   CEREBELLUM_BRAIN_URL=http://brain:8000 VLA_BACKEND=lerobot LEROBOT_POLICY_PATH=/models/my_arm_policy \
#     docker compose -f docker-compose.yml -f docker-compose.gpu.yml -f docker-compose.arm.yml up -d
# The sim image serves both robots (the Dockerfile installs robosuite into it); the page at :8080 shows the
# arm's two cameras and state when the sim serves the arm (deploy/README.md, services/gateway/README.md).
services:
  sim:
    environment:
      SIM_SCENARIO: ${SIM_SCENARIO:-lift}
  brain:
    environment:
      LEROBOT_ROBOT: arm       # the lerobot backend serves the arm's /act shape (7-D actions, two cameras)
      ADVERSARIAL_ROBOT: arm
  cerebellum:
    environment:
      CEREBELLUM_BRAIN_URL: ${CEREBELLUM_BRAIN_URL:-}  # empty: no brain (cerebellum alone)
