"""The live web view (issue 16): a page drawing the arena, the robot, its sensors and what the
controller decides, pushed over a WebSocket while a run goes on.

- `state`: what the page is sent (the scene, per-step snapshots, the EFSM panel).
- `hub`: latest-value fan-out from the loop to the pages (the loop never waits).
- `server`: the aiohttp server (page, assets, WebSocket, controls); `ViewError`.
- `sim`: the simulator's side: `PacedClock`, the page's controls, `khepera sim` snapshots.
- `live`: `LiveView`, attached to a `ControlLoop` or a `BranchingAgent`.
- `efsm`: the EFSM hooks (exploration policy, planner, branching points).
- `mqtt`: the page fed from MQTT telemetry (`khepera view --mqtt`).
"""
