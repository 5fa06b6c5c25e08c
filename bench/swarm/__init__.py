"""The swarm benchmark (``bench/bench_swarm.py``): N agent processes, the tracker at 30 Hz.

For each swarm size N the benchmark runs the real processes through the launcher's
Python API (:class:`deploy.launcher.Launcher`, exactly what ``anicov run`` does: recorder,
N agents, tracker, world, each a separate OS process) on a generated scenario at a FIXED
robot density (:mod:`.scenario`): the region is a square of area ``N / density`` (10 x 10
m for 60 robots at 0.6 robots/m^2), the pose tiles have a fixed side, robots start at
seeded uniform random positions over the whole region, single integrators, uniform
density, tracker noise off, ``time_scale = 1``, the agents at ``--control-rate`` (default
12 Hz: the target is >= 10 Hz, and at 20 Hz this 2-core machine saturates at N = 60) with
the status rate and pose queue of the scenario defaults (statuses at 5 Hz and on every
change of neighbours or flags; one pose frame kept per tile).

An agent takes its poses at its control ticks (:mod:`agents.node`): each pose-tile
subscription is a Zenoh ring of ``pose_queue_frames`` samples (one by default), filled by
Zenoh's threads without Python; each tick takes what waits there (so at most one sample
per tile per tick), decodes it into the pose book and counts the frames the ring
overwrote unseen as superseded.

The benchmark process hosts the Zenoh router and runs the launcher in a child process
pointed at it (:mod:`.run`), so the measuring process holds nothing but the router,
three subscribers and a liveliness one (:mod:`.capture`). A few agents per run
(``--listen-all``, robots 0, 1, ...) get ``listen_all_tiles = true`` in their config:
they subscribe to every pose tile, the unscoped alternative, side by side with the
scoped agents of the same run. They are reported apart.

What is measured, over a fixed window of wall time after a warm-up (both counted from the
first pose frame the benchmark receives, i.e. from the world's start):

- control rate of an agent: its commands received on ``cmd/{i}`` in the window / window;
- frame-to-command latency: for each command of the window, ``t_cmd - t_frame``, where
  ``t_cmd`` is when the benchmark received the command and ``t_frame`` when it received
  the pose tile that carried that robot in the frame with exposure ``pose_stamp_s`` (the
  frame the command was computed from). Both are ``time.monotonic()`` in this process,
  taken first thing in the Zenoh callback, so no sim/wall clock mix: the latency is
  "tracker publish -> command delivered" up to the difference between the router's two
  deliveries of that tile (to the agent and to the benchmark, both via the same router on
  loopback). It includes the wait for the agent's next control tick (up to one period);
- CPU and memory of every agent process, found by its command line, the same for the
  world, tracker, recorder, launcher and this process, and the CPU of each agent's
  threads by thread name (:mod:`.procfs`: where the time goes: main thread = control
  ticks, i.e. taking and decoding the poses, deciding, publishing; Zenoh threads =
  transport, filling the rings, the rare liveliness callbacks);
- inbound traffic of an agent, as it counted it in its statuses (:mod:`.capture`): every
  sample Zenoh delivered to it (``rx_msgs_per_s``), the pose samples delivered
  (``_poses``: taken + superseded) and those it decoded (``_taken``).

Besides the processes, load-independent figures:

- the tile model (:mod:`.model`): each agent's own core asked which tiles it needs at the
  converged configuration, for the run sizes and larger ones no machine here can run as
  processes (``--model-sizes``); times the camera rate, that is the pose traffic
  delivered to it when the pipeline keeps up;
- the replay (:mod:`.replay`): at ``--profile-sizes``, the median-CPU scoped agent's real
  node (:class:`agents.node.AgentNode`) on a fake session fed the pose samples of the
  window as its rings would hold them, timed in thread CPU time (decode, pose book,
  decision, publishing, the rest of the tick) and under cProfile;
- the demand estimate (:func:`.report.demand`): those costs times the model's taken
  samples (tiles x min(camera rate, control rate)) and ticks, plus the rest of the
  measured CPU per delivered sample: the CPU the agents would need at full rate.

The machine is shared: before each run the benchmark waits (``--quiet``) for the other
load to drop, and it reports the CPU used outside the run during every window. A run whose
tracker stream fell below 95 % of the camera rate (or whose world clock fell behind) is
marked as behind: its figures measure an overloaded machine.

Targets (:mod:`.report`): at N = 60 every agent >= 10 Hz, p99 latency <= 100 ms,
RSS <= 60 MB per agent, and inbound traffic per agent that does not grow with N at fixed
density.
"""
