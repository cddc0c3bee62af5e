"""The gateway daemon: camera streams to safe drive-by-wire commands. Never imports torch."""
