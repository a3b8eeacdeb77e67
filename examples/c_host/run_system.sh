#!/usr/bin/env bash
# Build the C importer system_host.c and run the whole WC experiment through the container FMU:
#   examples/c_host/run_system.sh [build/SledgeOnSnow.fmu [STOP_TIME [STEP]]]
#   (STOP_TIME: s, default 9.6, the model description's stopTime; STEP: the communication step,
#    s, default 0.01, a whole number of the container's 5e-5 s steps)
# Progress on stderr; on stdout the end point ("end t=... track.x=... track.y=...
# track.length=... speed=... wall_s=...") and "libpython in this process: no|yes".
# A plain C process: no LD_PRELOAD, no Python (every FMU inside the containers is native C). It
# runs SledgeOnSnowSchedule.fmu (the S-turn) alike.
exec "$(dirname "$0")/run.sh" --system "$@"
