# Full local rehearsal: the HTTP planning service, a simulated UR3 (URSim) and the executor,
# which plans in-process (the same loop as the twin) and drives URSim over RTDE.
#   export SHEEPDOG_API_KEY=$(openssl rand -hex 16)
#   docker compose -f docker/compose.yaml up --build
# URSim's PolyScope is at http://localhost:6080/vnc.html (power the arm on, release brakes).
# The executor drives the URSim arm live, with frames replayed from docker/frames/ (see
# docker/cell.ursim.toml); replace the config to drive a real cell.
name: sheepdog

services:
  service:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      target: service
    environment:
      SHEEPDOG_API_KEY: ${SHEEPDOG_API_KEY:?set SHEEPDOG_API_KEY}
      SHEEPDOG_WORKERS: "2"
    ports:
      - "127.0.0.1:8000:8000"
    restart: unless-stopped

  ursim:
    image: universalrobots/ursim_cb3
    environment:
      ROBOT_MODEL: UR3
    ports:
      - "127.0.0.1:6080:6080"   # web VNC of PolyScope
      - "127.0.0.1:29999:29999" # dashboard server
      - "127.0.0.1:30004:30004" # RTDE
    restart: unless-stopped

  executor:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      target: executor
    depends_on:
      ursim:
        condition: service_started
    volumes:
      - ./cell.ursim.toml:/etc/sheepdog/cell.toml:ro
      - ./frames:/data/frames:ro
    command: ["sheepdog", "robot", "--config", "/etc/sheepdog/cell.toml", "--live", "--cycles", "1"]
    restart: "no"
