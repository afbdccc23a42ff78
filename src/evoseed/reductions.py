"""numpy's sum and mean of float64 values in compiled code, bit for bit.

The generation loop forms its means (a candidate's fitness over its episodes, the test's, the samples')
where it runs compiled code anyway: a numpy reduction called from Python after the kernel costs 10-70 us
of cold interpreter on every rank (docs/scaling.md section 4). The result must be numpy's to the last bit
(a run is the same for any number of ranks and the same as before), so the order of the additions is
numpy's pairwise summation (numpy/_core/src/umath/loops_utils.h.src, ``pairwise_sum``), held to
``ndarray.mean`` by tests/test_evaluate.py.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def pairwise_sum(values, lo, n):
    """The sum of values[lo:lo + n] in numpy's order (its pairwise summation: blocks of up to 128 values
    summed by 8 accumulators, halves of longer runs summed apart), so that a mean formed here is
    ``ndarray.mean``'s bit for bit (tests/test_evaluate.py holds it to numpy)."""
    if n < 8:
        total = 0.0
        for i in range(lo, lo + n):
            total += values[i]
        return total
    if n <= 128:
        acc = values[lo:lo + 8].copy()
        i = 8
        while i < n - n % 8:
            for k in range(8):
                acc[k] += values[lo + i + k]
            i += 8
        total = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
        while i < n:
            total += values[lo + i]
            i += 1
        return total
    half = n // 2
    half -= half % 8
    return pairwise_sum(values, lo, half) + pairwise_sum(values, lo + half, n - half)


@njit(cache=True)
def mean_of(values, lo, hi):
    """The mean of values[lo:hi], ``values[lo:hi].mean()`` bit for bit: numpy's reduction starts from 0, then
    divides by the count."""
    return (0.0 + pairwise_sum(values, lo, hi - lo)) / (hi - lo)
