"""The experiment layer: what the CLI, bench/ and the tests run, below the CLI.

One module per capability, each importing what it drives (the simulator, torch, matplotlib)
inside the functions that use it, so that importing a module of this package stays cheap:

- `rigs`: the drivers a behaviour runs on (`build_rig`), random free poses (`free_pose`).
- `rl`: reactive-learning sessions, training, evaluation and the demo's RL report.
- `rl_gym`: the registered Gymnasium environments (`ArenaEnv`, from `gymnasium.make`'s options).
- `rl_baselines`: SB3 DQN / PPO trained on them and any controller evaluated by `rl evaluate`'s
  metrics from its start poses.
- `efsm`: the simulated EFSM rig with its ground truth (`sim_truth`), the robot's agent
  (`robot_agent`), exploration, training and evaluation runs.
- `plan`: planning with the learned EFSM and executing the plan (`plan_run`).
- `demo`: the whole `khepera demo` pipeline.
- `emulator`: the one launcher of `khepera sim` as a subprocess.
- `errors`: `InputError`, `EmulatorError`.

Every expected failure is a `protocol.errors.KheperaError` whose message is one line; the CLI
turns it into `error: <message>` and an exit code.
"""
