#!/usr/bin/env python3
"""Write the initial fill of a fruitdem log (v1 or v2: both carry /run/info, /apples/state and
/run/shaking_started) as LAMMPS / LIGGGHTS input commands, so that the peers of
scripts/peer_bench.sh start from the same apples as fruitdem: the same number, the same radii
(/run/info) and the same positions (the first /apples/state message, at t = 0, before the
settling), shifted from fruitdem's box frame (origin at the centre of the floor) into the
peers' (floor from 0 to length_x_m, 0 to width_y_m).

    fill_from_log.py LOG.mcap [--stl BOX.stl] > fill.in

The output is one `create_atoms 1 single X Y Z units box` line per apple, then one
`set atom ID diameter D` per apple and `set group all density RHO` (the scenario's
apples.density_kg_per_m3), read by the peers' inputs with `include`. Positions are the log's
float32 values, printed with 9 significant digits. Its first line is a comment that
scripts/peer_bench.sh reads for the values it passes to the peers with -var:

    # fill_from_log: apples=N box_x=X box_y=Y box_z=Z settle_steps=S dt=DT amplitude=A period=P

the box's inner size (m); fruitdem's settling time in steps of the log's dt (s), so that the
peers settle as long as fruitdem did; the drive's displacement amplitude A (m, from the
scenario's acceleration or displacement amplitude, A = a/(2 pi f)^2) and period 1/f (s). The
peers' drive has no amplitude ramp. `--stl BOX.stl` also writes the box (floor and four sides,
10 triangles) as the STL mesh of the LIGGGHTS input. The peers model an open box shaken
vertically by a sine, so a log whose box has a lid or lacks a side, or whose drive is not a
vertical sine, is refused.

Needs the Python packages `mcap` and `mcap-protobuf-support` (tests/python/requirements.txt).
"""
import argparse
import math
import sys
import tomllib

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


OPEN_BOX = [1, 2, 3, 4, 5]  # fruitdem.v1.Wall: floor, x_min, x_max, y_min, y_max


def box_stl(lx, ly, lz):
    """The open box [0, lx] x [0, ly] x [0, lz] (floor and four sides) as ASCII STL."""
    quads = [  # corners in order, normal into the box
        ((0, 0, 0), (lx, 0, 0), (lx, ly, 0), (0, ly, 0), (0, 0, 1)),
        ((0, 0, 0), (0, 0, lz), (lx, 0, lz), (lx, 0, 0), (0, 1, 0)),
        ((0, ly, 0), (lx, ly, 0), (lx, ly, lz), (0, ly, lz), (0, -1, 0)),
        ((0, 0, 0), (0, ly, 0), (0, ly, lz), (0, 0, lz), (1, 0, 0)),
        ((lx, 0, 0), (lx, 0, lz), (lx, ly, lz), (lx, ly, 0), (-1, 0, 0)),
    ]
    out = ["solid box"]
    for a, b, c, d, n in quads:
        for tri in ((a, b, c), (a, c, d)):
            out.append(" facet normal %g %g %g" % n)
            out.append("  outer loop")
            out += ["   vertex %.9g %.9g %.9g" % v for v in tri]
            out.append("  endloop")
            out.append(" endfacet")
    out.append("endsolid box")
    return "\n".join(out) + "\n"


def drive_of(scenario):
    """(amplitude m, period s) of a scenario's vertical sine drive, or an error message."""
    d = scenario.get("drive", {})
    if d.get("kind") != "sine":
        return None, f"drive.kind is {d.get('kind')!r}, not \"sine\""
    if d.get("axis", "z") != "z":
        return None, f"drive.axis is {d.get('axis')!r}, not \"z\""
    f = d["frequency_hz"]
    if "displacement_amplitude_m" in d:
        a = d["displacement_amplitude_m"]
    else:
        a = d["acceleration_amplitude_m_per_s2"] / (2.0 * math.pi * f) ** 2
    return (a, 1.0 / f), None


def main(path, stl):
    info = state = started = None
    try:
        f = open(path, "rb")
    except OSError as e:
        sys.exit(f"{path}: {e.strerror}")
    with f:
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, msg in reader.iter_decoded_messages(
                topics=["/run/info", "/apples/state", "/run/shaking_started"]
            ):
                if channel.topic == "/run/info":
                    info = msg
                elif channel.topic == "/run/shaking_started":
                    started = msg
                elif state is None:
                    state = msg
                if info is not None and state is not None and started is not None:
                    break
        except McapError as e:
            sys.exit(f"{path}: not a readable MCAP log ({type(e).__name__}: {e})")
    if info is None or state is None:
        sys.exit(f"{path}: no /run/info or no /apples/state message (a fruitdem log with "
                 "state output is needed; run fruitdem-sim without --no-log)")
    if started is None:
        sys.exit(f"{path}: no /run/shaking_started message: run until the shaking starts "
                 "(any --duration-s > 0)")
    if state.time_s != 0.0:
        sys.exit(f"{path}: the first /apples/state is at t = {state.time_s} s, not at 0")
    n = len(info.apples)
    if len(state.positions_m) != 3 * n:
        sys.exit(f"{path}: {len(state.positions_m)} position values for {n} apples")
    box = info.box
    if sorted(box.walls) != OPEN_BOX:
        sys.exit(f"{path}: the box's walls are {list(box.walls)} (fruitdem.v1.Wall); the peers' "
                 "inputs model an open box: floor and four sides, no lid")
    scenario = tomllib.loads(info.scenario_toml)
    drive, err = drive_of(scenario)
    if err:
        sys.exit(f"{path}: {err}; the peers' inputs model a vertical sine")
    amplitude, period = drive
    density = scenario["apples"]["density_kg_per_m3"]
    dx, dy = 0.5 * box.length_x_m, 0.5 * box.width_y_m
    settle = round(started.time_s / info.dt_s)
    print(f"# fill_from_log: apples={n} box_x={box.length_x_m:.9g} box_y={box.width_y_m:.9g} "
          f"box_z={box.height_z_m:.9g} settle_steps={settle} dt={info.dt_s:.9g} "
          f"amplitude={amplitude:.9g} period={period:.9g}")
    print(f"# {n} apples of {path} at t = 0 (fill_from_log.py), box frame shifted by "
          f"(+{dx:g}, +{dy:g}, 0) m; fruitdem's settling ended at {started.time_s:.9g} s")
    for k in range(n):
        x, y, z = state.positions_m[3 * k:3 * k + 3]
        print(f"create_atoms 1 single {x + dx:.9g} {y + dy:.9g} {z:.9g} units box")
    for k, a in enumerate(info.apples):
        print(f"set atom {k + 1} diameter {2.0 * a.radius_m:.9g}")
    print(f"set group all density {density:g}")
    if stl:
        with open(stl, "w") as f:
            f.write(box_stl(box.length_x_m, box.width_y_m, box.height_z_m))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log")
    ap.add_argument("--stl", help="also write the open box as an STL mesh to this file")
    a = ap.parse_args()
    main(a.log, a.stl)
