"""Rescue-group mask (paper eq. 6-10, Figure 4) against hand cases and a union-find reference."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from ergn_rl.modules import RescueMaskBuilder, plain_mask, rescue_components, rescue_mask


def graph(n: int, edges, faulty=()):
    adj = torch.zeros(n, n, dtype=torch.bool)
    for i, j in edges:
        adj[i, j] = adj[j, i] = True
    status = torch.ones(n, dtype=torch.bool)
    status[list(faulty)] = False
    return adj, status


def rows(mask: torch.Tensor) -> list[list[int]]:
    return [r.nonzero().flatten().tolist() for r in mask]


def reference_mask(adj: torch.Tensor, status: torch.Tensor) -> torch.Tensor:
    """Loop-and-union-find reference, straight from the paper's text."""
    n = adj.shape[-1]
    parent = list(range(n))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    in_group = [False] * n
    for f in range(n):
        if status[f]:
            continue
        in_group[f] = True
        for j in range(n):
            if adj[f, j]:
                in_group[j] = True
                parent[find(j)] = find(f)
    mask = torch.zeros(n, n, dtype=torch.bool)
    for i in range(n):
        for k in range(n):
            if i == k:
                mask[i, k] = True
            elif in_group[i]:
                mask[i, k] = in_group[k] and find(i) == find(k)
            else:
                mask[i, k] = bool(adj[i, k])
    return mask


def test_figure_4_block():
    # agent 3 faulty, neighbours 1 and 5; agent 1 also sees 0, agent 0 sees 2
    adj, status = graph(6, [(3, 1), (3, 5), (1, 0), (0, 2)], faulty=[3])
    mask = rescue_mask(adj, status)
    block = torch.tensor([1, 3, 5])
    assert mask[block][:, block].all()  # the full {1, 3, 5} block
    assert rows(mask) == [
        [0, 1, 2],  # in no group: keeps adjacency + self
        [1, 3, 5],  # in the group: drops neighbour 0, gains 5 through 3
        [0, 2],
        [1, 3, 5],
        [4],
        [1, 3, 5],
    ]
    assert torch.equal(mask, reference_mask(adj, status))


def test_two_faulty_with_common_neighbour_merge():
    # faulty 0 and 4 share neighbour 2; 1 hangs on 0 and 5 on 4; 3 is adjacent to 2 only
    adj, status = graph(7, [(0, 2), (4, 2), (0, 1), (4, 5), (2, 3)], faulty=[0, 4])
    mask = rescue_mask(adj, status)
    group = [0, 1, 2, 4, 5]
    for i in group:
        assert rows(mask)[i] == group
    assert rows(mask)[3] == [2, 3]  # healthy, not adjacent to a faulty UAV: adjacency row
    assert rows(mask)[6] == [6]


def test_adjacent_faulty_uavs_merge_and_separate_groups_stay_apart():
    # 0 (faulty) - 1 (faulty) - 2 merge; 5 (faulty) - 6 is a second group; 3 - 4 no group
    adj, status = graph(7, [(0, 1), (1, 2), (5, 6), (3, 4), (2, 3)], faulty=[0, 1, 5])
    mask = rescue_mask(adj, status)
    assert rows(mask)[0] == rows(mask)[2] == [0, 1, 2]
    assert rows(mask)[5] == rows(mask)[6] == [5, 6]
    assert rows(mask)[3] == [2, 3, 4]  # outside: still sees in-group 2 through adjacency
    assert torch.equal(mask, reference_mask(adj, status))


def test_long_chain_merges_transitively():
    # path 0-1-...-30 with every odd UAV faulty: consecutive groups {2k, 2k+1, 2k+2} share 2k+2,
    # so they all merge into one group spanning the path (15 merges in a chain)
    n = 31
    adj, status = graph(n, [(i, i + 1) for i in range(n - 1)], faulty=range(1, n, 2))
    mask = rescue_mask(adj, status)
    assert mask.all()
    # every third faulty: groups {3k, 3k+1, 3k+2} share nobody and stay apart
    adj, status = graph(n, [(i, i + 1) for i in range(n - 1)], faulty=range(1, n, 3))
    mask = rescue_mask(adj, status)
    assert rows(mask)[2] == [0, 1, 2] and rows(mask)[3] == [3, 4, 5]
    assert torch.equal(rescue_mask(adj, status), reference_mask(adj, status))


