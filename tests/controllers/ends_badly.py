"""Answers every sample with zero force, then ends badly after STOP: `--exit N` exits with
status N, `--hang` never exits (it must be killed)."""

import argparse
import os
import time

import pendulum_hil as ph

parser = argparse.ArgumentParser()
parser.add_argument("--exit", type=int)
parser.add_argument("--hang", action="store_true")
args = parser.parse_args()

with ph.connect() as link:
    for s in link.states():
        link.send(s, 0.0)
if args.hang:
    while True:
        time.sleep(1)
os._exit(args.exit if args.exit is not None else 0)
