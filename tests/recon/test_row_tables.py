"""RowTable + RowAdam against torch's Embedding(sparse=True) + SparseAdam: the same lazy Adam."""

import pytest

torch = pytest.importorskip("torch")

from showme.recon.row_tables import RowAdam, RowTable  # noqa: E402


def _losses(lookup, steps):
    """A loss with several look-ups of one table per step (repeated rows, rows in only some steps)."""
    for idx, idx2, target in steps:
        yield ((lookup(idx) - target) ** 2).sum() + (lookup(idx2) ** 3).sum()


def _steps(rows: int, cols: int, count: int):
    g = torch.Generator().manual_seed(0)
    return [(torch.randint(0, rows // 4, (3000,), generator=g), torch.randint(0, rows, (5, 7), generator=g),
             torch.randn(3000, cols, generator=g)) for _ in range(count)]


@pytest.mark.parametrize("cols", [1, 3])
def test_row_adam_computes_sparse_adams_lazy_adam(cols):
    rows = 4000
    start = torch.randn(rows, cols, generator=torch.Generator().manual_seed(1))
    emb = torch.nn.Embedding(rows, cols, sparse=True, _weight=start.clone())
    table = RowTable(start.clone())
    ref = torch.optim.SparseAdam([{"params": [emb.weight], "lr": 0.02}])
    opt = RowAdam([{"params": [table], "lr": 0.02}])
    steps = _steps(rows, cols, 30)
    for loss_ref, loss in zip(_losses(emb, steps), _losses(table, steps)):
        ref.zero_grad()
        loss_ref.backward()
        ref.step()
        opt.zero_grad()
        loss.backward()
        opt.step()
        opt.param_groups[0]["lr"] *= 0.95  # a schedule, as the stages use
        ref.param_groups[0]["lr"] *= 0.95
    moved = (table.weight - start).abs().amax(1) > 0
    assert 0 < int(moved.sum()) < rows  # some rows were never looked up, and they did not move
    assert torch.equal(table.weight[~moved], start[~moved])
    assert torch.allclose(table.weight, emb.weight.detach(), atol=1e-5)


def test_a_look_up_gives_the_rows_and_their_gradients():
    table = RowTable(torch.arange(12.0).reshape(6, 2))
    idx = torch.tensor([[1, 4], [1, 5]])
    out = table(idx)
    assert out.shape == (2, 2, 2) and torch.equal(out[1, 1], torch.tensor([10.0, 11.0]))
    (out * torch.tensor([1.0, 2.0])).sum().backward()
    rows, vals = table.take_gradient()
    assert rows.tolist() == [1, 4, 1, 5]
    assert torch.equal(vals, torch.tensor([[1.0, 2.0]] * 4))
    assert table.take_gradient() is None  # handed over once


def test_zero_grad_drops_the_gradients_of_a_step_not_taken():
    table = RowTable(torch.zeros(5, 1))
    opt = RowAdam([{"params": [table], "lr": 0.1}])
    table(torch.tensor([2])).sum().backward()
    opt.zero_grad()
    opt.step()
    assert torch.equal(table.weight, torch.zeros(5, 1))


@pytest.mark.parametrize("count", [8, 64, 6000])
def test_flagged_rows_are_the_true_entries_in_order(count):
    from showme.recon.row_tables import flagged_rows

    g = torch.Generator().manual_seed(count)
    for share in (0.0, 0.01, 0.3, 1.0):
        flags = torch.rand(count, generator=g) < share
        assert torch.equal(flagged_rows(flags), flags.nonzero().squeeze(1))
    flags = torch.zeros(count, dtype=torch.bool)
    flags[[0, count - 1]] = True  # the first and the last entry, in the first and the last word
    assert flagged_rows(flags).tolist() == [0, count - 1]


def test_row_adam_on_a_table_whose_length_is_not_whole_words():
    table = RowTable(torch.zeros(13, 1))  # 13 rows: the flags are padded to 16
    opt = RowAdam([{"params": [table], "lr": 0.1}])
    table(torch.tensor([12, 3, 12])).sum().backward()
    opt.step()
    moved = (table.weight[:, 0] != 0).nonzero().squeeze(1).tolist()
    assert moved == [3, 12]
    assert torch.allclose(table.weight[[3, 12], 0], torch.tensor([-0.1, -0.1]))
