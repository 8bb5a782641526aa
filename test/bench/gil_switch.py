"""How long a SCHED_FIFO thread waits for the GIL after a socket write.

    ./sma shell python test/bench/gil_switch.py [--busy N] [INTERVAL_S ...]

One thread of this process spins in Python (the node's executor stands for it);
a second one, at SCHED_FIFO priority 20 (the DAQ driver's sampling thread with
``realtime_priority``), writes 20 bytes to a local socket pair every 2 ms, 300
times, and times each write including taking the GIL back. Prints median, 99th
percentile and maximum per switch interval (default: 5 ms, Python's, and 0.25 ms,
the driver's at 500 Hz), for ``socket.sendall`` (the GIL released for the call) and
for ``sma_core.daq.immediate.send_now`` (the GIL kept). ``--busy N`` starts N
busy-loop processes beside it (a loaded machine: the thread that took the GIL may be
descheduled). Needs CAP_SYS_NICE or an rtprio limit. A benchmark: asserts nothing.
"""
import argparse
import os
import socket
import subprocess
import sys
import threading
import time

from sma_core.daq.immediate import send_now


def measure(interval: float, held: bool, n: int = 300) -> list[float]:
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
            if held:
                send_now(a.fileno(), b'x' * 20)
            else:
                a.sendall(b'x' * 20)
            took.append(time.monotonic() - t0)
            time.sleep(0.002)

    t = threading.Thread(target=writer)
    t.start()
    t.join()
    stop.set()
    a.sendall(b'x')
    return sorted(took)


if __name__ == '__main__':
    parser = argparse.ArgumentParser()
    parser.add_argument('--busy', type=int, default=0)
    parser.add_argument('intervals', type=float, nargs='*', default=[0.005, 0.00025])
    args = parser.parse_args()
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(args.busy)]
    try:
        for iv in args.intervals:
            for held, how in ((False, 'sendall + GIL'), (True, 'send_now')):
                w = measure(iv, held)
                print(f'switch interval {iv * 1e3:g} ms, {args.busy} busy: {how} median '
                      f'{w[len(w) // 2] * 1e3:.3f} ms, p99 {w[int(0.99 * len(w))] * 1e3:.3f} ms, '
                      f'max {w[-1] * 1e3:.3f} ms')
    finally:
        for p in busy:
            p.kill()
