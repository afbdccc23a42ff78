"""The cost of one call of rollouts.gym.act from Python (docs/naming.md): python tools/act_dispatch.py LABEL."""
import time, sys, numpy as np
from evoseed.config import load_config
from evoseed.task import Task
import evoseed.rollouts.gym as g
from evoseed.policies.compiled import action_constants, normalization
task = Task(load_config("configs/Hopper-v5.ini"))
ro = task.rollout
params = np.zeros(task.nparams)
ro.prepare(params[None, :]) if hasattr(ro, "prepare") else None
net = ro.network; spec = ro.spec
obs = np.zeros(ro.actions.ninputs, dtype=np.float64)
out = ro.action_buffer; stats = np.zeros((1, 2 * task.ninputs + 1))
norm, ac = normalization(net), action_constants(net)
if hasattr(g, "ActTask"):
    t = g.ActTask(spec, norm, ac, ro.actions.discrete, ro.actions.bounds)
    call = lambda: g.act(t, params, ro.packed, obs, ro.work, stats, False, out)
else:
    call = lambda: g.act(spec, params, ro.packed, obs, ro.work, norm, stats, False, ac, ro.actions.discrete, ro.actions.bounds, out)
for _ in range(2000): call()
best = 1e9
for _ in range(5):
    t0 = time.perf_counter()
    for _ in range(20000): call()
    best = min(best, (time.perf_counter() - t0) / 20000)
print(f"{sys.argv[1]}: act {1e6 * best:.2f} us a call")
