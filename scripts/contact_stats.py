#!/usr/bin/env python3
"""Contact statistics of a fruitdem log for BENCHMARKS.md: simulated time, steps, apples,
sum of contact durations, mean number of open contacts (sum of durations / simulated time),
and the size of a full per-step dump of the same run (what the 2006 tool wrote):

    dump_bytes = steps * apples * 6 * 8                 (position + velocity, 6 doubles)
               + steps * mean_open_contacts * (2*4 + 3*8) (two uint32 ids + force vector)

Reads v1 logs (one /contact/end message per contact, with its duration) and fruitdem.v2 logs
(/v2/contact/{begin,end} batches: a contact's duration is (end step - begin step) * dt, and the
sum over all contacts is dt * (sum of end steps - sum of begin steps), since every begin has an
end, open contacts being closed at the end of the run).

For v1 logs it also gives the mean number of open contacts during the shaking, apple-apple and
apple-wall apart (`shaking_mean_open_apple_apple`, `shaking_mean_open_apple_wall`: the part of
each contact's duration after the shaking start, divided by the shaking time), the figure that
scripts/peer_bench.sh sets beside the contact counts of LIGGGHTS and LAMMPS.

Needs the Python packages `mcap` and `mcap-protobuf-support` (tests/python/requirements.txt).
Usage: contact_stats.py LOG.mcap  -> one JSON object on stdout.
"""
import json
import os
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main(path):
    info = summary = None
    durations = 0.0
    contacts = 0
    v2_steps = {"begin": [0, 0], "end": [0, 0]}  # kind -> [events, sum of steps]
    # v1: seconds open after the shaking start, apple-apple (True) and apple-wall (False). The
    # log is in time order, so a contact that ends before /run/shaking_started adds nothing.
    shaking_start = None
    open_s = {True: 0.0, False: 0.0}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, msg in reader.iter_decoded_messages(
            topics=["/run/info", "/run/summary", "/run/shaking_started", "/contact/end",
                    "/v2/contact/begin", "/v2/contact/end"]
        ):
            if channel.topic == "/contact/end":
                durations += msg.duration_s
                contacts += 1
                if shaking_start is not None:
                    begin = msg.time_s - msg.duration_s
                    open_s[msg.other.WhichOneof("body") == "apple_id"] += max(
                        0.0, msg.time_s - max(begin, shaking_start))
            elif channel.topic == "/run/shaking_started":
                shaking_start = msg.time_s
            elif channel.topic.startswith("/v2/contact/"):
                acc = v2_steps[channel.topic.rsplit("/", 1)[1]]
                step = msg.first_step
                for d in msg.step_delta:
                    step += d
                    acc[1] += step
                acc[0] += len(msg.step_delta)
            elif channel.topic == "/run/info":
                info = msg
            else:
                summary = msg
    is_v2 = bool(v2_steps["end"][0] or v2_steps["begin"][0])
    if is_v2:
        if v2_steps["begin"][0] != v2_steps["end"][0]:
            sys.exit(f"{path}: {v2_steps['begin'][0]} v2 begins but {v2_steps['end'][0]} ends")
        contacts = v2_steps["end"][0]
        durations = info.dt_s * (v2_steps["end"][1] - v2_steps["begin"][1])
    apples = len(info.apples)
    sim_s = summary.end_time_s
    steps = summary.steps
    mean_open = durations / sim_s if sim_s > 0 else 0.0
    dump = steps * apples * 6 * 8 + steps * mean_open * (2 * 4 + 3 * 8)
    size = os.path.getsize(path)
    shaking_s = sim_s - summary.shaking_start_s
    split = {}
    if not is_v2 and shaking_start is not None and shaking_s > 0:
        split = {"shaking_mean_open_apple_apple": open_s[True] / shaking_s,
                 "shaking_mean_open_apple_wall": open_s[False] / shaking_s}
    print(json.dumps({
        "file": path,
        "file_bytes": size,
        "apples": apples,
        "simulated_s": sim_s,
        "shaking_s": shaking_s,
        "steps": steps,
        "contacts": contacts,
        "sum_contact_durations_s": durations,
        "mean_open_contacts": mean_open,
        "dump_bytes": dump,
        "dump_over_log": dump / size,
        "log_bytes_per_shaking_minute": size / (shaking_s / 60.0),
        **split,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
