#!/usr/bin/env python3
"""Write the initial fill of a fruitdem log (v1 or v2: both carry /run/info, /apples/state and
/run/shaking_started) as LAMMPS / LIGGGHTS input commands, so that the peers of
scripts/peer_bench.sh start from the same apples as fruitdem: the same number, the same radii
(/run/info) and the same positions (the first /apples/state message, at t = 0, before the
settling), shifted from fruitdem's box frame (origin at the centre of the floor) into the
peers' (floor from 0 to length_x_m, 0 to width_y_m).

    fill_from_log.py LOG.mcap [--density KG_PER_M3] [--stl BOX.stl] > fill.in

The output is one `create_atoms 1 single X Y Z units box` line per apple, then one
`set atom ID diameter D` per apple and `set group all density RHO` (default 800 kg/m3), read
by the peers' inputs with `include`. Positions are the log's float32 values, printed with 9
significant digits. Its first line is a comment that scripts/peer_bench.sh reads for the
values it passes to the peers with -var:

    # fill_from_log: apples=N box_x=X box_y=Y box_z=Z settle_steps=S

(the box's inner size in m, and fruitdem's settling time in steps of the log's dt, so that the
peers settle as long as fruitdem did). `--stl BOX.stl` also writes the box (floor and four
sides, 10 triangles) as the STL mesh of the LIGGGHTS input. The peers model an open box, so a
log whose box has a lid or lacks a side is refused.

Needs the Python packages `mcap` and `mcap-protobuf-support` (tests/python/requirements.txt).
"""
import argparse
import sys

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


def main(path, density, stl):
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
    dx, dy = 0.5 * box.length_x_m, 0.5 * box.width_y_m
    settle = round(started.time_s / info.dt_s)
    print(f"# fill_from_log: apples={n} box_x={box.length_x_m:.9g} box_y={box.width_y_m:.9g} "
          f"box_z={box.height_z_m:.9g} settle_steps={settle}")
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
    ap.add_argument("--density", type=float, default=800.0, help="kg/m3 (default 800)")
    ap.add_argument("--stl", help="also write the open box as an STL mesh to this file")
    a = ap.parse_args()
    main(a.log, a.density, a.stl)
