#!/usr/bin/env python3
"""Replay an epgsim closed loop in SUMO (written by `epgsim run --export-sumo DIR`).

    python replay.py                      # headless, with plain sumo
    python replay.py --gui                # in sumo-gui, the view following the ego (red)
    python replay.py --selector cv        # another selector's closed loop (ego_<selector>.csv)
    python replay.py --end 130 -- --fcd-output fcd.xml   # options after -- go to SUMO

The traffic is the exported scenario's (the same network, departures, seed and options as the
run); the ego is placed every step with moveToXY along the path that the selector's closed loop
drove, as epgsim's SUMO backend places it. At the ego's insertion, the vehicles of its lane near
its start that the run had taken out to make room are taken out too. Needs SUMO's Python
packages traci and sumolib (pip install eclipse-sumo, or SUMO_HOME/tools on the path).
"""

import argparse
import csv
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def _import_sumo():
    try:
        import sumolib
        import traci
    except ImportError:
        tools = os.path.join(os.environ.get("SUMO_HOME", ""), "tools")
        if not os.path.isdir(tools):
            sys.exit("replay.py needs SUMO's traci and sumolib: pip install eclipse-sumo, or set SUMO_HOME")
        sys.path.append(tools)
        import sumolib
        import traci
    return traci, sumolib


def _make_room(traci, info, step_s):
    """Take out the vehicles of the ego's lane near its start that the run did not have."""
    keep = set(info["present_at_insertion"])
    y0, half = info["ego_lane_y_m"], info["lane_width_m"] / 2.0
    for vid in traci.vehicle.getIDList():
        fx, fy = traci.vehicle.getPosition(vid)
        length, v = traci.vehicle.getLength(vid), traci.vehicle.getSpeed(vid)
        centre_x = fx - length / 2.0 + v * step_s
        if abs(fy - y0) < half and abs(centre_x - info["ego_start_x_m"]) < info["make_room_m"] and vid not in keep:
            traci.vehicle.remove(vid)


def main(argv=None):
    with open(os.path.join(HERE, "replay.json")) as f:
        info = json.load(f)
    p = argparse.ArgumentParser(description="Replay an epgsim closed loop in SUMO.")
    p.add_argument("--gui", action="store_true", help="sumo-gui instead of sumo")
    p.add_argument("--selector", default=info["default_selector"], choices=info["selectors"],
                   help="whose closed loop (default: %(default)s)")
    p.add_argument("--end", type=float, default=None, help="stop at this SUMO time [s] (default: the path's end)")
    p.add_argument("sumo_options", nargs="*", help="more SUMO options, after --")
    args = p.parse_args(argv)
    traci, sumolib = _import_sumo()
    with open(os.path.join(HERE, f"ego_{args.selector}.csv")) as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    step_s = rows[1]["time_s"] - rows[0]["time_s"] if len(rows) > 1 else 0.2
    end = args.end if args.end is not None else rows[-1]["time_s"] + step_s
    cmd = [sumolib.checkBinary("sumo-gui" if args.gui else "sumo"), "-c", os.path.join(HERE, info["config"]),
           "--route-files", ",".join(os.path.join(HERE, r) for r in info["route_files"]),  # without the keep ego
           "--end", f"{end:g}", *args.sumo_options]
    if args.gui:
        cmd += ["--start", "--delay", str(int(step_s * 1000))]
    traci.start(cmd)
    try:
        while traci.simulation.getTime() < info["ego_depart_s"] - 1e-6:
            traci.simulationStep()
        route0 = traci.route.getEdges(info["ego_route"])[0]
        _make_room(traci, info, step_s)
        speed0 = min(rows[0]["speed_mps"], 45.0, traci.lane.getMaxSpeed(f"{route0}_0"))
        traci.vehicle.add("ego", info["ego_route"], typeID=info["ego_type"], depart="now", departSpeed=str(speed0))
        traci.vehicle.setLaneChangeMode("ego", 0)
        traci.vehicle.setSpeedMode("ego", 0)
        traci.vehicle.setColor("ego", (255, 0, 0, 255))
        if args.gui:
            traci.gui.trackVehicle(traci.gui.DEFAULT_VIEW, "ego")
            traci.gui.setZoom(traci.gui.DEFAULT_VIEW, 400)
        for r in rows:
            if traci.simulation.getTime() >= end - 1e-6:
                break
            traci.vehicle.moveToXY("ego", "", -1, r["front_x_m"], r["front_y_m"], r["angle_deg"], 2)
            traci.vehicle.setSpeed("ego", r["speed_mps"])
            traci.simulationStep()
        while traci.simulation.getTime() < end - 1e-6 and traci.simulation.getMinExpectedNumber() > 0:
            traci.simulationStep()  # past the recorded path: SUMO drives the ego
    finally:
        traci.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
