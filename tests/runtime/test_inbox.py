"""A robot's inbox: which block each external pass uses (the stale-message rules), and the
runtime options' validation."""

import asyncio
from collections import Counter

import numpy as np
import pytest

from gbp_gtsam.runtime.options import Faults, LinkFaults, RuntimeOptions
from gbp_gtsam.runtime.worker import Inbox


def blk(v):
    return np.full((2, 24), float(v))


def test_fresh_late_superseded_missed_and_expired():
    async def go():
        c = Counter()
        box = Inbox(c)
        box.put(1, (0, 0), blk(1))
        box.put(2, (0, 1), blk(2))  # robot 2 is a pass ahead: kept for later
        got = await box.gather((0, 0), {1, 2}, timeout=0.01)
        assert set(got) == {1} and got[1][0, 0] == 1  # nothing usable from 2 yet
        assert c["fresh"] == 1 and c["missed"] == 1
        box.put(1, (0, 0), blk(9))  # a duplicate of a block already used
        assert c["superseded"] == 1
        got = await box.gather((0, 1), {1, 2}, timeout=0.01)  # 1's block of pass 1 lost
        assert set(got) == {2} and c["fresh"] == 2 and c["missed"] == 2
        box.put(1, (0, 2), blk(3))  # reordered: pass 2's block overtakes pass 1's
        box.put(1, (0, 1), blk(4))
        got = await box.gather((0, 3), {1}, timeout=0.01)  # the newest up to (0, 3) is used
        assert got[1][0, 0] == 3 and c["late"] == 1 and c["superseded"] == 2
        box.put(1, (0, 1), blk(5))  # older than the block used: dropped on arrival
        assert c["superseded"] == 3
        box.put(3, (0, 5), blk(6))  # never expected, then pruned two timesteps later
        box.prune(2)
        assert c["expired"] == 1
        assert c["received"] == c["fresh"] + c["late"] + c["superseded"] + c["expired"]

    asyncio.run(go())


def test_gather_returns_as_soon_as_every_block_is_in():
    async def go():
        box = Inbox(Counter())
        loop = asyncio.get_running_loop()
        loop.call_later(0.01, box.put, 1, (3, 0), blk(1))
        t = loop.time()
        got = await box.gather((3, 0), {1}, timeout=5.0)
        assert 1 in got and loop.time() - t < 2.0

    asyncio.run(go())


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: LinkFaults(loss=1.5), "loss"),
        (lambda: LinkFaults(delay=-1.0), "delay"),
        (lambda: RuntimeOptions(nodes_per_process=0), "nodes_per_process"),
        (lambda: RuntimeOptions(round_timeout=0.0), "round_timeout"),
        (lambda: RuntimeOptions(listen="localhost:7447"), "locator"),
        (lambda: Faults.from_json("[1, 2]"), "JSON object"),
    ],
)
def test_bad_options_name_the_field(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_faults_from_json_per_link():
    f = Faults.from_json('{"loss": 0.1, "links": [[0, 1, {"loss": 1.0}]], "seed": 3}')
    assert f.for_link(0, 1).loss == 1.0 and f.for_link(1, 0).loss == 0.1 and f.seed == 3


def test_exact_mode_is_the_default_and_refuses_loss():
    o = RuntimeOptions()
    assert o.exact and o.round_timeout is None and o.pass_wait == o.hard_limit
    assert RuntimeOptions(round_timeout=0.5).pass_wait == 0.5
    with pytest.raises(ValueError, match="deadline mode"):
        RuntimeOptions(faults=Faults(LinkFaults(loss=0.1)))
    with pytest.raises(ValueError, match="deadline mode"):
        RuntimeOptions(faults=Faults(links=((0, 1, LinkFaults(loss=1.0)),)))
    RuntimeOptions(faults=Faults(LinkFaults(delay=0.01)))  # delays: exact still possible
    with pytest.raises(ValueError, match="hard_limit"):
        RuntimeOptions(hard_limit=300.0, step_timeout=300.0)


def test_wait_reports_a_missing_block_and_counts_the_timeout():
    async def go():
        c = Counter()
        box = Inbox(c)
        box.put(1, (0, 0), blk(1))
        assert not await box.wait((0, 0), {1, 2}, timeout=0.01)
        assert box.absent((0, 0), {1, 2}) == [2] and c["timeouts"] == 1
        box.put(2, (0, 0), blk(2))
        assert await box.wait((0, 0), {1, 2}, timeout=0.01) and c["timeouts"] == 1
        assert set(box.take((0, 0), {1, 2})) == {1, 2} and c["fresh"] == 2

    asyncio.run(go())
