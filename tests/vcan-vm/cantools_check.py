"""Checks a candump -L capture: every frame our decoder (can-decode) accepted must decode to the
same values under Python cantools with the project's DBC and with ODrive's own DBC (which
defines each message at node 0: looked up by id & 0x1F), and the capture must hold every frame
type the loop speaks.

usage: cantools_check.py CAPTURE.log OURS.jsonl PROJECT.dbc ODRIVE.dbc
"""
import json
import math
import sys

import cantools


def parse(line):
    parts = line.split()
    if len(parts) < 3 or "#" not in parts[2]:
        return None
    id_hex, data_hex = parts[2].split("#", 1)
    if len(id_hex) > 3 or data_hex.startswith("R"):
        return None
    return int(id_hex, 16), bytes.fromhex(data_hex)


def same(a, b):
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def main():
    capture, ours_path, project_dbc, odrive_dbc = sys.argv[1:5]
    project = cantools.database.load_file(project_dbc)
    odrive = cantools.database.load_file(odrive_dbc)
    lines = open(capture).read().splitlines()
    ours = [json.loads(l) for l in open(ours_path)]
    compared = {"project": 0, "odrive": 0}
    kinds = set()
    mismatches = []
    for o in ours:
        if "refused" in o:
            continue
        frame = parse(lines[o["line"] - 1])
        assert frame is not None, o
        frame_id, data = frame
        kinds.add((o["node"], o["message"]))
        for name, db, lookup in (("project", project, frame_id), ("odrive", odrive, frame_id & 0x1F)):
            if o["message"] == "Clear_Errors":
                # ODrive's 0.5 DBC predates Clear_Errors (0x18): nothing there to compare with.
                if name == "project":
                    message = db.get_message_by_frame_id(lookup)
                    compared[name] += 1
                    if message.length != 0 or not message.name.endswith("Clear_Errors") or data:
                        mismatches.append((name, o, message.name))
                continue
            decoded = db.decode_message(lookup, data, decode_choices=False, scaling=True)
            want = o["fields"]
            if name == "odrive" and o["message"] == "Heartbeat":
                # ODrive's DBC reads bytes 4-7 as one u32: equal to our byte 4 when 5-7 are zero.
                assert data[5:8] == b"\0\0\0", o
            for key, value in want.items():
                if not same(float(decoded[key]), float(value)):
                    mismatches.append((name, o, decoded))
            compared[name] += 1
    print(f"cantools check: {len(ours)} frames, compared {compared['project']} with the project's DBC and "
          f"{compared['odrive']} with ODrive's; frame kinds {sorted(kinds)}; {len(mismatches)} mismatches")
    for m in mismatches[:10]:
        print("  mismatch:", m)
    expected = {"Get_Encoder_Estimates", "Heartbeat", "Set_Input_Torque", "Set_Axis_State", "Clear_Errors"}
    missing = expected - {k for _, k in kinds}
    if missing:
        print("  missing frame kinds:", sorted(missing))
    return 0 if not mismatches and not missing and compared["odrive"] >= 100 else 1


if __name__ == "__main__":
    sys.exit(main())
