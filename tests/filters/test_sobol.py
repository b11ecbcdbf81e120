"""Randomised Sobol blocks: structure, and lower L2-star discrepancy than i.i.d. points."""

from __future__ import annotations

import numpy as np
import torch

from torchhmc.filters.sobol import RandomisedSobol, block_positions


def l2_star_discrepancy(x: np.ndarray) -> float:
    """Warnock's closed form of the L2-star discrepancy of points x (n, d) in [0, 1)^d.

    D^2 = 3^-d - (2^(1-d) / n) sum_i prod_k (1 - x_ik^2)
          + (1 / n^2) sum_i sum_j prod_k (1 - max(x_ik, x_jk)).
    """
    n, d = x.shape
    term1 = 3.0**-d
    term2 = 2.0 ** (1 - d) / n * np.prod(1.0 - x**2, axis=1).sum()
    pair = np.prod(1.0 - np.maximum(x[:, None, :], x[None, :, :]), axis=2)
    return float(np.sqrt(term1 - term2 + pair.sum() / n**2))


def test_block_positions() -> None:
    parents = torch.tensor([[0, 0, 3, 3, 3, 5], [1, 1, 1, 1, 2, 4]])
    want = torch.tensor([[0, 1, 0, 1, 2, 0], [0, 1, 2, 3, 0, 0]])
    assert torch.equal(block_positions(parents), want)


def test_each_block_is_a_shifted_prefix_of_the_base() -> None:
    sobol = RandomisedSobol(3, seed=5)
    parents = torch.tensor([[0, 0, 0, 2, 2, 3]])
    u = sobol.blocks(parents, [torch.Generator().manual_seed(1)])
    base = sobol.base(6)
    for start, count in ((0, 3), (3, 2), (5, 1)):
        shift = torch.frac(u[0, start] - base[0])
        np.testing.assert_allclose(
            u[0, start : start + count], torch.frac(base[:count] + shift), atol=1e-6
        )
    assert ((u > 0) & (u < 1)).all()


def test_blocks_have_lower_discrepancy_than_iid() -> None:
    """Mean L2-star discrepancy over many blocks, for block sizes 4, 8, 13 and 32, d = 3."""
    sobol = RandomisedSobol(3, seed=0)
    rng = np.random.default_rng(0)
    counts = [4, 8, 13, 32] * 25
    parents = torch.repeat_interleave(torch.arange(len(counts)), torch.tensor(counts))[None]
    u = sobol.blocks(parents, [torch.Generator().manual_seed(2)])[0].numpy()
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for size in (4, 8, 13, 32):
        qmc = [
            l2_star_discrepancy(u[s : s + c])
            for s, c in zip(starts, counts, strict=True)
            if c == size
        ]
        iid = [l2_star_discrepancy(rng.random((size, 3))) for _ in range(200)]
        ratio = np.mean(qmc) / np.mean(iid)
        print(f"\nL2-star discrepancy, block of {size}: sobol/iid = {ratio:.3f}")
        # A Cranley-Patterson shift costs the anchored discrepancy of tiny blocks
        # some of its edge; from 8 points on the gain must be clear.
        assert ratio < (0.95 if size < 8 else 0.8)
