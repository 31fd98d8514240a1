"""Every golden walk (tests/golden_walks.py) is the saved one: bit for bit on the CPU that wrote the file,
statuses and counts exactly and floats to ``golden_walks.OTHER_CPU_TOLERANCE`` on another CPU (records,
final states, statuses, trajectories, work). A change that alters walks on purpose rewrites the file and
says why."""
import numpy as np
import pytest

import golden_walks


@pytest.fixture(scope="module")
def saved():
    with np.load(golden_walks.PATH) as data:
        return dict(data)


@pytest.mark.parametrize("precision, name", golden_walks.cases())
def test_walks_are_the_saved_ones(saved, precision, name):
    new = golden_walks.compute(precision, name)
    prefix = f"{precision}/{name}/"
    old = {key[len(prefix):]: value for key, value in saved.items() if key.startswith(prefix)}
    assert sorted(new) == sorted(old)
    same_cpu = str(saved[golden_walks.MACHINE_KEY]) == golden_walks.machine()
    tolerance = golden_walks.OTHER_CPU_TOLERANCE[precision]
    for key, value in new.items():
        assert value.dtype == old[key].dtype, key
        if same_cpu or value.dtype.kind != "f" or value.size == 0:
            np.testing.assert_array_equal(value, old[key], err_msg=key)
        else:
            np.testing.assert_array_equal(np.isnan(value), np.isnan(old[key]), err_msg=key)
            finite = np.abs(old[key])[np.isfinite(old[key])]
            scale = float(finite.max()) if finite.size and finite.max() > 0 else 1.0  # all-NaN or zero leaf: absolute
            np.testing.assert_allclose(value, old[key], rtol=0, atol=tolerance * scale, equal_nan=True, err_msg=key)
