"""ROS 2 nodes of tether_planner (thin: parameters, services and topics around the core)."""

import os
import sys

# The nodes are long-lived and answer signals, parameter changes and setpoint timers while a
# plan runs in another thread, so their kernels must release the GIL: numba's dispatchers do
# (nogil), the ahead-of-time extension cannot (tether_planner.compiled). Their 0.4-s start-up
# cost is paid once, in the node's warm-up. Only when this package is imported before the
# kernels choose (a node's console script, the demo); a process that already planned (a test)
# keeps its choice.
if "tether_planner.compiled" not in sys.modules:
    os.environ.setdefault("TETHER_PLANNER_KERNELS", "jit")
