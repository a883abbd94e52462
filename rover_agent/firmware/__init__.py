"""The rover's Arduino firmware, as C source (see PROTOCOL.md); shipped with the package so
that a Raspberry Pi with the daemon installed can build and flash it:
`make -C "$(python -c 'import rover_agent.firmware as f; print(f.DIRECTORY)')" flash`."""

from pathlib import Path

DIRECTORY = Path(__file__).resolve().parent
