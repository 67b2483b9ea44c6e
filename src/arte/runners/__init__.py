"""The loops that run ARTE: above the pipeline and the planner, below the studies, the ROS node
and the commands.

- `observer`: `Observer`, the one observer type of a loop (start, each cycle, end);
- `drive`: `Drive`, ARTE's costmap joined to the planner: each new local costmap fused into the
  global costmap, RRTx's plan and MPPI's command for a pose and a time (the episode and the
  ROS node both plan through it);
- `episode`: one start-to-goal run in the simulator (`navigate`, `run_navigation`);
- `bag` and `bag_run`: ARTE over a recorded bag (`arte bag process`);
- `tour`: the scripted tours (pure pursuit along a route, backing up when wedged);
- `record`: a simulator run written as a bag; `soak`: the long-run memory check;
- `samples`: the sample-set cache the studies share (the offline tour's samples, collected
  once).

Import the modules themselves: this package imports none of them.
"""
