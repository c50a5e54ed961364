"""The default `dpc` stays bit-identical: its shipped weights files and its decisions.

The hashes were recorded from the shipped agent before the variants were added (branch
`dpcvar`, on top of commit 7c5671c): the classifier output (float32) and the actions on a
seeded set of synthetic observations over all 18 archetypes, and the actions of a one-hour
real episode in both layouts.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gridhvac_env import observation as ob
from gridhvac_env.constants import HORIZON_STEPS

from gridhvac_env.agents.base import HomeInfo
from gridhvac_env.agents.dpc.agent import DPCAgent
from gridhvac_env.agents.dpc.store import shipped_weights_dir

H = HORIZON_STEPS
SHIPPED_NPZ_SHA256 = "b906e61efbfe8d7fb147ef963fd2b2564dfa6356ab660bd2532761a2deb646e0"
"""sha256 of the `sha256sum archetype_*.npz` listing of the shipped folder (sorted names)."""
SYNTHETIC_MODE_SHA256 = "b12de172836a51947b59f2b88288d499f4ba9872f0bd9e6546202647d6bd0b78"
SYNTHETIC_ACTION_SHA256 = "f28daa5400f0e3887fe3e846a70c9de7ba48e3c9211aaa4d3bf87686f33f0ae7"
EPISODE_SHA256 = {  # layout -> (actions, classifier outputs), day 07-15, 10:00-11:00, reset seed 0
    "paper": ("30fcb91eea9234571fb4cf2ccda53b3f93baea4ae061b7270e348ff30275d818",
              "1b43a6a7da1d445d4abddd9c0f0b41dfafcd901dfde7b819ce986dd8f37dac8b"),
    "individual": ("a90e8c309f88ca60738e8d76752fb67ae3c89c202edde20589fa1e55a87b6f7b",
                   "09708d28517484996827d6f0fea08e74e657e2a73c4eddbe31ce84e4785d0f44"),
}


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def synthetic_case() -> tuple[list[HomeInfo], np.ndarray]:
    """360 homes (20 per archetype) and one seeded observation each."""
    rng = np.random.default_rng(2024)
    n = 18 * 20
    arch = np.tile(np.arange(18), 20)
    homes = [HomeInfo(agent=f"h{i:03d}", load="S890", bus="890", archetype=int(a), weight=1.0)
             for i, a in enumerate(arch)]
    obs = np.zeros((n, ob.OBS_DIM), dtype=np.float32)
    sp = rng.uniform(22, 27, n)
    ob.build_observations(
        obs, t_in_c=sp + rng.normal(0, 1.5, n), comfort_low_c=np.repeat((sp - 1)[:, None], H, 1),
        comfort_high_c=np.repeat((sp + 1)[:, None], H, 1), t_out_c=rng.uniform(15, 35, (n, H)),
        pv_fraction=rng.uniform(0, 1, (n, H)), pv_signal=(rng.uniform(0, 1, (n, H)) > 0.5).astype(float),
        minute=600, ac_on=rng.integers(0, 2, n), locked=np.zeros(n), v_bus_pu=np.ones(n))
    return homes, obs


def test_shipped_default_weights_files_are_unchanged():
    names = sorted(p.name for p in shipped_weights_dir().glob("archetype_*.npz"))
    assert len(names) == 18
    listing = "".join(f"{hashlib.sha256((shipped_weights_dir() / n).read_bytes()).hexdigest()}  "
                      f"agents/dpc/weights/{n}\n" for n in names)
    assert hashlib.sha256(listing.encode()).hexdigest() == SHIPPED_NPZ_SHA256, listing


def test_default_dpc_decides_bit_identically_on_synthetic_observations():
    homes, obs = synthetic_case()
    agent = DPCAgent(homes)
    assert _sha(agent.mode(obs)) == SYNTHETIC_MODE_SHA256
    assert _sha(agent.act_array(obs)) == SYNTHETIC_ACTION_SHA256


@pytest.mark.parametrize("layout", ["paper", "individual"])
def test_default_dpc_takes_the_recorded_actions_in_a_real_hour(layout):
    import gymnasium as gym

    import gridhvac_env  # noqa: F401
    from gridhvac_env.scenarios import ENV_VARIANTS

    env_id = next(v.env_id for v in ENV_VARIANTS if v.scenario == "nosync" and v.layout == layout)
    env = gym.make(env_id, day="07-15", start_minute=600, episode_minutes=60)
    agent = DPCAgent(env.unwrapped.agent_metadata())
    obs, _ = env.reset(seed=0)
    ha, hm = hashlib.sha256(), hashlib.sha256()
    truncated = False
    while not truncated:
        a = agent.act_array(obs)
        ha.update(a.astype(np.int64).tobytes())
        hm.update(agent.mode(obs).astype(np.float32).tobytes())
        obs, _, _, truncated, _ = env.step(a)
    env.close()
    assert (ha.hexdigest(), hm.hexdigest()) == EPISODE_SHA256[layout]
