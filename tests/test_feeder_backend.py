"""Both feeders are a FeederBackend (gridhvac_env.types), and a Feeder loads the network it is given."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from gridhvac_env.grid.build import build_circuit
from gridhvac_env.grid.feeder import Feeder
from gridhvac_env.types import FeederBackend


@pytest.fixture(scope="module")
def feeder():
    f = Feeder(build_circuit("ieee34"))
    yield f
    f.close()


def test_opendss_and_torch_feeders_are_feeder_backends(feeder):
    torch = pytest.importorskip("torch")
    from gridhvac_env.torchfeeder import BatchedFeeder, extract_network

    batched = BatchedFeeder(network=extract_network(feeder), batch_size=1, dtype=torch.float64)
    for backend in (feeder, batched):
        assert isinstance(backend, FeederBackend)
        reset = inspect.signature(backend.reset).parameters
        assert list(reset)[:3] == ["residential_kw", "pv_kw", "start_minute"]
        assert reset["start_minute"].kind is inspect.Parameter.KEYWORD_ONLY
        assert list(inspect.signature(backend.step).parameters)[:2] == ["residential_kw", "pv_kw"]
    assert not isinstance(object(), FeederBackend)


def test_feeder_from_its_circuit_equals_feeder_from_its_name(feeder):
    by_name = Feeder("ieee34")
    try:
        n_load, n_pv = len(feeder.tables.load_names), len(feeder.tables.pv_names)
        for f in (feeder, by_name):
            f.reset(np.full(n_load, 20.0), np.full(n_pv, 5.0), start_minute=600)
            f.step(np.full(n_load, 25.0), np.full(n_pv, 6.0))
        assert np.array_equal(feeder.voltages_pu(), by_name.voltages_pu())
        assert np.array_equal(feeder.tap_positions(), by_name.tap_positions())
    finally:
        by_name.close()


def test_a_circuit_refuses_options_that_contradict_it():
    circuit = build_circuit("ieee34", modified=False)
    with pytest.raises(ValueError, match="modified=True differs"):
        Feeder(circuit, modified=True)
