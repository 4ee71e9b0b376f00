"""Error of nn_lite::tanh and of libm's tanh in ulps of the correctly rounded value.

Reads lines `x ours libm` (from `cargo run --release -p nn-lite --example tanh_values`) on stdin
and compares both with tanh(x) evaluated by mpmath at 120 bits. Prints the worst error of each,
where ours is worst, and the fraction of points at each rounded error (0 = correctly rounded
within half an ulp of the exact value, 1 = within 1.5 ulp, ...).

    pip install mpmath
    cargo run --release -p nn-lite --example tanh_values | python3 docs/scripts/tanh_accuracy.py
"""

import collections
import sys

import mpmath

mpmath.mp.prec = 120


def ulp_error(value, exact):
    """|value - exact| in units of the spacing of the doubles in the binade holding |exact|.

    (Not the ulp of the double nearest to `exact`: when `exact` lies just below a power of two
    and rounds up to it, that double's ulp is twice the spacing where `exact` is.)
    """
    magnitude = abs(exact)
    if magnitude < mpmath.mpf(2) ** -1022:
        unit = mpmath.mpf(2) ** -1074  # subnormal spacing
    else:
        unit = mpmath.mpf(2) ** (int(mpmath.floor(mpmath.log(magnitude, 2))) - 52)
    return float(abs(mpmath.mpf(value) - exact) / unit)


def main():
    counts = {"nn_lite": collections.Counter(), "libm": collections.Counter()}
    worst = {"nn_lite": (0.0, None), "libm": (0.0, None)}
    n = 0
    for line in sys.stdin:
        x, ours, libm = map(float, line.split())
        exact = mpmath.tanh(mpmath.mpf(x))
        for name, value in (("nn_lite", ours), ("libm", libm)):
            e = ulp_error(value, exact)
            counts[name][int(e + 0.5)] += 1
            if e > worst[name][0]:
                worst[name] = (e, x)
        n += 1
    for name in ("nn_lite", "libm"):
        e, x = worst[name]
        shares = ", ".join(f"{k} ulp: {v / n:.2%}" for k, v in sorted(counts[name].items()))
        print(f"{name}: worst {e:.3f} ulp (at x = {x!r}); {shares}  [{n} points]")


if __name__ == "__main__":
    main()
