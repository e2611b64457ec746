"""The phases of a flight, in order: connect, preflight, climb, mission, end; abort when anything goes wrong."""
