"""Every golden walk (tests/golden_walks.py) is bit-identical to the saved one: records, final states,
statuses, trajectories, work. A change that alters walks on purpose rewrites the file and says why."""
import numpy as np
import pytest

import golden_walks


@pytest.fixture(scope="module")
def saved():
    with np.load(golden_walks.PATH) as data:
        return dict(data)


@pytest.mark.parametrize("precision, name", golden_walks.cases())
def test_walks_are_bit_identical_to_the_saved_ones(saved, precision, name):
    new = golden_walks.compute(precision, name)
    prefix = f"{precision}/{name}/"
    old = {key[len(prefix):]: value for key, value in saved.items() if key.startswith(prefix)}
    assert sorted(new) == sorted(old)
    for key, value in new.items():
        assert value.dtype == old[key].dtype, key
        np.testing.assert_array_equal(value, old[key], err_msg=key)
