"""Prints what hil-bench handed it (one VAR=value line per HIL_ variable) to the file named by its
first argument, then joins the run and answers zero."""

import os
import sys

import pendulum_hil as ph

with open(sys.argv[1], "w") as out:
    for key in sorted(k for k in os.environ if k.startswith("HIL_")):
        out.write(f"{key}={os.environ[key]}\n")
with ph.connect() as link:
    for s in link.states():
        link.send(s, 0.0)