def test_faulty_uav_without_neighbours():
    adj, status = graph(4, [(1, 2), (2, 3)], faulty=[0])
    mask = rescue_mask(adj, status)
    assert rows(mask) == [[0], [1, 2], [1, 2, 3], [2, 3]]


def test_no_faulty_uav_is_adjacency_plus_self():
    g = torch.Generator().manual_seed(0)
    adj = torch.rand(5, 8, 8, generator=g) < 0.4
    adj = (adj | adj.transpose(-1, -2)) & ~torch.eye(8, dtype=torch.bool)
    status = torch.ones(5, 8, dtype=torch.bool)
    assert torch.equal(rescue_mask(adj, status), adj | torch.eye(8, dtype=torch.bool))
    assert torch.equal(plain_mask(adj), adj | torch.eye(8, dtype=torch.bool))


def test_all_faulty_connected_components():
    adj, status = graph(5, [(0, 1), (3, 4)], faulty=range(5))
    assert rows(rescue_mask(adj, status)) == [[0, 1], [0, 1], [2], [3, 4], [3, 4]]


def test_components_labels():
    adj, status = graph(6, [(3, 1), (3, 5), (1, 0)], faulty=[3])
    in_group, label = rescue_components(adj, status)
    assert in_group.tolist() == [False, True, False, True, False, True]
    assert label.tolist() == [0, 1, 2, 1, 4, 1]


@pytest.mark.parametrize("batch", [(), (3,), (2, 4)])
def test_batch_dims_match_per_sample(batch):
    g = torch.Generator().manual_seed(1)
    n = 9
    adj = torch.rand(*batch, n, n, generator=g) < 0.3
    adj = (adj | adj.transpose(-1, -2)) & ~torch.eye(n, dtype=torch.bool)
    status = torch.rand(*batch, n, generator=g) < 0.6
    mask = rescue_mask(adj, status)
    assert mask.shape == (*batch, n, n) and mask.dtype == torch.bool
    flat_adj, flat_status = adj.reshape(-1, n, n), status.reshape(-1, n)
    for a, s, m in zip(flat_adj, flat_status, mask.reshape(-1, n, n)):
        assert torch.equal(m, reference_mask(a, s))


@st.composite
def graphs(draw):
    n = draw(st.integers(1, 10))
    p = draw(st.sampled_from([0.1, 0.3, 0.6]))
    bits = draw(st.lists(st.floats(0, 1), min_size=n * n, max_size=n * n))
    adj = torch.tensor(bits).reshape(n, n) < p
    adj = torch.triu(adj, 1)
    adj = adj | adj.T
    status = torch.tensor(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=torch.bool)
    return adj, status


@settings(max_examples=80, deadline=None)
@given(graphs())
def test_matches_union_find_reference(case):
    adj, status = case
    mask = rescue_mask(adj, status)
    assert torch.equal(mask, reference_mask(adj, status))
    assert mask.diagonal().all()


@settings(max_examples=30, deadline=None)
@given(graphs(), st.permutations(range(10)))
def test_permutation_equivariant(case, perm):
    adj, status = case
    n = adj.shape[-1]
    p = torch.tensor([i for i in perm if i < n])
    mask = rescue_mask(adj, status)
    assert torch.equal(rescue_mask(adj[p][:, p], status[p]), mask[p][:, p])


def test_builder_module_keys_and_modes():
    adj, status = graph(6, [(3, 1), (3, 5), (1, 0)], faulty=[3])
    td = TensorDict(
        {"agents": TensorDict({"adjacency": adj[None], "status": status[None]}, batch_size=[1, 6])},
        batch_size=[1],
    )
    builder = RescueMaskBuilder()
    assert builder.in_keys == [("agents", "adjacency"), ("agents", "status")]
    assert builder.out_keys == [("agents", "mask")]
    assert torch.equal(builder(td)["agents", "mask"][0], rescue_mask(adj, status))
    plain = RescueMaskBuilder("plain", out_key=("agents", "plain"))
    assert plain.in_keys == [("agents", "adjacency")]
    assert torch.equal(plain(td)["agents", "plain"][0], adj | torch.eye(6, dtype=torch.bool))
    with pytest.raises(ValueError, match="mode"):
        RescueMaskBuilder("nope")


def test_input_validation():
    adj, status = graph(3, [(0, 1)], faulty=[0])
    with pytest.raises(TypeError, match="adjacency"):
        rescue_mask(adj.float(), status)
    with pytest.raises(TypeError, match="status"):
        rescue_mask(adj, status.long())
    with pytest.raises(ValueError, match="status"):
        rescue_mask(adj, status[:2])
