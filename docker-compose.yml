# vergecal in a container: the service on the simulated rig by default.
#   docker compose up --build      then open http://127.0.0.1:8000
# The data directory (database, calibration images, exports) lives in the named volume below.
services:
  vergecal:
    build: .
    image: vergecal:latest
    command: ["vergecal", "serve", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "127.0.0.1:8000:8000"   # dashboard and API (the viser 3D viewer's port joins with it)
    environment:
      VERGECAL_DATA_DIR: /data
      # Real hardware instead of the simulated rig (see docs/cameras.md and docs/serial.md):
      # VERGECAL_CAMERAS: "v4l2://0,1"
      # VERGECAL_SERIAL: "serial:///dev/ttyUSB0?baud=115200"
    volumes:
      - vergecal-data:/data
    # devices:                      # pass the rig's controller and cameras through
    #   - /dev/ttyUSB0:/dev/ttyUSB0
    #   - /dev/video0:/dev/video0
    #   - /dev/video2:/dev/video2
    restart: unless-stopped

volumes:
  vergecal-data:
