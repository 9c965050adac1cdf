"""Tables updated by rows: :class:`RowTable` (a ``P x C`` table looked up by row indices, whose
gradient is kept as the looked-up rows and their values) and :class:`RowAdam` (Adam on just those
rows).

The grid SDF's tables (:mod:`showme.recon.grid`) have millions of rows, of which a step's rays
reach about a tenth. ``torch.nn.Embedding(..., sparse=True)`` with ``torch.optim.SparseAdam`` does
the same job at a higher cost on the CPU (docs/benchmarks.md, "sdf on row tables"): autograd adds
the sparse gradient of every separate look-up of a table to the ones before it (each add a new
tensor of all the entries so far), and ``SparseAdam`` sorts all the entries to coalesce them and
builds three more sparse tensors a step. Here each look-up's rows and gradient values are appended
to a list on the table (no add), and :class:`RowAdam` flags the distinct rows in a table-long array
(no sort), sums the duplicates with ``index_add_`` into one slot per row, and reads and writes only
those rows of the table and its two moments. What it computes is ``SparseAdam``'s lazy Adam: a
row's moments decay only on the steps whose gradient touches it; the bias correction counts every
step.
"""

from __future__ import annotations

import functools
import math


class RowTable:
    """A ``P x C`` float table (``weight``, no autograd of its own) looked up by rows.

    ``table(idx)`` (``idx`` a long tensor of any shape ``S``) gives ``S x C`` values that take part in
    autograd; the backward pass appends ``(rows, values)`` (the flattened ``idx`` and the gradient of
    the looked-up values) to ``pending`` instead of forming a gradient for ``weight``.
    :meth:`take_gradient` hands them over (and clears them); :class:`RowAdam` uses it.
    """

    def __init__(self, values):
        import torch

        self.weight = values.detach().contiguous()
        # a scalar that requires grad, so that a look-up's output is part of the graph
        self._anchor = torch.zeros((), device=values.device, requires_grad=True)
        self.pending = []

    @property
    def shape(self):
        return self.weight.shape

    def __call__(self, idx):
        return _row_lookup().apply(self.weight, idx, self._anchor, self)

    def take_gradient(self):
        """``(rows, values)``: the row indices (``N``, with repeats) and gradient values (``N x C``)
        of the look-ups since the last call, or ``None`` when there were none."""
        import torch

        if not self.pending:
            return None
        rows = torch.cat([r for r, _ in self.pending])
        vals = torch.cat([v for _, v in self.pending])
        self.pending = []
        self._anchor.grad = None
        return rows, vals

    def clear_gradient(self) -> None:
        self.pending = []
        self._anchor.grad = None


@functools.cache
def _row_lookup():
    """The autograd function of a look-up (made on first use: importing this module needs no torch)."""
    import torch

    class RowLookup(torch.autograd.Function):
        @staticmethod
        def forward(ctx, weight, idx, anchor, table):
            ctx.table = table
            ctx.save_for_backward(idx)
            return weight.index_select(0, idx.reshape(-1)).reshape(*idx.shape, weight.shape[1])

        @staticmethod
        def backward(ctx, grad):
            (idx,) = ctx.saved_tensors
            ctx.table.pending.append((idx.reshape(-1), grad.reshape(-1, grad.shape[-1])))
            return None, None, torch.zeros((), device=grad.device), None

    return RowLookup


class RowAdam:
    """Lazy Adam on :class:`RowTable` s.

    ``groups``: ``[{"params": [table, ...], "lr": float}, ...]`` as for a torch optimiser; the
    ``param_groups`` attribute is that list (a group's ``"lr"`` may be changed between steps).
    ``betas`` and ``eps`` as in Adam.
    """

    def __init__(self, groups: list[dict], betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        import torch

        self.param_groups = [dict(g) for g in groups]
        self.betas = (float(betas[0]), float(betas[1]))
        self.eps = float(eps)
        self.state = {}
        self._work = {}
        for g in self.param_groups:
            for table in g["params"]:
                if not isinstance(table, RowTable) or table.weight.dim() != 2:
                    raise ValueError("RowAdam updates the P x C weights of RowTables")
                self.state[id(table)] = {"step": 0, "exp_avg": torch.zeros_like(table.weight),
                                         "exp_avg_sq": torch.zeros_like(table.weight)}

    def zero_grad(self, set_to_none: bool = True) -> None:
        for g in self.param_groups:
            for table in g["params"]:
                table.clear_gradient()

    def step(self) -> None:
        import torch

        b1, b2 = self.betas
        with torch.no_grad():
            for g in self.param_groups:
                lr = float(g["lr"])
                for table in g["params"]:
                    looked_up = table.take_gradient()
                    if looked_up is None:
                        continue
                    p = table.weight
                    rows, grad = self._summed_rows(*looked_up, p.shape[0])
                    st = self.state[id(table)]
                    st["step"] += 1
                    m = st["exp_avg"].index_select(0, rows)
                    v = st["exp_avg_sq"].index_select(0, rows)
                    m.mul_(b1).add_(grad, alpha=1 - b1)
                    v.mul_(b2).addcmul_(grad, grad, value=1 - b2)
                    st["exp_avg"].index_copy_(0, rows, m)
                    st["exp_avg_sq"].index_copy_(0, rows, v)
                    step_size = lr * math.sqrt(1 - b2 ** st["step"]) / (1 - b1 ** st["step"])
                    # index_copy of the updated rows: index_add_ with alpha takes a slow path on the CPU
                    p.index_copy_(0, rows, p.index_select(0, rows).sub_(m.div_(v.sqrt_().add_(self.eps)), alpha=step_size))

    def _summed_rows(self, idx, vals, count: int):
        """``(rows, values)``: the distinct row indices ``R`` (ascending) among the ``N`` indices ``idx``
        and the sums of their ``N x C`` values ``vals`` (``R x C``). The distinct rows are flagged in a
        ``count``-long array (no sort; padded to whole 8-byte words, see :func:`flagged_rows`), and each
        entry finds its row's slot through a lookup table; both arrays are kept between steps (one pair
        per table length and device)."""
        import torch

        work = self._work.get((count, idx.device))
        if work is None:
            padded = -(-count // 8) * 8
            work = self._work[(count, idx.device)] = (torch.zeros(padded, dtype=torch.bool, device=idx.device),
                                                      torch.zeros(count, dtype=torch.long, device=idx.device))
        flags, slot = work
        flags[idx] = True
        rows = flagged_rows(flags)
        flags[rows] = False
        slot[rows] = torch.arange(len(rows), device=idx.device)
        summed = torch.zeros((len(rows), vals.shape[1]), dtype=vals.dtype, device=vals.device)
        summed.index_add_(0, slot[idx], vals)
        return rows, summed


def flagged_rows(flags):
    """The indices (ascending, long) of the ``True`` entries of a contiguous bool tensor whose length is
    a multiple of 8: first the 8-byte words that hold any (a scan of an eighth as many elements, what a
    table of millions of rows of which a step touches a few percent wants), then the entries within
    those words. The same answer as ``flags.nonzero().squeeze(1)``."""
    import torch

    words = flags.view(torch.int64).nonzero().squeeze(1)
    within = flags.view(-1, 8).index_select(0, words).nonzero()
    return words[within[:, 0]] * 8 + within[:, 1]
