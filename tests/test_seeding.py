"""The named streams (gridhvac_env.seeding) are the SeedSequence entropy they name."""

from __future__ import annotations

import numpy as np

from gridhvac_env.seeding import HomeStream, Stream, home_stream_seed, stream_rng, stream_seed


def test_a_named_stream_draws_what_its_entropy_draws():
    assert stream_rng(3, Stream.BASELOAD).random() == np.random.default_rng(np.random.SeedSequence([3, 2])).random()
    assert stream_seed(3, 5, Stream.OCHRE) == int(np.random.SeedSequence([3, 5, 12]).generate_state(1)[0])
    tagged = np.random.default_rng([*home_stream_seed(7, "s12_00"), HomeStream.FEEDER_PHASE]).random()
    assert tagged == np.random.default_rng([7, home_stream_seed(0, "s12_00")[1], 3]).random()


def test_stream_tags_are_distinct():
    assert len({int(s) for s in Stream}) == len(Stream)
    assert len({int(s) for s in HomeStream}) == len(HomeStream)
