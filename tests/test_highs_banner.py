"""HiGHS' banner is silenced once, at import, not from whichever thread builds the first solver.

The banner goes to fd 1, so it is silenced by pointing fd 1 at /dev/null for one
construction; done from a worker thread, that swallowed what the main thread printed
meanwhile (``ecmp-viz serve``'s "serving on" line, lost in a loaded test run). In a
fresh interpreter: the silencing has run by the end of the import, and a thread building
solvers while the main thread prints loses no line and prints no banner.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

CODE = textwrap.dedent(
    """
    import threading
    import ecmp_viz.geometry.projection as P

    print("silenced at import:", P._silence_highs_banner.cache_info().currsize == 1, flush=True)
    t = threading.Thread(target=lambda: [P.new_highs() for _ in range(200)])
    n = 0
    t.start()
    while t.is_alive() or n < 200:
        print("line", n, flush=True)
        n += 1
    t.join()
    print("count", n, flush=True)
    """
)


def test_no_line_is_lost_while_a_thread_builds_solvers():
    r = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = r.stdout.splitlines()
    assert out[0] == "silenced at import: True", out[:3]
    assert "HiGHS" not in r.stdout
    n = int(out[-1].split()[1])
    assert out[1:-1] == [f"line {i}" for i in range(n)]
