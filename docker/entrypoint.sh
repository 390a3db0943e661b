#!/bin/sh
# Container entry point for the Fleetcast images.
#
#   docker run IMAGE                              -> the image's CMD (fleetcast serve ...)
#   docker run IMAGE fleetcast worker --queues cpu
#   docker run IMAGE worker --queues cpu          -> same: a bare verb/option gets "fleetcast" prepended
#   docker run IMAGE sh                           -> anything else runs as-is
#
# It only rewrites the arguments and then execs, so the process it starts gets the
# container's signals directly (compose runs it under `init: true` for reaping).
set -eu

case "${1:-}" in
  -*|migrate|serve|worker|keys|demo)
    set -- fleetcast "$@"
    ;;
esac

exec "$@"
