"""How long a SCHED_FIFO thread waits for the GIL after a socket write.

    ./sma shell python test/bench/gil_switch.py [INTERVAL_S ...]

One thread of this process spins in Python (the node's executor stands for it);
a second one, at SCHED_FIFO priority 20 (the DAQ driver's sampling thread with
``realtime_priority``), writes 20 bytes to a local socket pair every 2 ms, 300
times, and times each write including taking the GIL back. Prints median, 99th
percentile and maximum per switch interval (default: 5 ms, Python's, and 0.25 ms,
the driver's at 500 Hz). Needs CAP_SYS_NICE or an rtprio limit. A benchmark:
asserts nothing.
"""
import os
import socket
import sys
import threading
import time


def measure(interval: float, n: int = 300) -> list[float]:
    sys.setswitchinterval(interval)
    a, b = socket.socketpair()
    stop = threading.Event()

    def spin():
        x = 0
        while not stop.is_set():
            x += 1

    def drain():
        while not stop.is_set():
            b.recv(65536)

    threading.Thread(target=spin, daemon=True).start()
    threading.Thread(target=drain, daemon=True).start()
    took = []

    def writer():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        for _ in range(n):
            t0 = time.monotonic()
            a.sendall(b"x" * 20)
            took.append(time.monotonic() - t0)
            time.sleep(0.002)

    t = threading.Thread(target=writer)
    t.start()
    t.join()
    stop.set()
    a.sendall(b"x")
    return sorted(took)


if __name__ == "__main__":
    for iv in [float(x) for x in sys.argv[1:]] or [0.005, 0.00025]:
        w = measure(iv)
        print(f"switch interval {iv * 1e3:g} ms: write + GIL median {w[len(w) // 2] * 1e3:.3f} ms, "
              f"p99 {w[int(0.99 * len(w))] * 1e3:.3f} ms, max {w[-1] * 1e3:.3f} ms")
