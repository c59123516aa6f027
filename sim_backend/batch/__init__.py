"""Many worlds of one arena stepped together in arrays, for RL training and sweeps.

`BatchWorld(arena, n)` holds N robots in one arena: its physics is a model of its own
(`physics`: pymunk steps one space at a time and cannot batch), equal to the single `World`'s
in free motion and resolving contacts by projection; its sensors are the single World's own
functions and kernels applied to every world (`sensing`), the same readings for the same pose.
"""

from sim_backend.batch.world import BatchWorld

__all__ = ["BatchWorld"]
