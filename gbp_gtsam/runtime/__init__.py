"""Robots as separate nodes: each robot its own planner, messages over a transport.

* :mod:`.robot`: one robot's horizon graph and passes (:class:`~.robot.RobotPlanner`);
* :mod:`.local`: the coordinator's side of a timestep (:class:`~.local.CoordinatedGBP`, a
  timestep solver) and the in-memory per-robot runtime (:class:`~.local.PerRobotGBP`,
  :func:`~.local.per_robot_simulator`);
* :mod:`.network`: the Zenoh runtime (:class:`~.network.ZenohGBP`,
  :func:`~.network.networked_simulator`, the launcher), :mod:`.worker`: the worker
  processes, :mod:`.wire`: the wire format;
* :mod:`.scenario`: ``gbp-gtsam run SCENARIO --runtime zenoh``.

See docs/runtime.md. Zenoh (``pip install 'gbp_gtsam[zenoh]'``) is imported only when a
networked run starts.
"""
