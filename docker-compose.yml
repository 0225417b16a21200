# vergecal in a container, on the simulated rig by default (docs/deploy.md):
#   docker compose up --build      then open http://127.0.0.1:8000 and log in as admin
# The first admin's password is printed once in the log (docker compose logs vergecal) unless
# VERGECAL_ADMIN_PASSWORD is set below. The data (database, blobs, the token signing key) lives
# in the named volume vergecal-data, mounted at VERGECAL_DATA_DIR.
services:
  vergecal:
    build: .
    image: vergecal:latest
    command: ["vergecal", "serve", "--host", "0.0.0.0"]
    ports:
      # the dashboard and API; the 3D viewer (viser). Drop "127.0.0.1:" to reach them from the
      # network (a surface station's laptop).
      - "127.0.0.1:8000:8000"
      - "127.0.0.1:8080:8080"
    environment:
      VERGECAL_DATA_DIR: /data
      # the simulated rig: both cameras render the tank scene in water, the firmware simulator
      # answers on a pseudo-terminal (the defaults, written out)
      VERGECAL_CAMERAS: "sim://?target=scene&medium=water&scale=0.5&fps=5"
      VERGECAL_SERIAL: "sim"
      VERGECAL_MEDIUM: water
      # VERGECAL_ADMIN_PASSWORD: "change-me-now"
      #
      # A real rig instead (config/real-rig.env explains each line, docs/cameras.md the camera
      # URLs, docs/serial.md the controller): comment out the two sim lines above, then
      # VERGECAL_CAMERAS: "v4l2://0,1?fourcc=MJPG&width=1280&height=960"
      # VERGECAL_SERIAL: "serial:///dev/ttyUSB0?baud=115200"
      # VERGECAL_RIG: tank-rig
      # VERGECAL_DEG_PER_STEP: "5.625"
      # and the devices and groups below. Try them once first:
      #   docker compose run --rm vergecal vergecal serve --check
      #
      # A shared PostgreSQL store (the "db" service below; the blobs stay in /data):
      # VERGECAL_DATABASE_URL: "postgresql+psycopg://vergecal:vergecal@db/vergecal"
      # VERGECAL_SECRET_KEY: "at least 32 random bytes, the same for every service"
    volumes:
      - vergecal-data:/data
    # The rig's controller (the Arduino Nano) and its two USB cameras, passed through:
    # devices:
    #   - /dev/ttyUSB0:/dev/ttyUSB0
    #   - /dev/video0:/dev/video0
    #   - /dev/video1:/dev/video1
    # group_add:            # the host's groups that own those devices (ls -l /dev/ttyUSB0)
    #   - dialout
    #   - video
    # depends_on: [db]
    restart: unless-stopped

  # db:
  #   image: postgres:16-bookworm
  #   environment:
  #     POSTGRES_USER: vergecal
  #     POSTGRES_PASSWORD: vergecal
  #     POSTGRES_DB: vergecal
  #   volumes:
  #     - vergecal-db:/var/lib/postgresql/data
  #   restart: unless-stopped

volumes:
  vergecal-data:
  # vergecal-db:
