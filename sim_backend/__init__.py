"""The simulator: a pymunk world with faithful sensors and a camera, arenas as data files.

`World` (sim_backend.world) is the API the firmware and the in-process drivers use;
`load_arena` (sim_backend.arena) reads a shipped arena or a user's file.
"""

from sim_backend.arena import Arena, ArenaError, load_arena
from sim_backend.world import World, WorldState

__all__ = ["Arena", "ArenaError", "World", "WorldState", "load_arena"]
