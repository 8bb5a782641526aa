"""Does a stopped controller stall the plant? (docs/faults.md, section 2: it did, 1 in 40)

    ./sma shell python test/bench/pause_stall.py [N]

Starts the simulated plant and the SMC controller (domain 77, localhost), then N
times SIGSTOPs the controller for 0.3 s at a random phase and reads, from this
process, the largest delay between a sample's stamp and its arrival during the
pause, and how many samples carried STALE_COMMAND; then N windows of 0.3 s
without a pause as the control. Prints one line per pause and the two counts of
windows with samples more than 100 ms late. A benchmark: asserts nothing.
"""
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import threading
import time

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tools')); sys.path.insert(0, str(ROOT / 'test'))
os.environ.update(ROS_DOMAIN_ID='77', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
import rclpy
import ros_executables
from sma_core.contract import SAMPLE_TOPIC
from sma_msgs.msg import Sample
from sma_ros.messages import stamp_to_ns
from sma_ros.polled import PolledSubscription
from sma_ros.profiles import SAMPLE_QOS


def start(pkg, exe, *params):
    cmd=[ros_executables.executable_path(pkg, exe), '--ros-args']
    for p in params: cmd += ['-p', p]
    return subprocess.Popen(cmd, stdout=open(f'/tmp/pause_stall_{exe}.log','w'), stderr=subprocess.STDOUT, start_new_session=True)
ctx=rclpy.Context(); rclpy.init(context=ctx); node=rclpy.create_node('pw', context=ctx)
sub=PolledSubscription(node, Sample, SAMPLE_TOPIC, SAMPLE_QOS)
got=[]; stop=threading.Event()
def pump():
    while not stop.is_set():
        for s in sub.take_all(): got.append((time.time_ns(), stamp_to_ns(s.header.stamp), s.safety))
        time.sleep(5e-4)
threading.Thread(target=pump, daemon=True).start()
plant=start('sma_plant','plant','command_timeout:=0.1')
ctl=start('sma_control','controller','law:=smc','mode:=position','reference.kind:=sine',f'reference.amplitude:={math.radians(5)}','reference.frequency:=0.2','reference.offset:=0.03')
t0=time.time()
while not any(g[2]==0 for g in got[-100:]):
    time.sleep(0.2)
    if time.time()-t0>120: print('no loop'); sys.exit(1)
time.sleep(2)
res=[]
for k in range(int(sys.argv[1]) if len(sys.argv) > 1 else 40):
    time.sleep(random.uniform(0.5,1.5))
    a=time.time_ns(); os.kill(ctl.pid, signal.SIGSTOP); time.sleep(0.3); os.kill(ctl.pid, signal.SIGCONT); b=time.time_ns()
    time.sleep(1.0)
    w=[g for g in got if a<=g[0]<=b+0.5e9]
    lag=max((g[0]-g[1])*1e-6 for g in w) if w else float('nan')
    cut=sum(1 for g in w if g[2]&1)
    res.append((lag,cut)); print(f'pause {k}: max sample lag {lag:.1f} ms, stale samples {cut}', flush=True)
# control: no pause windows
ctrl=[]
for k in range(int(sys.argv[1]) if len(sys.argv) > 1 else 40):
    time.sleep(random.uniform(0.5,1.5)); a=time.time_ns(); time.sleep(0.3); b=time.time_ns(); time.sleep(1.0)
    w=[g for g in got if a<=g[0]<=b+0.5e9]; ctrl.append(max((g[0]-g[1])*1e-6 for g in w))
print('paused: lag>100ms in', sum(l>100 for l,_ in res), 'of', len(res), '; no stale cut in', sum(c==0 for _,c in res))
print('control windows: lag>100ms in', sum(l>100 for l in ctrl), 'of', len(ctrl), 'max', max(ctrl))
stop.set(); ctl.terminate(); plant.terminate(); ctl.wait(10); plant.wait(10)
