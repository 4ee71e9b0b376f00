"""The paper's closed loop for many candidate gains at once, vectorised across candidates in numpy.

The reference for `closed_loop/batch_1024` in docs/PERFORMANCE.md. Not part of the build:
    python3 -m venv /tmp/np && /tmp/np/bin/pip install numpy scipy
    /tmp/np/bin/python docs/scripts/numpy_closed_loop_batch.py

Two versions of the same loop: `plain` as one would first write it (a temporary array per
operation, `Ad @ x` for the plant), and `in_place` with every operation writing into a
preallocated array (numpy's `out=`), numpy without temporaries. Per-run times depend on the
number of candidates: below a few thousand the per-operation overhead dominates, above a few
tens of thousands the arrays leave the caches; the best is in between.
"""
import time
import numpy as np
from scipy.signal import cont2discrete, tf2ss

A, B, C, D = tf2ss([0.3], [25.0, 10.0, 1.0])
Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, D), 1.0, method="zoh")
DELAY, K, R, UMIN, UMAX = 10, 200, 7.5, -20.0, 100.0


def plain(kp, ti, td):
    n = kp.size
    ki, kd = kp / ti, kp * td          # the paper's eq. (1): plain sum, Δt = 1
    x = np.zeros((2, n)); integ = np.zeros(n); prev_e = np.zeros(n); ise = np.zeros(n)
    line = np.zeros((DELAY, n)); head = 0
    for k in range(K):
        y = Cd[0, 0] * x[0] + Cd[0, 1] * x[1]
        e = R - y
        integ += e
        u = np.clip(kp * e + ki * integ + kd * (e - prev_e), UMIN, UMAX)
        prev_e = e
        ise += e * e
        w = line[head].copy(); line[head] = u; head = (head + 1) % DELAY
        x = Ad @ x + Bd * w
    return ise


def in_place(kp, ti, td):
    n = kp.size
    ki, kd = kp / ti, kp * td
    (a00, a01), (a10, a11) = Ad; b0, b1 = Bd[:, 0]; c0, c1 = Cd[0]
    x0, x1, nx0, nx1 = (np.zeros(n) for _ in range(4))
    integ, prev_e, e, ise = (np.zeros(n) for _ in range(4))
    y, u, t = (np.empty(n) for _ in range(3))
    line = np.zeros((DELAY, n))
    for k in range(K):
        np.multiply(c0, x0, out=y); np.multiply(c1, x1, out=t); np.add(y, t, out=y)
        np.subtract(R, y, out=e)
        np.add(integ, e, out=integ)
        np.multiply(kp, e, out=u); np.multiply(ki, integ, out=t); np.add(u, t, out=u)
        np.subtract(e, prev_e, out=t); np.multiply(kd, t, out=t); np.add(u, t, out=u)
        np.clip(u, UMIN, UMAX, out=u)
        np.multiply(e, e, out=t); np.add(ise, t, out=ise)
        prev_e, e = e, prev_e
        w = line[k % DELAY]             # u from DELAY samples ago, then this sample's u
        np.multiply(a00, x0, out=nx0); np.multiply(a01, x1, out=t); np.add(nx0, t, out=nx0)
        np.multiply(b0, w, out=t); np.add(nx0, t, out=nx0)
        np.multiply(a10, x0, out=nx1); np.multiply(a11, x1, out=t); np.add(nx1, t, out=nx1)
        np.multiply(b1, w, out=t); np.add(nx1, t, out=nx1)
        x0, nx0, x1, nx1 = nx0, x0, nx1, x1
        w[:] = u
    return ise


rng = np.random.default_rng(0)
print(f"numpy {np.__version__}")
for n in [1024, 10_000, 100_000]:
    kp = rng.uniform(0.1, 15, n); ti = rng.uniform(1, 15, n); td = rng.uniform(0, 10, n)
    for f in (plain, in_place):
        best = 1e9
        for _ in range(5 if n > 10_000 else 30):
            t = time.perf_counter(); f(kp, ti, td); best = min(best, time.perf_counter() - t)
        print(f"{f.__name__:>8} {n:>7} candidates: {best * 1e3:7.2f} ms, {best / n * 1e6:.3f} us per run")
# Check against the library's optimum: Kp 2.8052, τI 12.683, τD 5.3143 -> ISE 797.49 (Case I).
g = [np.array([v]) for v in (2.8052, 12.683, 5.3143)]
print("check", plain(*g)[0], in_place(*g)[0])
