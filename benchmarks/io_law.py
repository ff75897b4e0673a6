"""Writer hot path (pack + render) CPU per tick with vs without ``controller.law``.

Same process, interleaved rounds, min of 15 (CPU time, for a shared machine), and
``json.dumps`` of the same records as the baseline. Run: ``python benchmarks/io_law.py``.
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic ticks
from synthetic import synthetic_meta, synthetic_tick  # noqa: E402

from loaders._encode import TickPacker, TickRenderer, jsonable  # noqa: E402


def err(t, f, m):
    raise ValueError(t, f, m)


def main():
    meta = synthetic_meta()
    pk = TickPacker(len(meta.joint_names), {c.name: c for c in meta.contacts}, True, err)
    rd = TickRenderer(len(meta.joint_names))
    n = 1000
    sets = {
        "plain": [synthetic_tick(i) for i in range(n)],
        "law": [synthetic_tick(i, law=True) for i in range(n)],
    }

    def run(ts):
        t0 = time.process_time()
        for r in ts:
            key, vals, step = pk.pack(
                r["state"], r["centroidal"], r["contacts"], r["controller"], r["disturbance"]
            )
            rd.render(key, vals, step)
        return (time.process_time() - t0) / n

    def dumps(ts):
        t0 = time.process_time()
        for r in ts:
            json.dumps(jsonable(r))
        return (time.process_time() - t0) / n

    res = {"plain": [], "law": [], "json.dumps(law)": []}
    for _ in range(15):
        res["plain"].append(run(sets["plain"]))
        res["law"].append(run(sets["law"]))
        res["json.dumps(law)"].append(dumps(sets["law"]))
    m = {k: min(v) * 1e6 for k, v in res.items()}
    print(
        {k: round(v, 1) for k, v in m.items()},
        "µs CPU/tick (min of 15)",
        "law/plain",
        round(m["law"] / m["plain"], 3),
        "json.dumps/law",
        round(m["json.dumps(law)"] / m["law"], 2),
    )


if __name__ == "__main__":
    main()
