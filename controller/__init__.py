"""Control loop, behaviours, learning (rl/, efsm/), planner, telemetry and the CLI."""
