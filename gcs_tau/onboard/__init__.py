"""On-board playback: the Lua tau player shipped for ArduPilot and the legs file it reads (docs/onboard.md)."""

from importlib.resources import files

PLAYER_NAME = "tau_player.lua"


def player_source() -> str:
    """The Lua player's text, as shipped in the package (what gets uploaded to a vehicle's scripts folder)."""
    return files(__name__).joinpath(PLAYER_NAME).read_text(encoding="ascii")
