"""Cycle records are buffered in the carry and written once per scan chunk (afcjax.sim.walk, .stages)."""
import jax
import numpy as np

import afcjax
from afcjax.sim import status as st
from afcjax.sim import stages as stageslib
from afcjax.sim import walk as walklib


def _walk(params, slots, monkeypatch, **kwargs):
    for module in (walklib, stageslib):  # the loop and the stages each read the slot count
        monkeypatch.setattr(module, "UNWRITTEN_SLOTS", slots)
    # a fresh lambda, so the module constant is read at this trace instead of a cached one
    return jax.jit(lambda p: walklib.walk(p, afcjax.RunConfig(**kwargs)))(params)


def test_full_slots_hand_the_chunk_over_without_losing_or_changing_a_record(nominal_params, monkeypatch):
    # Chunks of 0.6 s hold two or three touchdowns, so one slot forces the hand-over
    # path (the chunk stops at its second record and the next chunk goes on) at
    # almost every chunk; the walk and its records must not change.
    kwargs = dict(max_cycles=8, max_time=6.0, trajectory_every=6000)
    ref = _walk(nominal_params, 8, monkeypatch, **kwargs)
    one = _walk(nominal_params, 1, monkeypatch, **kwargs)
    assert st.name(int(ref.status)) == "completed" and int(ref.cycles) == 8
    assert int(one.status) == int(ref.status) and int(one.cycles) == int(ref.cycles)
    for name in afcjax.CycleRecord._fields:
        np.testing.assert_array_equal(getattr(one.records, name), getattr(ref.records, name), err_msg=name)
    np.testing.assert_array_equal(one.q, ref.q)
    # the hand-over really happened: with one slot, fewer steps were done by the time of the samples
    t_ref, t_one = np.asarray(ref.trajectory[0]), np.asarray(one.trajectory[0])
    assert np.any(t_one < t_ref - 1e-9), (t_one, t_ref)


def test_records_of_a_batch_match_single_walks(nominal_params):
    # The buffered rows land in the right walk and cycle under vmap.
    grounds = [(48e4, 100.0), (3e4, 200.0), (12e4, 3200.0)]
    params = [nominal_params.replace(terrain=afcjax.flat_ground(k, c)) for k, c in grounds]
    batch = afcjax.simulate_batch(afcjax.stack(params), max_cycles=12, max_time=8.0)
    for j, p in enumerate(params):
        single = afcjax.simulate(p, max_cycles=12, max_time=8.0)
        n = int(single.cycles)
        assert int(batch.cycles[j]) == n
        # vmapped and single walks round differently (XLA vector widths) and the walk amplifies
        # rounding about 10x per cycle, so compare the first cycles closely
        for name in ("t", "u_f", "x_f", "step_length"):
            np.testing.assert_allclose(np.asarray(getattr(batch.records, name)[j, :4]),
                                       np.asarray(getattr(single.records, name)[:4]), rtol=1e-4, err_msg=name)
        np.testing.assert_array_equal(np.asarray(batch.records.status[j, :n]), np.asarray(single.records.status[:n]))
        assert np.all(np.asarray(batch.records.t[j, n:]) == 0.0)  # rows beyond the cycles stay empty
